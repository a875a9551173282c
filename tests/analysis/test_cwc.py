"""Characteristic wind curves: monotone where the physics says so, and the bracket ends are
safe / unsafe when simulated directly."""

from __future__ import annotations

import numpy as np
import pytest

import railwind
from railwind import criteria
from railwind.analysis import CWCConfig, run_cwc
from railwind.analysis.case import SLOW_RAMP_S, simulate_wind_series
from railwind.physics.wind import cosine_ramp
from railwind.simulation import WIND_RAMP_S

QUICK = dict(angles_deg=(90.0,), eval_length_m=150.0, tol_ms=0.5)


def _en14067(result, speed_kmh):
    s = result.summary
    return criteria.evaluate_limits(
        "en14067",
        result.t_s,
        result.P_N,
        result.Q_N,
        result.static_wheel_load_N,
        speed_ms=speed_kmh / 3.6,
        window_start_s=s["window_s"][0],
        dt_s=s["dt_s"],
    )


def test_wind_series_mirror_reproduces_simulate(compiled):
    # the wind-series path of simulate() used by the steady and gust scenarios: a constant series
    # is the steady wind without turbulence, bit for bit
    kw = dict(
        wind_angle_deg=60.0, irregularities="low", creep="nonlinear", seed=3, wind_to=-1, eval_length_m=40.0
    )
    ref = railwind.simulate(150.0, wind_speed_ms=14.0, turbulence=False, **kw)
    got = simulate_wind_series(
        150.0,
        lambda t, tr, tw: np.full(t.shape, 14.0),
        duration=lambda tr, tw: ref.summary["duration_s"],
        wind_speed_ms=14.0,
        **kw,
    )
    assert np.array_equal(got.x, ref.x) and np.array_equal(got.P_N, ref.P_N)
    assert got.summary.pop("wind_series") and not ref.summary.pop("wind_series")
    assert got.summary == ref.summary


@pytest.fixture(scope="module")
def curves(tmp_path_factory):
    # +1 over the whole range and both directions above the balance speed (263 km/h)
    cfg = CWCConfig(speeds_kmh=(100.0, 200.0, 280.0, 320.0), wind_to=(1, -1), **QUICK)
    return run_cwc(cfg, tmp_path_factory.mktemp("cwc"), workers=2, progress=False)


def test_curve_monotone_where_physics_says(curves):
    """With the wind towards the outer rail (wind_to = +1) the lateral acceleration of the curve,
    a = V^2/R - g phi (cant excess below the balance speed, deficiency above), pushes the same way
    as the wind and grows monotonically with V: the windward (inner) wheels unload more at
    higher speed, so less wind is needed, U_crit decreases with V. Above the balance speed
    sqrt(g R phi) = 263 km/h this direction is the worse one (spec §14.7), so the reported curve
    decreases there."""
    assert 250 < curves.balance_speed_kmh < 270
    d = curves.by_direction
    plus = d[d["wind_to"] == 1].sort_values("speed_kmh")
    assert (plus["status"] == "converged").all()
    assert np.all(np.diff(plus["u_crit_ms"].to_numpy()) < 0), plus[["speed_kmh", "u_crit_ms"]]
    s = curves.summary.sort_values("speed_kmh")
    above = s[s["speed_kmh"] > curves.balance_speed_kmh]
    assert (above["worse_wind_to"] == 1).all()
    assert np.all(np.diff(above["u_crit_ms"].to_numpy()) < 0)
    # below the balance speed the cant excess makes the other direction the worse one at 100 km/h
    assert int(s[s["speed_kmh"] == 100.0]["worse_wind_to"].iloc[0]) == -1
    assert (curves.out / "figures" / "cwc.png").is_file()


def test_points_below_and_above_the_curve_simulated_directly(curves):
    row = curves.by_direction.query("speed_kmh == 200.0 and wind_to == 1").iloc[0]
    lo, hi = float(row["u_safe_ms"]), float(row["u_unsafe_ms"])
    assert lo < row["u_crit_ms"] < hi and hi - lo <= 0.5
    for U, safe in ((lo, True), (hi, False)):
        r = simulate_wind_series(
            200.0,
            lambda t, tr, tw, U=U: U * cosine_ramp(t, tr, SLOW_RAMP_S),
            duration=lambda tr, tw: tw + 150.0 / (200.0 / 3.6),
            window_delay_s=SLOW_RAMP_S - WIND_RAMP_S,
            wind_speed_ms=U,
            wind_angle_deg=90.0,
            irregularities="none",
            creep="nonlinear",
            wind_to=1,
            eval_length_m=150.0,
        )
        ev = _en14067(r, 200.0)
        assert ev["passed"] is safe, (U, ev["criteria"])


def test_curve_scales_with_the_cross_wind_component(tmp_path):
    # With the sin^2 coefficient tables every aerodynamic load is (1/2) rho (U sin theta)^2 C
    # (spec §14.8), so the run at (U, theta) is the run at (U sin theta, 90 deg): the critical
    # wind speed at 30 deg is twice that at 90 deg (to the bisection tolerance).
    cfg = CWCConfig(speeds_kmh=(200.0,), wind_to=(1,), **{**QUICK, "angles_deg": (90.0, 30.0)})
    res = run_cwc(cfg, tmp_path, workers=2, progress=False, plots=False)
    u = res.by_direction.set_index("wind_angle_deg")["u_crit_ms"]
    assert u[30.0] * np.sin(np.radians(30.0)) == pytest.approx(u[90.0], abs=cfg.tol_ms)


def test_step_scenario_matches_plain_simulate(tmp_path):
    cfg = CWCConfig(speeds_kmh=(160.0,), wind_to=(1,), scenario="step", **QUICK)
    res = run_cwc(cfg, tmp_path, workers=1, progress=False, plots=False)
    row = res.by_direction.iloc[0]
    for U, safe in ((row["u_safe_ms"], True), (row["u_unsafe_ms"], False)):
        r = railwind.simulate(
            160.0,
            wind_speed_ms=float(U),
            wind_angle_deg=90.0,
            turbulence=False,
            irregularities="none",
            creep="nonlinear",
            wind_to=1,
            eval_length_m=150.0,
            on_divergence="report",
        )
        passed = _en14067(r, 160.0)["passed"] and r.outcome not in ("overturned", "derailed")
        assert passed is safe
    # resumable: a second call computes nothing and gives the same curve
    again = run_cwc(cfg, tmp_path, workers=1, progress=False, plots=False)
    assert again.n_computed == 0
    assert again.by_direction.equals(res.by_direction)


def test_a_case_the_model_cannot_run_is_no_verdict(tmp_path):
    # 250 km/h on R = 600 m (a_nc = 7 m/s^2): no quasi-static start state exists, every case is an
    # error row. That is no verdict: the chain must say "error", not U_crit = 0 ("unsafe without
    # wind"), and the summary must not report a critical wind for that point.
    cfg = CWCConfig(speeds_kmh=(250.0,), wind_to=(1,), radius_m=600.0, cant_rad=0.1, **QUICK)
    res = run_cwc(cfg, tmp_path, workers=1, progress=False)
    assert (res.by_direction["status"] == "error").all()
    assert res.by_direction["u_crit_ms"].isna().all()
    assert res.summary["status"].tolist() == ["error"]
