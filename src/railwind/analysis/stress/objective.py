"""One gusted run and its worst index: the objective every optimiser maximises.

The run options are the fields of :class:`railwind.options.RunOptions` (one source of truth: an
unknown name is a ``TypeError`` naming the closest valid one, a bad value a ``ParameterError``).
The stress analysis sets ``seed``, ``wind_series`` and ``on_divergence`` itself.

The *worst index* of a run for a limit set is ``0.8 max_c(value_c / limit_c)`` over the set's
criteria (``0.8 (1 - min_relative_margin)``): for the paper's set (Q/P, offload, D, each
against 0.8) it is the largest of the three maxima, and for every set it reaches 0.8 exactly
when a limit is reached. A run that derails, overturns or diverges scores at least 1.0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from railwind.analysis.stress.gusts import Gust, gust_wind_series
from railwind.errors import ParameterError, check_choice

__all__ = [
    "DEFAULT_OPTIONS",
    "FAILED_INDEX",
    "evaluate_gusts",
    "resolve_options",
    "result_record",
    "run_gusts",
    "worst_index",
]

#: The default stress scenario (docs/stress.md): the paper's curve (R = 6250 m, cant 0.0873 rad,
#: simulate's defaults) at 100 km/h, a steady 7 m/s mean wind at 90 deg, low irregularities,
#: a 250 m statistics window (long enough for a gust within 150 m of its opening to decay).
#: No stochastic turbulence: as in EN 14067-6, the Chinese-hat gust stands for the turbulence
#: peak; with the seed's turbulence on, whether 0.8 is within reach at all is decided by the seed
#: rather than the search on about a fifth of the seeds (docs/stress.md, "Calibration").
DEFAULT_OPTIONS: dict[str, Any] = {
    "speed_kmh": 100.0,
    "wind_speed_ms": 7.0,
    "wind_angle_deg": 90.0,
    "turbulence": False,
    "eval_length_m": 250.0,
}
FAILED_INDEX = 1.0
_FAILED = ("overturned", "derailed", "diverged")
_HEADLINE = ("max_derailment_quotient", "max_offload_factor", "max_overturn_factor")


def resolve_options(options: Mapping[str, Any] | None = None, *, defaults: bool = True) -> dict[str, Any]:
    """The stress scenario's run options: :data:`DEFAULT_OPTIONS` updated by ``options``.

    Keys and values are those of :class:`railwind.options.RunOptions` (validated there); the
    result keeps only the options given or defaulted here, so the reproduction command stays short.

    Raises
    ------
    TypeError
        A key that is no run option (names the closest valid one).
    ParameterError
        A bad value, or ``seed`` (the analysis sets it: give seeds with ``seeds=``).
    """
    from railwind.options import build

    given = dict(options or {})
    if "seed" in given:
        raise ParameterError("run option 'seed' is set by the stress analysis; give seeds with seeds=")
    out = {**(DEFAULT_OPTIONS if defaults else {}), **given}
    build(None, out, where="simulate")  # validates names and values
    return out


def option(options: Mapping[str, Any], name: str) -> Any:
    """A run option's value, or its :class:`~railwind.options.RunOptions` default."""
    from railwind.options import default

    return options[name] if name in options else default(name)


def worst_index(result, limit_set: str = "paper") -> float:
    """Worst index of a run for ``limit_set`` (module docstring)."""
    from railwind import criteria

    check_choice("limit_set", limit_set, tuple(criteria.LIMIT_SETS))
    s = result.summary
    failed = s["outcome"] in _FAILED
    if limit_set == "paper" or failed or result.t_s.size < 2:
        vals = [s.get(k) for k in _HEADLINE]
        idx = max((v for v in vals if v is not None), default=FAILED_INDEX)
        if limit_set != "paper" and not failed:
            return float(idx)
    else:
        rec = result.load_record()
        crit = criteria.LIMIT_SETS[limit_set].evaluate(rec)
        idx = 0.8 * max(1.0 - c["relative_margin"] for c in crit.values())
    return float(max(idx, FAILED_INDEX) if failed else idx)


def run_gusts(
    options: Mapping[str, Any],
    seed: int,
    gusts: Sequence[Gust] = (),
    *,
    turbulence_index: int = 0,
    **extra: Any,
):
    """``railwind.simulate(**options, seed=seed)`` with the gusts on the seed's turbulence.

    ``extra`` goes to simulate too (e.g. ``record_state=True`` for a recording).
    """
    from railwind.simulation import simulate

    opts = resolve_options(options, defaults=False)
    wind = gust_wind_series(
        gusts,
        wind_speed_ms=option(opts, "wind_speed_ms"),
        wind_angle_deg=option(opts, "wind_angle_deg"),
        speed_kmh=option(opts, "speed_kmh"),
        seed=seed,
        turbulence=bool(option(opts, "turbulence")),
        turbulence_index=turbulence_index,
    )
    kw = {"record_state": False, **extra}
    return simulate(**opts, seed=int(seed), wind_series=wind, on_divergence="report", **kw)


def evaluate_gusts(
    options: Mapping[str, Any],
    seed: int,
    gusts: Sequence[Gust] = (),
    *,
    turbulence_index: int = 0,
    limit_set: str = "paper",
) -> dict[str, Any]:
    """Worst index and headline maxima of one gusted run (JSON-serialisable)."""
    return result_record(run_gusts(options, seed, gusts, turbulence_index=turbulence_index), limit_set)


def result_record(result, limit_set: str = "paper") -> dict[str, Any]:
    """A run's worst index, outcome and headline maxima (JSON-serialisable)."""
    s = result.summary
    out = {"index": worst_index(result, limit_set), "outcome": s["outcome"]}
    for k in _HEADLINE:
        v = s.get(k)
        out[k] = None if v is None or not math.isfinite(v) else float(v)
    return out
