"""The multiplier figures of the sixth pass's lag_advisor runs (their ``iterations.csv``).

    python agents/results/v1_lag/settle.py   # -> agents/results/v1_lag/settle.json

Per run: iterations, episodes, env steps; lambda over the last 20 % of the iterations (min, max,
mean, relative spread); the training cost of the last 20 % of the episodes (the issue's criterion,
from ``summary.json``) and of each of those iterations (400 episodes each: how many fall within
the +-20 % band); the training cost over all the run and over its first 20 %.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    out = {}
    for run in sorted((HERE / "advisors").glob("lag*_advisor_*")):
        with (run / "iterations.csv").open() as f:
            it = list(csv.DictReader(f))
        s = json.loads((run / "summary.json").read_text())
        meta = json.loads((run / "advisor.json").read_text())
        lim = meta["limit"]
        n = len(it)
        tail = it[n - max(1, round(0.2 * n)) :]
        lam = [float(r["lam_used"]) for r in tail]
        cost = [float(r["cost"]) for r in tail]
        head = it[: max(1, round(0.2 * n))]
        out[run.name] = {
            "iterations": n,
            "episodes": s["episodes"],
            "env_steps": s["env_steps"],
            "wall_s": s["wall_s"],
            "cpu_s": s["cpu_s"],
            "env_steps_per_s_wall": s["env_steps"] / s["wall_s"],
            "replays": meta["replays"],
            "replay_steps": meta["replay_steps"],
            "limit": lim,
            "lambda_final": s["mu"],
            "lambda_last20": {"min": min(lam), "max": max(lam), "mean": sum(lam) / len(lam)},
            "lambda_last20_spread": (max(lam) - min(lam)) / (sum(lam) / len(lam)),
            "settle": s["settle"],
            "iteration_costs_last20": cost,
            "iterations_within_band_last20": sum(0.8 * lim <= c <= 1.2 * lim for c in cost),
            "cost_first20": sum(int(r["violations"]) for r in head) / sum(int(r["episodes"]) for r in head),
            "cost_all": meta["training_cost_all"],
            "speed_last20_kmh": sum(float(r["mean_speed_kmh"]) for r in tail) / len(tail),
        }
    (HERE / "settle.json").write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
