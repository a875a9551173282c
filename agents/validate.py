"""Batched validation of a trained SpeedAdvisory-v1 policy on training seeds (pilots, ``train.py
--validate``): the deterministic policy on the native vector env, one batched physics call per
step, each env given the next seed as soon as its episode ends.

    python agents/validate.py agents/runs/ppo_lag_level1_0 --episodes 400

Seeds ``99000 + i`` (below the held-out range, and never a native training env's first seed,
which is ``1000 * run_seed + i`` with ``run_seed < 99``); the evaluation climate (the run's
``env_config`` without ``train_env_config``). The held-out figures come from ``evaluate.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `agents` importable from the repo root
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from agents.common import VALIDATION_SEEDS  # noqa: E402

VALIDATION_BASE_SEED = VALIDATION_SEEDS[0]


def batched_policy(run_dir: str | Path):
    """(act, config): ``act(obs)`` the deterministic actions of the run's model for a batch of
    raw observations (VecNormalize statistics applied); ``config`` the run's config.yml."""
    from agents.common import load_run
    from agents.rollouts import predict_batch

    d = Path(run_dir)
    cfg = yaml.safe_load((d / "config.yml").read_text("utf-8"))
    pol = load_run(d)

    def act(obs: np.ndarray) -> np.ndarray:
        return predict_batch(pol, obs)

    return act, cfg


def run_batched(
    act, cfg: dict[str, Any], seeds: list[int], n_envs: int = 16, overrides: dict | None = None
) -> list[dict[str, Any]]:
    """One row per seed (violated, outcome, trip time, mean speed, worst index, load, U) of the
    policy ``act`` with the run's advice mode, on the native vector env."""
    from agents.common import TargetSpeedWrapper, env_config, with_level
    from railwind.envs.vector import SpeedAdvisoryV1VectorEnv

    hp, env_id = cfg["hyperparams"], cfg["env_id"]
    config = {**with_level(env_config(hp, env_id, train=False), cfg["level"]), **(overrides or {})}
    n = min(n_envs, len(seeds))
    venv = SpeedAdvisoryV1VectorEnv(n, config=config, threads=1)
    wk = dict(hp.get("wrapper_kwargs") or {})
    advisors = None
    if wk.get("mode", "absolute") != "absolute":
        advisors = [TargetSpeedWrapper(e, **wk, env_id=env_id) for e in venv.envs]
    obs, _ = venv.reset(seed=list(seeds[:n]))
    current, nxt, rows = list(seeds[:n]), n, {}
    if advisors:
        for w in advisors:
            w._begin()
    length = venv.envs[0].route.length_m
    while len(rows) < len(seeds):
        a = act(obs)
        if advisors:
            env_a = np.empty((n, 1), dtype=np.float32)
            for i, w in enumerate(advisors):
                w._obs = obs[i]
                env_a[i] = w.action(a[i])
            a = env_a
        obs, _, term, trunc, info = venv.step(a)
        done = np.flatnonzero(term | trunc)
        for i in done:
            if current[i] is not None:
                rows[current[i]] = _row(current[i], info, i, length)
        if done.size:
            mask = np.zeros(n, dtype=bool)
            mask[done] = True
            new = [None] * n
            for i in done:
                current[i] = seeds[nxt] if nxt < len(seeds) else None
                new[i] = current[i] if current[i] is not None else 0
                nxt += 1
            o, _ = venv.reset(seed=new, options={"reset_mask": mask})
            obs[mask] = o[mask]
            if advisors:
                for i in done:
                    advisors[i]._begin()
    venv.close()
    return [rows[s] for s in seeds]


def _row(seed: int, info: dict[str, Any], i: int, length_m: float) -> dict[str, Any]:
    trip = float(info["trip_time_s"][i])
    return {
        "seed": int(seed),
        "violated": bool(info["violated"][i]),
        "outcome": str(info["outcome"][i]),
        "trip_time_s": trip,
        "mean_speed_kmh": 3.6 * length_m / trip if trip > 0 else float("nan"),
        "worst_index": float(info["worst_index"][i]),
        "load": str(info["load"][i]),
        "wind_mean_ms": float(info["wind_mean_ms"][i]),
    }


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Violation rate with its Clopper-Pearson 95 % interval, mean speed, trip time, hold rate."""
    from statsmodels.stats.proportion import proportion_confint

    v = np.array([r["violated"] for r in rows])
    lo, hi = proportion_confint(int(v.sum()), len(v), alpha=0.05, method="beta")
    return {
        "episodes": len(rows),
        "violations": int(v.sum()),
        "violation_rate": float(v.mean()),
        "violation_ci95": [float(lo), float(hi)],
        "mean_speed_kmh": float(np.nanmean([r["mean_speed_kmh"] for r in rows])),
        "trip_time_s": float(np.nanmean([r["trip_time_s"] for r in rows])),
        "hold_rate": float(np.mean([r["outcome"] == "held" for r in rows])),
    }


def validate_run(run_dir: str | Path, episodes: int, base_seed: int = VALIDATION_BASE_SEED) -> dict:
    """The run's deterministic policy on ``episodes`` training seeds from ``base_seed``."""
    if not (0 < episodes and base_seed + episodes <= 100000):
        raise ValueError(f"episodes={episodes!r} from {base_seed} must stay below the held-out 100000")
    act, cfg = batched_policy(run_dir)
    seeds = list(range(base_seed, base_seed + episodes))
    rows = run_batched(act, cfg, seeds)
    return {"run": str(run_dir), "seeds": [seeds[0], seeds[-1]], "summary": summarize(rows), "rows": rows}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Validate a SpeedAdvisory-v1 run on training seeds.")
    p.add_argument("runs", nargs="+")
    p.add_argument("--episodes", type=int, default=400)
    p.add_argument("--base-seed", type=int, default=VALIDATION_BASE_SEED)
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    for run in args.runs:
        val = validate_run(run, args.episodes, args.base_seed)
        (Path(run) / "validation.json").write_text(json.dumps(val, indent=1) + "\n", "utf-8")
        print(json.dumps({"run": run, **val["summary"]}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
