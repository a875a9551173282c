"""Fixed-step classical RK4 in njit, with outcome detection and a status code.

The kernel loops inside numba (a Python-level loop would pay ~1-2 µs of dispatch per call) and
records every ``record_every``-th state together with the wheel forces of that state. The wheel
forces come free with the first RK4 stage, which is evaluated at the recorded state itself.

Status codes (:data:`STATUS_NAMES`): the kernel stops at the first non-``OK`` step; the Python face
(:mod:`railwind.physics.simulator`) turns them into outcomes and exceptions.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from railwind.physics.dofs import BPHI, C0, DOF_UNITS, N_DOF, N_STATE
from railwind.physics.equations import (
    JIT,
    JIT_NO_RC,
    N_AERO,
    N_WHEEL_ROWS,
    N_WORK,
    W_LIFT,
    W_N,
    call_constants,
    rhs_core,
)
from railwind.physics.params import P_HF

# DOF indices that are angles (roll, pitch, yaw) — their accelerations are in rad/s^2
IS_ANGLE = np.array([u == "rad" for u in DOF_UNITS])

STATUS_OK, STATUS_DIVERGED, STATUS_DERAILED, STATUS_OVERTURNED = 0, 1, 2, 3
STATUS_NAMES = {0: "completed", 1: "diverged", 2: "derailed", 3: "overturned"}

# Overturning thresholds (spec §14.13): all wheels of one side of a bogie unloaded for >= 0.10 s,
# or car-body roll beyond 0.10 rad (the small-angle model is meaningless beyond).
OVERTURN_LIFT_S = 0.10
OVERTURN_ROLL_RAD = 0.10
# Divergence guard: displacements beyond 1 m or angles beyond 1 rad, accelerations beyond ~200 g
# (2e3 m/s^2, 2e4 rad/s^2) cannot come from this model; an RK4 instability of the contact mode
# reaches them long before it could pass for a physical wheel lift or derailment.
DIVERGED_DISP = 1.0
DIVERGED_ACC = 2.0e3

# Layout of the ``events`` array carried across calls (an env calls the kernel once per step).
EV_LIFT_TIMER = 0  # 4 entries: bogie 1 L, bogie 1 R, bogie 2 L, bogie 2 R consecutive lift [s]
EV_FIRST_LIFT_T = 4  # time of the first wheel lift [s], NaN if none
EV_LIFT_STEPS = 5  # number of steps with any wheel lifted
EV_STATUS_T = 6  # time at which the status became non-OK
EV_STATUS_WHEEL = 7  # wheel (derailed) or bogie side (overturned) concerned, -1 otherwise
EV_CHECKED_T = 8  # time of the last state whose outcome was checked (each state counts once)
N_EVENTS = 9


@njit(**JIT)
def rk4_integrate(
    x,
    t_start,
    n_steps,
    dt,
    V,
    kappa,
    cant,
    s_car0,
    irr,
    wind,
    theta_w,
    aero_tab,
    p,
    minv,
    record_every,
    record_state,
    out_x,
    out_wheel,
    out_aero,
    events,
):
    """Advance ``x`` (in place) by ``n_steps`` RK4 steps of ``dt`` [s] from ``t_start`` [s].

    The car CG is at arc length ``s_car0`` [m] at ``t_start``; ``irr`` = (irr_s0, irr_ds,
    irr_val, irr_slope) and ``wind`` = (wind_t0, wind_dt, wind_along, wind_vert) are the rail and
    wind inputs of :func:`railwind.physics.equations.rhs`. Row ``r`` of ``out_x`` (62),
    ``out_wheel`` (5, 8) and ``out_aero`` (5) receives step ``r * record_every``; the arrays must
    hold ``n_steps // record_every + 1`` rows (the final state is recorded when it falls on the
    grid); with ``record_state`` False ``out_x`` is not written. Returns
    ``(status, steps_done, rows_written)``.
    """
    k = np.empty((5, N_STATE))  # the RK4 stages and the stage input
    wheel = np.empty((2, N_WHEEL_ROWS, 8))  # recorded state's, scratch of stages 2-4
    aero = np.empty((2, N_AERO))
    return _rk4_steps(
        x,
        t_start,
        n_steps,
        dt,
        V,
        kappa,
        cant,
        s_car0,
        irr,
        wind,
        theta_w,
        aero_tab,
        p,
        minv,
        record_every,
        record_state,
        out_x,
        out_wheel,
        out_aero,
        events,
        k,
        x[:N_WORK].copy(),
        wheel,
        aero,
    )


@njit(**JIT_NO_RC)
def _rk4_steps(
    x,
    t_start,
    n_steps,
    dt,
    V,
    kappa,
    cant,
    s_car0,
    irr,
    wind,
    theta_w,
    aero_tab,
    p,
    minv,
    record_every,
    record_state,
    out_x,
    out_wheel,
    out_aero,
    events,
    k,
    work,
    wheels,
    aeros,
):
    """The step loop of :func:`rk4_integrate` on the caller's scratch arrays (it allocates
    nothing, so it runs without reference counting): ``k`` (5, 62) the stages k1..k4 and the
    stage input, ``work`` (N_WORK,), ``wheels`` (2, 5, 8) and ``aeros`` (2, 5) the recorded
    state's wheel quantities and loads, then the stages' scratch."""
    n = N_STATE
    k1, k2, k3, k4, xt = k[0], k[1], k[2], k[3], k[4]
    wheel, scratch_wheel = wheels[0], wheels[1]
    aero, scratch_aero = aeros[0], aeros[1]
    h2 = 0.5 * dt
    rows = 0
    status = STATUS_OK
    step = 0
    hf = p[P_HF]
    cc = call_constants(p, V, kappa, cant, theta_w)
    for step in range(n_steps + 1):
        t = t_start + step * dt
        rhs_core(t, x, k1, p, minv, cc, s_car0, t_start, irr, wind, aero_tab, wheel, work, aero)
        status = check_outcome(t, x, k1, wheel, events, dt, hf)
        if step % record_every == 0:
            record_row(rows, x, wheel, aero, record_state, out_x, out_wheel, out_aero)
            rows += 1
        if status != STATUS_OK:
            events[EV_STATUS_T] = t
            return status, step, rows
        if step == n_steps:
            break
        # --- one classical RK4 step: stages 2-4 evaluate at x + c k_prev, c = h/2, h/2, h ---
        for stage in range(3):
            c = dt if stage == 2 else h2
            k_prev = k1 if stage == 0 else (k2 if stage == 1 else k3)
            k_out = k2 if stage == 0 else (k3 if stage == 1 else k4)
            for i in range(n):
                xt[i] = x[i] + c * k_prev[i]
            rhs_core(
                t + c,
                xt,
                k_out,
                p,
                minv,
                cc,
                s_car0,
                t_start,
                irr,
                wind,
                aero_tab,
                scratch_wheel,
                work,
                scratch_aero,
            )
        for i in range(n):
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return status, step, rows


@njit(**JIT_NO_RC)
def check_outcome(t, x, k1, wheel, events, dt, hf):
    """Outcome of the state ``x`` at time ``t`` [s] whose derivative is ``k1`` and whose wheel
    quantities are ``wheel`` (5, 8); updates the lift timers and counters in ``events``.

    Derailed: a lifted wheel (N = 0) higher than the flange height ``hf`` [m]; overturned: both
    wheels of one side of a bogie lifted for >= OVERTURN_LIFT_S, or car roll beyond
    OVERTURN_ROLL_RAD; diverged (overrides the others): a non-finite value or one beyond the
    divergence guards. Returns the status code.
    """
    status = STATUS_OK
    # The first state of a call is the last one of the previous call: already counted.
    fresh = t > events[EV_CHECKED_T]
    events[EV_CHECKED_T] = t
    any_lift = False
    for k in range(8):
        if wheel[W_N, k] == 0.0:
            any_lift = True
            if wheel[W_LIFT, k] > hf:
                status = STATUS_DERAILED
                events[EV_STATUS_WHEEL] = k
    if any_lift and fresh:
        events[EV_LIFT_STEPS] += 1.0
        if math.isnan(events[EV_FIRST_LIFT_T]):
            events[EV_FIRST_LIFT_T] = t
    for b in range(2):
        for side in range(2):
            k_front = 4 * b + side
            k_rear = 4 * b + 2 + side
            slot = EV_LIFT_TIMER + 2 * b + side
            if wheel[W_N, k_front] == 0.0 and wheel[W_N, k_rear] == 0.0:
                if fresh:
                    events[slot] += dt
                if events[slot] >= OVERTURN_LIFT_S - 0.5 * dt and status == STATUS_OK:
                    status = STATUS_OVERTURNED
                    events[EV_STATUS_WHEEL] = 2 * b + side
            else:
                events[slot] = 0.0
    if abs(x[C0 + BPHI]) >= OVERTURN_ROLL_RAD and status == STATUS_OK:
        status = STATUS_OVERTURNED
        events[EV_STATUS_WHEEL] = -1
    if not state_is_sane(x, k1):
        status = STATUS_DIVERGED  # overrides an outcome seen in the same step
    return status


@njit(**JIT_NO_RC)
def state_is_sane(x, k1):
    """False if ``x`` or its derivative ``k1`` is non-finite or beyond the divergence guards."""
    for i in range(N_STATE):
        v = x[i]
        if not math.isfinite(v) or not math.isfinite(k1[i]):
            return False
        if i < N_DOF and abs(v) > DIVERGED_DISP:
            return False
        if i >= N_DOF:
            is_angle = IS_ANGLE[i - N_DOF]
            if abs(k1[i]) > (10.0 * DIVERGED_ACC if is_angle else DIVERGED_ACC):
                return False
    return True


@njit(**JIT_NO_RC)
def record_row(row, x, wheel, aero, record_state, out_x, out_wheel, out_aero):
    """Copy the state (if ``record_state``), wheel quantities and loads into row ``row``."""
    if record_state:
        for i in range(N_STATE):
            out_x[row, i] = x[i]
    for r in range(N_WHEEL_ROWS):
        for k in range(8):
            out_wheel[row, r, k] = wheel[r, k]
    for r in range(N_AERO):
        out_aero[row, r] = aero[r]
