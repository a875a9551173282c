"""Statistics of the evaluation harness: intervals and paired tests on per-episode results.

Every function takes plain arrays (one entry per episode; paired arrays share the episode
seeds) and returns floats, so ``evaluate.py`` can put them into JSON and Markdown.

* :func:`clopper_pearson`: exact binomial interval of a violation rate (statsmodels'
  ``proportion_confint(method="beta")``).
* :func:`mcnemar_paired`: McNemar's exact test on paired violations (statsmodels), plus the
  one-sided p-value that the first policy violates *more* often than the second.
* :func:`paired_bootstrap`: percentile-BCa bootstrap CI of the mean paired difference
  (``scipy.stats.bootstrap`` on the per-episode differences, which is the paired bootstrap).
* :func:`across_seeds`: mean and Student-t interval of a per-run figure over training seeds.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def clopper_pearson(k: int, n: int, alpha: float = 0.05) -> tuple[float, float]:
    """Exact (Clopper-Pearson) two-sided ``1 - alpha`` interval of a binomial rate ``k / n``."""
    from statsmodels.stats.proportion import proportion_confint

    if n <= 0:
        return (math.nan, math.nan)
    lo, hi = proportion_confint(int(k), int(n), alpha=alpha, method="beta")
    # statsmodels returns nan at k = 0 / k = n for the open side; the exact bound is 0 / 1 there
    return (0.0 if k == 0 else float(lo), 1.0 if k == n else float(hi))


def mcnemar_paired(viol_a: np.ndarray, viol_b: np.ndarray) -> dict[str, Any]:
    """McNemar's exact test of paired violations of policy a against policy b.

    Returns the discordant counts ``a_only`` (a violates, b does not) and ``b_only``, the
    two-sided exact p-value, and ``p_a_worse``: the one-sided exact p-value of "a violates more
    often than b" (binomial test of a_only out of a_only + b_only at 1/2). A large ``p_a_worse``
    (> 0.05) means the test does not find a less safe than b.
    """
    from scipy.stats import binomtest
    from statsmodels.stats.contingency_tables import mcnemar

    a = np.asarray(viol_a, dtype=bool)
    b = np.asarray(viol_b, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"paired arrays differ in shape: {a.shape} and {b.shape}")
    table = np.array([[np.sum(a & b), np.sum(a & ~b)], [np.sum(~a & b), np.sum(~a & ~b)]])
    n01, n10 = int(table[0, 1]), int(table[1, 0])
    if n01 + n10 == 0:
        p2, p1 = 1.0, 1.0
    else:
        p2 = float(mcnemar(table, exact=True).pvalue)
        p1 = float(binomtest(n01, n01 + n10, 0.5, alternative="greater").pvalue)
    return {"a_only": n01, "b_only": n10, "both": int(table[0, 0]), "p_two_sided": p2, "p_a_worse": p1}


def paired_bootstrap(
    x_a: np.ndarray, x_b: np.ndarray, seed: int = 0, n_resamples: int = 4999, confidence: float = 0.95
) -> dict[str, float]:
    """Bootstrap CI of mean(x_a - x_b) over the episodes where both are finite (paired)."""
    from scipy.stats import bootstrap

    a = np.asarray(x_a, dtype=float)
    b = np.asarray(x_b, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired arrays differ in shape: {a.shape} and {b.shape}")
    ok = np.isfinite(a) & np.isfinite(b)
    d = a[ok] - b[ok]
    if d.size < 2:
        return {
            "mean_diff": float(d.mean()) if d.size else math.nan,
            "ci_low": math.nan,
            "ci_high": math.nan,
            "n": int(d.size),
        }
    if np.all(d == d[0]):  # degenerate (BCa undefined): the interval is the point
        return {"mean_diff": float(d[0]), "ci_low": float(d[0]), "ci_high": float(d[0]), "n": int(d.size)}
    res = bootstrap(
        (d,),
        np.mean,
        n_resamples=n_resamples,
        confidence_level=confidence,
        method="BCa",
        rng=np.random.default_rng(seed),
    )
    ci = res.confidence_interval
    return {
        "mean_diff": float(d.mean()),
        "ci_low": float(ci.low),
        "ci_high": float(ci.high),
        "n": int(d.size),
    }


def across_seeds(values: np.ndarray, confidence: float = 0.95) -> dict[str, float]:
    """Mean and Student-t interval of one figure over training seeds (one value per run)."""
    from scipy.stats import t

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = int(v.size)
    if n == 0:
        return {"mean": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n": 0}
    m = float(v.mean())
    if n == 1:
        return {"mean": m, "ci_low": math.nan, "ci_high": math.nan, "n": 1}
    half = float(t.ppf(0.5 + confidence / 2.0, n - 1) * v.std(ddof=1) / math.sqrt(n))
    return {"mean": m, "ci_low": m - half, "ci_high": m + half, "n": n}
