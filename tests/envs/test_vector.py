"""Vector environments: gymnasium.make_vec (sync, async in spawned workers) and SB3's
DummyVecEnv / SubprocVecEnv."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

import railwind.envs  # noqa: F401  (registers the ids)

SHORT = {"time_limit_s": 0.5, "wind_speed_ms": 8.0}  # 5 steps: autoreset is exercised


def test_make_vec_sync_autoresets():
    envs = gym.make_vec("railwind/SpeedAdvisory-v0", num_envs=2, vectorization_mode="sync", config=SHORT)
    obs, info = envs.reset(seed=[1, 2])
    assert obs.shape == (2, 27) and obs.dtype == np.float32 and not np.array_equal(obs[0], obs[1])
    for _ in range(7):
        obs, rew, term, trunc, info = envs.step(np.zeros((2, 1), dtype=np.float32))
        assert np.all(np.isfinite(rew)) and np.all(info["cost"] >= 0.0)
    assert obs in envs.observation_space
    envs.close()


@pytest.mark.parametrize("env_id", ["railwind/SpeedAdvisory-v0", "railwind/AdversarialWind-v0"])
def test_make_vec_async_in_spawned_workers(env_id):
    cfg = SHORT if "Speed" in env_id else {"speed_advisory": SHORT}
    envs = gym.make_vec(
        env_id, num_envs=2, vectorization_mode="async", vector_kwargs={"context": "spawn"}, config=cfg
    )
    envs.reset(seed=0)
    actions = np.zeros(envs.action_space.shape, dtype=np.float32)
    for _ in range(6):
        obs, rew, term, trunc, info = envs.step(actions)
    assert trunc.any() or term.any() or info["outcome"].size == 2
    envs.close()


@pytest.mark.slow
def test_sb3_dummy_and_subproc_vec_env():
    dummy = make_vec_env(
        "railwind/SpeedAdvisory-v0", n_envs=2, seed=0, env_kwargs=SHORT, vec_env_cls=DummyVecEnv
    )
    # spawned (forkserver) workers never imported railwind: the module-prefixed id registers
    sub = make_vec_env(
        "railwind.envs:SpeedAdvisory-v0", n_envs=2, seed=0, env_kwargs=SHORT, vec_env_cls=SubprocVecEnv
    )
    od, osub = dummy.reset(), sub.reset()
    assert np.array_equal(od, osub)  # same seeds, same episodes, in or out of process
    ends = 0
    for _ in range(7):  # past the 5-step time limit: SB3 resets and reports terminal_observation
        a = np.full((2, 1), 0.3, dtype=np.float32)
        od, rd, dd, infod = dummy.step(a)
        osub, rsub, dsub, infosub = sub.step(a)
        # DummyVecEnv buffers rewards as float32, SubprocVecEnv stacks the float64 values
        assert np.array_equal(od, osub) and np.array_equal(rd, rsub.astype(np.float32))
        assert np.array_equal(dd, dsub)
        ends += sum("terminal_observation" in i for i in infod if i.get("outcome") != "running")
    assert ends == 2
    dummy.close()
    sub.close()
