"""Batched cases (railwind.analysis.batch) against the per-case path.

The expected records come from :func:`railwind.analysis.run_case` itself: the batched kernel's
lanes give the same bits as the scalar kernel, and the setup and post-processing are the same
code, so every row (indices, maxima with their wheel and time, settled values, outcome, verdicts
of every limit set) and every key must be equal, not close.
"""

from __future__ import annotations

import pytest

from railwind.analysis import Case, ResultStore, RiskConfig, make_engine, run_case, run_risk, run_sweep
from railwind.analysis import batch as batch_mod
from railwind.analysis.batch import plan_batches, run_batch, run_cases_batched
from railwind.analysis.grid import SweepGrid
from railwind.errors import ParameterError

from .conftest import run_cli

# Runs of one length (duration_s fixed) at mixed speeds, winds, angles, seeds, creep laws,
# directions and irregularity classes; the strong winds overturn the wagon inside the batch.
SHORT = dict(duration_s=3.0, eval_length_m=40.0)
MIXED = [
    Case(120, 90, 10.0, "low", "nonlinear", 1, **SHORT),
    Case(100, 60, 17.2, "low", "linear", 2, wind_to=-1, **SHORT),
    Case(140, 90, 38.0, "low", "nonlinear", 3, **SHORT),  # overturns at 2.5 s
    Case(80, 120, 15.0, "high", "paper", 4, **SHORT),
    Case(160, 90, 0.0, "none", "nonlinear", 5, **SHORT),  # calm: a two-sample wind record
    Case(120, 75, 30.0, "low", "nonlinear", 7, **SHORT),  # overturns
]
#: Another length (its own group, below min_lanes(): the scalar kernel) and a gust profile.
OTHERS = [
    Case(120, 90, 10.0, "low", "nonlinear", 8, eval_length_m=40.0),
    Case(120, 90, 12.0, "none", "nonlinear", 9, wind_profile="gust", eval_length_m=40.0),
]


@pytest.fixture
def few_lanes(monkeypatch):
    """Batch groups from 5 cases on (the real threshold, min_lanes(), is half a 32-lane block):
    small tests of the batched path."""
    monkeypatch.setattr(batch_mod, "min_lanes", lambda: 5)


def test_batched_records_equal_per_case_records(compiled):
    # enough runs of one length for a batched kernel call at the real threshold
    n_same = batch_mod.min_lanes()
    same = MIXED + [MIXED[k % 6].replace(seed=100 + k) for k in range(n_same - len(MIXED))]
    cases = same + OTHERS
    got = run_batch(cases, threads=2)
    outcomes = set()
    for case, rec in zip(cases, got, strict=True):
        ref = run_case(case)
        assert rec["key"] == ref["key"] == case.key()
        assert rec["columns"] == ref["columns"]
        assert rec["row"] == ref["row"]  # exact: every number, wheel, time and verdict
        assert rec["case"] == ref["case"]
        outcomes.add(rec["row"]["outcome"])
    assert {"overturned", "completed"} <= outcomes
    # the runs of one length shared one kernel call (meta "batch"); the others ran on their own
    assert [r["meta"].get("batch") for r in got] == [len(same)] * len(same) + [None, None]


def test_run_cases_batched_keeps_order_and_reports_each_batch(compiled, few_lanes):
    cases = [MIXED[0].replace(seed=s) for s in range(6)] + [OTHERS[0]]
    seen = []
    got = run_cases_batched(cases, threads=1, batch_size=6, on_records=seen.append)
    assert [r["key"] for r in got] == [c.key() for c in cases]
    assert sorted(len(b) for b in seen) == [1, 6]  # 6 same-length cases: one batch of 6
    with pytest.raises(ParameterError, match=r"threads=0 is not allowed"):
        run_cases_batched(cases, threads=0)


def test_plan_batches_groups_by_length_and_fills_blocks(monkeypatch):
    from railwind.physics import batched

    monkeypatch.setattr(batched, "W", 8)  # the plan in blocks of 8 lanes, groups from 5 cases
    monkeypatch.setattr(batch_mod, "min_lanes", lambda: 5)
    a = [Case(120, 90, 10.0, "low", "nonlinear", s, eval_length_m=40.0) for s in range(20)]
    b = [Case(100, 90, 10.0, "low", "nonlinear", s, eval_length_m=40.0) for s in range(3)]
    plan = plan_batches(a + b, 16, workers=2)
    # 20 cases of one length on 2 workers: whole blocks of 8 lanes each; what is left (4) and
    # the 3 of another length are fewer than min_lanes(): one by one
    assert [len(p) for p in plan] == [8, 8] + [1] * 7
    assert [len(p) for p in plan_batches(a, 16, workers=1)] == [16, 1, 1, 1, 1]
    assert [len(p) for p in plan_batches(a, 10, workers=1)] == [10, 10]
    assert sorted(i for p in plan for i in p) == list(range(23))
    assert plan_batches(a, 1) == [[i] for i in range(20)]
    # a gust's duration depends on its wind speed; a standard profile's does not
    g = [Case(120, 90, u, "none", "nonlinear", 0, wind_profile="gust") for u in (10.0, 12.0)]
    assert batch_mod.batch_key(g[0]) != batch_mod.batch_key(g[1])
    assert batch_mod.batch_key(a[0]) == batch_mod.batch_key(a[1].replace(wind_speed_ms=20.0))
    for bad in (0, -3, 2.5, True, "8"):
        with pytest.raises(ParameterError, match=rf"batch_size={bad!r} is not allowed; use an integer >= 1"):
            plan_batches(a, bad)


def test_interrupted_batched_risk_resumes_to_the_per_case_table(tmp_path, monkeypatch, compiled, few_lanes):
    cfg = RiskConfig(speed_kmh=120.0, wind_speed_ms=12.0, eval_length_m=40.0, n_samples=6)
    with make_engine(1) as eng:
        ref = run_risk(cfg, tmp_path / "ref", engine=eng, progress=False, plots=False, batch_size=1)
        real_put, calls = ResultStore.put, []

        def put(self, record):  # die in the second batch, after 8 of the 12 records
            if len(calls) == 8:
                raise KeyboardInterrupt
            calls.append(record["key"])
            real_put(self, record)

        monkeypatch.setattr(ResultStore, "put", put)
        with pytest.raises(KeyboardInterrupt):
            run_risk(cfg, tmp_path / "b", engine=eng, progress=False, plots=False, batch_size=6)
        monkeypatch.setattr(ResultStore, "put", real_put)
        assert len(ResultStore(tmp_path / "b").keys()) == 8  # the first batch and 2 of the second
        res = run_risk(cfg, tmp_path / "b", engine=eng, progress=False, plots=False, batch_size=6)
    assert res.n_computed == 4
    assert res.samples.equals(ref.samples) and res.estimates.equals(ref.estimates)


def test_sweep_batched_equals_per_case(tmp_path, compiled, few_lanes):
    grid = SweepGrid(
        speeds_kmh=(120.0,),
        angles_deg=(0.0, 60.0, 90.0),
        wind_speed_ms=(17.2,),
        seeds=(0, 1),
        irregularities=("low",),
        creep=("nonlinear",),
        eval_length_m=40.0,
    )
    with make_engine(1) as eng:
        a = run_sweep(grid, tmp_path / "a", engine=eng, progress=False, plots=False)
        b = run_sweep(grid, tmp_path / "b", engine=eng, progress=False, plots=False, batch_size=1)
    assert a.table.equals(b.table) and a.n_computed == b.n_computed == 6  # calm: one case per seed
    batches = {ResultStore(tmp_path / "a").get(k)["meta"].get("batch") for k in a.table["case_key"]}
    assert batches == {6}  # the six cases of one length ran as one batch
    with pytest.raises(ParameterError, match=r"batch_size=0 is not allowed"):
        run_sweep(grid, tmp_path / "c", batch_size=0, progress=False)
    assert not (tmp_path / "c").exists()  # refused before any output


def test_cli_batch_size_bad_value(tmp_path):
    p = run_cli("risk", "-n", "2", "--batch-size", "0", "--out", str(tmp_path / "r"), timeout=60)
    assert p.returncode == 2
    assert "batch_size=0 is not allowed; use an integer >= 1" in p.stderr
    assert not (tmp_path / "r").exists()


def test_lane_major_copies_the_block_record_lane_by_lane(compiled):
    """The lanes' wheel records gathered from the kernel's block-major record: equal values,
    the P, Q and flange rows contiguous, also when lane 0 stops first (fewer rows than the
    others) and across two blocks (gathered block by block)."""
    import numpy as np

    from railwind.physics.batched import BatchSimulator, W
    from railwind.physics.equations import W_FLANGE, W_P, W_Q

    first = [MIXED[2], MIXED[0], MIXED[5], MIXED[3]]  # lane 0 overturns at 2.5 s
    cases = first + [MIXED[k % 6].replace(seed=200 + k) for k in range(W + 2 - len(first))]
    runs = [batch_mod.prepare_case(c, keep_states=False) for c in cases]
    chunks = BatchSimulator([r.sim for r in runs], threads=1).advance(
        runs[0].n_steps,
        [r.speed_ms for r in runs],
        [r.kappa_1m for r in runs],
        [r.cant_rad for r in runs],
        record_every=1,
        record_state=False,
    )
    assert chunks[0].wheel.shape[0] < chunks[1].wheel.shape[0]
    got = batch_mod.lane_major(chunks)
    for c, g in zip(chunks, got, strict=True):
        np.testing.assert_array_equal(g.wheel, c.wheel)
        assert all(g.wheel[:, r, :].flags.c_contiguous for r in (W_P, W_Q, W_FLANGE))
        assert g.aero is c.aero and g.status == c.status
    # lane-major records (a contiguous chunk each) are left as they are
    plain = [c.__class__(**{**c.__dict__, "wheel": np.ascontiguousarray(c.wheel)}) for c in chunks[:3]]
    assert all(a is b for a, b in zip(batch_mod.lane_major(plain), plain, strict=True))
