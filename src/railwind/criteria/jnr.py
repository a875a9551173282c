"""The Japanese Q/P criterion: 0.8 for exceedances of >= 0.05 s, 0.04/t for shorter peaks.

Every run of instantaneous Q/P above 0.8 is an exceedance of duration t = (number of samples) x dt;
it passes if its peak is <= 0.8 for t >= 0.05 s and <= 0.04/t for t < 0.05 s. The reported
criterion is the exceedance of smallest margin (or the plain Q/P maximum against 0.8 if there is
none). Exceedances touching the window edges have unknown duration and are judged at 0.8.
Flagged (lifted) samples break an exceedance; lifting is judged by the offload.

References
----------
.. [1] Ishida, H., Miyamoto, T. et al., running-safety (derailment coefficient) criteria of the
   Japanese National Railways / RTRI: Q/P <= 0.8 for durations >= 0.05 s, 0.04/t for shorter t.
.. [2] railwind physics specification, ``spec/model.md`` §8.1.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from railwind.criteria.limits import LIMIT, Criterion, LimitSet, register_limit_set
from railwind.criteria.record import LoadRecord, Maximum, max_of, record_quotient
from railwind.criteria.windows import JNR_WINDOW_S, exceedance_intervals
from railwind.errors import ParameterError
from railwind.physics import dofs

__all__ = ["JNR_ALLOWANCE_S", "JNR", "jnr_allowed_quotient"]

#: Japanese short-duration allowance: a peak lasting t < 0.05 s may reach 0.04 / t [s].
JNR_ALLOWANCE_S: float = 0.04

_DESCRIPTION = "Q/P <= 0.8 sustained >= 0.05 s; a peak of duration t < 0.05 s may reach 0.04/t"


def jnr_allowed_quotient(duration_s: ArrayLike) -> NDArray[np.float64]:
    """Japanese Q/P limit for an exceedance lasting ``duration_s``.

    Parameters
    ----------
    duration_s : float or array_like
        Duration of the Q/P peak [s], > 0.

    Returns
    -------
    numpy.ndarray
        0.8 for durations >= 0.05 s, 0.04 / t for shorter t (continuous at 0.05 s) [-].

    References
    ----------
    JNR/RTRI derailment-coefficient criterion (Ishida, Miyamoto); spec §8.1.
    """
    t = np.asarray(duration_s, dtype=float)
    if not np.all(t > 0.0):
        raise ParameterError(f"duration_s must be > 0 s, got {duration_s!r}")
    return np.where(t >= JNR_WINDOW_S, LIMIT, JNR_ALLOWANCE_S / t)


def evaluate(rec: LoadRecord) -> dict[str, dict[str, Any]]:
    """Japanese Q/P criterion with the duration allowance 0.04/t for peaks shorter than 0.05 s."""
    qp = record_quotient(rec)
    n = rec.t_s.size
    runs = exceedance_intervals(qp, LIMIT)
    if not runs:
        m = max_of(qp, rec.t_s, dofs.WHEEL_NAMES, "Q/P")
        return {
            "derailment_quotient_duration": Criterion.at(
                m, LIMIT, strict=False, description=_DESCRIPTION
            ).as_dict()
        }
    best: dict[str, Any] | None = None
    for col, start, stop in runs:
        # A run cut by the window edge has an unknown duration: judge it at 0.8 (conservative).
        truncated = start == 0 or stop == n
        duration = (stop - start) * rec.dt_s
        allowed = LIMIT if truncated else float(jnr_allowed_quotient(duration))
        i = start + int(np.argmax(qp[start:stop, col]))
        m = Maximum(float(qp[i, col]), float(rec.t_s[i]), dofs.WHEEL_NAMES[col], (i, col))
        c = Criterion.at(m, allowed, strict=False, description=_DESCRIPTION).as_dict()
        c["duration_s"] = float(duration)
        c["truncated"] = bool(truncated)
        if best is None or c["margin"] < best["margin"]:
            best = c
    assert best is not None
    best["n_exceedances"] = len(runs)
    return {"derailment_quotient_duration": best}


JNR = register_limit_set(
    LimitSet(
        name="jnr",
        title="Japanese Q/P criterion: 0.8 for >= 0.05 s, 0.04/t for shorter peaks",
        references=(
            "JNR/RTRI derailment-coefficient criterion (Ishida, Miyamoto)",
            "spec/model.md §8.1",
        ),
        criteria=("derailment_quotient_duration",),
        needs_speed=False,
        evaluate=evaluate,
    )
)
