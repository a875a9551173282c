"""Batched RK4: many independent vehicles per kernel call, vectorised across vehicles.

Each vehicle (a *lane*) has its own state, parameters, speed, curvature, cant, irregularities and
wind; they share the time step and the aerodynamic table. The data are struct-of-arrays with the
lane as the last (contiguous) axis, and every hot loop is ``for v in range(n)`` over lanes with a
straight-line body: the contact, saturation, flange and bump-stop cases are selects, so LLVM
vectorises the loop across vehicles (packed ``ymm``/``zmm`` instructions; ``benchmarks/
bench_core.py`` and ``tests/physics/test_batched.py`` check the assembly).

**Bit-identical lanes.** The loop bodies call the same small njit laws as the scalar kernel
(:func:`~railwind.physics.equations.unit_loads`, :func:`~railwind.physics.equations.
wheelset_loads`, ...), accumulate the generalised forces in the same order and use no fast-math,
so a lane computes the same IEEE operations in the same order as
:func:`~railwind.physics.integrator.rk4_integrate` and gives the same bits. The calls that do not
vectorise (``atan2``, the aerodynamic table search, ``cos``/``sin`` of the wind angle) run in
scalar per-lane loops with the scalar libm, so no vector math library is involved. The wind and
rail inputs depend on time only, so the two mid-step RK4 stages share one evaluation.

**Status per lane.** A lane stops at its first non-``OK`` state exactly as the scalar kernel
does (status, step, rows and the ``events`` record of :mod:`railwind.physics.integrator`); the
other lanes go on. A stopped lane is still computed (masked, not compacted) until all lanes stop.

**Threads.** :class:`BatchSimulator` splits the lanes into blocks of contiguous arrays and runs
the blocks on a thread pool; the kernel is ``nogil``, so the threads run in parallel without
numba's parallel layer (whose OpenMP backend breaks ``fork``: see docs/physics.md). The pool is
created lazily per process, so a forked child makes its own.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from railwind.errors import ParameterError
from railwind.physics.dofs import (
    BPHI,
    BPSI,
    BTHETA,
    BY,
    BZ,
    C0,
    N_DOF,
    N_STATE,
    T0,
    W0,
    WPHI,
    WPSI,
    WY,
    WZ,
)
from railwind.physics.equations import (
    A_FD,
    A_FL,
    A_MOV,
    A_WIND,
    A_YAW,
    JIT,
    JIT_INLINE,
    N_AERO,
    N_WHEEL_ROWS,
    W_FLANGE,
    W_LIFT,
    W_N,
    W_P,
    W_Q,
    WHEELSET_AXLE_SIGN_A,
    WHEELSET_BOGIE_A,
    WHEELSET_BOGIE_SIGN_A,
    _point,
    aero_loads,
    aero_params,
    bump_stop_force,
    call_constants,
    contact_params,
    unit_loads,
    wheelset_loads,
    wind_sample,
)
from railwind.physics.integrator import (
    DIVERGED_ACC,
    DIVERGED_DISP,
    EV_CHECKED_T,
    EV_FIRST_LIFT_T,
    EV_LIFT_STEPS,
    EV_LIFT_TIMER,
    EV_STATUS_T,
    EV_STATUS_WHEEL,
    IS_ANGLE,
    N_EVENTS,
    OVERTURN_LIFT_S,
    OVERTURN_ROLL_RAD,
    STATUS_DERAILED,
    STATUS_DIVERGED,
    STATUS_OK,
    STATUS_OVERTURNED,
)
from railwind.physics.params import (
    N_PARAMS,
    P_BS_GAP,
    P_BS_K,
    P_CPX,
    P_CPY,
    P_CPZ,
    P_CSX,
    P_CSY,
    P_CSZ,
    P_DP,
    P_DS,
    P_HCS,
    P_HF,
    P_HTP,
    P_HTS,
    P_KPX,
    P_KPY,
    P_KPZ,
    P_KSX,
    P_KSY,
    P_KSZ,
    P_LC,
    P_LW,
    P_MC,
    P_MT,
    P_MW,
    P_S0P,
    P_S0S,
    S_BUMP,
    S_CONTACT,
    S_CREEP,
    S_FLANGE,
    S_GYRO,
    S_PDELTA,
)
from railwind.physics.simulator import V_MIN_MS, Chunk, Simulator

JIT_BATCH = dict(JIT, nogil=True)
# Rows of the per-lane call constants (railwind.physics.equations.call_constants).
N_CC = 12
CC_V, CC_KAPPA, CC_THETA, CC_ANC, CC_GN = 0, 1, 3, 4, 5
CC_INV_V, CC_INV_R0, CC_LAM_R0, CC_PS_KRZ, CC_COS, CC_SIN = 6, 7, 8, 9, 10, 11
N_RAIL = 8  # rail values per wheelset: y_rL, y_rR, z_rL, z_rR and their slopes
# Acceleration guard of each rate row (angles have a 10x larger bound, integrator.state_is_sane).
_ACC_LIMIT = np.where(IS_ANGLE, 10.0 * DIVERGED_ACC, DIVERGED_ACC)


@njit(**JIT_INLINE)
def _hermite_channel(val, slope, v, c, i, last, basis, fill, before, inside):
    """Value and slope of rail channel ``c`` of lane ``v`` (see :func:`hermite_lane`)."""
    h01, h10, h11, d01, d10, d11 = basis
    y0 = val[v, c, i]
    dy = val[v, c, i + 1] - y0
    m0 = slope[v, c, i]
    m1 = slope[v, c, i + 1]
    yi = y0 + h01 * dy + h10 * m0 + h11 * m1
    si = d01 * dy + d10 * m0 + d11 * m1
    y_out = fill if before else (yi if inside else val[v, c, last])
    s_out = fill if before else (si if inside else 0.0)
    return y_out, s_out


@njit(**JIT_INLINE)
def hermite_lane(s0, ds, nn, val, slope, v, s):
    """:func:`railwind.physics.irregularities.hermite_eval` for profile ``v`` of (n_profiles,
    4, M) node arrays with ``nn`` valid nodes, written with selects: the same operations on the in-range
    branch, the same fill (0, or NaN for a NaN arc length) before the start and the same hold
    beyond the end. Returns y_rL, y_rR, z_rL, z_rR [m] and their slopes [m/m]."""
    inv_ds = 1.0 / ds
    x = (s - s0) * inv_ds
    inside = (x >= 0.0) & (x < nn - 1)
    xc = x if inside else 0.0  # a valid node index for every lane: the gathers stay in bounds
    i = int(xc)
    t = xc - i
    t2 = t * t
    # Hermite basis (h10, h11 carry the ds factor) and its derivative d/ds, as hermite_eval
    basis = (
        t2 * (3.0 - 2.0 * t),
        (t2 * t - 2.0 * t2 + t) * ds,
        (t2 * t - t2) * ds,
        6.0 * (t - t2) * inv_ds,
        3.0 * t2 - 4.0 * t + 1.0,
        3.0 * t2 - 2.0 * t,
    )
    fill = x if x != x else 0.0
    before = not x >= 0.0
    last = nn - 1
    y0, s0_ = _hermite_channel(val, slope, v, 0, i, last, basis, fill, before, inside)
    y1, s1 = _hermite_channel(val, slope, v, 1, i, last, basis, fill, before, inside)
    y2, s2 = _hermite_channel(val, slope, v, 2, i, last, basis, fill, before, inside)
    y3, s3 = _hermite_channel(val, slope, v, 3, i, last, basis, fill, before, inside)
    return y0, y1, y2, y3, s0_, s1, s2, s3


@njit(**JIT_BATCH)
def batch_inputs(T, lanes, P, CC, aero_tab, RAIL, AER):
    """Rail irregularities under every wheelset (``RAIL`` (32, n)) and the aerodynamic loads
    (``AER`` (5, n)) of each lane at its time ``T`` [s]; they depend on time only.

    ``lanes`` is the tuple of per-lane inputs of :func:`rk4_batch`.
    """
    t0, s_car0, irr_s0, irr_ds, irr_n, irr_idx, irr_val, irr_slope, wind_t0, wind_dt, wind_n, wa, wv = lanes
    n = T.shape[0]
    for iw in range(4):
        s_i = float(WHEELSET_BOGIE_SIGN_A[iw])
        s_j = float(WHEELSET_AXLE_SIGN_A[iw])
        r = N_RAIL * iw
        for v in range(n):
            s_car = s_car0[v] + CC[CC_V, v] * (T[v] - t0[v])
            rail = hermite_lane(irr_s0[v], irr_ds[v], irr_n[v], irr_val, irr_slope, irr_idx[v],
                                s_car + s_i * P[P_LC, v] + s_j * P[P_LW, v])  # fmt: skip
            for c in range(N_RAIL):
                RAIL[r + c, v] = rail[c]
    # atan2 and the table search do not vectorise: a scalar loop with the scalar libm
    for v in range(n):
        nw = wind_n[v]
        ua, uv = wind_sample(T[v], wind_t0[v], wind_dt[v], wa[v, :nw], wv[v, :nw])
        fd, fl, mov, yaw = aero_loads(aero_params(P, v), CC[CC_V, v], ua, uv, CC[CC_THETA, v],
                                      CC[CC_COS, v], CC[CC_SIN, v], aero_tab)  # fmt: skip
        AER[A_FD, v], AER[A_FL, v], AER[A_MOV, v], AER[A_WIND, v], AER[A_YAW, v] = fd, fl, mov, ua, yaw


@njit(**JIT_INLINE)
def _body(X, b, v):
    """(y, z, phi, theta, psi) and rates of the body block ``b`` of lane ``v``."""
    r = N_DOF + b
    return (X[b + BY, v], X[b + BZ, v], X[b + BPHI, v], X[b + BTHETA, v], X[b + BPSI, v],
            X[r + BY, v], X[r + BZ, v], X[r + BPHI, v], X[r + BTHETA, v], X[r + BPSI, v])  # fmt: skip


@njit(**JIT_INLINE)
def _wheelset(X, b, v):
    """The wheelset block ``b`` of lane ``v`` in the form of :func:`_body` (theta = 0)."""
    r = N_DOF + b
    return (X[b + WY, v], X[b + WZ, v], X[b + WPHI, v], 0.0, X[b + WPSI, v],
            X[r + WY, v], X[r + WZ, v], X[r + WPHI, v], 0.0, X[r + WPSI, v])  # fmt: skip


@njit(**JIT_BATCH)
def batch_suspension(X, GF, P, CC):
    """Zero ``GF`` (31, n) and add the primary and secondary units and the bump stops, in the
    order of :func:`railwind.physics.equations.rhs_core` (the same sums, the same bits)."""
    n = X.shape[1]
    for r in range(N_DOF):
        for v in range(n):
            GF[r, v] = 0.0
    for iw in range(4):
        b = W0 + 4 * iw
        it = T0 + 5 * WHEELSET_BOGIE_A[iw]
        s_j = float(WHEELSET_AXLE_SIGN_A[iw])
        for side in range(2):
            sg = 1.0 - 2.0 * side
            for v in range(n):
                dp = P[P_DP, v]
                fy, fz, ma_x, _, ma_z, mb_x, mb_y, mb_z = unit_loads(
                    _wheelset(X, b, v), _body(X, it, v), (0.0, sg * dp, 0.0),
                    (s_j * P[P_LW, v], sg * dp, -P[P_HTP, v]),
                    (P[P_KPX, v], P[P_KPY, v], P[P_KPZ, v], P[P_CPX, v], P[P_CPY, v], P[P_CPZ, v]),
                    P[P_S0P, v], CC[CC_KAPPA, v], P[S_PDELTA, v] != 0.0,
                )  # fmt: skip
                GF[b + WY, v] += fy
                GF[b + WZ, v] += fz
                GF[b + WPHI, v] += ma_x
                GF[b + WPSI, v] += ma_z
                _add_to_upper(GF, it, v, fy, fz, mb_x, mb_y, mb_z)
    for ib in range(2):
        s_i = 1.0 if ib == 0 else -1.0
        it = T0 + 5 * ib
        for side in range(2):
            sg = 1.0 - 2.0 * side
            for v in range(n):
                ds = P[P_DS, v]
                fy, fz, ma_x, ma_y, ma_z, mb_x, mb_y, mb_z = unit_loads(
                    _body(X, it, v), _body(X, C0, v), (0.0, sg * ds, P[P_HTS, v]),
                    (s_i * P[P_LC, v], sg * ds, -P[P_HCS, v]),
                    (P[P_KSX, v], P[P_KSY, v], P[P_KSZ, v], P[P_CSX, v], P[P_CSY, v], P[P_CSZ, v]),
                    P[P_S0S, v], CC[CC_KAPPA, v], P[S_PDELTA, v] != 0.0,
                )  # fmt: skip
                GF[it + BY, v] += fy
                GF[it + BZ, v] += fz
                GF[it + BPHI, v] += ma_x
                GF[it + BTHETA, v] += ma_y
                GF[it + BPSI, v] += ma_z
                _add_to_upper(GF, C0, v, fy, fz, mb_x, mb_y, mb_z)
        for v in range(n):
            _bump_stop_lane(X, GF, P, CC, it, s_i, v)


@njit(**JIT_INLINE)
def _add_to_upper(GF, ib, v, fy, fz, mb_x, mb_y, mb_z):
    """The upper body's share of a unit (it receives -f), as in equations._add_unit."""
    GF[ib + BY, v] -= fy
    GF[ib + BZ, v] -= fz
    GF[ib + BPHI, v] += mb_x
    GF[ib + BTHETA, v] += mb_y
    GF[ib + BPSI, v] -= mb_z


@njit(**JIT_INLINE)
def _bump_stop_lane(X, GF, P, CC, it, s_i, v):
    """equations._add_bump_stop for lane ``v``, branch-free: a lane without a bump stop or
    inside the dead band keeps its sums untouched (not even + 0.0, which turns -0.0 into 0.0)."""
    hts, hcs, lc, kappa = P[P_HTS, v], P[P_HCS, v], P[P_LC, v], CC[CC_KAPPA, v]
    _, dty, _ = _point(X[it + BY, v], X[it + BZ, v], X[it + BPHI, v], X[it + BTHETA, v],
                       X[it + BPSI, v], 0.0, 0.0, hts, kappa)  # fmt: skip
    _, dcy, _ = _point(X[C0 + BY, v], X[C0 + BZ, v], X[C0 + BPHI, v], X[C0 + BTHETA, v],
                       X[C0 + BPSI, v], s_i * lc, 0.0, -hcs, kappa)  # fmt: skip
    f = bump_stop_force(dty, dcy, P[P_BS_GAP, v], P[P_BS_K, v])
    on = (P[S_BUMP, v] != 0.0) & (f != 0.0)
    g0, g1, g2, g3 = GF[it + BY, v], GF[it + BPHI, v], GF[C0 + BY, v], GF[C0 + BPHI, v]
    g4 = GF[C0 + BPSI, v]
    GF[it + BY, v] = g0 + f if on else g0
    GF[it + BPHI, v] = g1 + -hts * f if on else g1
    GF[C0 + BY, v] = g2 - f if on else g2
    GF[C0 + BPHI, v] = g3 - hcs * f if on else g3
    GF[C0 + BPSI, v] = g4 - s_i * lc * f if on else g4


@njit(**JIT_BATCH)
def batch_contact(X, GF, P, CC, RAIL, WHEEL):
    """Add the wheel-rail loads of every wheelset and write the wheel quantities ``WHEEL``
    (5, 8, n) of each lane, as the contact loop of equations.rhs_core."""
    n = X.shape[1]
    for iw in range(4):
        b = W0 + 4 * iw
        r = N_RAIL * iw
        k = 2 * iw
        for v in range(n):
            q = (X[b + WY, v], X[b + WZ, v], X[b + WPHI, v], X[b + WPSI, v], X[N_DOF + b + WY, v],
                 X[N_DOF + b + WZ, v], X[N_DOF + b + WPHI, v], X[N_DOF + b + WPSI, v])  # fmt: skip
            rail = (RAIL[r, v], RAIL[r + 1, v], RAIL[r + 2, v], RAIL[r + 3, v], RAIL[r + 4, v],
                    RAIL[r + 5, v], RAIL[r + 6, v], RAIL[r + 7, v])  # fmt: skip
            kin = (CC[CC_V, v], CC[CC_KAPPA, v], CC[CC_INV_V, v], CC[CC_INV_R0, v],
                   CC[CC_LAM_R0, v], CC[CC_PS_KRZ, v])  # fmt: skip
            g_y, g_z, g_phi, g_psi, nl, nr, lift_l, lift_r, pl, pr, ql, qr, ffl, ffr = wheelset_loads(
                q, rail, kin, contact_params(P, v), int(P[S_CONTACT, v]), int(P[S_CREEP, v]),
                P[S_FLANGE, v] != 0.0, P[S_GYRO, v] != 0.0,
            )  # fmt: skip
            WHEEL[W_N, k, v], WHEEL[W_N, k + 1, v] = nl, nr
            WHEEL[W_LIFT, k, v], WHEEL[W_LIFT, k + 1, v] = lift_l, lift_r
            WHEEL[W_P, k, v], WHEEL[W_P, k + 1, v] = pl, pr
            WHEEL[W_Q, k, v], WHEEL[W_Q, k + 1, v] = ql, qr
            WHEEL[W_FLANGE, k, v], WHEEL[W_FLANGE, k + 1, v] = ffl, ffr
            mw = P[P_MW, v]
            GF[b + WY, v] += g_y + mw * CC[CC_ANC, v]
            GF[b + WZ, v] += g_z - mw * CC[CC_GN, v]
            GF[b + WPHI, v] += g_phi
            GF[b + WPSI, v] += g_psi


@njit(**JIT_BATCH)
def batch_derivative(X, DX, GF, P, MINV, CC, RAIL, AER, WHEEL):
    """dx = f(t, x) of every lane (equations.rhs_core), its rail and wind inputs precomputed
    by :func:`batch_inputs`; writes ``WHEEL``."""
    n = X.shape[1]
    batch_suspension(X, GF, P, CC)
    batch_contact(X, GF, P, CC, RAIL, WHEEL)
    for ib in range(2):
        it = T0 + 5 * ib
        for v in range(n):
            GF[it + BY, v] += P[P_MT, v] * CC[CC_ANC, v]
            GF[it + BZ, v] -= P[P_MT, v] * CC[CC_GN, v]
    for v in range(n):
        mc = P[P_MC, v]
        GF[C0 + BY, v] += mc * CC[CC_ANC, v] + AER[A_FD, v]
        GF[C0 + BZ, v] += -mc * CC[CC_GN, v] + AER[A_FL, v]
        GF[C0 + BPHI, v] -= AER[A_MOV, v]
    for i in range(N_DOF):
        for v in range(n):
            DX[i, v] = X[N_DOF + i, v]
            DX[N_DOF + i, v] = GF[i, v] * MINV[i, v]


@njit(**JIT_BATCH)
def batch_check(T, X, K1, WHEEL, EV, dt, P, active, status, sane):
    """:func:`railwind.physics.integrator.check_outcome` for every active lane: the same
    rules, lift timers and ``EV`` (N_EVENTS, n) updates; writes ``status`` of active lanes."""
    n = X.shape[1]
    for v in range(n):
        sane[v] = True
    for i in range(N_STATE):  # the divergence guards, vectorised across lanes
        lim = _ACC_LIMIT[i - N_DOF] if i >= N_DOF else 0.0
        for v in range(n):
            xv, kv = X[i, v], K1[i, v]
            within = abs(xv) <= DIVERGED_DISP if i < N_DOF else abs(kv) <= lim
            sane[v] = sane[v] & math.isfinite(xv) & math.isfinite(kv) & within
    for v in range(n):
        if not active[v]:
            continue
        t = T[v]
        st = STATUS_OK
        fresh = t > EV[EV_CHECKED_T, v]
        EV[EV_CHECKED_T, v] = t
        any_lift = False
        for k in range(8):
            if WHEEL[W_N, k, v] == 0.0:
                any_lift = True
                if WHEEL[W_LIFT, k, v] > P[P_HF, v]:
                    st = STATUS_DERAILED
                    EV[EV_STATUS_WHEEL, v] = k
        if any_lift and fresh:
            EV[EV_LIFT_STEPS, v] += 1.0
            if math.isnan(EV[EV_FIRST_LIFT_T, v]):
                EV[EV_FIRST_LIFT_T, v] = t
        for b in range(2):
            for side in range(2):
                slot = EV_LIFT_TIMER + 2 * b + side
                if WHEEL[W_N, 4 * b + side, v] == 0.0 and WHEEL[W_N, 4 * b + 2 + side, v] == 0.0:
                    if fresh:
                        EV[slot, v] += dt
                    if EV[slot, v] >= OVERTURN_LIFT_S - 0.5 * dt and st == STATUS_OK:
                        st = STATUS_OVERTURNED
                        EV[EV_STATUS_WHEEL, v] = 2 * b + side
                else:
                    EV[slot, v] = 0.0
        if abs(X[C0 + BPHI, v]) >= OVERTURN_ROLL_RAD and st == STATUS_OK:
            st = STATUS_OVERTURNED
            EV[EV_STATUS_WHEEL, v] = -1
        if not sane[v]:
            st = STATUS_DIVERGED  # overrides an outcome seen in the same step
        status[v] = st


@njit(**JIT_BATCH)
def _axpy(XT, X, h, K):
    """XT = X + h K, lane by lane (one RK4 stage input)."""
    for i in range(N_STATE):
        for v in range(X.shape[1]):
            XT[i, v] = X[i, v] + h * K[i, v]


@njit(**JIT_BATCH)
def _rk4_update(X, dt, K1, K2, K3, K4, active):
    """The RK4 combination of the scalar kernel, applied to active lanes only."""
    for i in range(N_STATE):
        for v in range(X.shape[1]):
            xn = X[i, v] + dt / 6.0 * (K1[i, v] + 2.0 * K2[i, v] + 2.0 * K3[i, v] + K4[i, v])
            X[i, v] = xn if active[v] else X[i, v]


@njit(**JIT_BATCH)
def _record(row, X, WHEEL, AER, record_state, out_x, out_wheel, out_aero):
    """Row ``row`` of the outputs for every lane (a stopped lane's rows past its end are
    never read)."""
    n = X.shape[1]
    if record_state:
        for i in range(N_STATE):
            for v in range(n):
                out_x[row, i, v] = X[i, v]
    for r in range(N_WHEEL_ROWS):
        for k in range(8):
            for v in range(n):
                out_wheel[row, r, k, v] = WHEEL[r, k, v]
    for r in range(N_AERO):
        for v in range(n):
            out_aero[row, r, v] = AER[r, v]


@njit(**JIT_BATCH)
def rk4_batch(X, t_start, n_steps, dt, speed, kappa, cant, theta_w, lanes, aero_tab, P, MINV,
              record_every, record_state, out_x, out_wheel, out_aero, EV, status, steps, rows):  # fmt: skip
    """Advance the (62, n) states ``X`` of n lanes by up to ``n_steps`` RK4 steps of ``dt`` [s].

    Lane ``v`` does what :func:`railwind.physics.integrator.rk4_integrate` does for one vehicle
    with ``t_start[v]``, ``speed[v]`` [m/s], ``kappa[v]`` [1/m], ``cant[v]`` [rad],
    ``theta_w[v]`` [rad], parameters ``P[:, v]`` (N_PARAMS, n), inverse masses ``MINV[:, v]``
    and the inputs ``lanes`` (the tuple of :meth:`BatchSimulator._lanes`); row ``r`` of
    ``out_x`` (R, 62, n), ``out_wheel`` (R, 5, 8, n) and ``out_aero`` (R, 5, n) receives step
    ``r * record_every``. Writes each lane's ``status``, ``steps`` done and ``rows`` written.
    """
    n = X.shape[1]
    K1, K2, K3, K4 = np.empty_like(X), np.empty_like(X), np.empty_like(X), np.empty_like(X)
    XT = np.empty_like(X)
    GF = np.empty((N_DOF, n))
    WHEEL = np.empty((N_WHEEL_ROWS, 8, n))
    SWHEEL = np.empty_like(WHEEL)
    RAIL1, RAIL2, RAIL4 = np.empty((4 * N_RAIL, n)), np.empty((4 * N_RAIL, n)), np.empty((4 * N_RAIL, n))
    AER1, AER2, AER4 = np.empty((N_AERO, n)), np.empty((N_AERO, n)), np.empty((N_AERO, n))
    T, TH, TD = np.empty(n), np.empty(n), np.empty(n)
    sane = np.empty(n, dtype=np.bool_)
    active = np.ones(n, dtype=np.bool_)
    CC = np.empty((N_CC, n))
    p_lane = np.empty(N_PARAMS)
    for v in range(n):  # per-call constants with the scalar kernel's own function
        p_lane[:] = P[:, v]
        cc = call_constants(p_lane, speed[v], kappa[v], cant[v], theta_w[v])
        for j in range(N_CC):
            CC[j, v] = cc[j]
        status[v], steps[v], rows[v] = STATUS_OK, n_steps, 0
    h2 = 0.5 * dt
    for step in range(n_steps + 1):
        for v in range(n):
            T[v] = t_start[v] + step * dt
        batch_inputs(T, lanes, P, CC, aero_tab, RAIL1, AER1)
        batch_derivative(X, K1, GF, P, MINV, CC, RAIL1, AER1, WHEEL)
        batch_check(T, X, K1, WHEEL, EV, dt, P, active, status, sane)
        if step % record_every == 0:
            _record(step // record_every, X, WHEEL, AER1, record_state, out_x, out_wheel, out_aero)
        n_active = 0
        for v in range(n):
            if active[v]:
                if step % record_every == 0:
                    rows[v] = step // record_every + 1
                if status[v] != STATUS_OK:
                    EV[EV_STATUS_T, v] = T[v]
                    steps[v] = step
                    active[v] = False
                else:
                    n_active += 1
        if n_active == 0 or step == n_steps:
            break
        for v in range(n):
            TH[v] = T[v] + h2
            TD[v] = T[v] + dt
        batch_inputs(TH, lanes, P, CC, aero_tab, RAIL2, AER2)  # both mid-step stages
        _axpy(XT, X, h2, K1)
        batch_derivative(XT, K2, GF, P, MINV, CC, RAIL2, AER2, SWHEEL)
        _axpy(XT, X, h2, K2)
        batch_derivative(XT, K3, GF, P, MINV, CC, RAIL2, AER2, SWHEEL)
        batch_inputs(TD, lanes, P, CC, aero_tab, RAIL4, AER4)
        _axpy(XT, X, dt, K3)
        batch_derivative(XT, K4, GF, P, MINV, CC, RAIL4, AER4, SWHEEL)
        _rk4_update(X, dt, K1, K2, K3, K4, active)


# ---------------------------------------------------------------------------------------------
# The Python face
# ---------------------------------------------------------------------------------------------
_POOLS: dict[tuple[int, int], ThreadPoolExecutor] = {}


def _pool(threads: int) -> ThreadPoolExecutor:
    """A thread pool of this process (a forked child gets its own: threads do not survive fork)."""
    key = (os.getpid(), threads)
    if key not in _POOLS:
        _POOLS[key] = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="railwind-batch")
    return _POOLS[key]


class _Block:
    """Contiguous struct-of-arrays inputs of a run of lanes (one kernel call)."""

    def __init__(self, sims: Sequence[Simulator]) -> None:
        self.sims = list(sims)
        n = len(self.sims)
        self.P = np.empty((N_PARAMS, n))
        self.MINV = np.empty((N_DOF, n))
        self.X = np.empty((N_STATE, n))
        self.EV = np.empty((N_EVENTS, n))
        self.t_start, self.s_car0, self.theta_w = np.empty(n), np.empty(n), np.empty(n)
        self.keys: list[tuple] = []
        self.lanes: tuple = ()

    def _key(self, sim: Simulator) -> tuple:
        w = sim.wind
        return (sim.irregularities, w, w.along_ms, w.vertical_ms, w.t0_s, w.dt_s, w.angle_deg)

    def pack_static(self) -> None:
        """Parameters, irregularities (one copy per distinct profile) and wind of every lane,
        repacked only when a lane's inputs changed (e.g. an env reset)."""
        sims = self.sims
        for j, sim in enumerate(sims):
            self.P[:, j] = sim._p
            self.MINV[:, j] = sim._minv
        keys = [self._key(s) for s in sims]
        if len(keys) == len(self.keys) and all(
            all(a is b or (isinstance(a, float) and a == b) for a, b in zip(k, k0, strict=True))
            for k, k0 in zip(keys, self.keys, strict=True)
        ):
            return
        self.keys = keys
        n = len(sims)
        profiles: dict[int, int] = {}
        idx = np.empty(n, dtype=np.int64)
        for j, sim in enumerate(sims):
            idx[j] = profiles.setdefault(id(sim.irregularities), len(profiles))
        first = {i: sims[j] for j, i in reversed(list(enumerate(idx.tolist())))}
        m = max(s._irr[2].shape[1] for s in sims)
        val = np.zeros((len(profiles), 4, m))
        slope = np.zeros((len(profiles), 4, m))
        for i, sim in first.items():
            k = sim._irr[2].shape[1]
            val[i, :, :k], slope[i, :, :k] = sim._irr[2], sim._irr[3]
        mw = max(s.wind.along_ms.shape[0] for s in sims)
        wa, wv = np.zeros((n, mw)), np.zeros((n, mw))
        wn = np.empty(n, dtype=np.int64)
        for j, sim in enumerate(sims):
            k = wn[j] = sim.wind.along_ms.shape[0]
            wa[j, :k], wv[j, :k] = sim.wind.along_ms, sim.wind.vertical_ms
            self.theta_w[j] = math.radians(sim.wind.angle_deg)
        self.lanes = (
            self.t_start, self.s_car0, np.array([s._irr[0] for s in sims]),
            np.array([s._irr[1] for s in sims]), np.array([s._irr[2].shape[1] for s in sims]),
            idx, val, slope, np.array([s.wind.t0_s for s in sims]),
            np.array([s.wind.dt_s for s in sims]), wn, wa, wv,
        )  # fmt: skip


    def run(self, n_steps: int, dt: float, speed: np.ndarray, kappa: np.ndarray, cant: np.ndarray,
            aero_tab: np.ndarray, record_every: int, record_state: bool) -> tuple:  # fmt: skip
        """Sync the lanes' state in, run the kernel, sync it out; returns the raw outputs."""
        n = len(self.sims)
        for j, sim in enumerate(self.sims):
            self.X[:, j] = sim.x
            self.EV[:, j] = sim.events
            self.t_start[j], self.s_car0[j] = sim.t_s, sim.s_m
        rows = n_steps // record_every + 1
        out_x = np.empty((rows if record_state else 1, N_STATE, n))
        out_wheel = np.empty((rows, N_WHEEL_ROWS, 8, n))
        out_aero = np.empty((rows, N_AERO, n))
        status, steps, nrec = (np.zeros(n, dtype=np.int64) for _ in range(3))
        rk4_batch(self.X, self.t_start, n_steps, dt, speed, kappa, cant, self.theta_w, self.lanes,
                  aero_tab, self.P, self.MINV, record_every, record_state, out_x, out_wheel,
                  out_aero, self.EV, status, steps, nrec)  # fmt: skip
        for j, sim in enumerate(self.sims):
            sim.x[:] = self.X[:, j]
            sim.events[:] = self.EV[:, j]
        return out_x, out_wheel, out_aero, status, steps, nrec


class BatchSimulator:
    """Step many :class:`~railwind.physics.simulator.Simulator` objects together.

    ``advance`` does for every vehicle what ``Simulator.advance`` does (the same bits), in one
    vectorised kernel call per block of lanes, with the blocks spread over threads. The
    simulators stay the owners of their state: it is read before and written back after each
    call, so a lane can be reset or changed through its ``Simulator`` between calls.

    Parameters
    ----------
    sims : sequence of Simulator
        The vehicles; they must share ``dt_s`` and the aerodynamic table.
    block : int
        Lanes per kernel call (the working set of a block should fit in the core's L2 cache;
        ``benchmarks/bench_core.py`` measures the best size).
    threads : int, optional
        Worker threads (default: the number of CPUs, at most the number of blocks).
    """

    def __init__(self, sims: Sequence[Simulator], *, block: int = 32, threads: int | None = None):
        sims = list(sims)
        if not sims:
            raise ParameterError("sims must hold at least one Simulator")
        if not isinstance(block, int) or block < 1:
            raise ParameterError(f"block={block!r} is not allowed; use an integer >= 1")
        self.dt_s = sims[0].dt_s
        self._aero_tab = sims[0]._aero_tab
        for i, s in enumerate(sims):
            if s.dt_s != self.dt_s:
                raise ParameterError(f"sims[{i}].dt_s={s.dt_s!r} differs from sims[0].dt_s={self.dt_s!r}")
            if not np.array_equal(s._aero_tab, self._aero_tab):
                raise ParameterError(f"sims[{i}] has a different aerodynamic table from sims[0]")
        self.sims = sims
        self._blocks = [_Block(sims[lo : lo + block]) for lo in range(0, len(sims), block)]
        n_cpu = os.cpu_count() or 1
        self.threads = max(1, min(threads if threads is not None else n_cpu, len(self._blocks)))

    def __len__(self) -> int:
        return len(self.sims)

    def advance(
        self,
        n_steps: int,
        speed_ms: float | np.ndarray,
        kappa_1m: float | np.ndarray,
        cant_rad: float | np.ndarray,
        *,
        record_every: int = 1,
        record_state: bool = True,
    ) -> list[Chunk]:
        """Integrate ``n_steps`` RK4 steps of every vehicle at its constant speed [m/s],
        curvature [1/m] and cant [rad] (scalars or one value per vehicle); return one
        :class:`~railwind.physics.simulator.Chunk` per vehicle, as ``Simulator.advance``."""
        n = len(self.sims)
        speed, kappa, cant = (np.broadcast_to(np.asarray(a, dtype=np.float64), (n,)).copy()
                              for a in (speed_ms, kappa_1m, cant_rad))  # fmt: skip
        bad = ~(speed >= V_MIN_MS) | ~np.isfinite(speed)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ParameterError(
                f"speed_ms[{i}]={speed[i]!r} is below the minimum speed {V_MIN_MS} m/s at which "
                "the creep dynamics are integrated; allowed range [1, inf) m/s"
            )
        n_steps = int(n_steps)
        t_before = [s.t_s for s in self.sims]
        bounds = np.cumsum([0] + [len(b.sims) for b in self._blocks])
        for b in self._blocks:
            b.pack_static()

        def work(k: int) -> tuple:
            lo, hi = bounds[k], bounds[k + 1]
            return self._blocks[k].run(n_steps, self.dt_s, speed[lo:hi], kappa[lo:hi], cant[lo:hi],
                                       self._aero_tab, record_every, record_state)  # fmt: skip

        if self.threads == 1:
            results = [work(k) for k in range(len(self._blocks))]
        else:
            results = list(_pool(self.threads).map(work, range(len(self._blocks))))
        chunks = []
        for k, (out_x, out_wheel, out_aero, status, steps, nrec) in enumerate(results):
            for j, sim in enumerate(self._blocks[k].sims):
                i = bounds[k] + j
                st, r = int(status[j]), int(nrec[j])
                sim.t_s += int(steps[j]) * sim.dt_s
                sim.s_m += int(steps[j]) * sim.dt_s * float(speed[i])
                t = t_before[i] + np.arange(r) * record_every * sim.dt_s
                x_rec = out_x[:r, :, j] if record_state else sim.x[None, :].copy()
                status_t = float(sim.events[EV_STATUS_T]) if st != STATUS_OK else math.nan
                chunks.append(Chunk(t, x_rec, out_wheel[:r, :, :, j], out_aero[:r, :, j], st, status_t))
        return chunks
