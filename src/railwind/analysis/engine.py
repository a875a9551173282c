"""Where cases run: in this process, on local worker processes, or on a Dask cluster.

An engine maps a module-level function over a list of items and yields ``(index, result)`` as
results arrive; the order of arrival does not matter because results are keyed and the table is
built in the grid's order afterwards.

Local workers use the ``forkserver`` start method (``spawn`` where it is missing): numba's
OpenMP threading layer does not survive ``fork`` (see the ecosystem notes), and a forkserver
that has already imported the simulator saves each worker the ~0.7 s import. Workers ask the
kernel to kill them when their parent dies (Linux ``PR_SET_PDEATHSIG``), so a SIGKILLed sweep
leaves no orphans that keep burning the cores.

Dask is an optional extra, imported only when asked for.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import signal
import sys
import uuid
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from railwind.errors import ParameterError, strict_keywords

INSTALL_HINT = "pip install 'railwind[distributed]'"

#: Modules imported once by the forkserver (every worker forked from it starts with them loaded).
PRELOAD = ["railwind.simulation", "railwind.criteria", "railwind.analysis.case"]


class MissingExtraError(ImportError):
    """An optional dependency is missing; the message says how to install it."""


def _die_with_parent() -> None:
    # Linux only: PR_SET_PDEATHSIG = 1. Elsewhere workers notice the closed pipe and exit.
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - exotic libc
        return
    if os.getppid() == 1:  # the parent died before prctl took effect
        os._exit(1)


def _worker_init() -> None:
    _die_with_parent()


class Engine:
    """Base class: runs ``fn(item)`` for every item. Use as a context manager."""

    name = "engine"
    workers = 1

    def map_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def describe(self) -> str:
        return f"{self.name} ({self.workers} worker{'s' if self.workers != 1 else ''})"


class SerialEngine(Engine):
    """Runs every item in this process (``--workers 1``; debugging, tiny grids)."""

    name = "serial"

    def map_unordered(self, fn, items):
        for i, item in enumerate(items):
            yield i, fn(item)


class LocalEngine(Engine):
    """A pool of local worker processes (``concurrent.futures``, forkserver/spawn).

    Parameters
    ----------
    workers : int
        Number of processes (>= 2; use :class:`SerialEngine` for one).
    """

    name = "local"

    def __init__(self, workers: int) -> None:
        self.workers = int(workers)
        self._pool: ProcessPoolExecutor | None = None

    def _ensure_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            methods = mp.get_all_start_methods()
            ctx = mp.get_context("forkserver" if "forkserver" in methods else "spawn")
            if ctx.get_start_method() == "forkserver":
                ctx.set_forkserver_preload(PRELOAD)
            self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_worker_init)
        return self._pool

    def map_unordered(self, fn, items):
        pool = self._ensure_pool()
        futures: dict[Future, int] = {pool.submit(fn, item): i for i, item in enumerate(items)}
        try:
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                # Yield in submission order within a batch: keeps output stable when several
                # finish at once (not needed for correctness, only for readable logs).
                for fut in sorted(done, key=futures.__getitem__):
                    yield futures[fut], fut.result()
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def _require_distributed():
    try:
        import distributed
    except ImportError:
        raise MissingExtraError(
            f"--scheduler / --dask-local need Dask distributed, which is not installed: {INSTALL_HINT}"
        ) from None
    return distributed


class DaskEngine(Engine):
    """Runs items on a Dask distributed cluster.

    Parameters
    ----------
    address : str, optional
        Scheduler address (``tcp://host:port``) of an existing cluster. The workers need
        railwind installed (the same version: case keys include it).
    n_local : int, optional
        Start a :class:`distributed.LocalCluster` with this many single-threaded worker
        processes instead.
    processes : bool
        LocalCluster workers as processes (default) or threads of this process (tests).
    """

    name = "dask"

    def __init__(
        self, address: str | None = None, n_local: int | None = None, *, processes: bool = True
    ) -> None:
        distributed = _require_distributed()
        self._distributed = distributed
        self._cluster = None
        if address is not None:
            self.client = distributed.Client(address, timeout="30s")
            self.name = f"dask {address}"
        else:
            self._cluster = distributed.LocalCluster(
                n_workers=int(n_local or 1),
                threads_per_worker=1,
                processes=processes,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self.client = distributed.Client(self._cluster)
            self.name = "dask LocalCluster"
        self.workers = max(1, sum(self.client.nthreads().values()))
        self._token = uuid.uuid4().hex[:8]

    def map_unordered(self, fn, items):
        dist = self._distributed
        futures = {
            self.client.submit(fn, item, key=f"railwind-{self._token}-{i}", pure=False): i
            for i, item in enumerate(items)
        }
        self._token = uuid.uuid4().hex[:8]  # fresh keys for the next call (cwc rounds)
        try:
            for fut in dist.as_completed(list(futures)):
                yield futures[fut], fut.result()
                fut.release()
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


@strict_keywords
def make_engine(
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    *,
    dask_processes: bool = True,
) -> Engine:
    """Choose an engine from the command-line options.

    Parameters
    ----------
    workers : int, optional
        Local processes; default ``os.cpu_count()``; 1 runs in this process.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:port``).
    dask_local : int, optional
        Start a Dask LocalCluster with this many workers.
    dask_processes : bool
        Processes (default) or threads for the LocalCluster.

    Raises
    ------
    ParameterError
        Conflicting or invalid options.
    MissingExtraError
        Dask requested but not installed (the message says ``pip install 'railwind[distributed]'``).
    """
    if scheduler is not None and dask_local is not None:
        raise ParameterError("give either --scheduler or --dask-local, not both")
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise ParameterError(f"workers={workers!r} must be an integer >= 1")
    if dask_local is not None and (int(dask_local) != dask_local or dask_local < 1):
        raise ParameterError(f"dask_local={dask_local!r} must be an integer >= 1")
    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise ParameterError(f"scheduler={scheduler!r} must be an address such as tcp://host:8786")
        return DaskEngine(address=scheduler)
    if dask_local is not None:
        return DaskEngine(n_local=int(dask_local), processes=dask_processes)
    n = (os.cpu_count() or 1) if workers is None else int(workers)
    return SerialEngine() if n == 1 else LocalEngine(n)
