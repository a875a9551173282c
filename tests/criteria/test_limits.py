"""The limit-set machinery: the Criterion record, the one verdict, needs_speed, one LIMIT.

Expected numbers are hand arithmetic written out in each test.
"""

from __future__ import annotations

import numpy as np
import pytest

from railwind import criteria as cr
from railwind.criteria.record import Maximum
from railwind.errors import ParameterError

P_S = 16000.0  # a static wheel load with exact binary fractions [N]
DT = 1e-3  # [s]


def test_criterion_margins_and_strictness():
    # hand: margin = 0.8 - 0.6 = 0.2, relative 0.2 / 0.8 = 0.25
    c = cr.Criterion(0.6, 0.8, True, "w11L", 1.5, "x").as_dict()
    assert c["margin"] == pytest.approx(0.2) and c["relative_margin"] == pytest.approx(0.25)
    assert c["passed"] and c["comparison"] == "<" and c["unit"] == "-"
    # at the limit: a strict criterion fails, a non-strict one passes
    assert not cr.Criterion(0.5, 0.5, True, "w11L", 0.0, "x").passed
    assert cr.Criterion(0.5, 0.5, False, "w11L", 0.0, "x").passed
    # at(): location and time from the maximum, the value scaled (N -> kN)
    m = Maximum(12000.0, 2.5, "w12", (3, 1))
    k = cr.Criterion.at(m, 17.0, strict=False, description="sum Y", scale=1000.0, unit="kN")
    assert (k.value, k.location, k.time_s, k.unit) == (12.0, "w12", 2.5, "kN")


def test_aggregate_is_the_verdict_of_evaluate_limits():
    crit = {
        "a": cr.Criterion(0.7, 0.8, True, "w11L", 0.0, "a").as_dict(),  # relative margin 0.125
        "b": cr.Criterion(5.0, 10.0, False, "w12", 0.0, "b", "kN").as_dict(),  # 0.5
    }
    v = cr.aggregate(crit)
    assert v["passed"] and v["critical"] == "a" and v["min_relative_margin"] == pytest.approx(0.125)
    crit["b"] = cr.Criterion(11.0, 10.0, False, "w12", 0.0, "b", "kN").as_dict()  # -0.1, failed
    v = cr.aggregate(crit)
    assert not v["passed"] and v["critical"] == "b" and v["min_relative_margin"] == pytest.approx(-0.1)
    # evaluate_limits reports exactly aggregate's verdict
    t = np.arange(200) * DT
    P, Q = np.full((200, 8), P_S), np.zeros((200, 8))
    P[:, 0] = 4000.0  # hand: offload (16000 - 4000) / 16000 = 0.75
    for name, ls in cr.LIMIT_SETS.items():
        ev = cr.evaluate_limits(name, t, P, Q, P_S, speed_ms=20.0, window_start_s=0.0, dt_s=DT)
        rec = cr.LoadRecord.from_arrays(t, P, Q, P_S, window_start_s=0.0, dt_s=DT, speed_ms=20.0)
        v = cr.aggregate(ls.evaluate(rec))
        assert {k: ev[k] for k in v} == v, name


def test_a_set_that_needs_the_speed_requires_it():
    t = np.arange(200) * DT
    P, Q = np.full((200, 8), P_S), np.zeros((200, 8))
    assert cr.LIMIT_SETS["en14363"].needs_speed
    with pytest.raises(ParameterError, match="'en14363' needs the running speed: pass speed_ms"):
        cr.evaluate_limits("en14363", t, P, Q, P_S, window_start_s=0.0, dt_s=DT)
    for name in ("paper", "en14067", "jnr"):  # these read no speed
        assert not cr.LIMIT_SETS[name].needs_speed
        assert cr.evaluate_limits(name, t, P, Q, P_S, window_start_s=0.0, dt_s=DT)["passed"]


def test_builtin_sets_in_column_order():
    # the order of the analyzer's columns, whatever the import order of the set modules
    assert list(cr.LIMIT_SETS)[:4] == ["paper", "en14363", "en14067", "jnr"]


def test_one_limit_everywhere():
    from railwind.analysis import plots as analysis_plots
    from railwind.envs.adversarial_wind import GustGame
    from railwind.envs.speed_advisory import FIELDS
    from railwind.telemetry import geometry

    assert cr.LIMIT == 0.8  # paper eq. (32a-c)
    assert cr.LIMIT_QP == cr.LIMIT_OFFLOAD == cr.LIMIT_OVERTURN == cr.LIMIT
    assert analysis_plots.LIMIT is cr.LIMIT
    assert FIELDS["cost_limit"].default == cr.LIMIT
    assert GustGame.reset.__defaults__[-1] == cr.LIMIT
    assert geometry.criticality.__defaults__[-1] == cr.LIMIT
