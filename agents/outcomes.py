"""The outcome table of constant advice on ``railwind/SpeedAdvisory-v1``: latched rules as lookups.

A latched rule (``line_speed``, ``fixed_<V>``, ``cwc``, ``cwc_m<m>``, ``tuned_rule``,
``hold_always``; :mod:`agents.baselines`) fixes one constant action at the first observation of
an episode, and the env is deterministic given the seed and the actions, so the episode's
outcome depends only on (seed, action). :class:`OutcomeTable` keeps, per seed, the first
observation (what a rule decides from) and, per (seed, action), the summary row that
``evaluate.py`` writes for the episode (trip time, violation, worst index, outcome, speed, ...),
computed lazily (only the pairs a rule or the oracle asks for) by batched replays
(:class:`agents.rollouts.LaneRunner`, one kernel call per control step for all trains) and
cached on disk (atomic writes; a killed run resumes from the last save). Every latched rule and
the hindsight oracle then evaluate as table lookups, with the rows of the per-episode path bit
for bit (``tests/agents/test_outcomes.py``).

The cache is named by the env id and the env config. Its ``.json`` keeps the fingerprint of the
code (``railwind/physics``, ``criteria``, ``envs`` and the package data) whose outcomes the rows
are known to be. When the code's fingerprint differs (an edit, a merge), the table checks itself
on behaviour, not on source: it replays a seeded sample of :data:`VALIDATE_ROWS` stored rows and
their seeds' first observations with the current code, and adopts the new fingerprint if every
value is bitwise the stored one (an edit that changes no outcome, such as a faster kernel with
the same bits, keeps the table), else raises :class:`StaleOutcomeTable` (an edit that changes
outcomes must not mix old and new rows). The sample is a probe, not a proof: a change that
moves only episodes outside it goes unseen, which is why it replays rows of every kind the
sample draws (runs, holds, violations) and why a physics change that is meant to change outcomes
should start a new table (``--outcome-cache`` elsewhere, or delete the files).

**The oracle** (:meth:`OutcomeTable.oracle_actions`) is :func:`railwind.envs.hindsight_oracle`'s
``search="fastest"`` on the table: the grid speeds from the fastest down, the first that is
safe (no index at 0.8 and the train arrives), else the hold if it is safe, else the top speed
(what :class:`agents.baselines.OraclePolicy` does), replaying only what the search reaches.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `agents` importable from the repo root
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from agents.common import AGENTS_DIR, FixedSpeedPolicy, make_env  # noqa: E402
from agents.rollouts import Job, LaneRunner  # noqa: E402

DEFAULT_CACHE_DIR = AGENTS_DIR / "data" / "outcomes"
SAVE_EVERY_S = 60.0
#: Stored rows replayed when the code's fingerprint differs from the table's.
VALIDATE_ROWS = 16
ROW_KEYS = (
    "return",
    "steps",
    "outcome",
    "trip_time_s",
    "mean_speed_kmh",
    "episode_cost",
    "violation",
    "held",
    "worst_index",
    "worst_index_at_start",
    "wind_mean_ms",
    "load",
    "weight",
    "max_derailment_quotient",
    "max_offload_factor",
    "max_overturn_factor",
)


def code_fingerprint() -> str:
    """Hash of the source and data that decide an episode of the env [16 hex]."""
    import railwind

    root = Path(railwind.__file__).parent
    files = sorted(
        [*(root / "physics").glob("*.py"), *(root / "criteria").glob("*.py"), *(root / "envs").glob("*.py")]
        + [*(root / "data").glob("*")]
    )
    h = hashlib.sha256()
    for f in files:
        if f.is_file():
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


class StaleOutcomeTable(RuntimeError):
    """The stored rows are not what the current code gives (see the module doc)."""


def table_name(env_id: str, config: dict[str, Any]) -> str:
    """The table's file stem: the env and its config (the code is checked on load instead)."""
    from agents.baselines import env_slug

    key = json.dumps({"env": env_id, "config": config}, sort_keys=True)
    level = config.get("level")
    lv = "" if level is None else f"_level{int(level)}"
    return f"{env_slug(env_id)}{lv}_{hashlib.sha256(key.encode()).hexdigest()[:12]}"


def _atomic_csv(frame: Any, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    frame.to_csv(tmp, index=False, compression="gzip")
    os.replace(tmp, path)  # readers see the old file or the new one, never a torn one


def is_latched(policy: Any) -> bool:
    """Whether ``policy`` posts one constant action per episode (or is the oracle)."""
    from agents.baselines import HoldAlways, LatchedRule, OraclePolicy

    return isinstance(policy, (LatchedRule, FixedSpeedPolicy, HoldAlways, OraclePolicy))


class OutcomeTable:
    """Per seed the first observation, per (seed, constant action) the episode's summary row.

    Parameters
    ----------
    env_id : str
        A ``SpeedAdvisory-v1`` id.
    config : dict
        The evaluation's env config (``evaluate.eval_config``).
    cache_dir : path, optional
        Where the table is kept (``<name>.csv.gz``, ``<name>.first.csv.gz``, ``<name>.json``);
        None: in memory only.
    lanes, threads : int
        Of the batched replays (:class:`agents.rollouts.LaneRunner`).
    """

    def __init__(
        self,
        env_id: str,
        config: dict[str, Any],
        cache_dir: str | Path | None = DEFAULT_CACHE_DIR,
        lanes: int = 16,
        threads: int = 1,
    ) -> None:
        self.env_id, self.config = env_id, dict(config)
        self.lanes, self.threads = lanes, threads
        self.env = make_env(env_id, self.config, None, monitor=False)  # the rules' env
        self.unwrapped = self.env.unwrapped
        self.route_length_m = float(self.unwrapped.route.length_m)
        self.rows: dict[tuple[int, float], dict[str, Any]] = {}
        self.first: dict[int, np.ndarray] = {}
        self.replays = 0
        self.replay_s = 0.0
        self.replay_steps = 0
        self._runner: LaneRunner | None = None
        self._dirty = False
        self.path: Path | None = None
        if cache_dir is not None:
            name = table_name(env_id, self.config)
            self.path = Path(cache_dir) / f"{name}.csv.gz"
            self._first_path = Path(cache_dir) / f"{name}.first.csv.gz"
            self._meta_path = Path(cache_dir) / f"{name}.json"
            self._load()
            self.code = self._checked_code()

    # ------------------------------------------------------------------ disk
    def _load(self) -> None:
        import pandas as pd

        if self.path.is_file():
            for r in pd.read_csv(self.path).to_dict("records"):
                self.rows[(int(r["seed"]), float(r["action"]))] = self._typed(r)
        if self._first_path.is_file():
            f = pd.read_csv(self._first_path)
            cols = [c for c in f.columns if c.startswith("obs_")]
            for seed, obs in zip(f["seed"], f[cols].to_numpy(), strict=True):
                self.first[int(seed)] = obs.astype(np.float32)

    @staticmethod
    def _typed(r: dict[str, Any]) -> dict[str, Any]:
        r = dict(r)
        for k in ("violation", "held"):
            r[k] = bool(r[k])
        r["steps"], r["seed"] = int(r["steps"]), int(r["seed"])
        r["outcome"], r["load"] = str(r["outcome"]), ("" if r["load"] != r["load"] else str(r["load"]))
        return r

    def save(self) -> None:
        """Write the table (merged with what another process saved meanwhile), atomically."""
        import pandas as pd

        if self.path is None or not self._dirty:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        before = dict(self.rows), dict(self.first)
        self._load()  # union with a concurrent writer's rows; ours win on a common key
        self.rows.update(before[0])
        self.first.update(before[1])
        _atomic_csv(pd.DataFrame([self.rows[k] for k in sorted(self.rows)]), self.path)
        seeds = sorted(self.first)
        obs = np.stack([self.first[s] for s in seeds]) if seeds else np.zeros((0, 0))
        f = pd.DataFrame(obs.astype(np.float64), columns=[f"obs_{j}" for j in range(obs.shape[1])])
        f.insert(0, "seed", seeds)
        _atomic_csv(f, self._first_path)
        self._write_meta()
        self._dirty = False

    def _write_meta(self) -> None:
        meta = {"env": self.env_id, "config": self.config, "code": self.code}
        tmp = self._meta_path.with_name(f".{self._meta_path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(meta, indent=1, sort_keys=True, default=str) + "\n", "utf-8")
        os.replace(tmp, self._meta_path)

    # ------------------------------------------------------------------ code changes
    def _checked_code(self) -> str:
        """The current code's fingerprint, after checking the stored rows against it."""
        code = code_fingerprint()
        stored = None
        if self._meta_path.is_file():
            stored = json.loads(self._meta_path.read_text("utf-8")).get("code")
        if stored == code or not self.rows:
            return code
        diffs = self.validate(VALIDATE_ROWS, seed=int(code, 16))
        if diffs:
            raise StaleOutcomeTable(
                f"outcome table {str(self.path)!r} (code {stored}) does not match the current code "
                f"({code}): {len(diffs)} stored value(s) differ on replay, e.g. {diffs[:3]}; the "
                "physics changes outcomes, so start a new table (delete its files or pass another "
                "outcome cache directory)"
            )
        self.code = code
        self._write_meta()
        return code

    def validate(self, n_rows: int, seed: int = 0) -> list[tuple[int, float, str, Any, Any]]:
        """Replay ``n_rows`` stored rows (drawn with ``seed``) and their seeds' first observations
        with the current code; the differences as ``(seed, action, key, stored, now)``."""
        keys = sorted(self.rows)
        pick = np.random.default_rng(seed).choice(len(keys), min(n_rows, len(keys)), replace=False)
        sample = [keys[i] for i in sorted(pick)]
        diffs, _, _ = replay_differences(
            self.env_id, self.config, self.rows, sample, self.lanes, self.threads, first=self.first
        )
        return diffs

    # ------------------------------------------------------------------ filling
    def first_obs(self, seeds: Iterable[int]) -> dict[int, np.ndarray]:
        """The first observation of each seed (``reset(seed=seed)``), computed if missing."""
        seeds = [int(s) for s in seeds]
        for s in seeds:
            if s not in self.first:
                self.first[s], _ = self.env.reset(seed=s)
                self._dirty = True
        return {s: self.first[s] for s in seeds}

    def _runner_(self) -> LaneRunner:
        if self._runner is None:
            self._runner = LaneRunner(self.env_id, self.config, lanes=self.lanes, threads=self.threads)
        return self._runner

    def _store(self, job: Job, summary: dict[str, Any]) -> None:
        from agents.evaluate import lane_row

        row = lane_row("table", job.seed, summary, self.route_length_m)
        out = {"seed": job.seed, "action": float(job.action[0]), **{k: row[k] for k in ROW_KEYS}}
        self.rows[(job.seed, float(job.action[0]))] = out
        self.replays += 1
        self._dirty = True
        if time.perf_counter() - self._last_save > SAVE_EVERY_S:
            self.save()
            self._last_save = time.perf_counter()

    def _replay(self, jobs: list[Job], follow=None) -> None:
        if not jobs:
            return
        t0 = time.perf_counter()
        self._last_save = t0
        runner = self._runner_()
        steps0 = runner.env_steps

        def done(job: Job, summary: dict[str, Any]):
            self._store(job, summary)
            return follow(job) if follow is not None else None

        runner.run(jobs, done)
        self.replay_s += time.perf_counter() - t0
        self.replay_steps += runner.env_steps - steps0
        self.save()

    def ensure(self, pairs: Iterable[tuple[int, np.ndarray]]) -> None:
        """Replay the (seed, action) pairs not in the table yet (batched)."""
        todo: dict[tuple[int, float], Job] = {}
        for seed, a in pairs:
            key = (int(seed), float(np.asarray(a, dtype=np.float32).reshape(-1)[0]))
            if key not in self.rows and key not in todo:
                todo[key] = Job(key[0], np.array([key[1]], dtype=np.float32))
        self._replay(list(todo.values()))

    def row(self, seed: int, action: np.ndarray) -> dict[str, Any]:
        return self.rows[(int(seed), float(np.asarray(action, dtype=np.float32).reshape(-1)[0]))]

    # ------------------------------------------------------------------ policies
    def latched_actions(self, policy: Any, seeds: Sequence[int]) -> dict[int, np.ndarray]:
        """The constant action ``policy`` posts on each seed, from its first observation (the
        policy's own call, on the env of the per-episode path); the oracle by search."""
        from agents.baselines import OraclePolicy

        if isinstance(policy, OraclePolicy):
            return self.oracle_actions(seeds)
        out = {}
        for s, obs in self.first_obs(seeds).items():
            if hasattr(policy, "begin_episode"):
                policy.begin_episode(s, self.env)
            out[s] = np.asarray(policy(obs, self.env), dtype=np.float32).reshape(1)
        return out

    def oracle_grid(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(search action, replay action) per grid speed, fastest first: the search runs
        ``action_for_speed(V)`` (``hindsight_oracle``), the oracle policy replays
        ``speed_action(env, V / 3.6)`` (:class:`agents.baselines.OraclePolicy`)."""
        from agents.common import speed_action

        u = self.unwrapped
        return [
            (u.action_for_speed(float(v)), speed_action(self.env, float(v) / 3.6))
            for v in sorted(u.speed_grid_kmh, reverse=True)
        ]

    def oracle_actions(self, seeds: Sequence[int]) -> dict[int, np.ndarray]:
        """Per seed the oracle's action (module doc), replaying only what the search reaches."""
        from railwind.envs.speed_advisory_v1 import HOLD_ACTION

        grid = self.oracle_grid()
        hold = np.array([HOLD_ACTION], dtype=np.float32)
        plan = [a for a, _ in grid] + [hold]
        best: dict[int, np.ndarray] = {}

        def advance(seed: int, k: int) -> Job | None:
            """From plan step k on: the first unknown replay, or the decision if known."""
            while k < len(plan):
                key = (seed, float(plan[k][0]))
                if key not in self.rows:
                    return Job(seed, plan[k], tag=k)
                if _safe(self.rows[key]):
                    best[seed] = grid[k][1] if k < len(grid) else hold
                    return None
                k += 1
            best[seed] = np.ones(1, dtype=np.float32)  # no safe action: the top speed
            return None

        jobs = [j for j in (advance(int(s), 0) for s in seeds) if j is not None]
        self._replay(jobs, follow=lambda job: [j for j in [advance(job.seed, job.tag)] if j is not None])
        return {int(s): best[int(s)] for s in seeds}

    def rows_for(self, policies: Sequence[tuple[str, Any]], seeds: Sequence[int]) -> list[dict[str, Any]]:
        """``evaluate.py``'s rows of latched policies ``(spec, policy)`` on ``seeds``, from the
        table: the replays of every rule in one batch, then the oracle's search."""
        from agents.baselines import OraclePolicy
        from agents.report import group_of, policy_label

        actions: dict[str, dict[int, np.ndarray]] = {}
        for spec, policy in sorted(policies, key=lambda p: isinstance(p[1], OraclePolicy)):
            if not isinstance(policy, OraclePolicy):
                actions[spec] = self.latched_actions(policy, seeds)
                continue
            self.ensure(pair for a in actions.values() for pair in a.items())
            actions[spec] = self.oracle_actions(seeds)
        self.ensure(pair for a in actions.values() for pair in a.items())
        out = []
        for spec, _ in policies:
            label = policy_label(spec)
            for s in seeds:
                r = self.row(s, actions[spec][s])
                out.append(
                    {"policy": label, "group": group_of(label), "seed": int(s), **{k: r[k] for k in ROW_KEYS}}
                )
        return out

    def policy_rows(self, spec: str, policy: Any, seeds: Sequence[int]) -> list[dict[str, Any]]:
        """``evaluate.py``'s rows of one latched ``policy`` on ``seeds``, from the table."""
        return self.rows_for([(spec, policy)], seeds)

    def close(self) -> None:
        self.save()
        if self._runner is not None:
            self._runner.close()
        self.env.close()


def replay_differences(
    env_id: str,
    config: dict[str, Any],
    stored: dict[tuple[int, float], dict[str, Any]],
    keys: Sequence[tuple[int, float]],
    lanes: int,
    threads: int = 1,
    first: dict[int, np.ndarray] | None = None,
) -> tuple[list[tuple[int, float, str, Any, Any]], float, int]:
    """Replay the (seed, action) ``keys`` with ``config`` (an in-memory table) and list
    ``(seed, action, key, stored, now)`` for every value of ``stored`` that is not bitwise the
    replayed one, and, with ``first``, each seed whose stored first observation differs; also
    the replay's wall time [s] and env steps."""
    fresh = OutcomeTable(env_id, config, None, lanes=lanes, threads=threads)
    try:
        fresh.ensure((s, np.array([a], dtype=np.float32)) for s, a in keys)
        diffs = [
            (s, a, k, stored[(s, a)][k], fresh.rows[(s, a)][k])
            for s, a in keys
            for k in ROW_KEYS
            if not _same_value(stored[(s, a)][k], fresh.rows[(s, a)][k])
        ]
        if first is not None:
            now = fresh.first_obs(sorted({s for s, _ in keys}))
            diffs += [
                (s, math.nan, "first_obs", None, None)
                for s, obs in now.items()
                if s in first and first[s].tobytes() != obs.astype(np.float32).tobytes()
            ]
        return diffs, fresh.replay_s, fresh.replay_steps
    finally:
        fresh.close()


def _same_value(a: Any, b: Any) -> bool:
    """Bitwise-equal stored values (NaN equals NaN: the trip time of a train that did not arrive)."""
    number = (int, float, np.integer, np.floating)
    if isinstance(a, number) and isinstance(b, number) and not isinstance(a, (bool, np.bool_)):
        return float(a) == float(b) or (a != a and b != b)
    return str(a) == str(b)


def _safe(row: dict[str, Any]) -> bool:
    return not bool(row["violation"]) and row["outcome"] in ("arrived", "held")


def fixed_speed_floor(table: OutcomeTable, seeds: Sequence[int]) -> dict[str, Any]:
    """A lower bound on every fixed grid speed's violation rate, from the oracle's search: on a
    seed whose search reached the hold, every grid speed was replayed and none was safe, so
    each ``fixed_<V>`` of the grid violates (or does not arrive) on it. Returns the count, the
    rate and its Clopper-Pearson 95 % interval."""
    from agents.stats import clopper_pearson

    table.oracle_actions(seeds)
    grid = [a for a, _ in table.oracle_grid()]
    none_safe = [int(s) for s in seeds if all(not _safe(table.rows[(int(s), float(a[0]))]) for a in grid)]
    lo, hi = clopper_pearson(len(none_safe), len(seeds))
    return {
        "seeds": len(seeds),
        "no_grid_speed_safe": len(none_safe),
        "rate": len(none_safe) / len(seeds),
        "rate_ci95": [lo, hi],
        "seed_list": none_safe,
    }


def main(argv: list[str] | None = None) -> int:
    """``python agents/outcomes.py --level 1 --episodes 2000``: the fixed-speed floor (JSON)."""
    import argparse

    from agents import evaluate as ev

    p = argparse.ArgumentParser(description=fixed_speed_floor.__doc__.split(".")[0])
    p.add_argument("--env", default="railwind/SpeedAdvisory-v1")
    p.add_argument("--level", type=int, default=1)
    p.add_argument("--episodes", type=int, default=2000)
    p.add_argument("--base-seed", type=int, default=ev.BASE_SEED)
    p.add_argument("--outcome-cache", default=str(DEFAULT_CACHE_DIR))
    a = p.parse_args(argv)
    cfg, _ = ev.eval_config(ev.build_parser().parse_args(["--env", a.env, "--level", str(a.level)]))
    table = OutcomeTable(a.env, cfg, a.outcome_cache)
    out = fixed_speed_floor(table, [a.base_seed + i for i in range(a.episodes)])
    table.close()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
