"""The native vector env as the training env of the agents (agents/common.py): the advice modes
act as on the single env, bit for bit, the episode maxima are logged, and the seeds of a run stay
below the held-out range."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from agents.common import INDEX_KEYS, make_env, make_native_vec_env  # noqa: E402

ENV = "railwind/SpeedAdvisory-v1"
# 8 control steps, entered at 60 km/h: a hold is still possible at the second step, so the
# residual_hold mode's hold decision and its latch are both exercised
CFG = {"level": 1, "time_limit_s": 8.0, "initial_speed_kmh": 60.0, "wind_climate": "uniform"}
WK = {"mode": "residual_hold", "residual_rule": "cwc_m0.65", "residual_scale": 0.3}


def test_native_residual_hold_is_the_single_env_bit_for_bit() -> None:
    """Env i of the native vector (run seed 0: first reset seed i) against ``make_env`` reset
    with seed i, under the same actions, through autoresets."""
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1.0, 1.0, size=(12, 2, 2)).astype(np.float32)
    actions[0, 1, 1] = 1.0  # env 1 asks for a hold at the first step
    venv = make_native_vec_env(ENV, CFG, 2, seed=0, wrapper_kwargs=WK)
    assert venv.action_space.shape == (2,)
    obs_v = [venv.reset()]
    infos_v = []
    for a in actions:
        o, _, d, infos = venv.step(a)
        obs_v.append(o)
        infos_v.append((d, infos))
    for i in range(2):
        env = make_env(ENV, CFG, WK)
        o, _ = env.reset(seed=i)
        np.testing.assert_array_equal(o, obs_v[0][i])
        for k, a in enumerate(actions):
            o, _, term, trunc, info = env.step(a[i])
            done, vinfos = infos_v[k][0][i], infos_v[k][1][i]
            assert done == (term or trunc)
            if done:
                np.testing.assert_array_equal(o, vinfos["terminal_observation"])
                for key in INDEX_KEYS:
                    assert vinfos[f"max_{key}"] == info[f"max_{key}"]
                assert vinfos["episode"]["l"] == info["episode"]["l"]
                o, _ = env.reset()
            np.testing.assert_array_equal(o, obs_v[k + 1][i])
    held = make_env(ENV, CFG, WK)
    held.reset(seed=1)
    _, _, _, _, info = held.step(actions[0, 1])
    assert info["hold"], "a hold request while a hold is possible holds"
    _, _, _, _, info = held.step(np.array([0.0, -1.0], dtype=np.float32))
    assert info["hold"], "a hold once begun is kept"


def test_native_seeds_stay_below_the_held_out_range() -> None:
    with pytest.raises(ValueError, match="validation seeds"):
        make_native_vec_env(ENV, CFG, 16, seed=99)
