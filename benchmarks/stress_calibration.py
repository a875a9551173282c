"""Calibration pilots of the default stress scenario: CMA-ES and random search on other seeds.

Runs ``railwind.analysis.stress.run_stress`` (CMA-ES and random search, the same optimiser seeds
and batched evaluations as the study) for one candidate scenario on pilot seeds (100-119 by
default, not the study's 0-19) and prints, at several evaluation budgets N (the first N
evaluations of each search: a CMA-ES run with a smaller budget evaluates the same points), the
mean best index and the seeds reaching 0.8 per optimiser. The candidates of docs/stress.md
("Calibration") are, e.g.::

    python benchmarks/stress_calibration.py --peak-ms 10 --integral-m 30 --direction-deg 45 --turbulence
    python benchmarks/stress_calibration.py --peak-ms 10 --integral-m 30 --direction-deg 90 --turbulence
    python benchmarks/stress_calibration.py --peak-ms 11 --integral-m 33 --direction-deg 90 --seeds 10

(``--wind-speed-ms 5 --peak-ms 12 --integral-m 36 --turbulence`` was the low-wind candidate.)
Results go to ``--out`` (default ``out/stress_calibration/<tag>``, resumable) and a CSV row per
seed to ``<out>/pilot.csv``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINTS = (16, 32, 48, 64, 96, 128)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peak-ms", type=float, required=True)
    ap.add_argument("--integral-m", type=float, required=True)
    ap.add_argument("--direction-deg", type=float, default=90.0, help="offsets searched in +-this")
    ap.add_argument("--turbulence", action=argparse.BooleanOptionalAction, default=False)
    ap.add_argument("--wind-speed-ms", type=float, default=7.0)
    ap.add_argument("--evaluations", type=int, default=64)
    ap.add_argument("--seed-start", type=int, default=100)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()

    from railwind.analysis.stress import GustBudget, GustSpace, run_stress

    d = args.direction_deg
    tag = (
        f"u{args.wind_speed_ms:g}_{'turb' if args.turbulence else 'steady'}_{args.peak_ms:g}_"
        f"{args.integral_m:g}_dir{d:g}_n{args.evaluations}"
    )
    out = args.out or ROOT / "out" / "stress_calibration" / tag
    res = run_stress(
        {"wind_speed_ms": args.wind_speed_ms, "turbulence": args.turbulence},
        optimizers=("cma", "random"),
        evaluations=args.evaluations,
        seeds=range(args.seed_start, args.seed_start + args.seeds),
        space=GustSpace(budget=GustBudget(args.peak_ms, args.integral_m), direction_range_deg=(-d, d)),
        out=out,
        workers=args.workers,
        plots=False,
        record=False,
    )
    seeds = sorted({s for s, _ in res.histories})
    curves = {
        o: np.array([np.maximum.accumulate([r["index"] for r in res.histories[(s, o)]]) for s in seeds])
        for o in ("cma", "random")
    }
    print(f"{tag}: seeds {seeds[0]}-{seeds[-1]}, {res.wall_s:.0f} s")
    for n in (c for c in CHECKPOINTS if c <= args.evaluations):
        at = {o: c[:, n - 1] for o, c in curves.items()}
        k = len(seeds)
        cells = [f"{o} mean {v.mean():.3f}, 0.8 on {int((v >= 0.8).sum())}/{k}" for o, v in at.items()]
        print(f"  N={n}: " + "; ".join(cells))
    res.table.to_csv(out / "pilot.csv", index=False)
    print(res.summary["paired_differences"].get("cma-random"))


if __name__ == "__main__":
    main()
