"""Which cost critic buys more speed per unit of risk off its training data? (training seeds only)

Each seventh-pass level-1 run's final training set is rebuilt (the offline rows of training seeds
10000-11999 and the run's on-policy episodes, ``train_log.csv.gz``), and critic variants are
fitted on it with the run's random_state:

* ``gbm``: the runs' critic (``risk_advisor.GBM_PARAMS``);
* ``mono``: the same with monotonic constraints from the physics: the risk rises with the speed, the
  anemometer's mean and gust, the forecast and each wind's ratio to U_crit, and falls with U_crit
  (direction and load unconstrained);
* ``bag5``: the mean risk of five ``gbm`` fits with random_state seed*10 + j (their early-stopping
  splits differ);
* ``mono_bag5``: both.

Scored on the validation block 99000-99999 (training seeds no run has used; every option's outcome
replayed where the top speed is not safe, as ``critic_frontier.py`` left them in its table): the
log-loss over every (seed, grid speed) label, and the greedy policy's violations and mean nominal
speed at a grid of lambda, the same seeds for every variant.

    python agents/results/v1_lag3/critic_variants.py --cache runs/cache_val     # after critic_frontier.py
"""

import argparse
import csv
import gzip
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))

from agents import evaluate as ev  # noqa: E402
from agents.baselines import V1CWC  # noqa: E402
from agents.outcomes import OutcomeTable  # noqa: E402
from agents.risk_advisor import (  # noqa: E402
    ENV,
    FEATURES,
    GBM_PARAMS,
    N_SPEEDS,
    TRAIN_SEEDS,
    MeanClassifier,
    choose,
    table_features,
    training_labels,
)

VAL = list(range(99000, 100000))
LAMS = (700, 1000, 1400, 2000, 2800)
#: +1: the risk rises with the feature, -1: falls, 0: free (module doc)
MONOTONE = {
    "wind_mean_ms": 1,
    "wind_gust_ms": 1,
    "forecast_ms": 1,
    "forecast_over_sin_ms": 1,
    "speed_kmh": 1,
    "u_crit_ms": -1,
    "mean_over_u_crit": 1,
    "gust_over_u_crit": 1,
    "forecast_over_u_crit": 1,
}


def fit(X, y, seed: int, variant: str):
    from sklearn.ensemble import HistGradientBoostingClassifier

    cst = [MONOTONE.get(f, 0) for f in FEATURES] if variant.startswith("mono") else None
    seeds = [seed * 10 + j for j in range(5)] if variant.endswith("bag5") else [seed]
    models = []
    for s in seeds:
        m = HistGradientBoostingClassifier(**{**GBM_PARAMS, "random_state": s}, monotonic_cst=cst)
        models.append(m.fit(X, y))
    return MeanClassifier(models)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cache", type=Path, required=True, help="the table critic_frontier.py filled")
    p.add_argument("--train-cache", type=Path, default=Path("runs/cache_lag3_l1"), help="the runs' table")
    a = p.parse_args()
    cfg, _ = ev.eval_config(ev.build_parser().parse_args(["--env", ENV, "--level", "1"]))
    cwc = V1CWC(0.0).rule

    def features(table, seeds):
        return table_features(table, seeds, cwc)

    val = OutcomeTable(ENV, cfg, a.cache, lanes=16, threads=1)
    grid = [r for _, r in val.oracle_grid()]
    Xv, yv = features(val, VAL), training_labels(val, VAL, grid)
    val.close()
    tr = OutcomeTable(ENV, cfg, a.train_cache, lanes=16, threads=1)
    off = list(range(*TRAIN_SEEDS))
    X_off, y_off = features(tr, off), training_labels(tr, off, grid)
    nominal = None
    out = {}
    for s in range(3):
        run = HERE / "advisors" / f"lag3_l1_{s}"
        nominal = np.asarray(json.loads((run / "advisor.json").read_text())["nominal_speed_kmh"])
        with gzip.open(run / "train_log.csv.gz", "rt") as f:
            eps = [e for e in csv.DictReader(f) if int(e["option"]) < N_SPEEDS]
        Xe = features(tr, [int(e["seed"]) for e in eps])
        opt = np.array([int(e["option"]) for e in eps])
        X = np.concatenate([X_off.reshape(-1, X_off.shape[-1]), Xe[np.arange(len(eps)), opt]])
        y = np.concatenate([y_off.reshape(-1), [int(e["violation"]) for e in eps]])
        for variant in ("gbm", "mono", "bag5", "mono_bag5"):
            m = fit(X, y, s, variant)
            pv = np.clip(m.predict_proba(Xv.reshape(-1, Xv.shape[-1]))[:, 1], 1e-6, 1 - 1e-6)
            yy = yv.reshape(-1)
            logloss = float(-np.mean(yy * np.log(pv) + (1 - yy) * np.log(1 - pv)))
            risk = pv.reshape(Xv.shape[:2])
            curve = []
            for lam in LAMS:
                idx = choose(risk, nominal, "lagrangian", lam)
                v = np.where(idx < N_SPEEDS, yv[np.arange(len(idx)), np.minimum(idx, N_SPEEDS - 1)], 0)
                curve.append([lam, int(v.sum()), float(nominal[idx].mean())])
            out[f"lag3_l1_{s}:{variant}"] = {"logloss": logloss, "curve": curve}
            print(
                f"lag3_l1_{s} {variant:10s} logloss {logloss:.5f}  "
                + "  ".join(f"{lam}: {k} / {v:.2f}" for lam, k, v in curve),
                flush=True,
            )
    tr.close()
    (HERE / "critic_variants.json").write_text(json.dumps(out, indent=1) + "\n", "utf-8")


if __name__ == "__main__":
    main()
