"""Evaluate trained agents and baselines on held-out, paired seeds, in one harness (thin CLI).

    python agents/evaluate.py --env railwind/SpeedAdvisory-v1 --level 1 \\
        --policies line_speed fixed_60 cwc cwc_m0.3 tuned_rule hold_always oracle \\
        agents/models/advisor_v1_level1 --episodes 2000 --json --out agents/results/v1_level1
    python agents/evaluate.py --policies line_speed fixed:60 cwc agents/runs/ppo_lagrangian_0 \\
        --episodes 100 --out agents/results/speed            # v0, as before
    python agents/evaluate.py --env railwind/AdversarialWind-v0 \\
        --policies random_gust agents/runs/ppo_adversary_0 --episodes 100 --out agents/results/adv

Policies: the rule names of :mod:`agents.baselines` (``line_speed``, ``fixed_<km/h>``, ``cwc``,
``cwc_m<margin>``, ``tuned_rule``, ``hold_always``, ``oracle``), ``random_gust`` (adversary env),
a run/model folder written by ``train.py`` (model.zip + vecnormalize.pkl), given by its path, or
the folder of a latched learned advisor (``agents/lag_advisor.py``: advisor.json + advisor.joblib,
the same as ``risk:<folder>``; it must have been fitted at the evaluated level).

**Engines** (``--engine``; SpeedAdvisory-v1). ``auto`` (default): the latched rules and the
oracle are lookups in the outcome table of constant advice (:mod:`agents.outcomes`, replayed
lazily in batches and cached under ``--outcome-cache``), and model folders run ``--lanes``
episodes at once with one batched kernel call per control step (:mod:`agents.rollouts`); both
give the rows of the per-episode path bit for bit (``tests/agents/test_outcomes.py``).
``episode``: every policy episode by episode on the scalar kernel (``--workers`` processes),
as before; other envs, ``random_gust`` and ``--record`` always take this path.

**Seeds.** Every policy meets the same episodes: episode i is ``reset(seed=base_seed + i)``.
Held-out seeds are ``>= 100000`` (default base seed 100000); training uses seeds below that
(the training vector envs are seeded with the run's seed + rank, ``agents/tune_rule.py`` fits
on ``reset(seed=10000 + i)``), and a request for evaluation seeds below 100000 is refused
unless ``--allow-training-seeds``.

Writes to ``--out``: ``episodes.csv`` (one row per policy and episode), ``summary.csv`` and
``summary.md`` (one row per policy: violation rate with its Clopper-Pearson 95 % interval,
mean speed, trip time, hold rate; and per group of training seeds the interval across seeds),
``by_wind.csv`` (per wind bin), ``stats.json`` (everything, with McNemar's test and the paired
bootstrap CIs of each policy against ``--reference``), ``figures/pareto.png``. With ``--json``
the last thing printed is a JSON list, one object per policy: ``policy``, ``episodes``,
``violation_rate``, ``violation_ci95``, ``mean_speed_kmh``, ``trip_time_s``, ``hold_rate``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `agents` importable from the repo root
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from agents.common import (  # noqa: E402
    ADVERSARY_ENV,
    INDEX_KEYS,
    SPEED_ENV,
    RandomGustPolicy,
    apply_env_overrides,
    env_config,
    is_speed_env,
    load_hyperparams,
    load_run,
    with_level,
)
from agents.report import (  # noqa: E402
    VIOLATION_LIMIT,
    group_of,
    policy_label,
    write_report,
)
from agents.train import parse_overrides  # noqa: E402

BASE_SEED = 100_000
HELD_OUT_MIN_SEED = 100_000  # evaluation seeds start here; training seeds stay below
_POLICY_CACHE: dict[tuple[str, str, Any], Any] = {}


def is_advisor_spec(spec: str) -> bool:
    """A folder of a latched learned advisor (``agents/lag_advisor.py``: ``advisor.json`` and its
    ``.joblib``), loaded as the ``risk:<folder>`` rule."""
    return (Path(spec) / "advisor.json").is_file()


def is_model_spec(spec: str) -> bool:
    """A run folder of ``train.py`` (a policy network)."""
    return Path(spec).is_dir() and not is_advisor_spec(spec)


def build_policy(spec: str, env_id: str, level: int | None, episode_seed: int = 0):
    """The policy ``spec`` names (a rule, ``random_gust`` or a model folder)."""
    from agents.baselines import build_rule

    if spec == "random_gust":
        return RandomGustPolicy(episode_seed)
    if is_model_spec(spec):
        return load_run(spec)
    if is_advisor_spec(spec):
        return build_rule(f"risk:{spec}", env_id=env_id, level=level)
    return build_rule(spec, env_id=env_id, level=level)


def _cached_policy(spec: str, env_id: str, level: int | None):
    key = (spec, env_id, level)
    if key not in _POLICY_CACHE:  # one load per worker process, not per chunk
        _POLICY_CACHE[key] = build_policy(spec, env_id, level)
    return _POLICY_CACHE[key]


def wrapper_kwargs_for(spec: str, default: dict[str, Any] | None) -> dict[str, Any] | None:
    """A model acts through the action wrapper it was trained with (absolute or residual);
    the rules through the harness' default (absolute)."""
    if not is_model_spec(spec):
        return default
    import yaml

    cfg = yaml.safe_load((Path(spec) / "config.yml").read_text("utf-8"))
    return cfg.get("hyperparams", {}).get("wrapper_kwargs", default)


def run_episodes(
    spec: str,
    env_id: str,
    level: int | None,
    config: dict[str, Any],
    wrapper_kwargs: dict[str, Any] | None,
    seeds: list[int],
    record: str | None = None,
) -> list[dict[str, Any]]:
    """Run ``spec`` for one episode per seed; one summary row per episode."""
    import torch

    from agents.common import make_env

    torch.set_num_threads(1)
    env = make_env(env_id, config, wrapper_kwargs_for(spec, wrapper_kwargs), monitor=False)
    if record:
        from railwind.telemetry import RecordRerun

        env = RecordRerun(
            env, record, episode_trigger=lambda e: e == 0, name_prefix=policy_label(spec).replace(":", "_")
        )
    policy = None if spec == "random_gust" else _cached_policy(spec, env_id, level)
    if hasattr(policy, "check_env"):
        policy.check_env(env)
    if hasattr(policy, "configure"):
        policy.configure(config)
    rows = []
    for seed in seeds:
        if spec == "random_gust":
            policy = RandomGustPolicy(seed)
        obs, info = env.reset(seed=seed)
        if hasattr(policy, "begin_episode"):
            policy.begin_episode(seed, env)
        ret, steps, held = 0.0, 0, False
        worst_start = max(info[k] for k in INDEX_KEYS)
        while True:
            obs, r, term, trunc, info = env.step(policy(obs, env))
            ret += float(r)
            steps += 1
            if term or trunc:
                break
        rows.append(_episode_row(spec, seed, ret, steps, held, worst_start, info, _route_length(env)))
    env.close()
    return rows


def _route_length(env) -> float:
    route = getattr(env.unwrapped, "route", None)  # the adversary's train env has it inside
    return float(route.length_m) if route is not None else math.nan


def lane_row(spec: str, seed: int, summary: dict[str, Any], route_length_m: float) -> dict[str, Any]:
    """:func:`_episode_row` of an episode run on the batched lanes (the summary that
    :class:`agents.rollouts.LaneRunner` hands over: ``ret``, ``steps``, ``worst_start``,
    ``info``)."""
    return _episode_row(
        spec,
        seed,
        summary["ret"],
        summary["steps"],
        False,
        summary["worst_start"],
        summary["info"],
        route_length_m,
    )


def _episode_row(
    spec: str,
    seed: int,
    ret: float,
    steps: int,
    held: bool,
    worst_start: float,
    info: dict[str, Any],
    route_length_m: float,
) -> dict[str, Any]:
    """The episode's summary. Trip time: v1's ``info["trip_time_s"]`` (a hold's includes its
    delay), v0's time at the route end; NaN for an episode that did not finish (or hold).
    Mean speed: route length / trip time where there is one (so a hold counts with its delay),
    else distance / time run."""
    maxima = {f"max_{k}": float(info[f"max_{k}"]) for k in INDEX_KEYS}
    worst = max(maxima.values())
    outcome = str(info["outcome"])
    if outcome in ("arrived", "held"):  # v1: its trip time (a hold's with its delay)
        trip = float(info["trip_time_s"])
    else:  # v0's end of route; any other outcome did not finish (v1's trip_time_s is the time so far)
        trip = float(info["t_s"]) if outcome == "end_of_route" else math.nan
    held = held or outcome == "held"
    if math.isfinite(trip) and trip > 0.0:
        speed = 3.6 * route_length_m / trip
    else:
        speed = 3.6 * float(info["s_m"]) / max(float(info["t_s"]), 1e-9)
    violated = bool(info.get("violated", worst >= VIOLATION_LIMIT)) or worst >= VIOLATION_LIMIT
    label = policy_label(spec)
    return {
        "policy": label,
        "group": group_of(label),
        "seed": seed,
        "return": ret,
        "steps": steps,
        "outcome": outcome,
        "trip_time_s": trip,
        "mean_speed_kmh": speed,
        "episode_cost": float(info["episode_cost"]),
        "violation": violated,
        "held": held,
        "worst_index": worst,
        "worst_index_at_start": worst_start,
        "wind_mean_ms": float(info.get("wind_mean_ms", math.nan)),
        "load": str(info.get("load", "")),
        "weight": float(info.get("importance_weight", 1.0)),
        **maxima,
    }


def fast_rows(
    args: argparse.Namespace, cfg: dict[str, Any], wk: dict[str, Any] | None, seeds: list[int]
) -> tuple[list[dict[str, Any]], list[str]]:
    """The rows of the policies the fast engines serve (``--engine auto`` on v1, module doc):
    latched rules and the oracle from the outcome table, models by batched rollouts. Returns
    them and the specs left for the per-episode path."""
    from agents.baselines import _is_v1
    from agents.outcomes import DEFAULT_CACHE_DIR, OutcomeTable, is_latched
    from agents.rollouts import LaneRunner, batch_actor, run_model

    if args.engine == "episode" or not _is_v1(args.env) or args.record:
        return [], list(args.policies)
    # the default folder keeps the tables of the standard configs; a run with --env-config
    # overrides (a smoke test, a study) keeps its table in memory unless given a folder
    cache = args.outcome_cache or (None if args.env_config else DEFAULT_CACHE_DIR)
    cache = None if str(cache).lower() == "none" else cache
    rows: list[dict[str, Any]] = []
    rest: list[str] = []
    latched: list[tuple[str, Any]] = []
    table, runner = None, None
    for spec in args.policies:
        policy = None if spec == "random_gust" else _cached_policy(spec, args.env, args.level)
        if policy is not None and is_latched(policy):
            if hasattr(policy, "configure"):
                policy.configure(cfg)
            latched.append((spec, policy))
        elif is_model_spec(spec):
            import torch

            torch.set_num_threads(1)
            runner = runner or LaneRunner(args.env, cfg, lanes=args.lanes, threads=args.threads)
            policy.check_env(runner.made[0])
            try:
                actor = batch_actor(policy, runner, wrapper_kwargs_for(spec, wk), args.predict)
            except ValueError as e:  # a wrapper mode the lanes cannot drive: episode by episode
                print(f"{spec}: per-episode path ({e})", file=sys.stderr)
                rest.append(spec)
                continue
            base = base_passages(spec, wrapper_kwargs_for(spec, wk), args, cfg, cache, seeds)
            lanes = [s for s in seeds if s not in base]
            out = run_model(policy, runner, lanes, None, actor=actor) if lanes else {}
            length = runner.route_length_m
            for s in seeds:
                if s in base:
                    rows.append(base[s])
                    continue
                rows.append(lane_row(spec, s, out[s], length))
            if base:
                print(
                    f"{spec}: {len(base)} episodes from the outcome table, {len(lanes)} on the lanes",
                    file=sys.stderr,
                )
        elif getattr(policy, "stepwise", False):  # a rule that decides during the episode
            rows += stepwise_rows(args, cfg, cache, spec, policy, seeds)
        else:
            rest.append(spec)
    if latched:  # all rules' replays in one batch, then the oracle's search
        table = OutcomeTable(args.env, cfg, cache, lanes=args.lanes, threads=args.threads)
        rows += table.rows_for(latched, seeds)
    if table is not None:
        print(
            f"outcome table: {table.replays} replays ({table.replay_steps} env steps) in "
            f"{table.replay_s:.1f} s; {len(table.rows)} rows in {table.path}",
            file=sys.stderr,
        )
        table.close()
    if runner is not None:
        runner.close()
    return rows, rest


def base_passages(
    spec: str,
    wk: dict[str, Any] | None,
    args: argparse.Namespace,
    cfg: dict[str, Any],
    cache: Any,
    seeds: list[int],
) -> dict[int, dict[str, Any]]:
    """A ``residual_staged`` model without speed residual (``residual_scale`` 0) on the passages
    its staged rule does not defer: the action it sends is the rule's constant one at every step
    (V = V_rule (1 + 0 a_v), the hold output unused), so the episode is the outcome table's row of
    that action (``tests/agents/test_staged.py`` checks it against the lanes). Empty for any
    other model."""
    from agents.baselines import build_rule

    wk = dict(wk or {})
    if wk.get("mode") != "residual_staged" or float(wk.get("residual_scale", 0.3)) != 0.0:
        return {}
    rule = build_rule(str(wk["residual_rule"]), env_id=args.env, level=args.level)
    if not hasattr(rule, "constant_action"):
        return {}
    return _constant_rows(args, cfg, cache, spec, rule, seeds)


def _constant_rows(
    args: argparse.Namespace, cfg: dict[str, Any], cache: Any, spec: str, policy: Any, seeds: list[int]
) -> dict[int, dict[str, Any]]:
    """The outcome-table rows (labelled ``spec``) of the seeds on which ``policy`` posts one
    constant action from the first observation (``policy.constant_action``)."""
    from agents.outcomes import ROW_KEYS, OutcomeTable
    from agents.report import group_of, policy_label

    table = OutcomeTable(args.env, cfg, cache, lanes=args.lanes, threads=args.threads)
    const = {}
    for s, obs in table.first_obs(seeds).items():
        a = policy.constant_action(obs, table.env)
        if a is not None:
            const[s] = np.asarray(a, dtype=np.float32).reshape(1)
    table.ensure(const.items())
    label = policy_label(spec)
    rows = {
        s: {
            "policy": label,
            "group": group_of(label),
            "seed": int(s),
            **{k: table.row(s, a)[k] for k in ROW_KEYS},
        }
        for s, a in const.items()
    }
    table.close()
    return rows


def stepwise_rows(
    args: argparse.Namespace, cfg: dict[str, Any], cache: Any, spec: str, policy: Any, seeds: list[int]
) -> list[dict[str, Any]]:
    """Rows of a rule that decides during the episode (``staged_rule``): where it posts one
    constant action from the first observation (``policy.constant_action``), the outcome
    table's row of that action (the same episode); the other seeds on the lanes."""
    from agents.rollouts import LaneRunner, run_rule

    rows = _constant_rows(args, cfg, cache, spec, policy, seeds) if hasattr(policy, "constant_action") else {}
    rest = [s for s in seeds if s not in rows]
    if rest:
        runner = LaneRunner(args.env, cfg, lanes=args.lanes, threads=args.threads)
        out = run_rule(policy, runner, rest)
        for s in rest:
            rows[s] = lane_row(spec, s, out[s], runner.route_length_m)
        runner.close()
    print(
        f"{spec}: {len(seeds) - len(rest)} episodes from the outcome table, {len(rest)} on the lanes",
        file=sys.stderr,
    )
    return [rows[s] for s in seeds]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description="Evaluate agents and baselines on held-out, paired seeds.")
    p.add_argument("--policies", nargs="+", default=[])
    p.add_argument(
        "--merge",
        nargs="+",
        default=[],
        metavar="DIR",
        help="summarise the episodes.csv of earlier evaluations instead of running",
    )
    p.add_argument("--env", default=SPEED_ENV, help="env id (a key of the hyperparameter file)")
    p.add_argument("--level", type=int, default=None, help="the env's level (SpeedAdvisory-v1: 0, 1, 2)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--base-seed", type=int, default=BASE_SEED)
    p.add_argument(
        "--allow-training-seeds",
        action="store_true",
        help=f"allow evaluation seeds below {HELD_OUT_MIN_SEED} (they overlap training)",
    )
    p.add_argument(
        "--hyperparams",
        default=None,
        help="env config from this YAML (default: "
        "ppo_lag.yml, else ppo_lagrangian.yml, for the speed envs; ppo.yml for the adversary)",
    )
    p.add_argument(
        "--env-config",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="override env config keys (YAML values), e.g. time_limit_s=10",
    )
    p.add_argument(
        "--reference",
        default=None,
        help="policy the paired tests compare against "
        "(default: tuned_rule if evaluated, else the first rule)",
    )
    p.add_argument("--workers", type=int, default=2, help="processes (forkserver); 1: in-process")
    p.add_argument(
        "--engine",
        default="auto",
        choices=("auto", "episode"),
        help="auto: outcome table for latched rules and the oracle, batched rollouts for models "
        "(SpeedAdvisory-v1); episode: every policy episode by episode",
    )
    p.add_argument("--lanes", type=int, default=16, help="episodes stepped together (engine auto)")
    p.add_argument("--threads", type=int, default=2, help="batched-kernel threads (engine auto)")
    p.add_argument(
        "--predict",
        default="row",
        choices=("row", "batch"),
        help="models: row = the per-episode call per lane (bit-identical), batch = one "
        "model.predict on the stacked observations (equal to a float32 ulp)",
    )
    p.add_argument(
        "--outcome-cache",
        default=None,
        metavar="DIR",
        help="folder of the outcome tables (default agents/data/outcomes, or in memory with "
        "--env-config overrides); 'none': in memory",
    )
    p.add_argument("--out", default="agents/results/eval")
    p.add_argument("--json", action="store_true", help="print a JSON list of per-policy results last")
    p.add_argument(
        "--curves",
        nargs="+",
        default=[],
        metavar="RUN_DIR",
        help="also plot the training curves (episode cost, lambda) of these runs",
    )
    p.add_argument("--record", default=None, help="folder: rerun recording of each policy's first episode")
    p.add_argument("--no-plots", action="store_true")
    return p


def eval_config(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The env config every policy meets (the hyperparameter entry's ``env_config``, never its
    ``train_env_config``; no cost in the reward) and the default action-wrapper kwargs."""
    if args.env == ADVERSARY_ENV:
        hp = load_hyperparams("ppo", args.env, args.hyperparams)
    else:
        hp = None
        for algo in ("ppo_lag", "ppo_lagrangian"):
            try:
                hp = load_hyperparams(algo, args.env, args.hyperparams)
                break
            except KeyError:
                continue
        if hp is None:
            raise SystemExit(
                f"no hyperparameter entry for env {args.env!r} in ppo_lag.yml or "
                "ppo_lagrangian.yml (give --hyperparams)"
            )
    cfg = env_config(hp, args.env)
    if is_speed_env(args.env):
        cfg["reward_cost_weight"] = 0.0
        wk = dict(hp.get("wrapper_kwargs") or {})
        wk = {k: v for k, v in wk.items() if k == "min_speed_kmh"}  # rules act in absolute mode
    else:
        wk = None
    cfg = with_level(cfg, args.level)
    cfg = apply_env_overrides(cfg, parse_overrides(args.env_config), args.env)
    return cfg, wk


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import pandas as pd

    if bool(args.policies) == bool(args.merge):
        raise SystemExit("give either --policies (run episodes) or --merge (summarise earlier runs)")
    if args.merge:
        frame = pd.concat([pd.read_csv(Path(d) / "episodes.csv") for d in args.merge], ignore_index=True)
        return write_report(frame, Path(args.out), args, argv, wall=0.0)
    if args.episodes <= 0:
        raise SystemExit(f"--episodes must be positive, got {args.episodes}")
    if args.base_seed < HELD_OUT_MIN_SEED and not args.allow_training_seeds:
        raise SystemExit(
            f"--base-seed {args.base_seed} is below {HELD_OUT_MIN_SEED}: those seeds are "
            "training seeds (pass --allow-training-seeds to evaluate on them anyway)"
        )
    cfg, wk = eval_config(args)
    for spec in args.policies:  # fail before any work on a bad spec
        if spec != "random_gust":
            build_policy(spec, args.env, args.level)
    seeds = [args.base_seed + i for i in range(args.episodes)]
    t0 = time.perf_counter()
    rows, rest = fast_rows(args, cfg, wk, seeds)
    n_chunks = max(1, min(args.workers * 2, args.episodes))
    chunks = [seeds[i::n_chunks] for i in range(n_chunks)]
    jobs = [(spec, chunk) for spec in rest for chunk in chunks if chunk]
    if args.record:
        for spec in rest:
            rows += run_episodes(spec, args.env, args.level, cfg, wk, seeds[:1], args.record)
        jobs = [(spec, [s for s in chunk if s != seeds[0]]) for spec, chunk in jobs]
        jobs = [j for j in jobs if j[1]]
    if args.workers > 1 and len(jobs) > 1:
        # forkserver, not fork: numba's OpenMP layer does not survive a fork
        with ProcessPoolExecutor(args.workers, mp_context=get_context("forkserver")) as ex:
            futs = [
                ex.submit(run_episodes, spec, args.env, args.level, cfg, wk, chunk) for spec, chunk in jobs
            ]
            for f in futs:
                rows += f.result()
    else:
        for spec, chunk in jobs:
            rows += run_episodes(spec, args.env, args.level, cfg, wk, chunk)
    wall = time.perf_counter() - t0
    order = {policy_label(s): i for i, s in enumerate(args.policies)}
    frame = pd.DataFrame(rows).sort_values(
        ["policy", "seed"], key=lambda c: c.map(order) if c.name == "policy" else c, kind="stable"
    )
    frame = frame.reset_index(drop=True)
    return write_report(frame, Path(args.out), args, argv, wall)


if __name__ == "__main__":
    raise SystemExit(main())
