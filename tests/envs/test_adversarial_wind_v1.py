"""railwind/AdversarialWind-v1: registration, both env checkers, the reward's terms, common random
numbers (no gust = the baseline exactly), determinism, the gust's arrival, bad input."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import railwind  # noqa: F401  (registers the environments)
from railwind.analysis.stress import GustSpace
from railwind.envs.adversarial_wind_v1 import AdversarialWindV1Env, _GustedWind
from railwind.errors import ParameterError

#: A short section (~8 s at 100 km/h) so an episode costs ~0.1-0.3 s.
SHORT = {
    "speed_advisory": {
        "route": {
            "name": "short",
            "line_speed_kmh": 120.0,
            "segments": [
                {"type": "tangent", "length_m": 70.0},
                {"type": "transition", "length_m": 40.0},
                {
                    "type": "curve",
                    "length_m": 110.0,
                    "radius_m": 6250.0,
                    "cant_rad": 0.0873,
                    "direction": "right",
                },
            ],
        },
        "time_limit_s": 20.0,
    },
    "position_range_m": (0.0, 80.0),
}


@pytest.fixture(scope="module")
def env():
    return gym.make("railwind/AdversarialWind-v1", config=SHORT).unwrapped


def test_registered_beside_v0():
    assert "railwind/AdversarialWind-v1" in gym.registry and "railwind/AdversarialWind-v0" in gym.registry


def test_both_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check

    # the checkers run many episodes on fresh seeds (each also runs its baseline): 2 s episodes
    cfg = {**SHORT, "speed_advisory": {**SHORT["speed_advisory"], "time_limit_s": 2.0}}
    env = gym.make("railwind/AdversarialWind-v1", config=cfg).unwrapped
    check_env(env, skip_render_check=True)
    sb3_check(env, warn=True)


def test_no_gust_is_the_baseline_and_reward_is_its_terms(env):
    env.reset(seed=3)
    a = np.array([0.0, -1.0, 0.0, 0.0, 0.0], dtype=np.float32)  # amplitude 0
    _, r, term, trunc, info = env.step(a)
    assert term and not trunc
    assert r == 0.0 and info["worst_index"] == info["baseline_index"]  # common random numbers
    env.reset(seed=3)
    _, r, _, _, info = env.step(np.array([0.0, 1.0, -0.6, 0.0, 0.0], dtype=np.float32))
    assert r == info["reward_worst_index"] - info["reward_baseline"]
    assert r > 0.05  # a full-budget (10.8 m/s) gust on a 7 m/s mean wind raises the worst index
    assert info["gusts"][0]["amplitude_ms"] == pytest.approx(GustSpace().budget.peak_ms)


def test_defaults_are_the_stress_scenario():
    # one source of truth: the gust space and the wind of railwind.analysis.stress
    from railwind.analysis.stress import DEFAULT_OPTIONS
    from railwind.envs.adversarial_wind_v1 import DEFAULT_TRAIN_CONFIG, FIELDS

    space = GustSpace()
    assert FIELDS["n_gusts"].default == space.n_gusts
    assert (FIELDS["gust_peak_ms"].default, FIELDS["gust_integral_m"].default) == (
        space.budget.peak_ms,
        space.budget.integral_m,
    )
    for k in ("duration_range_s", "rise_fraction_range", "direction_range_deg"):
        assert tuple(FIELDS[k].default) == getattr(space, k)
    assert FIELDS["train_speed_kmh"].default == DEFAULT_OPTIONS["speed_kmh"]
    assert DEFAULT_TRAIN_CONFIG["wind_speed_ms"] == DEFAULT_OPTIONS["wind_speed_ms"]
    assert DEFAULT_TRAIN_CONFIG["wind_direction_deg"] == DEFAULT_OPTIONS["wind_angle_deg"]
    assert DEFAULT_TRAIN_CONFIG["turbulence"] == DEFAULT_OPTIONS["turbulence"]


def test_same_seed_same_episode_and_preview_shows_the_turbulence():
    # the default scenario is steady (the stress scenario's); with turbulence the preview shows it
    cfg = {**SHORT, "speed_advisory": {**SHORT["speed_advisory"], "turbulence": True}}
    env = gym.make("railwind/AdversarialWind-v1", config=cfg).unwrapped
    a = np.array([0.3, 0.8, -0.2, 0.1, 0.5], dtype=np.float32)
    obs0, _ = env.reset(seed=11)
    r0 = env.step(a)[1]
    obs1, _ = env.reset(seed=11)
    r1 = env.step(a)[1]
    assert r0 == r1 and np.array_equal(obs0, obs1)
    obs2, _ = env.reset(seed=12)
    assert not np.array_equal(obs0[-18:-2], obs2[-18:-2])  # other turbulence ahead


def test_gust_peak_meets_the_train_at_its_position(env):
    # at constant speed the arrival predicted at any step start is s_peak / V after the start
    env.reset(seed=0)
    inner = env.train_env
    g = env.decode(np.array([0.0, 1.0, -0.6, 0.0, 0.0]))
    w = _GustedWind(inner._wind, inner, g, [150.0])
    w._update_peaks(0.0)
    assert w.t_peaks[0] == pytest.approx(150.0 / (100.0 / 3.6), rel=1e-12)
    assert g[0].position_m == pytest.approx(40.0)
    assert math.isclose(g[0].amplitude_ms, GustSpace().budget.peak_ms)  # D = 2 s: the peak binds


def test_bad_input(env):
    env.reset(seed=0)
    with pytest.raises(ParameterError, match=r"action must be 5 finite numbers"):
        env.step(np.zeros(3))
    with pytest.raises(ParameterError, match=r"unknown .*key 'gust_peak'.*'gust_peak_ms'"):
        AdversarialWindV1Env({"gust_peak": 3.0})
    with pytest.raises(ParameterError, match=r"gust_peak_ms"):
        AdversarialWindV1Env({"gust_peak_ms": 0.0})
    fresh = AdversarialWindV1Env(SHORT)
    with pytest.raises(gym.error.ResetNeeded):
        fresh.step(np.zeros(5))
