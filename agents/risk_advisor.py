"""``risk_advisor``: a learned latched advisor for SpeedAdvisory-v1 level 1 (issue 13, fifth pass).

One constant advice per passage, as the latched rules post: a grid speed (40-120 km/h) or the
hold, decided at the first observation. A risk model, gradient boosting (scikit-learn's
``HistGradientBoostingClassifier``), gives P(violation | first observation, option) for each
grid speed, fitted on the outcome table (:mod:`agents.outcomes`) of the training seeds
10000-11999; the hold is taken as safe (no stored hold row violates). The advisor takes the
option that maximises

    nominal speed(option) - mu * P(violation | first observation, option)

(the hold: its nominal speed, risk 0), a Lagrangian relaxation of "maximise the mean speed
subject to a violation budget": mu is the multiplier, set on the training seeds as the smallest
whose out-of-fold choices (5-fold cross-fit by seed) stay within the limit on the table's actual
rows. The features are what the latched rules read (:func:`agents.baselines.first_observation`):
the anemometer's mean and gust, the forecast's cross-wind (and over abs(sin theta)), abs(sin)
and cos of the wind direction to the track, the load, and per option its speed, U_crit(V,
theta, load) of the CWC table and each wind's ratio to it.

Labels: on the seeds where the top speed is not safe every option was replayed
(``agents/results/v1_bound/fill.py``); on the others the slower options are taken as safe
(slower is safer there but for ~0.6 % of such rows on the held-out seeds: the monotone
assumption; mu is set on actual rows, replayed where missing, so the assumption only shapes
the model).

Files: ``agents/data/risk_advisor_<env>_level1.json`` (mu, nominal speeds, the fit's figures,
the scikit-learn version and the model file's SHA-256) and ``.joblib`` (the fitted model). Fit:

    python agents/risk_advisor.py --limit 0.007 [--seed S --out DIR]   # ~2 min on the cached table
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `agents` importable from the repo root
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from agents.baselines import V1CWC, LatchedRule, tuned_rule_path  # noqa: E402

ENV = "railwind/SpeedAdvisory-v1"
TRAIN_SEEDS = (10000, 12000)
N_SPEEDS = 9  # grid speeds 120 ... 40 km/h, fastest first; option N_SPEEDS is the hold
FEATURES = (
    "wind_mean_ms",
    "wind_gust_ms",
    "forecast_ms",
    "forecast_over_sin_ms",
    "abs_sin_direction",
    "cos_direction",
    "loaded",
    "speed_kmh",
    "u_crit_ms",
    "mean_over_u_crit",
    "gust_over_u_crit",
    "forecast_over_u_crit",
)
#: The features of the forecast block, which level 2 does not have (its model is fitted without them).
FORECAST_FEATURES = ("forecast_ms", "forecast_over_sin_ms", "forecast_over_u_crit")


def level_features(level: int) -> tuple[str, ...]:
    """The features a level's observation gives: all at level 1, all but the forecast's at level 2."""
    return FEATURES if int(level) == 1 else tuple(f for f in FEATURES if f not in FORECAST_FEATURES)


def select_features(X: np.ndarray, names) -> np.ndarray:
    """The columns ``names`` of option rows ``X`` (last axis: :data:`FEATURES`)."""
    if tuple(names) == FEATURES:
        return X
    return X[..., [FEATURES.index(n) for n in names]]


#: The model's hyperparameters (``HistGradientBoostingClassifier``).
GBM_PARAMS = {
    "max_iter": 300,
    "learning_rate": 0.05,
    "max_depth": 4,
    "min_samples_leaf": 20,
    "l2_regularization": 1.0,
    "random_state": 0,
}


def option_features(first: dict[str, Any], cwc) -> np.ndarray:
    """The feature rows (:data:`FEATURES`) of each grid speed, fastest first, for one first
    observation (:func:`agents.baselines.first_observation`) and the CWC table ``cwc``."""
    s = abs(math.sin(math.radians(first["direction_deg"])))
    c = math.cos(math.radians(first["direction_deg"]))
    u = cwc.u_crit_at(first["direction_deg"], first["load"])[::-1]
    um, ug, fc = first["wind_mean_ms"], first["wind_gust_ms"], first["forecast_ms"]
    fw = fc / max(s, 0.5)  # the tuned rule's forecast wind (agents.baselines.TunedRule)
    loaded = float(first["load"] == "loaded")
    rows = [
        [um, ug, fc, fw, s, c, loaded, v, uc, um / uc, ug / uc, fw / uc]
        for v, uc in zip(cwc.speeds[::-1], u, strict=True)
    ]
    return np.asarray(rows, dtype=float)


def table_features(table, seeds: list[int], cwc, names=FEATURES) -> np.ndarray:
    """The option rows (seeds x grid speeds x ``names``) of ``seeds``' first observations in an
    outcome table (:class:`agents.outcomes.OutcomeTable`, which computes missing ones)."""
    from agents.baselines import first_observation

    fo = table.first_obs(seeds)
    X = np.stack([option_features(first_observation(fo[s], table.env), cwc) for s in seeds])
    return select_features(X, names)


def make_model(seed: int = 0):
    """The risk model (:data:`GBM_PARAMS`; ``seed`` its ``random_state``: the early-stopping split)."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    return HistGradientBoostingClassifier(**{**GBM_PARAMS, "random_state": int(seed)})


class MeanClassifier:
    """The mean P(violation) of several fitted classifiers (a bagged critic: the members differ in
    their ``random_state``, hence in the early-stopping split), with their ``predict_proba``."""

    def __init__(self, models: list[Any]) -> None:
        if not models:
            raise ValueError("MeanClassifier needs at least one fitted model")
        self.models = list(models)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        return np.mean([m.predict_proba(X) for m in self.models], axis=0)


def fit_predict(make, X: np.ndarray, y: np.ndarray, Xp: np.ndarray):
    """Fit ``make()`` on the option rows of ``X`` (seeds x options x features), labels ``y``
    (seeds x options); the fitted model and its risk per option of ``Xp``."""
    m = make()
    m.fit(X.reshape(-1, X.shape[-1]), y.reshape(-1))
    return m, m.predict_proba(Xp.reshape(-1, Xp.shape[-1]))[:, 1].reshape(Xp.shape[:2])


def choose(p: np.ndarray, nominal: np.ndarray, rule: str, par: float) -> np.ndarray:
    """Option per seed (0..8 the grid speeds fastest first, 9 the hold) from the risks ``p``
    (seeds x 9): ``threshold``, the fastest with risk <= ``par``, else the hold; ``lagrangian``,
    the largest nominal speed - ``par`` * risk (the hold: risk 0)."""
    if rule == "threshold":
        ok = p <= par
        return np.where(ok.any(1), ok.argmax(1), N_SPEEDS)
    hold = np.full((p.shape[0], 1), nominal[N_SPEEDS])
    return np.concatenate([nominal[None, :N_SPEEDS] - par * p, hold], axis=1).argmax(1)


class Outcomes:
    """The outcome-table rows of chosen options (missing ones replayed in one batch)."""

    def __init__(self, table, seeds: list[int], grid: list[np.ndarray]):
        self.table, self.seeds = table, seeds
        self.options = [*grid, np.array([-1.0], dtype=np.float32)]

    def rows(self, idx: np.ndarray) -> list[dict[str, Any]]:
        pairs = [(s, self.options[k]) for s, k in zip(self.seeds, idx, strict=True)]
        self.table.ensure(pairs)
        return [self.table.row(s, a) for s, a in pairs]

    def many(self, idxs: list[np.ndarray]) -> None:
        pairs = [(s, self.options[k]) for idx in idxs for s, k in zip(self.seeds, idx, strict=True)]
        self.table.ensure(pairs)


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Violations (with the Clopper-Pearson 95 % interval), mean speed, trip time, hold rate."""
    from agents.stats import clopper_pearson

    v = np.array([bool(r["violation"]) for r in rows])
    lo, hi = clopper_pearson(int(v.sum()), len(v))
    return {
        "violations": int(v.sum()),
        "violation_rate": float(v.mean()),
        "violation_ci95": [lo, hi],
        "mean_speed_kmh": float(np.nanmean([r["mean_speed_kmh"] for r in rows])),
        "trip_time_s": float(np.nanmean([r["trip_time_s"] for r in rows])),
        "hold_rate": float(np.mean([r["outcome"] == "held" for r in rows])),
    }


def tune(p, y, nominal, rule: str, out: Outcomes, limit_count: int, n_check: int = 8):
    """The fastest parameter (tau or mu) whose choices on the seeds of ``out`` have at most
    ``limit_count`` violations: a fine scan on the labels ``y`` (no replays), then the actual
    rows for the ``2 n_check + 1`` scanned values nearest the scan's best (further toward the
    slower side while none is within the limit). Returns ``(par, summary)`` and the checked curve."""
    if rule == "threshold":
        pars = np.unique(np.quantile(p, np.linspace(0.5, 0.9995, 300)))
    else:
        pars = np.geomspace(20, 2e4, 300)
    scan = []
    for g in pars:
        idx = choose(p, nominal, rule, g)
        viol = np.where(idx < N_SPEEDS, y[np.arange(len(idx)), np.minimum(idx, N_SPEEDS - 1)], 0)
        scan.append((int(viol.sum()), float(nominal[idx].mean())))
    i0 = max((i for i, (v, _) in enumerate(scan) if v <= limit_count), key=lambda i: scan[i][1])
    safer = -1 if rule == "threshold" else 1  # the side on which the policy gets slower
    best, curve, seen = None, [], set()
    near = sorted(range(len(pars)), key=lambda i: abs(i - i0))[: 2 * n_check + 1]
    while best is None and near:
        idxs = [choose(p, nominal, rule, pars[i]) for i in near]
        out.many(idxs)
        for i, idx in zip(near, idxs, strict=True):
            seen.add(i)
            s = summary(out.rows(idx))
            curve.append(
                {
                    "par": float(pars[i]),
                    "violations": s["violations"],
                    "mean_speed_kmh": s["mean_speed_kmh"],
                    "label_scan_violations": scan[i][0],
                }
            )
            if s["violations"] <= limit_count and (
                best is None or s["mean_speed_kmh"] > best[1]["mean_speed_kmh"]
            ):
                best = (float(pars[i]), s)
        edge = min(seen) if safer < 0 else max(seen)
        near = [i for i in range(edge + safer, edge + safer * (n_check + 1), safer) if 0 <= i < len(pars)]
    curve.sort(key=lambda c: c["par"])
    return best, curve


def training_labels(table, seeds: list[int], grid: list[np.ndarray]) -> np.ndarray:
    """1 where the option (grid speed, fastest first) is not safe: the table's rows on seeds
    whose top speed is not safe, 0 for every slower option where it is (module doc)."""
    from agents.outcomes import _safe

    y = np.zeros((len(seeds), N_SPEEDS), dtype=int)
    for i, s in enumerate(seeds):
        if not _safe(table.row(s, grid[0])):
            y[i] = [0 if _safe(table.row(s, g)) else 1 for g in grid]
    return y


def nominal_speeds(table, grid: list[np.ndarray], seeds: set[int] | None = None) -> np.ndarray:
    """Median mean speed of the arrived (held) rows of each grid speed and of the hold [km/h],
    over every stored row or only those of ``seeds``."""
    out = []
    for g in [*grid, np.array([-1.0], dtype=np.float32)]:
        a = float(g[0])
        v = [
            r["mean_speed_kmh"]
            for (s, ra), r in table.rows.items()
            if (seeds is None or s in seeds) and ra == a and r["outcome"] in ("arrived", "held")
        ]
        out.append(float(np.median(v)))
    return np.array(out)


_CONTROLLER: list[Any] = []


def _one_thread():
    from threadpoolctl import ThreadpoolController

    if not _CONTROLLER:
        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0].limit(limits=1, user_api="openmp")


class RiskAdvisor(LatchedRule):
    """The fitted advisor (module doc): ``decide_kmh`` is the option of largest nominal speed
    - mu * risk, a grid speed [km/h] or None (hold)."""

    def __init__(
        self, model: Any, mu: float, nominal: np.ndarray, meta: dict[str, Any] | None = None
    ) -> None:
        super().__init__()
        self.model, self.mu = model, float(mu)
        self.nominal = np.asarray(nominal, dtype=float)
        self.cwc = V1CWC(0.0).rule
        self.meta = dict(meta or {})
        if self.nominal.shape != (N_SPEEDS + 1,) or not self.mu > 0.0:
            raise ValueError(
                f"nominal must have {N_SPEEDS + 1} entries and mu > 0, got {self.nominal!r}, {mu!r}"
            )

    @classmethod
    def load(cls, path: str | Path, level: int | None = None) -> RiskAdvisor:
        """The advisor of ``agents/risk_advisor.py``'s JSON, or of a folder's ``advisor.json``
        (the ``.joblib`` model file beside it, its SHA-256 checked). ``level``: the env level it
        is to run at, which must be the one it was fitted at (files without one: level 1)."""
        import joblib

        path = Path(path) / "advisor.json" if Path(path).is_dir() else Path(path)
        d = json.loads(path.read_text("utf-8"))
        fitted = int(d.get("level", 1))
        if level is not None and int(level) != fitted:
            raise ValueError(
                f"{str(path)!r} was fitted at level {fitted}; it cannot advise at level {level} "
                "(its features are that level's observations)"
            )
        model_path = path.with_suffix(".joblib")
        digest = hashlib.sha256(model_path.read_bytes()).hexdigest()
        if digest != d["model_sha256"]:
            raise ValueError(f"{str(model_path)!r}: SHA-256 {digest} is not the fit's {d['model_sha256']}")
        return cls(joblib.load(model_path), d["mu"], np.asarray(d["nominal_speed_kmh"]), d)

    def risks(self, first: dict[str, Any]) -> np.ndarray:
        """P(violation) of each grid speed, fastest first."""
        x = select_features(option_features(first, self.cwc), self.meta.get("features", FEATURES))
        # one OpenMP thread: for 9 rows the threads only cost (on a loaded machine, spinning
        # threads made one call take seconds); the predictions do not depend on it
        with _one_thread():
            return self.model.predict_proba(x)[:, 1]

    def decide_kmh(self, first: dict[str, Any]) -> float | None:
        k = int(choose(self.risks(first)[None, :], self.nominal, "lagrangian", self.mu)[0])
        return None if k == N_SPEEDS else float(self.cwc.speeds[::-1][k])


def fit(limit: float, folds: int = 5, seed: int = 0, lanes: int = 16) -> tuple[Any, dict[str, Any]]:
    """Fit the model on all training seeds and mu on their out-of-fold risks (module doc)."""
    from agents import evaluate as ev
    from agents.outcomes import DEFAULT_CACHE_DIR, OutcomeTable

    cfg, _ = ev.eval_config(ev.build_parser().parse_args(["--env", ENV, "--level", "1"]))
    table = OutcomeTable(ENV, cfg, DEFAULT_CACHE_DIR, lanes=lanes, threads=1)
    seeds = list(range(*TRAIN_SEEDS))
    cwc, grid = V1CWC(0.0).rule, [r for _, r in table.oracle_grid()]
    X = table_features(table, seeds, cwc)
    y, nominal = training_labels(table, seeds, grid), nominal_speeds(table, grid)
    fold = np.arange(len(seeds)) % folds
    np.random.default_rng(seed).shuffle(fold)
    oof = np.zeros(y.shape)
    for f in range(folds):
        m = fold == f
        oof[m] = fit_predict(lambda: make_model(seed), X[~m], y[~m], X[m])[1]
    (mu, s_tr), curve = tune(
        oof, y, nominal, "lagrangian", Outcomes(table, seeds, grid), round(limit * len(seeds))
    )
    model = fit_predict(lambda: make_model(seed), X, y, X[:1])[0]
    table.close()
    meta = {
        "mu": mu,
        "limit": limit,
        "folds": folds,
        "fold_seed": seed,
        "nominal_speed_kmh": nominal.tolist(),
        "train_seeds": [seeds[0], seeds[-1]],
        "features": list(FEATURES),
        "gbm": {**GBM_PARAMS, "random_state": seed},
        "training_out_of_fold": s_tr,
        "mu_curve": curve,
    }
    return model, meta


def main(argv: list[str] | None = None) -> int:
    import joblib
    import sklearn

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--limit", type=float, default=0.007, help="violations allowed on the training seeds")
    p.add_argument(
        "--seed", type=int, default=0, help="the training seed: folds and the model's random_state"
    )
    p.add_argument(
        "--out", type=Path, default=None, help="JSON path or a folder (default agents/data/risk_advisor_...)"
    )
    a = p.parse_args(argv)
    t0, c0 = time.perf_counter(), time.process_time()
    model, meta = fit(a.limit, seed=a.seed)
    out = a.out or tuned_rule_path(ENV, 1, "risk_advisor")
    if out.suffix != ".json":
        out.mkdir(parents=True, exist_ok=True)
        out = out / "advisor.json"
    model_path = out.with_suffix(".joblib")
    joblib.dump(model, model_path)
    meta.update(
        sklearn=sklearn.__version__,
        model_sha256=hashlib.sha256(model_path.read_bytes()).hexdigest(),
        wall_s=time.perf_counter() - t0,
        cpu_s=time.process_time() - c0,
        command=" ".join(["python agents/risk_advisor.py", *(argv if argv is not None else sys.argv[1:])]),
    )
    out.write_text(json.dumps(meta, indent=1) + "\n", "utf-8")
    print(json.dumps({k: meta[k] for k in ("mu", "training_out_of_fold", "wall_s")}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
