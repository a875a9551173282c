"""railwind/SpeedAdvisory-v1 (issue 10): checks, reproducibility, the task's semantics."""

from __future__ import annotations

import math
import multiprocessing as mp
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import railwind  # noqa: F401  (registers the ids)
from railwind.envs.speed_advisory_v1 import (
    HOLD_MARGIN_M,
    LEVEL_OBSERVATIONS,
    V1_REWARD_TERMS,
    SpeedAdvisoryV1Env,
    truncated_weibull_pdf,
)
from railwind.errors import ParameterError

ENV_ID = "railwind/SpeedAdvisory-v1"


def _episode(level: int, seed: int, n_steps: int, action: float = 0.3, **kw):
    env = gym.make(ENV_ID, level=level, **kw)
    obs, info = env.reset(seed=seed)
    out = [obs]
    infos = [info]
    for _ in range(n_steps):
        obs, r, term, trunc, info = env.step(np.array([action], dtype=np.float32))
        out.append(obs)
        infos.append(info)
        if term or trunc:
            break
    return np.array(out), [(i["worst_index"], i["s_m"], i["speed_kmh"], i["cost"]) for i in infos]


def _spawned_episode(args):
    obs, infos = _episode(*args)
    return obs, infos


@pytest.mark.parametrize("level", [0, 1, 2])
def test_gymnasium_and_sb3_check_env_without_warnings(level):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(gym.make(ENV_ID, level=level).unwrapped, skip_render_check=True)
        sb3_check(gym.make(ENV_ID, level=level), warn=True)


@pytest.mark.parametrize("level", [0, 1, 2])
def test_same_seed_bit_identical_also_in_a_spawned_process(level):
    obs_a, info_a = _episode(level, 7, 4)
    obs_b, info_b = _episode(level, 7, 4)
    assert np.array_equal(obs_a, obs_b) and info_a == info_b
    with mp.get_context("spawn").Pool(1) as pool:
        obs_c, info_c = pool.apply(_spawned_episode, ((level, 7, 4),))
    assert np.array_equal(obs_a, obs_c) and info_a == info_c
    obs_d, _ = _episode(level, 8, 0)
    assert not np.array_equal(obs_a[0], obs_d[0])  # a different seed, a different episode


@pytest.mark.parametrize("level", [0, 1, 2])
def test_pickle_round_trip_continues_identically(level):
    env = gym.make(ENV_ID, level=level).unwrapped
    env.reset(seed=3)
    env.step(np.array([0.5], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(2):
        a = env.step(np.array([0.1], dtype=np.float32))
        b = clone.step(np.array([0.1], dtype=np.float32))
        assert np.array_equal(a[0], b[0]) and a[1] == b[1] and a[4]["worst_index"] == b[4]["worst_index"]


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("level", 3),
        ("min_speed_kmh", -5.0),
        ("cost_mode", "chanse"),
        ("hold_delay_s", float("nan")),
        ("observations", ["anemometer", "wind"]),
        ("load", "half"),
        ("wind_speed_max_ms", 100.0),
    ],
)
def test_bad_config_values_name_the_key(key, value):
    with pytest.raises(ParameterError, match=key):
        gym.make(ENV_ID, **{key: value})
    with pytest.raises(ParameterError, match=key):
        gym.make(ENV_ID, config={key: value})


def test_unknown_keyword_is_a_type_error_and_unknown_config_key_a_parameter_error():
    with pytest.raises(TypeError, match="unexpected keyword argument 'levle'.*'level'"):
        gym.make(ENV_ID, levle=1)
    with pytest.raises(ParameterError, match="levle"):
        gym.make(ENV_ID, config={"levle": 1})
    with pytest.raises(ParameterError, match="wind_sped_ms"):
        gym.make(ENV_ID).reset(seed=0, options={"wind_sped_ms": 3.0})


def test_level_aliases_and_observation_blocks():
    for n in range(3):
        env = gym.make(f"railwind/SpeedAdvisoryL{n}-v1").unwrapped
        assert env.level == n and env.observation_types == LEVEL_OBSERVATIONS[n]
    assert "forecast_crosswind" in gym.make(ENV_ID, level=1).unwrapped.observation_names
    assert "forecast_crosswind" not in gym.make(ENV_ID, level=2).unwrapped.observation_names
    env = gym.make(ENV_ID, observations=["oracle", "kinematics"], oracle_windows=3).unwrapped
    assert env.observation_types == ("kinematics", "oracle")  # canonical order
    assert env.observation_space.shape == (6 + 3,)


def test_levels_1_and_2_share_the_physics_of_a_seed():
    # the observation blocks differ, the wind, rails and load do not
    _, info1 = _episode(1, 11, 3)
    _, info2 = _episode(2, 11, 3)
    assert info1 == info2


def test_forecast_is_the_true_future_max_crosswind_without_noise():
    env = gym.make(ENV_ID, level=1, forecast_noise_ms=0.0, anemometer_noise_ms=0.0).unwrapped
    obs, _ = env.reset(seed=5)
    for _ in range(3):
        obs, *_ = env.step(np.array([0.0], dtype=np.float32))
    k = int(round(env.sim.t_s / 0.05))
    truth = env._wind.along_ms[k : k + 401].max() * env.crosswind_factor()
    got = obs[env.observation_names.index("forecast_crosswind")] * 30.0
    assert got == pytest.approx(truth, rel=1e-6)


def test_chance_cost_is_one_at_the_first_exceedance_only():
    env = gym.make(ENV_ID, level=0, wind_speed_ms=16.0, wind_direction_deg=90.0, load="empty").unwrapped
    env.reset(seed=0)
    costs, violated = [], []
    while True:
        _, r, term, trunc, info = env.step(env.action_for_speed(120.0))
        costs.append(info["cost"])
        worst = max(info["derailment_quotient"], info["offload_factor"], info["overturn_factor"])
        violated.append(worst >= 0.8)
        # exact: the env adds the named terms in V1_REWARD_TERMS order, as sum() does
        assert r == sum(info[k] for k in V1_REWARD_TERMS)
        if term or trunc:
            break
    assert any(violated) and sum(costs) == 1.0 == info["episode_cost"]
    assert costs.index(1.0) == violated.index(True)


def test_hold_is_safe_ends_the_episode_and_costs_the_delay():
    env = gym.make(ENV_ID, level=1, wind_speed_ms=14.0, load="empty").unwrapped
    _, info = env.reset(seed=2)
    assert env.hold_available()
    steps = 0
    while True:
        _, r, term, trunc, info = env.step(np.array([-1.0], dtype=np.float32))
        steps += 1
        if term or trunc:
            break
    assert info["outcome"] == "held" and term and not trunc and info["episode_cost"] == 0.0
    assert env.sim.s_m <= env.exposed_start_m - HOLD_MARGIN_M
    assert info["trip_time_s"] == pytest.approx(env.sim.t_s + env.config["hold_delay_s"])
    assert info["reward_hold"] == pytest.approx(-env.config["hold_delay_s"] / 60.0)
    # the stop from the 120 km/h line speed at 1 m/s^2 takes 33.3 s; the last 0.33 m/s are below
    # V_min = 1 m/s, where the brakes hold the train
    assert steps == math.floor(120.0 / 3.6 / 1.0)


def test_a_late_hold_request_advises_the_lowest_speed():
    env = gym.make(ENV_ID, level=0, wind_speed_ms=0.0).unwrapped
    env.reset(seed=0)
    env.step(env.action_for_speed(120.0))  # past the last point from which it could stop
    assert not env.hold_available()
    _, _, _, _, info = env.step(np.array([-1.0], dtype=np.float32))
    assert not info["hold"] and info["accel_ms2"] == -1.0  # braking towards 40 km/h, no hold
    for _ in range(30):
        _, _, term, _, info = env.step(np.array([-1.0], dtype=np.float32))
    assert info["speed_kmh"] == pytest.approx(40.0)


def test_episode_lengths_at_the_line_speed_and_the_lowest_speed():
    env = gym.make(ENV_ID, level=0, wind_speed_ms=0.0, anemometer_noise_ms=0.0).unwrapped
    lengths = {}
    for v in (40.0, 120.0):
        env.reset(seed=0)
        n = 0
        while True:
            *_, term, trunc, info = env.step(env.action_for_speed(v))
            n += 1
            if term or trunc:
                break
        assert info["outcome"] == "arrived" and info["trip_time_s"] == pytest.approx(n * 1.0)
        lengths[v] = n
    assert 30 <= lengths[120.0] < lengths[40.0] <= 100


def test_importance_weights_reweight_the_uniform_climate_to_the_truncated_weibull():
    from scipy import integrate, stats

    assert integrate.quad(truncated_weibull_pdf, 0.0, 14.0, args=(8.0, 2.0, 14.0))[0] == pytest.approx(1.0)
    env = SpeedAdvisoryV1Env(wind_climate="uniform")
    rng = np.random.default_rng(0)
    u, w = np.array([env._draw_mean_wind(env.config, rng) for _ in range(20000)]).T
    assert u.max() <= 14.0 and np.mean(w) == pytest.approx(1.0, abs=4 * np.std(w) / np.sqrt(u.size))
    # E_uniform[w f(U)] = E_weibull[f(U)], here f = U
    tw = stats.truncweibull_min(2.0, 0.0, 14.0 / 8.0, scale=8.0)
    assert np.mean(w * u) == pytest.approx(tw.mean(), abs=4 * np.std(w * u) / np.sqrt(u.size))
    env_w = SpeedAdvisoryV1Env()
    draws = np.array([env_w._draw_mean_wind(env_w.config, rng)[0] for _ in range(4000)])
    assert stats.kstest(draws, tw.cdf).pvalue > 1e-3


def test_hindsight_oracle_row_is_consistent_with_its_replays():
    from railwind.envs import hindsight_oracle

    df = hindsight_oracle(
        ENV_ID,
        [0],
        speeds_kmh=[120.0, 40.0],
        level=0,
        wind_speed_ms=15.0,
        wind_direction_deg=90.0,
        load="empty",
    )
    row = df.iloc[0]
    assert row["worst_120"] >= 0.8 > row["worst_40"] and row["worst_hold"] < 0.8
    assert row["feasible"] and row["best_action"] == "40" and row["best_speed_kmh"] == 40.0
    assert 60.0 < row["best_trip_time_s"] <= 100.0


def _synthetic_cwc():
    import pandas as pd

    rows = []
    for load, base in (("empty", 20.0), ("loaded", 30.0)):
        for d in (-120.0, -90.0, -60.0, 60.0, 90.0, 120.0):
            for v in np.arange(40.0, 121.0, 10.0):
                # weaker at 90 deg and at speed, stronger from the left (d > 0) than the right
                u = base - 0.1 * v - (4.0 if abs(d) == 90.0 else 0.0) + (1.0 if d > 0 else 0.0)
                rows.append({"load": load, "direction_deg": d, "speed_kmh": v, "u_crit_ms": u})
    return pd.DataFrame(rows)


def test_cwc_rule_posts_the_fastest_grid_speed_with_the_margin_or_holds():
    from railwind.envs.rules import CWCRule

    rule = CWCRule(_synthetic_cwc(), margin=0.1)
    # empty, 90 deg to the left: U_crit(V) = 17 - 0.1 V; need 1.1 * 8 = 8.8 -> V <= 82 -> 80
    assert rule.restriction_kmh(8.0, 90.0, "empty") == 80.0
    # 75 deg, between 60 (U_crit 21 - 0.1 V) and 90 (17 - 0.1 V): the envelope reads 90 deg's;
    # linear: 19 - 0.1 V >= 8.8 -> 100
    assert rule.restriction_kmh(8.0, 75.0, "empty") == 80.0
    linear = CWCRule(_synthetic_cwc(), margin=0.1, interpolation="linear")
    assert linear.restriction_kmh(8.0, 75.0, "empty") == 100.0
    assert rule.restriction_kmh(8.0, 60.0, "empty") == 120.0  # on a table direction: 21 - 12 >= 8.8
    assert rule.restriction_kmh(8.0, 50.0, "empty") == 120.0  # outside: the nearest, 60 deg
    assert rule.restriction_kmh(8.0, -90.0, "empty") == 70.0  # right side: 16 - 0.1 V
    assert rule.restriction_kmh(8.0, 90.0, "loaded") == 120.0
    assert rule.restriction_kmh(12.0, 90.0, "empty") is None  # 13.2 > U_crit(40) = 13: hold
    assert CWCRule(_synthetic_cwc(), margin=0.0).restriction_kmh(12.0, 90.0, "empty") == 50.0
    with pytest.raises(ParameterError, match="margin"):
        CWCRule(_synthetic_cwc(), margin=-0.1)


def test_cwc_rule_policy_keeps_the_restriction_posted_at_the_reset():
    from railwind.envs.rules import CWCRule, CWCRulePolicy

    env = gym.make(ENV_ID, level=1, wind_speed_ms=8.0, wind_direction_deg=90.0, load="empty")
    policy = CWCRulePolicy(CWCRule(_synthetic_cwc(), margin=0.1))
    obs, _ = env.reset(seed=0)
    actions = []
    for _ in range(3):
        actions.append(policy(obs, env))
        obs, *_ = env.step(actions[-1])
    assert policy.posted_kmh in (70.0, 80.0)  # 8 m/s measured with 0.5 m/s noise
    assert all(np.array_equal(a, env.unwrapped.action_for_speed(policy.posted_kmh)) for a in actions)


def test_hindsight_oracle_fastest_search_in_workers():
    from railwind.envs import hindsight_oracle

    df = hindsight_oracle(
        ENV_ID, [0, 1], speeds_kmh=[120.0, 40.0], search="fastest", n_workers=2, level=0, wind_speed_ms=0.0
    )
    assert list(df["seed"]) == [0, 1] and (df["best_action"] == "120").all()
    assert df["worst_40"].isna().all() and df["worst_hold"].isna().all()  # not needed, not run
    assert (df["best_trip_time_s"] == 45.0).all()
    with pytest.raises(ParameterError, match="search"):
        hindsight_oracle(ENV_ID, [0], search="some")


def test_study_report_reads_the_committed_results():
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, str(repo / "benchmarks" / "v1_task_study.py"), "report"],
        capture_output=True,
        text=True,
        cwd=repo,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "level 2, 200 seeds: feasible 1.000" in out.stdout and "| hold |" in out.stdout


def test_level_0_runs_on_the_fixed_rails_of_the_cwc_levels_1_and_2_draw_them():
    def rails(seed, **kw):
        env = SpeedAdvisoryV1Env(**kw)
        env.reset(seed=seed)
        return env.sim.irregularities.values

    cwc_rails = rails(0, level=0, rails="drawn")  # the rails v1_cwc_table runs on (seed 0)
    assert np.array_equal(rails(123, level=0), cwc_rails)
    assert np.array_equal(rails(5, level=1, rails="fixed"), cwc_rails)
    assert not np.array_equal(rails(123, level=1), rails(124, level=1))
    assert not np.array_equal(rails(123, level=0, rails="drawn"), cwc_rails)
