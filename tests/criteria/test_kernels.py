"""The compiled criteria (``railwind.criteria._kernels``) give the numpy implementations' bits.

Two references: the numpy primitives as they were before (``numpy_reference.py``, verbatim from
commit 7d841cc) on random records with lifted (NaN) samples, all-NaN and constant columns,
signed zeros and ties; and the table rows of ten short runs (safe, unsafe, wheel lift, overturn
after many lifted samples; ``tests/data/criteria_rows.json``, written by
``tests/data/make_criteria_rows.py`` with the numpy criteria), which the current code must
reproduce key for key and bit for bit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from railwind import criteria
from railwind.analysis.case import run_case
from railwind.criteria import record
from railwind.errors import ParameterError
from tests.criteria import numpy_reference as ref
from tests.criteria.golden_cases import golden_cases

ROWS = Path(__file__).parents[1] / "data" / "criteria_rows.json"


def same_bits(a: np.ndarray, b: np.ndarray) -> None:
    """Equal shapes, NaN at the same places, and the other values equal bit for bit (the sign
    of zero included)."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    np.testing.assert_array_equal(nan_a, nan_b)
    np.testing.assert_array_equal(a[~nan_a].view(np.int64), b[~nan_b].view(np.int64))


def signal(seed: int, n: int = 3000, m: int = 8) -> np.ndarray:
    """A wheel-force-like record: noise on per-column levels, NaN blocks (lifted wheels), an
    all-NaN column, a constant column, signed zeros and a NaN at the first sample."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, m)) * 0.3 + rng.normal(size=m) * 5.0
    for _ in range(6):
        k, i = rng.integers(m), rng.integers(n)
        a[i : i + rng.integers(1, 300), k] = np.nan
    a[:, 1] = np.nan
    a[:, 2] = 0.7
    a[rng.integers(n, size=40), 3] = -0.0
    a[0, 4] = np.nan
    return a


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("w", [1, 2, 5, 100, 2999, 3000, 3001])
def test_moving_average_bits(seed: int, w: int) -> None:
    a = signal(seed)
    for mode in ("trailing", "centred"):
        for frac in (0.01, 0.5, 1.0):
            got = criteria.moving_average(a, w, mode=mode, min_valid_fraction=frac)
            same_bits(got, ref.moving_average(a, w, mode=mode, min_valid_fraction=frac))
    clean = np.nan_to_num(a, nan=1.5)  # the all-valid branch (no valid-sample counts)
    same_bits(criteria.moving_average(clean, w), ref.moving_average(clean, w))
    same_bits(criteria.moving_average(a[:, 0], w), ref.moving_average(a[:, 0], w))  # 1-D


@pytest.mark.parametrize("seed", [0, 3])
def test_sliding_mean_bits(seed: int) -> None:
    a = signal(seed)
    rng = np.random.default_rng(seed)
    speeds = (33.333333333333336, 1.3, rng.uniform(5.0, 40.0, size=a.shape[0]))
    for v in speeds:
        for L, frac in ((2.0, 0.5), (0.1, 0.01), (7.3, 1.0), (1e6, 0.5)):
            got = criteria.sliding_mean_distance(a, v, 5e-4, L, min_valid_fraction=frac)
            same_bits(got, ref.sliding_mean_distance(a, v, 5e-4, L, min_valid_fraction=frac))
        clean = np.nan_to_num(a, nan=-2.0)
        same_bits(criteria.sliding_mean_distance(clean, v, 5e-4), ref.sliding_mean_distance(clean, v, 5e-4))
    empty = np.empty((0, 4))
    same_bits(criteria.sliding_mean_distance(empty, 10.0, 1e-3), ref.sliding_mean_distance(empty, 10.0, 1e-3))


def loads(seed: int, n: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """Wheel loads around the static load with lifted wheels (P < 0.05 P_s, P = 0, P < 0), NaN
    samples, whole wheelsets and a bogie unloaded, and lateral forces with signed zeros."""
    rng = np.random.default_rng(seed)
    P = 16203.0 * (1.0 + 0.6 * rng.normal(size=(n, 8)))
    P[rng.random((n, 8)) < 0.02] = 0.0
    P[rng.integers(n, size=30), rng.integers(8, size=30)] = np.nan
    P[100:140, 2:4] = 0.0  # a wheelset lifted: D undefined
    P[200:220, 0:4] = -5.0  # a bogie with negative load sums
    P[300:310, :] = -0.0  # signed zeros: numpy's sums give +0.0
    Q = 5000.0 * rng.normal(size=(n, 8))
    Q[rng.random((n, 8)) < 0.05] = 0.0
    Q[rng.random((n, 8)) < 0.05] = -0.0
    Q[rng.integers(n, size=20), rng.integers(8, size=20)] = np.nan
    Q[400:420, :] = -0.0
    return P, Q


@pytest.mark.parametrize("seed", [0, 1])
def test_indices_bits(seed: int) -> None:
    P, Q = loads(seed)
    for frac in (0.05, 0.01, 0.5):
        same_bits(
            criteria.derailment_quotient(P, Q, 16203.0, frac), ref.derailment_quotient(P, Q, 16203.0, frac)
        )
    for level in ("wheelset", "bogie", "vehicle"):
        same_bits(criteria.overturn_factor(P, level), ref.overturn_factor(P, level))
        same_bits(criteria.overturn_factor(P[7], level), ref.overturn_factor(P[7], level))  # (8,)
    Qs = ref._by_side(Q).sum(axis=-1)  # the numpy wheelset lateral force
    same_bits(criteria.wheelset_lateral_force(Q), Qs)
    Pb = 1.0 - ref._bogie_sums(ref._by_side(P)) / (np.array([[2], [2]]) * 16203.0)
    same_bits(criteria.bogie_side_unloading(P, 16203.0), Pb)  # the numpy bogie-side unloading
    P3 = P[:3000].reshape(30, 100, 8)  # leading axes are kept
    same_bits(criteria.overturn_factor(P3, "bogie"), ref.overturn_factor(P3, "bogie"))
    Q3 = Q[:3000].reshape(30, 100, 8)
    same_bits(criteria.derailment_quotient(P3, Q3, 16203.0), ref.derailment_quotient(P3, Q3, 16203.0))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_runs_and_maxima(seed: int) -> None:
    P, Q = loads(seed)
    qp = criteria.derailment_quotient(P, Q, 16203.0)
    for thr in (0.0, 0.3, 0.8, 5.0, np.inf):
        assert criteria.exceedance_intervals(qp, thr) == ref.exceedance_intervals(qp, thr)
    assert criteria.exceedance_intervals(qp[:, 2], 0.3) == ref.exceedance_intervals(qp[:, 2], 0.3)
    with_inf = qp.copy()
    with_inf[5, 5] = np.inf  # infinite samples never exceed, as NaN
    assert criteria.exceedance_intervals(with_inf, 0.3) == ref.exceedance_intervals(with_inf, 0.3)
    a = signal(seed)
    a[50, 6] = a[20, 7] = np.nanmax(a) * (1 + 1e-12)  # a tie within the tolerance: earliest wins
    inf = a.copy()
    inf[7, 3], inf[9, 0] = np.inf, -np.inf  # infinite values are not maxima (numpy: not finite)
    only_inf = np.full((4, 2), np.nan)
    only_inf[1, 1], only_inf[2, 0] = -np.inf, 3.0
    for values in (a, qp, np.abs(a), -a, inf, only_inf, np.full((3, 2), -np.inf)[:, :1]):
        try:
            expected = ref._argmax(values, "x")
        except ParameterError:
            with pytest.raises(ParameterError):
                record._argmax(values, "x")
            continue
        assert record._argmax(values, "x") == expected
    with pytest.raises(ParameterError, match="the thing is undefined"):
        record._argmax(np.full((5, 3), np.nan), "the thing")


def test_rows_of_the_numpy_criteria() -> None:
    """Whole rows (summary, settled values, every limit set) equal those the numpy criteria
    gave for the same runs, including wheel lifts and overturns."""
    expected = json.loads(ROWS.read_text())
    cases = golden_cases()
    assert [e["case"] for e in expected] == [c.to_dict() for c in cases]
    outcomes = set()
    for case, exp in zip(cases, expected, strict=True):
        row = dict(run_case(case)["row"])
        row.pop("case_key")
        assert list(row) == list(exp["row"])
        assert json.dumps(row) == json.dumps(exp["row"]), case.label()
        outcomes.add(row["outcome"])
    assert {"completed", "wheel_lift", "overturned"} <= outcomes
