"""EN 14067-6:2018 cross-wind limit set: mean wheel unloading per bogie side dQ/Q0 <= 0.9.

For each bogie and side, dQ/Q0 = 1 - (P_front + P_rear)/(2 P_s); the value is the maximum over
time and over the four bogie sides. Simplifications: both sides are evaluated (covers both wind
directions, spec §14.7); the standard's gust scenario, filtering and averaging rules are not
applied: the value is the maximum of the record.

References
----------
.. [1] EN 14067-6:2018, Railway applications - Aerodynamics - Part 6: Requirements and test
   procedures for cross wind assessment (wheel unloading criterion).
.. [2] railwind physics specification, ``spec/model.md`` §8.4.
"""

from __future__ import annotations

from typing import Any

from railwind.criteria.indices import _SIDES, _bogie_sides
from railwind.criteria.limits import Criterion, LimitSet, register_limit_set
from railwind.criteria.record import LoadRecord, max_of
from railwind.physics import dofs

__all__ = ["EN14067_DQ_LIMIT", "EN14067"]

#: EN 14067-6 cross-wind wheel unloading limit dQ/Q0 (mean per running-gear side) [-].
EN14067_DQ_LIMIT: float = 0.9

_BOGIE_SIDE_NAMES: tuple[str, ...] = tuple(f"{b}{s}" for b in dofs.BOGIES for s in _SIDES)


def evaluate(rec: LoadRecord) -> dict[str, dict[str, Any]]:
    """EN 14067-6:2018 wheel unloading, mean per bogie side, <= 0.9."""
    u = _bogie_sides(rec.P_N, rec.P_s_N).reshape(rec.t_s.size, -1)
    m = max_of(u, rec.t_s, _BOGIE_SIDE_NAMES, "the bogie-side wheel unloading")
    text = "max over time and bogie sides of 1 - (P_front + P_rear)/(2 P_s)"
    return {
        "wheel_unloading_bogie_side": Criterion.at(
            m, EN14067_DQ_LIMIT, strict=False, description=text
        ).as_dict()
    }


EN14067 = register_limit_set(
    LimitSet(
        name="en14067",
        title="EN 14067-6:2018 cross wind: mean wheel unloading per bogie side dQ/Q0 <= 0.9",
        references=("EN 14067-6:2018, wheel unloading criterion", "spec/model.md §8.4"),
        criteria=("wheel_unloading_bogie_side",),
        needs_speed=False,
        evaluate=evaluate,
    )
)
