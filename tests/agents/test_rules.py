"""The v1 rules of agents/baselines.py and the fit's bookkeeping (agents/tune_rule.py), without
running episodes: decisions on hand-made observations, figures on a hand-filled outcome cache."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

pytest.importorskip("cma")
pytest.importorskip("gymnasium")
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from agents.baselines import V1CWC, TunedRule, build_rule  # noqa: E402
from agents.tune_rule import OutcomeCache, rule_figures  # noqa: E402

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


def test_rule_figures_on_a_filled_cache(tmp_path: Path) -> None:
    cache = OutcomeCache(V1, 1, "weibull", tmp_path / "none.csv")
    first = {
        "wind_mean_ms": 2.0,
        "wind_gust_ms": 3.0,
        "forecast_ms": 2.0,
        "direction_deg": 90.0,
        "load": "empty",
        "weight": 1.0,
    }
    for seed, viol in ((1, False), (2, True)):
        cache.first[seed] = {**first, "seed": seed}
        cache.rows[(seed, "120")] = {
            **first,
            "seed": seed,
            "action": "120",
            "violated": viol,
            "trip_time_s": 45.0 if not viol else math.nan,
        }
    viol, speed = rule_figures(TunedRule([0.0] * 4, "forecast"), cache, [1, 2])
    length = cache.env.unwrapped.route.length_m
    # one of two violates; the violating replay's trip time is the other seed's (same advice)
    assert viol == 0.5 and speed == pytest.approx(3.6 * length / 45.0)
    assert cache.replays == 0
