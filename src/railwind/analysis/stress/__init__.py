"""Stress testing: the worst Chinese-hat gusts within a budget, found by search.

For a constant-speed run of :func:`railwind.simulate` (any of its run options), the search is
over 1-2 gusts (:class:`Gust`: position after a route feature, amplitude, rise time, duration,
direction offset) within a :class:`GustBudget` (peak and integral), with the rails and the
turbulence of each seed held fixed (common random numbers). Optimisers (CMA-ES from ``cma``,
random search, a grid over the gust position) get the same number of simulations; the objective
is the run's worst index for a limit set, reported against the same seed's no-gust run.

>>> from railwind.analysis.stress import run_stress, GustSpace, GustBudget
>>> res = run_stress({"speed_kmh": 100.0}, optimizers=("cma", "random"), evaluations=48,
...                  seeds=range(20), out="out/stress")  # doctest: +SKIP
>>> res.table  # doctest: +SKIP
>>> res.worst["reproduce"]  # the railwind simulate command of the worst case  # doctest: +SKIP

The default scenario is in :data:`DEFAULT_OPTIONS` and ``docs/stress.md``. Nothing here imports
:mod:`railwind.envs`.
"""

from __future__ import annotations

from railwind.analysis.stress.differential import DifferentialResult, run_differential
from railwind.analysis.stress.gusts import (
    FEATURES,
    Gust,
    GustBudget,
    GustSpace,
    gust_wind_series,
    gusts_from_specs,
    hat,
)
from railwind.analysis.stress.objective import DEFAULT_OPTIONS, evaluate_gusts, run_gusts, worst_index
from railwind.analysis.stress.report import reproduce_command
from railwind.analysis.stress.run import StressResult, run_stress
from railwind.analysis.stress.search import OPTIMIZERS, maximize

__all__ = [
    "DEFAULT_OPTIONS",
    "DifferentialResult",
    "FEATURES",
    "Gust",
    "GustBudget",
    "GustSpace",
    "OPTIMIZERS",
    "StressResult",
    "evaluate_gusts",
    "gust_wind_series",
    "gusts_from_specs",
    "hat",
    "maximize",
    "reproduce_command",
    "run_differential",
    "run_gusts",
    "run_stress",
    "worst_index",
]
