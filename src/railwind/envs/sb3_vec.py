"""Stable-Baselines3 ``VecEnv`` over the native vector env (:mod:`railwind.envs.vector`).

SB3 resets a finished env inside the step that ends its episode: the step returns the reset
observation, ``done = terminated or truncated``, and the episode's last observation in
``info["terminal_observation"]`` (with ``info["TimeLimit.truncated"]``). The adapter runs the
native env in Gymnasium's ``SAME_STEP`` autoreset mode, which does exactly that, and turns its
dict-of-arrays infos into SB3's list of dicts (a finished env's dict is its last step's info, as
in SB3's ``DummyVecEnv``).

Usage: ``PPO("MlpPolicy", make_sb3_vec_env(8, level=1), ...)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv

from railwind.envs.vector import SpeedAdvisoryV1VectorEnv
from railwind.errors import ParameterError

__all__ = ["NativeVecEnv", "make_sb3_vec_env"]


def _env_info(infos: dict[str, Any], i: int) -> dict[str, Any]:
    """Env ``i``'s dict out of a Gymnasium dict-of-arrays info (keys whose ``_key`` mask is set)."""
    out = {}
    for key, value in infos.items():
        if key.startswith("_") or not infos.get(f"_{key}", np.zeros(i + 1, bool))[i]:
            continue
        out[key] = _env_info(value, i) if isinstance(value, dict) else value[i]
    return out


class NativeVecEnv(VecEnv):
    """SB3 ``VecEnv`` wrapping a :class:`~railwind.envs.vector.SpeedAdvisoryV1VectorEnv`.

    Parameters
    ----------
    venv : SpeedAdvisoryV1VectorEnv
        A native vector env in ``SAME_STEP`` autoreset mode.
    """

    def __init__(self, venv: SpeedAdvisoryV1VectorEnv) -> None:
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ParameterError(
                f"venv.autoreset_mode={venv.autoreset_mode!r}; SB3 needs AutoresetMode.SAME_STEP"
            )
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        options = self._options[0] if self._options and self._options[0] else None
        if any(o != self._options[0] for o in self._options):
            # the native env takes one options dict for all envs (Gymnasium's vector API)
            raise ParameterError("set_options must give every env the same options for this VecEnv")
        obs, infos = self.venv.reset(seed=seeds, options=options)
        self.reset_infos = [_env_info(infos, i) for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.venv.action_space.shape)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, term, trunc, infos = self.venv.step(self._actions)
        dones = term | trunc
        out = []
        for i in range(self.num_envs):
            if dones[i]:
                info = _env_info(infos["final_info"], i)
                info["terminal_observation"] = infos["final_obs"][i]
                self.reset_infos[i] = _env_info(infos, i)
            else:
                info = _env_info(infos, i)
            info["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            out.append(info)
        return obs, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        self.venv.close()

    def _targets(self, indices: Any) -> list[Any]:
        return [self.venv.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(e, attr_name) for e in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for e in self._targets(indices):
            setattr(e, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list:
        return [getattr(e, method_name)(*method_args, **method_kwargs) for e in self._targets(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._targets(indices)]  # the native envs are bare (no wrappers)


def make_sb3_vec_env(
    num_envs: int = 1, *, seed: int | None = None, per_env: Sequence[dict] | None = None, **kwargs: Any
) -> NativeVecEnv:
    """An SB3 ``VecEnv`` of ``num_envs`` native ``SpeedAdvisory-v1`` envs (``**kwargs``: their
    config keys and ``threads``); ``seed``: env i is seeded ``seed + i`` at the first reset."""
    venv = SpeedAdvisoryV1VectorEnv(
        num_envs, per_env=per_env, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs
    )
    out = NativeVecEnv(venv)
    if seed is not None:
        out.seed(seed)
    return out
