"""The RK4 kernel: convergence order, agreement with scipy DOP853, step-size independence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from railwind.physics import dofs
from railwind.physics.integrator import EV_FIRST_LIFT_T, EV_LIFT_STEPS
from railwind.physics.irregularities import generate_irregularities
from railwind.physics.simulator import WindInput, max_stable_dt, rk4_amplification
from railwind.physics.wind import cosine_ramp, generate_turbulence
from tests.conftest import CURVE_CANT, CURVE_KAPPA, make_sim


def _kicked_linear_sim(dt):
    sim = make_sim(dt, creep="linear", flange=False, bump_stop=False)
    sim.x = sim.equilibrium(30.0, CURVE_KAPPA, CURVE_CANT)
    lam, a = sim.params.wheelset.conicity, sim.params.wheelset.a_m
    for w in dofs.WHEELSETS:
        sim.x[dofs.index(f"{w}.y")] += 1e-3
        sim.x[dofs.index(f"{w}.phi")] += lam * 1e-3 / a  # kinematic roll: no contact impulse
    return sim


def test_fourth_order_convergence():
    # Classical RK4 has global error O(dt^4): halving dt divides the error by 2^4 = 16. Checked on
    # the smooth (linear creep, no flange/bump stop) model oscillating after a 1 mm kick, against
    # a reference at dt/16.
    T = 0.4
    finals = {}
    for dt in (8e-4, 4e-4, 2e-4, 2.5e-5):
        sim = _kicked_linear_sim(dt)
        sim.advance(int(round(T / dt)), 30.0, CURVE_KAPPA, CURVE_CANT, record_every=10**6)
        finals[dt] = sim.x.copy()
    ref = finals[2.5e-5]
    err = [np.linalg.norm(finals[dt] - ref) for dt in (8e-4, 4e-4, 2e-4)]
    orders = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    assert np.all((orders > 3.6) & (orders < 4.4)), orders


def _full_nonlinear_sim(dt, wind_ms=8.0):
    """Nonlinear creep, ORE low irregularities (ramped in from s = 5 m) and turbulent 90-degree
    wind (ramped in over 0.3 s): a start without impulses (spec §6.2)."""
    rng = np.random.default_rng(11)
    profile = generate_irregularities("low", rng, 400.0, ramp_start_m=6.0, ramp_length_m=10.0)
    sim = make_sim(dt, profile)
    V = 120 / 3.6
    sim.x = sim.equilibrium(V, CURVE_KAPPA, CURVE_CANT)
    u, w = generate_turbulence(wind_ms, 3.0, 0.05, np.random.default_rng(12))
    t = np.arange(u.size) * 0.05
    ramp = cosine_ramp(t, 0.0, 0.3)
    sim.wind = WindInput(0.0, 0.05, ramp * (wind_ms + u), ramp * w, 90.0)
    return sim, V


def test_rk4_matches_dop853_full_model():
    # Independent integrator on the same equations: scipy's DOP853 at rtol 1e-10 over 1 s of the
    # full nonlinear model. RK4 at dt = 1e-4 s must agree to 1e-6 relative (state norm).
    T = 1.0
    sim, V = _full_nonlinear_sim(1e-4)
    x0 = sim.x.copy()
    ref = solve_ivp(
        lambda t, x: sim.derivative(t, x, V, CURVE_KAPPA, CURVE_CANT),
        (0.0, T),
        x0,
        method="DOP853",
        rtol=1e-10,
        atol=1e-13,
    )
    assert ref.success
    chunk = sim.advance(int(round(T / sim.dt_s)), V, CURVE_KAPPA, CURVE_CANT, record_every=10**6)
    assert chunk.status == 0
    rel = np.linalg.norm(sim.x - ref.y[:, -1]) / np.linalg.norm(ref.y[:, -1])
    assert rel <= 1e-6, rel
    # the run did exercise the nonlinear parts: the car body moved and loads varied
    assert abs(sim.x[dofs.index("c.y")] - x0[dofs.index("c.y")]) > 1e-3


def test_halving_dt_changes_indices_below_one_percent():
    # spec §14.1: at the default dt = 5e-4 s (linear_hertz contact), halving dt changes the indices
    # of a run with irregularities and turbulent wind by < 1 %. Both runs are compared on the same
    # time grid (every 2nd step of the halved run) so only the integration error is measured.
    import railwind

    kw = dict(wind_speed_ms=12.0, wind_angle_deg=60.0, irregularities="low", eval_length_m=300.0)
    a = railwind.simulate(160.0, dt_s=5e-4, **kw)
    b = railwind.simulate(160.0, dt_s=2.5e-4, record_every=2, **kw)
    assert a.outcome == b.outcome == "completed"
    for key in ("max_derailment_quotient", "max_offload_factor", "max_overturn_factor"):
        assert b.summary[key] == pytest.approx(a.summary[key], rel=0.01), key


def test_rk4_stability_region():
    # |R(z)| = 1 on the imaginary axis at |z| = 2 sqrt(2) = 2.828 and on the real axis at -2.785
    # (textbook stability boundary of classical RK4)
    assert rk4_amplification(np.array([2.0j * math.sqrt(2)]))[0] == pytest.approx(1.0, abs=1e-12)
    assert max_stable_dt(np.array([-1.0 + 0j])) == pytest.approx(2.7853, abs=1e-4)


def test_time_step_above_stability_limit_rejected():
    from railwind.errors import ParameterError

    sim = make_sim(4e-3)
    sim.x = sim.equilibrium(30.0, CURVE_KAPPA, CURVE_CANT)
    sim.x[dofs.index("w11.z")] += 1e-6
    with pytest.raises(ParameterError, match=r"dt_s=0\.004 exceeds the RK4 stability limit"):
        sim.check_time_step(30.0, CURVE_KAPPA, CURVE_CANT)
    # the limit is real: integrating beyond it diverges, and the kernel says so
    chunk = sim.advance(2000, 30.0, CURVE_KAPPA, CURVE_CANT)
    assert sim.status_name(chunk.status) == "diverged"


def test_split_calls_equal_one_call_and_count_each_state_once():
    # An env advances the model one control step at a time: the trajectory (up to the rounding of
    # the accumulated time) and the event counters (lift steps, first lift) must not depend on how
    # the run is cut into calls. 12 m/s gusts lift the windward wheels after ~0.66 s (see above).
    def run(chunks):
        sim, V = _full_nonlinear_sim(5e-4, wind_ms=12.0)
        for n in chunks:
            chunk = sim.advance(n, V, CURVE_KAPPA, CURVE_CANT, record_every=10**6, record_state=False)
            assert chunk.status == 0
        return sim

    a = run([1500])
    b = run([100] * 15)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-12)
    lift_steps = EV_LIFT_STEPS
    assert a.events[lift_steps] > 0
    assert a.events[lift_steps] == b.events[lift_steps]
    assert a.events[EV_FIRST_LIFT_T] == pytest.approx(b.events[EV_FIRST_LIFT_T], abs=1e-9)


def test_pickled_simulator_continues_bit_identically():
    import pickle

    sim, V = _full_nonlinear_sim(5e-4)
    sim.advance(400, V, CURVE_KAPPA, CURVE_CANT)
    twin = pickle.loads(pickle.dumps(sim))
    for s in (sim, twin):
        s.advance(400, V, CURVE_KAPPA, CURVE_CANT)
    np.testing.assert_array_equal(sim.x, twin.x)
