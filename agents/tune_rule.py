"""Fit ``tuned_rule``: the CWC rule on a level's information, margins per direction band and load.

    python agents/tune_rule.py table --env railwind/SpeedAdvisory-v1 --level 1 --seeds 300
    python agents/tune_rule.py fit --env railwind/SpeedAdvisory-v1 --level 1

The rule (:class:`agents.baselines.TunedRule`) posts one restriction per passage, decided from
the first observation (a grid speed or the hold), so its outcome on a seed is the outcome of
that constant action. ``table`` therefore replays every TRAINING seed (``reset(seed=10000 +
i)``, disjoint from the held-out seeds >= 100000 of ``evaluate.py``) once at each grid speed and
with the hold, and stores the verdicts and trip times beside the first observation
(``agents/data/rule_table_<env>_level<L>.csv``). ``fit`` then runs CMA-ES (``cma``) on that
table, which costs microseconds per candidate: maximise the mean speed (route length / trip
time) subject to a violation rate <= ``--limit`` (default 0.01). Both are importance-weighted
when the table was made on the oversampling ``uniform`` climate (the default here), so the
figures are the Weibull climate's with more strong-wind episodes behind them.

Writes ``agents/data/tuned_rule_<env>_level<L>.json`` (the margins, the information source,
the training figures, the command and the wall time), which ``evaluate.py`` loads as
``tuned_rule``.
"""

from __future__ import annotations

import argparse
import json
import math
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


def table_path(env_id: str, level: int) -> Path:
    return TUNED_DIR / f"rule_table_{env_slug(env_id)}_level{level}.csv"


def _table_rows(args: tuple[str, int, list[int], dict[str, Any]]) -> list[dict[str, Any]]:
    """Replay each seed at every grid speed and with the hold (one worker's share)."""
    import gymnasium as gym
    from railwind.envs.oracle import rollout_constant

    import railwind.envs  # noqa: F401

    env_id, level, seeds, kw = args
    env = gym.make(env_id, level=level, terminate_on_violation=True, **kw)
    u = env.unwrapped
    rows = []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        row: dict[str, Any] = {
            "seed": seed,
            "weight": float(info["importance_weight"]),
            "wind_mean_true_ms": float(info["wind_mean_ms"]),
        }
        row.update(first_observation(obs, env))
        actions = {f"{v:g}": u.action_for_speed(float(v)) for v in u.speed_grid_kmh}
        actions["hold"] = np.array([-1.0], dtype=np.float32)
        for name, a in actions.items():
            run = rollout_constant(u, seed, a)
            row[f"viol_{name}"] = bool(run["violated"]) or run["outcome"] not in ("arrived", "held")
            row[f"trip_{name}"] = float(run["trip_time_s"])
        rows.append(row)
    env.close()
    return rows


def cmd_table(a: argparse.Namespace) -> int:
    import pandas as pd

    seeds = [TRAIN_BASE_SEED + i for i in range(a.seeds)]
    kw = {"wind_climate": a.climate}
    blocks = [seeds[i :: a.workers] for i in range(a.workers)]
    t0 = time.perf_counter()
    if a.workers > 1:
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_context

        with ProcessPoolExecutor(a.workers, mp_context=get_context("forkserver")) as ex:
            parts = list(ex.map(_table_rows, [(a.env, a.level, b, kw) for b in blocks]))
    else:
        parts = [_table_rows((a.env, a.level, seeds, kw))]
    df = pd.DataFrame([r for p in parts for r in p]).sort_values("seed")
    out = Path(a.out) if a.out else table_path(a.env, a.level)
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    wall = time.perf_counter() - t0
    meta = {
        "command": "python agents/tune_rule.py " + " ".join(shlex.quote(x) for x in sys.argv[1:]),
        "wall_s": round(wall, 1),
        "seeds": [seeds[0], seeds[-1]],
        "climate": a.climate,
    }
    out.with_suffix(".json").write_text(json.dumps(meta, indent=1) + "\n", "utf-8")
    print(f"wrote {out}: {len(df)} seeds x {sum(c.startswith('viol_') for c in df)} actions in {wall:.0f} s")
    return 0


def rule_outcomes(rule: TunedRule, df, route_length_m: float) -> tuple[float, float]:
    """(weighted violation rate, weighted mean speed [km/h]) of ``rule`` on a rule table."""
    viol = np.empty(len(df))
    speed = np.empty(len(df))
    for i, r in enumerate(df.to_dict("records")):
        v = rule.decide_kmh(r)
        name = "hold" if v is None else f"{v:g}"
        viol[i] = r[f"viol_{name}"]
        trip = r[f"trip_{name}"]
        if not math.isfinite(trip):  # a violating replay stopped early: same speed, another seed
            trip = float(np.nanmedian(df[f"trip_{name}"]))
        speed[i] = 3.6 * route_length_m / trip
    w = df["weight"].to_numpy(float)
    return float(np.sum(w * viol) / np.sum(w)), float(np.sum(w * speed) / np.sum(w))


def cmd_fit(a: argparse.Namespace) -> int:
    import cma
    import gymnasium as gym
    import pandas as pd

    import railwind.envs  # noqa: F401

    path = Path(a.table) if a.table else table_path(a.env, a.level)
    df = pd.read_csv(path)
    env = gym.make(a.env, level=a.level)
    length = float(env.unwrapped.route.length_m)
    env.close()
    source = a.source or SOURCE_BY_LEVEL[a.level]

    def objective(x: np.ndarray) -> float:
        viol, speed = rule_outcomes(TunedRule(list(x), source), df, length)
        # every feasible candidate ranks above every infeasible one; among those, by violations
        return -speed if viol <= a.limit else 1000.0 * (1.0 + viol - a.limit)

    t0 = time.perf_counter()
    es = cma.CMAEvolutionStrategy(
        [a.x0] * TunedRule.N_MARGINS,
        a.sigma0,
        {"bounds": [-0.8, 2.0], "popsize": a.popsize, "maxiter": a.maxiter, "seed": a.seed, "verbose": -9},
    )
    es.optimize(objective)
    best = [float(v) for v in es.result.xbest]
    viol, speed = rule_outcomes(TunedRule(best, source), df, length)
    out = {
        "env": a.env,
        "level": a.level,
        "source": source,
        "margins": best,
        "margin_layout": "[empty |theta|-90<15, empty else, loaded |theta|-90<15, loaded else]",
        "limit": a.limit,
        "train_violation_rate": viol,
        "train_mean_speed_kmh": speed,
        "train_seeds": [int(df["seed"].min()), int(df["seed"].max())],
        "train_episodes": len(df),
        "rule_table": path.name,
        "cma_evaluations": int(es.result.evaluations),
        "wall_s": round(time.perf_counter() - t0, 1),
        "command": "python agents/tune_rule.py " + " ".join(shlex.quote(x) for x in sys.argv[1:]),
    }
    dest = Path(a.out) if a.out else tuned_rule_path(a.env, a.level)
    dest.write_text(json.dumps(out, indent=1) + "\n", "utf-8")
    print(json.dumps(out, indent=1))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    for name in ("table", "fit"):
        s = sub.add_parser(name)
        s.add_argument("--env", default="railwind/SpeedAdvisory-v1")
        s.add_argument("--level", type=int, default=1)
        s.add_argument("--out", default=None)
    t = sub.choices["table"]
    t.add_argument("--seeds", type=int, default=300, help=f"training seeds {TRAIN_BASE_SEED} + i")
    t.add_argument("--climate", default="uniform", choices=("uniform", "weibull"))
    t.add_argument("--workers", type=int, default=2)
    f = sub.choices["fit"]
    f.add_argument("--table", default=None)
    f.add_argument("--source", default=None, choices=("mean", "gust", "forecast"))
    f.add_argument("--limit", type=float, default=0.01)
    f.add_argument("--x0", type=float, default=0.1)
    f.add_argument("--sigma0", type=float, default=0.3)
    f.add_argument("--popsize", type=int, default=12)
    f.add_argument("--maxiter", type=int, default=80)
    f.add_argument("--seed", type=int, default=1)
    a = p.parse_args(argv)
    return cmd_table(a) if a.cmd == "table" else cmd_fit(a)


if __name__ == "__main__":
    raise SystemExit(main())
