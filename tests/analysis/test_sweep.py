"""Sweeps: rows, SIGKILL + resume gives the uninterrupted table with no case computed twice,
and a Dask LocalCluster gives the same table as the local run."""

from __future__ import annotations

import json
import os
import signal
import time

import pandas as pd
import pytest

from railwind import criteria
from railwind.analysis import Case, ResultStore, SweepGrid, make_engine, run_case, run_sweep
from railwind.analysis.case import GRID_COLUMNS, HEADLINE_COLUMNS

from .conftest import SMALL, cli

TINY = dict(
    speeds_kmh=(120.0, 200.0),
    angles_deg=(0.0, 90.0),
    irregularities=("low",),
    creep=("nonlinear",),
    eval_length_m=60.0,
)


def test_row_has_grid_summary_wheel_time_and_margins(compiled):
    case = Case(200.0, 30.0, 17.2, "low", "nonlinear", 0, eval_length_m=60.0)
    rec = run_case(case)
    row = rec["row"]
    assert list(row)[: len(GRID_COLUMNS) + len(HEADLINE_COLUMNS)] == [*GRID_COLUMNS, *HEADLINE_COLUMNS]
    for k in ("max_derailment_quotient", "max_offload_factor", "max_overturn_factor"):
        assert isinstance(row[k], float) and row[f"{k}_wheel"] and row[f"{k}_time_s"] >= row["window_start_s"]
    for name, ls in criteria.LIMIT_SETS.items():
        for c in ls.criteria:
            v, m = row[f"{name}_{c}_value"], row[f"{name}_{c}_margin"]
            assert v is not None and m is not None
        assert isinstance(row[f"{name}_passed"], bool)
    assert row["paper_offload_factor_margin"] == pytest.approx(0.8 - row["max_offload_factor"])
    # the row's verdicts are exactly those of criteria.evaluate_limits
    from railwind.analysis.case import simulate_case

    res = simulate_case(case)
    for name in criteria.LIMIT_SETS:
        ev = criteria.evaluate_limits(
            name,
            res.t_s,
            res.P_N,
            res.Q_N,
            res.static_wheel_load_N,
            speed_ms=200.0 / 3.6,
            window_start_s=res.summary["window_s"][0],
            dt_s=res.summary["dt_s"],
        )
        assert row[f"{name}_passed"] == ev["passed"] and row[f"{name}_critical"] == ev["critical"]
        assert row[f"{name}_min_relative_margin"] == ev["min_relative_margin"]
        for c, v in ev["criteria"].items():
            assert (row[f"{name}_{c}_value"], row[f"{name}_{c}_margin"]) == (v["value"], v["margin"])
    assert row["case_key"] == case.key() == rec["key"]
    # a pure function of the case: a second run is bit-identical
    assert run_case(case)["row"] == row


def _count(out) -> int:
    d = out / "cases"
    return len([p for p in d.glob("*.json") if not p.name.startswith(".")]) if d.is_dir() else 0


@pytest.mark.slow
def test_sigkill_then_resume_equals_uninterrupted_run(tmp_path, compiled):
    grid = SweepGrid(**SMALL)
    n = len(grid.cases())
    # the uninterrupted reference, in this process
    ref = run_sweep(grid, tmp_path / "ref", workers=1, progress=False, plots=False)
    assert ref.n_computed == n and (ref.table["outcome"] != "error").all()

    out = tmp_path / "killed"
    args = [
        "sweep",
        "--speeds-kmh",
        ",".join(f"{v:g}" for v in SMALL["speeds_kmh"]),
        "--angles-deg",
        "0,60",
        "--irregularities",
        "low",
        "--creep",
        "nonlinear",
        "--eval-length-m",
        "300",
        "--workers",
        "2",
        "--no-plots",
        "--out",
        str(out),
    ]
    p = cli(*args)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and p.poll() is None:
        if 2 <= _count(out) < n:
            break
        time.sleep(0.005)
    assert p.poll() is None, f"sweep ended before it could be killed: {p.communicate()}"
    os.killpg(p.pid, signal.SIGKILL)  # the CLI, its forkserver and its workers
    p.wait(timeout=30)
    assert p.returncode == -signal.SIGKILL
    time.sleep(0.3)  # workers die with their parent (PR_SET_PDEATHSIG); nothing may write now
    before = {q.name: (q.stat().st_ino, q.stat().st_mtime_ns) for q in (out / "cases").glob("*.json")}
    assert 2 <= len(before) < n
    assert not (out / "sweep.parquet").exists()

    p2 = cli(*args)
    stdout, stderr = p2.communicate(timeout=120)
    assert p2.returncode == 0, stderr
    assert f"{n} cases ({n - len(before)} computed, {len(before)} from the store)" in stdout
    assert "resuming" in stderr  # plain progress lines without a TTY

    # identical table (Parquet and CSV) to the uninterrupted run
    resumed = pd.read_parquet(out / "sweep.parquet")
    pd.testing.assert_frame_equal(resumed, pd.read_parquet(tmp_path / "ref" / "sweep.parquet"))
    pd.testing.assert_frame_equal(resumed, ref.table)
    assert (out / "sweep.csv").read_bytes() == (tmp_path / "ref" / "sweep.csv").read_bytes()

    # no case computed twice: files that survived the kill were not rewritten, and every key
    # was stored exactly once over both runs
    after = {q.name: (q.stat().st_ino, q.stat().st_mtime_ns) for q in (out / "cases").glob("*.json")}
    assert all(after[k] == v for k, v in before.items())
    keys = [e["key"] for e in ResultStore(out).log_entries()]
    assert sorted(keys) == sorted(set(keys)) and len(keys) == n
    assert set(keys) == {c.key() for c in grid.cases()}


def test_rerun_skips_everything(tmp_path, compiled):
    grid = SweepGrid(**TINY)
    first = run_sweep(grid, tmp_path, workers=1, progress=False, plots=False)
    again = run_sweep(grid, tmp_path, workers=1, progress=False, plots=False)
    assert again.n_computed == 0 and again.n_skipped == first.n_cases
    pd.testing.assert_frame_equal(first.table, again.table)
    rec = json.loads(next((tmp_path / "cases").glob("*.json")).read_text())
    assert set(rec) >= {"key", "case", "row", "columns", "meta"}


def test_dask_local_cluster_equals_local_run(tmp_path, compiled):
    pytest.importorskip("distributed")
    grid = SweepGrid(**TINY)
    local = run_sweep(grid, tmp_path / "local", workers=1, progress=False, plots=False)
    with make_engine(dask_local=2, dask_processes=False) as eng:
        assert eng.name.startswith("dask")
        dask = run_sweep(grid, tmp_path / "dask", engine=eng, progress=False, plots=False)
    assert dask.n_computed == local.n_cases
    pd.testing.assert_frame_equal(dask.table, local.table)


def test_dask_scheduler_address(tmp_path, compiled):
    distributed = pytest.importorskip("distributed")
    grid = SweepGrid(**{**TINY, "speeds_kmh": (200.0,)})
    local = run_sweep(grid, tmp_path / "local", workers=1, progress=False, plots=False)
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        with make_engine(scheduler=cluster.scheduler_address) as eng:
            remote = run_sweep(grid, tmp_path / "remote", engine=eng, progress=False, plots=False)
    pd.testing.assert_frame_equal(remote.table, local.table)


def test_rrd_recording_of_unsafe_cases(tmp_path, compiled):
    pytest.importorskip("rerun")
    grid = SweepGrid(
        speeds_kmh=(120.0,),
        angles_deg=(0.0, 90.0),
        wind_speed_ms=(35.0,),
        irregularities=("none",),
        creep=("nonlinear",),
        eval_length_m=30.0,
    )
    res = run_sweep(
        grid,
        tmp_path / "s",
        workers=1,
        progress=False,
        plots=False,
        rrd_dir=tmp_path / "rrd",
        rrd_unsafe_only=True,
    )
    assert list(res.table["safe"]) == [True, False]
    files = sorted((tmp_path / "rrd").glob("*.rrd"))
    assert len(files) == 1 and files[0].name.startswith("v120_a90_U35") and files[0].stat().st_size > 0


def test_missing_dask_gives_install_hint(monkeypatch):
    import sys

    from railwind.analysis import MissingExtraError

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(MissingExtraError, match=r"pip install 'railwind\[distributed\]'"):
        make_engine(dask_local=1)
    with pytest.raises(MissingExtraError, match=r"pip install 'railwind\[distributed\]'"):
        make_engine(scheduler="tcp://127.0.0.1:8786")


@pytest.mark.slow
def test_model_failures_are_rows_but_not_stored(tmp_path, monkeypatch):
    from railwind.analysis import case as case_mod
    from railwind.errors import ParameterError, SimulationDiverged

    def boom(case, **kw):
        if case.speed_kmh == 200.0:
            raise SimulationDiverged("quasi-static equilibrium did not converge (test)")
        return real(case, **kw)

    real = case_mod.simulate_case
    monkeypatch.setattr(case_mod, "simulate_case", boom)
    grid = SweepGrid(**{**TINY, "angles_deg": (0.0,)})
    res = run_sweep(grid, tmp_path, workers=1, progress=False, plots=True)
    assert list(res.table["outcome"]) == ["completed", "error"]
    assert "did not converge (test)" in res.table["error"].iloc[1]
    assert not res.table["paper_passed"].iloc[1] and not res.table["safe"].iloc[1]
    assert len(list((tmp_path / "cases").glob("*.json"))) == 1  # the failure is recomputed next time
    assert (res.summary["errors"] == 1).all()
    # a real input error still stops the study, naming the case
    monkeypatch.setattr(
        case_mod,
        "simulate_case",
        lambda case, **kw: (_ for _ in ()).throw(ParameterError("dt_s=0.01 exceeds")),
    )
    with pytest.raises(ParameterError, match=r"case v120_a0_U0.*dt_s=0.01 exceeds"):
        run_sweep(
            SweepGrid(**{**TINY, "speeds_kmh": (120.0, 140.0)}),
            tmp_path / "b",
            workers=1,
            progress=False,
            plots=False,
        )
    assert case_mod.is_model_failure(
        ParameterError(
            "the statistics window [3.162, 3.1865] s has 50 samples, fewer than the 0.05 s Q/P "
            "averaging window at dt_s=0.0005 s"
        )
    )
