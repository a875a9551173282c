"""Batched RK4: many independent vehicles per kernel call, vectorised across vehicles.

Each vehicle (a *lane*) has its own state, parameters, speed, curvature, cant, irregularities and
wind; they share the time step and the aerodynamic table. Lanes are grouped in blocks of
:data:`W`; a block's data live in one flat *arena* in which row ``r`` of lane ``v`` sits at
``r * W + v`` (struct-of-arrays with a compile-time lane stride), and every hot loop is
``for v in range(W)`` over lanes with a straight-line body: contact, saturation, flange and
bump-stop cases are selects, so LLVM vectorises the loops across vehicles (packed ``ymm``
instructions; :func:`packed_instruction_counts`, the tests and ``benchmarks/bench_core.py``
check the assembly).

**Bit-identical lanes.** The loop bodies call the same small njit laws as the scalar kernel
(``equations.unit_loads``, ``equations.wheelset_loads``, ``equations.call_constants``, ...),
accumulate the generalised forces in the same order and use no fast-math, so a lane computes
the same IEEE operations in the same order as
:func:`railwind.physics.integrator.rk4_integrate` and gives the same bits. ``atan2`` and
``cos``/``sin`` run in scalar loops with the scalar libm (no vector math library is involved),
and the rail lookups are scalar too (faster here than gathers). The wind and rail inputs depend
on time only, so the two mid-step stages share one evaluation, and a step's first stage reuses
the previous step's last one when the two times are equal bit for bit.

**Specialised kernels.** A block whose lanes share their model switches (the usual case) runs
a kernel compiled for those switches (:func:`switch_code`, a compile-time constant), in which
the branches of the other switch values are gone; a mixed block runs the generic kernel, which
evaluates every branch as selects. Both compute the taken path's operations, so both give the
scalar kernel's bits. **Record.** The recorded rows are the arena's own rows, copied block by
block (lane fastest) by streaming (non-temporal) stores; a lane's chunk is a strided view
(:attr:`BatchSimulator.record_wheel`). The divergence guards run in the first stage's pass over
the rows (:func:`_guard`).

**Status per lane.** A lane stops at its first non-``OK`` state exactly as the scalar kernel
does (status, step, rows and the ``events`` record of :mod:`railwind.physics.integrator`); the
other lanes go on. A stopped lane is still computed (masked, not compacted) until all lanes of
its block stop.

**Threads.** :class:`BatchSimulator` splits the blocks over a thread pool; the kernel is
``nogil``, so the threads run in parallel without numba's parallel layer (whose OpenMP backend
breaks a later ``fork``, ecosystem notes). The pool is created lazily per process id, so a
forked child makes its own.
"""

from __future__ import annotations

import math
import os
import platform
import sys
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np
from llvmlite import ir
from numba import literally, njit
from numba.core import cgutils, types
from numba.extending import intrinsic

from railwind.errors import ParameterError

# state offsets are read as dofs.* (compile-time constants): the one DOF map, physics/dofs.py
from railwind.physics import dofs

# the parameter offsets are read as prm.P_* (compile-time constants): one list of them, in params.py
from railwind.physics import params as prm
from railwind.physics.equations import (
    _DEG,
    A_FD,
    A_FL,
    A_MOV,
    A_WIND,
    A_YAW,
    JIT,
    JIT_INLINE,
    JIT_NO_RC,
    N_AERO,
    N_WHEEL_ROWS,
    W_FLANGE,
    W_LIFT,
    W_N,
    W_P,
    W_Q,
    WIND_PAPER,
    _point,
    aero_hermite,
    bump_stop_force,
    call_constants,
    unit_loads,
    wheelset_loads,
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
from railwind.physics.irregularities import hermite_basis
from railwind.physics.params import N_PARAMS
from railwind.physics.simulator import V_MIN_MS, Chunk, Simulator

# no reference counting in the block kernels (they allocate nothing; equations.JIT_NO_RC)
JIT_BATCH = dict(JIT_NO_RC, nogil=True)

# Lanes per block: the arena of a block is one flat array in which row r of lane v sits at
# r * W + v. With W a compile-time constant every access of a loop is a constant offset from
# one base pointer, so LLVM proves the rows independent and vectorises without runtime alias
# checks (with a (rows, n) array of run-time stride it gave up: too many checks).
# 16 lanes: with 8, LLVM fully unrolled the short lane loops and then left them scalar (numba runs
# no SLP vectoriser), so only some loops vectorised. 16 against 32: a 32-lane block's arena
# (~110 KB) streams from L2 on every pass of the derivative, a 16-lane block's rows that one
# derivative touches (~45 KB) nearly fit in L1; measured 1.11x faster per vehicle-step
# (interleaved, 32 lanes, 0.875 against 0.974 us; an arena-wide lane loop fused over all units
# measured in between, 0.918 us, and compiled 4x slower). A batch is padded to whole blocks
# (padding lanes are computed too), so batches of a multiple of 16 use the kernel fully.
W = 16
# Rows of the arena: integrator state, the RK4 sum, the derivative's input, the generalised
# forces, per-lane parameters, inverse masses, call constants, inputs and outputs.
R_XS = 0
R_ACC = R_XS + dofs.N_STATE  # the running RK4 sum k1 + 2 k2 + 2 k3 (+ k4)
R_X = R_ACC + dofs.N_STATE
R_GF = R_X + dofs.N_STATE
R_P = R_GF + dofs.N_DOF
R_MINV = R_P + N_PARAMS
R_CC = R_MINV + dofs.N_DOF
R_RAIL = R_CC + 12
R_AER = R_RAIL + 32
R_WHEEL = R_AER + N_AERO  # wheel row r, wheel k at R_WHEEL + 8 r + k
R_EV = R_WHEEL + 8 * N_WHEEL_ROWS
R_LANE = R_EV + N_EVENTS
# per-lane scalars
(
    L_T,
    L_T0,
    L_SCAR0,
    L_IRR_S0,
    L_IRR_DS,
    L_IRR_N,
    L_IRR_IDX,
    L_WIND_T0,
    L_WIND_DT,
    L_WIND_N,
    L_ACTIVE,
    L_SANE,
    L_STATUS,
    L_AERO_K,
    L_TPREV,
    L_STEPS,
    L_NREC,
) = range(R_LANE, R_LANE + 17)
N_ROWS = R_LANE + 17
# Rows of the per-lane call constants (railwind.physics.equations.call_constants).
N_CC = 12
CC_V, CC_KAPPA, CC_THETA, CC_ANC, CC_GN = 0, 1, 3, 4, 5
CC_INV_V, CC_INV_R0, CC_LAM_R0, CC_PS_KRZ, CC_COS, CC_SIN = 6, 7, 8, 9, 10, 11
N_RAIL = 8  # rail values per wheelset: y_rL, y_rR, z_rL, z_rR and their slopes
# Acceleration guard of each rate row (angles have a 10x larger bound, integrator.state_is_sane).
_ACC_LIMIT = np.where(IS_ANGLE, 10.0 * DIVERGED_ACC, DIVERGED_ACC)

# Specialised kernels. The kernels take a *switch code* ``spec``, a compile-time constant
# (numba ``literally``: one compiled kernel per code, cached on disk like the others): digit k
# (base 4, weight SPEC_WEIGHT[k]) of the code is 0 where the lanes' own switch row SPEC_ROWS[k]
# is read (the generic kernel: code 0, every branch of every lane as selects) or 1 + the value
# that all lanes of the block share. A shared value is a constant, so the branches it decides
# fold away in LLVM: the taken path is the same IEEE operations as in the generic kernel and
# the scalar kernel (the same bits), the others vanish (Hertz or linear normal contact, one
# creep law of three and its square roots and divisions, flange, P-delta, bump stop, wind mode).
SPEC_ROWS = (prm.S_CONTACT, prm.S_CREEP, prm.S_FLANGE, prm.S_GYRO, prm.S_PDELTA, prm.S_BUMP, prm.S_WINDMODE)
SPEC_WEIGHT = tuple(4**k for k in range(len(SPEC_ROWS)))
SP_CONTACT, SP_CREEP, SP_FLANGE, SP_GYRO, SP_PDELTA, SP_BUMP, SP_WINDMODE = SPEC_WEIGHT
GENERIC = 0


def switch_code(switch_rows: np.ndarray) -> int:
    """The switch code of a block whose lanes have the packed switch values ``switch_rows``
    (len(SPEC_ROWS), lanes): a digit 1 + the value where all lanes agree, 0 where they differ."""
    code = 0
    for k, row in enumerate(switch_rows):
        if np.all(row == row[0]) and row[0] in (0.0, 1.0, 2.0):
            code += SPEC_WEIGHT[k] * (int(row[0]) + 1)
    return code


@njit(**JIT_INLINE)
def _switch(a, v, spec, weight, row):
    """The switch value of lane ``v`` in packed row ``row``: the constant of the code's digit
    ``weight`` if it has one, else the lane's own (a float, as packed)."""
    d = (spec // weight) % 4
    return a[ix(R_P + row, v)] if d == 0 else float(d - 1)


@njit(**JIT_INLINE)
def ix(row, v):
    """Index of row ``row``, lane ``v`` in a block's arena."""
    return row * W + v


@njit(**JIT_BATCH)
def batch_aero(a, lane0, wind_along, wind_vert, tab, spec):
    """equations.wind_sample and aero_loads for every lane at its time (row L_T), split into
    vectorised loops (interpolation, dynamic pressure, table interpolation) around a scalar
    loop with the scalar libm ``atan2``; the same operations as the scalar kernel.

    Scratch: the rows A_FD, A_FL, A_MOV hold v_x, v_y, q until the loads overwrite them."""
    _prefer_wide_vectors()
    literally(spec)
    for v in range(W):
        u_t = (a[ix(L_T, v)] - a[ix(L_WIND_T0, v)]) / a[ix(L_WIND_DT, v)]
        nw = int(a[ix(L_WIND_N, v)])
        first = u_t <= 0.0
        last = u_t >= nw - 1
        kw = int(u_t) if (not first) & (not last) else 0
        fw = u_t - kw
        row = lane0 + v
        a0, a1, w0, w1 = (
            wind_along[row, kw],
            wind_along[row, kw + 1],
            wind_vert[row, kw],
            wind_vert[row, kw + 1],
        )
        ua_in = a0 + fw * (a1 - a0)
        uv_in = w0 + fw * (w1 - w0)
        ua = wind_along[row, 0] if first else (wind_along[row, nw - 1] if last else ua_in)
        uv = wind_vert[row, 0] if first else (wind_vert[row, nw - 1] if last else uv_in)
        rho = a[ix(R_P + prm.P_RHO, v)]
        vx = ua * a[ix(R_CC + CC_COS, v)] - a[ix(R_CC + CC_V, v)]
        vy = ua * a[ix(R_CC + CC_SIN, v)]
        q_rel = 0.5 * rho * (vx * vx + vy * vy + uv * uv)
        q_paper = 0.5 * rho * (ua * ua + uv * uv)
        paper = int(_switch(a, v, spec, SP_WINDMODE, prm.S_WINDMODE)) == WIND_PAPER
        a[ix(R_AER + A_WIND, v)] = ua
        a[ix(R_AER + A_FD, v)], a[ix(R_AER + A_FL, v)] = vx, vy
        a[ix(R_AER + A_MOV, v)] = q_paper if paper else q_rel
    for v in range(W):  # atan2 does not vectorise without a vector libm: scalar, the scalar libm
        if int(_switch(a, v, spec, SP_WINDMODE, prm.S_WINDMODE)) == WIND_PAPER:
            yaw = a[ix(R_CC + CC_THETA, v)] * _DEG
        else:
            yaw = math.atan2(a[ix(R_AER + A_FL, v)], -a[ix(R_AER + A_FD, v)]) * _DEG
            if yaw < 0.0:
                yaw = -yaw
        a[ix(R_AER + A_YAW, v)] = yaw
    n = tab.shape[1]
    for v in range(W):
        a[ix(L_AERO_K, v)] = 0.0
    for j in range(1, n - 1):  # the table interval: the count of the nodes below the angle
        for v in range(W):
            yaw = a[ix(R_AER + A_YAW, v)]
            ang = 180.0 - yaw if yaw > 90.0 else yaw
            a[ix(L_AERO_K, v)] += 1.0 if tab[0, j] < ang else 0.0
    for v in range(W):
        yaw = a[ix(R_AER + A_YAW, v)]
        ang = 180.0 - yaw if yaw > 90.0 else yaw
        cd, cl, cm = _aero_coefficients_lane(ang, int(a[ix(L_AERO_K, v)]), tab)
        q = a[ix(R_AER + A_MOV, v)]
        sgn = a[ix(R_P + prm.S_WINDTO, v)]
        a[ix(R_AER + A_FD, v)] = sgn * q * cd * a[ix(R_P + prm.P_AREF_D, v)]
        a[ix(R_AER + A_FL, v)] = q * cl * a[ix(R_P + prm.P_AREF_L, v)]
        a[ix(R_AER + A_MOV, v)] = sgn * q * cm * a[ix(R_P + prm.P_AREF_M, v)]


@njit(**JIT_INLINE)
def _aero_coefficients_lane(ang, k, tab):
    """equations.aero_coefficients with the interval ``k`` found by counting, as selects."""
    n = tab.shape[1]
    below = ang <= tab[0, 0]
    above = ang >= tab[0, n - 1]
    cd, cl, cm = aero_hermite(ang, k, tab)
    cd = tab[1, 0] if below else (tab[1, n - 1] if above else cd)
    cl = tab[2, 0] if below else (tab[2, n - 1] if above else cl)
    cm = tab[3, 0] if below else (tab[3, n - 1] if above else cm)
    return cd, cl, cm


@njit(**JIT_INLINE)
def _rails(irr, pi, j0, nn, s0, ds, s):
    """railwind.physics.irregularities.hermite_eval at arc length ``s`` [m] on the profile of
    lane ``pi``, whose nodes ``j0 ..`` are row ``pi`` of ``irr`` (n_lanes, M, 8; node j at
    ``irr[pi, j - j0]``, :meth:`BatchSimulator._pack_rails`): a node holds the four channel
    values then their slopes, so one lookup reads two contiguous runs instead of sixteen rows.
    The same operations and rules (zero fill before the start, NaN for NaN, hold at the end);
    returns y_rL, y_rR, z_rL, z_rR [m] and their slopes [m/m] (as values, not stores into the
    arena: 2.5x faster)."""
    inv_ds = 1.0 / ds
    x = (s - s0) * inv_ds
    if not x >= 0.0:  # before the start, or NaN
        f = x if x != x else 0.0
        return f, f, f, f, f, f, f, f
    if x >= nn - 1:  # hold the last value beyond the end
        j = nn - 1 - j0
        return irr[pi, j, 0], irr[pi, j, 1], irr[pi, j, 2], irr[pi, j, 3], 0.0, 0.0, 0.0, 0.0
    node = int(x)
    h01, h10, h11, d01, d10, d11 = hermite_basis(x - node, ds, inv_ds)
    i = node - j0
    y0, y1 = (
        (irr[pi, i, 0], irr[pi, i, 1], irr[pi, i, 2], irr[pi, i, 3]),
        (irr[pi, i + 1, 0], irr[pi, i + 1, 1], irr[pi, i + 1, 2], irr[pi, i + 1, 3]),
    )
    m0, m1 = (
        (irr[pi, i, 4], irr[pi, i, 5], irr[pi, i, 6], irr[pi, i, 7]),
        (irr[pi, i + 1, 4], irr[pi, i + 1, 5], irr[pi, i + 1, 6], irr[pi, i + 1, 7]),
    )
    d = (y1[0] - y0[0], y1[1] - y0[1], y1[2] - y0[2], y1[3] - y0[3])
    return (
        y0[0] + h01 * d[0] + h10 * m0[0] + h11 * m1[0],
        y0[1] + h01 * d[1] + h10 * m0[1] + h11 * m1[1],
        y0[2] + h01 * d[2] + h10 * m0[2] + h11 * m1[2],
        y0[3] + h01 * d[3] + h10 * m0[3] + h11 * m1[3],
        d01 * d[0] + d10 * m0[0] + d11 * m1[0],
        d01 * d[1] + d10 * m0[1] + d11 * m1[1],
        d01 * d[2] + d10 * m0[2] + d11 * m1[2],
        d01 * d[3] + d10 * m0[3] + d11 * m1[3],
    )


@njit(**JIT_BATCH)
def batch_inputs(a, lane0, irr, wind_along, wind_vert, aero_tab, spec):
    """Rail irregularities under every wheelset and the aerodynamic loads of each lane of the
    block arena ``a`` at its time (row L_T); both depend on time only. ``lane0`` is the block's
    first lane in the (n, Mw) wind arrays.

    The rails are looked up lane by lane (scalar loads from a node-major copy): vectorised
    across lanes the lookups are 20 gathers per wheelset, and that version measured about 3x
    slower here (150 against 45 ns per lane and evaluation, same load) than this one."""
    _prefer_wide_vectors()
    literally(spec)
    for v in range(W):
        nn = int(a[ix(L_IRR_N, v)])
        j0 = int(a[ix(L_IRR_IDX, v)])  # the first node of the lane's window
        s0, ds = a[ix(L_IRR_S0, v)], a[ix(L_IRR_DS, v)]
        s_car = a[ix(L_SCAR0, v)] + a[ix(R_CC + CC_V, v)] * (a[ix(L_T, v)] - a[ix(L_T0, v)])
        lc, lw = a[ix(R_P + prm.P_LC, v)], a[ix(R_P + prm.P_LW, v)]
        for iw in range(4):
            s_i = 1.0 - 2.0 * (iw // 2)  # dofs.WHEELSET_BOGIE_SIGN
            s_j = 1.0 - 2.0 * (iw % 2)  # dofs.WHEELSET_AXLE_SIGN
            rail = _rails(irr, lane0 + v, j0, nn, s0, ds, s_car + s_i * lc + s_j * lw)
            r = R_RAIL + N_RAIL * iw
            for c in range(N_RAIL):
                a[ix(r + c, v)] = rail[c]
    batch_aero(a, lane0, wind_along, wind_vert, aero_tab, spec)


@njit(**JIT_INLINE)
def _body(a, b, v):
    """(y, z, phi, theta, psi) and rates of body block ``b`` of lane ``v`` (derivative input)."""
    x, r = R_X + b, R_X + dofs.N_DOF + b
    return (
        a[ix(x + dofs.BY, v)],
        a[ix(x + dofs.BZ, v)],
        a[ix(x + dofs.BPHI, v)],
        a[ix(x + dofs.BTHETA, v)],
        a[ix(x + dofs.BPSI, v)],
        a[ix(r + dofs.BY, v)],
        a[ix(r + dofs.BZ, v)],
        a[ix(r + dofs.BPHI, v)],
        a[ix(r + dofs.BTHETA, v)],
        a[ix(r + dofs.BPSI, v)],
    )


@njit(**JIT_INLINE)
def _wheelset(a, b, v):
    """The wheelset block ``b`` of lane ``v`` in the form of :func:`_body` (theta = 0)."""
    x, r = R_X + b, R_X + dofs.N_DOF + b
    return (
        a[ix(x + dofs.WY, v)],
        a[ix(x + dofs.WZ, v)],
        a[ix(x + dofs.WPHI, v)],
        0.0,
        a[ix(x + dofs.WPSI, v)],
        a[ix(r + dofs.WY, v)],
        a[ix(r + dofs.WZ, v)],
        a[ix(r + dofs.WPHI, v)],
        0.0,
        a[ix(r + dofs.WPSI, v)],
    )


@njit(**JIT_BATCH)
def batch_suspension(a, spec):
    """Zero the generalised forces and add the primary and secondary units and the bump stops,
    in the order of :func:`railwind.physics.equations.rhs_core` (the same sums, the same bits)."""
    _prefer_wide_vectors()
    literally(spec)
    for r in range(dofs.N_DOF):
        for v in range(W):
            a[ix(R_GF + r, v)] = 0.0
    for iw in range(4):
        b = dofs.W0 + 4 * iw
        # the dofs sign tables as arithmetic: a load from a global array hides that the
        # block index is >= 0 and numba's index wraparound then blocks the vectoriser
        it = dofs.T0 + 5 * (iw // 2)  # dofs.WHEELSET_BOGIE
        s_j = 1.0 - 2.0 * (iw % 2)  # dofs.WHEELSET_AXLE_SIGN
        for side in range(2):
            sg = 1.0 - 2.0 * side
            for v in range(W):
                dp = a[ix(R_P + prm.P_DP, v)]
                fy, fz, ma_x, _, ma_z, mb_x, mb_y, mb_z = _unit_lane(
                    a,
                    v,
                    _wheelset(a, b, v),
                    _body(a, it, v),
                    (0.0, sg * dp, 0.0),
                    (s_j * a[ix(R_P + prm.P_LW, v)], sg * dp, -a[ix(R_P + prm.P_HTP, v)]),
                    PRIMARY_UNIT,
                    spec,
                )
                g = R_GF + b
                a[ix(g + dofs.WY, v)] += fy
                a[ix(g + dofs.WZ, v)] += fz
                a[ix(g + dofs.WPHI, v)] += ma_x
                a[ix(g + dofs.WPSI, v)] += ma_z
                _add_to_upper(a, R_GF + it, v, fy, fz, mb_x, mb_y, mb_z)
    for ib in range(2):
        s_i = 1.0 if ib == 0 else -1.0
        it = dofs.T0 + 5 * ib
        for side in range(2):
            sg = 1.0 - 2.0 * side
            for v in range(W):
                ds = a[ix(R_P + prm.P_DS, v)]
                fy, fz, ma_x, ma_y, ma_z, mb_x, mb_y, mb_z = _unit_lane(
                    a,
                    v,
                    _body(a, it, v),
                    _body(a, dofs.C0, v),
                    (0.0, sg * ds, a[ix(R_P + prm.P_HTS, v)]),
                    (s_i * a[ix(R_P + prm.P_LC, v)], sg * ds, -a[ix(R_P + prm.P_HCS, v)]),
                    SECONDARY_UNIT,
                    spec,
                )
                g = R_GF + it
                a[ix(g + dofs.BY, v)] += fy
                a[ix(g + dofs.BZ, v)] += fz
                a[ix(g + dofs.BPHI, v)] += ma_x
                a[ix(g + dofs.BTHETA, v)] += ma_y
                a[ix(g + dofs.BPSI, v)] += ma_z
                _add_to_upper(a, R_GF + dofs.C0, v, fy, fz, mb_x, mb_y, mb_z)
        for v in range(W):
            _bump_stop_lane(a, it, s_i, v, spec)


#: parameter rows of a suspension unit: stiffness x, y, z, damping x, y, z, static length
PRIMARY_UNIT = (prm.P_KPX, prm.P_KPY, prm.P_KPZ, prm.P_CPX, prm.P_CPY, prm.P_CPZ, prm.P_S0P)
SECONDARY_UNIT = (prm.P_KSX, prm.P_KSY, prm.P_KSZ, prm.P_CSX, prm.P_CSY, prm.P_CSZ, prm.P_S0S)


@njit(**JIT_INLINE)
def _unit_lane(a, v, lower, upper, pa, pb, rows, spec):
    """equations.unit_loads of one suspension unit of lane ``v``, its parameters read from the
    arena rows ``rows`` (:data:`PRIMARY_UNIT` or :data:`SECONDARY_UNIT`)."""
    k = (
        a[ix(R_P + rows[0], v)],
        a[ix(R_P + rows[1], v)],
        a[ix(R_P + rows[2], v)],
        a[ix(R_P + rows[3], v)],
        a[ix(R_P + rows[4], v)],
        a[ix(R_P + rows[5], v)],
    )
    kappa = a[ix(R_CC + CC_KAPPA, v)]
    pdelta = _switch(a, v, spec, SP_PDELTA, prm.S_PDELTA) != 0.0
    return unit_loads(lower, upper, pa, pb, k, a[ix(R_P + rows[6], v)], kappa, pdelta)


@njit(**JIT_INLINE)
def _add_to_upper(a, g, v, fy, fz, mb_x, mb_y, mb_z):
    """The upper body's share of a unit (it receives -f), as in equations._add_unit."""
    a[ix(g + dofs.BY, v)] -= fy
    a[ix(g + dofs.BZ, v)] -= fz
    a[ix(g + dofs.BPHI, v)] += mb_x
    a[ix(g + dofs.BTHETA, v)] += mb_y
    a[ix(g + dofs.BPSI, v)] -= mb_z


@njit(**JIT_INLINE)
def _bump_stop_lane(a, it, s_i, v, spec):
    """equations._add_bump_stop for lane ``v``, branch-free: a lane without a bump stop or
    inside the dead band keeps its sums untouched (not even + 0.0, which turns -0.0 into 0.0)."""
    hts, hcs, lc, kappa = (
        a[ix(R_P + prm.P_HTS, v)],
        a[ix(R_P + prm.P_HCS, v)],
        a[ix(R_P + prm.P_LC, v)],
        a[ix(R_CC + CC_KAPPA, v)],
    )
    bt, bc = _body(a, it, v), _body(a, dofs.C0, v)
    _, dty, _ = _point(bt[0], bt[1], bt[2], bt[3], bt[4], 0.0, 0.0, hts, kappa)
    _, dcy, _ = _point(bc[0], bc[1], bc[2], bc[3], bc[4], s_i * lc, 0.0, -hcs, kappa)
    f = bump_stop_force(dty, dcy, a[ix(R_P + prm.P_BS_GAP, v)], a[ix(R_P + prm.P_BS_K, v)])
    on = (_switch(a, v, spec, SP_BUMP, prm.S_BUMP) != 0.0) & (f != 0.0)
    gt, gc = R_GF + it, R_GF + dofs.C0
    g0, g1, g2 = a[ix(gt + dofs.BY, v)], a[ix(gt + dofs.BPHI, v)], a[ix(gc + dofs.BY, v)]
    g3, g4 = a[ix(gc + dofs.BPHI, v)], a[ix(gc + dofs.BPSI, v)]
    a[ix(gt + dofs.BY, v)] = g0 + f if on else g0
    a[ix(gt + dofs.BPHI, v)] = g1 + -hts * f if on else g1
    a[ix(gc + dofs.BY, v)] = g2 - f if on else g2
    a[ix(gc + dofs.BPHI, v)] = g3 - hcs * f if on else g3
    a[ix(gc + dofs.BPSI, v)] = g4 - s_i * lc * f if on else g4


@njit(**JIT_INLINE)
def _contact_params(a, v):
    """equations.contact_params of lane ``v``."""
    return (
        a[ix(R_P + prm.P_R0, v)],
        a[ix(R_P + prm.P_A, v)],
        a[ix(R_P + prm.P_LAM, v)],
        a[ix(R_P + prm.P_MU, v)],
        a[ix(R_P + prm.P_F11, v)],
        a[ix(R_P + prm.P_F12, v)],
        a[ix(R_P + prm.P_F22, v)],
        a[ix(R_P + prm.P_F33, v)],
        a[ix(R_P + prm.P_DELTA0, v)],
        a[ix(R_P + prm.P_CH, v)],
        a[ix(R_P + prm.P_PS, v)],
        a[ix(R_P + prm.P_KRZ, v)],
        a[ix(R_P + prm.P_CRZ, v)],
        a[ix(R_P + prm.P_KF, v)],
        a[ix(R_P + prm.P_DF, v)],
        a[ix(R_P + prm.S_CREEPV, v)],
        a[ix(R_P + prm.P_IWY, v)],
    )


@njit(**JIT_BATCH)
def batch_contact(a, spec):
    """Add the wheel-rail loads of every wheelset and write the wheel quantities of each lane,
    as the contact loop of equations.rhs_core."""
    _prefer_wide_vectors()
    literally(spec)
    for iw in range(4):
        for v in range(W):
            _wheelset_contact_lane(a, v, iw, spec)


@njit(**JIT_INLINE)
def _wheelset_contact_lane(a, v, iw, spec):
    """The wheel-rail loads of wheelset ``iw`` of lane ``v``."""
    b = dofs.W0 + 4 * iw
    r = R_RAIL + N_RAIL * iw
    k = 2 * iw
    x, xd = R_X + b, R_X + dofs.N_DOF + b
    q = (
        a[ix(x + dofs.WY, v)],
        a[ix(x + dofs.WZ, v)],
        a[ix(x + dofs.WPHI, v)],
        a[ix(x + dofs.WPSI, v)],
        a[ix(xd + dofs.WY, v)],
        a[ix(xd + dofs.WZ, v)],
        a[ix(xd + dofs.WPHI, v)],
        a[ix(xd + dofs.WPSI, v)],
    )
    rail = (
        a[ix(r, v)],
        a[ix(r + 1, v)],
        a[ix(r + 2, v)],
        a[ix(r + 3, v)],
        a[ix(r + 4, v)],
        a[ix(r + 5, v)],
        a[ix(r + 6, v)],
        a[ix(r + 7, v)],
    )
    c = R_CC
    kin = (
        a[ix(c + CC_V, v)],
        a[ix(c + CC_KAPPA, v)],
        a[ix(c + CC_INV_V, v)],
        a[ix(c + CC_INV_R0, v)],
        a[ix(c + CC_LAM_R0, v)],
        a[ix(c + CC_PS_KRZ, v)],
    )
    g_y, g_z, g_phi, g_psi, nl, nr, lift_l, lift_r, pl, pr, ql, qr, ffl, ffr = wheelset_loads(
        q,
        rail,
        kin,
        _contact_params(a, v),
        int(_switch(a, v, spec, SP_CONTACT, prm.S_CONTACT)),
        int(_switch(a, v, spec, SP_CREEP, prm.S_CREEP)),
        _switch(a, v, spec, SP_FLANGE, prm.S_FLANGE) != 0.0,
        _switch(a, v, spec, SP_GYRO, prm.S_GYRO) != 0.0,
    )
    wh = R_WHEEL + k
    a[ix(wh + 8 * W_N, v)], a[ix(wh + 8 * W_N + 1, v)] = nl, nr
    a[ix(wh + 8 * W_LIFT, v)], a[ix(wh + 8 * W_LIFT + 1, v)] = lift_l, lift_r
    a[ix(wh + 8 * W_P, v)], a[ix(wh + 8 * W_P + 1, v)] = pl, pr
    a[ix(wh + 8 * W_Q, v)], a[ix(wh + 8 * W_Q + 1, v)] = ql, qr
    a[ix(wh + 8 * W_FLANGE, v)], a[ix(wh + 8 * W_FLANGE + 1, v)] = ffl, ffr
    mw = a[ix(R_P + prm.P_MW, v)]
    g = R_GF + b
    a[ix(g + dofs.WY, v)] += g_y + mw * a[ix(c + CC_ANC, v)]
    a[ix(g + dofs.WZ, v)] += g_z - mw * a[ix(c + CC_GN, v)]
    a[ix(g + dofs.WPHI, v)] += g_phi
    a[ix(g + dofs.WPSI, v)] += g_psi


@njit(**JIT_INLINE)
def _body_loads_lane(a, v):
    """Gravity and curving on the bogies and the car, and the wind loads on the car."""
    mt = a[ix(R_P + prm.P_MT, v)]
    g0, g1 = R_GF + dofs.T0, R_GF + dofs.T0 + 5
    a[ix(g0 + dofs.BY, v)] += mt * a[ix(R_CC + CC_ANC, v)]
    a[ix(g0 + dofs.BZ, v)] -= mt * a[ix(R_CC + CC_GN, v)]
    a[ix(g1 + dofs.BY, v)] += mt * a[ix(R_CC + CC_ANC, v)]
    a[ix(g1 + dofs.BZ, v)] -= mt * a[ix(R_CC + CC_GN, v)]
    g = R_GF + dofs.C0
    mc = a[ix(R_P + prm.P_MC, v)]
    a[ix(g + dofs.BY, v)] += mc * a[ix(R_CC + CC_ANC, v)] + a[ix(R_AER + A_FD, v)]
    a[ix(g + dofs.BZ, v)] += -mc * a[ix(R_CC + CC_GN, v)] + a[ix(R_AER + A_FL, v)]
    a[ix(g + dofs.BPHI, v)] -= a[ix(R_AER + A_MOV, v)]


@njit(**JIT_BATCH)
def batch_stage(a, spec, stage, dt):
    """RK4 stage ``stage`` (1 to 4, a compile-time constant) of a step of ``dt`` [s]: the forces
    of equations.rhs_core (suspension, contact, body loads) on the derivative input R_X, then
    in one pass over the rows its derivative k folded into the RK4 sum with the next stage's
    input R_X = R_XS + h k (stage 1 also runs the divergence guards, :func:`_guard`), or, at stage
    4, the new state (:func:`_fold`): the stages need no rows of their own and no copies, and
    the fold costs no pass over the rows of its own."""
    _prefer_wide_vectors()
    literally(spec)
    literally(stage)
    batch_suspension(a, spec)
    batch_contact(a, spec)
    for v in range(W):
        _body_loads_lane(a, v)
    h = dt if stage == 3 else 0.5 * dt
    c = dt / 6.0
    if stage == 1:
        for v in range(W):
            a[ix(L_SANE, v)] = 1.0
    for i in range(dofs.N_DOF):
        lim = _ACC_LIMIT[i]
        for v in range(W):
            # the rate row is read before the fold of row N_DOF + i overwrites it
            kx = a[ix(R_X + dofs.N_DOF + i, v)]
            ka = a[ix(R_GF + i, v)] * a[ix(R_MINV + i, v)]
            if stage == 1:
                _guard(a, i, v, kx, ka, lim)
            _fold(a, i, v, kx, stage, h, c)
            _fold(a, dofs.N_DOF + i, v, ka, stage, h, c)


@njit(**JIT_INLINE)
def _guard(a, i, v, kx, ka, lim):
    """The divergence guards of integrator.state_is_sane on the rows ``i`` and N_DOF + i of
    lane ``v`` at the first stage (whose input is the state R_XS, so the rate row is ``kx``, the
    derivative of row i): displacement within DIVERGED_DISP, rate finite, acceleration within
    ``lim`` (which a NaN or an infinity is not); clears the lane's row L_SANE where they fail."""
    ok = (abs(a[ix(R_XS + i, v)]) <= DIVERGED_DISP) & math.isfinite(kx) & (abs(ka) <= lim)
    a[ix(L_SANE, v)] = a[ix(L_SANE, v)] if ok else 0.0


@njit(**JIT_INLINE)
def _fold(a, r, v, k, stage, h, c):
    """Stage ``stage``'s derivative ``k`` of state row ``r`` of lane ``v`` into the RK4 sum
    R_ACC and the next stage's input (stage 4: x + dt / 6 (k1 + 2 k2 + 2 k3 + k4) where the
    lane is active, into the state and the next step's first input). The scalar kernel
    evaluates k1 + 2 k2 + 2 k3 + k4 left to right, so accumulating it stage by stage is the same
    operations in the same order (the same bits)."""
    if stage == 1:
        a[ix(R_ACC + r, v)] = k
        a[ix(R_X + r, v)] = a[ix(R_XS + r, v)] + h * k
    elif stage == 4:
        x = a[ix(R_XS + r, v)]
        new = x + c * (a[ix(R_ACC + r, v)] + k)
        new = new if a[ix(L_ACTIVE, v)] != 0.0 else x
        a[ix(R_XS + r, v)] = new
        a[ix(R_X + r, v)] = new
    else:
        a[ix(R_ACC + r, v)] = a[ix(R_ACC + r, v)] + 2.0 * k
        a[ix(R_X + r, v)] = a[ix(R_XS + r, v)] + h * k


@njit(**JIT_BATCH)
def batch_check(a, dt):
    """:func:`railwind.physics.integrator.check_outcome` for every active lane on the state
    R_XS after its first stage, which has written the divergence guards' verdict into row
    L_SANE (:func:`_guard`): the same rules, lift timers and event updates; writes the lane's
    status row (active lanes only)."""
    _prefer_wide_vectors()
    for v in range(W):  # the outcome rules, branch-free (vectorised); stopped lanes keep theirs
        _check_lane(a, v, dt, a[ix(L_ACTIVE, v)] != 0.0)


@njit(**JIT_INLINE)
def _check_lane(a, v, dt, active):
    """The lift, derailment and overturning rules of check_outcome for lane ``v`` as selects:
    every event row and the status row are written with their new value where the lane is
    ``active`` and their old one elsewhere (the same values as the scalar kernel's branches)."""
    t = a[ix(L_T, v)]
    e = R_EV
    st = STATUS_OK
    fresh = t > a[ix(e + EV_CHECKED_T, v)]
    wheel_no = a[ix(e + EV_STATUS_WHEEL, v)]
    any_lift = False
    for k in range(8):
        lifted = a[ix(R_WHEEL + 8 * W_N + k, v)] == 0.0
        derailed = lifted & (a[ix(R_WHEEL + 8 * W_LIFT + k, v)] > a[ix(R_P + prm.P_HF, v)])
        any_lift |= lifted
        st = STATUS_DERAILED if derailed else st
        wheel_no = float(k) if derailed else wheel_no
    count = any_lift & fresh
    steps = a[ix(e + EV_LIFT_STEPS, v)]
    first = a[ix(e + EV_FIRST_LIFT_T, v)]
    new_steps = steps + 1.0 if count else steps
    new_first = t if count & math.isnan(first) else first
    for b in range(2):
        for side in range(2):
            slot = e + EV_LIFT_TIMER + 2 * b + side
            n_front = a[ix(R_WHEEL + 8 * W_N + 4 * b + side, v)]
            n_rear = a[ix(R_WHEEL + 8 * W_N + 4 * b + 2 + side, v)]
            both = (n_front == 0.0) & (n_rear == 0.0)
            timer = a[ix(slot, v)]
            timer = timer + dt if both & fresh else timer
            over = both & (timer >= OVERTURN_LIFT_S - 0.5 * dt) & (st == STATUS_OK)
            st = STATUS_OVERTURNED if over else st
            wheel_no = float(2 * b + side) if over else wheel_no
            timer = timer if both else 0.0
            a[ix(slot, v)] = timer if active else a[ix(slot, v)]
    roll = (abs(a[ix(R_XS + dofs.C0 + dofs.BPHI, v)]) >= OVERTURN_ROLL_RAD) & (st == STATUS_OK)
    st = STATUS_OVERTURNED if roll else st
    wheel_no = -1.0 if roll else wheel_no
    st = STATUS_DIVERGED if a[ix(L_SANE, v)] == 0.0 else st  # overrides an outcome of the same step
    a[ix(e + EV_CHECKED_T, v)] = t if active else a[ix(e + EV_CHECKED_T, v)]
    a[ix(e + EV_STATUS_WHEEL, v)] = wheel_no if active else a[ix(e + EV_STATUS_WHEEL, v)]
    a[ix(e + EV_LIFT_STEPS, v)] = new_steps if active else steps
    a[ix(e + EV_FIRST_LIFT_T, v)] = new_first if active else first
    a[ix(L_STATUS, v)] = float(st) if active else a[ix(L_STATUS, v)]


# The row-by-row loops below run over whole row blocks (rows r0 .. r0 + m of all W lanes are
# one contiguous run).
@njit(**JIT_INLINE)
def _copy_rows(a, dst, src, n_rows):
    for j in range(n_rows * W):
        a[dst * W + j] = a[src * W + j]


@intrinsic
def _stream4(typingctx, dst, d0, src, s0):
    """Copy the four doubles ``src.flat[s0 : s0 + 4]`` to ``dst.flat[d0 : d0 + 4]`` with one
    non-temporal (streaming) store: the record is written once and read after the call, so it
    bypasses the caches instead of evicting the arena from them and reading each line of the
    record in before writing it. ``dst`` must be C-contiguous and ``d0`` a multiple of 4 from a
    32-byte aligned start (:func:`aligned_empty`; a record row is a multiple of 64 bytes)."""

    def codegen(context, builder, sig, args):
        vec = ir.VectorType(ir.DoubleType(), 4)
        d = context.make_array(sig.args[0])(context, builder, args[0])
        s = context.make_array(sig.args[2])(context, builder, args[2])
        v = builder.load(builder.bitcast(builder.gep(s.data, [args[3]]), vec.as_pointer()), align=8)
        st = builder.store(v, builder.bitcast(builder.gep(d.data, [args[1]]), vec.as_pointer()), align=32)
        st.set_metadata("nontemporal", builder.module.add_metadata([ir.IntType(32)(1)]))
        return context.get_dummy_value()

    return types.void(dst, d0, src, s0), codegen


@intrinsic
def _store_fence(typingctx):
    """``sfence`` on x86 (elsewhere a sequentially consistent fence): the streaming stores of
    :func:`_stream4` are weakly ordered, and a locked instruction (LLVM's x86 form of a
    ``seq_cst`` fence) is not documented to order them; the fence makes them visible to other
    threads before the kernel returns."""

    def codegen(context, builder, sig, args):
        if _X86:
            fn = cgutils.get_or_insert_function(builder.module, _VOID_FN, "llvm.x86.sse.sfence")
            builder.call(fn, [])
        else:
            builder.fence("seq_cst")
        return context.get_dummy_value()

    return types.void(), codegen


class _WideVectorAttributes(ir.values.FunctionAttributes):
    """A function's attributes plus LLVM's ``"prefer-vector-width"="512"`` (llvmlite writes only
    the attributes it knows, so the string attribute is appended when the IR is printed)."""

    def __bool__(self) -> bool:
        return True

    def _to_list(self, ret_type):
        return [*super()._to_list(ret_type), '"prefer-vector-width"="512"']


@intrinsic
def _prefer_wide_vectors(typingctx):
    """Let LLVM vectorise the calling function's loops with 512-bit vectors where the CPU has
    them (AVX-512: 8 lanes per instruction). LLVM's tuning for these CPUs prefers 256-bit
    vectors process-wide (``prefer-256-bit``); the function attribute overrides that for the
    block kernels alone. Where the CPU has no 512-bit registers it changes nothing. Each lane
    still does the same IEEE operations in the same order (no reduction crosses lanes), so the
    bits are the same at any vector width (``tests/physics/test_batched.py``)."""

    def codegen(context, builder, sig, args):
        attrs = builder.function.attributes
        if type(attrs) is not _WideVectorAttributes:
            attrs.__class__ = _WideVectorAttributes
        return context.get_dummy_value()

    return types.void(), codegen


_X86 = platform.machine().lower() in ("x86_64", "amd64", "i686", "x86")
_VOID_FN = ir.FunctionType(ir.VoidType(), [])


@njit(**JIT_INLINE)
def _stream_rows(out, blk, row, a, r0, n):
    """Rows ``r0 .. r0 + n`` of the arena (all lanes: one contiguous run) into row ``row`` of
    block ``blk`` of the record ``out`` (n_blocks, rows, n W), by streaming stores."""
    d0 = (blk * out.shape[1] + row) * out.shape[2]
    for j in range(0, n * W, 4):
        _stream4(out, d0 + j, a, r0 * W + j)


@njit(**JIT_BATCH)
def _record(a, blk, row, record_state, out_x, out_wheel, out_aero):
    """Row ``row`` of the outputs of block ``blk``: the arena's state, wheel and load rows as
    they are (struct-of-arrays, lane fastest), so the record is three contiguous copies, by
    streaming stores (a stopped lane's rows past its end are never read)."""
    _prefer_wide_vectors()
    if record_state:
        _stream_rows(out_x, blk, row, a, R_XS, dofs.N_STATE)
    _stream_rows(out_wheel, blk, row, a, R_WHEEL, 8 * N_WHEEL_ROWS)
    _stream_rows(out_aero, blk, row, a, R_AER, N_AERO)


@njit(**JIT_INLINE)
def _set_times(a, step, dt, h):
    for v in range(W):
        a[ix(L_T, v)] = a[ix(L_T0, v)] + step * dt
        if h != 0.0:
            a[ix(L_T, v)] = a[ix(L_T, v)] + h


@njit(**JIT_INLINE)
def _times_repeat(a):
    """True if every lane's time equals, bit for bit, the time of the last stage evaluated
    (t + dt of the previous step against t_start + (step + 1) dt: usually, not always, equal);
    the inputs depend on time only, so they are reused, with the same bits."""
    same = True
    for v in range(W):
        same &= a[ix(L_T, v)] == a[ix(L_TPREV, v)]
    return same


@njit(**JIT_BATCH)
def rk4_batch(
    arena,
    blk0,
    blk1,
    n_steps,
    dt,
    irr,
    wind_along,
    wind_vert,
    aero_tab,
    record_every,
    record_state,
    out_x,
    out_wheel,
    out_aero,
    steps,
    rows,
    spec,
):
    """Advance every lane of blocks ``blk0 .. blk1 - 1`` of ``arena`` (n_blocks, N_ROWS * W) by
    up to ``n_steps`` RK4 steps of ``dt`` [s].

    Lane ``v`` of block ``k`` does what :func:`railwind.physics.integrator.rk4_integrate` does
    for one vehicle, with its state, parameters, inputs and events in the arena rows (filled by
    :class:`BatchSimulator`). Row ``r`` of ``out_x`` (n_blocks, R, 62 W), ``out_wheel``
    (n_blocks, R, 40 W) and ``out_aero`` (n_blocks, R, 5 W) receives step ``r * record_every``
    in the arena's layout (:func:`_record`). Writes each lane's status (arena
    row L_STATUS), ``steps`` done and ``rows`` written.
    """
    _prefer_wide_vectors()
    literally(spec)
    h2 = 0.5 * dt
    for blk in range(blk0, blk1):
        a = arena[blk]
        lo = blk * W
        _copy_rows(a, R_X, R_XS, dofs.N_STATE)  # from here on stage 4 keeps R_X = R_XS
        for v in range(W):
            a[ix(L_STEPS, v)], a[ix(L_NREC, v)] = 0.0, 0.0
        for step in range(n_steps + 1):
            _set_times(a, step, dt, 0.0)
            if step == 0 or not _times_repeat(a):  # else the last stage's inputs are these
                batch_inputs(a, lo, irr, wind_along, wind_vert, aero_tab, spec)
            batch_stage(a, spec, 1, dt)
            batch_check(a, dt)
            if step % record_every == 0:
                _record(a, blk, step // record_every, record_state, out_x, out_wheel, out_aero)
            n_active = 0
            for v in range(W):
                if a[ix(L_ACTIVE, v)] != 0.0:  # counts in the arena: no stores elsewhere per step
                    if step % record_every == 0:
                        a[ix(L_NREC, v)] = float(step // record_every + 1)
                    a[ix(L_STEPS, v)] = float(step)
                    if a[ix(L_STATUS, v)] != STATUS_OK:
                        a[ix(R_EV + EV_STATUS_T, v)] = a[ix(L_T, v)]
                        a[ix(L_ACTIVE, v)] = 0.0
                    else:
                        n_active += 1
            if n_active == 0 or step == n_steps:
                break
            _set_times(a, step, dt, h2)
            batch_inputs(a, lo, irr, wind_along, wind_vert, aero_tab, spec)  # both mid stages
            batch_stage(a, spec, 2, dt)
            batch_stage(a, spec, 3, dt)
            _set_times(a, step, dt, dt)
            _copy_rows(a, L_TPREV, L_T, 1)
            batch_inputs(a, lo, irr, wind_along, wind_vert, aero_tab, spec)
            batch_stage(a, spec, 4, dt)
        for v in range(W):
            steps[lo + v], rows[lo + v] = int(a[ix(L_STEPS, v)]), int(a[ix(L_NREC, v)])
    _store_fence()


@njit(**dict(JIT, nogil=True))
def _fill_call_constants(arena, speed, kappa, cant, theta_w):
    """Per-call constants of every lane, with the scalar kernel's own function."""
    p_lane = np.empty(N_PARAMS)
    for lane in range(speed.shape[0]):
        a = arena[lane // W]
        v = lane % W
        for k in range(N_PARAMS):
            p_lane[k] = a[ix(R_P + k, v)]
        cc = call_constants(p_lane, speed[lane], kappa[lane], cant[lane], theta_w[lane])
        for j in range(N_CC):
            a[ix(R_CC + j, v)] = cc[j]


# ---------------------------------------------------------------------------------------------
# The Python face
# ---------------------------------------------------------------------------------------------
#: Nodes a lane's rail window holds at least (64 KB): a window is refilled when a call leaves it.
RAIL_WINDOW_NODES = 1024


def aligned_empty(shape: tuple[int, ...], align: int = 64) -> np.ndarray:
    """An uninitialised float64 C array whose data start on an ``align``-byte boundary (a cache
    line). numpy aligns to 16 bytes only: an arena at 48 bytes past a line splits every other
    32-byte vector load of its rows (a 16-lane row is 128 bytes) across two lines, and which
    offset a process got depended on its allocation history (the same kernel measured 1.19 and
    0.95 µs per vehicle-step in two processes of one interleaved run)."""
    size = int(np.prod(shape))
    buf = np.empty(size + align // 8)
    start = (-buf.ctypes.data % align) // 8
    return buf[start : start + size].reshape(shape)


_POOLS: dict[tuple[int, int], ThreadPoolExecutor] = {}


def thread_pool(threads: int) -> ThreadPoolExecutor:
    """The kernel's thread pool of ``threads`` workers in this process (a forked child gets its
    own: threads do not survive fork); a vector env runs its per-block index streams on it."""
    key = (os.getpid(), threads)
    if key not in _POOLS:
        _POOLS[key] = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="railwind-batch")
    return _POOLS[key]


def _same(a: tuple, b: tuple) -> bool:
    return len(a) == len(b) and all(
        x is y or (isinstance(x, float) and x == y) for x, y in zip(a, b, strict=True)
    )


def _same_keys(keys: list[tuple], old: list[tuple]) -> bool:
    """Every lane's inputs are the same objects (or equal numbers) as at the last packing."""
    return len(keys) == len(old) and all(_same(k, k0) for k, k0 in zip(keys, old, strict=True))


class BatchSimulator:
    """Step many :class:`~railwind.physics.simulator.Simulator` objects together.

    ``advance`` does for every vehicle what ``Simulator.advance`` does, with the same bits, in
    kernel calls that vectorise across vehicles, the blocks of :data:`W` vehicles spread over
    threads. The simulators stay the owners of their state, time, arc length, events, inputs
    and parameters: they are read before and written back after each call, so a lane can be
    reset or changed through its ``Simulator`` between calls (new irregularities or wind are
    repacked on the next call; a profile shared by several simulators is stored once).

    Parameters
    ----------
    sims : sequence of Simulator
        The vehicles; they must share ``dt_s`` and the aerodynamic table.
    threads : int, optional
        Worker threads (default: the number of CPUs, at most the number of blocks). The kernel
        releases the GIL; no numba parallel layer is involved, so ``fork`` stays safe.
    specialise : bool, optional
        Run each block whose vehicles share their model switches on a kernel compiled for
        those switches (default; :func:`switch_code`), the others on the generic kernel.
        Both give the same bits; False runs every block on the generic kernel.
    """

    def __init__(
        self, sims: Sequence[Simulator], *, threads: int | None = None, specialise: bool = True
    ) -> None:
        sims = list(sims)
        if not sims:
            raise ParameterError("sims must hold at least one Simulator")
        self.dt_s = sims[0].dt_s
        self._aero_tab = sims[0]._aero_tab
        self._check(sims)
        self.sims = sims
        self.n_blocks = -(-len(sims) // W)
        n_cpu = os.cpu_count() or 1
        if threads is not None and (not isinstance(threads, int) or threads < 1):
            raise ParameterError(f"threads={threads!r} is not allowed; use an integer >= 1")
        self.threads = max(1, min(threads if threads is not None else n_cpu, self.n_blocks))
        self._arena = aligned_empty((self.n_blocks, N_ROWS * W))
        self._arena[:] = 0.0
        self._wind_keys: list[tuple] = []
        self._irr: np.ndarray | None = None  # rail windows, (n_lanes, M, 8)
        # per lane: the profile in its rail window (its values array), first node, node count
        self._win: list[tuple[object, int, int]] = []
        self.specialise = bool(specialise)
        self.record_wheel: np.ndarray | None = None
        self._records: tuple[np.ndarray, ...] = ()

    def _record_buffers(self, shapes: tuple[tuple[int, ...], ...]) -> tuple[np.ndarray, ...]:
        """The record arrays of this call: the last call's, when they have these shapes and no
        chunk or other view of them is alive (CPython's reference counts: a view holds a
        reference to the memory's owner, ``aligned_empty``'s buffer), else new ones. Reused,
        the record is written into memory that is mapped and warm; a new 20 MB record costs
        page faults on first touch in every call (a vector env's step, a benchmark's chunk),
        and where it lands depends on the process's allocation history."""
        self.record_wheel = None
        old = self._records
        if len(old) == len(shapes) and all(
            x.shape == s and sys.getrefcount(x.base) == 2 for x, s in zip(old, shapes, strict=True)
        ):
            return old
        self._records = tuple(aligned_empty(s) for s in shapes)
        return self._records

    def _check(self, sims: list[Simulator]) -> None:
        for i, s in enumerate(sims):
            if s.dt_s != self.dt_s:
                raise ParameterError(f"sims[{i}].dt_s={s.dt_s!r} differs from sims[0].dt_s={self.dt_s!r}")
            if not np.array_equal(s._aero_tab, self._aero_tab):
                raise ParameterError(f"sims[{i}] has a different aerodynamic table from sims[0]")

    def replace_sims(self, sims: Sequence[Simulator]) -> None:
        """Step these simulators from now on (a vector env's reset makes a new ``Simulator``):
        as many blocks as before, the same ``dt_s`` and aerodynamic table. A lane keeps its
        rail window while its profile is the same object, so only new profiles are copied."""
        sims = list(sims)
        if not sims or -(-len(sims) // W) != self.n_blocks:
            raise ParameterError(
                f"sims has {len(sims)} simulators; this batch takes {(self.n_blocks - 1) * W + 1} to "
                f"{self.n_blocks * W} (a new BatchSimulator takes any number)"
            )
        self._check(sims)
        self.sims = sims

    def __len__(self) -> int:
        return len(self.sims)

    def _lane_sim(self, lane: int) -> Simulator:
        return self.sims[lane if lane < len(self.sims) else 0]  # padding lanes copy lane 0

    def _pack_inputs(self) -> None:
        """The wind records of every lane, repacked only when a simulator's own changed (an env
        sets a new wind record every step)."""
        n_lanes = self.n_blocks * W
        wind_keys = [
            (w, w.along_ms, w.vertical_ms, w.t0_s, w.dt_s, w.angle_deg) for w in (s.wind for s in self.sims)
        ]
        if not _same_keys(wind_keys, self._wind_keys):
            self._wind_keys = wind_keys
            mw = max(2, max(s.wind.along_ms.shape[0] for s in self.sims))
            self._wind_along, self._wind_vert = np.zeros((n_lanes, mw)), np.zeros((n_lanes, mw))
            for j in range(n_lanes):
                w = self._lane_sim(j).wind
                self._wind_along[j, : w.along_ms.shape[0]] = w.along_ms
                self._wind_vert[j, : w.vertical_ms.shape[0]] = w.vertical_ms

    def _pack_rails(self, n_steps: int, speed: np.ndarray) -> None:
        """Each lane's window of its rail profile (row j of ``_irr``: node-major, four values
        then four slopes per node), holding every node its wheelsets reach in this call: from
        the car's arc length now less the half bogie and wheelbase to where it is after
        ``n_steps`` steps at its speed plus them, two nodes' margin either side. A window is
        refilled only when the call leaves it (or the lane's profile changed), with at least
        :data:`RAIL_WINDOW_NODES` nodes ahead. The lookups read the same values (the same
        bits) from a few MB instead of a whole profile per lane (3.9 MB each: 236 MB for 64
        lanes, the rows of one evaluation on as many 2 MB pages as lanes)."""
        n_lanes = self.n_blocks * W
        need = []
        for j in range(n_lanes):
            sim = self._lane_sim(j)
            s0, ds, val, slope = sim._irr
            nn = val.shape[1]
            reach = float(sim._p[prm.P_LC] + sim._p[prm.P_LW])
            lo = (sim.s_m - reach - s0) / ds
            hi = (sim.s_m + float(speed[j]) * n_steps * self.dt_s + reach - s0) / ds
            j0 = min(max(math.floor(lo) - 2, 0), nn - 1)
            need.append((val, slope, j0, max(min(math.floor(hi) + 4, nn), j0 + 1)))
        width = max(n1 - n0 for _, _, n0, n1 in need)
        if self._irr is None or self._irr.shape[1] < width:
            self._irr = np.zeros((n_lanes, max(width, RAIL_WINDOW_NODES), 8))
            self._win = [(None, 0, 0)] * n_lanes
        cap = self._irr.shape[1]
        for j, (val, slope, n0, n1) in enumerate(need):
            src, w0, wn = self._win[j]
            if src is val and w0 <= n0 and n1 <= w0 + wn:
                continue
            m = min(val.shape[1] - n0, cap)
            self._irr[j, :m, :4], self._irr[j, :m, 4:] = val[:, n0 : n0 + m].T, slope[:, n0 : n0 + m].T
            self._win[j] = (val, n0, m)

    def _pack_lanes(self) -> np.ndarray:
        """State, parameters, events and per-lane inputs into the arena; returns theta_w."""
        n_lanes = self.n_blocks * W
        theta = np.empty(n_lanes)
        for j in range(n_lanes):
            sim = self._lane_sim(j)
            a = self._arena[j // W].reshape(N_ROWS, W)
            v = j % W
            a[R_XS : R_XS + dofs.N_STATE, v] = sim.x
            a[R_P : R_P + N_PARAMS, v] = sim._p
            a[R_MINV : R_MINV + dofs.N_DOF, v] = sim._minv
            a[R_EV : R_EV + N_EVENTS, v] = sim.events
            s0, ds, val, _ = sim._irr
            w = sim.wind
            a[L_T0 : L_STATUS + 1, v] = (
                sim.t_s,
                sim.s_m,
                s0,
                ds,
                val.shape[1],
                self._win[j][1],
                w.t0_s,
                w.dt_s,
                w.along_ms.shape[0],
                float(j < len(self.sims)),
                1.0,
                STATUS_OK,
            )
            theta[j] = math.radians(w.angle_deg)
        return theta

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
        :class:`~railwind.physics.simulator.Chunk` per vehicle, as ``Simulator.advance`` does.

        The chunks' records are strided views of the kernel's block-major record (the same
        values), which stays available as :attr:`record_wheel` (n_blocks, rows, 5, 8, W) until
        the next call: vehicle j's samples are ``record_wheel[j // W, :, :, :, j % W]``. A
        consumer that reads every vehicle's record sample by sample reads it there in memory
        order (``railwind.criteria.streaming.update_streams``)."""
        n, n_lanes = len(self.sims), self.n_blocks * W
        per_lane = []
        for a in (speed_ms, kappa_1m, cant_rad):
            arr = np.broadcast_to(np.asarray(a, dtype=np.float64), (n,))
            per_lane.append(np.concatenate([arr, np.full(n_lanes - n, arr[0])]))
        speed, kappa, cant = per_lane
        bad = ~(speed >= V_MIN_MS) | ~np.isfinite(speed)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ParameterError(
                f"speed_ms[{i}]={float(speed[i])!r} is below the minimum speed {V_MIN_MS} m/s at which "
                "the creep dynamics are integrated; allowed range [1, inf) m/s"
            )
        n_steps, record_every = int(n_steps), int(record_every)
        self._pack_inputs()
        self._pack_rails(n_steps, speed)
        theta = self._pack_lanes()
        _fill_call_constants(self._arena, speed, kappa, cant, theta)
        rows = n_steps // record_every + 1
        # block-major in the arena's layout (lane fastest): a record row is a contiguous copy;
        # a lane's chunk is a strided view of it (_unpack)
        nb = self.n_blocks
        out_x, out_wheel, out_aero = self._record_buffers(
            (
                (nb, rows if record_state else 1, dofs.N_STATE * W),
                (nb, rows, N_WHEEL_ROWS * 8 * W),
                (nb, rows, N_AERO * W),
            )
        )
        steps, nrec = np.zeros(n_lanes, dtype=np.int64), np.zeros(n_lanes, dtype=np.int64)
        args = (
            n_steps,
            self.dt_s,
            self._irr,
            self._wind_along,
            self._wind_vert,
            self._aero_tab,
            record_every,
            record_state,
            out_x,
            out_wheel,
            out_aero,
            steps,
            nrec,
        )
        kernels = [(_kernel(self._arena, args, code), code) for code in self.switch_codes()]
        cuts = np.linspace(0, self.n_blocks, self.threads + 1).round().astype(int)
        if self.threads == 1:
            _run_blocks(self._arena, 0, self.n_blocks, kernels, args)
        else:
            jobs = [
                thread_pool(self.threads).submit(_run_blocks, self._arena, int(b0), int(b1), kernels, args)
                for b0, b1 in zip(cuts[:-1], cuts[1:], strict=True)
                if b1 > b0
            ]
            for job in jobs:
                job.result()
        self.record_wheel = out_wheel.reshape(self.n_blocks, rows, N_WHEEL_ROWS, 8, W)
        return self._unpack(
            n_steps, speed, record_every, record_state, out_x, out_wheel, out_aero, steps, nrec
        )

    def switch_codes(self) -> list[int]:
        """The switch code of each block's kernel (:func:`switch_code`; 0, the generic kernel,
        for all blocks without ``specialise``), from the packed parameters."""
        if not self.specialise:
            return [GENERIC] * self.n_blocks
        rows = [R_P + r for r in SPEC_ROWS]
        return [switch_code(a.reshape(N_ROWS, W)[rows]) for a in self._arena]

    def _unpack(
        self, n_steps, speed, record_every, record_state, out_x, out_wheel, out_aero, steps, nrec
    ) -> list[Chunk]:
        """Write state, time, arc length and events back to the simulators; build the chunks."""
        chunks = []
        nb, n_rec = self.n_blocks, out_wheel.shape[1]
        x_lanes = out_x.reshape(nb, out_x.shape[1], dofs.N_STATE, W)
        wheel_lanes = out_wheel.reshape(nb, n_rec, N_WHEEL_ROWS, 8, W)
        aero_lanes = out_aero.reshape(nb, n_rec, N_AERO, W)
        # one copy of the arena with each lane's rows contiguous (lane-strided reads cost
        # more than the copy), and each record length's time offsets once: the simulators
        # share dt_s, so (arange * record_every) * dt_s is the expression of every lane
        by_lane = self._arena.reshape(nb, N_ROWS, W).transpose(0, 2, 1).reshape(nb * W, N_ROWS)
        offsets: dict[int, np.ndarray] = {}
        for j, sim in enumerate(self.sims):
            a = by_lane[j]
            st, r, k = int(a[L_STATUS]), int(nrec[j]), int(steps[j])
            t0 = sim.t_s
            sim.x[:] = a[R_XS : R_XS + dofs.N_STATE]
            sim.events[:] = a[R_EV : R_EV + N_EVENTS]
            sim.t_s += k * sim.dt_s
            sim.s_m += k * sim.dt_s * float(speed[j])
            if r not in offsets:
                offsets[r] = np.arange(r) * record_every * self.dt_s
            t = t0 + offsets[r]
            blk, v = j // W, j % W
            x_rec = x_lanes[blk, :r, :, v] if record_state else sim.x[None, :].copy()
            status_t = float(sim.events[EV_STATUS_T]) if st != STATUS_OK else math.nan
            wheel, aero = wheel_lanes[blk, :r, :, :, v], aero_lanes[blk, :r, :, v]
            chunks.append(Chunk(t, x_rec, wheel, aero, st, status_t))
        return chunks


def _kernel(arena: np.ndarray, args: tuple, code: int):
    """The compiled rk4_batch for switch code ``code`` and these argument types (loaded from
    numba's cache or compiled once per process), called directly: a call through the
    dispatcher would first try, and fail, to type the kernel with a non-literal code, some
    milliseconds per call."""
    key = (code, *(_type_key(x) for x in (arena, *args)))
    fn = _KERNELS.get(key)
    if fn is None:
        arg_types = (numba.typeof(x) for x in args)
        sig = (numba.typeof(arena), numba.int64, numba.int64, *arg_types, numba.types.literal(code))
        fn = _KERNELS[key] = rk4_batch.compile(sig)
    return fn


def _type_key(x: object) -> tuple:
    """What decides numba's type of a kernel argument (an array's dtype, dimensions, layout,
    writeability and alignment; else the Python type): ``numba.typeof`` of the 14 arguments
    cost about 0.6 ms per call, a third of a 64-vehicle call's Python overhead."""
    if isinstance(x, np.ndarray):
        f = x.flags
        return (x.dtype.str, x.ndim, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned)
    return (type(x),)


_KERNELS: dict[tuple, object] = {}


def _run_blocks(arena: np.ndarray, b0: int, b1: int, kernels: list, args: tuple) -> None:
    """rk4_batch over blocks ``b0 .. b1 - 1``, one call per run of blocks with the same kernel."""
    start = b0
    for b in range(b0 + 1, b1 + 1):
        if b == b1 or kernels[b] != kernels[start]:
            fn, code = kernels[start]
            fn(arena, start, b, *args, code)
            start = b


def packed_instruction_counts(stage, spec: int = GENERIC) -> dict[str, int]:
    """Vector instruction counts of a fresh (uncached) compile of a block stage such as
    :func:`batch_contact`: packed double arithmetic on ``ymm``/``zmm`` registers (across
    lanes) against scalar double arithmetic. For the tests and the benchmark."""
    import re

    fresh = njit(**dict(JIT_BATCH, cache=False))(stage.py_func)
    import inspect

    takes_spec = "spec" in inspect.signature(stage.py_func).parameters
    fresh(np.ones(N_ROWS * W), *((spec,) if takes_spec else ()))
    asm = next(iter(fresh.inspect_asm().values()))
    arith = r"(?:add|sub|mul|div|sqrt|min|max|fmadd\w*)"
    return {
        "packed": len(re.findall(rf"\bv{arith}pd\s[^\n]*%[yz]mm", asm)),
        "zmm": len(re.findall(rf"\bv{arith}pd\s[^\n]*%zmm", asm)),
        "scalar": len(re.findall(rf"\bv{arith}sd\s", asm)),
    }
