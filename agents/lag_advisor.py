"""``lag_advisor``: a Lagrangian latched advisor trained in a loop (issue 13, levels 1 and 2).

The one-decision (latched) problem of SpeedAdvisory-v1 level 1: at the first observation s of a
passage the advisor posts one option a, a grid speed 40-120 km/h or the hold, kept for the
passage. Reward: the option's nominal speed r(a) (median mean speed of the arrived rows of the
training seeds); cost: the passage's violation c in {0, 1}, a chance constraint E[c] <= L. The
Lagrangian method:

* the **cost critic** Q_c(s, a) = P(c = 1 | s, a) is the gradient-boosting model of
  :mod:`agents.risk_advisor` (same features and hyperparameters; the hold is taken as safe),
  fitted first on the outcome table of training seeds 10000-11999 (every option replayed on the
  seeds where the top speed is not safe, the monotone labels elsewhere: an offline data set, the
  same one ``risk_advisor`` is fitted on) and **refitted after every iteration (or every
  ``refit_every``) on that data plus every on-policy episode collected so far**; with ``--bag N``
  (the ninth pass) it is the mean of N such models with different random_state;
* the **policy** is greedy: a = argmax r(a) - lambda * Q_c(s, a) (deterministic: the episodes that
  measure the training cost are the policy that is evaluated, no exploration noise);
* the **multiplier** lambda is updated once per iteration by a PID controller (Stooke, Achiam and
  Abbeel 2020) on the observed cost J_c of the iteration's on-policy episodes: a batch of fresh
  training seeds (12000 + i, the evaluation climate, each seed used once), relative error
  e = clip((J_c - L) / L, -1, E_MAX), integral I = max(0, I + e),
  lambda = max(0, Kp e + Ki I + Kd (e - e_prev));
  or (``--controller log``, the seventh pass) by a **multiplicative integral** controller, dual
  ascent in log lambda on the violation count: after each batch of n episodes with k violations,
  I = I + k - L n and lambda = lambda0 exp(kappa I) (:class:`LogIntegral`). Its integral is the
  run's excess of violations over L, so the training cost of any long stretch of episodes is held
  near L to within a few violations, where the relative PID lets the last iterations' binomial
  noise through (``agents/results/v1_lag3/sim_log.py`` compares the two on a synthetic cost curve).
  Batches are small (32) and the critic is refitted every ``refit_every`` batches.

The final policy is the final critic with lambda averaged over the last 20 % of the iterations
(a Polyak average of the noisy multiplier: arithmetic for the PID, geometric for the log
controller, whose state is log lambda), saved in ``risk_advisor``'s format
(``advisor.json`` + ``.joblib``, loaded by ``evaluate.py`` by the folder's path or as
``risk:<folder>``). ``--refinal RUN`` (the eighth pass, no training) writes a run's advisor with
its final lambda from a Poisson regression of the updates' violation counts on log lambda
(:func:`poisson_multiplier`). The run's
files: ``train_log.csv`` (per episode: iteration, seed, option, violation, steps, speed, lambda),
``iterations.csv`` (per iteration: J_c, lambda, e, I, steps) and ``summary.json`` (the settle
criterion: the training cost over the last 20 % of the episodes against L +- 20 %; env steps;
wall and CPU time). Env steps are the on-policy episodes' steps (each episode is a function of
(seed, option) and is looked up when a replay of it is cached, counted all the same); the
offline table is not counted in them (it is shared with ``risk_advisor``).

Level 2 (``--level 2``, no forecast) is the same loop on level 2's outcome table and first
observations, with a critic fitted without the three forecast features
(:func:`agents.risk_advisor.level_features`); the advisor records its level and refuses another.

    python agents/lag_advisor.py --seed 0 --limit 0.0075 --steps 4e5 --out DIR [--cache DIR]
    python agents/lag_advisor.py --controller log --lam0 1688 --kappa 0.6 --batch 32 --refit-every 12 \
        --bag 5 --seed 0 --limit 0.0075 --steps 4e5 --out RUN [--level 2]
    python agents/lag_advisor.py --refinal RUN --final-target 0.0065 --final-share 0.8 --out DIR
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `agents` importable from the repo root
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from agents.risk_advisor import (  # noqa: E402
    ENV,
    GBM_PARAMS,
    N_SPEEDS,
    TRAIN_SEEDS,
    MeanClassifier,
    choose,
    level_features,
    make_model,
    nominal_speeds,
    table_features,
    training_labels,
)

#: Fresh on-policy training seeds start here (disjoint from the offline 10000-11999 and from
#: the held-out 100000+ and validation 99000+ blocks: 12000 + budget / ~50 steps stays < 99000).
ONLINE_SEED0 = 12000
E_MAX = 3.0
MU_MIN = 1e-9
LEVELS = (1, 2)
CONTROLLERS = ("pid", "log")


@dataclass
class PID:
    """PID Lagrange multiplier on the relative constraint error (module doc)."""

    kp: float
    ki: float
    kd: float
    limit: float
    e_max: float = E_MAX
    integral: float = 0.0
    e_prev: float = 0.0
    lam: float = 0.0
    history: list[dict[str, float]] = field(default_factory=list)

    def update(self, cost: float) -> float:
        e = float(np.clip((cost - self.limit) / self.limit, -1.0, self.e_max))
        self.integral = max(0.0, self.integral + e)
        self.lam = max(0.0, self.kp * e + self.ki * self.integral + self.kd * (e - self.e_prev))
        self.e_prev = e
        self.history.append({"cost": cost, "e": e, "integral": self.integral, "lam": self.lam})
        return self.lam

    def step(self, violations: int, episodes: int) -> float:
        """The update on a batch's violation count (the loop's interface to both controllers)."""
        return self.update(violations / episodes)

    @staticmethod
    def final(lams: np.ndarray) -> float:
        """The final multiplier from the last updates' lambdas: their mean (a Polyak average)."""
        return float(np.mean(lams))


@dataclass
class LogIntegral:
    """Multiplicative integral multiplier (module doc): lambda = lam0 exp(kappa I), with I the
    running excess of violations over ``limit`` per episode."""

    lam0: float
    kappa: float
    limit: float
    integral: float = 0.0
    lam: float = field(init=False)
    history: list[dict[str, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not (self.lam0 > 0.0 and math.isfinite(self.lam0)):
            raise ValueError(f"lam0 must be finite and > 0 for the log controller, got {self.lam0!r}")
        if not self.kappa > 0.0:
            raise ValueError(f"kappa must be > 0, got {self.kappa!r}")
        self.lam = self.lam0

    def update(self, violations: int, episodes: int) -> float:
        e = violations - self.limit * episodes
        self.integral += e
        self.lam = self.lam0 * math.exp(self.kappa * self.integral)
        self.history.append(
            {"cost": violations / episodes, "e": e, "integral": self.integral, "lam": self.lam}
        )
        return self.lam

    step = update

    @staticmethod
    def final(lams: np.ndarray) -> float:
        """The final multiplier: the geometric mean of the last updates' lambdas (the state is log
        lambda)."""
        return float(np.exp(np.mean(np.log(lams))))


class Critic:
    """Q_c(s, a): the boosted P(violation) on offline rows plus the on-policy rows so far."""

    def __init__(self, X_off: np.ndarray, y_off: np.ndarray, seed: int, bag: int = 1) -> None:
        if bag < 1:
            raise ValueError(f"bag must be >= 1 model, got {bag!r}")
        self.X = [X_off.reshape(-1, X_off.shape[-1])]
        self.y = [y_off.reshape(-1)]
        self.seed, self.bag = seed, bag
        self.model = None

    def add(self, X: np.ndarray, y: np.ndarray) -> None:
        if len(y):
            self.X.append(np.asarray(X, dtype=float))
            self.y.append(np.asarray(y, dtype=int))

    def n_rows(self) -> int:
        return int(sum(len(y) for y in self.y))

    def fit(self) -> None:
        """One boosted model (random_state ``seed``), or with ``bag`` > 1 the mean of ``bag`` of
        them (random_state 10 ``seed`` + j): averaging the members' noise takes away some of the
        risk underestimates a greedy policy would otherwise seek out (the optimizer's curse)."""
        X, y = np.concatenate(self.X), np.concatenate(self.y)
        models = [make_model(r).fit(X, y) for r in self.random_states()]
        self.model = models[0] if self.bag == 1 else MeanClassifier(models)

    def random_states(self) -> list[int]:
        """The members' random_state: ``seed`` alone, or 10 ``seed`` + j for a bag."""
        return [self.seed] if self.bag == 1 else [10 * self.seed + j for j in range(self.bag)]

    def risks(self, X: np.ndarray) -> np.ndarray:
        """Risk per (seed, grid option) of feature rows ``X`` (seeds x 9 x features)."""
        return self.model.predict_proba(X.reshape(-1, X.shape[-1]))[:, 1].reshape(X.shape[:2])


def poisson_multiplier(
    lams: np.ndarray, violations: np.ndarray, episodes: np.ndarray, target: float, share: float = 0.8
) -> dict[str, Any]:
    """The multiplier whose policy's cost is ``target``, from the run's own updates (the eighth
    pass's final multiplier): a Poisson regression (statsmodels GLM, log link, offset log n) of
    each update's violation count on log lambda over the last ``share`` of the updates,
    log E[k / n] = a + b log lambda, solved for E[k / n] = ``target``. Every episode of that part
    of the run informs it, where an average of lambda only averages the controller's sawtooth.
    Raises ``ValueError`` if the fitted cost does not fall with lambda (b >= 0)."""
    import statsmodels.api as sm

    if not 0.0 < target < 1.0:
        raise ValueError(f"target must be a violation rate in (0, 1), got {target!r}")
    if not 0.0 < share <= 1.0:
        raise ValueError(f"share must be in (0, 1], got {share!r}")
    lams, k, n = (np.asarray(v, dtype=float) for v in (lams, violations, episodes))
    m = len(lams) - int(round(share * len(lams)))
    x = np.log(lams[m:])
    x0 = float(x.mean())  # centred: a is the log cost at the window's geometric-mean lambda
    fit = sm.GLM(k[m:], sm.add_constant(x - x0), family=sm.families.Poisson(), offset=np.log(n[m:])).fit()
    a, b = (float(v) for v in fit.params)
    if not b < 0.0:
        raise ValueError(
            f"the cost does not fall with lambda over the last {share:.0%} of the run (b = {b:.3g})"
        )
    return {
        "lam": float(np.exp(x0 + (np.log(target) - a) / b)),
        "target": target,
        "share": share,
        "updates": len(x),
        "episodes": int(n[m:].sum()),
        "violations": int(k[m:].sum()),
        "a": a,
        "b": b,
        "b_se": float(fit.bse[1]),
        "lam_geometric_mean": float(np.exp(x0)),
    }


def refinal(run: Path, out: Path, target: float, share: float = 0.8) -> dict[str, Any]:
    """A run's advisor with its final multiplier re-derived by :func:`poisson_multiplier` from its
    ``iterations.csv`` (the critic and everything else unchanged), written to the folder ``out``."""
    import shutil

    with (run / "iterations.csv").open() as f:
        it = list(csv.DictReader(f))
    lam, k, n = (np.array([float(r[c]) for r in it]) for c in ("lam_used", "violations", "episodes"))
    fin = poisson_multiplier(lam, k, n, target, share)
    meta = json.loads((run / "advisor.json").read_text("utf-8"))
    rule = {"rule": "poisson", **fin, "lam_final_before": meta["mu"]}
    meta.update(mu=fin["lam"], lam_final=fin["lam"], final_rule=rule, source_run=str(run))
    out.mkdir(parents=True, exist_ok=True)
    for f in ("advisor.joblib", "iterations.csv", "summary.json", "train_log.csv.gz", "train.log"):
        if (run / f).is_file():
            shutil.copy(run / f, out / f)
    (out / "advisor.json").write_text(json.dumps(meta, indent=1) + "\n", "utf-8")
    if (run / "summary.json").is_file():  # the run's summary, with the multiplier the advisor uses
        summary = json.loads((run / "summary.json").read_text("utf-8"))
        summary.update(mu=fin["lam"], mu_before=rule["lam_final_before"], final_rule=rule)
        (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", "utf-8")
    return meta


def settle(costs: np.ndarray, limit: float, share: float = 0.2, band: float = 0.2) -> dict[str, Any]:
    """The issue's settle criterion on the per-episode training costs ``costs`` (in training
    order): the mean over the last ``share`` of the episodes within ``limit`` * (1 +- ``band``),
    with its Clopper-Pearson interval."""
    from agents.stats import clopper_pearson

    n = len(costs)
    tail = np.asarray(costs[n - int(round(share * n)) :], dtype=int)
    k, m = int(tail.sum()), len(tail)
    lo, hi = clopper_pearson(k, m)
    rate = k / m if m else float("nan")
    return {
        "episodes": m,
        "violations": k,
        "cost": rate,
        "cost_ci95": [lo, hi],
        "band": [limit * (1 - band), limit * (1 + band)],
        "within_band": bool(limit * (1 - band) <= rate <= limit * (1 + band)),
        "limit_in_ci95": bool(lo <= limit <= hi),
    }


def train(
    seed: int,
    limit: float,
    steps: float,
    batch: int,
    kp: float,
    ki: float,
    kd: float,
    cache_dir: Path | None,
    lanes: int = 16,
    log=print,
    *,
    level: int = 1,
    controller: str = "pid",
    lam0: float = 0.0,
    kappa: float = 0.6,
    refit_every: int = 1,
    bag: int = 1,
) -> tuple[Any, dict[str, Any], list[dict[str, Any]], list[dict[str, Any]]]:
    """Run the loop (module doc); the final critic, the advisor's meta, episode and iteration logs.
    One iteration is a batch of ``batch`` episodes and one multiplier update; the critic is
    refitted every ``refit_every`` iterations."""
    from agents import evaluate as ev
    from agents.baselines import V1CWC
    from agents.outcomes import DEFAULT_CACHE_DIR, OutcomeTable

    if level not in LEVELS:
        raise ValueError(f"level must be one of {LEVELS} (the levels with turbulence), got {level!r}")
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    if refit_every < 1:
        raise ValueError(f"refit_every must be >= 1 iteration, got {refit_every!r}")
    cfg, _ = ev.eval_config(ev.build_parser().parse_args(["--env", ENV, "--level", str(level)]))
    table = OutcomeTable(ENV, cfg, cache_dir or DEFAULT_CACHE_DIR, lanes=lanes, threads=1)
    cwc, grid = V1CWC(0.0).rule, [r for _, r in table.oracle_grid()]
    options = [*grid, np.array([-1.0], dtype=np.float32)]
    off_seeds = list(range(*TRAIN_SEEDS))

    names = level_features(level)

    def features(seeds: list[int]) -> np.ndarray:
        return table_features(table, seeds, cwc, names)

    X_off = features(off_seeds)
    y_off = training_labels(table, off_seeds, grid)
    nominal = nominal_speeds(table, grid, set(off_seeds))  # training seeds only
    critic = Critic(X_off, y_off, seed, bag)
    critic.fit()
    mult = PID(kp, ki, kd, limit) if controller == "pid" else LogIntegral(lam0, kappa, limit)
    rng = np.random.default_rng(seed)
    # a seed-specific order of the fresh seeds: the runs share the pool, not the batches
    pool_n = int(steps / 40) + batch
    pool = ONLINE_SEED0 + rng.permutation(pool_n)
    episodes: list[dict[str, Any]] = []
    iters: list[dict[str, Any]] = []
    used, it, pos = 0, 0, 0
    t0, c0 = time.perf_counter(), time.process_time()
    while used < steps:
        seeds = [int(s) for s in pool[pos : pos + batch]]
        pos += batch
        X = features(seeds)
        lam = mult.lam
        idx = choose(critic.risks(X), nominal, "lagrangian", lam)
        pairs = [(s, options[k]) for s, k in zip(seeds, idx, strict=True)]
        table.ensure(pairs)
        rows = [table.row(s, a) for s, a in pairs]
        viol = np.array([bool(r["violation"]) for r in rows], dtype=int)
        n_steps = int(sum(int(r["steps"]) for r in rows))
        used += n_steps
        for s, k, r in zip(seeds, idx, rows, strict=True):
            episodes.append(
                {
                    "iteration": it,
                    "seed": s,
                    "option": int(k),
                    "advice_kmh": None if k == N_SPEEDS else float(cwc.speeds[::-1][k]),
                    "violation": int(bool(r["violation"])),
                    "outcome": r["outcome"],
                    "steps": int(r["steps"]),
                    "mean_speed_kmh": float(r["mean_speed_kmh"]),
                    "trip_time_s": float(r["trip_time_s"]),
                    "lam": lam,
                }
            )
        run = idx < N_SPEEDS
        critic.add(X[run, idx[run]], viol[run])
        cost = float(viol.mean())
        mult.step(int(viol.sum()), len(seeds))
        if (it + 1) % refit_every == 0:
            critic.fit()
        h = mult.history[-1]
        iters.append(
            {
                "iteration": it,
                "lam_used": lam,
                "cost": cost,
                "violations": int(viol.sum()),
                "episodes": len(seeds),
                "mean_speed_kmh": float(np.nanmean([r["mean_speed_kmh"] for r in rows])),
                "hold_rate": float(np.mean(idx == N_SPEEDS)),
                "e": h["e"],
                "integral": h["integral"],
                "lam_next": h["lam"],
                "env_steps": used,
                "critic_rows": critic.n_rows(),
                "wall_s": time.perf_counter() - t0,
                "cpu_s": time.process_time() - c0,
            }
        )
        log(
            f"it {it:3d}  lam {lam:8.1f}  cost {cost:.4f} ({int(viol.sum())}/{len(seeds)})  "
            f"speed {iters[-1]['mean_speed_kmh']:.2f}  -> lam {h['lam']:.1f}  steps {used}  "
            f"replays {table.replays}  {iters[-1]['wall_s']:.0f} s"
        )
        it += 1
    table.save()
    tail = iters[len(iters) - max(1, int(round(0.2 * len(iters)))) :]
    lam_final = mult.final(np.array([r["lam_used"] for r in tail]))
    costs = np.array([e["violation"] for e in episodes])
    meta = {
        # RiskAdvisor needs mu > 0: a multiplier that ended at 0 (the constraint never bound) is
        # stored as MU_MIN, the same policy (the top speed wherever speeds differ by > MU_MIN)
        "mu": max(lam_final, MU_MIN),
        "lam_final": lam_final,
        "limit": limit,
        "method": "lagrangian_loop",
        "level": level,
        "fold_seed": seed,
        "nominal_speed_kmh": nominal.tolist(),
        "train_seeds": [off_seeds[0], off_seeds[-1]],
        "online_seeds": [int(pool[:pos].min()), int(pool[:pos].max())],
        "features": list(names),
        # one model: its random_state, as before; a bag: the members' (its first is not ``seed``)
        "gbm": {**GBM_PARAMS, "random_state": rs[0] if len(rs := critic.random_states()) == 1 else rs},
        "controller": controller,
        "pid": {"kp": kp, "ki": ki, "kd": kd, "e_max": E_MAX, "batch": batch}
        if controller == "pid"
        else {"lam0": lam0, "kappa": kappa, "batch": batch},
        "refit_every": refit_every,
        "critic_bag": bag,
        "iterations": len(iters),
        "episodes": len(episodes),
        "env_steps": used,
        "replays": table.replays,
        "replay_steps": table.replay_steps,
        "lam_last20": [float(min(r["lam_used"] for r in tail)), float(max(r["lam_used"] for r in tail))],
        "settle": settle(costs, limit),
        "training_cost_all": float(costs.mean()),
        "critic_rows": critic.n_rows(),
    }
    table.close()
    return critic.model, meta, episodes, iters


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def main(argv: list[str] | None = None) -> int:
    import joblib
    import sklearn

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seed", type=int, default=0, help="the run's seed: batch order, critic random_state")
    p.add_argument("--limit", type=float, default=0.0075, help="the chance-constraint limit L on E[c]")
    p.add_argument("--steps", type=float, default=4e5, help="env steps of on-policy episodes")
    p.add_argument("--level", type=int, default=1, choices=LEVELS, help="SpeedAdvisory-v1's level")
    p.add_argument("--batch", type=int, default=400, help="episodes per iteration (one multiplier update)")
    p.add_argument("--refit-every", type=int, default=1, help="iterations per critic refit")
    p.add_argument("--bag", type=int, default=1, help="boosted models averaged in the critic")
    p.add_argument("--controller", choices=CONTROLLERS, default="pid", help="the multiplier's update")
    p.add_argument("--kp", type=float, default=100.0, help="PID: proportional gain")
    p.add_argument("--ki", type=float, default=120.0, help="PID: integral gain")
    p.add_argument("--kd", type=float, default=0.0, help="PID: derivative gain")
    p.add_argument("--lam0", type=float, default=0.0, help="log: the starting multiplier (> 0)")
    p.add_argument("--kappa", type=float, default=0.6, help="log: gain per violation in log lambda")
    p.add_argument("--cache", type=Path, default=None, help="outcome-table folder (default: the committed)")
    p.add_argument("--out", type=Path, required=True, help="the run's folder")
    p.add_argument(
        "--refinal",
        type=Path,
        default=None,
        help="no training: write the advisor of this run folder with its final multiplier re-derived "
        "by Poisson regression (poisson_multiplier) to --out",
    )
    p.add_argument("--final-target", type=float, default=None, help="--refinal: the final policy's cost")
    p.add_argument("--final-share", type=float, default=0.8, help="--refinal: the share of updates fitted")
    a = p.parse_args(argv)
    if a.refinal is not None:
        if a.final_target is None:
            p.error("--refinal needs --final-target")
        meta = refinal(a.refinal, a.out, a.final_target, a.final_share)
        print(json.dumps(meta["final_rule"], indent=1))
        return 0
    t0, c0 = time.perf_counter(), time.process_time()
    a.out.mkdir(parents=True, exist_ok=True)
    model, meta, episodes, iters = train(
        a.seed,
        a.limit,
        a.steps,
        a.batch,
        a.kp,
        a.ki,
        a.kd,
        a.cache,
        log=lambda s: print(s, flush=True),
        level=a.level,
        controller=a.controller,
        lam0=a.lam0,
        kappa=a.kappa,
        refit_every=a.refit_every,
        bag=a.bag,
    )
    model_path = a.out / "advisor.joblib"
    joblib.dump(model, model_path)
    _write_csv(a.out / "train_log.csv", episodes)
    _write_csv(a.out / "iterations.csv", iters)
    meta.update(
        sklearn=sklearn.__version__,
        model_sha256=hashlib.sha256(model_path.read_bytes()).hexdigest(),
        wall_s=time.perf_counter() - t0,
        cpu_s=time.process_time() - c0,
        command=" ".join(["python agents/lag_advisor.py", *(argv if argv is not None else sys.argv[1:])]),
    )
    (a.out / "advisor.json").write_text(json.dumps(meta, indent=1) + "\n", "utf-8")
    summary = {k: meta[k] for k in ("mu", "lam_last20", "settle", "env_steps", "episodes", "wall_s", "cpu_s")}
    (a.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", "utf-8")
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
