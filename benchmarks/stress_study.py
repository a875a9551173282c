"""The default stress scenario on 20 paired seeds: CMA-ES against random search and the grid.

Runs ``railwind.analysis.stress.run_stress`` with its defaults (docs/stress.md: the paper's curve
at 100 km/h, a steady 7 m/s mean wind at 90 deg, one gust within 10.8 m/s peak / 32.4 m
integral, 64 simulations per seed and optimiser) and copies the small results to ``docs/stress/``:
``stress_table.csv``, ``stress_runs.csv``, ``stress_summary.json``, ``worst_gust.json``,
``worst_wind.csv``, ``stress_convergence.png`` and ``study.json`` (command, wall time, the
claims checked). The store (``--out``, default ``out/stress_study``) makes it resumable::

    python benchmarks/stress_study.py --workers 2          # ~15 min on 2 busy cores (load 9-13)
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    from railwind.analysis.stress.run import DEFAULT_EVALUATIONS

    ap.add_argument("--seeds", type=int, default=20, help="how many seeds")
    ap.add_argument("--seed-start", type=int, default=0, help="the first seed (calibration pilots: 100)")
    ap.add_argument("--evaluations", type=int, default=DEFAULT_EVALUATIONS)
    ap.add_argument("--optimizers", default="cma,random,grid")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "stress_study")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "stress")
    args = ap.parse_args()

    from railwind.analysis.stress import run_stress

    t0 = time.perf_counter()
    res = run_stress(
        optimizers=tuple(args.optimizers.split(",")),
        evaluations=args.evaluations,
        seeds=range(args.seed_start, args.seed_start + args.seeds),
        out=args.out,
        workers=args.workers,
        record=True,
    )
    wall = time.perf_counter() - t0
    s = res.summary
    d = s["paired_differences"]["cma-random"]
    share = {o: v["reached_limit_share"] for o, v in s["optimizers"].items()}
    claims = {
        "cma_mean_minus_random_mean": d["mean"],
        "cma_minus_random_ci95": [d["ci_low"], d["ci_high"]],
        "claim_cma_at_least_random_plus_0.1": d["mean"] >= 0.1,
        "claim_ci_excludes_0": d["ci_low"] > 0,
        "random_reached_0.8_share": share["random"],
        "cma_reached_0.8_share": share["cma"],
        "claim_random_below_10_percent": share["random"] < 0.10,
        "claim_cma_30_to_60_percent": 0.30 <= share["cma"] <= 0.60,
    }
    args.docs.mkdir(parents=True, exist_ok=True)
    for name in (
        "stress_table.csv",
        "stress_runs.csv",
        "stress_summary.json",
        "worst_gust.json",
        "worst_wind.csv",
        "figures/stress_convergence.png",
    ):
        shutil.copy2(args.out / name, args.docs / Path(name).name)
    study = {
        "command": " ".join(["python", *sys.argv]),
        "wall_s": wall,
        "computed_tasks": res.n_computed,
        "workers": args.workers,
        "claims": claims,
        "worst_reproduce": res.worst["reproduce"],
        "note": "wall time on a shared 2-core machine (about 7 sessions at once)",
    }
    (args.docs / "study.json").write_text(json.dumps(study, indent=2) + "\n")
    print(res.table.round(3).to_string(index=False))
    print(json.dumps(study, indent=2))


if __name__ == "__main__":
    main()
