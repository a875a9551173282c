"""Many gusted runs of one seed in one batched kernel call, with the bits of :func:`evaluate_gusts`.

The gusted runs of a seed differ only in their wind: the rails, the vehicle, the start state
and the step are the seed's. So a CMA-ES generation or a batch of random points is one
:class:`railwind.physics.batched.BatchSimulator` call: the run is set up once by
:func:`railwind.simulation.prepare_simulation` (track, equilibrium, step check), copied per gust
set with its own wind (:meth:`~railwind.simulation.PreparedRun.with_wind_series`,
:func:`railwind.analysis.stress.gust_wind_series`), and the lanes are integrated together.
The batched kernel gives every lane the bits of the scalar one, and each lane is summarised by
:meth:`~railwind.simulation.PreparedRun.finish`, :func:`railwind.simulate`'s own code, so
:func:`evaluate_gusts_many` returns exactly what :func:`evaluate_gusts` returns for each gust set
(a test compares them record by record, a derailing run included).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from railwind.analysis.stress.gusts import Gust, gust_wind_series
from railwind.analysis.stress.objective import resolve_options, result_record
from railwind.physics.batched import BatchSimulator, W
from railwind.simulation import PreparedRun, prepare_simulation

__all__ = ["BATCH_LANES", "evaluate_gusts_many"]

#: Lanes per kernel call: one block of the batched kernel. Each lane keeps its wheel records
#: (about 8 MB for the default 250 m window), so a call's memory stays near 260 MB.
BATCH_LANES = W


def _prepare(options: Mapping[str, Any], seed: int) -> PreparedRun:
    """The seed's run as :func:`railwind.simulate` sets it up (rails, start state, switches)."""
    opts = {**resolve_options(options, defaults=False), "seed": int(seed)}
    return prepare_simulation(**opts, on_divergence="report", record_state=False)


def _run_lanes(base: PreparedRun, seed: int, gust_sets, turbulence_indices) -> list:
    """One BatchSimulator call for up to :data:`BATCH_LANES` gust sets; their results."""
    opts = base.options
    runs = []
    for gusts, k in zip(gust_sets, turbulence_indices, strict=True):
        wind = gust_wind_series(
            gusts,
            wind_speed_ms=opts.wind_speed_ms,
            wind_angle_deg=opts.wind_angle_deg,
            speed_kmh=opts.speed_kmh,
            seed=seed,
            turbulence=bool(opts.turbulence),
            turbulence_index=int(k),
        )
        runs.append(base.with_wind_series(wind))
    chunks = BatchSimulator([r.sim for r in runs], threads=1).advance(
        base.n_steps, base.speed_ms, base.kappa_1m, base.cant_rad, record_state=False
    )
    return [r.finish(c) for r, c in zip(runs, chunks, strict=True)]


def evaluate_gusts_many(
    options: Mapping[str, Any],
    seed: int,
    gust_sets: Sequence[Sequence[Gust]],
    *,
    turbulence_indices: Sequence[int] | None = None,
    limit_set: str = "paper",
) -> list[dict[str, Any]]:
    """:func:`~railwind.analysis.stress.evaluate_gusts` for many gust sets of one seed, batched.

    Parameters
    ----------
    options : mapping
        Run options (:class:`railwind.options.RunOptions` fields, ``seed`` excluded).
    seed : int
        The seed of rails and turbulence, common to every gust set.
    gust_sets : sequence of sequence of Gust
        One gust set per run (an empty one is the no-gust baseline).
    turbulence_indices : sequence of int, optional
        The turbulence realisation of each run (default 0: the seed's own).
    limit_set : str
        Limit set of the worst index.

    Returns
    -------
    list of dict
        Per gust set, in order, the record :func:`evaluate_gusts` returns (bit for bit).
    """
    gust_sets = [tuple(g) for g in gust_sets]
    ks = [0] * len(gust_sets) if turbulence_indices is None else [int(k) for k in turbulence_indices]
    if len(ks) != len(gust_sets):
        from railwind.errors import ParameterError

        raise ParameterError(f"turbulence_indices has {len(ks)} entries for {len(gust_sets)} gust sets")
    if not gust_sets:
        return []
    base = _prepare(options, seed)
    out: list[dict[str, Any]] = []
    for i in range(0, len(gust_sets), BATCH_LANES):
        results = _run_lanes(base, seed, gust_sets[i : i + BATCH_LANES], ks[i : i + BATCH_LANES])
        out += [result_record(r, limit_set) for r in results]
    return out
