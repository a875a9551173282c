"""Benchmark of the default sweep (issue 3): the paper's full grid on this machine.

Runs ``railwind sweep`` with its defaults (13 speeds x 4 angles x 2 irregularity settings x
2 creep models = 208 cases, 1000 m statistics window) into a fresh temporary folder and prints
the wall time (goal: <= 60 s on 2 cores), the cases per second, the summed per-case wall and CPU
time (the CPU time is what the cases cost when the machine is shared) and the parallel efficiency;
then re-runs it to time a resume that finds every case in the store.

Run: ``python benchmarks/bench_sweep.py [--workers N] [--eval-length-m L] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--eval-length-m", type=float, default=None, help="override the 1000 m window")
    ap.add_argument("--keep", type=Path, default=None, help="write the sweep here (kept)")
    args = ap.parse_args()

    from railwind.analysis import SweepGrid, run_sweep

    grid = SweepGrid() if args.eval_length_m is None else SweepGrid(eval_length_m=args.eval_length_m)
    tmp = None
    if args.keep is None:
        tmp = tempfile.mkdtemp(prefix="railwind-bench-sweep-")
        out = Path(tmp)
    else:
        out = args.keep
        shutil.rmtree(out, ignore_errors=True)
    try:
        t0 = time.perf_counter()
        res = run_sweep(grid, out, workers=args.workers, progress=False, plots=True)
        wall = time.perf_counter() - t0
        metas = [json.loads(p.read_text())["meta"] for p in (out / "cases").glob("*.json")]
        per_case = [m["elapsed_s"] for m in metas]
        cpu = sum(m["cpu_s"] for m in metas)
        t1 = time.perf_counter()
        again = run_sweep(grid, out, workers=args.workers, progress=False, plots=False)
        resume = time.perf_counter() - t1
        errors = int((res.table["outcome"] == "error").sum())
        compute = sum(per_case)
        print(f"default sweep: {res.n_cases} cases, eval length {grid.eval_length_m:g} m, {res.engine}")
        print(f"  wall time        {wall:7.1f} s   (goal <= 60 s on 2 cores)")
        print(f"  cases per second {res.n_cases / wall:7.2f}")
        print(
            f"  compute, summed  {compute:7.1f} s   over {len(per_case)} stored cases "
            f"(parallel efficiency {compute / (wall * args.workers):.0%})"
        )
        print(f"  slowest case     {max(per_case):7.2f} s   mean {compute / len(per_case):.2f} s")
        print(
            f"  CPU time, summed {cpu:7.1f} s   -> {cpu / args.workers:.1f} s of pure case work per "
            f"worker (what the wall time approaches on an idle machine)"
        )
        load = os.getloadavg()[0]
        if load > args.workers + 0.5:
            print(
                f"  note: load average {load:.1f} on {os.cpu_count()} cores: other processes share "
                "the CPU, the wall time is inflated"
            )
        print(
            f"  resume, all done {resume:7.1f} s   ({again.n_skipped} skipped, {again.n_computed} computed)"
        )
        if errors:
            print(f"  note: {errors} case(s) could not be simulated (outcome 'error'; recomputed every run)")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
