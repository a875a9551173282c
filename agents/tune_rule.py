"""Fit ``tuned_rule``: the CWC rule on a level's information, margins per direction band and load.

    python agents/tune_rule.py --env railwind/SpeedAdvisory-v1 --level 1 --seeds 200

The rule (:class:`agents.baselines.TunedRule`) posts one restriction per passage, decided from
the first observation (a grid speed or the hold), so its outcome on a seed is the outcome of
that constant action. The fit therefore needs, per TRAINING seed (``reset(seed=10000 + i)``,
disjoint from the held-out seeds >= 100000 of ``evaluate.py``), the first observation and the
verdict and trip time of the constant actions the candidates post. They are replayed on
demand and cached (``agents/data/rule_outcomes_<env>_level<L>.csv``, one row per seed and
action, so a later fit reuses them): most candidates agree on most seeds (in calm wind every
one posts the top speed), so a fit costs a few replays per seed, not one per grid speed.

CMA-ES (``cma``) maximises the mean speed (route length / trip time) subject to a violation
rate <= ``--limit`` (default 0.01) on those seeds: every feasible candidate ranks above every
infeasible one, and infeasible ones rank by their violation rate. The Weibull climate is the
default (the evaluation's); ``--climate uniform`` oversamples strong winds and weights each
seed by its importance weight.

Writes ``agents/data/tuned_rule_<env>_level<L>.json`` (the margins, the information source,
the training figures, the command and the wall time), which ``evaluate.py`` loads as
``tuned_rule``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from agents.baselines import TUNED_DIR, TunedRule, env_slug, first_observation, tuned_rule_path  # noqa: E402

TRAIN_BASE_SEED = 10_000  # training seeds of the rule; evaluation seeds start at 100000
SOURCE_BY_LEVEL = {0: "mean", 1: "forecast", 2: "mean"}
FIRST_KEYS = ("wind_mean_ms", "wind_gust_ms", "forecast_ms", "direction_deg", "load")


def cache_path(env_id: str, level: int, climate: str) -> Path:
    suffix = "" if climate == "weibull" else f"_{climate}"
    return TUNED_DIR / f"rule_outcomes_{env_slug(env_id)}_level{level}{suffix}.csv"


class OutcomeCache:
    """Per (training seed, constant action): violated, trip time; per seed: the first
    observation (what the rule reads) and the importance weight. Replays on demand."""

    def __init__(self, env_id: str, level: int, climate: str, path: Path) -> None:
        import gymnasium as gym
        import pandas as pd

        self.env = gym.make(env_id, level=level, terminate_on_violation=True, wind_climate=climate)
        self.path = path
        self.rows: dict[tuple[int, str], dict[str, Any]] = {}
        self.first: dict[int, dict[str, Any]] = {}
        self.replays = 0
        if path.is_file():
            for r in pd.read_csv(path).to_dict("records"):
                r["action"] = str(r["action"])
                self.rows[(int(r["seed"]), r["action"])] = r
                self.first.setdefault(int(r["seed"]), r)

    def first_obs(self, seed: int) -> dict[str, Any]:
        if seed not in self.first:
            obs, info = self.env.reset(seed=seed)
            self.first[seed] = {
                **first_observation(obs, self.env),
                "seed": seed,
                "weight": float(info["importance_weight"]),
            }
        return self.first[seed]

    def outcome(self, seed: int, action: str) -> dict[str, Any]:
        from railwind.envs.oracle import rollout_constant

        key = (seed, action)
        if key not in self.rows:
            u = self.env.unwrapped
            a = np.array([-1.0], dtype=np.float32) if action == "hold" else u.action_for_speed(float(action))
            run = rollout_constant(u, seed, a)
            self.replays += 1
            first = self.first_obs(seed)
            self.rows[key] = {
                **{k: first[k] for k in (*FIRST_KEYS, "weight")},
                "seed": seed,
                "action": action,
                "violated": bool(run["violated"]) or run["outcome"] not in ("arrived", "held"),
                "trip_time_s": float(run["trip_time_s"]),
            }
            if self.replays % 25 == 0:
                self.save()  # the replays are the expensive part: keep them on an interrupt
        return self.rows[key]

    def save(self) -> None:
        import pandas as pd

        self.path.parent.mkdir(parents=True, exist_ok=True)
        pd.DataFrame(list(self.rows.values())).sort_values(["seed", "action"]).to_csv(self.path, index=False)


def rule_figures(rule: TunedRule, cache: OutcomeCache, seeds: list[int]) -> tuple[float, float]:
    """(weighted violation rate, weighted mean speed [km/h]) of ``rule`` on ``seeds``. A
    violating replay stops at its exceedance; its trip time is that of the same action on
    the other seeds (a constant advice's kinematics do not depend on the wind)."""
    length = float(cache.env.unwrapped.route.length_m)
    viol, trip, w = [], [], []
    for s in seeds:
        first = cache.first_obs(s)
        v = rule.decide_kmh(first)
        r = cache.outcome(s, "hold" if v is None else f"{v:g}")
        viol.append(float(r["violated"]))
        trip.append((r["action"], float(r["trip_time_s"])))
        w.append(float(first["weight"]))
    by_action: dict[str, list[float]] = {}
    for r in cache.rows.values():
        if np.isfinite(r["trip_time_s"]):
            by_action.setdefault(r["action"], []).append(float(r["trip_time_s"]))
    speed = []
    for action, t in trip:
        if not np.isfinite(t):
            t = float(np.median(by_action.get(action, [np.nan])))
        speed.append(3.6 * length / t)
    wa = np.asarray(w)
    return float(np.sum(wa * viol) / wa.sum()), float(np.nansum(wa * np.asarray(speed)) / wa.sum())


def main(argv: list[str] | None = None) -> int:
    import cma

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="railwind/SpeedAdvisory-v1")
    p.add_argument("--level", type=int, default=1)
    p.add_argument("--seeds", type=int, default=200, help=f"training seeds {TRAIN_BASE_SEED} + i")
    p.add_argument("--climate", default="weibull", choices=("weibull", "uniform"))
    p.add_argument("--source", default=None, choices=("mean", "gust", "forecast"))
    p.add_argument("--limit", type=float, default=0.01)
    p.add_argument("--x0", type=float, default=0.1)
    p.add_argument("--sigma0", type=float, default=0.3)
    p.add_argument("--popsize", type=int, default=8)
    p.add_argument("--maxiter", type=int, default=20)
    p.add_argument("--seed", type=int, default=1, help="CMA-ES seed")
    p.add_argument(
        "--max-seconds",
        type=float,
        default=None,
        help="stop after the generation that passes this wall time (keeps the best so far)",
    )
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    source = a.source or SOURCE_BY_LEVEL[a.level]
    seeds = [TRAIN_BASE_SEED + i for i in range(a.seeds)]
    cache = OutcomeCache(a.env, a.level, a.climate, cache_path(a.env, a.level, a.climate))
    t0 = time.perf_counter()

    def objective(x: np.ndarray) -> float:
        viol, speed = rule_figures(TunedRule(list(x), source), cache, seeds)
        return -speed if viol <= a.limit else 1000.0 * (1.0 + viol - a.limit)

    es = cma.CMAEvolutionStrategy(
        [a.x0] * TunedRule.N_MARGINS,
        a.sigma0,
        {"bounds": [-0.8, 2.0], "popsize": a.popsize, "maxiter": a.maxiter, "seed": a.seed, "verbose": -9},
    )
    while not es.stop() and (a.max_seconds is None or time.perf_counter() - t0 < a.max_seconds):
        xs = es.ask()
        es.tell(xs, [objective(x) for x in xs])
        cache.save()  # an interrupted fit keeps its replays
        print(
            f"iteration {es.countiter}: best {es.result.fbest:.2f}, {cache.replays} replays, "
            f"{time.perf_counter() - t0:.0f} s",
            flush=True,
        )
    best = [float(v) for v in es.result.xbest]
    viol, speed = rule_figures(TunedRule(best, source), cache, seeds)
    cache.save()
    out = {
        "env": a.env,
        "level": a.level,
        "source": source,
        "margins": best,
        "margin_layout": "[empty, abs(abs(theta) - 90) < 15 deg; empty, else; loaded, < 15; loaded, else]",
        "limit": a.limit,
        "climate": a.climate,
        "train_violation_rate": viol,
        "train_mean_speed_kmh": speed,
        "train_seeds": [seeds[0], seeds[-1]],
        "cma_evaluations": int(es.result.evaluations),
        "cma_iterations": int(es.countiter),
        "replays": len(cache.rows),
        "wall_s": round(time.perf_counter() - t0, 1),
        "command": "python agents/tune_rule.py " + " ".join(shlex.quote(x) for x in sys.argv[1:]),
    }
    dest = Path(a.out) if a.out else tuned_rule_path(a.env, a.level)
    dest.write_text(json.dumps(out, indent=1) + "\n", "utf-8")
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
