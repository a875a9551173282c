"""Routes: geometry, speed limits, TOML loading and validation, shipped scenario files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from railwind.envs.route import Route, Segment, builtin_route, load_route, route_from_dict
from railwind.errors import ParameterError

REPO = Path(__file__).resolve().parents[2]


def _s_curve() -> Route:
    return Route(
        (
            Segment("tangent", 100.0),
            Segment("transition", 50.0),
            Segment("curve", 200.0, radius_m=1000.0, cant_rad=0.1, direction="left", speed_limit_kmh=90.0),
            Segment("transition", 50.0),
            Segment("tangent", 100.0),
        ),
        line_speed_kmh=120.0,
    )


def test_clothoid_and_cant_ramp_are_linear_and_continuous():
    r = _s_curve()
    s = np.linspace(0.0, r.length_m, 5001)
    kappa, cant, vlim, heading = r.sample(s)
    # left-hand curve: negative curvature and cant (model frame), linear ramps in between
    assert kappa[(s > 150) & (s < 350)] == pytest.approx(-1e-3)
    assert cant[(s > 150) & (s < 350)] == pytest.approx(-0.1)
    assert r.at(125.0)[0] == pytest.approx(-0.5e-3) and r.at(125.0)[1] == pytest.approx(-0.05)
    assert np.max(np.abs(np.diff(kappa))) < 1e-3 * 0.1 / 50 * 2  # no jumps (C0)
    # heading is the integral of -kappa: trapezoid check and the closed form
    num = np.concatenate([[0.0], np.cumsum(-0.5 * (kappa[1:] + kappa[:-1]) * np.diff(s))])
    np.testing.assert_allclose(heading, num, atol=1e-9)
    assert heading[-1] == pytest.approx(1e-3 * (200.0 + 50.0), rel=1e-12)
    assert vlim[(s > 150) & (s < 350)] == pytest.approx(90.0 / 3.6)
    assert r.at(-5.0)[:2] == (0.0, 0.0) and r.at(1e4)[:2] == (0.0, 0.0)


def test_schedule_time_and_braking_curve():
    r = _s_curve()
    v1, v2 = 120 / 3.6, 90 / 3.6
    assert r.schedule_time_s(100.0) == pytest.approx(100.0 / v1)
    assert r.schedule_time_s(r.length_m) == pytest.approx(300.0 / v1 + 200.0 / v2)
    # 50 m before the 90 km/h curve at 0.5 m/s^2: sqrt(v2^2 + 2 * 0.5 * 50)
    assert r.braking_curve_ms(100.0, 0.5) == pytest.approx(math.sqrt(v2**2 + 50.0))
    assert r.braking_curve_ms(0.0, 0.5) == pytest.approx(math.sqrt(v2**2 + 150.0))
    assert r.braking_curve_ms(0.0, 5.0) == pytest.approx(v1)  # far enough: the limit


def test_default_route_has_the_paper_curve():
    r = builtin_route("default")
    curves = [s for s in r.segments if s.kind == "curve"]
    assert any(c.radius_m == 6250.0 and c.cant_rad == 0.0873 for c in curves)
    assert len({c.radius_m for c in curves}) >= 3
    assert {c.direction for c in curves} == {"left", "right"}
    assert 2000.0 < r.length_m < 6000.0
    assert r.segments[0].kind == "tangent"  # the start equilibrium is on straight track


@pytest.mark.parametrize("name", ["default", "paper_curve"])
def test_scenario_files_carry_the_builtin_routes(name):
    assert load_route(REPO / "envs" / f"{name}.toml") == builtin_route(name)


def test_round_trip_dict():
    r = builtin_route("default")
    assert route_from_dict(r.to_dict()) == r
    assert "R=6250 m" in r.describe()


@pytest.mark.parametrize(
    ("segments", "match"),
    [
        ([{"type": "tangnet", "length_m": 10}], "not allowed"),
        ([{"type": "tangent", "length_m": 10, "radius": 5}], "did you mean 'radius_m'"),
        ([{"type": "curve", "length_m": 10, "cant_rad": 0.1}], "needs 'radius_m'"),
        ([{"type": "curve", "length_m": 10, "radius_m": 50, "cant_rad": 0.1}], "radius_m=50"),
        ([{"type": "curve", "length_m": 10, "radius_m": 500, "cant_rad": 0.5}], "cant_rad=0.5"),
        ([{"type": "tangent", "length_m": -1}], "length_m=-1"),
        ([{"type": "tangent", "length_m": float("nan")}], "length_m=nan"),
        (
            [{"type": "transition", "length_m": 5}, {"type": "transition", "length_m": 5}],
            "two transitions",
        ),
        ([{"type": "tangent", "length_m": 5, "speed_limit_kmh": 0}], "speed_limit_kmh=0"),
        ([], "non-empty"),
    ],
)
def test_bad_routes_are_clear_errors(segments, match):
    with pytest.raises(ParameterError, match=match):
        route_from_dict({"segments": segments})


def test_bad_route_sources(tmp_path):
    with pytest.raises(ParameterError, match="did you mean 'line_speed_kmh'"):
        route_from_dict({"line_speed": 100, "segments": [{"type": "tangent", "length_m": 5}]})
    with pytest.raises(ParameterError, match="neither a built-in route"):
        load_route("nowhere")
    with pytest.raises(ParameterError, match="does not exist"):
        load_route(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[route\n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_route(bad)
    empty = tmp_path / "empty.toml"
    empty.write_text("[config]\n")
    with pytest.raises(ParameterError, match=r"no \[route\] table"):
        load_route(empty)
