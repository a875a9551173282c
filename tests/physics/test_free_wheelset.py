"""Free-wheelset checks (spec §10.5, §10.6, rig of §14.14): analytic kinematics of a cone.

The rig: bogies and car locked, primary suspension removed (stiffness, damping and preload zero),
static wheel load m_w g / 2, gyroscopic terms on, linear creep, no flange.
"""

from __future__ import annotations

import numpy as np
import pytest

from railwind.physics import dofs
from railwind.physics.params import preset
from tests.conftest import make_sim

P = preset()
W = P.wheelset


def free_wheelset_sim(dt_s: float = 5e-4):
    sim = make_sim(dt_s, creep="linear", flange=False, bump_stop=False)
    sim.lock(*dofs.BOGIES, dofs.CAR)
    sim.override(
        KPX=0.0, KPY=0.0, KPZ=0.0, CPX=0.0, CPY=0.0, CPZ=0.0, S0P=0.0, PS=W.mass_kg * P.environment.g_ms2 / 2
    )
    return sim


def test_pure_rolling_offset():
    # spec §10.5 (analytic): on R = 6250 m with a_nc = 0 the wheelset settles at the pure-rolling
    # offset y0 = a r0 / (lambda R) = 0.9873 mm with psi ~ 0 (prototype 0.98729 mm, 1.6e-7 rad)
    R, V = 6250.0, 30.0
    cant = V**2 / (R * P.environment.g_ms2)  # a_nc = V^2 kappa - g phi_se = 0
    sim = free_wheelset_sim()
    x = sim.equilibrium(V, 1.0 / R, cant)
    y0 = W.a_m * W.r0_m / (W.conicity * R)
    assert y0 == pytest.approx(0.9873e-3, rel=1e-4)
    for w in dofs.WHEELSETS:
        assert x[dofs.index(f"{w}.y")] == pytest.approx(y0, rel=1e-3)
        assert abs(x[dofs.index(f"{w}.psi")]) < 1e-6


def test_klingel_wavelength():
    # spec §10.6 (analytic): V = 3 m/s, linear creep, y0 = 2 mm: wavelength ~ 2 pi sqrt(r0 a/lambda)
    # = 15.61 m (prototype 15.84 m, +1.5 % from gravitational/spin stiffness); tolerance 3 %.
    V = 3.0
    sim = free_wheelset_sim()
    for w in dofs.WHEELSETS:
        sim.x[dofs.index(f"{w}.y")] = 2e-3
        sim.x[dofs.index(f"{w}.phi")] = W.conicity * 2e-3 / W.a_m  # kinematic roll
    chunk = sim.advance(int(18.0 / sim.dt_s), V, 0.0, 0.0, record_every=4)
    assert chunk.status == 0
    y = chunk.x[:, dofs.index("w11.y")]
    t = chunk.t_s
    up = np.nonzero((y[:-1] < 0) & (y[1:] >= 0))[0]
    # linear interpolation of the zero crossings
    tc = t[up] - y[up] * (t[up + 1] - t[up]) / (y[up + 1] - y[up])
    assert tc.size >= 3
    wavelength = V * np.mean(np.diff(tc))
    assert W.conicity and P.klingel_wavelength_m == pytest.approx(15.608, abs=1e-3)
    assert wavelength == pytest.approx(P.klingel_wavelength_m, rel=0.03)
    # the free wheelset is (slowly) unstable: the amplitude does not decay
    assert np.abs(y[t > t[-1] - 6]).max() > 1.5e-3
