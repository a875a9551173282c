"""The evaluation statistics (agents/stats.py) against closed forms and hand counts."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("statsmodels")
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from agents.stats import across_seeds, clopper_pearson, mcnemar_paired, paired_bootstrap  # noqa: E402


def test_clopper_pearson_closed_forms() -> None:
    # k = 0: the exact upper bound solves (1 - p)^n = alpha / 2, so p = 1 - (alpha / 2)^(1 / n)
    lo, hi = clopper_pearson(0, 2000)
    assert lo == 0.0
    assert hi == pytest.approx(1.0 - 0.025 ** (1.0 / 2000), rel=1e-9)
    # k = n mirrors it
    lo, hi = clopper_pearson(50, 50)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1.0 / 50), rel=1e-9)
    # 20 of 2000 (1 %): the interval holds the rate and its upper end is below 2 %
    lo, hi = clopper_pearson(20, 2000)
    assert lo < 0.01 < hi < 0.02


def test_mcnemar_counts_and_exact_p() -> None:
    a = np.array([1, 1, 1, 0, 0, 0, 0, 0, 1, 0], dtype=bool)
    b = np.array([0, 0, 1, 0, 1, 0, 0, 0, 0, 0], dtype=bool)
    m = mcnemar_paired(a, b)
    assert (m["a_only"], m["b_only"], m["both"]) == (3, 1, 1)
    # exact two-sided: 2 P(X <= 1), X ~ Bin(4, 1/2) = 2 * 5/16; one-sided "a worse": P(X >= 3) = 5/16
    assert m["p_two_sided"] == pytest.approx(10 / 16)
    assert m["p_a_worse"] == pytest.approx(5 / 16)
    assert mcnemar_paired(a, a)["p_two_sided"] == 1.0
    with pytest.raises(ValueError, match="shape"):
        mcnemar_paired(a, b[:5])


def test_paired_bootstrap_is_paired() -> None:
    rng = np.random.default_rng(0)
    base = rng.normal(100.0, 20.0, size=400)  # large spread shared by both policies
    a, b = base + 3.0 + rng.normal(0.0, 0.5, size=400), base
    r = paired_bootstrap(a, b, seed=1)
    # paired: the interval is about 0.5 / sqrt(400) * 2 wide around 3, not 20 / sqrt(200)
    assert r["ci_low"] < r["mean_diff"] < r["ci_high"]
    assert 2.8 < r["ci_low"] and r["ci_high"] < 3.2
    a[0] = math.nan  # unfinished episodes drop out of both
    assert paired_bootstrap(a, b, seed=1)["n"] == 399


def test_across_seeds_student_t() -> None:
    r = across_seeds([0.01, 0.02, 0.03])
    # t_{0.975, 2} = 4.302652729911275; std = 0.01; half-width = 4.3027 * 0.01 / sqrt(3)
    half = 4.302652729911275 * 0.01 / math.sqrt(3)
    assert r["mean"] == pytest.approx(0.02)
    assert r["ci_high"] - r["mean"] == pytest.approx(half, rel=1e-9)
    assert math.isnan(across_seeds([0.5])["ci_low"])
