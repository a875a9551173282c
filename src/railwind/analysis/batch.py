"""Batched cases: many runs of the same length stepped together by the batched RK4 kernel.

:func:`run_batch` prepares each case exactly as :func:`~railwind.analysis.run_case` does
(:func:`~railwind.analysis.case.prepare_case`: the same irregularities, wind, initial state and
time-step check), steps the simulators of the runs that share the step, the number of steps and
the aerodynamic table in one :class:`~railwind.physics.batched.BatchSimulator` call, whose lanes
give the same bits as the scalar kernel, and post-processes each lane with the same code
(:meth:`~railwind.simulation.PreparedRun.finish`, :func:`~railwind.analysis.case.case_record`).
Its records therefore equal those of ``run_case`` one by one, rows and keys included, and the
store and a resume do not see which path computed a case.

Batching pays only for runs of the same length (a lane runs every step of its call) and for
batches that fill the kernel's blocks of :data:`~railwind.physics.batched.W` lanes (a short block
is padded and costs as much as a full one): :func:`plan_batches` groups the cases by
:func:`batch_key` (the fields that fix the step, the length and the aerodynamic table) and sends
groups smaller than :func:`min_lanes` down the per-case path. The analyzer's engines run one
batch per task (one thread each; the processes are the parallelism, so the per-case setup and
post-processing run in parallel too), and the driver stores each batch's records as the batch
finishes.
"""

from __future__ import annotations

import contextlib
import functools
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from typing import Any

from numba import njit

from railwind.analysis.case import Case, case_record, prepare_case, run_case
from railwind.errors import ParameterError

#: Cases per batch: two blocks of the kernel's :data:`~railwind.physics.batched.W` = 16 lanes (a
#: lane's cost is flat from one full block up on one thread; a batch's records, ~24 MB per
#: 1000 m lane at 120 km/h, stay below 1 GB per worker).
DEFAULT_BATCH_SIZE = 32


def min_lanes() -> int:
    """Fewest cases of one length worth a batched kernel call: ``W // 2 + 1``; smaller groups run
    case by case. A block of W lanes costs the same however many are used, about W / 2 scalar
    runs (measured here: 1.0 us per vehicle-step at 32 lanes on one thread against 1.9 us for
    the scalar kernel)."""
    from railwind.physics.batched import W

    return W // 2 + 1


#: Case fields a lane may have of its own without changing the step, the number of steps or the
#: aerodynamic table of the run (the mean wind speed only outside a gust, whose duration it sets).
LANE_FIELDS = (
    "wind_angle_deg",
    "irregularities",
    "creep",
    "seed",
    "wind_to",
    "radius_m",
    "cant_rad",
    "turbulence",
    "wind_mode",
    "kick_mm",
)


@functools.lru_cache(maxsize=1)
def keep_freed_memory() -> bool:
    """Keep freed memory in this process's heap from now on (glibc ``mallopt``: no ``mmap`` for
    large blocks, no trimming); True if it took effect (False where glibc is not there).

    A batch allocates its lanes' records (about 24 MB per 1000 m lane at 120 km/h) and its
    criteria temporaries of the same size, and frees them at the end of the batch; glibc hands
    blocks that large back to the system, so every batch would touch fresh pages again, and a
    first touch costs about 30 µs per 4 KB page on this VM (``benchmarks/bench_core.py``
    measures it). Measured on a 32-lane batch of ``railwind risk``: 1.6 s of 6.7 s per batch. The
    price is a worker that keeps its peak heap (about 1.5 GB at 32 lanes of 1000 m: the record
    and its lane-major copy, :func:`lane_major`) until it exits.
    """
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"))
        m_trim_threshold, m_mmap_max = -1, -4
        return bool(libc.mallopt(m_mmap_max, 0)) and bool(libc.mallopt(m_trim_threshold, 2**31 - 1))
    except (OSError, AttributeError, TypeError):
        return False


def check_batch_size(batch_size: Any) -> int:
    """``batch_size`` as an int >= 1, or :class:`~railwind.errors.ParameterError`."""
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ParameterError(
            f"batch_size={batch_size!r} is not allowed; use an integer >= 1 "
            "(cases per batched kernel call; 1 runs each case on its own)"
        )
    return batch_size


def batch_key(case: Case) -> tuple:
    """What the cases of one batch share: every field of ``case`` but :data:`LANE_FIELDS`.

    Cases with equal keys have the same step, number of steps and aerodynamic table (the
    converse need not hold; :func:`run_batch` regroups by the runs themselves).
    """
    d = case.to_dict()
    lane = set(LANE_FIELDS) | ({"wind_speed_ms"} if case.wind_profile != "gust" else set())
    return tuple((k, v) for k, v in sorted(d.items()) if k not in lane)


def plan_batches(cases: Sequence[Case], batch_size: int, workers: int = 1) -> list[list[int]]:
    """Split ``cases`` into batches of equal :func:`batch_key`, at most ``batch_size`` each;
    returns the batches as lists of indices into ``cases``.

    A group is cut into batches of ``batch_size``, or, if it cannot give each of the ``workers``
    a full batch, of whole blocks of lanes spread over the workers. What is left of a group below
    :func:`min_lanes` cases becomes batches of one (the per-case path). The order of the cases
    within a group is kept, and the groups come in the order of their first case.
    """
    from railwind.physics.batched import W

    batch_size = check_batch_size(batch_size)
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(cases):
        groups.setdefault(batch_key(c), []).append(i)
    out: list[list[int]] = []
    least = min_lanes()
    for group in groups.values():
        n, size = len(group), batch_size
        if workers > 1 and n < workers * batch_size:
            size = min(batch_size, max(W, -(-n // workers) // W * W))
        for i in range(0, n, size):
            part = group[i : i + size]
            out += [part] if len(part) >= least else [[j] for j in part]
    return out


def run_batch(
    cases: Sequence[Case],
    *,
    threads: int = 1,
    rrd_paths: Sequence[str | None] | None = None,
    rrd_unsafe_only: bool = False,
) -> list[dict[str, Any]]:
    """The records of ``cases`` (in their order), as :func:`~railwind.analysis.run_case` gives them.

    Parameters
    ----------
    cases : sequence of Case
        Any cases; those whose runs share the step, the number of steps and the aerodynamic
        table are stepped together (groups of fewer than :func:`min_lanes` one by one).
    threads : int
        Threads of the batched kernel.
    rrd_paths : sequence of (path or None), optional
        Record case i to ``rrd_paths[i]`` (as ``run_case``'s ``rrd_path``).
    rrd_unsafe_only : bool
        Record only unsafe cases.

    Raises
    ------
    ParameterError
        A case's inputs were rejected (the message names the case).
    """
    if len(cases) == 1:  # the per-case path, as the engines' case tasks run it
        with _naming(cases[0]):
            rrd = None if rrd_paths is None else rrd_paths[0]
            return [run_case(cases[0], rrd_path=rrd, rrd_unsafe_only=rrd_unsafe_only)]
    keep_freed_memory()
    rrd_paths = list(rrd_paths) if rrd_paths is not None else [None] * len(cases)
    records: list[dict[str, Any] | None] = [None] * len(cases)
    runs: dict[tuple, list[tuple[int, Any, float, float]]] = {}
    for i, case in enumerate(cases):
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            run = prepare_case(case, keep_states=rrd_paths[i] is not None)
        except Exception as exc:  # e.g. a model failure at setup: the same (error) record as run_case
            with _naming(case):
                records[i] = case_record(case, _raiser(exc), started=(t0, c0))
            continue
        key = (run.sim.dt_s, run.n_steps, run.record_every, run.record_state, run.sim._aero_tab.tobytes())
        runs.setdefault(key, []).append((i, run, time.perf_counter() - t0, time.process_time() - c0))
    least = min_lanes()
    for group in runs.values():
        t0, c0 = time.perf_counter(), time.process_time()
        chunks = lane_major(_advance([run for _, run, _, _ in group], threads))
        # each lane's share of the kernel call, plus its own setup, in its meta times
        wall, cpu = (time.perf_counter() - t0) / len(group), (time.process_time() - c0) / len(group)
        for (i, run, w_prep, c_prep), chunk in zip(group, chunks, strict=True):
            started = (time.perf_counter() - w_prep - wall, time.process_time() - c_prep - cpu)
            with _naming(cases[i]):
                records[i] = case_record(
                    cases[i],
                    functools.partial(run.finish, chunk),
                    started=started,
                    rrd_path=rrd_paths[i],
                    rrd_unsafe_only=rrd_unsafe_only,
                    meta={"batch": len(group)} if len(group) >= least else None,
                )
    return records  # type: ignore[return-value]


@njit(cache=True, nogil=True)
def _gather(block, rows, out):  # pragma: no cover
    """``out[v, q, i, k] = block[v, i, q, k]`` for the ``rows[v]`` rows of each lane v, the
    lanes innermost (adjacent in the buffer)."""
    n_lanes, n_rows, n_q, n_k = block.shape
    for i in range(n_rows):
        for q in range(n_q):
            for k in range(n_k):
                for v in range(n_lanes):
                    if i < rows[v]:
                        out[v, q, i, k] = block[v, i, q, k]


def _advance(runs: list[Any], threads: int) -> list[Any]:
    """The chunks of prepared runs of one step, length and table: one batched kernel call, or
    one scalar call each for fewer than :func:`min_lanes`."""
    from railwind.physics.batched import BatchSimulator

    if len(runs) < min_lanes():
        return [run.advance() for run in runs]
    first = runs[0]
    return BatchSimulator([run.sim for run in runs], threads=threads).advance(
        first.n_steps,
        [run.speed_ms for run in runs],
        [run.kappa_1m for run in runs],
        [run.cant_rad for run in runs],
        record_every=first.record_every,
        record_state=first.record_state,
    )


def lane_major(chunks: list[Any]) -> list[Any]:
    """The chunks with each lane's wheel record (n, 5, 8) copied to lane-major memory, a block of
    the kernel's :data:`~railwind.physics.batched.W` lanes at a time in one pass, where the
    block's records are views of one buffer at a constant lane stride (the batched kernel's
    block-major record, lanes interleaved value by value); others are returned as they are.

    The wheel record is then a (5, n, 8) block per lane viewed as (n, 5, 8): its rows P, Q and
    flange (what the criteria read) are contiguous (n, 8) arrays, which
    :meth:`~railwind.simulation.PreparedRun.finish` takes without a copy. Copied lane by lane
    instead, each lane's copy would read every cache line of the whole block (eight lanes' values
    per line), once per lane. The values are the same.
    """
    from railwind.physics.batched import W

    return [c for i in range(0, len(chunks), W) for c in _lane_major_block(chunks[i : i + W])]


def _lane_major_block(chunks: list[Any]) -> list[Any]:
    """:func:`lane_major` of the chunks of one block."""
    import numpy as np

    views = [c.wheel for c in chunks]
    if len(views) < 2 or not _regular(views):
        return chunks
    first = views[0]
    step = views[1].__array_interface__["data"][0] - first.__array_interface__["data"][0]
    rows = max(v.shape[0] for v in views)
    # every lane as one strided (lanes, rows, 5, 8) view of the buffer (checked by _regular)
    block = np.lib.stride_tricks.as_strided(
        first, shape=(len(views), rows, *first.shape[1:]), strides=(step, *first.strides), writeable=False
    )
    out = np.empty((len(views), first.shape[1], rows, first.shape[2]))
    n_rows = np.array([v.shape[0] for v in views], dtype=np.int64)
    _gather(block, n_rows, out)
    return [replace(c, wheel=out[v, :, : n_rows[v], :].transpose(1, 0, 2)) for v, c in enumerate(chunks)]


def _regular(views: list[Any]) -> bool:
    """The views share a base buffer, shape tail and strides, and start at a constant stride
    from one another, and none is contiguous already (then there is nothing to gain)."""
    first = views[0]
    if first.flags.c_contiguous or first.ndim != 3 or first.base is None:
        return False
    addr = [v.__array_interface__["data"][0] for v in views]
    step = addr[1] - addr[0]
    base = first.base
    while getattr(base, "base", None) is not None:
        base = base.base
    lo = base.__array_interface__["data"][0]
    hi = lo + base.nbytes
    for i, v in enumerate(views):
        if v.strides != first.strides or v.shape[1:] != first.shape[1:] or addr[i] != addr[0] + i * step:
            return False
        if v.dtype != first.dtype or min(v.strides) <= 0:
            return False
    # the whole strided block (every lane at the most rows of any) lies inside the buffer
    shape = (max(v.shape[0] for v in views), *first.shape[1:])
    span = sum((n - 1) * st for n, st in zip(shape, first.strides, strict=True))
    return step > 0 and addr[0] >= lo and addr[-1] + span + first.itemsize <= hi


def _raiser(exc: BaseException) -> Callable[[], Any]:
    def compute() -> Any:
        raise exc

    return compute


@contextlib.contextmanager
def _naming(case: Case) -> Iterator[None]:
    """Re-raise a ParameterError naming the case (a worker's traceback is not shown)."""
    try:
        yield
    except ParameterError as exc:
        if str(exc).startswith("case "):
            raise
        raise ParameterError(f"case {case.label()}: {exc}") from None


def run_cases_batched(
    cases: Sequence[Case],
    *,
    threads: int | None = None,
    batch_size: int = DEFAULT_BATCH_SIZE,
    on_records: Callable[[list[dict[str, Any]]], None] | None = None,
) -> list[dict[str, Any]]:
    """The records of ``cases`` in their order, computed in this process batch by batch.

    Parameters
    ----------
    cases : sequence of Case
        The cases (see :func:`plan_batches` for how they are grouped).
    threads : int, optional
        Threads of the batched kernel (default: every core).
    batch_size : int
        Cases per kernel call, >= 1 (1 = each case on its own).
    on_records : callable, optional
        Called with the records of each batch as it finishes (e.g. to store them).

    Returns
    -------
    list of dict
        As :func:`~railwind.analysis.run_case` returns them.
    """
    import os

    threads = (os.cpu_count() or 1) if threads is None else threads
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ParameterError(f"threads={threads!r} is not allowed; use an integer >= 1")
    out: dict[int, dict[str, Any]] = {}
    for batch in plan_batches(cases, batch_size, workers=1):
        records = run_batch([cases[i] for i in batch], threads=threads)
        out.update(zip(batch, records, strict=True))
        if on_records is not None:
            on_records(records)
    return [out[i] for i in range(len(cases))]
