"""Wall time of the whole ``railwind risk -n N`` command: batched against per-case, same run.

Each timing is one fresh ``python -m railwind risk -n N --out <new folder> --no-progress``
process (its defaults otherwise: 120 km/h, U = 10 m/s at 90 deg, low irregularities, nonlinear
creep, turbulence, both directions, 1000 m per sample, the figure), so imports, setup, the
kernel, the criteria, the store and the tables all count. The paths, interleaved in every repeat:

* ``batched``: this tree's default (cases of one length stepped together by the batched kernel,
  ``--batch-size 32``, on the local process pool);
* ``per-case``: this tree with ``--batch-size 1`` (one case per task through the scalar kernel);
* ``baseline`` (with ``--baseline-src``): another source tree, e.g. an export of the main branch
  before the batched runner (``git archive <commit> | tar -x -C /tmp/main``), run as it is.

Every path runs on the default engine (all cores). The estimates (``risk.csv``) and the sample
rows (``risk_samples.csv``, without the case keys, which hash the code) must be identical across
the paths; the script checks it. Medians of ``--repeats`` runs at ``-n``; with ``--once-n`` each
path also runs once at that larger N (e.g. 1000, too long to repeat on a shared machine).

    python benchmarks/bench_risk.py -n 100 --repeats 3 --once-n 1000 --baseline-src /tmp/main/src --json
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = str(Path(__file__).resolve().parents[1] / "src")


def run_risk(src: str, n: int, out: Path, extra: list[str]) -> tuple[float, float]:
    """(wall time [s], CPU time [s]) of one ``railwind risk`` process with ``src`` first on the
    path. The CPU time is the command's own process (imports, tables, figure) plus the CPU time
    its workers spent on the cases (``meta.cpu_s`` of the stored records): less sensitive than
    the wall time to the other sessions' load on a shared machine."""
    env = {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "railwind", "risk", "-n", str(n), "--out", str(out), "--no-progress", *extra]
    r0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    wall, r1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
    own = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)  # the forkserver's workers are not ours
    return wall, own + cases_cpu(out)


def cases_cpu(out: Path) -> float:
    """Summed CPU time [s] of the stored cases of a study folder (their ``meta.cpu_s``)."""
    total = 0.0
    for f in (out / "cases").glob("*.json"):
        total += json.loads(f.read_text())["meta"].get("cpu_s", 0.0)
    return total


def tables(out: Path):
    import pandas as pd

    est = pd.read_csv(out / "risk.csv")
    samples = pd.read_csv(out / "risk_samples.csv").drop(columns=["case_key"])
    return est, samples


def same_tables(a: Path, b: Path) -> bool:
    (ea, sa), (eb, sb) = tables(a), tables(b)
    return bool(ea.equals(eb) and sa.equals(sb))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("-n", type=int, default=100, help="samples N of the repeated runs")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--once-n", type=int, default=None, help="also run each path once at this N")
    ap.add_argument(
        "--once-paths", default=None, help="paths of the --once-n runs (default all), e.g. batched,baseline"
    )
    ap.add_argument("--paths", default=None, help="paths to time (default all), e.g. batched,baseline")
    ap.add_argument("--baseline-src", default=None, help="src folder of the code to compare with")
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--keep", default=None, help="keep the output folders here")
    ap.add_argument("--json", action="store_true", help="print a JSON object last")
    args = ap.parse_args()
    paths = {
        "batched": (SRC, ["--batch-size", str(args.batch_size)]),
        "per-case": (SRC, ["--batch-size", "1"]),
    }
    if args.baseline_src:
        paths["baseline"] = (args.baseline_src, [])
    if args.paths:  # the batched path stays: the others are compared with it
        paths = {k: v for k, v in paths.items() if k in {"batched", *args.paths.split(",")}}
    root = Path(args.keep or tempfile.mkdtemp(prefix="bench_risk_"))
    load0 = os.getloadavg()
    # warm the numba caches of each tree, the batched kernel too (32 cases of one length: at least
    # min_lanes() of the batched runner; not timed)
    for name, (src, extra) in paths.items():
        run_risk(src, 16, root / f"warm-{name}", [*extra, "--eval-length-m", "40", "--no-plots"])
    times: dict[str, list[float]] = {k: [] for k in paths}
    cpu: dict[str, list[float]] = {k: [] for k in paths}
    loads: dict[str, list[tuple[float, float]]] = {k: [] for k in paths}  # 1-min load at start, end
    identical = True
    for rep in range(args.repeats):
        for name, (src, extra) in paths.items():
            out = root / f"n{args.n}-{name}-{rep}"
            l0 = os.getloadavg()[0]
            wall, c = run_risk(src, args.n, out, extra)
            loads[name].append((l0, os.getloadavg()[0]))
            times[name].append(wall)
            cpu[name].append(c)
            print(
                f"  n={args.n} {name:9s} repeat {rep}: {wall:7.1f} s wall, {c:7.1f} s CPU "
                f"(load {l0:.1f} -> {loads[name][-1][1]:.1f})",
                flush=True,
            )
            identical &= same_tables(root / f"n{args.n}-batched-{rep}", out)
    once: dict[str, float] = {}
    once_cpu: dict[str, float] = {}
    once_load: dict[str, tuple[float, float]] = {}
    if args.once_n:
        chosen = args.once_paths.split(",") if args.once_paths else list(paths)
        for name, (src, extra) in ((k, v) for k, v in paths.items() if k in chosen):
            out = root / f"n{args.once_n}-{name}"
            l0 = os.getloadavg()[0]
            once[name], once_cpu[name] = run_risk(src, args.once_n, out, extra)
            once_load[name] = (l0, os.getloadavg()[0])
            print(
                f"  n={args.once_n} {name:9s} once: {once[name]:7.1f} s wall, {once_cpu[name]:7.1f} s CPU "
                f"(load {l0:.1f} -> {once_load[name][1]:.1f})",
                flush=True,
            )
            identical &= same_tables(root / f"n{args.once_n}-batched", out)
    load1 = os.getloadavg()
    med = {k: statistics.median(v) for k, v in times.items()}
    med_cpu = {k: statistics.median(v) for k, v in cpu.items()}
    print(
        f"railwind risk -n {args.n}: medians of {args.repeats} interleaved runs "
        f"(load average {load0[0]:.1f} -> {load1[0]:.1f})"
    )
    for name in paths:
        r, rc = med[name] / med["batched"], med_cpu[name] / med_cpu["batched"]
        print(
            f"  {name:9s} {med[name]:7.1f} s wall ({r:.2f}x the batched), "
            f"{med_cpu[name]:7.1f} s CPU ({rc:.2f}x)   walls {[round(t, 1) for t in times[name]]}"
        )
    for name, t in once.items():
        r, rc = t / once["batched"], once_cpu[name] / once_cpu["batched"]
        print(
            f"  n={args.once_n} {name:9s} {t:7.1f} s wall ({r:.2f}x), {once_cpu[name]:7.1f} s CPU ({rc:.2f}x)"
        )
    print(f"  estimates and sample rows identical across the paths: {identical}")
    if args.json:
        result = {
            "n": args.n,
            "repeats": args.repeats,
            "batch_size": args.batch_size,
            "median_s": med,
            "runs_s": times,
            "speedup_vs_per_case": med["per-case"] / med["batched"] if "per-case" in med else None,
            "speedup_vs_baseline": med["baseline"] / med["batched"] if "baseline" in med else None,
            "median_cpu_s": med_cpu,
            "cpu_s": cpu,
            "cpu_speedup_vs_per_case": med_cpu["per-case"] / med_cpu["batched"]
            if "per-case" in med
            else None,
            "cpu_speedup_vs_baseline": med_cpu["baseline"] / med_cpu["batched"]
            if "baseline" in med
            else None,
            "once_n": args.once_n,
            "once_s": once,
            "once_cpu_s": once_cpu,
            "once_speedup_vs_baseline": once["baseline"] / once["batched"] if "baseline" in once else None,
            "once_speedup_vs_per_case": once["per-case"] / once["batched"] if "per-case" in once else None,
            "once_cpu_speedup_vs_baseline": once_cpu["baseline"] / once_cpu["batched"]
            if "baseline" in once
            else None,
            "loadavg_runs": loads,
            "once_loadavg": once_load,
            "estimates_identical": identical,
            "loadavg_start": load0,
            "loadavg_end": load1,
            "cpus": os.cpu_count(),
        }
        print(json.dumps(result))


if __name__ == "__main__":
    main()
