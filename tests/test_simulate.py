"""railwind.simulate: symmetry, reproducibility, outcomes and input validation."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import railwind
from railwind.errors import ParameterError, SimulationDiverged
from railwind.physics import dofs

SHORT = dict(duration_s=1.5, eval_length_m=50.0)


@pytest.mark.parametrize("creep", ["linear", "nonlinear"])
def test_straight_perfect_track_stays_centred(creep):
    # symmetry law: tangent, level, perfect track, no wind: the vehicle stays centred (every
    # lateral/roll/yaw DOF zero to round-off) and left/right wheel loads stay equal
    r = railwind.simulate(
        150.0, radius_m=math.inf, cant_rad=0.0, wind_speed_ms=0.0, irregularities="none", creep=creep, **SHORT
    )
    lateral = [i for i, n in enumerate(dofs.DOF_NAMES) if n.split(".")[1] in ("y", "phi", "psi")]
    assert np.abs(r.x[:, lateral]).max() < 1e-12
    np.testing.assert_allclose(r.P_N[:, 0::2], r.P_N[:, 1::2], rtol=1e-12)
    np.testing.assert_allclose(r.Q_N[:, 0::2], -r.Q_N[:, 1::2], rtol=1e-12)
    assert r.outcome == "completed"


def _indices(seed):
    # 4 s: the wind ramps in after the irregularities, from t = 1.66 s at 120 km/h
    return railwind.simulate(
        120.0,
        wind_speed_ms=10.0,
        wind_angle_deg=60.0,
        irregularities="low",
        seed=seed,
        duration_s=4.0,
        eval_length_m=50.0,
    )


def test_same_seed_bit_identical_and_different_seeds_differ():
    a, b, c = _indices(5), _indices(5), _indices(6)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.P_N, b.P_N)
    assert not np.array_equal(a.x, c.x)
    assert not np.array_equal(a.aero[:, 3], c.aero[:, 3])  # different turbulence


def test_same_seed_bit_identical_across_processes():
    code = (
        "import railwind, hashlib;"
        "r = railwind.simulate(120.0, wind_speed_ms=10.0, wind_angle_deg=60.0,"
        " irregularities='low', seed=5, duration_s=4.0, eval_length_m=50.0);"
        "print(hashlib.sha256(r.x.tobytes() + r.P_N.tobytes()).hexdigest())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    import hashlib

    a = _indices(5)
    assert out.stdout.strip() == hashlib.sha256(a.x.tobytes() + a.P_N.tobytes()).hexdigest()


def test_summary_fields_and_json():
    r = _indices(1)
    s = r.summary
    for key in (
        "max_derailment_quotient",
        "max_offload_factor",
        "max_overturn_factor",
        "outcome",
        "safe",
        "window_s",
        "dt_s",
        "steps",
    ):
        assert key in s
    json.dumps(s)
    assert s["steps"] == round(4.0 / 5e-4)
    df = r.to_dataframe()
    assert "c.phi" in df and "QP.w11L" in df and "D.w22" in df
    np.testing.assert_array_equal(df["c.phi"].to_numpy(), r.dof("c.phi"))


def test_strong_gusty_cross_wind_overturns():
    # spec §10.12: gusty 90-degree wind at U = 17.2 m/s lifts all windward wheels and the 8 t car
    # rolls over; the simulator reports it as an outcome, with the time, not as numbers
    r = railwind.simulate(
        120.0,
        wind_speed_ms=25.0,
        wind_angle_deg=90.0,
        irregularities="low",
        duration_s=6.0,
        eval_length_m=50.0,
    )
    assert r.outcome in ("overturned", "derailed")
    assert r.summary["outcome_time_s"] is not None
    assert not r.safe


def test_divergence_is_reported():
    kw = dict(dt_s=4e-3, check_dt=False, wind_speed_ms=0.0, irregularities="low", **SHORT)
    with pytest.raises(SimulationDiverged, match="diverged"):
        railwind.simulate(120.0, **kw)
    r = railwind.simulate(120.0, on_divergence="report", **kw)
    assert r.outcome == "diverged" and r.summary["max_offload_factor"] is None and not r.safe


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(speed_kmh=0.0), r"speed_kmh=0\.0 is outside the allowed range \[3\.6, 1000\]"),
        (dict(speed_kmh=-10.0), r"speed_kmh=-10\.0"),
        (dict(speed_kmh=float("nan")), r"speed_kmh=nan"),
        (dict(radius_m=-5.0), r"radius_m=-5\.0"),
        (dict(wind_angle_deg=200.0), r"wind_angle_deg=200\.0 .*\[0, 180\]"),
        (dict(wind_speed_ms=-1.0), r"wind_speed_ms=-1\.0"),
        (dict(irregularities="medium"), r"irregularities='medium' .*'none', 'low', 'high'"),
        (dict(creep="magic"), r"creep='magic' is not allowed.*'nonlinear', 'linear', 'paper'"),
        (dict(preset_name="tgv"), r"preset='tgv' .*'appendix2', 'loaded'"),
        (dict(switches="fancy"), r"switches='fancy' .*'physical', 'paper'"),
        (dict(dt_s=0.05), r"dt_s=0\.05 is outside"),
        (dict(dt_s=4e-3), r"dt_s=0\.004 exceeds the RK4 stability limit"),
        (dict(seed=-1), r"seed=-1"),
    ],
)
def test_bad_input_raises_clear_error(kwargs, match):
    args = dict(speed_kmh=120.0, **SHORT)
    args.update(kwargs)
    with pytest.raises(ParameterError, match=match):
        railwind.simulate(args.pop("speed_kmh"), **args)


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("mass_kg", 0.0, r"CarBodyParams\.mass_kg=0\.0 is outside the allowed range \(0, inf\)"),
        ("mass_kg", -5.0, r"mass_kg=-5\.0"),
        ("I_x_kgm2", float("nan"), r"I_x_kgm2=nan"),
    ],
)
def test_bad_parameters_rejected(field, value, match):
    from railwind.physics.params import CarBodyParams

    with pytest.raises(ParameterError, match=match):
        CarBodyParams(**{field: value})


def test_bad_stiffness_and_unknown_switch_field():
    from railwind.physics.params import SuspensionParams, switch_preset

    with pytest.raises(ParameterError, match=r"SuspensionParams\.K_sy_N_m=0\.0"):
        SuspensionParams(K_sy_N_m=0.0)
    with pytest.raises(ParameterError, match=r"unknown switches field 'creeep'"):
        switch_preset("physical", creeep="linear")


def test_paper_switch_set_runs():
    # spec §14.9: the paper set (linear_stiff contact at dt = 1e-4 s, zero initial state, ...)
    r = railwind.simulate(
        120.0, switches="paper", wind_speed_ms=0.0, irregularities="none", duration_s=0.5, eval_length_m=10.0
    )
    assert r.summary["dt_s"] == 1e-4 and r.config["contact"] == "linear_stiff"
    assert r.outcome in ("completed", "wheel_lift")


@pytest.mark.parametrize("speed_kmh", [43.2, 80.0, 102.6])
def test_equilibrium_with_bump_stop_in_contact(speed_kmh):
    # At these speeds on the paper's curve the car sits ~57-62 mm inwards, in contact with the
    # 40 mm bump stop; Newton straddled the kink until the solver used continuation.
    r = railwind.simulate(
        speed_kmh, wind_speed_ms=0.0, irregularities="none", duration_s=0.2, eval_length_m=10.0
    )
    assert r.dof("c.y")[0] < -0.040
    assert r.outcome == "completed"


def test_wind_to_property_validates():
    from tests.conftest import make_sim

    sim = make_sim()
    sim.wind_to = -1
    assert sim.wind_to == -1
    with pytest.raises(ParameterError, match=r"wind_to=0 is not allowed"):
        sim.wind_to = 0


def test_runs_of_one_seed_share_rails_and_turbulence_as_fresh_draws():
    """The rails and turbulence of a seed are drawn once and kept for the next runs of that seed
    (a risk study's two wind directions): the same values as a fresh draw, shared read-only,
    and other seeds get their own."""
    from railwind import simulation

    kw = dict(speed_kmh=120.0, wind_speed_ms=12.0, irregularities="high", eval_length_m=50.0)
    a, b = (simulation.prepare_simulation(seed=11, wind_to=wt, **kw) for wt in (1, -1))
    c = simulation.prepare_simulation(seed=12, wind_to=1, **kw)
    assert a.sim.irregularities is b.sim.irregularities
    assert not np.array_equal(a.sim.irregularities.values, c.sim.irregularities.values)
    assert not a.sim.irregularities.values.flags.writeable
    simulation._profile.cache_clear()
    simulation._turbulence.cache_clear()
    fresh = simulation.prepare_simulation(seed=11, wind_to=-1, **kw)
    assert fresh.sim.irregularities is not b.sim.irregularities
    np.testing.assert_array_equal(fresh.sim.irregularities.values, b.sim.irregularities.values)
    np.testing.assert_array_equal(fresh.sim.irregularities.slopes, b.sim.irregularities.slopes)
    for name in ("along_ms", "vertical_ms"):
        np.testing.assert_array_equal(getattr(fresh.sim.wind, name), getattr(b.sim.wind, name))
        np.testing.assert_array_equal(getattr(a.sim.wind, name), getattr(b.sim.wind, name))
