"""The wheel forces of one run restricted to its statistics window, and located maxima."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from railwind.criteria import _kernels
from railwind.criteria.indices import MIN_LOAD_FRACTION, _quotient, _static_load, _wheel_array
from railwind.criteria.windows import speed_array
from railwind.errors import ParameterError, check_range
from railwind.physics import dofs

__all__ = ["LoadRecord", "Maximum", "max_of", "record_offload", "record_quotient"]


@dataclass(frozen=True)
class LoadRecord:
    """Wheel forces of one run restricted to the statistics window.

    Build with :meth:`from_arrays`, which validates shapes, the time step and the window.

    Attributes
    ----------
    t_s : numpy.ndarray, shape (n,)
        Sample times in the window [s].
    P_N, Q_N : numpy.ndarray, shape (n, 8)
        Wheel vertical and lateral forces [N].
    P_s_N : float
        Static wheel load [N].
    dt_s : float
        Sample step [s].
    window_s : tuple of float
        Start and end of the statistics window [s] (first and last sample time).
    speed_ms : numpy.ndarray or None, shape (n,)
        Running speed [m/s] if given.
    flange_N : numpy.ndarray or None, shape (n, 8)
        Flange forces [N] if given.
    """

    t_s: NDArray[np.float64]
    P_N: NDArray[np.float64]
    Q_N: NDArray[np.float64]
    P_s_N: float
    dt_s: float
    window_s: tuple[float, float]
    speed_ms: NDArray[np.float64] | None = None
    flange_N: NDArray[np.float64] | None = None
    # Quantities derived from t_s, P_N, Q_N, P_s_N and dt_s (see :meth:`cached`); not a field
    # of the record's value, and shared by the records of :meth:`with_inputs`.
    _memo: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def cached(self, name: str, compute: Callable[[], Any]) -> Any:
        """``compute()``, computed once per record: the summary and several limit sets need the
        same Q/P series and headline maxima. Arrays are returned read-only (shared)."""
        if name not in self._memo:
            value = compute()
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
            self._memo[name] = value
        return self._memo[name]

    def with_inputs(
        self, *, speed_ms: NDArray[np.float64] | None, flange_N: NDArray[np.float64] | None
    ) -> LoadRecord:
        """The same window with other speed and flange records, sharing the derived quantities
        of :meth:`cached` (which depend on neither)."""
        rec = replace(self, speed_ms=speed_ms, flange_N=flange_N)
        object.__setattr__(rec, "_memo", self._memo)
        return rec

    @classmethod
    def from_arrays(
        cls,
        t_s: ArrayLike,
        P_N: ArrayLike,
        Q_N: ArrayLike,
        P_s_N: float,
        *,
        window_start_s: float,
        dt_s: float,
        window_end_s: float | None = None,
        speed_ms: ArrayLike | None = None,
        flange_N: ArrayLike | None = None,
    ) -> LoadRecord:
        """Validate full-run arrays and keep the samples with start <= t <= end.

        The record's arrays are read-only views of the window of the inputs (no copy where an
        input is a float64 array already): change an input after this call and the record,
        and the quantities it has cached, no longer agree.

        Parameters
        ----------
        t_s : array_like, shape (n,)
            Sample times [s], increasing at the constant step ``dt_s``.
        P_N, Q_N : array_like, shape (n, 8)
            Wheel vertical and lateral forces [N]; NaN marks invalid samples.
        P_s_N : float
            Static wheel load [N].
        window_start_s, window_end_s : float
            Statistics window [s]; ``window_end_s`` defaults to the last sample.
        dt_s : float
            Sample step [s].
        speed_ms : float or array_like, shape (n,), optional
            Running speed [m/s], > 0.
        flange_N : array_like, shape (n, 8), optional
            Flange forces [N].

        Raises
        ------
        ParameterError
            On wrong shapes, infinite values, a time axis that is not increasing at ``dt_s``,
            or an empty window.
        """
        t = np.asarray(t_s, dtype=float)
        if t.ndim != 1 or t.size == 0:
            raise ParameterError(f"t_s must be a non-empty 1-D array, got shape {t.shape}")
        if not np.isfinite(t).all():
            raise ParameterError("t_s contains non-finite values")
        P = _wheel_array("P_N", P_N)
        Q = _wheel_array("Q_N", Q_N)
        for name, a in (("P_N", P), ("Q_N", Q)):
            if a.shape != (t.size, dofs.N_WHEELS):
                raise ParameterError(
                    f"{name} must have shape ({t.size}, {dofs.N_WHEELS}) to match t_s, got {a.shape}"
                )
        P_s = _static_load(P_s_N)
        dt = check_range("dt_s", dt_s, 0.0, None, unit="s")
        if t.size > 1:
            steps = np.diff(t)
            if not np.allclose(steps, dt, rtol=1e-6, atol=1e-9 * dt):
                worst = float(steps[np.argmax(np.abs(steps - dt))])
                raise ParameterError(
                    f"t_s must be increasing at the constant step dt_s={dt_s!r} s; "
                    f"found a step of {worst!r} s"
                )
        start = check_range("window_start_s", window_start_s, None, None, unit="s")
        end = (
            float(t[-1])
            if window_end_s is None
            else check_range("window_end_s", window_end_s, None, None, unit="s")
        )
        tol = 1e-6 * dt
        sel = (t >= start - tol) & (t <= end + tol)
        if not sel.any():
            raise ParameterError(
                f"the statistics window [{start:g}, {end:g}] s contains no samples; "
                f"t_s covers [{t[0]:g}, {t[-1]:g}] s"
            )
        # t increases, so the window is one run of samples: views, read-only, not copies
        i0 = int(np.argmax(sel))
        win = slice(i0, i0 + int(np.count_nonzero(sel)))
        v = None if speed_ms is None else _read_only(speed_array(speed_ms, t.size)[win])
        F = None
        if flange_N is not None:
            F = _wheel_array("flange_N", flange_N)
            if F.shape != P.shape:
                raise ParameterError(f"flange_N must have shape {P.shape}, got {F.shape}")
            F = _read_only(F[win])
        ts = _read_only(t[win])
        P, Q = _read_only(P[win]), _read_only(Q[win])
        return cls(
            t_s=ts,
            P_N=P,
            Q_N=Q,
            P_s_N=P_s,
            dt_s=dt,
            window_s=(float(ts[0]), float(ts[-1])),
            speed_ms=v,
            flange_N=F,
        )


def _read_only(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """A read-only view of ``a`` (a record's arrays are shared by its derived quantities)."""
    v = a.view()
    v.flags.writeable = False
    return v


#: Values within this relative distance of the maximum count as ties (round-off of the sums).
_TIE_RTOL = 1e-9


def _argmax(values: NDArray[np.float64], what: str) -> tuple[int, int]:
    """(time index, column index) of the NaN-ignoring maximum of a (n, m) array.

    Ties (within ``_TIE_RTOL``) go to the earliest time, then the lowest column.
    """
    # one compiled pass for the maximum, one for the first value within the tie tolerance
    i, j = _kernels.argmax(values, _TIE_RTOL)
    if i < 0:
        raise ParameterError(f"{what} is undefined (NaN) at every sample of the window")
    return int(i), int(j)


@dataclass(frozen=True)
class Maximum:
    """A located maximum of an index record.

    Attributes
    ----------
    value : float
        The maximum [unit of the index].
    time_s : float
        Sample time of the maximum [s].
    where : str
        Name of the column (wheel, wheelset, bogie, bogie side or car).
    index : tuple of int
        (time index, column index) in the record.
    """

    value: float
    time_s: float
    where: str
    index: tuple[int, int]


def max_of(values: NDArray[np.float64], t: NDArray[np.float64], names: tuple[str, ...], what: str) -> Maximum:
    """The NaN-ignoring maximum of ``values`` (n,) or (n, m) with its time and column name.

    Ties go to the earliest time, then the lowest column; ParameterError names ``what`` if every
    sample is NaN.
    """
    v = values if values.ndim == 2 else values[:, None]
    i, j = _argmax(v, what)
    return Maximum(float(v[i, j]), float(t[i]), str(names[j]), (i, j))


def record_quotient(rec: LoadRecord) -> NDArray[np.float64]:
    """The instantaneous Q/P of a record (:func:`~railwind.criteria.derailment_quotient`),
    computed once per record (read-only)."""
    # the record's arrays are validated (from_arrays): the kernel directly
    return rec.cached(
        "derailment_quotient", lambda: _quotient(rec.P_N, rec.Q_N, rec.P_s_N, MIN_LOAD_FRACTION)
    )


def record_offload(rec: LoadRecord) -> NDArray[np.float64]:
    """The offload factor of a record (:func:`~railwind.criteria.offload_factor`), computed
    once per record (read-only): the summary and EN 14363 take its maximum."""
    return rec.cached("offload_factor", lambda: (rec.P_s_N - rec.P_N) / rec.P_s_N)
