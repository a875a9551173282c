"""Batched episode rollouts on ``railwind/SpeedAdvisory-v1``: many episodes, one kernel call a step.

:class:`LaneRunner` holds ``lanes`` single envs (made by ``gymnasium.make`` with the evaluation's
config, so each is the env of ``evaluate.py``'s per-episode path) and steps the episodes of a
queue of jobs on them as :class:`railwind.envs.vector.SpeedAdvisoryV1VectorEnv` does: each
env's Python before the physics (``_before_physics``), ONE
:class:`~railwind.physics.batched.BatchSimulator` call for every train integrated this step
(bit-identical to ``Simulator.advance``), each env's Python after it (``_after_physics``).
Unlike the vector env, it has no autoreset: a lane whose episode ends is reset with the next
job's seed, or stays idle (no physics) when the queue is empty, so every episode is exactly
``reset(seed=job.seed)`` followed by the policy's actions, the episode of the per-episode path.

Three kinds of jobs use it:

* constant actions (``agents/outcomes.py``): the outcome table of the latched rules;
* a model (``run_model``): the policy acts on the active lanes' observations of the step;
* a rule that decides during the episode (``run_rule``, e.g. ``staged_rule``): one copy of
  the rule per lane, called as the per-episode path calls it.

**Model predictions.** ``predict="row"`` (default) calls the policy on each lane's observation,
exactly the call of the per-episode path, so the episodes are the same bit for bit.
``predict="batch"`` runs ``model.predict`` once on the stacked batch: one matrix product
instead of k. PyTorch's batched and single-row products round differently (a float32 ulp in
the action, 6e-8 measured), and an episode driven by a different action is a different
episode in its last bits (indices ~1e-8 apart): equal to the per-episode path in every
summary figure, not bit for bit. The physics dominates either way (one step of the kernel is
2000 RK4 steps per lane, ~2-4 ms; one row's prediction ~0.1-0.2 ms).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

INDEX_KEYS = ("derailment_quotient", "offload_factor", "overturn_factor")


@dataclass
class Job:
    """One episode: ``reset(seed=seed)``; ``action`` a constant action (None: ask the policy)."""

    seed: int
    action: np.ndarray | None = None
    tag: Any = None


@dataclass
class _Lane:
    job: Job
    obs: np.ndarray
    ret: float = 0.0
    steps: int = 0
    worst_start: float = 0.0
    maxima: dict[str, float] = field(default_factory=dict)


def episode_summary(lane: _Lane, info: dict[str, Any]) -> dict[str, Any]:
    """What ``evaluate.run_episodes`` keeps of an episode: the last info with the index maxima
    of ``EpisodeStatsWrapper``, the return, the steps and the worst index at the reset."""
    return {
        "info": {**info, **{f"max_{k}": v for k, v in lane.maxima.items()}},
        "ret": lane.ret,
        "steps": lane.steps,
        "worst_start": lane.worst_start,
    }


class LaneRunner:
    """Step a queue of episodes on ``lanes`` envs with one batched physics call per control step.

    Parameters
    ----------
    env_id : str
        A ``SpeedAdvisory-v1`` id (or a level alias).
    config : dict
        The env config (``gymnasium.make(env_id, config=config)``).
    lanes : int
        Envs stepped together (blocks of 8 vehicles in the kernel: a multiple of 8 wastes none).
    threads : int
        Kernel threads.
    """

    def __init__(self, env_id: str, config: dict[str, Any], lanes: int = 16, threads: int = 1) -> None:
        import gymnasium as gym

        import railwind.envs  # noqa: F401  (registers the ids)

        if lanes < 1 or threads < 1:
            raise ValueError(f"lanes={lanes!r} and threads={threads!r} must be >= 1")
        self.made = [gym.make(env_id, config=config) for _ in range(lanes)]
        self.envs = [m.unwrapped for m in self.made]
        if not hasattr(self.envs[0], "_before_physics"):
            raise ValueError(f"{env_id!r} has no split step (_before_physics): not a SpeedAdvisory-v1 env")
        self.threads = threads
        self.route_length_m = float(self.envs[0].route.length_m)
        self._batch = None
        self.env_steps = 0

    def close(self) -> None:
        for m in self.made:
            m.close()

    def _advance(self, plans: dict[int, Any]) -> dict[int, Any]:
        from railwind.physics.batched import BatchSimulator

        lanes = [i for i, p in plans.items() if p.integrate]
        if not lanes:
            return {}
        sims = [self.envs[i].sim for i in lanes]
        old = self._batch.sims if self._batch is not None else []
        if len(old) != len(sims) or any(a is not b for a, b in zip(old, sims, strict=True)):
            self._batch = BatchSimulator(sims, threads=self.threads)
        chunks = self._batch.advance(
            self.envs[0].n_substeps,
            np.array([plans[i].v_run for i in lanes]),
            np.array([plans[i].kappa for i in lanes]),
            np.array([plans[i].cant for i in lanes]),
            record_state=False,
        )
        return dict(zip(lanes, chunks, strict=True))

    def _start(self, i: int, job: Job, on_reset: Callable | None) -> _Lane:
        obs, info = self.envs[i].reset(seed=int(job.seed))
        lane = _Lane(job, obs, worst_start=max(float(info[k]) for k in INDEX_KEYS))
        lane.maxima = {k: float(info[k]) for k in INDEX_KEYS}
        if on_reset is not None:
            on_reset(i, job, obs)
        return lane

    def run(
        self,
        jobs: Iterable[Job],
        on_done: Callable[[Job, dict[str, Any]], Iterable[Job] | None],
        act: Callable[[list[int], np.ndarray, list[Job]], np.ndarray] | None = None,
        on_reset: Callable[[int, Job, np.ndarray], None] | None = None,
    ) -> None:
        """Run every job; ``on_done(job, summary)`` may return more jobs (queued at the end).

        ``act(lanes, obs_batch, jobs)`` gives the actions of the active lanes (shape (k, 1));
        without it every job needs its constant ``action``. ``on_reset(lane, job, obs)`` is
        called after each reset (a policy's per-episode state)."""
        queue = deque(jobs)
        active: dict[int, _Lane] = {}
        while queue or active:
            for i in range(len(self.envs)):
                if i not in active and queue:
                    active[i] = self._start(i, queue.popleft(), on_reset)
            ids = sorted(active)
            if act is None:
                actions = [active[i].job.action for i in ids]
            else:
                actions = act(ids, np.stack([active[i].obs for i in ids]), [active[i].job for i in ids])
            plans = {i: self.envs[i]._before_physics(a) for i, a in zip(ids, actions, strict=True)}
            chunks = self._advance(plans)
            self.env_steps += len(ids)
            for i in ids:
                lane = active[i]
                obs, r, term, trunc, info = self.envs[i]._after_physics(plans[i], chunks.get(i))
                lane.obs, lane.ret, lane.steps = obs, lane.ret + float(r), lane.steps + 1
                for k in INDEX_KEYS:
                    lane.maxima[k] = max(lane.maxima[k], float(info[k]))
                if term or trunc:
                    del active[i]
                    more = on_done(lane.job, episode_summary(lane, info))
                    if more:
                        queue.extend(more)


# ----------------------------------------------------------------------------- models


def batch_actor(policy: Any, runner: LaneRunner, wrapper_kwargs: dict[str, Any] | None, predict: str = "row"):
    """``(act, on_reset)`` for :meth:`LaneRunner.run` that drive ``policy`` (a
    :class:`agents.common.ModelPolicy`) as ``make_env``'s wrapper chain would: the raw action
    goes to the env in ``absolute`` mode; in the other modes each lane has its own
    :class:`agents.common.TargetSpeedWrapper` (around the lane's env, in the lane's state) that
    turns the policy's action into the env's, as its ``step`` would.

    Raises ValueError for a mode the wrapper does not know (use the per-episode path)."""
    from agents.common import TargetSpeedWrapper

    if predict not in ("row", "batch"):
        raise ValueError(f"predict={predict!r} is not one of 'row', 'batch'")
    wk = dict(wrapper_kwargs or {})
    mode = wk.get("mode", "absolute")
    wrappers = [TargetSpeedWrapper(m, **wk) for m in runner.made] if mode != "absolute" else None

    def on_reset(i: int, job: Job, obs: np.ndarray) -> None:
        if wrappers is not None:  # TargetSpeedWrapper.reset, without the env's reset
            w = wrappers[i]
            w._obs = obs
            if hasattr(w, "_begin"):
                w._begin(job.seed)
            elif w.rule is not None and hasattr(w.rule, "begin_episode"):
                w.rule.begin_episode(job.seed, w)

    def act(ids: list[int], obs: np.ndarray, jobs: list[Job]) -> list[np.ndarray]:
        if predict == "batch":
            raw = predict_batch(policy, obs)
        else:  # the per-episode path's call, on the env it would get (the lane's, unwrapped)
            raw = [
                np.asarray(policy(o, runner.made[i]), dtype=np.float32) for i, o in zip(ids, obs, strict=True)
            ]
        if wrappers is None:
            return list(raw)
        out = []
        for i, a, o in zip(ids, raw, obs, strict=True):
            wrappers[i]._obs = o  # TargetSpeedWrapper.step keeps the last observation
            out.append(wrappers[i].action(a))
        return out

    return act, on_reset


def predict_batch(policy: Any, obs: np.ndarray) -> np.ndarray:
    """``policy(obs_i, env)`` of :class:`agents.common.ModelPolicy` for a batch of observations
    (k, n): the VecNormalize statistics, then ``model.predict(batch, deterministic=True)``."""
    x = policy.normalize(obs)
    action, _ = policy.model.predict(x, deterministic=True)
    return np.asarray(action, dtype=np.float32).reshape(len(x), -1)


def run_model(
    policy: Any,
    runner: LaneRunner,
    seeds: Sequence[int],
    wrapper_kwargs: dict[str, Any] | None,
    predict: str = "row",
    actor: tuple[Any, Any] | None = None,
) -> dict[int, dict[str, Any]]:
    """One episode per seed of ``policy`` on the runner's lanes; {seed: episode summary}.
    ``actor``: a :func:`batch_actor` result made beforehand (default: made here)."""
    act, on_reset = actor or batch_actor(policy, runner, wrapper_kwargs, predict)
    out: dict[int, dict[str, Any]] = {}

    def done(job: Job, summary: dict[str, Any]) -> None:
        out[job.seed] = summary

    runner.run([Job(int(s)) for s in seeds], done, act=act, on_reset=on_reset)
    return out


# ----------------------------------------------------------------------------- stepwise rules


def rule_actor(policy: Any, runner: LaneRunner):
    """``(act, on_reset, copies)`` for :meth:`LaneRunner.run` that drive a stateful rule
    (``policy(obs, env)`` with ``begin_episode(seed, env)``, e.g.
    :class:`agents.baselines.StagedRule`): one shallow copy per lane (its per-episode state is
    set anew by ``begin_episode``), called on the lane's env as the per-episode path calls it."""
    import copy

    copies = [copy.copy(policy) for _ in runner.made]

    def on_reset(i: int, job: Job, obs: np.ndarray) -> None:
        if hasattr(copies[i], "begin_episode"):
            copies[i].begin_episode(job.seed, runner.made[i])

    def act(ids: list[int], obs: np.ndarray, jobs: list[Job]) -> list[np.ndarray]:
        return [
            np.asarray(copies[i](o, runner.made[i]), dtype=np.float32) for i, o in zip(ids, obs, strict=True)
        ]

    return act, on_reset, copies


def run_rule(
    policy: Any,
    runner: LaneRunner,
    seeds: Sequence[int],
    on_episode: Callable[[Job, Any], None] | None = None,
) -> dict[int, dict[str, Any]]:
    """One episode per seed of a stateful rule on the runner's lanes; {seed: episode summary}.
    ``on_episode(job, lane_copy)`` sees the lane's rule at the end of each episode (what it
    recorded: :attr:`agents.baselines.StagedRule.decision`)."""
    act, on_reset, copies = rule_actor(policy, runner)
    lane_of: dict[int, int] = {}
    out: dict[int, dict[str, Any]] = {}

    def reset(i: int, job: Job, obs: np.ndarray) -> None:
        lane_of[job.seed] = i
        on_reset(i, job, obs)

    def done(job: Job, summary: dict[str, Any]) -> None:
        out[job.seed] = summary
        if on_episode is not None:
            on_episode(job, copies[lane_of[job.seed]])

    runner.run([Job(int(s)) for s in seeds], done, act=act, on_reset=reset)
    return out
