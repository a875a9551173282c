"""The right-hand side against the numbers of spec §5.9 and §10 (validation checks).

Expected values are analytic where stated, otherwise the spec's independent prototype (§10).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from railwind.physics import dofs
from railwind.physics.equations import A_FD, A_FL, A_MOV, W_P, W_Q
from railwind.physics.params import preset
from railwind.physics.simulator import WindInput
from tests.conftest import CURVE_CANT, CURVE_KAPPA, make_sim, wheel_loads

P = preset()
M_W, M_T, M_C = P.wheelset.mass_kg, P.bogie.mass_kg, P.car.mass_kg
G = P.environment.g_ms2
L_C, L_W = P.geometry.l_c_m, P.geometry.l_w_m
A, R0 = P.wheelset.a_m, P.wheelset.r0_m


def _bodies():
    """(slice of q, mass, roll inertia, height above TOR, station x) of the 7 bodies."""
    out = []
    for k, w in enumerate(dofs.WHEELSETS):
        x_st = dofs.WHEELSET_BOGIE_SIGN[k] * L_C + dofs.WHEELSET_AXLE_SIGN[k] * L_W
        out.append((dofs.index(f"{w}.y"), M_W, P.wheelset.I_x_kgm2, R0, x_st))
    for i, t in enumerate(dofs.BOGIES):
        out.append((dofs.index(f"{t}.y"), M_T, P.bogie.I_x_kgm2, P.geometry.h_t_m, (1 - 2 * i) * L_C))
    out.append((dofs.index("c.y"), M_C, P.car.I_x_kgm2, P.geometry.h_c_m, 0.0))
    return out


def test_static_state_wheel_forces():
    # spec §5.9 / §10.1: tangent, level, rest: P = 16 220.6 N (N = P_s = 16 203 N plus the 17.7 N
    # creep-tilt component), Q_L = -456.3 N, Q_R = +456.3 N, |q_ddot| < 0.05 m/s^2.
    sim = make_sim()
    dx, w = wheel_loads(sim, np.zeros(dofs.N_STATE), 120 / 3.6, 0.0, 0.0)
    assert P.static_wheel_load_N == pytest.approx(16203.0, abs=1.0)  # spec §2.3
    np.testing.assert_allclose(w[W_P], 16220.6, atol=0.1)
    np.testing.assert_allclose(w[W_Q, 0::2], -456.3, atol=0.1)
    np.testing.assert_allclose(w[W_Q, 1::2], 456.3, atol=0.1)
    assert np.abs(dx[dofs.N_DOF :]).max() < 0.05


def test_static_equilibrium_total_load():
    # spec §10.1: solving F(q) = 0 moves z by ~1e-9 m and gives sum P = W = 129 624 N
    sim = make_sim()
    x = sim.equilibrium(120 / 3.6, 0.0, 0.0)
    _, w = wheel_loads(sim, x, 120 / 3.6, 0.0, 0.0)
    assert w[W_P].sum() == pytest.approx(P.total_mass_kg * G, rel=1e-9)
    assert abs(x[dofs.index("c.z")]) < 1e-6


def _random_state(rng, scale=1e-3):
    x = np.zeros(dofs.N_STATE)
    x[: dofs.N_DOF] = rng.normal(0, scale, dofs.N_DOF)
    x[dofs.N_DOF :] = rng.normal(0, 10 * scale, dofs.N_DOF)
    return x


@pytest.mark.parametrize("seed", range(5))
def test_force_sums_random_states(seed):
    # spec §10.2 (exact identities of the model, any state):
    # sum P_k = sum_b m_b (g_n + z_ddot_b) - F_L ;  sum Q_k = sum_b m_b (y_ddot_b - a_nc) - F_D
    rng = np.random.default_rng(seed)
    sim = make_sim()
    sim.wind = WindInput.steady(17.2, 60.0)
    V = 120 / 3.6
    x = sim.equilibrium(V, CURVE_KAPPA, CURVE_CANT) + _random_state(rng)
    dx, w = wheel_loads(sim, x, V, CURVE_KAPPA, CURVE_CANT, calm=False)
    aero = sim._aero_out
    a_nc = V**2 * CURVE_KAPPA - G * CURVE_CANT
    g_n = G + V**2 * CURVE_KAPPA * CURVE_CANT
    n = dofs.N_DOF
    sum_p = sum(m * (g_n + dx[n + i + 1]) for i, m, *_ in _bodies()) - aero[A_FL]
    sum_q = sum(m * (dx[n + i] - a_nc) for i, m, *_ in _bodies()) - aero[A_FD]
    assert w[W_P].sum() == pytest.approx(sum_p, rel=1e-10, abs=1e-6)
    assert w[W_Q].sum() == pytest.approx(sum_q, rel=1e-10, abs=1e-6)


def _moment_residual(sim, x, V, kappa, cant):
    """Both sides of the whole-vehicle roll-moment balance of spec §8.3 / §14.6 (smooth track)."""
    dx, w = wheel_loads(sim, x, V, kappa, cant, calm=False)
    aero = sim._aero_out
    n = dofs.N_DOF
    a_nc = V**2 * kappa - G * cant
    g_n = G + V**2 * kappa * cant
    Pw = w[W_P]
    lhs = A * (Pw[0::2].sum() - Pw[1::2].sum())
    for k in range(4):
        x_st = dofs.WHEELSET_BOGIE_SIGN[k] * L_C + dofs.WHEELSET_AXLE_SIGN[k] * L_W
        lhs += -0.5 * kappa * x_st**2 * (Pw[2 * k] + Pw[2 * k + 1])
    rhs_ = 0.0
    for i, m, ix, h, x_st in _bodies():
        y_t = x[i] - 0.5 * kappa * x_st**2
        rhs_ += m * (a_nc - dx[n + i]) * (h + x[i + 1]) + m * (g_n + dx[n + i + 1]) * y_t
        rhs_ += ix * dx[n + i + 2]
    ic = dofs.index("c.y")
    rhs_ += aero[A_FD] * (P.geometry.h_c_m + x[ic + 1]) - aero[A_FL] * x[ic] + aero[A_MOV]
    for w_name in dofs.WHEELSETS:
        psi_dot = x[n + dofs.index(f"{w_name}.psi")]
        rhs_ += P.wheelset.I_y_kgm2 * V / R0 * (V * kappa - psi_dot)
    return lhs, rhs_


def test_moment_balance_equilibrium():
    # spec §10.3: in curving equilibrium the balance holds within 10 N m (prototype)
    sim = make_sim()
    V = 120 / 3.6
    x = sim.equilibrium(V, CURVE_KAPPA, CURVE_CANT)
    lhs, rhs_ = _moment_residual(sim, x, V, CURVE_KAPPA, CURVE_CANT)
    assert abs(lhs - rhs_) < 10.0
    assert abs(lhs) > 1e3  # a real load transfer is being balanced


@pytest.mark.parametrize("seed", range(5))
def test_moment_balance_random_states(seed):
    # spec §10.3: random states with 1 mm / 1 cm/s perturbations: within 1 % (first-order identity)
    rng = np.random.default_rng(100 + seed)
    sim = make_sim()
    sim.wind = WindInput.steady(17.2, 90.0)
    V = 120 / 3.6
    x = sim.equilibrium(V, CURVE_KAPPA, CURVE_CANT) + _random_state(rng)
    lhs, rhs_ = _moment_residual(sim, x, V, CURVE_KAPPA, CURVE_CANT)
    assert abs(lhs - rhs_) <= 0.01 * abs(lhs)


def test_balance_speed():
    # spec §10.4 (analytic): at V = sqrt(g R phi_se) = 73.16 m/s the lateral loads cancel:
    # sum Q = 0 and D_vehicle ~ 0 (prototype +0.008 from the car-body chord offset, gyroscopics)
    V = P.balance_speed_ms(6250.0, CURVE_CANT)
    assert V == pytest.approx(73.16, abs=0.01)
    sim = make_sim(bump_stop=False)
    x = sim.equilibrium(V, CURVE_KAPPA, CURVE_CANT)
    _, w = wheel_loads(sim, x, V, CURVE_KAPPA, CURVE_CANT)
    assert abs(w[W_Q].sum()) < 5.0  # N, of a 130 kN vehicle
    d = (w[W_P, 0::2].sum() - w[W_P, 1::2].sum()) / w[W_P].sum()
    assert d == pytest.approx(0.008, abs=0.002)


# spec §10.7 table: V [km/h] -> (D_vehicle, max offload, car y [mm]); pdelta on, bump stop off
QUASI_STATIC = [
    (3.6, -0.207, 0.209, -63.3),
    (120.0, -0.162, 0.162, -50.3),
    (200.0, -0.083, 0.079, -27.0),
    (263.4, 0.008, None, -0.4),
    (300.0, 0.071, None, 18.4),
]


@pytest.mark.parametrize("speed_kmh, d_ref, off_ref, y_ref_mm", QUASI_STATIC)
def test_quasi_static_curving(speed_kmh, d_ref, off_ref, y_ref_mm):
    # within 5 % of the spec's prototype table (absolute 0.002 / 0.5 mm near zero)
    sim = make_sim(bump_stop=False)
    V = speed_kmh / 3.6
    x = sim.equilibrium(V, CURVE_KAPPA, CURVE_CANT)
    _, w = wheel_loads(sim, x, V, CURVE_KAPPA, CURVE_CANT)
    Pw = w[W_P]
    d = (Pw[0::2].sum() - Pw[1::2].sum()) / Pw.sum()
    assert d == pytest.approx(d_ref, rel=0.05, abs=0.002)
    if off_ref is not None:
        off = ((P.static_wheel_load_N - Pw) / P.static_wheel_load_N).max()
        assert off == pytest.approx(off_ref, rel=0.05)
    assert x[dofs.index("c.y")] * 1e3 == pytest.approx(y_ref_mm, rel=0.05, abs=0.5)


# spec §10.8 mean-wind table (U = 17.2 m/s, table 7.3): (angle, km/h, bump stop, D, max offload)
MEAN_WIND = [
    (30, 120, False, -0.001, 0.015),
    (60, 120, False, 0.336, 0.369),
    (90, 3.6, False, 0.465, 0.502),
    (90, 120, False, 0.512, 0.546),
    (90, 200, False, 0.594, 0.624),
    (90, 3.6, True, 0.427, None),
    (90, 120, True, 0.465, None),
    (90, 200, True, 0.531, None),
]


@pytest.mark.parametrize("angle, speed_kmh, bump, d_ref, off_ref", MEAN_WIND)
def test_mean_wind_quasi_static(angle, speed_kmh, bump, d_ref, off_ref):
    sim = make_sim(bump_stop=bump)
    sim.wind = WindInput.steady(17.2, angle)
    V = speed_kmh / 3.6
    x = sim.equilibrium(V, CURVE_KAPPA, CURVE_CANT, calm=False)
    _, w = wheel_loads(sim, x, V, CURVE_KAPPA, CURVE_CANT, calm=False)
    Pw = w[W_P]
    d = (Pw[0::2].sum() - Pw[1::2].sum()) / Pw.sum()
    assert d == pytest.approx(d_ref, rel=0.05, abs=0.005)
    if off_ref is not None:
        off = ((P.static_wheel_load_N - Pw) / P.static_wheel_load_N).max()
        assert off == pytest.approx(off_ref, rel=0.05, abs=0.005)


def test_wind_loads_at_90_degrees():
    # spec §7.3: at U = 17.2 m/s, 90 deg: F_D = 18.23 kN, F_L = 8.02 kN, M_ov = 13.0 kN m
    sim = make_sim()
    sim.wind = WindInput.steady(17.2, 90.0)
    wheel_loads(sim, np.zeros(dofs.N_STATE), 10.0, 0.0, 0.0, calm=False)
    aero = sim._aero_out
    assert aero[A_FD] == pytest.approx(18230, rel=2e-3)
    assert aero[A_FL] == pytest.approx(8020, rel=2e-3)
    assert aero[A_MOV] == pytest.approx(13000, rel=5e-3)


def test_wind_direction_switch():
    # spec §14.7: F_D and M_ov change sign with wind_to, F_L does not
    loads = []
    for wind_to in (1, -1):
        sim = make_sim(wind_to=wind_to)
        sim.wind = WindInput.steady(17.2, 70.0)
        wheel_loads(sim, np.zeros(dofs.N_STATE), 30.0, 0.0, 0.0, calm=False)
        loads.append(sim._aero_out[[A_FD, A_FL, A_MOV]].copy())
    np.testing.assert_allclose(loads[0] * [-1, 1, -1], loads[1], rtol=1e-14)


def test_relative_wind_equals_paper_with_sin2_table():
    # spec §14.8: with sin^2 tables, V_r sin(beta) = (U + u) sin(theta): relative-wind loads equal
    # the paper's at any speed (up to the table interpolation, PCHIP on 10 deg nodes: < 1 %)
    out = {}
    for mode in ("paper", "relative"):
        sim = make_sim(wind_mode=mode)
        sim.wind = WindInput.steady(17.2, 60.0)
        wheel_loads(sim, np.zeros(dofs.N_STATE), 200 / 3.6, 0.0, 0.0, calm=False)
        out[mode] = sim._aero_out[[A_FD, A_FL, A_MOV]].copy()
    np.testing.assert_allclose(out["relative"], out["paper"], rtol=0.01)


def test_static_stiffness_spot_check():
    # spec §10.10 (analytic): wheelsets and bogies locked, pdelta off, lateral force F on the car:
    # y_c = F [1/(4 K_sy) + h_cs^2 / (4 K_sz d_s^2)] = 7.857 mm, phi_c = -F h_cs/(4 K_sz d_s^2)
    # The force is applied as a cant: m_c a_nc = -m_c g phi_se = F on tangent track (exact here).
    F = 1000.0
    sim = make_sim(pdelta=False, bump_stop=False)
    sim.lock(*dofs.WHEELSETS, *dofs.BOGIES)
    cant = -F / (M_C * G)
    x = sim.equilibrium(10.0, 0.0, cant)
    s, g = P.suspension, P.geometry
    h_cs = g.h_c_m - g.h_s_m
    y_ref = F * (1 / (4 * s.K_sy_N_m) + h_cs**2 / (4 * s.K_sz_N_m * g.d_s_m**2))
    phi_ref = -F * h_cs / (4 * s.K_sz_N_m * g.d_s_m**2)
    assert y_ref == pytest.approx(7.857e-3, abs=1e-6)
    assert x[dofs.index("c.y")] == pytest.approx(y_ref, rel=1e-9)
    assert x[dofs.index("c.phi")] == pytest.approx(phi_ref, rel=1e-9)
    assert np.all(x[: dofs.T0 + 10] == 0.0)  # locked bodies did not move


def test_static_vertical_stiffness():
    # spec §10.10 (analytic): vertical force F_z on the car => z_c = F_z / (4 K_sz). F_z is applied
    # as a change of g at fixed preloads: net force on the car -m_c dg.
    dg = 0.1
    sim = make_sim(pdelta=False, bump_stop=False)
    sim.lock(*dofs.WHEELSETS, *dofs.BOGIES)
    sim.override(G=G + dg)
    x = sim.equilibrium(10.0, 0.0, 0.0)
    assert x[dofs.index("c.z")] == pytest.approx(-M_C * dg / (4 * P.suspension.K_sz_N_m), rel=1e-9)


def test_compiled_equals_python():
    # style habit 10 (pvlib): the compiled kernel and its pure-Python source agree
    from railwind.physics.equations import rhs

    sim = make_sim()
    sim.wind = WindInput.steady(17.2, 90.0)
    rng = np.random.default_rng(7)
    x = sim.equilibrium(30.0, CURVE_KAPPA, CURVE_CANT) + _random_state(rng, 1e-4)
    dx_jit = sim.derivative(0.0, x, 30.0, CURVE_KAPPA, CURVE_CANT, calm=False)
    dx_py = np.empty_like(dx_jit)
    w = sim.wind
    rhs.py_func(
        0.0,
        x,
        dx_py,
        sim.packed_params,
        sim._minv,
        30.0,
        CURVE_KAPPA,
        CURVE_CANT,
        0.0,
        0.0,
        *sim._irr,
        w.t0_s,
        w.dt_s,
        w.along_ms,
        w.vertical_ms,
        math.radians(w.angle_deg),
        sim._aero_tab,
        np.zeros((5, 8)),
        np.zeros(sim._work.shape),
        np.zeros(5),
    )
    np.testing.assert_allclose(dx_py, dx_jit, rtol=1e-12, atol=1e-9)


def test_linear_equals_nonlinear_when_beta_small():
    # spec §5.5: alpha = 1 - beta/3 + beta^2/27 -> 1 as beta -> 0. With mu = 1e6 every beta is
    # ~1e-7, so the saturated law must reproduce the linear one to ~1e-7 relative.
    rng = np.random.default_rng(3)
    x = make_sim().equilibrium(50.0, CURVE_KAPPA, CURVE_CANT) + _random_state(rng, 1e-4)
    out = []
    for creep in ("linear", "nonlinear", "paper"):
        sim = make_sim(creep=creep)
        sim.override(MU=1e6)
        out.append(sim.derivative(0.0, x, 50.0, CURVE_KAPPA, CURVE_CANT, calm=True))
    np.testing.assert_allclose(out[1], out[0], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out[2], out[0], rtol=1e-6, atol=1e-6)
    # and with the physical mu the switch does act (the check above could not pass trivially)
    a = make_sim(creep="linear").derivative(0.0, x, 50.0, CURVE_KAPPA, CURVE_CANT, calm=True)
    b = make_sim(creep="nonlinear").derivative(0.0, x, 50.0, CURVE_KAPPA, CURVE_CANT, calm=True)
    assert np.abs(a - b).max() > 1e-3


@pytest.mark.parametrize("contact", ["linear_stiff", "hertz"])
def test_static_state_other_contact_models(contact):
    # spec §14.1: quasi-static results do not depend on the contact model. Hertz:
    # N = C_H (delta0 + Delta)^(3/2) with C_H = G^-3/2, delta0 = G P_s^(2/3) gives N = P_s at rest.
    sim = make_sim(contact=contact, bump_stop=False)
    _, w = wheel_loads(sim, np.zeros(dofs.N_STATE), 120 / 3.6, 0.0, 0.0)
    np.testing.assert_allclose(w[W_P], 16220.6, atol=0.1)
    V = 120 / 3.6
    x = sim.equilibrium(V, CURVE_KAPPA, CURVE_CANT)
    _, w = wheel_loads(sim, x, V, CURVE_KAPPA, CURVE_CANT)
    d = (w[W_P, 0::2].sum() - w[W_P, 1::2].sum()) / w[W_P].sum()
    assert d == pytest.approx(-0.162, rel=0.05)  # §10.7 table, computed with linear_hertz
