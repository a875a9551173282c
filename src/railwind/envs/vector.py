"""Native vector env of ``railwind/SpeedAdvisory-v1``: the physics of all envs in one batched call.

``gymnasium.make_vec("railwind/SpeedAdvisory-v1", num_envs=N,
vectorization_mode="vector_entry_point")`` builds a :class:`SpeedAdvisoryV1VectorEnv`. It holds N
:class:`~railwind.envs.speed_advisory_v1.SpeedAdvisoryV1Env` objects (one process, no workers)
and steps them as the single env does, split in three: each env's Python "before physics"
(speed command, track and wind inputs), one :class:`~railwind.physics.batched.BatchSimulator`
call for all envs whose train is integrated this step (the kernel releases the GIL and runs its
blocks of :data:`~railwind.physics.batched.W` = 16 vehicles on ``threads`` threads), one pass
of the envs' index streams over the kernel's record (``update_streams``), and each env's
"after physics" (cost, reward, observation). The batch lanes are bit-identical to
``Simulator.advance``, so every env of the vector gives the same bits as a single env with the
same seed.

**Autoreset.** Gymnasium 1.x ``NEXT_STEP`` by default (``metadata["autoreset_mode"]``): the step
that ends an episode returns its last observation; the next ``step`` of that env ignores its
action, resets it and returns the reset observation with reward 0 and terminated = truncated =
False (as :class:`gymnasium.vector.SyncVectorEnv`). ``autoreset_mode="same_step"`` resets in the
step that ends the episode and puts the last observation and info in ``info["final_obs"]`` and
``info["final_info"]`` (used by the SB3 adapter :mod:`railwind.envs.sb3_vec`).
``autoreset_mode="disabled"`` never resets by itself: reset the ended envs with
``reset(options={"reset_mask": mask})`` before stepping them again (stepping one that has ended
raises ``gymnasium.error.ResetNeeded``, as the single env does); torchrl prefers this mode.

**Seeds.** ``reset(seed=s)`` seeds env i with ``s + i``; ``reset(seed=[s0, s1, ...])`` one seed
each; ``reset(options={"reset_mask": mask})`` resets the masked envs only. Infos are a dict of
arrays with ``_key`` masks (``VectorEnv._add_info``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from railwind.criteria.streaming import update_streams
from railwind.envs.speed_advisory_v1 import SpeedAdvisoryV1Env
from railwind.errors import ParameterError
from railwind.physics.batched import BatchSimulator, W, thread_pool

__all__ = ["SpeedAdvisoryV1VectorEnv"]

_SCALARS = (int, float, bool)  # the value types VectorEnv._add_info batches as np.zeros(n, type)


def _is_scalar(v: Any) -> bool:
    return type(v) in _SCALARS or isinstance(v, np.number)


def _batched_info(rows: list[dict]) -> dict[str, Any] | None:
    """``VectorEnv._add_info`` of one info per env, all with the same keys, built key by key:
    a scalar key (int, float, bool or numpy number in every env) becomes an array of the first
    env's value type, a key of other values (str, ...) an object array, each with an all-True
    mask, keys in the first env's order. None if a key needs ``_add_info``'s other rules (a
    dict, an array, ``final_obs``, a scalar in one env but not in another)."""
    n, out = len(rows), {}
    for key, v0 in rows[0].items():
        values = [r[key] for r in rows]
        if key == "final_obs" or isinstance(v0, (dict, np.ndarray)):
            return None
        if _is_scalar(v0):
            # a float array takes any scalar as _add_info's item assignment does; an int or bool
            # array only its own type (not a NaN, for example)
            if not all(_is_scalar(v) and (type(v0) is float or type(v) is type(v0)) for v in values):
                return None
            out[key] = np.array(values, dtype=type(v0))
        else:
            if any(isinstance(v, (dict, np.ndarray)) or _is_scalar(v) for v in values):
                return None
            arr = np.full(n, fill_value=None, dtype=object)
            for i, v in enumerate(values):
                arr[i] = v
            out[key] = arr
        out[f"_{key}"] = np.ones(n, dtype=np.bool_)
    return out


_MODES = {
    "next_step": AutoresetMode.NEXT_STEP,
    "same_step": AutoresetMode.SAME_STEP,
    "disabled": AutoresetMode.DISABLED,
}


class SpeedAdvisoryV1VectorEnv(VectorEnv):
    """N ``SpeedAdvisory-v1`` envs whose physics runs in one batched kernel call per step.

    Parameters
    ----------
    num_envs : int
        Number of envs (vehicles).
    config : dict, optional
        The config of every env (keys of ``SpeedAdvisoryV1Env.default_config()``).
    per_env : sequence of dict, optional
        ``num_envs`` dicts of config keys that differ between envs (for example ``level`` or
        ``wind_speed_ms``). All envs must share the observation and action spaces, the control
        and physics time steps and the aerodynamic table.
    autoreset_mode : {"next_step", "same_step"} or gymnasium.vector.AutoresetMode
        Gymnasium's autoreset mode (default ``NEXT_STEP``).
    threads : int, optional
        Kernel threads (default: the CPU count, at most one per block of 16 envs).
    render_mode : str, optional
        Each env's render mode; :meth:`render` returns a tuple of the envs' renders.
    **kwargs
        Config keys of every env, as for ``gymnasium.make``.
    """

    def __init__(
        self,
        num_envs: int = 1,
        *,
        config: dict[str, Any] | None = None,
        per_env: Sequence[dict[str, Any]] | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        threads: int | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ParameterError(f"num_envs={num_envs!r} is not allowed; use an integer >= 1")
        if per_env is not None and len(per_env) != num_envs:
            raise ParameterError(f"per_env has {len(per_env)} entries; it needs num_envs={num_envs}")
        mode = (
            _MODES.get(autoreset_mode, autoreset_mode) if isinstance(autoreset_mode, str) else autoreset_mode
        )
        if mode not in _MODES.values():
            raise ParameterError(
                f"autoreset_mode={autoreset_mode!r} is not allowed; use one of {sorted(_MODES)}"
            )
        self.envs = [
            SpeedAdvisoryV1Env(
                config, render_mode=render_mode, **{**kwargs, **(per_env[i] if per_env else {})}
            )
            for i in range(num_envs)
        ]
        self._check_compatible()
        if threads is not None and (not isinstance(threads, int) or isinstance(threads, bool) or threads < 1):
            raise ParameterError(f"threads={threads!r} is not allowed; use an integer >= 1")
        e0 = self.envs[0]
        self.num_envs = num_envs
        self.autoreset_mode = mode
        self.threads = threads
        self.render_mode = render_mode
        self.metadata = {**e0.metadata, "autoreset_mode": mode}
        self.single_observation_space = e0.observation_space
        self.single_action_space = e0.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._obs = np.zeros(self.observation_space.shape, dtype=self.observation_space.dtype)
        self._rewards = np.zeros(num_envs, dtype=np.float64)
        self._terminations = np.zeros(num_envs, dtype=np.bool_)
        self._truncations = np.zeros(num_envs, dtype=np.bool_)
        self._autoreset = np.zeros(num_envs, dtype=np.bool_)
        self._batch: BatchSimulator | None = None

    def _check_compatible(self) -> None:
        e0 = self.envs[0]
        for i, e in enumerate(self.envs[1:], start=1):
            for what, a, b in (
                ("observation space", e.observation_space, e0.observation_space),
                ("control_dt_s", e.config["control_dt_s"], e0.config["control_dt_s"]),
                ("physics_dt_s", e.config["physics_dt_s"], e0.config["physics_dt_s"]),
                ("aero_table", e.config["aero_table"], e0.config["aero_table"]),
            ):
                if a != b:
                    raise ParameterError(
                        f"per_env[{i}] gives {what}={a!r}, env 0 has {b!r}; one batch shares it"
                    )

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (or those of ``options["reset_mask"]``); ``seed`` int: env i gets
        ``seed + i``; a list: one seed per env."""
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ParameterError(f"seed has {len(seeds)} entries; a list needs num_envs={n}")
        options = dict(options) if options else {}
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(n, dtype=np.bool_)
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (n,)):
            raise ParameterError(f"options['reset_mask'] must be a bool array of shape ({n},), got {mask!r}")
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(mask):
            self._obs[i], info = self.envs[i].reset(seed=seeds[i], options=options or None)
            infos = self._add_info(infos, info, int(i))
        self._terminations[mask] = self._truncations[mask] = self._autoreset[mask] = False
        return self._obs.copy(), infos

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control step of every env; the physics of all integrated trains in one call."""
        actions = np.asarray(actions)
        if actions.shape[:1] != (self.num_envs,):
            raise ParameterError(f"actions of shape {actions.shape} do not match num_envs={self.num_envs}")
        plans: list[Any] = [None] * self.num_envs
        reset_infos: dict[int, dict] = {}
        for i, env in enumerate(self.envs):
            if self.autoreset_mode == AutoresetMode.NEXT_STEP and self._autoreset[i]:
                self._obs[i], reset_infos[i] = env.reset()
                self._rewards[i], self._terminations[i], self._truncations[i] = 0.0, False, False
            else:
                plans[i] = env._before_physics(actions[i])
        chunks = self._advance(plans)
        env_infos: list[list[dict]] = []  # per env, the infos in the order _add_info takes them
        for i, env in enumerate(self.envs):
            if plans[i] is None:
                env_infos.append([reset_infos[i]])
                continue
            obs, rew, term, trunc, info = env._after_physics(plans[i], chunks.get(i), streamed=True)
            self._obs[i], self._rewards[i], self._terminations[i], self._truncations[i] = (
                obs,
                rew,
                term,
                trunc,
            )
            env_infos.append([])
            if self.autoreset_mode == AutoresetMode.SAME_STEP and (term or trunc):
                env_infos[i].append({"final_obs": obs, "final_info": info})
                self._obs[i], info = env.reset()
            env_infos[i].append(info)
        self._autoreset = self._terminations | self._truncations
        return (
            self._obs.copy(),
            self._rewards.copy(),
            self._terminations.copy(),
            self._truncations.copy(),
            self._gather_infos(env_infos),
        )

    def _gather_infos(self, env_infos: list[list[dict]]) -> dict[str, Any]:
        """``VectorEnv._add_info`` of each env's infos in env order. When every env reports one
        info with the same keys (the usual step), each key's array and mask are built at once
        (:func:`_batched_info`, the same dict); otherwise env by env."""
        first = env_infos[0][0] if len(env_infos[0]) == 1 else None
        if first is not None and all(len(e) == 1 and e[0].keys() == first.keys() for e in env_infos):
            out = _batched_info([e[0] for e in env_infos])
            if out is not None:
                return out
        infos: dict[str, Any] = {}
        for i, infos_i in enumerate(env_infos):
            for info in infos_i:
                infos = self._add_info(infos, info, i)
        return infos

    def _advance(self, plans: list[Any]) -> dict[int, Any]:
        """One :class:`BatchSimulator` call for the envs whose plan integrates; {env: chunk}."""
        lanes = [i for i, p in enumerate(plans) if p is not None and p.integrate]
        if not lanes:
            return {}
        sims = [self.envs[i].sim for i in lanes]
        # the set of simulators changes when a reset makes a new Simulator or a stopping train
        # drops out; the batch (with its packed irregularities) is kept while the block count is
        # the same
        b = self._batch
        if b is None or b.n_blocks != -(-len(sims) // W):
            self._batch = BatchSimulator(sims, threads=self.threads)
        elif len(b.sims) != len(sims) or any(x is not y for x, y in zip(b.sims, sims, strict=True)):
            b.replace_sims(sims)  # only the new simulators' rail profiles are packed
        n_sub = self.envs[0].n_substeps
        chunks = self._batch.advance(
            n_sub,
            np.array([plans[i].v_run for i in lanes]),
            np.array([plans[i].kappa for i in lanes]),
            np.array([plans[i].cant for i in lanes]),
            record_state=False,
        )
        self._stream(lanes, chunks)
        return dict(zip(lanes, chunks, strict=True))

    def _stream(self, lanes: list[int], chunks: list[Any]) -> None:
        """Feed each integrated env's samples (all but the first, which the last step fed) to
        its index stream, block by block, reading the kernel's block-major record in memory
        order (``update_streams``; the same bits as each env's ``IndexStream.update``). The
        blocks run on the kernel's threads (the stream kernel releases the GIL)."""
        rec = self._batch.record_wheel
        by_block: dict[int, list[int]] = {}
        for j, chunk in enumerate(chunks):
            if chunk.wheel.shape[0] > 1:  # as SpeedAdvisoryV1Env._after_physics
                by_block.setdefault(j // W, []).append(j)
        calls = [
            (
                [self.envs[lanes[j]]._stream for j in js],
                rec[blk],
                np.array([j % W for j in js]),
                np.array([chunks[j].wheel.shape[0] for j in js]),
            )
            for blk, js in by_block.items()
        ]
        threads = self._batch.threads
        if threads > 1 and len(calls) > 1:
            jobs = [thread_pool(threads).submit(update_streams, *c, first=1) for c in calls]
            for job in jobs:
                job.result()
        else:
            for c in calls:
                update_streams(*c, first=1)

    def render(self) -> tuple[Any, ...] | None:
        """Each env's render (``render_mode`` of the constructor), as a tuple."""
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
        self._batch = None
