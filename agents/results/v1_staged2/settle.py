"""Does the multiplier settle? Per run: lambda and J_c over the last 20 % of training (the
updates past 80 % of the steps), and the importance-weighted violation rate of the episodes
that ended there with a bootstrap 95 % interval (scipy, 2,000 resamples of episodes, seeded),
against the issue's band: within +-20 % of the limit 0.01, i.e. [0.008, 0.012].

    python agents/results/v1_staged2/settle.py agents/runs/ppo_lag_decide_level1_{0,1,2} --out DIR/settle.json
"""

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import bootstrap

LIMIT, BAND = 0.01, 0.2


def settle(run: Path) -> dict:
    lag = pd.read_csv(run / "lagrange.csv")
    ep = pd.read_csv(run / "episodes.csv")
    summ = json.loads((run / "train_summary.json").read_text())
    n = int(lag["timesteps"].iloc[-1])
    tail = lag[lag["timesteps"] > 0.8 * n]
    e = ep[ep["timesteps"] > 0.8 * n]
    w, c = e["importance_weight"].to_numpy(), e["episode_cost"].to_numpy()

    def rate(wi, ci):
        return np.sum(wi * ci) / np.sum(wi)

    ci = bootstrap(
        (w, c),
        rate,
        paired=True,
        vectorized=False,
        n_resamples=2000,
        random_state=np.random.default_rng(0),
        method="percentile",
    ).confidence_interval
    lo, hi = LIMIT * (1 - BAND), LIMIT * (1 + BAND)
    jc = tail["episode_cost"].to_numpy()
    return {
        "run": run.name,
        "steps": n,
        "episodes": int(len(ep)),
        "wall_s": summ["wall_s"],
        "cpu_s": summ["cpu_s"],
        "steps_per_s": summ["steps_per_s"],
        "steps_per_cpu_s": summ["steps_per_cpu_s"],
        "tail_updates": int(len(tail)),
        "tail_episodes": int(len(e)),
        "tail_lambda_min_max_end": [
            float(tail["lambda"].min()),
            float(tail["lambda"].max()),
            float(tail["lambda"].iloc[-1]),
        ],
        "tail_jc_min_max_mean": [float(jc.min()), float(jc.max()), float(jc.mean())],
        "tail_jc_share_in_band": float(np.mean((jc >= lo) & (jc <= hi))),
        "tail_weighted_rate": float(rate(w, c)),
        "tail_weighted_rate_ci95": [float(ci.low), float(ci.high)],
        "tail_violations": int(c.sum()),
        "tail_hold_rate": float(np.mean(e["outcome"] == "held")),
        "settled": bool(jc.min() >= lo and jc.max() <= hi),
    }


if __name__ == "__main__":
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="+")
    p.add_argument("--out", required=True)
    a = p.parse_args()
    res = [settle(Path(r)) for r in a.runs]
    Path(a.out).write_text(json.dumps(res, indent=1) + "\n")
    for r in res:
        print(json.dumps(r))
