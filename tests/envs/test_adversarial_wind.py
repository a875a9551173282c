"""railwind/AdversarialWind-v0 and the two-player wrappers: gust bounds and budget, reward sums,
harm done by gusts, train policies."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import railwind.envs  # noqa: F401  (registers the ids)
from railwind.envs.adversarial_wind import (
    ADVERSARY_REWARD_TERMS,
    AdversarialWindEnv,
    AdversarialWindWrapper,
    ConstantSpeedPolicy,
    LineSpeedPolicy,
    ProtagonistWrapper,
)
from railwind.envs.speed_advisory import SpeedAdvisoryEnv
from railwind.errors import ParameterError

CALM = {
    "wind_speed_ms": 6.0,
    "wind_direction_deg": 90.0,
    "wind_direction_frame": "track",
    "gust_rate_per_min": 0.0,
    "time_limit_s": 30.0,
}


def test_gust_rate_limit_and_budget():
    env = AdversarialWindEnv(
        speed_advisory=CALM, gust_budget_ms_s=20.0, gust_max_ms=12.0, gust_rate_max_ms2=8.0
    )
    env.reset(seed=0)
    g_prev, left_prev = 0.0, 20.0
    for _ in range(60):
        _, r, te, tr, info = env.step([1.0, 0.0])
        g = info["gust_ms"]
        assert 0.0 <= g <= 12.0 and abs(g - g_prev) <= 8.0 * env.dt + 1e-12
        used = left_prev - info["gust_budget_left_ms_s"]
        assert used == pytest.approx(min(0.5 * (g + g_prev) * env.dt, left_prev), abs=1e-12)
        assert info["gust_budget_left_ms_s"] >= 0.0
        g_prev, left_prev = g, info["gust_budget_left_ms_s"]
        if te or tr:
            break
    # spent; the gust rose, held, then died away within the rate limit
    assert left_prev < 0.8 * 0.1**2 / 8 + 1e-9 and g_prev < 0.5


def test_adversary_reward_terms_sum_and_return_is_worst_index_growth():
    env = AdversarialWindEnv(speed_advisory={**CALM, "wind_speed_ms": 8.0}, train_speed_kmh=90.0)
    _, info0 = env.reset(seed=1)
    start = max(info0["derailment_quotient"], info0["offload_factor"], info0["overturn_factor"])
    ret, worst = 0.0, start
    rng = np.random.default_rng(1)
    for _ in range(40):
        _, r, te, tr, info = env.step(rng.uniform(-1, 1, 2))
        total = 0.0
        for name in ADVERSARY_REWARD_TERMS:
            total += info[name]
        assert r == total and info["reward_index_growth"] >= 0.0
        ret += r
        worst = max(worst, info["derailment_quotient"], info["offload_factor"], info["overturn_factor"])
        assert info["speed_kmh"] == pytest.approx(90.0)  # the train holds its speed
        if te or tr:
            break
    assert ret == pytest.approx((worst - start) / 0.8 + info["reward_outcome"], abs=1e-12)


def _worst(gust_action):
    env = AdversarialWindEnv(
        speed_advisory={**CALM, "wind_speed_ms": 8.0}, train_speed_kmh=100.0, gust_budget_ms_s=1e4
    )
    env.reset(seed=4)
    worst = 0.0
    for _ in range(40):
        *_, te, tr, info = env.step(gust_action)
        worst = max(worst, info["offload_factor"])
        if te or tr:
            break
    return worst


def test_gusts_do_harm():
    assert _worst([1.0, 0.0]) > _worst([-1.0, 0.0]) + 0.1


def test_bad_adversary_input():
    env = AdversarialWindEnv(speed_advisory=CALM)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not finite"):
        env.step([np.nan, 0.0])
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step([0.0])
    *_, info = env.step([3.0, -7.0])
    assert info["gust_action_clipped"] and info["gust_offset_deg"] == -90.0
    with pytest.raises(TypeError, match="did you mean 'gust_max_ms'"):
        AdversarialWindEnv(gust_max=3.0)
    with pytest.raises(ParameterError, match="did you mean 'time_limit_s'"):
        AdversarialWindEnv(speed_advisory={"time_limt_s": 3.0})


def test_train_policies_callable_line_speed_and_pickle():
    env = AdversarialWindEnv(speed_advisory=CALM, train_policy=lambda obs: np.array([-1.0]))
    env.reset(seed=0)
    *_, info = env.step([0.0, 0.0])
    assert info["accel_ms2"] == pytest.approx(-0.6)
    env = AdversarialWindEnv(speed_advisory={**CALM, "initial_speed_kmh": 60.0}, train_policy="line_speed")
    env.reset(seed=0)
    for _ in range(30):
        *_, info = env.step([-1.0, 0.0])
    assert info["speed_kmh"] > 60.0  # accelerating towards the 120 km/h line speed
    clone = pickle.loads(pickle.dumps(env))
    a, b = env.step([0.5, 0.2]), clone.step([0.5, 0.2])
    assert np.array_equal(a[0], b[0]) and a[1] == b[1] and a[4] == b[4]


def test_line_speed_policy_brakes_for_a_restriction():
    route = {
        "segments": [
            {"type": "tangent", "length_m": 300.0},
            {"type": "tangent", "length_m": 300.0, "speed_limit_kmh": 60.0},
        ]
    }
    env = SpeedAdvisoryEnv(route=route, initial_speed_kmh=80.0, wind_speed_ms=0.0)
    obs, _ = env.reset(seed=0)
    policy = LineSpeedPolicy()
    while True:
        obs, _, te, tr, info = env.step(policy(obs, env))
        if info["s_m"] >= 300.0:
            assert info["speed_kmh"] <= 61.0  # met at the start of the restriction
        if te or tr:
            break
    assert info["outcome"] == "end_of_route"


def test_two_player_wrappers():
    base = gym.make("railwind/SpeedAdvisory-v0", config=CALM)
    adv = AdversarialWindWrapper(base, ConstantSpeedPolicy(80.0), {"gust_max_ms": 10.0})
    obs, _ = adv.reset(seed=0)
    assert adv.action_space.shape == (2,) and obs in adv.observation_space
    obs, r, *_, info = adv.step(np.array([1.0, 0.5], dtype=np.float32))
    assert obs in adv.observation_space and info["gust_ms"] > 0.0 and r >= 0.0
    with pytest.raises(ParameterError, match="did you mean 'gust_max_ms'"):
        AdversarialWindWrapper(base, ConstantSpeedPolicy(80.0), {"gust_mx_ms": 1.0})

    prot = ProtagonistWrapper(
        gym.make("railwind/SpeedAdvisory-v0", config=CALM), adversary_policy=lambda o: np.array([1.0, 0.0])
    )
    obs, _ = prot.reset(seed=0)
    assert prot.action_space.shape == (1,) and obs in prot.observation_space
    obs, r, *_, info = prot.step(np.array([0.0], dtype=np.float32))
    assert info["gust_ms"] > 0.0 and "reward_progress" in info
    with pytest.raises(TypeError, match="SpeedAdvisory"):
        ProtagonistWrapper(gym.make("railwind/AdversarialWind-v0"))


def test_adversarial_scenario_file_documents_the_defaults():
    from pathlib import Path

    from railwind.envs.speed_advisory import load_scenario

    path = Path(__file__).resolve().parents[2] / "envs" / "adversarial_default.toml"
    env = AdversarialWindEnv(load_scenario(str(path)))
    default = AdversarialWindEnv()
    assert env.config == {**default.config, "speed_advisory": {"route": "default"}}
    assert env.train_env.config == default.train_env.config
