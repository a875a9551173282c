"""Signal processing of the index records: moving averages in time and along the track, runs.

The windows are defined here once: the 0.05 s Q/P averaging window (:data:`JNR_WINDOW_S`, the
Japanese criterion duration the paper adopts) and the EN 14363 2 m sliding mean
(:data:`EN14363_WINDOW_M`). The streamed kernel of :mod:`railwind.criteria.streaming` uses the same
window and the same rounding to samples (:func:`window_samples`).

References
----------
.. [1] railwind physics specification, ``spec/model.md`` §8.1 and §14.11.
.. [2] EN 14363:2016, processing of (Y/Q)_2m and (sum Y)_2m.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from railwind.criteria import _kernels
from railwind.errors import ParameterError, check_choice, check_range

__all__ = [
    "JNR_WINDOW_S",
    "EN14363_WINDOW_M",
    "MIN_VALID_FRACTION",
    "moving_average",
    "window_samples",
    "samples_needed",
    "derailment_quotient_moving_average",
    "sliding_mean_distance",
    "exceedance_intervals",
]

#: Averaging window of the Q/P index and duration threshold of the Japanese criterion [s].
JNR_WINDOW_S: float = 0.05
#: EN 14363 sliding-mean length for Y/Q and sum(Y) [m].
EN14363_WINDOW_M: float = 2.0
#: Default share of valid samples a window needs for its mean to be defined [-].
MIN_VALID_FRACTION: float = 0.5

_MODES: tuple[str, ...] = ("trailing", "centred")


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
    first = w - 1 if mode == "trailing" else w // 2
    # the compiled loop repeats the numpy sums of running deviations from each column's first
    # valid value (a constant signal then averages to exactly itself; the round-off of long
    # records does not grow with the mean level), the same operations in the same order
    mean = _kernels.moving_average(_columns(a), w, samples_needed(w, frac), first)
    return mean.reshape(a.shape)


def _columns(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a`` (n, ...) as a 2-D (n, m) array (a view where the layout allows)."""
    return a.reshape(a.shape[0], math.prod(a.shape[1:]))


def samples_needed(window_samples: int, min_valid_fraction: float = MIN_VALID_FRACTION) -> int:
    """Valid samples a window of ``window_samples`` needs for a mean: ceil(fraction * w), >= 1."""
    return max(1, math.ceil(min_valid_fraction * window_samples - 1e-12))


def window_samples(window_s: float, dt_s: float) -> int:
    """A window of ``window_s`` seconds in samples of ``dt_s``: ``round(window_s / dt_s)``, >= 1."""
    return max(1, int(round(window_s / dt_s)))


def derailment_quotient_moving_average(
    qp: ArrayLike,
    dt_s: float,
    window_s: float = JNR_WINDOW_S,
    *,
    mode: str = "trailing",
    min_valid_fraction: float = MIN_VALID_FRACTION,
) -> NDArray[np.float64]:
    """Q/P averaged over a sliding time window (0.05 s: the Japanese criterion duration).

    Parameters
    ----------
    qp : array_like, shape (n, ...)
        Instantaneous Q/P, e.g. from :func:`derailment_quotient` (NaN = flagged) [-].
    dt_s : float
        Sample step [s].
    window_s : float, default 0.05
        Window length [s]; rounded to ``round(window_s / dt_s)`` samples (at least one).
    mode, min_valid_fraction
        As in :func:`moving_average`.

    Returns
    -------
    numpy.ndarray, shape (n, ...)
        Averaged Q/P [-]. A 0.02 s spike of 1.5 on zero becomes 1.5 * 0.02 / 0.05 = 0.6.

    References
    ----------
    Spec §8.1, §14.11; Japanese criterion (Ishida, Miyamoto): Q/P <= 0.8 sustained >= 0.05 s.
    """
    dt = check_range("dt_s", dt_s, 0.0, None, unit="s")
    win = check_range("window_s", window_s, 0.0, None, unit="s")
    return moving_average(qp, window_samples(win, dt), mode=mode, min_valid_fraction=min_valid_fraction)


def speed_array(speed_ms: ArrayLike, n: int) -> NDArray[np.float64]:
    """``speed_ms`` as a per-sample (n,) array [m/s]; a scalar is broadcast; ParameterError unless > 0."""
    v = np.asarray(speed_ms, dtype=float)
    if v.ndim == 0:
        check_range("speed_ms", float(v), 0.0, None, unit="m/s")
        return np.full(n, float(v))
    if v.shape != (n,):
        raise ParameterError(f"speed_ms must be a scalar or have shape ({n},), got {v.shape}")
    bad = ~np.isfinite(v) | (v <= 0.0)
    if bad.any():
        i = int(np.argmax(bad))
        raise ParameterError(f"speed_ms must be finite and > 0 m/s, got {v[i]!r} at sample {i}")
    return v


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
    # one compiled pass: the numpy cumulated sums (distance, weighted deviations from the
    # column offset, valid distance) and the searchsorted window starts, in the same order
    return _kernels.sliding_mean(_columns(a), v, dt, L, frac).reshape(a.shape)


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
    return [(int(c), int(b), int(e)) for c, b, e in _kernels.runs_above(a, float(threshold))]
