"""railwind/SpeedAdvisory-v0: API checkers, seeding, pickling, reward/cost sums, agreement with
railwind.simulate, bad input, standstill, symmetry."""

from __future__ import annotations

import hashlib
import math
import pickle
import re
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import railwind
import railwind.envs  # noqa: F401  (registers the ids)
from railwind.envs.speed_advisory import COST_TERMS, REWARD_TERMS, SpeedAdvisoryEnv, load_scenario
from railwind.errors import ParameterError

REPO = Path(__file__).resolve().parents[2]
PAPER = str(REPO / "envs" / "paper_curve.toml")

#: Warnings the two checkers may raise without failing the test, with the reason. Empty: both
#: checkers run on ``env.unwrapped`` (the ecosystem notes: a wrapped env draws gymnasium's
#: "different from the unwrapped version" warning, which says nothing about the env), spaces are
#: finite float32 Boxes, the action Box is [-1, 1], reset's seed defaults to None, obs/info are
#: fresh objects each call and render modes are declared, so none of their other warnings apply.
ALLOWED_WARNINGS: tuple[tuple[str, str], ...] = ()


def _check_no_unexpected_warnings(record) -> None:
    def allowed(message: str) -> bool:
        return any(re.search(pattern, message) for pattern, _why in ALLOWED_WARNINGS)

    bad = [str(w.message) for w in record if not allowed(str(w.message))]
    assert not bad, bad


@pytest.mark.parametrize("env_id", ["railwind/SpeedAdvisory-v0", "railwind/AdversarialWind-v0"])
def test_both_checkers_pass_without_warnings(env_id):
    env = gym.make(
        env_id,
        config={"time_limit_s": 20.0} if "Speed" in env_id else {"speed_advisory": {"time_limit_s": 20.0}},
    )
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
    _check_no_unexpected_warnings(record)


def test_control_interval_is_an_integer_number_of_physics_steps():
    env = gym.make("railwind/SpeedAdvisory-v0")
    assert env.unwrapped.dt == 0.1 and env.unwrapped.n_substeps == 200
    assert SpeedAdvisoryEnv(control_dt_s=0.25, physics_dt_s=2.5e-4).n_substeps == 1000
    with pytest.raises(ValueError, match=r"control_dt_s=0.1234 is not an integer multiple"):
        SpeedAdvisoryEnv(control_dt_s=0.1234)
    with pytest.raises(ValueError, match=r"control_dt_s=0.0001 is not an integer multiple"):
        SpeedAdvisoryEnv(control_dt_s=1e-4)


def _episode(seed: int, n: int = 25, **config) -> tuple[list, list, list]:
    env = SpeedAdvisoryEnv({"wind_speed_ms": [6.0, 12.0], **config})
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    obs_l, rew_l, info_l = [obs], [], []
    for _ in range(n):
        obs, r, te, tr, info = env.step(rng.uniform(-1, 1, size=1).astype(np.float32))
        obs_l.append(obs)
        rew_l.append(r)
        info_l.append(info)
        if te or tr:
            break
    return obs_l, rew_l, info_l


def _digest(obs_l, rew_l) -> str:
    h = hashlib.sha256()
    for o in obs_l:
        h.update(np.asarray(o).tobytes())
    h.update(np.asarray(rew_l).tobytes())
    return h.hexdigest()


def test_same_seed_bit_identical_and_different_seeds_differ():
    a, b, c = _episode(7), _episode(7), _episode(8)
    assert _digest(*a[:2]) == _digest(*b[:2])
    assert [i["derailment_quotient"] for i in a[2]] == [i["derailment_quotient"] for i in b[2]]
    assert _digest(*a[:2]) != _digest(*c[:2])
    # the disturbances themselves: wind record and rails
    e1, e2 = SpeedAdvisoryEnv(), SpeedAdvisoryEnv()
    e1.reset(seed=1)
    e2.reset(seed=2)
    assert not np.array_equal(e1._wind.along_ms, e2._wind.along_ms)
    assert e1._wind.mean_ms != e2._wind.mean_ms
    v1, v2 = e1.sim.irregularities.values, e2.sim.irregularities.values
    assert v1.shape == v2.shape and not np.array_equal(v1, v2)
    e2.reset(seed=1)
    assert np.array_equal(e1._wind.along_ms, e2._wind.along_ms)
    assert np.array_equal(v1, e2.sim.irregularities.values)


@pytest.mark.slow
def test_same_seed_bit_identical_in_a_spawned_process():
    code = (
        f"import sys; sys.path.insert(0, {str(REPO)!r});"
        "from tests.envs.test_speed_advisory import _episode, _digest;"
        "print(_digest(*_episode(7)[:2]))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == _digest(*_episode(7)[:2])


def test_pickle_round_trip_mid_episode():
    env = SpeedAdvisoryEnv(wind_speed_ms=10.0)
    env.reset(seed=3)
    for _ in range(5):
        env.step([0.2])
    clone = pickle.loads(pickle.dumps(env))
    for a in (0.5, -0.3, 0.0):
        o1, r1, t1, u1, i1 = env.step([a])
        o2, r2, t2, u2, i2 = clone.step([a])
        assert np.array_equal(o1, o2) and r1 == r2 and (t1, u1) == (t2, u2)
        assert i1 == i2
    # a fresh pickled env (before reset) works in the copy too
    fresh = pickle.loads(pickle.dumps(SpeedAdvisoryEnv()))
    assert fresh.reset(seed=0)[0] in fresh.observation_space


@pytest.mark.parametrize("cost_mode", ["indicator", "margin"])
def test_reward_and_cost_terms_sum_exactly(cost_mode):
    # strong wind so that costs occur; no termination on the hard limit so the run goes on
    env = SpeedAdvisoryEnv(
        route=PAPER,
        initial_speed_kmh=100.0,
        wind_speed_ms=14.0,
        wind_direction_deg=-90.0,
        wind_direction_frame="track",
        cost_mode=cost_mode,
        terminate_derailment_quotient=None,
        reward_cost_weight=0.5,
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    running, saw_cost = 0.0, False
    for _ in range(60):
        _, reward, te, tr, info = env.step(rng.uniform(-1, 1, 1))
        total = 0.0
        for name in REWARD_TERMS:
            total += info[name]
        assert reward == total
        cost = 0.0
        for name in COST_TERMS:
            cost += info[name]
        assert info["cost"] == cost and cost >= 0.0
        running += cost
        assert info["episode_cost"] == running
        assert info["reward_cost"] == -0.5 * cost
        saw_cost |= cost > 0
        if te or tr:
            break
    assert saw_cost


def _env_vs_simulate(speed_kmh: float, wind_ms: float, seconds: float):
    r = railwind.simulate(
        speed_kmh, wind_speed_ms=wind_ms, wind_angle_deg=90.0, duration_s=seconds, eval_length_m=50.0
    )
    env = SpeedAdvisoryEnv(load_scenario(PAPER), initial_speed_kmh=speed_kmh, wind_speed_ms=wind_ms)
    env.reset(seed=0)
    info: dict = {}
    for _ in range(int(round(seconds / env.dt))):
        _, _, te, tr, info = env.step([0.0])  # hold the speed
        if te or tr:
            break
    return r, info


def test_unsafe_operating_point_of_simulate_produces_cost():
    # 120 km/h on the paper's curve in a 20 m/s 90-degree wind: simulate finds it unsafe
    r, info = _env_vs_simulate(120.0, 20.0, 8.0)
    assert not r.safe
    assert info["episode_cost"] > 0.0
    assert info["outcome"] in ("overturned", "derailed", "hard_limit")


def test_safe_operating_point_of_simulate_produces_no_cost():
    r, info = _env_vs_simulate(72.0, 5.0, 8.0)
    assert r.safe and r.summary["max_offload_factor"] < 0.5
    assert info["episode_cost"] == 0.0 and info["outcome"] == "running"
    assert info["speed_kmh"] == pytest.approx(72.0)


def test_bad_actions_clear_errors_or_documented_clipping():
    env = SpeedAdvisoryEnv()
    with pytest.raises(gym.error.ResetNeeded):
        env.step([0.0])
    env.reset(seed=0)
    for bad in ([np.nan], [np.inf], [-np.inf], np.float32("nan")):
        with pytest.raises(ValueError, match="not finite"):
            env.step(bad)
    with pytest.raises(ValueError, match=r"shape \(1,\)"):
        env.step([0.0, 1.0])
    with pytest.raises(TypeError, match="action must be a number"):
        env.step("fast")
    twin = pickle.loads(pickle.dumps(env))
    o1, r1, *_, i1 = env.step([7.5])
    o2, r2, *_, i2 = twin.step(1.0)
    assert i1["action_clipped"] and not i2["action_clipped"]
    assert np.array_equal(o1, o2) and r1 == r2
    assert i1["accel_ms2"] == pytest.approx(0.3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        # a config key is a value (ParameterError); an unknown keyword argument is a TypeError
        # (tests/envs/test_registration.py)
        (dict(config=dict(contol_dt_s=0.1)), "did you mean 'control_dt_s'"),
        (dict(config=dict(wind_sped_ms=3.0)), "did you mean 'wind_speed_ms'"),
        (dict(control_dt_s=-0.1), r"control_dt_s=-0.1 is outside"),
        (dict(control_dt_s="fast"), "control_dt_s must be a number"),
        (dict(physics_dt_s=float("nan")), "physics_dt_s=nan must be finite"),
        (dict(initial_speed_kmh=[100.0, 50.0]), "low end exceeds the high end"),
        (dict(initial_speed_kmh=200.0), "exceeds max_speed_kmh"),
        (dict(irregularities="medium"), "choose one of"),
        (dict(cost_mode="indicatr"), "did you mean 'indicator'"),
        (dict(terminate_on_violation=1), "must be True or False"),
        (dict(preview_m=[500.0, 100.0]), "strictly increasing"),
        (dict(time_limit_s=0.05), "shorter than control_dt_s"),
        (dict(route="nowhere"), "neither a built-in route"),
        (dict(render_mode="human"), "render_mode='human' is not supported"),
    ],
)
def test_bad_configs_clear_errors(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        SpeedAdvisoryEnv(**kwargs)


def test_config_dict_and_make_kwargs_agree_and_errors_pass_through_make():
    a = gym.make("railwind/SpeedAdvisory-v0", config={"control_dt_s": 0.2}).unwrapped
    b = gym.make("railwind/SpeedAdvisory-v0", control_dt_s=0.2).unwrapped
    assert a.config == b.config and a.dt == 0.2
    with pytest.raises(ParameterError, match="did you mean 'time_limit_s'"):
        gym.make("railwind/SpeedAdvisory-v0", config={"time_limt_s": 5.0})
    env = SpeedAdvisoryEnv()
    with pytest.raises(ParameterError, match="did you mean 'wind_speed_ms'"):
        env.reset(options={"wind_speed": 3.0})
    _, info = env.reset(seed=0, options={"wind_speed_ms": 4.0, "irregularities": "none"})
    assert info["wind_mean_ms"] == 4.0 and info["irregularities"] == "none"


def test_scenario_file_documents_the_defaults():
    cfg = load_scenario(str(REPO / "envs" / "default.toml"))
    env = SpeedAdvisoryEnv(cfg)
    default = SpeedAdvisoryEnv()
    assert env.route == default.route
    assert {k: v for k, v in env.config.items() if k != "route"} == {
        k: v for k, v in default.config.items() if k != "route"
    }


def test_braking_to_standstill_and_restarting():
    env = SpeedAdvisoryEnv(
        initial_speed_kmh=10.0, wind_speed_ms=8.0, wind_direction_frame="track", wind_direction_deg=90.0
    )
    obs, _ = env.reset(seed=0)
    names = env.observation_names
    infos = []
    for _ in range(50):  # 0.6 m/s^2 brakes 2.78 m/s to below V_min = 1 m/s in 3 s
        obs, r, te, tr, info = env.step([-1.0])
        assert not (te or tr) and obs in env.observation_space and math.isfinite(r)
        infos.append(info)
    assert info["speed_kmh"] == 0.0 and obs[names.index("standstill")] == 1.0
    assert info["standstill_model"] in ("quasi_static", "held")
    assert info["reward_progress"] == 0.0
    s_stop = info["s_m"]
    for _ in range(3):  # standing: no motion, indices still evaluated and finite
        obs, r, te, tr, info = env.step([-0.2])
        assert info["s_m"] == s_stop and math.isfinite(info["offload_factor"])
    for _ in range(60):  # 0.3 m/s^2 for 6 s: back above V_min, integrated again
        obs, r, te, tr, info = env.step([1.0])
    assert info["speed_kmh"] > 3.6 and info["standstill_model"] == "integrated"
    assert info["s_m"] > s_stop and info["outcome"] == "running"


def _mirror_run(direction: str, wind_deg: float) -> list[dict]:
    route = {
        "segments": [
            {"type": "curve", "length_m": 3000.0, "radius_m": 800.0, "cant_rad": 0.08, "direction": direction}
        ]
    }
    env = SpeedAdvisoryEnv(
        route=route,
        initial_speed_kmh=90.0,
        irregularities="none",
        wind_speed_ms=9.0,
        wind_direction_deg=wind_deg,
        wind_direction_frame="track",
        turbulence=False,
        gust_rate_per_min=0.0,
        anemometer_noise_ms=0.0,
    )
    env.reset(seed=0)
    steps = [env.step([0.1]) for _ in range(20)]
    return [{**info, "step_reward": reward} for _, reward, _, _, info in steps]


def test_left_and_right_curves_are_mirror_images():
    right, left = _mirror_run("right", 60.0), _mirror_run("left", -60.0)
    for a, b in zip(right, left, strict=True):
        assert a["wind_side"] == -b["wind_side"] and a["wind_angle_deg"] == b["wind_angle_deg"]
        for key in ("derailment_quotient", "offload_factor", "overturn_factor", "step_reward"):
            assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12)


def test_truncation_at_end_of_route_and_time_limit():
    short = {"segments": [{"type": "tangent", "length_m": 30.0}]}
    env = SpeedAdvisoryEnv(route=short, initial_speed_kmh=108.0, wind_speed_ms=0.0)
    env.reset(seed=0)
    for k in range(20):  # noqa: B007 (k is checked after the loop)
        *_, te, tr, info = env.step([0.0])
        if tr:
            break
    assert not te and info["outcome"] == "end_of_route" and k == 9  # 30 m at 30 m/s
    with pytest.raises(gym.error.ResetNeeded):
        env.step([0.0])
    env = SpeedAdvisoryEnv(time_limit_s=0.5, wind_speed_ms=0.0)
    env.reset(seed=0)
    steps = [env.step([0.0]) for _ in range(5)]
    assert steps[-1][3] and steps[-1][4]["outcome"] == "time_limit"
    assert not any(s[3] for s in steps[:-1])


def test_terminate_on_violation_ends_at_first_breach():
    env = SpeedAdvisoryEnv(
        route=PAPER,
        initial_speed_kmh=120.0,
        wind_speed_ms=20.0,
        wind_direction_deg=90.0,
        wind_direction_frame="track",
        terminate_on_violation=True,
    )
    env.reset(seed=0)
    for _ in range(100):
        _, r, te, tr, info = env.step([0.0])
        if te or tr:
            break
    assert te and info["cost"] > 0.0 and info["episode_cost"] == info["cost"]
    assert info["reward_termination"] == -10.0


def test_render_ansi_and_observation_names():
    env = gym.make("railwind/SpeedAdvisory-v0", render_mode="ansi")
    env.reset(seed=0)
    env.step([0.0])
    assert "km/h" in env.render()
    names = env.unwrapped.observation_names
    assert len(names) == env.observation_space.shape[0] == 27
    assert names[:5] == ("speed", "accel", "speed_limit", "curvature", "cant")
