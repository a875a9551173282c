"""The results store's case key includes the limit-set registry (a registered set gets new rows)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import textwrap

import pytest

from railwind import criteria
from railwind.analysis.case import Case
from railwind.analysis.store import limit_set_key

CASE = Case(60, 90, 17.2, "low", "linear", 0)

# A limit set as a user would write it in a module of their own.
USER_SET = textwrap.dedent(
    """
    from railwind import criteria
    from railwind.criteria.record import max_of
    from railwind.physics import dofs

    def evaluate(rec):
        off = criteria.offload_factor(rec.P_N, rec.P_s_N)
        m = max_of(off, rec.t_s, dofs.WHEEL_NAMES, "the offload")
        return {"offload": criteria.Criterion.at(m, THRESHOLD, strict=False,
                                                 description="offload").as_dict()}

    THRESHOLD = 0.6
    USER = criteria.LimitSet(name="user_offload", title="offload <= 0.6", references=(),
                             criteria=("offload",), needs_speed=False, evaluate=evaluate)
    """
)


def _load(path, name="user_limit_set"):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def user_set(tmp_path):
    path = tmp_path / "user_limit_set.py"
    path.write_text(USER_SET)
    ls = _load(path).USER
    yield path, ls
    criteria.LIMIT_SETS.pop(ls.name, None)


def test_builtin_sets_add_nothing_to_the_key():
    # the default key is what it was before the registry was part of it: no limit-set field
    assert criteria.registry_fingerprint() is None
    assert limit_set_key() == {}


def test_registering_a_set_changes_the_key_and_removing_it_restores_it(user_set):
    path, ls = user_set
    before = CASE.key()
    criteria.register_limit_set(ls)
    fp = criteria.registry_fingerprint()
    assert fp is not None and len(fp) == 16 and fp == criteria.registry_fingerprint()
    assert limit_set_key() == {"limit_sets": fp}
    after = CASE.key()
    assert after != before
    del criteria.LIMIT_SETS[ls.name]
    assert CASE.key() == before


def test_fingerprint_follows_the_definition_and_is_the_same_in_another_process(user_set):
    path, ls = user_set
    criteria.register_limit_set(ls)
    fp = criteria.registry_fingerprint()
    code = (
        "import importlib.util, sys\n"
        "from railwind import criteria\n"
        f"spec = importlib.util.spec_from_file_location('user_limit_set', {str(path)!r})\n"
        "mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)\n"
        "criteria.register_limit_set(mod.USER)\n"
        "print(criteria.registry_fingerprint())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == fp
    # the same set with another threshold in its module's source: another fingerprint
    del criteria.LIMIT_SETS[ls.name]
    path.write_text(USER_SET.replace("THRESHOLD = 0.6", "THRESHOLD = 0.7"))
    criteria.register_limit_set(_load(path).USER)
    assert criteria.registry_fingerprint() not in (None, fp)


def test_replacing_a_builtin_set_changes_the_fingerprint():
    paper = criteria.LIMIT_SETS["paper"]
    try:
        criteria.LIMIT_SETS["paper"] = criteria.LimitSet(
            "paper", "edited", (), paper.criteria, False, paper.evaluate
        )
        assert criteria.registry_fingerprint() is not None
    finally:
        criteria.LIMIT_SETS["paper"] = paper
    assert criteria.registry_fingerprint() is None


@pytest.mark.slow
def test_a_registered_set_reaches_the_sweep_workers(tmp_path, compiled):
    from railwind.analysis import ResultStore, SweepGrid, make_engine, run_sweep

    from ._user_limit_set import USER

    grid = SweepGrid(
        speeds_kmh=(200.0,),
        angles_deg=(0.0, 90.0),
        irregularities=("low",),
        creep=("nonlinear",),
        eval_length_m=60.0,
    )
    plain = run_sweep(grid, tmp_path, workers=1, progress=False, plots=False)
    criteria.register_limit_set(USER)
    try:
        with make_engine(workers=2) as eng:  # forkserver workers start with the built-in sets
            res = run_sweep(grid, tmp_path, engine=eng, progress=False, plots=False)
        # computed again (new keys), with the set's columns, stored under the driver's keys
        assert res.n_computed == plain.n_cases
        assert set(ResultStore(tmp_path).keys()) == {c.key() for c in grid.cases()} | {
            *plain.table["case_key"]
        }
        t = res.table
        assert list(t["case_key"]) == [c.key() for c in grid.cases()]
        # the workers evaluated the set: its value is the run's maximum offload
        assert (t["user_offload_offload_value"] == t["max_offload_factor"]).all()
        assert t["user_offload_passed"].dtype == bool and "user_offload_critical" in t
    finally:
        criteria.LIMIT_SETS.pop(USER.name, None)
