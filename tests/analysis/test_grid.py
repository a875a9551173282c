"""Grids: defaults, parsing, and bad input rejected before any work with field + allowed values."""

from __future__ import annotations

import math

import pytest

from railwind.analysis import CWCConfig, RiskConfig, SweepGrid, load_grid
from railwind.analysis._config import parse_number_list
from railwind.analysis.case import Case
from railwind.errors import ParameterError

from .conftest import run_cli


def test_default_grid_is_the_papers():
    g = SweepGrid()
    assert g.speeds_kmh == tuple(float(v) for v in range(60, 301, 20))
    assert g.angles_deg == (0.0, 30.0, 60.0, 90.0) and g.wind_speed_ms == (17.2,)
    assert g.irregularities == ("none", "low") and g.creep == ("linear", "nonlinear")
    cases = g.cases()
    assert len(cases) == 13 * 4 * 2 * 2 == 208
    # angle 0 is the paper's no-wind line
    assert {c.wind_speed_ms for c in cases if c.wind_angle_deg == 0.0} == {0.0}
    assert len({c.key() for c in cases}) == 208


def test_calm_cases_are_deduplicated_and_order_is_stable():
    g = SweepGrid(
        speeds_kmh=(100,),
        angles_deg=(0, 90),
        wind_speed_ms=(10, 20),
        irregularities=("none",),
        creep=("linear",),
    )
    cases = g.cases()
    assert [(c.wind_angle_deg, c.wind_speed_ms) for c in cases] == [(0, 0), (90, 10), (90, 20)]
    assert [c.key() for c in cases] == [c.key() for c in g.cases()]
    # 60 and 60.0 are the same case
    assert Case(60, 90, 17.2, "low", "linear", 0).key() == Case(60.0, 90.0, 17.2, "low", "linear", 0).key()


def test_parse_lists():
    assert parse_number_list("speeds_kmh", "60:300:20") == [float(v) for v in range(60, 301, 20)]
    assert parse_number_list("speeds_kmh", "60, 80,100:140:20") == [60, 80, 100, 120, 140]
    assert parse_number_list("seeds", "0:3", integer=True) == [0, 1, 2, 3]
    with pytest.raises(ParameterError, match="speeds_kmh='60,x' is not a list of numbers"):
        parse_number_list("speeds_kmh", "60,x")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            dict(speeds_kmh=(60, -60)),
            r"speeds_kmh\[1\]=-60(\.0)? is outside the allowed range \[3.6, 1000\] km/h",
        ),
        (dict(angles_deg=(0, 200)), r"angles_deg\[1\]=200(\.0)? is outside the allowed range \[0, 180\] deg"),
        (dict(angles_deg=(-1,)), r"angles_deg\[0\]=-1(\.0)? is outside the allowed range \[0, 180\] deg"),
        (
            dict(limit_set="en1234"),
            r"limit_set='en1234' is not allowed; choose one of 'paper', 'en14363', "
            r"'en14067', 'jnr'",
        ),
        (
            dict(irregularities=("medium",)),
            r"irregularities\[0\]='medium' is not allowed; choose one of "
            r"'none', 'low', 'high'",
        ),
        (dict(creep=("kalker",)), r"creep\[0\]='kalker' is not allowed"),
        (dict(seeds=(-1,)), r"seeds\[0\]=-1 must be a non-negative integer"),
        (dict(wind_to=(2,)), r"wind_to\[0\]=2 is not allowed; choose one of 1, -1"),
        (
            dict(wind_speed_ms=(70,)),
            r"wind_speed_ms\[0\]=70(\.0)? is outside the allowed range \[0, 60\] m/s",
        ),
        (dict(speeds_kmh=()), r"speeds_kmh must not be empty"),
        (dict(radius_m=50.0), r"radius_m=50.0 is outside the allowed range \[100, inf\] m"),
        (dict(preset="heavy"), r"preset='heavy' is not allowed; choose one of 'appendix2', 'loaded'"),
        (dict(aero_table="nope"), r"aero_table: .*'sin2', 'bluff_box', 'low_yaw'"),
    ],
)
def test_bad_grid_values_name_field_and_allowed_values(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        SweepGrid(**kwargs)


def test_toml_grid_and_unknown_key(tmp_path):
    good = tmp_path / "grid.toml"
    good.write_text(
        "speeds_kmh = [60, 100]\nangles_deg = [0, 90]\nwind_speed_ms = 20.0\n"
        'irregularities = ["none"]\ncreep = ["linear"]\nradius_m = inf\ncant_rad = 0.0\n'
    )
    g = load_grid(good, eval_length_m=50.0)
    assert g.speeds_kmh == (60.0, 100.0) and g.wind_speed_ms == (20.0,) and math.isinf(g.radius_m)
    assert g.eval_length_m == 50.0 and len(g.cases()) == 4
    bad = tmp_path / "bad.toml"
    bad.write_text("speeds_kmh = [60]\nspeed_kmh = 3\n")
    with pytest.raises(
        ParameterError,
        match=r"unknown key 'speed_kmh' in .*bad.toml; allowed keys: "
        r"aero_table, angles_deg, .*speeds_kmh, .*wind_to",
    ):
        load_grid(bad)
    nested = tmp_path / "nested.toml"
    nested.write_text("[grid]\nspeeds_kmh = [60]\n")
    with pytest.raises(ParameterError, match="unknown key 'grid'"):
        load_grid(nested)


def test_other_configs_validate_too():
    with pytest.raises(ParameterError, match="angles_deg must not contain 0"):
        CWCConfig(angles_deg=(0, 90))
    with pytest.raises(ParameterError, match="scenario='calm' is not allowed"):
        CWCConfig(scenario="calm")
    with pytest.raises(ParameterError, match="criterion='x' is not allowed"):
        CWCConfig(criterion="x")
    with pytest.raises(ParameterError, match="n_samples=0 must be an integer >= 1"):
        RiskConfig(n_samples=0)
    with pytest.raises(ParameterError, match=r"speed_kmh=-5 is outside the allowed range"):
        RiskConfig(speed_kmh=-5)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("--speeds-kmh=-60,80",), "speeds_kmh[0]=-60.0 is outside the allowed range [3.6, 1000] km/h"),
        (("--angles-deg", "0,181"), "angles_deg[1]=181.0 is outside the allowed range [0, 180] deg"),
        (("--limit-set", "foo"), "limit_set='foo' is not allowed; choose one of 'paper', 'en14363'"),
    ],
)
def test_cli_rejects_bad_grid_before_any_work(tmp_path, args, match):
    out = tmp_path / "out"
    r = run_cli("sweep", *args, "--out", str(out))
    assert r.returncode == 2, r.stderr
    assert match in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()  # nothing written, nothing run


def test_cli_rejects_unknown_toml_key(tmp_path):
    cfg = tmp_path / "g.toml"
    cfg.write_text("speeds_kmh = [60]\nangle_deg = [90]\n")
    out = tmp_path / "out"
    r = run_cli("sweep", "--config", str(cfg), "--out", str(out))
    assert r.returncode == 2
    assert "unknown key 'angle_deg'" in r.stderr and "allowed keys: aero_table, angles_deg" in r.stderr
    assert not out.exists()
