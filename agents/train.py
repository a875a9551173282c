"""Train an SB3 agent on a railwind environment (rl-baselines3-zoo style, thin CLI).

    python agents/train.py --algo ppo_lagrangian --seed 0
    python agents/train.py --algo sac --seed 1 --n-timesteps 30000
    python agents/train.py --algo ppo --env railwind/AdversarialWind-v0 --seed 0
    python agents/train.py --algo ppo_lag --env railwind/SpeedAdvisory-v1 --level 1 --seed 0

Algorithms: ``ppo``, ``sac`` (cost as a fixed reward penalty), ``ppo_lagrangian`` (PPO on r - lambda
c, one critic; kept for the v0 results), ``ppo_lag`` (PPO-Lagrangian with a separate cost critic,
:mod:`agents.ppo_lag`), ``sac_lag`` (SAC-Lagrangian, :mod:`agents.sac_lag`).

Hyperparameters come from ``agents/hyperparams/<algo>.yml`` keyed by env id; ``--hp key=value``
(YAML values) overrides entries. Each run writes ``agents/runs/<algo>_<seed>/`` (or
``--run-dir``): ``config.yml`` (the hyperparameters and env config used), ``args.yml``,
``command.txt``, ``model.zip``, ``vecnormalize.pkl``, ``episodes.csv`` (per training episode:
return, length, episode cost, index maxima), ``progress.csv`` (SB3 logger),
``train_summary.json`` (wall time, env-steps/s) and, for the Lagrangian algorithms,
``lagrange.csv`` (lambda and the training episode cost J_c per update).

Seeds: the run's vector env is seeded with ``seed + rank`` (then each env's own stream), so
training never calls ``reset(seed=s)`` with an evaluation seed (s >= 100000, ``evaluate.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `agents` importable from the repo root
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import yaml  # noqa: E402

from agents.common import (  # noqa: E402
    ADVERSARY_ENV,
    AGENTS_DIR,
    ALGOS,
    HARNESS_KEYS,
    SPEED_ENV,
    algo_class,
    apply_env_overrides,
    cost_penalty_vec_env,
    env_config,
    load_hyperparams,
    make_episode_log_callback,
    make_lagrange_callback,
    make_vec_env,
    with_level,
)


def parse_overrides(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"--hp expects key=value, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description="Train an SB3 agent on a railwind environment.")
    p.add_argument("--algo", choices=ALGOS, required=True)
    p.add_argument("--env", default=SPEED_ENV, help="env id (a key of the hyperparameter file)")
    p.add_argument("--level", type=int, default=None, help="the env's level (SpeedAdvisory-v1: 0, 1, 2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-timesteps", type=int, default=None, help="override n_timesteps")
    p.add_argument("--n-envs", type=int, default=None, help="override n_envs")
    p.add_argument("--hyperparams", default=None, help="YAML file (default hyperparams/<algo>.yml)")
    p.add_argument(
        "--hp",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override hyperparameters (values parsed as YAML)",
    )
    p.add_argument(
        "--env-config",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override env config keys (YAML values), e.g. time_limit_s=10",
    )
    p.add_argument(
        "--run-dir",
        default=None,
        help="default agents/runs/<algo>_<seed> (<algo>_adversary_<seed> for the adversary)",
    )
    p.add_argument("--subproc", action="store_true", help="SubprocVecEnv (forkserver)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (1: runs share the CPU)")
    p.add_argument("--quiet", action="store_true")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import torch
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(args.threads)
    hp = load_hyperparams(args.algo, args.env, args.hyperparams)
    hp.update(parse_overrides(args.hp))
    if args.n_timesteps is not None:
        hp["n_timesteps"] = args.n_timesteps
    if args.n_envs is not None:
        hp["n_envs"] = args.n_envs
    n_timesteps = int(hp["n_timesteps"])
    n_envs = int(hp.get("n_envs", 1))
    if n_timesteps <= 0 or n_envs <= 0:
        raise SystemExit(f"n_timesteps={n_timesteps} and n_envs={n_envs} must be positive")
    level = args.level if args.level is not None else hp.get("level")
    cfg = with_level(env_config(hp, args.env, train=True), level)
    cfg = apply_env_overrides(cfg, parse_overrides(args.env_config), args.env)
    tag = "_adversary" if args.env == ADVERSARY_ENV else ""
    lv = "" if level is None else f"_level{level}"
    name = f"{args.algo}{tag}{lv}_{args.seed}"
    run_dir = Path(args.run_dir) if args.run_dir else AGENTS_DIR / "runs" / name
    run_dir.mkdir(parents=True, exist_ok=True)

    # what was run, next to what it produced (zoo habit): the resolved config and the command
    (run_dir / "config.yml").write_text(
        yaml.safe_dump(
            {"env_id": args.env, "level": level, "hyperparams": hp, "env_config": cfg}, sort_keys=False
        ),
        "utf-8",
    )
    (run_dir / "args.yml").write_text(yaml.safe_dump(vars(args), sort_keys=False), "utf-8")
    cmd = argv if argv is not None else sys.argv[1:]
    (run_dir / "command.txt").write_text(
        "python agents/train.py " + " ".join(shlex.quote(a) for a in cmd) + "\n", "utf-8"
    )

    venv = make_vec_env(
        args.env,
        cfg,
        n_envs,
        args.seed,
        hp.get("wrapper_kwargs"),
        args.subproc,
        chance_cost=bool(hp.get("chance_cost", False)),
    )
    penalty = None
    if args.algo == "ppo_lagrangian":
        penalty = venv = cost_penalty_vec_env(venv)
    norm = dict(hp.get("normalize") or {})
    if norm:
        venv = VecNormalize(venv, **norm)
    kwargs = {k: v for k, v in hp.items() if k not in HARNESS_KEYS}
    if args.algo in ("ppo_lag", "sac_lag"):
        kwargs["lagrangian"] = dict(hp.get("lagrangian") or {})
    cls = algo_class(args.algo)
    model = cls(hp.get("policy", "MlpPolicy"), venv, seed=args.seed, verbose=0, device="cpu", **kwargs)
    model.set_logger(configure(str(run_dir), ["csv"] + ([] if args.quiet else ["stdout"])))
    from stable_baselines3.common.callbacks import CallbackList

    episodes = make_episode_log_callback()
    lagrange = None
    if penalty is not None:
        lagrange = make_lagrange_callback(penalty, **dict(hp.get("lagrangian") or {}))
    callback = CallbackList([episodes] + ([lagrange] if lagrange is not None else []))
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=n_timesteps, callback=callback, progress_bar=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    model.save(run_dir / "model.zip")
    if isinstance(venv, VecNormalize):
        venv.save(str(run_dir / "vecnormalize.pkl"))
    _write_csv(run_dir / "episodes.csv", episodes.rows)
    lag_rows = lagrange.history if lagrange is not None else getattr(model, "lagrange_log", None)
    if lag_rows is not None:
        _write_csv(run_dir / "lagrange.csv", lag_rows)
    summary = {
        "algo": args.algo,
        "env": args.env,
        "level": level,
        "seed": args.seed,
        "n_timesteps": int(model.num_timesteps),
        "episodes": len(episodes.rows),
        "wall_s": round(wall, 1),
        "cpu_s": round(cpu, 1),
        "steps_per_s": round(model.num_timesteps / wall, 1),
        "load_avg_1min_at_end": round(os.getloadavg()[0], 2),
    }
    (run_dir / "train_summary.json").write_text(json.dumps(summary, indent=1) + "\n", "utf-8")
    venv.close()
    print(f"saved {run_dir} ({model.num_timesteps} steps in {wall:.0f} s, {summary['steps_per_s']} steps/s)")
    return 0


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    import csv

    with path.open("w", newline="", encoding="utf-8") as f:
        if not rows:
            return
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    raise SystemExit(main())
