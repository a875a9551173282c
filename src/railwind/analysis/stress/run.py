"""``run_stress``: the worst gust per seed and optimiser, resumable and parallel.

The work is split into tasks: one no-gust baseline per seed and one whole search per (seed,
optimiser). A search runs its N simulations in one worker (CMA-ES is sequential between
generations), and tasks run side by side on the engine (:func:`railwind.analysis.make_engine`:
this process, local processes or Dask). Each finished task is one atomically written record in
``<out>/cases/`` (:class:`railwind.analysis.ResultStore`); a killed run, resumed, computes only
the missing tasks, and since every task is deterministic the table is the same.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from railwind.analysis.stress.batch import evaluate_gusts_many
from railwind.analysis.stress.gusts import Gust, GustBudget, GustSpace
from railwind.analysis.stress.objective import evaluate_gusts, option, resolve_options
from railwind.analysis.stress.search import OPTIMIZERS, maximize
from railwind.errors import ParameterError, check_choice

__all__ = ["DEFAULT_EVALUATIONS", "StressResult", "run_stress", "space_from_dict", "task_key"]

STORE_SCHEMA = 1
LIMIT_INDEX = 0.8  # the index value at which a criterion reaches its limit
#: Simulations per seed and optimiser of the default stress scenario (docs/stress.md: with
#: :data:`~railwind.analysis.stress.DEFAULT_OPTIONS` and ``GustSpace()`` the calibrated default).
DEFAULT_EVALUATIONS = 64


def space_from_dict(d: Mapping[str, Any]) -> GustSpace:
    d = dict(d)
    d["budget"] = GustBudget(**d["budget"])
    for k in ("position_range_m", "duration_range_s", "rise_fraction_range", "direction_range_deg"):
        d[k] = tuple(d[k])
    return GustSpace(**d)


@functools.lru_cache(maxsize=1)
def _fingerprint() -> str:
    # once per process: a task's key must not change while a run is under way
    from railwind.analysis.case import code_fingerprint

    h = hashlib.sha256(code_fingerprint().encode())
    for p in sorted(Path(__file__).parent.glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def task_key(task: Mapping[str, Any]) -> str:
    """Content hash of a task, the store schema and the code [16 hex]."""
    payload = {"schema": STORE_SCHEMA, "code": _fingerprint(), "task": task}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def _opt_seed(seed: int, optimizer: str) -> int:
    # The optimiser's own seed: distinct per (seed, optimiser), fixed across runs.
    return int(np.random.SeedSequence([int(seed), OPTIMIZERS.index(optimizer)]).generate_state(1)[0] % 2**31)


def run_task(item: tuple[str, dict[str, Any]]) -> dict[str, Any]:
    """Run one ``(key, task)`` (module level: it is pickled to workers). The driver's key is
    kept, so a worker never recomputes it."""
    key, task = item
    t0 = time.perf_counter()
    opts, seed, ls = task["options"], int(task["seed"]), task["limit_set"]
    if task["kind"] == "baseline":
        rec = {"result": evaluate_gusts(opts, seed, (), limit_set=ls)}
    else:
        space = space_from_dict(task["space"])
        v = float(option(opts, "speed_kmh")) / 3.6
        runs: list[dict[str, Any]] = []

        def f(xs: np.ndarray) -> list[float]:
            # one batched kernel call per generation / batch (evaluate_gusts' bits per point)
            decoded = [space.decode(x, v) for x in xs]
            recs = evaluate_gusts_many(
                opts, seed, [g for g, _ in decoded], turbulence_indices=[k for _, k in decoded], limit_set=ls
            )
            for x, (gusts, k), r in zip(xs, decoded, recs, strict=True):
                runs.append(
                    {
                        "x": [float(a) for a in x],
                        "turbulence_index": k,
                        "gusts": [g.to_dict() for g in gusts],
                        **r,
                    }
                )
            return [r["index"] for r in recs]

        maximize(
            f,
            space.dim,
            task["optimizer"],
            task["evaluations"],
            _opt_seed(seed, task["optimizer"]),
            default=space.default_point(),
            position_axes=[5 * i for i in range(space.n_gusts)],
            batched=True,
        )
        rec = {"history": runs}
    return {
        "key": key,
        "task": task,
        **rec,
        "meta": {"elapsed_s": time.perf_counter() - t0, "pid": os.getpid()},
    }


@dataclass
class StressResult:
    """What :func:`run_stress` produced.

    Attributes
    ----------
    runs : pandas.DataFrame
        One row per (seed, optimiser): ``baseline_index``, ``best_index``, ``gain`` (best minus
        baseline), ``reached_limit`` (best >= 0.8), ``evaluations``, ``best_evaluation`` (when
        the best was found, 1-based), ``best_outcome``, ``gusts`` (``--gust`` texts, ``;``),
        ``turbulence_index``.
    table : pandas.DataFrame
        Per seed: ``baseline_index`` and ``<optimiser>_best_index`` / ``_evaluations``.
    summary : dict
        Per optimiser the mean best index, mean gain, share of seeds reaching 0.8; per pair of
        optimisers the paired mean difference with its 95 % t interval.
    worst : dict
        The worst case over all seeds and optimisers: seed, gusts, indices, the
        ``railwind simulate`` command that reproduces it.
    histories : dict
        ``(seed, optimiser) -> list`` of evaluation records (x, gusts, index, outcome, maxima).
    """

    runs: Any
    table: Any
    summary: dict
    worst: dict
    histories: dict
    out: Path | None
    n_computed: int
    wall_s: float
    files: list[Path] = field(default_factory=list)

    def best_index(self, seed: int, optimizer: str) -> float:
        r = self.runs
        return float(r[(r["seed"] == seed) & (r["optimizer"] == optimizer)]["best_index"].iloc[0])


def _check_seeds(seeds: Sequence[int] | int) -> tuple[int, ...]:
    seeds = (seeds,) if isinstance(seeds, (int, np.integer, str)) else tuple(seeds)
    if not seeds:
        raise ParameterError("seeds must not be empty")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ParameterError(f"seeds: {s!r} is not a non-negative integer")
    return tuple(dict.fromkeys(int(s) for s in seeds))


def make_tasks(
    options: Mapping[str, Any],
    optimizers: Sequence[str],
    evaluations: int,
    seeds: Sequence[int],
    space: GustSpace,
    limit_set: str,
) -> list[dict[str, Any]]:
    """The baseline and search tasks (validated)."""
    from railwind import criteria

    optimizers = (optimizers,) if isinstance(optimizers, str) else tuple(optimizers)
    if not optimizers:
        raise ParameterError("optimizers must not be empty")
    for o in optimizers:
        check_choice("optimizer", o, OPTIMIZERS)
    if isinstance(evaluations, bool) or not isinstance(evaluations, (int, np.integer)) or evaluations < 1:
        raise ParameterError(f"evaluations={evaluations!r} must be an integer >= 1")
    if not isinstance(space, GustSpace):
        raise ParameterError(f"space={space!r} must be a GustSpace")
    check_choice("limit_set", limit_set, tuple(criteria.LIMIT_SETS))
    opts = resolve_options(options)
    if space.turbulence_seeds > 1 and not option(opts, "turbulence"):
        raise ParameterError(
            f"turbulence_seeds={space.turbulence_seeds} searches turbulence realisations, but the run "
            "has turbulence=False (the default stress scenario): set turbulence=True"
        )
    base = {"options": opts, "limit_set": limit_set}
    tasks = []
    for s in _check_seeds(seeds):
        tasks.append({**base, "kind": "baseline", "seed": s})
        for o in dict.fromkeys(optimizers):
            tasks.append(
                {
                    **base,
                    "kind": "search",
                    "seed": s,
                    "optimizer": o,
                    "evaluations": int(evaluations),
                    "space": asdict(space),
                }
            )
    # JSON round trip: the stored task equals the submitted one (tuples become lists)
    return json.loads(json.dumps(tasks))


def _execute(tasks, store, engine, progress) -> tuple[dict[str, dict[str, Any]], int]:
    from railwind.analysis.progress import Progress

    keys = [task_key(t) for t in tasks]
    have = store.keys()
    todo = [(k, t) for k, t in zip(keys, tasks, strict=True) if k not in have]
    bar = Progress(len(tasks), len(tasks) - len(todo), desc="stress", enabled=progress)
    try:
        # searches first: they are N times longer than the baselines
        order = sorted(todo, key=lambda kt: kt[1]["kind"] != "search")
        for _, rec in engine.map_unordered(run_task, order):
            store.put(rec)
            bar.update()
    finally:
        bar.close()
    return {k: store.get(k) for k in keys}, len(todo)


def run_stress(
    options: Mapping[str, Any] | None = None,
    *,
    optimizers: Sequence[str] | str = ("cma",),
    evaluations: int = DEFAULT_EVALUATIONS,
    seeds: Sequence[int] | int = (0,),
    space: GustSpace | None = None,
    limit_set: str = "paper",
    out: str | os.PathLike | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    engine=None,
    progress: bool = True,
    plots: bool = True,
    record: bool = True,
) -> StressResult:
    """Search the worst gusts within the budget, per seed and optimiser.

    Parameters
    ----------
    options : mapping, optional
        Run options of :func:`railwind.simulate` (``speed_kmh``, ``wind_speed_ms``,
        ``preset``, ...), on top of the default stress scenario
        (:data:`railwind.analysis.stress.DEFAULT_OPTIONS`). ``seed`` is not an option: the seeds
        are ``seeds``.
    optimizers : str or sequence of {"cma", "random", "grid"}
        Each runs ``evaluations`` simulations per seed.
    evaluations : int
        Simulations per (seed, optimiser), >= 1 (the baseline is one more per seed).
    seeds : int or sequence of int
        Seeds of rails and turbulence (common random numbers: the search is over the gust).
    space : GustSpace, optional
        Gusts, budget and ranges (default :class:`GustSpace`).
    limit_set : str
        The limit set whose worst index is maximised (``railwind.criteria.LIMIT_SETS``).
    out : path, optional
        Output folder: ``cases/`` (the resumable store), ``stress_runs.csv``,
        ``stress_table.csv``, ``stress_summary.json``, ``worst_gust.json``, ``worst_wind.csv``,
        ``figures/stress_convergence.png``, ``worst.rrd``. None: a temporary folder, nothing kept.
    workers, scheduler, dask_local, engine
        Where tasks run, as in :func:`railwind.analysis.run_sweep`.
    progress, plots, record
        Progress lines; the convergence figure; the rerun recording of the worst case (needs
        the ``viz`` extra; skipped with a note without it).

    Returns
    -------
    StressResult

    Raises
    ------
    ParameterError
        An unknown optimiser, a budget <= 0 (from :class:`GustBudget`), bad seeds or evaluations.
    TypeError
        An option that :func:`railwind.simulate` does not take.
    """
    import tempfile

    from railwind.analysis.engine import make_engine
    from railwind.analysis.store import ResultStore
    from railwind.analysis.stress.report import summarize, write_outputs

    t0 = time.perf_counter()
    space = GustSpace() if space is None else space
    tasks = make_tasks(options, optimizers, evaluations, seeds, space, limit_set)
    tmp = tempfile.TemporaryDirectory(prefix="railwind-stress-") if out is None else None
    out_p = Path(tmp.name if tmp else out)
    own = engine is None
    eng = engine if engine is not None else make_engine(workers, scheduler, dask_local)
    try:
        out_p.mkdir(parents=True, exist_ok=True)
        records, n_new = _execute(tasks, ResultStore(out_p), eng, progress)
        runs, table, summary, worst, histories = summarize(tasks, records)
        files = (
            []
            if tmp
            else write_outputs(
                out_p, tasks, runs, table, summary, worst, histories, plots=plots, record=record
            )
        )
    finally:
        if own:
            eng.close()
        if tmp:
            tmp.cleanup()
    return StressResult(
        runs=runs,
        table=table,
        summary=summary,
        worst=worst,
        histories=histories,
        out=None if tmp else out_p,
        n_computed=n_new,
        wall_s=time.perf_counter() - t0,
        files=files,
    )


def gusts_of(run: Mapping[str, Any]) -> tuple[Gust, ...]:
    """The gusts of an evaluation record."""
    return tuple(Gust(**g) for g in run["gusts"])
