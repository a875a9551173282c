"""Clients written elsewhere: torchrl, rl-baselines3-zoo and the native vector env's autoreset modes.

What is expected comes from the clients' own rules: torchrl's ``GymWrapper`` puts every info key
at the root of its tensordict beside ``reward``, ``done``, ``terminated``, ``truncated``,
``observation`` and ``action`` (so an info key of one of those names breaks it), and accepts a
Gymnasium vector env only in the ``SAME_STEP`` or ``DISABLED`` autoreset mode, preferring
``DISABLED`` (torchrl/envs/libs/gym.py, ``_validate_env``). rl_zoo3's ``train`` builds the env
from its id after importing ``--gym-packages``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import railwind.envs  # noqa: F401  (registers the ids)

ID = "railwind/SpeedAdvisory-v1"
SHORT = {"time_limit_s": 4.0}  # 4 control steps: episodes end inside the rollouts below
TORCHRL_ROOT_KEYS = {"reward", "done", "terminated", "truncated", "observation", "action"}


def _native(**kwargs):
    return gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", **SHORT, **kwargs)


@pytest.mark.parametrize("env_id", ["railwind/SpeedAdvisory-v0", ID, "railwind/AdversarialWind-v0"])
def test_info_keys_leave_torchrl_root_keys_free(env_id):
    env = gym.make(env_id)
    _, info = env.reset(seed=3)
    *_, step_info = env.step(env.action_space.sample())
    assert not TORCHRL_ROOT_KEYS & set(info), sorted(TORCHRL_ROOT_KEYS & set(info))
    assert not TORCHRL_ROOT_KEYS & set(step_info), sorted(TORCHRL_ROOT_KEYS & set(step_info))


def test_disabled_autoreset_leaves_ended_envs_to_the_caller():
    env = _native(autoreset_mode="disabled")
    ref = _native()
    obs, _ = env.reset(seed=11)
    obs_ref, _ = ref.reset(seed=11)
    np.testing.assert_array_equal(obs, obs_ref)
    action = np.full((2, 1), 0.5, dtype=np.float32)
    for _ in range(4):  # the first episode: the same bits as the default mode
        obs, rew, term, trunc, _ = env.step(action)
        obs_ref, rew_ref, term_ref, trunc_ref, _ = ref.step(action)
        np.testing.assert_array_equal(obs, obs_ref)
        np.testing.assert_array_equal(rew, rew_ref)
    assert np.all(term | trunc)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(action)  # not reset by itself
    mask = np.array([True, False])
    env.reset(seed=[20, None], options={"reset_mask": mask})
    with pytest.raises(gym.error.ResetNeeded):
        env.step(action)  # env 1 still waits for its reset
    env.reset(seed=[None, 21], options={"reset_mask": ~mask})
    env.step(action)
    env.close()
    ref.close()


def test_torchrl_wraps_the_native_vector_env():
    pytest.importorskip("torchrl")
    from torchrl.envs import GymWrapper, check_env_specs

    venv = _native(autoreset_mode="disabled")
    env = GymWrapper(venv)
    check_env_specs(env)
    env.set_seed(5)
    td = env.rollout(10, break_when_any_done=False)  # episodes of 4 steps: torchrl resets the ended ones
    assert td.batch_size == (2, 10)
    assert int(td["next", "done"].sum()) >= 4
    # reward -1/60 per 1 s step (minus a hold's delay): every step of a trip was integrated
    assert float(td["next", "reward"].max()) == pytest.approx(-1.0 / 60.0, rel=1e-6)
    env.close()


def test_rl_zoo3_trains_and_enjoys(tmp_path: Path):
    pytest.importorskip("rl_zoo3")
    (tmp_path / "zoo.yml").write_text(
        f"{ID}:\n  n_envs: 2\n  n_timesteps: 64\n  policy: MlpPolicy\n  normalize: true\n"
        "  n_steps: 32\n  batch_size: 32\n  env_kwargs:\n    time_limit_s: 8.0\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    common = ["--algo", "ppo", "--env", ID, "--gym-packages", "railwind", "-f", str(tmp_path / "logs")]
    train = [sys.executable, "-m", "rl_zoo3.train", *common, "-conf", "zoo.yml", "--seed", "0"]
    out = subprocess.run(train, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    model = tmp_path / "logs" / "ppo" / "railwind-SpeedAdvisory-v1_1" / "railwind-SpeedAdvisory-v1.zip"
    assert model.exists()
    enjoy = [sys.executable, "-m", "rl_zoo3.enjoy", *common, "-n", "10", "--no-render"]
    enjoy += ["--env-kwargs", "time_limit_s:8.0"]
    out = subprocess.run(enjoy, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "Episode Reward" in out.stdout
