"""The paper's limit set: Q/P (0.05 s mean), offload dP/P_s and wheelset |D|, each < 0.8.

Paper eqs. (29)-(32), spec §14.11: the maximum over the statistics window and the wheels of the
trailing 0.05 s moving average of Q/P, of the offload (P_s - P)/P_s and of the wheelset |D|,
each strictly below :data:`~railwind.criteria.LIMIT`. The values are the headline maxima of
:func:`railwind.criteria.summarize`.

References
----------
.. [1] "Derailment Risk Analysis for Railway Vehicles Subjected to Wind Loads" (the seed paper),
   eqs. (29)-(32).
.. [2] railwind physics specification, ``spec/model.md`` §8.1-8.3, §14.11.
"""

from __future__ import annotations

from typing import Any

from railwind.criteria.limits import LIMIT, Criterion, LimitSet, register_limit_set
from railwind.criteria.record import LoadRecord
from railwind.criteria.summary import headline

__all__ = ["PAPER"]

#: criterion -> (headline key of :func:`~railwind.criteria.summary.headline`, description)
_CRITERIA: dict[str, tuple[str, str]] = {
    "derailment_quotient": (
        "max_derailment_quotient",
        "max of the 0.05 s moving average of Q/P (paper eq. 29, 32a)",
    ),
    "offload_factor": ("max_offload_factor", "max of (P_s - P)/P_s (paper eq. 30, 32b)"),
    "overturn_factor": ("max_overturn_factor", "max over wheelsets of |D| (paper eq. 31, 32c)"),
}


def evaluate(rec: LoadRecord) -> dict[str, dict[str, Any]]:
    """Paper eqs. (29)-(32): Q/P (0.05 s mean), dP/P_s and wheelset |D|, each < 0.8."""
    h = headline(rec)
    return {
        name: Criterion(h[key], LIMIT, True, h[f"{key}_wheel"], h[f"{key}_time_s"], text).as_dict()
        for name, (key, text) in _CRITERIA.items()
    }


PAPER = register_limit_set(
    LimitSet(
        name="paper",
        title="Paper criteria: Q/P (0.05 s mean), offload dP/P_s and overturn |D|, each < 0.8",
        references=(
            "seed paper eqs. (29)-(32)",
            "spec/model.md §8.1-8.3, §14.11",
        ),
        criteria=tuple(_CRITERIA),
        needs_speed=False,
        evaluate=evaluate,
    )
)
