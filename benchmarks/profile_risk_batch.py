"""Where a batch of ``railwind risk`` spends its time: CPU, wall, system time and minor page
faults of each phase of :func:`railwind.analysis.batch.run_batch`, batch after batch, in this
process (one thread, as a worker runs it).

Phases: ``prepare`` (:func:`~railwind.analysis.case.prepare_case`: rails, turbulence,
equilibrium, time-step check), ``kernel`` (one batched-kernel call), ``gather``
(:func:`~railwind.analysis.batch.lane_major`), ``finish`` (``PreparedRun.finish``: the summary)
and ``rows`` (:func:`~railwind.analysis.case.case_row`: the limit sets). The first batch pays
the process's fresh heap (page faults) and the numba cache loads; the later ones are the steady
state of a worker.

    python benchmarks/profile_risk_batch.py --batches 3            # as the workers run it
    python benchmarks/profile_risk_batch.py --batches 3 --no-keep  # glibc returning freed memory
    python benchmarks/profile_risk_batch.py --profile out.prof     # cProfile of the last batch
"""

from __future__ import annotations

import argparse
import resource
import time


def snap() -> tuple[float, float, int, float]:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return time.perf_counter(), time.process_time(), r.ru_minflt, r.ru_stime


def line(name: str, a: tuple, b: tuple) -> str:
    return (
        f"  {name:8s} wall {b[0] - a[0]:6.2f} s  cpu {b[1] - a[1]:6.2f} s  sys {b[3] - a[3]:5.2f} s  "
        f"minor faults {b[2] - a[2]:8d}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lanes", type=int, default=32, help="cases per batch")
    ap.add_argument("--batches", type=int, default=3)
    ap.add_argument("--eval-length-m", type=float, default=1000.0)
    ap.add_argument("--no-keep", action="store_true", help="do not call batch.keep_freed_memory()")
    ap.add_argument("--profile", default=None, help="write a cProfile of the last batch here")
    args = ap.parse_args()
    from railwind.analysis import batch
    from railwind.analysis.case import case_row, prepare_case
    from railwind.analysis.risk import RiskConfig

    if not args.no_keep:
        batch.keep_freed_memory()
    n = args.lanes * args.batches
    cases = [c for _, c in RiskConfig(n_samples=-(-n // 2), eval_length_m=args.eval_length_m).cases()]
    for b in range(args.batches):
        group = cases[b * args.lanes : (b + 1) * args.lanes]
        prof = None
        if args.profile and b == args.batches - 1:
            import cProfile

            prof = cProfile.Profile()
            prof.enable()
        s0 = snap()
        runs = [prepare_case(c, keep_states=False) for c in group]
        s1 = snap()
        chunks = batch._advance(runs, 1)
        s2 = snap()
        chunks = batch.lane_major(chunks)
        s3 = snap()
        results = [r.finish(ch) for r, ch in zip(runs, chunks, strict=True)]
        s4 = snap()
        for c, res in zip(group, results, strict=True):
            case_row(c, res)
        s5 = snap()
        if prof is not None:
            prof.disable()
            prof.dump_stats(args.profile)
        print(f"batch {b} ({len(group)} cases of {args.eval_length_m:g} m):")
        for name, a, z in (
            ("prepare", s0, s1),
            ("kernel", s1, s2),
            ("gather", s2, s3),
            ("finish", s3, s4),
            ("rows", s4, s5),
            ("total", s0, s5),
        ):
            print(line(name, a, z))
        print(f"  per case: {(s5[1] - s0[1]) / len(group) * 1e3:.0f} ms CPU", flush=True)
        del results, chunks, runs


if __name__ == "__main__":
    main()
