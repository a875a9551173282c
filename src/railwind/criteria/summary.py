"""The headline running-safety statistics of one run (spec §14.11)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from railwind.criteria import _kernels
from railwind.criteria.indices import MIN_LOAD_FRACTION, _overturn
from railwind.criteria.limits import LIMIT
from railwind.criteria.record import LoadRecord, Maximum, max_of, record_offload, record_quotient
from railwind.criteria.windows import JNR_WINDOW_S, derailment_quotient_moving_average, window_samples
from railwind.errors import ParameterError, check_range
from railwind.physics import dofs

__all__ = ["headline", "summarize", "summarize_record"]


def headline(rec: LoadRecord) -> dict[str, Any]:
    """The §14.11 maxima of a record, with their location and time (computed once per record,
    :meth:`~railwind.criteria.LoadRecord.cached`; a new dict each call)."""
    return dict(rec.cached("headline", lambda: _headline(rec)))


def _headline(rec: LoadRecord) -> dict[str, Any]:
    qp = record_quotient(rec)
    if rec.t_s.size < window_samples(JNR_WINDOW_S, rec.dt_s):
        raise ParameterError(
            f"the statistics window {list(rec.window_s)} s has {rec.t_s.size} samples, fewer "
            f"than the {JNR_WINDOW_S} s Q/P averaging window at dt_s={rec.dt_s:g} s"
        )
    qp_avg = derailment_quotient_moving_average(qp, rec.dt_s)
    D_ws, D_bg, D_vh = (_overturn(rec.P_N, level) for level in ("wheelset", "bogie", "vehicle"))
    out: dict[str, Any] = {}

    def put(key: str, m: Maximum) -> None:
        out[key] = m.value
        out[f"{key}_wheel"] = m.where
        out[f"{key}_time_s"] = m.time_s

    put(
        "max_derailment_quotient",
        max_of(qp_avg, rec.t_s, dofs.WHEEL_NAMES, "the 0.05 s moving average of Q/P"),
    )
    put("max_derailment_quotient_instant", max_of(qp, rec.t_s, dofs.WHEEL_NAMES, "Q/P"))
    put(
        "max_offload_factor",
        max_of(record_offload(rec), rec.t_s, dofs.WHEEL_NAMES, "the offload"),
    )
    m = max_of(np.abs(D_ws), rec.t_s, dofs.WHEELSETS, "the wheelset overturn factor")
    put("max_overturn_factor", m)
    out["max_overturn_factor_signed"] = float(D_ws[m.index])
    put(
        "max_overturn_factor_bogie",
        max_of(np.abs(D_bg), rec.t_s, dofs.BOGIES, "the bogie overturn factor"),
    )
    put(
        "max_overturn_factor_vehicle",
        max_of(np.abs(D_vh), rec.t_s, (dofs.CAR,), "the vehicle overturn factor"),
    )
    return out


def summarize(
    t_s: ArrayLike,
    P_N: ArrayLike,
    Q_N: ArrayLike,
    P_s_N: float,
    *,
    flange_N: ArrayLike | None = None,
    window_start_s: float,
    dt_s: float,
    limit: float = LIMIT,
    window_end_s: float | None = None,
) -> dict[str, Any]:
    """Headline running-safety statistics of one run (spec §14.11).

    Parameters
    ----------
    t_s : array_like, shape (n,)
        Sample times [s], increasing at the constant step ``dt_s``.
    P_N, Q_N : array_like, shape (n, 8)
        Wheel vertical loads and lateral forces (track frame, +y outer) [N].
    P_s_N : float
        Static wheel load [N].
    window_start_s : float
        Start of the statistics window [s] (after the irregularity and wind ramps).
    dt_s : float
        Sample step [s].
    flange_N : array_like, shape (n, 8), optional
        Flange forces [N]; a wheel is in flange contact where it is non-zero.
    limit : float, default :data:`~railwind.criteria.LIMIT` (0.8)
        Limit of the three headline indices [-]; ``safe`` means all three maxima are below it.
    window_end_s : float, optional
        End of the window [s]; default the last sample.

    Returns
    -------
    dict
        JSON-serialisable (plain float / str / bool / None / list):

        * ``max_derailment_quotient``: max over window and wheels of the trailing 0.05 s moving
          average of Q/P (flagged samples excluded from each window; the averaging uses only
          samples inside the window, so the first 0.05 s of the window yields no average);
        * ``max_derailment_quotient_instant``: max of the instantaneous Q/P;
        * ``max_offload_factor``: max over time and wheels of (P_s - P)/P_s;
        * ``max_overturn_factor``: max over time and wheelsets of |D|;
          ``max_overturn_factor_signed``: the signed D there;
        * ``max_overturn_factor_bogie``, ``max_overturn_factor_vehicle``: the same for
          bogie and vehicle D;
        * for each maximum ``<key>_wheel`` (wheel name from ``dofs.WHEEL_NAMES``, or wheelset,
          bogie or car name) and ``<key>_time_s`` (sample time; for the moving average the end
          of its window). Ties go to the earliest time, then the lowest index;
        * ``lifted_fraction``: fraction of samples with at least one wheel below 0.05 P_s;
        * ``invalid_fraction``: fraction of samples with a NaN force on any wheel;
        * ``flange_contact_fraction``: fraction of samples with at least one wheel in flange
          contact (None if ``flange_N`` is not given);
        * ``safe``: all three headline maxima < ``limit``; ``limit``;
        * ``window_s``: [first, last] sample time of the window; ``n_samples``;
          ``qp_window_s``: the averaging window actually used (samples x dt).

    Raises
    ------
    ParameterError
        Bad shapes or time axis, an empty window, a window shorter than 0.05 s, or an index
        that is NaN at every sample (e.g. every wheel flagged lifted throughout).

    References
    ----------
    Paper eqs. (29)-(32); spec §8 and §14.11.
    """
    lim = check_range("limit", limit, 0.0, None)
    rec = LoadRecord.from_arrays(
        t_s,
        P_N,
        Q_N,
        P_s_N,
        window_start_s=window_start_s,
        dt_s=dt_s,
        window_end_s=window_end_s,
        flange_N=flange_N,
    )
    return summarize_record(rec, limit=lim)


def summarize_record(rec: LoadRecord, *, limit: float = LIMIT) -> dict[str, Any]:
    """:func:`summarize` of a record already cut to its window (the same dict)."""
    lim = check_range("limit", limit, 0.0, None)
    out = headline(rec)
    n = rec.t_s.size
    # samples with a lifted wheel, with a NaN force, in flange contact: one compiled pass
    F = np.empty((0, dofs.N_WHEELS)) if rec.flange_N is None else rec.flange_N
    lifted, invalid, flange = _kernels.sample_fractions(rec.P_N, rec.Q_N, F, MIN_LOAD_FRACTION * rec.P_s_N)
    out["lifted_fraction"] = lifted / n
    out["invalid_fraction"] = invalid / n
    out["flange_contact_fraction"] = None if rec.flange_N is None else flange / n
    out["safe"] = bool(
        out["max_derailment_quotient"] < lim
        and out["max_offload_factor"] < lim
        and out["max_overturn_factor"] < lim
    )
    out["limit"] = lim
    out["window_s"] = [rec.window_s[0], rec.window_s[1]]
    out["n_samples"] = int(n)
    out["qp_window_s"] = float(window_samples(JNR_WINDOW_S, rec.dt_s) * rec.dt_s)
    return out
