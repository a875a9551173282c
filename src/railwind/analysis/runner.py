"""Run a list of cases through an engine and the store: compute what is missing, keep the rest.

This is the one place where results are written, always by the driving process, in the order
they arrive; callers read the records back in their own (deterministic) order.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from railwind.analysis.batch import check_batch_size, plan_batches
from railwind.analysis.case import Case, code_fingerprint, run_case
from railwind.analysis.engine import Engine, make_engine
from railwind.analysis.progress import Progress
from railwind.analysis.store import ResultStore
from railwind.analysis.tables import write_toml
from railwind.criteria import LimitSet, adopt_limit_sets, external_limit_sets
from railwind.errors import ParameterError


class CaseFailed(RuntimeError):
    """A case raised an unexpected error; the finished cases stay in the store."""


def _task(args: tuple[Case, str | None, bool, tuple[LimitSet, ...]]) -> dict[str, Any]:
    case, rrd_path, unsafe_only, limit_sets = args
    adopt_limit_sets(limit_sets)  # the driver's registered sets: same columns and keys here
    try:
        return run_case(case, rrd_path=rrd_path, rrd_unsafe_only=unsafe_only)
    except ParameterError as exc:  # name the case: the worker's traceback is not shown
        raise ParameterError(f"case {case.label()}: {exc}") from None


def _batch_task(
    args: tuple[list[Case], list[str | None], bool, tuple[LimitSet, ...]],
) -> list[dict[str, Any]]:
    from railwind.analysis.batch import run_batch

    cases, rrd_paths, unsafe_only, limit_sets = args
    adopt_limit_sets(limit_sets)
    # one thread: the engine's processes are the parallelism (setup and criteria included)
    return run_batch(cases, threads=1, rrd_paths=rrd_paths, rrd_unsafe_only=unsafe_only)


def execute(
    cases: list[Case],
    store: ResultStore,
    engine: Engine,
    *,
    progress: Progress | None = None,
    rrd_dir: str | os.PathLike | None = None,
    rrd_unsafe_only: bool = False,
    batch_size: int | None = None,
) -> list[dict[str, Any]]:
    """Records of ``cases`` (in their order), computing only those not in ``store``.

    Records of cases that could not be set up (outcome ``error``) are returned but not stored.

    Parameters
    ----------
    cases : list of Case
        Distinct cases (duplicates are computed once).
    store : ResultStore
        Where finished cases live.
    engine : Engine
        Where missing cases run.
    progress : Progress, optional
        Updated once per stored case.
    rrd_dir : path, optional
        Record each computed case to ``<rrd_dir>/<case label>.rrd``.
    rrd_unsafe_only : bool
        Record only unsafe cases.
    batch_size : int, optional
        Run cases of the same length together through the batched kernel, at most this many
        per task (:mod:`railwind.analysis.batch`; the same records); None or 1: one case per
        task.

    Raises
    ------
    ParameterError
        A case was rejected by the simulator (e.g. a time step too large for its speed); the
        message names the case.
    CaseFailed
        Any other error of a case.
    """
    keys = [c.key() for c in cases]
    have = store.keys()
    todo: dict[str, Case] = {}
    for k, c in zip(keys, cases, strict=True):
        if k not in have and k not in todo:
            todo[k] = c
    # Longest cases first (low speeds integrate more steps): the last ones to finish are then
    # short and the cores stay busy to the end. Ties keep the table order.
    order = sorted(todo, key=lambda k: -todo[k].estimated_steps)
    extra = external_limit_sets()

    def rrd(k: str) -> str | None:
        return None if rrd_dir is None else str(Path(rrd_dir) / f"{todo[k].label()}.rrd")

    if batch_size is None or check_batch_size(batch_size) == 1:
        fn, items = _task, [(todo[k], rrd(k), rrd_unsafe_only, extra) for k in order]
    else:
        batches = plan_batches([todo[k] for k in order], batch_size, workers=engine.workers)
        # the costliest tasks first, as above (a batch's cost: its length times its lanes)
        batches.sort(key=lambda b: -todo[order[b[0]]].estimated_steps * len(b))
        fn = _batch_task
        items = [
            ([todo[order[i]] for i in b], [rrd(order[i]) for i in b], rrd_unsafe_only, extra) for b in batches
        ]
    unstored: dict[str, dict[str, Any]] = {}
    if items:
        try:
            for _, result in engine.map_unordered(fn, items):
                # a batch's records are stored as the batch finishes: a kill loses only running batches
                for record in result if fn is _batch_task else [result]:
                    _keep(record, todo, store, unstored)
                    if progress is not None:
                        progress.update()
        except (ParameterError, CaseFailed, KeyboardInterrupt, MemoryError):
            raise
        except Exception as exc:
            raise CaseFailed(
                f"a case failed ({type(exc).__name__}: {exc}); finished cases are "
                f"kept in {store.root} and a re-run resumes"
            ) from exc
    return [unstored[k] if k in unstored else store.get(k) for k in keys]


def _keep(record: dict[str, Any], todo: dict[str, Case], store: ResultStore, unstored: dict) -> None:
    """Check a record from a worker and store it (or keep it aside if it must not be stored)."""
    if record["meta"].get("code") != code_fingerprint():
        raise CaseFailed(
            f"a worker ({record['meta'].get('host')}) runs different railwind code "
            f"(fingerprint {record['meta'].get('code')}, here {code_fingerprint()}): "
            "install the same version on every Dask worker"
        )
    if record["key"] not in todo:  # e.g. a worker with other limit sets
        raise CaseFailed(
            f"a worker computed case key {record['key']}, not one of the keys asked "
            "for: its limit sets differ from this process's"
        )
    if record.get("store", True):
        store.put(record)
    else:
        unstored[record["key"]] = record


@contextmanager
def open_study(
    out: str | os.PathLike,
    config: Any,
    toml: str,
    header: str,
    *,
    engine: Engine | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
) -> Iterator[tuple[Engine, ResultStore, Path]]:
    """(engine, store, output folder) of a study, with its configuration written to ``toml``.

    The engine is ``engine`` or one made from ``workers``/``scheduler``/``dask_local``; one made
    here is closed on exit, a given one is left to its owner.
    """
    own = engine is None
    eng = engine if engine is not None else make_engine(workers, scheduler, dask_local)
    out_p = Path(out)
    try:
        out_p.mkdir(parents=True, exist_ok=True)
        write_toml(config.to_dict(), out_p / toml, header=header)
        yield eng, ResultStore(out_p), out_p
    finally:
        if own:
            eng.close()


def execute_with_progress(
    cases: list[Case], store: ResultStore, engine: Engine, desc: str, progress: bool, **kwargs: Any
) -> tuple[list[dict[str, Any]], int]:
    """:func:`execute` with a progress bar; returns (records in the cases' order, how many were
    already in the store)."""
    have = store.keys()
    n_skip = sum(1 for k in {c.key() for c in cases} if k in have)
    note = store.explain_misses(cases) if n_skip < len(cases) and have else None
    if note and progress:
        print(f"{desc}: {note}", file=sys.stderr)
    bar = Progress(len({c.key() for c in cases}), n_skip, desc=desc, enabled=progress)
    try:
        return execute(cases, store, engine, progress=bar, **kwargs), n_skip
    finally:
        bar.close()
