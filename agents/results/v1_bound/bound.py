"""How much speed at <= 1 % violations the level-1 information holds for a constant advice per passage.

A feasibility figure for issue 13's level-1 speed criterion (tuned rule + 3 km/h), before any
training. A latched policy posts one grid speed (40-120 km/h) or the hold at the first
observation. Here its choice comes from a flexible risk model: P(violation | what the policy
observes at t = 0, option) is fitted by gradient boosting (scikit-learn's
``HistGradientBoostingClassifier``; a logistic regression beside it) on the outcome table of the
training seeds 10000-11999, cross-fitted in 5 folds by seed, and per passage the policy takes

* ``threshold``: the fastest option whose predicted risk is <= tau, else the hold, or
* ``lagrangian``: the option maximising its nominal speed - mu * predicted risk (the hold has
  risk 0), which spends a violation budget where it buys the most speed,

with tau (mu) the fastest on the training seeds' out-of-fold predictions whose violations stay
<= 1 % (20 of 2,000). The model refitted on all 2,000 training seeds then chooses on the held-out
seeds 100000-101999, and the chosen (seed, option) rows are looked up in the outcome table (the
missing ones replayed), paired against ``tuned_rule`` (McNemar, bootstrap CI of the speed
difference). A sweep of tau on the held-out seeds gives the policy's frontier for reference (not
used to choose anything).

Labels. ``fill.py`` replays the top speed on every training seed and every option on the seeds
on which the top speed is not safe ("windy"); on the other seeds the slower options are taken as
safe (the monotone assumption; checked on the held-out seeds where their rows exist, reported).
Every figure on the training seeds is nonetheless computed on the actual rows (those a choice
needs are replayed). The hold is safe on every stored row (2,434 of 2,434).

Features at the decision (t = 0, all the latched rules see): the anemometer's mean and gust,
the forecast's cross-wind (and over abs(sin theta), the tuned rule's forecast wind), abs(sin) and
cos of the wind direction to the track, the load, the option's speed, its U_crit(V, theta, load)
from the CWC table and each wind's ratio to it. The route is the same on every seed.

    PYTHONPATH=$PWD:$PWD/src nice -n 10 python agents/results/v1_bound/bound.py   # -> bound.json
"""

import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from agents import evaluate as ev  # noqa: E402
from agents.baselines import V1CWC, build_rule, first_observation  # noqa: E402
from agents.outcomes import DEFAULT_CACHE_DIR, OutcomeTable, _safe  # noqa: E402
from agents.risk_advisor import (  # noqa: E402
    GBM_PARAMS,
    Outcomes,
    choose,
    fit_predict,
    nominal_speeds,
    option_features,
    summary,
    training_labels,
    tune,
)
from agents.stats import mcnemar_paired, paired_bootstrap  # noqa: E402

ENV = "railwind/SpeedAdvisory-v1"
HERE = Path(__file__).parent
TRAIN = list(range(10000, 12000))
HELD = list(range(100000, 102000))
#: Violation limits on the training seeds at which tau (mu) is tuned.
LIMITS = (0.01, 0.007, 0.005)
FOLDS = 5


def make_models():
    from sklearn.ensemble import HistGradientBoostingClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    return {
        "gbm": lambda: HistGradientBoostingClassifier(**GBM_PARAMS),
        "logit": lambda: make_pipeline(StandardScaler(), LogisticRegression(C=1.0, max_iter=2000)),
    }


def main() -> None:
    t0, c0 = time.perf_counter(), time.process_time()
    cfg, _ = ev.eval_config(ev.build_parser().parse_args(["--env", ENV, "--level", "1"]))
    table = OutcomeTable(ENV, cfg, DEFAULT_CACHE_DIR, lanes=16, threads=1)
    cwc = V1CWC(0.0).rule
    grid = [r for _, r in table.oracle_grid()]
    env = table.env
    first = {s: first_observation(o, env) for s, o in table.first_obs(TRAIN + HELD).items()}
    Xtr = np.stack([option_features(first[s], cwc) for s in TRAIN])
    Xho = np.stack([option_features(first[s], cwc) for s in HELD])
    # labels: 1 = not safe; rows replayed by fill.py, else (top speed safe) the monotone assumption
    ytr = training_labels(table, TRAIN, grid)
    windy = sum(not _safe(table.row(s, grid[0])) for s in TRAIN)
    nominal = nominal_speeds(table, grid)
    folds = np.arange(len(TRAIN)) % FOLDS
    rng = np.random.default_rng(0)
    rng.shuffle(folds)
    tr_out, ho_out = Outcomes(table, TRAIN, grid), Outcomes(table, HELD, grid)
    tuned = build_rule("tuned_rule", env_id=ENV, level=1)
    tuned_ho, tuned_tr = (lookup(table, table.latched_actions(tuned, seeds)) for seeds in (HELD, TRAIN))
    oracle_ho = [table.row(s, a) for s, a in table.oracle_actions(HELD).items()]
    res = {
        "command": "PYTHONPATH=$PWD:$PWD/src nice -n 10 python agents/results/v1_bound/bound.py",
        "labels": {"training_seeds": [TRAIN[0], TRAIN[-1]], "windy_seeds": windy},
        "nominal_speed_kmh": nominal.tolist(),
        "tuned_rule": {"training": summary(tuned_tr), "heldout": summary(tuned_ho)},
        "oracle_heldout": summary(oracle_ho),
        "monotone_check_heldout": monotone_check(table, HELD, grid),
        "models": {},
    }
    choices = {"seed": HELD, "tuned_rule": [r["mean_speed_kmh"] for r in tuned_ho]}
    for name, make in make_models().items():
        oof = np.zeros((len(TRAIN), 9))
        for f in range(FOLDS):
            m = folds == f
            oof[m] = fit_predict(make, Xtr[~m], ytr[~m], Xtr[m])[1]
        p_ho = fit_predict(make, Xtr, ytr, Xho)[1]
        res["models"][name] = {"auc_oof": auc(oof, ytr)}
        for rule in ("threshold", "lagrangian"):
            res["models"][name][rule] = {}
            for limit in LIMITS:
                best, curve = tune(oof, ytr, nominal, rule, tr_out, int(round(limit * len(TRAIN))))
                par, s_tr = best
                idx = choose(p_ho, nominal, rule, par)
                rows = ho_out.rows(idx)
                entry = {"par": par, "training_oof": s_tr, "heldout": summary(rows)}
                entry["heldout_vs_tuned"] = paired(rows, tuned_ho)
                entry["training_curve"] = curve
                entry["heldout_frontier"] = frontier(p_ho, nominal, rule, ho_out, [c["par"] for c in curve])
                res["models"][name][rule][f"limit_{limit:g}"] = entry
                choices[f"{name}_{rule}_{limit:g}"] = idx.tolist()
                brief = {k: entry[k] for k in ("par", "training_oof", "heldout")}
                print(name, rule, limit, json.dumps(brief), flush=True)
                print("   vs tuned", json.dumps(entry["heldout_vs_tuned"]), flush=True)
    import pandas as pd

    pd.DataFrame(choices).to_csv(HERE / "heldout_choices.csv.gz", index=False, compression="gzip")
    table.close()
    res["wall_s"], res["cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    res["replays"] = table.replays
    (HERE / "bound.json").write_text(json.dumps(res, indent=1) + "\n")


def lookup(table: OutcomeTable, actions: dict) -> list[dict]:
    table.ensure(actions.items())
    return [table.row(s, a) for s, a in actions.items()]


def monotone_check(table: OutcomeTable, seeds: list[int], grid: list[np.ndarray]) -> dict:
    """On seeds safe at the top speed: how many stored slower rows are not safe."""
    n = bad = 0
    for s in seeds:
        if (s, float(grid[0][0])) not in table.rows or not _safe(table.row(s, grid[0])):
            continue
        for g in grid[1:]:
            if (s, float(g[0])) in table.rows:
                n += 1
                bad += not _safe(table.row(s, g))
    return {"rows_below_a_safe_top_speed": n, "not_safe": bad}


def auc(p: np.ndarray, y: np.ndarray) -> float:
    from sklearn.metrics import roc_auc_score

    return float(roc_auc_score(y.reshape(-1), p.reshape(-1)))


def paired(rows: list[dict], ref: list[dict]) -> dict:
    va = np.array([bool(r["violation"]) for r in rows])
    vb = np.array([bool(r["violation"]) for r in ref])
    out = mcnemar_paired(va, vb)
    out["speed_diff_kmh"] = paired_bootstrap(
        np.array([r["mean_speed_kmh"] for r in rows], float),
        np.array([r["mean_speed_kmh"] for r in ref], float),
    )
    out["trip_diff_s"] = paired_bootstrap(
        np.array([r["trip_time_s"] for r in rows], float), np.array([r["trip_time_s"] for r in ref], float)
    )
    return out


def frontier(p, nominal, rule, out: Outcomes, pars: list[float]) -> list[dict]:
    idxs = [choose(p, nominal, rule, g) for g in pars]
    out.many(idxs)
    res = []
    for g, idx in zip(pars, idxs, strict=True):
        s = summary(out.rows(idx))
        res.append({"par": g, "violations": s["violations"], "mean_speed_kmh": s["mean_speed_kmh"]})
    return res


if __name__ == "__main__":
    main()
