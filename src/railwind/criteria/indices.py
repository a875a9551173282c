"""Element-wise running-safety indices: Q/P, offload, overturn factor and the EN quantities.

Notation follows the paper (Japanese practice): ``Q`` is the lateral wheel force, ``P`` the vertical
wheel force (the EN standards write Y and Q). Wheel ``k = 2 * wheelset + side`` (side 0 = L,
outer/high rail, s_k = +1; side 1 = R, s_k = -1), names in :data:`railwind.physics.dofs.WHEEL_NAMES`.
The lateral force in the flange-climbing sense is ``Q^d_k = -s_k Q_k`` (spec §8.1).

References
----------
.. [1] "Derailment Risk Analysis for Railway Vehicles Subjected to Wind Loads" (the seed paper),
   eqs. (29)-(32).
.. [2] railwind physics specification, ``spec/model.md`` §8.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from railwind.criteria import _kernels
from railwind.errors import ParameterError, check_choice, check_range
from railwind.physics import dofs

__all__ = [
    "MIN_LOAD_FRACTION",
    "SIDE_SIGN",
    "WHEEL_SIGN",
    "derailment_quotient",
    "offload_factor",
    "overturn_factor",
    "wheelset_lateral_force",
    "bogie_side_unloading",
]

#: Wheels with P < MIN_LOAD_FRACTION * P_s are flagged as lifted; Q/P is undefined there (§14.11).
MIN_LOAD_FRACTION: float = 0.05

#: Sign s of side 0 (L, outer/high rail) and side 1 (R, inner/low rail).
SIDE_SIGN: tuple[int, int] = (1, -1)
#: Sign s_k of each wheel k = 2 * wheelset + side.
WHEEL_SIGN: NDArray[np.float64] = np.array([SIDE_SIGN[k % 2] for k in range(dofs.N_WHEELS)], dtype=float)
_SIDES: tuple[str, str] = ("L", "R")
_N_BOGIES = len(dofs.BOGIES)

assert dofs.WHEEL_NAMES[1] == f"{dofs.WHEELSETS[0]}{_SIDES[1]}"  # numbering 2 * wheelset + side


def _wheel_array(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """``value`` as a float array whose last axis holds the 8 wheels, or ParameterError."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a numeric array, got {type(value).__name__}") from None
    if a.ndim == 0 or a.shape[-1] != dofs.N_WHEELS:
        raise ParameterError(
            f"{name} must have shape (..., {dofs.N_WHEELS}) (one column per wheel "
            f"{', '.join(dofs.WHEEL_NAMES)}), got shape {a.shape}"
        )
    if a.size and _kernels.any_inf(a.reshape(-1, a.shape[-1])):
        raise ParameterError(f"{name} contains infinite values")
    return a


def _static_load(P_s_N: float) -> float:
    return check_range("P_s_N", P_s_N, 0.0, None, unit="N")


def _by_side(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """View (..., 8) as (..., wheelset, side); valid because k = 2 * wheelset + side."""
    return P.reshape(*P.shape[:-1], dofs.N_WHEELSETS, 2)


_WHEELSET_BOGIE = np.asarray(dofs.WHEELSET_BOGIE)


def _bogie_sums(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sum (..., wheelset, side) over the wheelsets of each bogie: (..., bogie, side)."""
    return np.stack([P[..., _WHEELSET_BOGIE == b, :].sum(axis=-2) for b in range(_N_BOGIES)], axis=-2)


def derailment_quotient(
    P_N: ArrayLike,
    Q_N: ArrayLike,
    P_s_N: float,
    min_load_fraction: float = MIN_LOAD_FRACTION,
) -> NDArray[np.float64]:
    """Per-wheel derailment quotient ``max(Q^d_k, 0) / P_k`` with ``Q^d_k = -s_k Q_k``.

    Parameters
    ----------
    P_N : array_like, shape (..., 8)
        Wheel vertical loads [N].
    Q_N : array_like, shape (..., 8)
        Wheel lateral forces in the track frame [N], +y towards the outer rail.
    P_s_N : float
        Static wheel load [N].
    min_load_fraction : float, default 0.05
        Wheels with ``P < min_load_fraction * P_s`` are flagged as lifted [-].

    Returns
    -------
    numpy.ndarray, shape (..., 8)
        Q/P [-]; NaN where the wheel is flagged (lifted) or an input is NaN.

    Notes
    -----
    Only the flange-climbing sense counts: a wheel pushed towards the track centre has Q/P = 0.
    In the static rest state (spec §5.9) both wheels of a wheelset give 456.3 / 16 220.6 = 0.0281.

    References
    ----------
    Paper eq. (29), (32a); spec §8.1 and §14.11.
    """
    P = _wheel_array("P_N", P_N)
    Q = _wheel_array("Q_N", Q_N)
    if P.shape != Q.shape:
        raise ParameterError(f"P_N and Q_N must have the same shape, got {P.shape} and {Q.shape}")
    P_s = _static_load(P_s_N)
    frac = check_range("min_load_fraction", min_load_fraction, 0.0, 1.0, unit="")
    # one compiled pass: Q^d = np.maximum(-s_k Q_k, 0), divided where P_k >= frac P_s and Q^d
    # is finite (the same operations as the numpy expression it replaces)
    return _quotient(P, Q, P_s, frac)


def _quotient(P: NDArray[np.float64], Q: NDArray[np.float64], P_s: float, frac: float) -> NDArray[np.float64]:
    """:func:`derailment_quotient` of validated arrays (a record's, validated once)."""
    out = _kernels.quotient(
        P.reshape(-1, dofs.N_WHEELS), Q.reshape(-1, dofs.N_WHEELS), WHEEL_SIGN, frac * P_s
    )
    return out.reshape(P.shape)


def offload_factor(P_N: ArrayLike, P_s_N: float) -> NDArray[np.float64]:
    """Per-wheel offload (wheel unloading) factor ``(P_s - P_k) / P_s``.

    Parameters
    ----------
    P_N : array_like, shape (..., 8)
        Wheel vertical loads [N].
    P_s_N : float
        Static wheel load on level track [N].

    Returns
    -------
    numpy.ndarray, shape (..., 8)
        dP/P_s [-]: 0 at the static load, 1 at wheel lift, negative when the wheel is loaded
        above P_s. NaN where P is NaN.

    References
    ----------
    Paper eq. (30), (32b); spec §8.2. Identical to EN 14363's dQ/Q0 with Q0 = P_s.
    """
    P = _wheel_array("P_N", P_N)
    P_s = _static_load(P_s_N)
    return (P_s - P) / P_s


_LEVELS: tuple[str, ...] = ("wheelset", "bogie", "vehicle")


def overturn_factor(P_N: ArrayLike, level: str = "wheelset") -> NDArray[np.float64]:
    """Signed overturn factor ``D = (sum P_L - sum P_R) / (sum P_L + sum P_R)``.

    Parameters
    ----------
    P_N : array_like, shape (..., 8)
        Wheel vertical loads [N].
    level : {"wheelset", "bogie", "vehicle"}
        Which wheels are summed: each wheelset (w11, w12, w21, w22), each bogie (t1: w11 + w12,
        t2: w21 + w22) or the whole vehicle.

    Returns
    -------
    numpy.ndarray
        D [-] of shape (..., 4), (..., 2) or (...). Positive: the outer (L, high-rail) side is
        loaded. NaN where the summed load is not positive (all wheels of the group lifted) or NaN.

    References
    ----------
    Paper eq. (31), (32c); spec §8.3 (D = P_d / P_st, the vertical load transfer).
    """
    check_choice("level", level, _LEVELS)
    P = _wheel_array("P_N", P_N)
    # one compiled pass; the bogie sums its two wheelsets, the vehicle its four, left to right
    # as numpy's sums over the wheelset axis
    return _overturn(P, level)


def _overturn(P: NDArray[np.float64], level: str) -> NDArray[np.float64]:
    """:func:`overturn_factor` of a validated array and level."""
    D = _kernels.overturn(P.reshape(-1, dofs.N_WHEELS), _LEVELS.index(level))
    return D.reshape(P.shape[:-1] if level == "vehicle" else (*P.shape[:-1], D.shape[1]))


def wheelset_lateral_force(Q_N: ArrayLike) -> NDArray[np.float64]:
    """Lateral force of each wheelset on the track, ``sum(Y) = Q_L + Q_R`` [N].

    Parameters
    ----------
    Q_N : array_like, shape (..., 8)
        Wheel lateral forces in the track frame [N].

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        Track-shift force per wheelset [N], +y towards the outer rail. The internal
        (axle-compressing) components of spec §5.9 cancel here.

    References
    ----------
    EN 14363:2016, track-shift force (Prud'homme) assessment quantity sum(Y).
    """
    return _side_sums(_wheel_array("Q_N", Q_N))


def _side_sums(Q: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`wheelset_lateral_force` of a validated array."""
    # one compiled pass of Q_L + Q_R (numpy's sum over the side axis, in the same order)
    return _kernels.side_sums(Q.reshape(-1, dofs.N_WHEELS)).reshape(*Q.shape[:-1], dofs.N_WHEELSETS)


def bogie_side_unloading(P_N: ArrayLike, P_s_N: float) -> NDArray[np.float64]:
    """Mean wheel unloading of each bogie side, ``1 - (P_front + P_rear) / (2 P_s)``.

    Parameters
    ----------
    P_N : array_like, shape (..., 8)
        Wheel vertical loads [N].
    P_s_N : float
        Static wheel load Q0 [N].

    Returns
    -------
    numpy.ndarray, shape (..., 2, 2)
        dQ/Q0 [-] indexed ``[..., bogie, side]`` (bogie 0 = t1, 1 = t2; side 0 = L, 1 = R).

    References
    ----------
    EN 14067-6:2018, wheel unloading criterion (mean over the wheels of one side of the most
    critical running gear); spec §8.4.
    """
    return _bogie_sides(_wheel_array("P_N", P_N), _static_load(P_s_N))


def _bogie_sides(P: NDArray[np.float64], P_s: float) -> NDArray[np.float64]:
    """:func:`bogie_side_unloading` of a validated array and static load."""
    # one compiled pass; each sum has the front and the rear axle of a bogie (two per bogie)
    assert dofs.WHEELSET_BOGIE == (0, 0, 1, 1)
    u = _kernels.bogie_side_unloading(P.reshape(-1, dofs.N_WHEELS), P_s)
    return u.reshape(*P.shape[:-1], _N_BOGIES, 2)
