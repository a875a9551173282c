"""``run_sweep``: the classic derailment sweep (paper Figures 10-14), parallel and resumable.

Output folder::

    grid.toml           the grid as run (feed it back with --config to repeat the study)
    cases/<key>.json    one finished case each (see :mod:`railwind.analysis.store`)
    store.log           audit trail of stored cases
    sweep.parquet, sweep.csv   the tidy table, one row per case, in grid order
    summary.csv         one line per curve (the terminal summary)
    figures/*.png       the paper's figures side by side
"""

from __future__ import annotations

import importlib.util
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from railwind.analysis.batch import DEFAULT_BATCH_SIZE, check_batch_size
from railwind.analysis.engine import Engine, MissingExtraError
from railwind.analysis.grid import SweepGrid
from railwind.analysis.runner import execute_with_progress, open_study
from railwind.analysis.tables import sweep_summary, tidy_frame, write_table
from railwind.errors import strict_keywords


@dataclass
class SweepResult:
    """What :func:`run_sweep` produced.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per case in grid order.
    summary : pandas.DataFrame
        One line per curve (see :func:`railwind.analysis.tables.sweep_summary`).
    out : Path
        Output folder.
    n_cases, n_computed, n_skipped : int
        Cases of the grid, computed in this call, found finished in the store.
    wall_s : float
        Wall time of the call [s].
    engine : str
        Where the cases ran.
    files : list of Path
        Tables and figures written.
    """

    table: Any
    summary: Any
    out: Path
    n_cases: int
    n_computed: int
    n_skipped: int
    wall_s: float
    engine: str
    files: list[Path] = field(default_factory=list)

    @property
    def cases_per_s(self) -> float:
        return self.n_computed / self.wall_s if self.wall_s > 0 else float("nan")


def check_recording_available() -> None:
    """Raise :class:`MissingExtraError` if ``--rrd-dir`` cannot work (before any case runs)."""
    if importlib.util.find_spec("railwind.telemetry") is None or importlib.util.find_spec("rerun") is None:
        raise MissingExtraError(
            "--rrd-dir needs railwind.telemetry and the rerun SDK: pip install 'railwind[viz]'"
        )


@strict_keywords
def run_sweep(
    grid: SweepGrid,
    out: str | os.PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    engine: Engine | None = None,
    rrd_dir: str | os.PathLike | None = None,
    rrd_unsafe_only: bool = False,
    progress: bool = True,
    plots: bool = True,
    batch_size: int = DEFAULT_BATCH_SIZE,
) -> SweepResult:
    """Run (or resume) a sweep and write its table, summary and figures.

    Parameters
    ----------
    grid : SweepGrid
        The study (already validated).
    out : path
        Output folder; cases already in its store are not computed again.
    workers : int, optional
        Local worker processes (default: every core; 1 = in this process).
    scheduler : str, optional
        Dask scheduler address (``tcp://host:port``).
    dask_local : int, optional
        Start a Dask LocalCluster with this many workers.
    engine : Engine, optional
        Use this engine instead (it is not closed here).
    rrd_dir : path, optional
        Record each computed case to a rerun ``.rrd`` file there.
    rrd_unsafe_only : bool
        Record only unsafe cases.
    progress : bool
        Show a progress bar (plain lines without a TTY).
    plots : bool
        Write the figures.
    batch_size : int
        Cases of the same length run together through the batched kernel, at most this many per
        task (:mod:`railwind.analysis.batch`; the same rows); 1 runs each case on its own.

    Returns
    -------
    SweepResult
    """
    t0 = time.perf_counter()
    check_batch_size(batch_size)
    if rrd_dir is not None:
        check_recording_available()
    cases = grid.cases()
    where = dict(engine=engine, workers=workers, scheduler=scheduler, dask_local=dask_local)
    with open_study(out, grid, "grid.toml", "railwind sweep grid (--config)", **where) as (eng, store, out):
        rrd = dict(rrd_dir=rrd_dir, rrd_unsafe_only=rrd_unsafe_only, batch_size=batch_size)
        records, n_skip = execute_with_progress(cases, store, eng, "sweep", progress, **rrd)
        engine_name = eng.describe()
    columns = next((r["columns"] for r in records if r["row"]["outcome"] != "error"), None)
    table = tidy_frame([r["row"] for r in records], columns)
    files = write_table(table, out, "sweep")
    summary = sweep_summary(table, grid.limit_set, grid.curve_columns())
    from railwind._io import atomic_write_frame

    atomic_write_frame(summary, out / "summary.csv")
    files.append(out / "summary.csv")
    if plots:
        from railwind.analysis.plots import paper_figures

        files += paper_figures(table, out / "figures")
    return SweepResult(
        table=table,
        summary=summary,
        out=out,
        n_cases=len(cases),
        n_computed=len(cases) - n_skip,
        n_skipped=n_skip,
        wall_s=time.perf_counter() - t0,
        engine=engine_name,
        files=files,
    )
