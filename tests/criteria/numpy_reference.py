"""The numpy implementations of the criteria's primitives before they were compiled (commit
7d841cc, ``src/railwind/criteria/{windows,indices,record}.py``), kept verbatim as the reference
that ``test_kernels.py`` holds the compiled kernels to, bit for bit."""

# ruff: noqa
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from railwind.criteria.indices import (
    WHEEL_SIGN,
    _by_side,
    _static_load,
    _wheel_array,
    _WHEELSET_BOGIE,
    _N_BOGIES,
    _LEVELS,
)
from railwind.criteria.windows import (
    MIN_VALID_FRACTION,
    EN14363_WINDOW_M,
    _MODES,
    samples_needed,
    speed_array,
)
from railwind.criteria.record import _TIE_RTOL
from railwind.errors import ParameterError, check_choice, check_range
from railwind.criteria.indices import MIN_LOAD_FRACTION


def _column_offset(
    a: NDArray[np.float64], valid: NDArray[np.bool_], all_valid: bool = False
) -> NDArray[np.float64]:
    """First valid value of each column (0 for all-invalid columns), shape (1, ...);
    ``all_valid``: every sample is valid (then the first row)."""
    if all_valid:
        return a[:1].copy()
    first = np.argmax(valid, axis=0)
    off = np.take_along_axis(a, first[None, ...], axis=0)
    return np.where(valid.any(axis=0)[None, ...], off, 0.0)


def moving_average(
    x: ArrayLike,
    window_samples: int,
    *,
    mode: str = "trailing",
    min_valid_fraction: float = MIN_VALID_FRACTION,
) -> NDArray[np.float64]:
    """NaN-aware moving average over the first (time) axis.

    Parameters
    ----------
    x : array_like, shape (n, ...)
        Signal sampled at a constant step; NaN marks invalid samples (e.g. a lifted wheel).
    window_samples : int
        Window length in samples (>= 1).
    mode : {"trailing", "centred"}
        ``trailing``: the value at sample i averages samples i - w + 1 ... i (causal, what an
        online monitor sees; the time of a maximum is the window's end). ``centred``: samples
        i - w//2 ... i - w//2 + w - 1 (for even w one more sample before i than after).
    min_valid_fraction : float, default 0.5
        The mean is taken over the valid samples of the window; it is NaN if fewer than
        ``ceil(min_valid_fraction * w)`` (and at least one) samples are valid [-].

    Returns
    -------
    numpy.ndarray, shape (n, ...)
        The moving average; NaN where the window is incomplete (the first w - 1 samples for
        ``trailing``; both ends for ``centred``) or has too few valid samples.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        raise ParameterError("x must have a time axis, got a scalar")
    if isinstance(window_samples, bool) or int(window_samples) != window_samples:
        raise ParameterError(f"window_samples must be an integer, got {window_samples!r}")
    w = int(window_samples)
    if w < 1:
        raise ParameterError(f"window_samples={window_samples!r} must be >= 1")
    check_choice("mode", mode, _MODES)
    frac = check_range("min_valid_fraction", min_valid_fraction, 0.0, 1.0)
    n = a.shape[0]
    out = np.full(a.shape, np.nan)
    if w > n:
        return out
    valid = np.isfinite(a)
    all_valid = bool(valid.all())
    # Running sums of the deviation from a per-column offset: a constant signal then averages
    # to exactly itself and the round-off of long records does not grow with the mean level.
    offset = _column_offset(a, valid, all_valid)
    zero = np.zeros((1, *a.shape[1:]))
    cs = np.concatenate(
        [zero, np.cumsum(a - offset if all_valid else np.where(valid, a - offset, 0.0), axis=0)]
    )
    s = cs[w:] - cs[:-w]  # sum of samples j ... j + w - 1, j = 0 ... n - w
    need = samples_needed(w, frac)
    if all_valid:  # every window counts w valid samples (need <= w): the same quotients
        mean = s / float(w)
    else:
        cn = np.concatenate([zero, np.cumsum(valid, axis=0)])
        c = cn[w:] - cn[:-w]
        mean = np.full(s.shape, np.nan)
        np.divide(s, c, out=mean, where=c >= need)
    mean += offset
    first = w - 1 if mode == "trailing" else w // 2
    out[first : first + n - w + 1] = mean
    return out


def sliding_mean_distance(
    x: ArrayLike,
    speed_ms: ArrayLike,
    dt_s: float,
    length_m: float = EN14363_WINDOW_M,
    *,
    min_valid_fraction: float = MIN_VALID_FRACTION,
) -> NDArray[np.float64]:
    """Trailing sliding mean over a length of track (EN 14363: 2 m), NaN-aware.

    Parameters
    ----------
    x : array_like, shape (n, ...)
        Signal sampled in time at step ``dt_s``; NaN marks invalid samples.
    speed_ms : float or array_like, shape (n,)
        Running speed [m/s], > 0; sample i stands for ``speed_ms[i] * dt_s`` metres of track.
    dt_s : float
        Sample step [s].
    length_m : float, default 2.0
        Window length along the track [m].
    min_valid_fraction : float, default 0.5
        Minimum distance-weighted fraction of valid samples in a window [-].

    Returns
    -------
    numpy.ndarray, shape (n, ...)
        Distance-weighted mean over the whole samples covering at most ``length_m`` before and
        including sample i; NaN until ``length_m`` of track has been covered. At constant speed
        this is the time moving average over ``length_m / (v dt)`` samples (rounded down).

    Notes
    -----
    EN 14363 evaluates the 2 m mean at 0.5 m steps after 20 Hz low-pass filtering and takes
    percentiles per track section; here the mean is evaluated at every sample, unfiltered, and the
    callers take the maximum (conservative).

    References
    ----------
    EN 14363:2016, processing of (Y/Q)_2m and (sum Y)_2m.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        raise ParameterError("x must have a time axis, got a scalar")
    n = a.shape[0]
    v = speed_array(speed_ms, n)
    dt = check_range("dt_s", dt_s, 0.0, None, unit="s")
    L = check_range("length_m", length_m, 0.0, None, unit="m")
    frac = check_range("min_valid_fraction", min_valid_fraction, 0.0, 1.0)
    shape = (n, *([1] * (a.ndim - 1)))
    ds = (v * dt).reshape(shape)  # metres per sample
    W = np.concatenate([[0.0], np.cumsum(v * dt)])
    valid = np.isfinite(a)
    all_valid = bool(valid.all())
    offset = _column_offset(a, valid, all_valid)  # as in moving_average: exact for constant signals
    zero = np.zeros((1, *a.shape[1:]))
    dev = a - offset if all_valid else np.where(valid, a - offset, 0.0)
    cx = np.concatenate([zero, np.cumsum(dev * ds, axis=0)])
    tol = 1e-9 * L
    starts = np.searchsorted(W, W[1:] - L - tol, side="left")  # window of the samples 1 ... n
    full = W[1:] >= L - tol
    covered = (W[1:] - W[starts]).reshape(shape)
    s = cx[1:] - cx[starts]
    if all_valid:
        # the valid distance of every column is then the cumulated distance W itself (the
        # same sequential sums of the same terms), so c is the covered distance, bit for bit
        c = covered
    else:
        cv = np.concatenate([zero, np.cumsum(valid * ds, axis=0)])
        c = cv[1:] - cv[starts]
    ok = full.reshape(shape) & (c > 0.0) & (c >= frac * covered * (1.0 - 1e-12))
    out = np.full(a.shape, np.nan)
    np.divide(s, c, out=out, where=ok)
    return out + offset


def exceedance_intervals(x: ArrayLike, threshold: float) -> list[tuple[int, int, int]]:
    """Runs of consecutive samples with ``x > threshold``, per column.

    Parameters
    ----------
    x : array_like, shape (n,) or (n, m)
        Signal over time; NaN never exceeds.
    threshold : float
        Level [same unit as x].

    Returns
    -------
    list of (column, start, stop)
        Half-open sample ranges ``start:stop``, sorted by column then start.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ParameterError(f"x must have shape (n,) or (n, m), got {a.shape}")
    above = np.zeros(a.shape, dtype=bool)
    np.greater(a, threshold, out=above, where=np.isfinite(a))
    pad = np.zeros((1, a.shape[1]), dtype=np.int8)
    edges = np.diff(np.concatenate([pad, above.astype(np.int8), pad]), axis=0)
    runs: list[tuple[int, int, int]] = []
    for col in range(a.shape[1]):
        starts = np.flatnonzero(edges[:, col] == 1)
        stops = np.flatnonzero(edges[:, col] == -1)
        runs.extend((col, int(s), int(e)) for s, e in zip(starts, stops, strict=True))
    return runs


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
    Qd = np.maximum(-WHEEL_SIGN * Q, 0.0)
    ok = P >= frac * P_s  # False for NaN as well
    out = np.full(P.shape, np.nan)
    np.divide(Qd, P, out=out, where=ok & np.isfinite(Qd))
    return out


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
    P = _by_side(_wheel_array("P_N", P_N))  # (..., 4, 2)
    if level == "wheelset":
        sides = P
    elif level == "bogie":
        sides = _bogie_sums(P)
    else:
        sides = P.sum(axis=-2)
    left, right = sides[..., 0], sides[..., 1]
    total = left + right
    out = np.full(np.shape(total), np.nan)
    np.divide(left - right, total, out=out, where=total > 0.0)
    return out


def _bogie_sums(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """Sum (..., wheelset, side) over the wheelsets of each bogie: (..., bogie, side)."""
    return np.stack([P[..., _WHEELSET_BOGIE == b, :].sum(axis=-2) for b in range(_N_BOGIES)], axis=-2)


def _argmax(values: NDArray[np.float64], what: str) -> tuple[int, int]:
    """(time index, column index) of the NaN-ignoring maximum of a (n, m) array.

    Ties (within ``_TIE_RTOL``) go to the earliest time, then the lowest column.
    """
    finite = np.isfinite(values)
    if not finite.any():
        raise ParameterError(f"{what} is undefined (NaN) at every sample of the window")
    top = float(np.max(values, where=finite, initial=-np.inf))
    near = finite & (values >= top - _TIE_RTOL * max(abs(top), 1e-300))
    flat = int(np.argmax(near))  # C order: first time, then first column
    return flat // values.shape[1], flat % values.shape[1]
