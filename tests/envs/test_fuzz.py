"""Hypothesis fuzz over configs and action sequences: the only exceptions that escape are the
documented validation errors (ParameterError, a ValueError; TypeError for wrong types), and
every step that runs keeps the API invariants."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from railwind.envs.adversarial_wind import AdversarialWindEnv
from railwind.envs.speed_advisory import COST_TERMS, REWARD_TERMS, SpeedAdvisoryEnv
from railwind.errors import ParameterError

SHORT_ROUTE = {
    "segments": [
        {"type": "tangent", "length_m": 40.0},
        {"type": "transition", "length_m": 30.0},
        {
            "type": "curve",
            "length_m": 200.0,
            "radius_m": 400.0,
            "cant_rad": 0.12,
            "direction": "left",
            "speed_limit_kmh": 70.0,
        },
    ]
}


finite = st.floats(-1e3, 1e3, allow_nan=False)
weird = st.one_of(
    finite,
    st.just(float("nan")),
    st.just(float("inf")),
    st.text(max_size=3),
    st.none(),
    st.booleans(),
    st.lists(finite, max_size=3),
)

CONFIG = st.fixed_dictionaries(
    {},
    optional={
        "route": st.sampled_from(["default", "paper_curve", SHORT_ROUTE]),
        "control_dt_s": st.sampled_from([0.05, 0.1, 0.2]),
        "physics_dt_s": st.sampled_from([5e-4, 2.5e-4]),
        "initial_speed_kmh": st.one_of(st.floats(0.0, 150.0), st.just([20.0, 140.0])),
        "max_speed_kmh": st.floats(150.0, 300.0),
        "max_traction_ms2": st.floats(0.05, 3.0),
        "max_braking_ms2": st.floats(0.05, 3.0),
        "irregularities": st.sampled_from(["none", "low", "high", "random"]),
        "irregularity_channels": st.sampled_from(["default", "full"]),
        "wind_speed_ms": st.one_of(st.none(), st.floats(0.0, 40.0), st.just([0.0, 30.0])),
        "wind_direction_deg": st.one_of(st.none(), st.floats(-360.0, 360.0)),
        "wind_direction_frame": st.sampled_from(["geographic", "track"]),
        "turbulence": st.booleans(),
        "gust_rate_per_min": st.floats(0.0, 30.0),
        "cost_mode": st.sampled_from(["indicator", "margin"]),
        "terminate_on_violation": st.booleans(),
        "terminate_on_wheel_lift": st.booleans(),
        "terminate_derailment_quotient": st.one_of(st.none(), st.floats(0.1, 3.0)),
        "creep": st.sampled_from([None, "linear", "nonlinear", "paper"]),
        "preview_m": st.lists(st.floats(0.0, 2000.0), max_size=5, unique=True).map(sorted),
        "index_noise_std": st.floats(0.0, 0.5),
    },
)
#: One key corrupted (a wrong-typed or out-of-range value, or an unknown key) in a quarter of
#: the examples: the error must be a documented validation error.
CORRUPT = st.one_of(
    st.none(),
    st.none(),
    st.none(),
    st.tuples(st.sampled_from(sorted(SpeedAdvisoryEnv.default_config()) + ["unknown_key"]), weird),
)
ACTIONS = st.lists(
    st.one_of(st.floats(-3.0, 3.0), st.just(float("nan")), st.just(float("inf")), st.just(1e30)),
    min_size=1,
    max_size=12,
)


def _run(env, actions, action_dim: int, terms: tuple[str, ...]) -> None:
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space
    for a in actions:
        try:
            obs, r, te, tr, info = env.step(np.full(action_dim, a))
        except ParameterError as e:  # documented: non-finite actions
            assert not math.isfinite(a) and "not finite" in str(e)
            continue
        assert obs in env.observation_space and obs.dtype == np.float32
        assert math.isfinite(r)
        total = 0.0
        for name in terms:
            total += info[name]
        assert r == total
        cost = 0.0
        for name in COST_TERMS:
            cost += info[name]
        assert info["cost"] == cost >= 0.0
        if te or tr:
            break


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(config=CONFIG, corrupt=CORRUPT, actions=ACTIONS)
def test_speed_advisory_fuzz(config, corrupt, actions):
    config = {**config, "time_limit_s": 1.0}
    if corrupt is not None:
        config[corrupt[0]] = corrupt[1]
    try:
        env = SpeedAdvisoryEnv(config)
        _run(env, actions, 1, REWARD_TERMS)
    except (ParameterError, TypeError) as e:  # the documented validation errors
        assert str(e)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    gust=st.fixed_dictionaries(
        {},
        optional={
            "gust_max_ms": st.one_of(st.floats(0.0, 40.0), weird),
            "gust_budget_ms_s": st.one_of(st.floats(0.0, 100.0), weird),
            "gust_rate_max_ms2": st.one_of(st.floats(0.1, 50.0), weird),
            "train_policy": st.sampled_from(["constant_speed", "line_speed", "x"]),
            "train_speed_kmh": st.one_of(st.floats(3.6, 150.0), weird),
        },
    ),
    actions=ACTIONS,
)
def test_adversarial_wind_fuzz(gust, actions):
    from railwind.envs.adversarial_wind import ADVERSARY_REWARD_TERMS

    try:
        env = AdversarialWindEnv({**gust, "speed_advisory": {"time_limit_s": 1.0}})
        _run(env, actions, 2, ADVERSARY_REWARD_TERMS)
    except (ParameterError, TypeError) as e:
        assert str(e)
