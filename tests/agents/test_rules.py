"""The v1 rules of agents/baselines.py and the fit's bookkeeping (agents/tune_rule.py), without
running episodes: decisions on hand-made observations, figures on a hand-filled outcome table."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cma")
pytest.importorskip("gymnasium")
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from agents.baselines import V1CWC, TunedRule, build_rule, first_observation  # noqa: E402
from agents.tune_rule import Candidates, score  # noqa: E402

V1 = "railwind/SpeedAdvisory-v1"


def test_cwc_margin_lowers_the_posted_speed_and_holds_when_nothing_qualifies() -> None:
    first = {"wind_mean_ms": 10.0, "direction_deg": 90.0, "load": "empty"}
    speeds = [V1CWC(m).decide_kmh(first) for m in (0.0, 0.2, 0.5)]
    assert speeds[0] >= speeds[1] >= speeds[2]
    # U_crit of every grid speed is below 60 m/s: the rule holds
    assert V1CWC(0.0).decide_kmh({**first, "wind_mean_ms": 60.0}) is None
    assert isinstance(build_rule("cwc_m0.2", env_id=V1, level=1), V1CWC)


def test_tuned_rule_reads_its_level_information_and_band() -> None:
    rule = TunedRule([0.0, 0.5, 0.0, 0.0], "forecast")
    calm = {
        "wind_mean_ms": 2.0,
        "wind_gust_ms": 3.0,
        "forecast_ms": 2.0,
        "direction_deg": 90.0,
        "load": "empty",
    }
    assert rule.decide_kmh(calm) == 120.0
    # the forecast's cross-wind over abs(sin theta): at 90 deg the wind speed itself
    assert rule.info_wind_ms({**calm, "forecast_ms": 12.0}) == pytest.approx(12.0)
    assert rule.margin_for({**calm, "direction_deg": -100.0}) == 0.0  # within 15 deg of 90
    assert rule.margin_for({**calm, "direction_deg": 65.0}) == 0.5
    with pytest.raises(ValueError, match="4 expected"):
        TunedRule([0.1], "mean")


def test_several_sources_take_the_largest_need_and_one_source_is_cwc() -> None:
    first = {
        "wind_mean_ms": 9.0,
        "wind_gust_ms": 12.0,
        "forecast_ms": 13.0,
        "direction_deg": -75.0,
        "load": "loaded",
    }
    rule = TunedRule([0.1] * 4, "mean", extra={"forecast": [0.0, 0.2, 0.0, 0.0], "gust": [-1.0] * 4})
    fc = 13.0 / abs(math.sin(math.radians(-75.0)))
    assert rule.slot(first) == 3  # loaded, 15 deg or more off 90
    assert rule.need_ms(first) == max(1.1 * 9.0, 1.0 * fc)  # the gust is off (margin -1)
    for m in (0.0, 0.3, 0.65):
        for u in (2.0, 8.0, 11.0, 13.5):
            f = {**first, "wind_mean_ms": u}
            assert TunedRule([m] * 4, "mean").decide_kmh(f) == V1CWC(m).decide_kmh(f)
    with pytest.raises(ValueError, match=">= -1"):
        TunedRule([-1.5] * 4, "mean")


def test_candidates_on_a_filled_table() -> None:
    """The vectorised decisions equal TunedRule's; figures and score read the table only."""
    from agents.common import speed_action
    from agents.outcomes import OutcomeTable

    table = OutcomeTable(V1, {"level": 1}, None)
    names = table.unwrapped.observation_names
    base, _ = table.env.reset(seed=1)
    winds = {1: (3.0, 0.0), 2: (11.0, 1.0), 3: (13.0, 0.0)}  # seed: (mean wind, loaded)
    for seed, (u, loaded) in winds.items():
        obs = base.copy()
        obs[names.index("wind_mean")], obs[names.index("wind_gust")] = u / 30.0, 1.3 * u / 30.0
        obs[names.index("forecast_crosswind")], obs[names.index("loaded")] = 1.4 * u / 30.0, loaded
        table.first[seed] = obs
    cands = Candidates(table, [1, 2, 3], ("mean", "forecast"))
    x = np.array([0.2, 0.2, 0.2, 0.2, 0.0, 0.1, -1.0, 0.3])
    rule = TunedRule([0.2] * 4, "mean", extra={"forecast": [0.0, 0.1, -1.0, 0.3]})
    for seed, c in zip([1, 2, 3], cands.choice(x), strict=True):
        v = rule.decide_kmh(first_observation(table.first[seed], table.env))
        assert (None if c == cands.speeds.size else cands.speeds[c]) == v
        a = speed_action(table.env, v / 3.6) if v is not None else cands.actions[-1]
        table.rows[(seed, float(a[0]))] = {
            "violation": seed == 3,
            "mean_speed_kmh": 10.0 * seed,
            "trip_time_s": 1.0,
        }
    ((value, viol, speed, trip),) = score(cands, [x], limit=0.5)
    assert (viol, speed, trip) == (pytest.approx(1 / 3), pytest.approx(20.0), 1.0)
    assert value == -speed and table.replays == 0  # feasible at a 50 % limit; nothing replayed
    assert score(cands, [x], limit=0.1)[0][0] > 1000.0  # infeasible ranks below every feasible
