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

Vector env: SpeedAdvisory-v1 trains on its native vector env (all trains' physics in one batched
call, :func:`agents.common.make_native_vec_env`) unless ``--vec dummy`` or ``--subproc``.

Seeds: the native vector env's env i starts at ``reset(seed=1000 * seed + i)``, the DummyVecEnv's
at ``seed + i``, then each env's own stream, so training never calls ``reset(seed=s)`` with an
evaluation seed (s >= 100000, ``evaluate.py``). ``--validate N`` runs the deterministic policy on
the training seeds 99000 + i after training (``validation.json``).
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
    is_native_vec_env,
    load_hyperparams,
    make_episode_log_callback,
    make_lagrange_callback,
    make_native_vec_env,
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
    p.add_argument("--subproc", action="store_true", help="SubprocVecEnv (forkserver); implies --vec dummy")
    p.add_argument(
        "--vec",
        choices=("auto", "native", "dummy"),
        default="auto",
        help="vector env: native (SpeedAdvisory-v1's batched physics, the default there), "
        "dummy (SB3 DummyVecEnv of single envs, the default elsewhere)",
    )
    p.add_argument(
        "--validate",
        type=int,
        default=0,
        metavar="N",
        help="after training, run the deterministic policy on N training seeds (99000 + i, "
        "the evaluation climate) and write validation.json (SpeedAdvisory-v1)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=int,
        default=0,
        metavar="STEPS",
        help="save the model and its VecNormalize statistics every STEPS env steps (at the end of "
        "the rollout that crosses each multiple) in <run-dir>/checkpoints/<steps>/, each a run "
        "folder that validate.py and evaluate.py load (model selection, agents/select_checkpoint.py)",
    )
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

    native = args.vec == "native" or (args.vec == "auto" and not args.subproc and is_native_vec_env(args.env))
    if native:
        venv = make_native_vec_env(args.env, cfg, n_envs, args.seed, hp.get("wrapper_kwargs"))
    else:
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
    callbacks = [episodes, _StopFileCallback(run_dir / "STOP")] + ([lagrange] if lagrange is not None else [])
    if args.checkpoint_every > 0:
        callbacks.append(_CheckpointCallback(run_dir, args.checkpoint_every))
    callback = CallbackList(callbacks)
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
        "steps_per_cpu_s": round(model.num_timesteps / max(cpu, 1e-9), 1),
        "vec_env": "native" if native else ("subproc" if args.subproc else "dummy"),
        **_tail_summary(lag_rows, episodes.rows),
        "load_avg_1min_at_end": round(os.getloadavg()[0], 2),
    }
    (run_dir / "train_summary.json").write_text(json.dumps(summary, indent=1) + "\n", "utf-8")
    venv.close()
    if args.validate > 0:
        from agents.validate import validate_run

        val = validate_run(run_dir, args.validate)
        (run_dir / "validation.json").write_text(json.dumps(val, indent=1) + "\n", "utf-8")
        print(f"validation on {args.validate} training seeds: {val['summary']}")
    print(f"saved {run_dir} ({model.num_timesteps} steps in {wall:.0f} s, {summary['steps_per_s']} steps/s)")
    return 0


def _stop_file_callback_base():
    from stable_baselines3.common.callbacks import BaseCallback

    return BaseCallback


class _StopFileCallback(_stop_file_callback_base()):
    """Ends training at the start of the next rollout once ``path`` exists (the run then saves
    its files as at the end): a run cut short on a shared machine keeps what it learned."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path, self.stop = path, False

    def _on_rollout_start(self) -> None:
        self.stop = self.path.exists()

    def _on_step(self) -> bool:
        return not self.stop


class _CheckpointCallback(_stop_file_callback_base()):
    """Saves ``checkpoints/<steps>/`` (model.zip, vecnormalize.pkl, the run's config.yml and
    args.yml, and ``checkpoint.json``: steps, lambda) once the policy has been updated on at least
    each multiple of ``every`` env steps: at the start of the next rollout (after the update of
    the one that crossed it) and at the end of training, so the last checkpoint is the final
    model. A checkpoint is a run folder ``load_run`` reads.

    (The level-2 runs ``ppo_lag_level2_sel_*`` of docs/agents.md's sixth pass ran a first
    version that saved at the *end* of the crossing rollout, before its update: their
    checkpoint ``<k * every>`` is the policy that collected the rollout ending at ``k * every``
    steps (updated on ``k * every - 2048``), with the normalisation statistics it acted with at
    the end of that rollout; their final model is the run folder's own model.zip.)"""

    def __init__(self, run_dir: Path, every: int) -> None:
        super().__init__()
        if every <= 0:
            raise ValueError(f"every={every!r} must be positive")
        self.run_dir, self.every, self.next_at, self.saved = Path(run_dir), int(every), int(every), []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        self._maybe_save()

    def _on_training_end(self) -> None:
        self._maybe_save()

    def _maybe_save(self) -> None:
        if self.num_timesteps < self.next_at:
            return
        self.save(self.num_timesteps)
        while self.next_at <= self.num_timesteps:
            self.next_at += self.every

    def save(self, steps: int) -> Path:
        """Write the checkpoint into a hidden sibling folder, then rename it into place: a run
        killed while saving leaves no partial ``checkpoints/<steps>/`` (only a ``.<steps>.*.tmp``
        folder, which no reader lists as a checkpoint and the next save of those steps replaces)."""
        import os
        import shutil

        d = self.run_dir / "checkpoints" / f"{steps:07d}"
        tmp = d.with_name(f".{d.name}.{os.getpid()}.tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        self.model.save(tmp / "model.zip")
        norm = self.model.get_vec_normalize_env()
        if norm is not None:
            norm.save(str(tmp / "vecnormalize.pkl"))
        for f in ("config.yml", "args.yml"):
            shutil.copy(self.run_dir / f, tmp / f)
        lam = getattr(self.model, "lagrange_log", None)
        meta = {"steps": int(steps), "lambda": (lam[-1].get("lambda") if lam else None)}
        (tmp / "checkpoint.json").write_text(json.dumps(meta) + "\n", "utf-8")
        if d.exists():  # a re-run over an old run folder: the new checkpoint wins
            shutil.rmtree(d)
        os.replace(tmp, d)
        self.saved.append(d)
        return d


def _tail_summary(lag_rows: list[dict] | None, episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """The multiplier and the training cost over the last 20 % of training: lambda's range,
    the range of the windowed J_c the multiplier saw, and the importance-weighted violation
    rate of all episodes that ended in that stretch (the evaluation-climate estimate)."""
    import numpy as np

    out: dict[str, Any] = {}
    if episodes:
        t_end = episodes[-1]["timesteps"]
        tail = [e for e in episodes if e["timesteps"] > 0.8 * t_end]
        c = np.array([e["episode_cost"] for e in tail])
        w = np.array([e.get("importance_weight", 1.0) for e in tail])
        out["tail_episodes"] = len(tail)
        out["tail_cost_weighted"] = round(float(np.sum(c * w) / np.sum(w)), 5)
        out["tail_cost_unweighted"] = round(float(c.mean()), 5)
    if lag_rows:
        t_end = lag_rows[-1]["timesteps"]
        tail = [r for r in lag_rows if r["timesteps"] > 0.8 * t_end]
        lam = [r["lambda"] for r in tail]
        jc = [r["episode_cost"] for r in tail]
        out["tail_lambda_min_max_last"] = [round(min(lam), 4), round(max(lam), 4), round(lam[-1], 4)]
        out["tail_jc_min_max_mean"] = [round(min(jc), 5), round(max(jc), 5), round(float(np.mean(jc)), 5)]
    return out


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
