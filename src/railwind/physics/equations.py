"""The right-hand side of the 31-DOF model (spec §3-§5, §7.2, corrected by §14), pure njit.

``rhs`` writes ``dx = f(t, x)`` and the per-wheel contact quantities of the state it was given
into ``wheel`` (rows ``W_P, W_Q, W_FLANGE, W_N, W_LIFT``). It allocates nothing: every buffer comes
from the caller, because it runs four times per RK4 step and the step budget is a few µs.

Conventions (spec §1): track frame x forward, y towards the outer (high, left) rail, z up; wheel
side 0 = L (s = +1), 1 = R (s = -1). Suspension units follow the generic form of spec §3.1: point
displacements with curve terms, relative displacement Delta = d_B - d_A, force on the lower body
A ``f - S0 z``, moments with the rotated arm ``p + theta x p`` and the P-Delta end moments.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from railwind.physics.dofs import (
    BPHI,
    BPSI,
    BTHETA,
    BY,
    BZ,
    C0,
    N_DOF,
    T0,
    W0,
    WHEELSET_AXLE_SIGN,
    WHEELSET_BOGIE,
    WHEELSET_BOGIE_SIGN,
    WPHI,
    WPSI,
    WY,
    WZ,
)
from railwind.physics.irregularities import hermite_rails
from railwind.physics.params import (
    CONTACT_CODE,
    CREEP_CODE,
    P_A,
    P_AREF_D,
    P_AREF_L,
    P_AREF_M,
    P_BS_GAP,
    P_BS_K,
    P_CH,
    P_CPX,
    P_CPY,
    P_CPZ,
    P_CRZ,
    P_CSX,
    P_CSY,
    P_CSZ,
    P_DELTA0,
    P_DF,
    P_DP,
    P_DS,
    P_F11,
    P_F12,
    P_F22,
    P_F33,
    P_G,
    P_HCS,
    P_HTP,
    P_HTS,
    P_IWY,
    P_KF,
    P_KPX,
    P_KPY,
    P_KPZ,
    P_KRZ,
    P_KSX,
    P_KSY,
    P_KSZ,
    P_LAM,
    P_LC,
    P_LW,
    P_MC,
    P_MT,
    P_MU,
    P_MW,
    P_PS,
    P_R0,
    P_RHO,
    P_S0P,
    P_S0S,
    S_BUMP,
    S_CONTACT,
    S_CREEP,
    S_CREEPV,
    S_FLANGE,
    S_GYRO,
    S_PDELTA,
    S_WINDMODE,
    S_WINDTO,
    WIND_MODE_CODE,
)

# Rows of the per-wheel output array ``wheel`` (shape (N_WHEEL_ROWS, 8)).
W_P, W_Q, W_FLANGE, W_N, W_LIFT = 0, 1, 2, 3, 4
N_WHEEL_ROWS = 5
# The scratch array ``work`` holds the generalised forces.
WORK_GF = 0
N_WORK = N_DOF
# Layout of ``aero_out`` (loads of the last evaluation, for the record).
A_FD, A_FL, A_MOV, A_WIND, A_YAW = 0, 1, 2, 3, 4
N_AERO = 5

# numpy error model so a division by zero gives inf (caught as divergence). No fast-math at all:
# with "reassoc"/"contract" the rounding depended on how numba happened to inline rhs into the
# kernel (a process that had called rhs on its own first got different bits), which broke
# bit-identical results across processes; strict IEEE costs < 2 % here (4.35 -> 4.40 us/step).
FASTMATH = False
JIT = dict(cache=True, fastmath=FASTMATH, error_model="numpy")
# Kernels that allocate nothing compile without numba's runtime (NRT): no reference counting.
# With it, every array argument that reached an inlined helper cost an atomic incref/decref
# pair through a call per evaluation (some 20 per right-hand side, about a fifth of its time).
JIT_NO_RC = dict(JIT, _nrt=False)

# Integer mode codes of the packed switches (the packed array is float64: decode once per call).
CREEP_LINEAR, CREEP_NONLINEAR, CREEP_PAPER = (CREEP_CODE[k] for k in ("linear", "nonlinear", "paper"))
CONTACT_LINEAR, CONTACT_HERTZ = CONTACT_CODE["linear_hertz"], CONTACT_CODE["hertz"]
WIND_PAPER, WIND_RELATIVE = WIND_MODE_CODE["paper"], WIND_MODE_CODE["relative"]
# The small per-unit and per-wheel laws below take and return scalars only and are inlined
# into their callers (numba IR inlining), so the batched kernel can reuse them lane by lane.
JIT_INLINE = dict(JIT, inline="always")

_DEG = 180.0 / math.pi
# the dofs tables as arrays numba can index with a loop variable
WHEELSET_BOGIE_A = np.array(WHEELSET_BOGIE)
WHEELSET_BOGIE_SIGN_A = np.array(WHEELSET_BOGIE_SIGN)
WHEELSET_AXLE_SIGN_A = np.array(WHEELSET_AXLE_SIGN)


@njit(**JIT)
def aero_coefficients(angle_deg, tab):
    """C_D, C_L, C_M at ``angle_deg`` from the table ``tab`` (7, n): rows angle [deg], C_D, C_L,
    C_M and their node slopes [1/deg]. Cubic Hermite with PCHIP slopes: monotone like the data
    and C1; plain linear interpolation overestimates a sin^2 shape by 6 % at 17 deg."""
    if angle_deg > 90.0:
        angle_deg = 180.0 - angle_deg
    n = tab.shape[1]
    if angle_deg <= tab[0, 0]:
        return tab[1, 0], tab[2, 0], tab[3, 0]
    if angle_deg >= tab[0, n - 1]:
        return tab[1, n - 1], tab[2, n - 1], tab[3, n - 1]
    k = 0
    while tab[0, k + 1] < angle_deg:
        k += 1
    return aero_hermite(angle_deg, k, tab)


@njit(**JIT_INLINE)
def aero_hermite(angle_deg, k, tab):
    """C_D, C_L, C_M at ``angle_deg`` inside table interval ``k`` (cubic Hermite, PCHIP node
    slopes); shared with the batched kernel, which finds ``k`` by counting."""
    h = tab[0, k + 1] - tab[0, k]
    f = (angle_deg - tab[0, k]) / h
    h00 = (1.0 + 2.0 * f) * (1.0 - f) * (1.0 - f)
    h10 = f * (1.0 - f) * (1.0 - f) * h
    h01 = f * f * (3.0 - 2.0 * f)
    h11 = f * f * (f - 1.0) * h
    cd = h00 * tab[1, k] + h10 * tab[4, k] + h01 * tab[1, k + 1] + h11 * tab[4, k + 1]
    cl = h00 * tab[2, k] + h10 * tab[5, k] + h01 * tab[2, k + 1] + h11 * tab[5, k + 1]
    cm = h00 * tab[3, k] + h10 * tab[6, k] + h01 * tab[3, k + 1] + h11 * tab[6, k + 1]
    return cd, cl, cm


@njit(**JIT_INLINE)
def aero_params(p):
    """The car-body parameters :func:`aero_loads` reads from a packed parameter array: wind
    mode, air density, wind_to sign, reference areas of C_D, C_L, C_M."""
    return (
        int(p[S_WINDMODE]),
        p[P_RHO],
        p[S_WINDTO],
        p[P_AREF_D],
        p[P_AREF_L],
        p[P_AREF_M],
    )


@njit(**JIT)
def aero_loads(ap, V, wind_along, wind_vert, theta_w, cos_w, sin_w, tab):
    """Drag F_D [N] (+y for wind_to = +1), lift F_L [N] (+z), overturning moment M_ov [N m]
    and the yaw angle used [deg] (spec §7.2, sign rule §14.7).

    ``ap`` is :func:`aero_params`; ``wind_along`` the horizontal wind speed U + u [m/s] (ramp
    included), ``wind_vert`` the vertical turbulence w [m/s], ``theta_w`` [rad] the angle
    between the direction of travel and the direction the wind blows to, ``cos_w``, ``sin_w``
    its cosine and sine (constant over a kernel call, so computed once per call).
    """
    wind_mode, rho, sgn, aref_d, aref_l, aref_m = ap
    if wind_mode == WIND_PAPER:  # paper: wind speed only, coefficients at the wind angle
        q = 0.5 * rho * (wind_along * wind_along + wind_vert * wind_vert)
        yaw = theta_w * _DEG
    else:  # relative wind (Bocciolone et al. 2008, EN 14067-6)
        vx = wind_along * cos_w - V
        vy = wind_along * sin_w
        q = 0.5 * rho * (vx * vx + vy * vy + wind_vert * wind_vert)
        yaw = math.atan2(vy, -vx) * _DEG
        if yaw < 0.0:
            yaw = -yaw
    cd, cl, cm = aero_coefficients(yaw, tab)
    return sgn * q * cd * aref_d, q * cl * aref_l, sgn * q * cm * aref_m, yaw


@njit(**JIT_INLINE)
def _point(y, z, ph, th, ps, px, py, pz, kappa):
    """Displacement of body point p in the local track frame at the point (spec §3.1, §3.3)."""
    dx = th * pz - ps * py - kappa * px * py
    dy = y + ps * px - ph * pz + 0.5 * kappa * px * px
    dz = z + ph * py - th * px
    return dx, dy, dz


@njit(**JIT_INLINE)
def unit_loads(qa, qb, pa, pb, kc, S0, kappa, pdelta):
    """Loads of one suspension unit between lower body A and upper body B (spec §3.1).

    ``qa``, ``qb``: (y, z, phi, theta, psi) and their rates of A and B [m, rad, m/s, rad/s];
    ``pa``, ``pb``: attachment points (x, y, z) [m] relative to each CG; ``kc``: stiffnesses
    (x, y, z) [N/m] and dampings [N s/m]; ``S0`` [N] the preload, which pushes A down.
    Returns the force F_y, F_z [N] on A, the moments (roll, pitch, yaw) [N m] on A and the
    moments on B; B receives -F_y, -F_z. (Tuples keep every call under CPython's 30
    positional arguments, beyond which numba cannot inline it.)
    """
    ya, za, pha, tha, psa, yad, zad, phad, thad, psad = qa
    yb, zb, phb, thb, psb, ybd, zbd, phbd, thbd, psbd = qb
    pax, pay, paz = pa
    pbx, pby, pbz = pb
    kx, ky, kz, cx, cy, cz = kc
    dax, day, daz = _point(ya, za, pha, tha, psa, pax, pay, paz, kappa)
    dbx, dby, dbz = _point(yb, zb, phb, thb, psb, pbx, pby, pbz, kappa)
    vax, vay, vaz = _point(yad, zad, phad, thad, psad, pax, pay, paz, 0.0)
    vbx, vby, vbz = _point(ybd, zbd, phbd, thbd, psbd, pbx, pby, pbz, 0.0)
    ddx, ddy, ddz = dbx - dax, dby - day, dbz - daz

    fx = kx * ddx + cx * (vbx - vax)
    fy = ky * ddy + cy * (vby - vay)
    fz = kz * ddz + cz * (vbz - vaz) - S0  # force on A, preload pushes A down

    if pdelta:
        qax, qay, qaz = pax + tha * paz - psa * pay, pay + psa * pax - pha * paz, paz + pha * pay - tha * pax
        qbx, qby, qbz = pbx + thb * pbz - psb * pby, pby + psb * pbx - phb * pbz, pbz + phb * pby - thb * pbx
        emx, emy = -0.5 * S0 * ddy, 0.5 * S0 * ddx
    else:
        qax, qay, qaz, qbx, qby, qbz, emx, emy = pax, pay, paz, pbx, pby, pbz, 0.0, 0.0
    ma_x = qay * fz - qaz * fy + emx
    ma_y = qaz * fx - qax * fz + emy
    ma_z = qax * fy - qay * fx
    mb_x = -(qby * fz - qbz * fy) + emx
    mb_y = -(qbz * fx - qbx * fz) + emy
    mb_z = qbx * fy - qby * fx  # subtracted from B's yaw
    return fy, fz, ma_x, ma_y, ma_z, mb_x, mb_y, mb_z


@njit(**JIT_INLINE)
def _add_unit(gf, x, ia, a_ws, pa, ib, pb, kc, S0, kappa, pdelta):
    """Add one suspension unit between lower body A (block ``ia``) and upper body B (``ib``):
    attachment points ``pa``, ``pb`` (x, y, z) [m], stiffness and damping ``kc``
    (kx, ky, kz, cx, cy, cz)."""
    n = N_DOF
    if a_ws:  # wheelset: no pitch DOF
        ya, za, pha, psa = x[ia + WY], x[ia + WZ], x[ia + WPHI], x[ia + WPSI]
        yad, zad, phad, psad = x[n + ia + WY], x[n + ia + WZ], x[n + ia + WPHI], x[n + ia + WPSI]
        tha = thad = 0.0
    else:
        ya, za, pha, tha, psa = x[ia + BY], x[ia + BZ], x[ia + BPHI], x[ia + BTHETA], x[ia + BPSI]
        yad, zad, phad = x[n + ia + BY], x[n + ia + BZ], x[n + ia + BPHI]
        thad, psad = x[n + ia + BTHETA], x[n + ia + BPSI]
    yb, zb, phb, thb, psb = x[ib + BY], x[ib + BZ], x[ib + BPHI], x[ib + BTHETA], x[ib + BPSI]
    ybd, zbd, phbd = x[n + ib + BY], x[n + ib + BZ], x[n + ib + BPHI]
    thbd, psbd = x[n + ib + BTHETA], x[n + ib + BPSI]
    fy, fz, ma_x, ma_y, ma_z, mb_x, mb_y, mb_z = unit_loads(
        (ya, za, pha, tha, psa, yad, zad, phad, thad, psad),
        (yb, zb, phb, thb, psb, ybd, zbd, phbd, thbd, psbd),
        pa,
        pb,
        kc,
        S0,
        kappa,
        pdelta,
    )
    if a_ws:
        gf[ia + WY] += fy
        gf[ia + WZ] += fz
        gf[ia + WPHI] += ma_x
        gf[ia + WPSI] += ma_z
    else:
        gf[ia + BY] += fy
        gf[ia + BZ] += fz
        gf[ia + BPHI] += ma_x
        gf[ia + BTHETA] += ma_y
        gf[ia + BPSI] += ma_z
    # B receives -f
    gf[ib + BY] -= fy
    gf[ib + BZ] -= fz
    gf[ib + BPHI] += mb_x
    gf[ib + BTHETA] += mb_y
    gf[ib + BPSI] -= mb_z


@njit(**JIT_INLINE)
def bump_stop_force(dty, dcy, gap, k):
    """Secondary lateral bump-stop force [N] on the bogie (spec §3.5), dead band +/- ``gap``
    [m] on the car-minus-bogie lateral displacement."""
    d = dcy - dty
    if d > gap:
        return k * (d - gap)
    if d < -gap:
        return k * (d + gap)
    return 0.0


@njit(**JIT_INLINE)
def _add_bump_stop(gf, x, it, s_i, p, kappa):
    """Secondary lateral bump stop of bogie block ``it`` (spec §3.5)."""
    hts, hcs, lc = p[P_HTS], p[P_HCS], p[P_LC]
    ic = C0
    _, dty, _ = _point(
        x[it + BY], x[it + BZ], x[it + BPHI], x[it + BTHETA], x[it + BPSI], 0.0, 0.0, hts, kappa
    )
    _, dcy, _ = _point(
        x[ic + BY], x[ic + BZ], x[ic + BPHI], x[ic + BTHETA], x[ic + BPSI], s_i * lc, 0.0, -hcs, kappa
    )
    f = bump_stop_force(dty, dcy, p[P_BS_GAP], p[P_BS_K])
    if f == 0.0:
        return
    # force f on the bogie at (0, 0, h_ts), -f on the car at (s_i l_c, 0, -h_cs)
    gf[it + BY] += f
    gf[it + BPHI] += -hts * f
    gf[ic + BY] -= f
    gf[ic + BPHI] -= hcs * f
    gf[ic + BPSI] -= s_i * lc * f


@njit(**JIT_INLINE)
def normal_contact(contact_mode, dk, dkd, delta0, c_h, Ps, Krz, Crz, ps_krz):
    """Tread normal force N [N] and lift height [m] of one wheel (spec §5.2, §14.1-14.3).

    ``dk`` [m] is the rail-minus-wheel approach (compression grows with it), ``dkd`` [m/s] its
    rate; damping acts only in contact and N never pulls.
    """
    if contact_mode == CONTACT_HERTZ:
        comp = delta0 + dk
        nk = 0.0 if comp <= 0.0 else max(0.0, c_h * comp * math.sqrt(comp) + Crz * dkd)
        lift = -comp
    else:
        nel = Ps + Krz * dk
        nk = 0.0 if nel <= 0.0 else max(0.0, nel + Crz * dkd)
        lift = -(ps_krz + dk)
    return nk, lift


@njit(**JIT_INLINE)
def creep_alpha(f_lin, mu_n):
    """Saturation factor alpha(beta), beta = f_lin / (mu N) (spec §5.5, paper eq. 14)."""
    if mu_n <= 0.0:
        return 0.0
    beta = f_lin / mu_n
    if beta <= 3.0:
        return 1.0 - beta * (1.0 / 3.0) + beta * beta * (1.0 / 27.0)
    return 1.0 / beta


@njit(**JIT_INLINE)
def creep_saturation(creep_mode, fxl, fyl, nl, fxr, fyr, nr, mu):
    """Saturation factors (alpha_L, alpha_R) of the two wheels of a wheelset (spec §5.5, §14.9):
    per wheel (nonlinear), common per wheelset (paper) or 1 (linear); 0 on a lifted wheel."""
    if creep_mode == CREEP_NONLINEAR:
        al = creep_alpha(math.sqrt(fxl * fxl + fyl * fyl), mu * nl)
        ar = creep_alpha(math.sqrt(fxr * fxr + fyr * fyr), mu * nr)
    elif creep_mode == CREEP_PAPER:
        fl = math.sqrt(fxl * fxl + fyl * fyl)
        fr = math.sqrt(fxr * fxr + fyr * fyr)
        al = creep_alpha(fl + fr, mu * (nl + nr))
        ar = al
    else:
        al = 1.0
        ar = 1.0
    if nl == 0.0:
        al = 0.0
    if nr == 0.0:
        ar = 0.0
    return al, ar


@njit(**JIT_INLINE)
def flange_force(side, e, flange, kf, df):
    """Flange spring force [N] on wheel ``side`` (0 = L, 1 = R) at lateral wheel-minus-rail
    offset ``e`` [m]: dead band ``df`` [m], stiffness ``kf`` [N/m] (spec §5.6)."""
    if flange:
        if side == 0 and e > df:
            return -kf * (e - df)
        if side == 1 and e < -df:
            return -kf * (e + df)
    return 0.0


@njit(**JIT_INLINE)
def wheel_creep(sk, e, pswd, xi_y, inv_v, lam_r0, a, kappa, V, f11, f12, f22, f33):
    """Linear Kalker creep forces F_x, F_y [N] and spin moment M_z [N m] of one wheel
    (spec §5.3-5.4); ``sk`` = +1 outer (L), -1 inner (R) wheel."""
    xi_x = -sk * (lam_r0 * e + a * pswd * inv_v - a * kappa)
    xi_sp = (pswd - V * kappa) * inv_v - sk * lam_r0
    fx = -f33 * xi_x
    fy = -f11 * xi_y - f12 * xi_sp
    mz = f12 * xi_y - f22 * xi_sp
    return fx, fy, mz


@njit(**JIT_INLINE)
def contact_params(p):
    """The wheel-rail parameters :func:`wheelset_loads` reads from a packed parameter array,
    as one tuple: r0, a, lambda, mu, f11, f12, f22, f33, delta0,
    C_H, P_s, K_rz, C_rz, k_f, delta_f, creep-vertical switch, I_wy."""
    return (
        p[P_R0],
        p[P_A],
        p[P_LAM],
        p[P_MU],
        p[P_F11],
        p[P_F12],
        p[P_F22],
        p[P_F33],
        p[P_DELTA0],
        p[P_CH],
        p[P_PS],
        p[P_KRZ],
        p[P_CRZ],
        p[P_KF],
        p[P_DF],
        p[S_CREEPV],
        p[P_IWY],
    )


@njit(**JIT_INLINE)
def wheel_contact(sk, q, xi_y, ry, rz, sy, sz, kin, cp, contact_mode):
    """Normal force, lift and linear creep forces of one wheel (spec §5.1-5.4, §14.2).

    ``sk`` = +1 outer (L), -1 inner (R) wheel; ``q`` the wheelset's (y, z, phi, psi) and rates;
    ``ry, rz`` [m] the rail's lateral and vertical irregularity under the wheel and ``sy, sz``
    [m/m] their slopes along the track; ``kin`` and ``cp`` as in :func:`wheelset_loads`.
    Returns N [N], lift [m], F_x, F_y [N], M_z [N m] and the lateral wheel-minus-rail offset
    e [m].
    """
    yw, zw, phw, _, ywd, zwd, phwd, pswd = q
    V, kappa, inv_v, _, lam_r0, ps_krz = kin
    _, a, lam, _, f11, f12, f22, f33, delta0, c_h, Ps, Krz, Crz, _, _, _, _ = cp
    e = yw - ry
    ed = ywd - V * sy
    dk = rz - (zw + sk * a * phw - sk * lam * e)
    dkd = V * sz - (zwd + sk * a * phwd - sk * lam * ed)
    nk, lift = normal_contact(contact_mode, dk, dkd, delta0, c_h, Ps, Krz, Crz, ps_krz)
    fx, fy, mz = wheel_creep(sk, e, pswd, xi_y, inv_v, lam_r0, a, kappa, V, f11, f12, f22, f33)
    return nk, lift, fx, fy, mz, e


@njit(**JIT_INLINE)
def wheel_loads(side, sk, al, fx, fy, mz, nk, e, psw, phw, yw, ry, cp, flange):
    """Saturated tread forces of one wheel in the track frame (spec §5.5-5.7, §14.4).

    Returns Q (lateral) and P (vertical) [N], the flange force [N], the wheel's roll moment
    about the wheelset centre [N m] and its yaw moment [N m].
    """
    r0, a, lam, _, _, _, _, _, _, _, _, _, _, kf, df, creepv, _ = cp
    fx, fy, mz = al * fx, al * fy, al * mz
    fty = fx * psw + fy
    delta = lam + sk * phw
    ff = flange_force(side, e, flange, kf, df)
    qk = fty - sk * nk * delta + ff
    pk = nk + creepv * sk * delta * fty
    rk = r0 + sk * lam * e
    mx = (sk * a + ry - yw) * pk + rk * qk
    mzk = -sk * a * fx + mz  # the longitudinal force acts on no DOF; its yaw moment is here
    return qk, pk, ff, mx, mzk


@njit(**JIT_INLINE)
def wheelset_loads(q, rail, kin, cp, contact_mode, creep_mode, flange, gyro_on):
    """Wheel-rail loads of one wheelset (spec §5, §14.2-14.4).

    Parameters
    ----------
    q : tuple
        The wheelset's y [m], z [m], phi [rad], psi [rad] and their rates.
    rail : tuple
        Irregularities under the wheels y_rL, y_rR, z_rL, z_rR [m] and their slopes [m/m].
    kin : tuple
        V [m/s], kappa [1/m], 1/V, 1/r0, lambda/r0, P_s/K_rz (per-call constants).
    cp : tuple
        :func:`contact_params`.

    Returns
    -------
    The generalised forces of the contact (y, z, roll, yaw) [N, N m] and per wheel (L, R) the
    tread normal force N, lift, P, Q and flange force.
    """
    yw, _, phw, psw, ywd, _, phwd, pswd = q
    ryl, ryr, rzl, rzr, syl, syr, szl, szr = rail
    V, kappa, inv_v, inv_r0, _, _ = kin
    r0, a, lam, mu, _, _, _, _, _, _, _, _, _, _, _, _, iwy = cp
    xi_y = (ywd + r0 * phwd) * inv_v - psw
    # linear creep forces of both wheels first: the saturation may couple them
    nl, lift_l, fxl, fyl, mzl, el = wheel_contact(1.0, q, xi_y, ryl, rzl, syl, szl, kin, cp, contact_mode)
    nr, lift_r, fxr, fyr, mzr, er = wheel_contact(-1.0, q, xi_y, ryr, rzr, syr, szr, kin, cp, contact_mode)
    al, ar = creep_saturation(creep_mode, fxl, fyl, nl, fxr, fyr, nr, mu)
    ql, pl, ffl, mxl, mzl_ = wheel_loads(0, 1.0, al, fxl, fyl, mzl, nl, el, psw, phw, yw, ryl, cp, flange)
    qr, pr, ffr, mxr, mzr_ = wheel_loads(1, -1.0, ar, fxr, fyr, mzr, nr, er, psw, phw, yw, ryr, cp, flange)
    # sums in the order of a per-side loop (0.0 + L + R): the bits of the original kernel
    fcy = 0.0
    fcy += ql
    fcy += qr
    fcz = 0.0
    fcz += pl
    fcz += pr
    mcx = 0.0
    mcx += mxl
    mcx += mxr
    mcz = 0.0
    mcz += mzl_
    mcz += mzr_
    mcz += a * lam * psw * (nl + nr)  # gravitational yaw moment of the conical wheelset
    gyro = iwy * V * inv_r0 if gyro_on else 0.0
    g_phi = mcx + gyro * (pswd - V * kappa)
    g_psi = mcz - gyro * phwd
    return (fcy, fcz, g_phi, g_psi, nl, nr, lift_l, lift_r, pl, pr, ql, qr, ffl, ffr)


@njit(**JIT_INLINE)
def wind_sample(t, wind_t0, wind_dt, wind_along, wind_vert):
    """Horizontal and vertical wind speed [m/s] at time ``t`` [s]: linear interpolation of the
    samples, held beyond the record."""
    u_t = (t - wind_t0) / wind_dt
    nw = wind_along.shape[0]
    if u_t <= 0.0:
        return wind_along[0], wind_vert[0]
    if u_t >= nw - 1:
        return wind_along[nw - 1], wind_vert[nw - 1]
    kw = int(u_t)
    fw = u_t - kw
    ua = wind_along[kw] + fw * (wind_along[kw + 1] - wind_along[kw])
    uv = wind_vert[kw] + fw * (wind_vert[kw + 1] - wind_vert[kw])
    return ua, uv


@njit(**JIT)
def rhs(
    t,
    x,
    dx,
    p,
    minv,
    V,
    kappa,
    cant,
    s_car0,
    t0,
    irr_s0,
    irr_ds,
    irr_val,
    irr_slope,
    wind_t0,
    wind_dt,
    wind_along,
    wind_vert,
    theta_w,
    aero_tab,
    wheel,
    work,
    aero_out,
):
    """Evaluate dx = f(t, x) of the 31-DOF model.

    Parameters
    ----------
    t : float
        Time [s].
    x, dx : ndarray (62,)
        State [q, q_dot] and its derivative (written).
    p : ndarray
        Packed parameters (:func:`railwind.physics.params.pack`); ``minv`` (31,) inverse masses.
    V : float
        Vehicle speed [m/s] (>= 1 m/s), constant within a call.
    kappa, cant : float
        Track curvature [1/m] (>= 0, curve centre on -y) and cant angle phi_se [rad].
    s_car0, t0 : float
        The car CG is at arc length ``s_car0 + V (t - t0)`` [m].
    irr_s0, irr_ds, irr_val, irr_slope
        Sampled rail profiles (:class:`railwind.physics.irregularities.IrregularityProfile`).
    wind_t0, wind_dt, wind_along, wind_vert
        Wind samples at ``wind_t0 + k wind_dt``: horizontal speed U + u [m/s] and vertical w [m/s].
    theta_w : float
        Wind angle [rad] between the direction of travel and where the wind blows to.
    aero_tab : ndarray (7, n)
        Aerodynamic coefficient table on [0, 90] deg
        (:meth:`railwind.physics.aero.AeroTable.kernel_table`).
    wheel : ndarray (5, 8)
        Written: P, Q, flange force, normal force N [N] and lift height [m] per wheel.
    work : ndarray (N_WORK,)
        Scratch space. ``aero_out`` (5,) receives F_D, F_L, M_ov, wind speed, yaw angle.
    """
    cc = call_constants(p, V, kappa, cant, theta_w)
    irr = (irr_s0, irr_ds, irr_val, irr_slope)
    wind = (wind_t0, wind_dt, wind_along, wind_vert)
    rhs_core(t, x, dx, p, minv, cc, s_car0, t0, irr, wind, aero_tab, wheel, work, aero_out)


@njit(**JIT_INLINE)
def call_constants(p, V, kappa, cant, theta_w):
    """What :func:`rhs_core` needs that is constant over a kernel call (speed, curvature, cant
    and wind angle are held per call): V, kappa, cant, theta_w, a_nc, g_n, 1/V, 1/r0,
    lambda/r0, P_s/K_rz, cos(theta_w), sin(theta_w)."""
    g = p[P_G]
    a_nc = V * V * kappa - g * cant  # lateral specific load in the track plane (spec §1.1)
    g_n = g + V * V * kappa * cant
    # reciprocals once: a division costs ~5 multiplications and the contact loop runs 8 times
    inv_v = 1.0 / V
    inv_r0 = 1.0 / p[P_R0]
    lam_r0 = p[P_LAM] * inv_r0
    ps_krz = p[P_PS] / p[P_KRZ]
    return (
        V,
        kappa,
        cant,
        theta_w,
        a_nc,
        g_n,
        inv_v,
        inv_r0,
        lam_r0,
        ps_krz,
        math.cos(theta_w),
        math.sin(theta_w),
    )


@njit(**JIT_NO_RC)
def rhs_core(t, x, dx, p, minv, cc, s_car0, t0, irr, wind, aero_tab, wheel, work, aero_out):
    """:func:`rhs` with the per-call constants ``cc`` of :func:`call_constants` (the form the
    integrator calls four times per step); ``irr`` = (irr_s0, irr_ds, irr_val, irr_slope) and
    ``wind`` = (wind_t0, wind_dt, wind_along, wind_vert) as in :func:`rhs`."""
    irr_s0, irr_ds, irr_val, irr_slope = irr
    wind_t0, wind_dt, wind_along, wind_vert = wind
    V, kappa, _, theta_w, a_nc, g_n, inv_v, inv_r0, lam_r0, ps_krz, cos_w, sin_w = cc
    n = N_DOF
    gf = work  # the generalised forces (a slice would be a view: a refcounted object per call)
    for i in range(n):
        gf[i] = 0.0
    pdelta = p[S_PDELTA] != 0.0
    lw, lc, dp, ds = p[P_LW], p[P_LC], p[P_DP], p[P_DS]
    htp, hts, hcs = p[P_HTP], p[P_HTS], p[P_HCS]

    # --- suspension (spec §3) ---
    kc_p = (p[P_KPX], p[P_KPY], p[P_KPZ], p[P_CPX], p[P_CPY], p[P_CPZ])
    kc_s = (p[P_KSX], p[P_KSY], p[P_KSZ], p[P_CSX], p[P_CSY], p[P_CSZ])
    for iw in range(4):
        s_j = float(WHEELSET_AXLE_SIGN_A[iw])
        it = T0 + 5 * WHEELSET_BOGIE_A[iw]
        for side in range(2):
            sg = 1.0 - 2.0 * side
            pa, pb = (0.0, sg * dp, 0.0), (s_j * lw, sg * dp, -htp)
            _add_unit(gf, x, W0 + 4 * iw, True, pa, it, pb, kc_p, p[P_S0P], kappa, pdelta)
    for ib in range(2):
        s_i = 1.0 if ib == 0 else -1.0
        it = T0 + 5 * ib
        for side in range(2):
            sg = 1.0 - 2.0 * side
            pa, pb = (0.0, sg * ds, hts), (s_i * lc, sg * ds, -hcs)
            _add_unit(gf, x, it, False, pa, C0, pb, kc_s, p[P_S0S], kappa, pdelta)
        if p[S_BUMP] != 0.0:
            _add_bump_stop(gf, x, it, s_i, p, kappa)

    # --- wheel-rail contact (spec §5, §14.2-14.4) ---
    contact_mode, creep_mode = int(p[S_CONTACT]), int(p[S_CREEP])
    flange, gyro_on = p[S_FLANGE] != 0.0, p[S_GYRO] != 0.0
    s_car = s_car0 + V * (t - t0)
    mw = p[P_MW]
    cp = contact_params(p)
    kin = (V, kappa, inv_v, inv_r0, lam_r0, ps_krz)
    for iw in range(4):
        b = W0 + 4 * iw
        s_i = float(WHEELSET_BOGIE_SIGN_A[iw])
        s_j = float(WHEELSET_AXLE_SIGN_A[iw])
        rail = hermite_rails(irr_s0, irr_ds, irr_val, irr_slope, s_car + s_i * lc + s_j * lw)
        g_y, g_z, g_phi, g_psi, nl, nr, lift_l, lift_r, pl, pr, ql, qr, ffl, ffr = wheelset_loads(
            (
                x[b + WY],
                x[b + WZ],
                x[b + WPHI],
                x[b + WPSI],
                x[n + b + WY],
                x[n + b + WZ],
                x[n + b + WPHI],
                x[n + b + WPSI],
            ),
            rail,
            kin,
            cp,
            contact_mode,
            creep_mode,
            flange,
            gyro_on,
        )
        k = 2 * iw
        wheel[W_N, k], wheel[W_N, k + 1] = nl, nr
        wheel[W_LIFT, k], wheel[W_LIFT, k + 1] = lift_l, lift_r
        wheel[W_P, k], wheel[W_P, k + 1] = pl, pr
        wheel[W_Q, k], wheel[W_Q, k + 1] = ql, qr
        wheel[W_FLANGE, k], wheel[W_FLANGE, k + 1] = ffl, ffr
        gf[b + WY] += g_y + mw * a_nc
        gf[b + WZ] += g_z - mw * g_n
        gf[b + WPHI] += g_phi
        gf[b + WPSI] += g_psi

    # --- body loads: gravity, curving, wind ---
    mt = p[P_MT]
    for ib in range(2):
        it = T0 + 5 * ib
        gf[it + BY] += mt * a_nc
        gf[it + BZ] -= mt * g_n
    mc = p[P_MC]
    ua, uv = wind_sample(t, wind_t0, wind_dt, wind_along, wind_vert)
    fd, fl_, mov, yaw = aero_loads(aero_params(p), V, ua, uv, theta_w, cos_w, sin_w, aero_tab)
    aero_out[A_FD] = fd
    aero_out[A_FL] = fl_
    aero_out[A_MOV] = mov
    aero_out[A_WIND] = ua
    aero_out[A_YAW] = yaw
    gf[C0 + BY] += mc * a_nc + fd
    gf[C0 + BZ] += -mc * g_n + fl_
    gf[C0 + BPHI] -= mov

    for i in range(n):
        dx[i] = x[n + i]
        dx[n + i] = gf[i] * minv[i]


def inverse_masses(p: np.ndarray) -> np.ndarray:
    """(31,) inverse mass/inertia of each DOF from a packed parameter array."""
    from railwind.physics.params import P_ICX, P_ICY, P_ICZ, P_ITX, P_ITY, P_ITZ, P_IWX, P_IWZ

    m = np.empty(N_DOF)
    for iw in range(4):
        m[4 * iw : 4 * iw + 4] = (p[P_MW], p[P_MW], p[P_IWX], p[P_IWZ])
    for ib in range(2):
        m[T0 + 5 * ib : T0 + 5 * ib + 5] = (p[P_MT], p[P_MT], p[P_ITX], p[P_ITY], p[P_ITZ])
    m[C0 : C0 + 5] = (p[P_MC], p[P_MC], p[P_ICX], p[P_ICY], p[P_ICZ])
    return 1.0 / m
