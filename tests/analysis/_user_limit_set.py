"""A limit set as a user writes it in a module of their own (importable by sweep workers)."""

from __future__ import annotations

from railwind import criteria
from railwind.criteria.record import max_of
from railwind.physics import dofs


def evaluate(rec):
    """Instantaneous offload <= 0.5 (a stricter, made-up rule)."""
    m = max_of(criteria.offload_factor(rec.P_N, rec.P_s_N), rec.t_s, dofs.WHEEL_NAMES, "the offload")
    return {"offload": criteria.Criterion.at(m, 0.5, strict=False, description="offload").as_dict()}


USER = criteria.LimitSet(
    name="user_offload",
    title="offload <= 0.5",
    references=("a test",),
    criteria=("offload",),
    needs_speed=False,
    evaluate=evaluate,
)
