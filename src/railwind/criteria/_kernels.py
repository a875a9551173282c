"""Compiled loops of the criteria: the same IEEE operations, in the same order, as numpy's.

Each kernel computes what a numpy expression of :mod:`~railwind.criteria.indices`,
:mod:`~railwind.criteria.windows` or :mod:`~railwind.criteria.record` computed before (kept in
``tests/criteria/numpy_reference.py``), element by element, in one pass over the record instead
of one numpy pass (and one temporary array) per operation: a 1000 m record at 120 km/h has
60 000 samples of 8 wheels, and the summary plus the four limit sets took about 80 ms per run in
numpy, most of it in temporaries. Sums run in numpy's order: ``np.cumsum`` along the time axis
is a sequential accumulation that starts with the first element itself (not ``0 + x``), while
``sum`` over an axis starts from +0.0 (so that -0.0 terms sum to +0.0) and adds the wheels
left to right. No fast-math: NaN marks invalid samples.

The kernels take validated 2-D float64 arrays (time, column); the public functions validate and
reshape.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, error_model="numpy", nogil=True)


@njit(**_JIT)
def quotient(P, Q, sign, thr):  # pragma: no cover
    """``max(-s_k Q_k, 0) / P_k`` where ``P_k >= thr`` and the numerator is finite, else NaN
    (:func:`~railwind.criteria.derailment_quotient`)."""
    n, m = P.shape
    out = np.empty((n, m))
    for i in range(n):
        for k in range(m):
            q = -sign[k] * Q[i, k]
            # np.maximum(q, 0.0): NaN propagates, and -0.0 becomes +0.0 as in numpy
            qd = q if (q > 0.0 or q != q) else 0.0
            p = P[i, k]
            out[i, k] = qd / p if (p >= thr and math.isfinite(qd)) else math.nan
    return out


@njit(**_JIT)
def _offsets(a, valid_all):  # pragma: no cover
    """First valid value of each column (0 for all-invalid columns; the first row if every
    sample is valid), as ``windows._column_offset``."""
    n, m = a.shape
    off = np.zeros(m)
    for k in range(m):
        if valid_all:
            off[k] = a[0, k]
            continue
        for i in range(n):
            if math.isfinite(a[i, k]):
                off[k] = a[i, k]
                break
    return off


@njit(**_JIT)
def all_finite(a):  # pragma: no cover
    """True if no element of the 2-D array ``a`` is NaN or infinite."""
    n, m = a.shape
    for i in range(n):
        for k in range(m):
            if not math.isfinite(a[i, k]):
                return False
    return True


@njit(**_JIT)
def any_inf(a):  # pragma: no cover
    """True if an element of the 2-D array ``a`` is +-inf (NaN is not)."""
    n, m = a.shape
    for i in range(n):
        for k in range(m):
            if math.isinf(a[i, k]):
                return True
    return False


@njit(**_JIT)
def moving_average(a, w, need, first):  # pragma: no cover
    """NaN-aware moving average of ``a`` (n, m) over windows of ``w`` samples, the mean of
    window j (samples j ... j + w - 1) stored at row ``first + j`` (``windows.moving_average``:
    running sums of the deviation from the column offset, mean of the valid samples where at
    least ``need`` are valid)."""
    n, m = a.shape
    out = np.full((n, m), math.nan)
    if w > n:
        return out
    valid_all = all_finite(a)
    off = _offsets(a, valid_all)
    # running sums per column, row 0 = the concatenated zero row; the columns are independent
    # chains, so the inner loop runs across them
    cs = np.empty((n + 1, m))
    cn = np.empty((n + 1, m), dtype=np.int64)
    cs[0, :] = 0.0
    cn[0, :] = 0
    for i in range(n):
        for k in range(m):
            x = a[i, k]
            ok = math.isfinite(x)
            d = x - off[k] if ok else 0.0
            cs[i + 1, k] = d if i == 0 else cs[i, k] + d  # np.cumsum starts with the element itself
            cn[i + 1, k] = cn[i, k] + (1 if ok else 0)
    for j in range(n - w + 1):
        for k in range(m):
            s = cs[j + w, k] - cs[j, k]
            if valid_all:
                mean = s / float(w)
            else:
                c = cn[j + w, k] - cn[j, k]
                mean = s / float(c) if c >= need else math.nan
            out[first + j, k] = mean + off[k]
    return out


@njit(**_JIT)
def sliding_mean(a, v, dt, L, frac):  # pragma: no cover
    """Trailing distance-weighted mean of ``a`` (n, m) over ``L`` metres of track at speeds
    ``v`` (n,) [m/s] and step ``dt`` [s] (``windows.sliding_mean_distance``)."""
    n, m = a.shape
    out = np.full((n, m), math.nan)
    if n == 0:
        return out
    ds = np.empty(n)
    W = np.empty(n + 1)  # cumulated distance, W[0] = 0
    W[0] = 0.0
    for i in range(n):
        ds[i] = v[i] * dt
        W[i + 1] = ds[i] if i == 0 else W[i] + ds[i]
    tol = 1e-9 * L
    valid_all = all_finite(a)
    off = _offsets(a, valid_all)
    cx = np.empty((n + 1, m))
    cv = np.empty((n + 1, m))
    cx[0, :] = 0.0
    cv[0, :] = 0.0
    for i in range(n):
        for k in range(m):
            x = a[i, k]
            ok = math.isfinite(x)
            d = (x - off[k] if ok else 0.0) * ds[i]
            vd = ds[i] if ok else 0.0 * ds[i]
            cx[i + 1, k] = d if i == 0 else cx[i, k] + d
            cv[i + 1, k] = vd if i == 0 else cv[i, k] + vd
    p = 0
    for i in range(n):
        x = W[i + 1] - L - tol
        while p < n + 1 and W[p] < x:  # np.searchsorted(W, x, side="left"), x increasing
            p += 1
        covered = W[i + 1] - W[p]
        if not W[i + 1] >= L - tol:
            continue
        lim = frac * covered * (1.0 - 1e-12)
        for k in range(m):
            c = covered if valid_all else cv[i + 1, k] - cv[p, k]
            if c > 0.0 and c >= lim:
                out[i, k] = (cx[i + 1, k] - cx[p, k]) / c + off[k]
    return out


@njit(**_JIT)
def argmax(values, rtol):  # pragma: no cover
    """(time index, column) of the NaN-ignoring maximum of ``values`` (n, m), ties within
    ``rtol`` going to the earliest time, then the lowest column; (-1, -1) if all are NaN
    (``record._argmax``)."""
    n, m = values.shape
    # per-column maxima first (NaN never compares greater; independent across the columns, so
    # the inner loop vectorises), then the maximum of the finite ones
    tops = np.full(m, -math.inf)
    for i in range(n):
        for k in range(m):
            x = values[i, k]
            tops[k] = x if x > tops[k] else tops[k]
    top = -math.inf
    for k in range(m):
        top = max(top, tops[k])
    if not math.isfinite(top):  # +-inf or nothing finite above -inf: the exact finite scan
        top = -math.inf
        seen = False
        for i in range(n):
            for k in range(m):
                x = values[i, k]
                if math.isfinite(x):
                    seen = True
                    top = max(top, x)
        if not seen:
            return -1, -1
    low = top - rtol * max(abs(top), 1e-300)
    for i in range(n):
        for k in range(m):
            x = values[i, k]
            if math.isfinite(x) and x >= low:
                return i, k
    return -1, -1  # not reached: the maximum itself is >= low


@njit(**_JIT)
def overturn(P, level):  # pragma: no cover
    """Signed overturn factor of (n, 8) wheel loads at ``level`` 0 (wheelset), 1 (bogie) or
    2 (vehicle): (left - right) / (left + right), NaN where the sum is not positive
    (``indices.overturn_factor``; the bogie sums its two wheelsets, the vehicle its four,
    left to right)."""
    n = P.shape[0]
    groups = 4 if level == 0 else (2 if level == 1 else 1)
    per = 4 // groups
    out = np.empty((n, groups))
    for i in range(n):
        for g in range(groups):
            w0 = g * per
            left = P[i, 2 * w0]
            right = P[i, 2 * w0 + 1]
            if per > 1:  # numpy's sum over wheelsets starts from +0.0: -0.0 sums to +0.0
                left = 0.0 + left
                right = 0.0 + right
            for w in range(w0 + 1, w0 + per):
                left = left + P[i, 2 * w]
                right = right + P[i, 2 * w + 1]
            total = left + right
            out[i, g] = (left - right) / total if total > 0.0 else math.nan
    return out


@njit(**_JIT)
def runs_above(a, threshold):  # pragma: no cover
    """(column, start, stop) rows of the runs of ``a > threshold`` (NaN and infinities never
    exceed) per column, sorted by column then start (``windows.exceedance_intervals``)."""
    n, m = a.shape
    start = np.full(m, -1, dtype=np.int64)  # start of the open run of each column, -1: none
    found = np.empty((0, 3), dtype=np.int64)
    rows = []
    for i in range(n + 1):
        for k in range(m):
            above = i < n and math.isfinite(a[i, k]) and a[i, k] > threshold
            if above and start[k] < 0:
                start[k] = i
            elif not above and start[k] >= 0:
                rows.append((k, start[k], i))
                start[k] = -1
    found = np.empty((len(rows), 3), dtype=np.int64)
    for r in range(len(rows)):
        found[r, 0], found[r, 1], found[r, 2] = rows[r]
    # closed in time order; numpy lists them by column, then start
    order = np.argsort(found[:, 0] * (n + 1) + found[:, 1], kind="mergesort")
    return found[order]


@njit(**_JIT)
def bogie_side_unloading(P, P_s):  # pragma: no cover
    """``1 - (P_front + P_rear) / (2 P_s)`` per bogie and side, (n, 4) in the order t1L, t1R,
    t2L, t2R (``indices.bogie_side_unloading``: the two wheelsets of a bogie summed front to
    rear)."""
    n = P.shape[0]
    out = np.empty((n, 4))
    two_ps = 2.0 * P_s
    for i in range(n):
        for b in range(2):
            for side in range(2):
                pair = (0.0 + P[i, 4 * b + side]) + P[i, 4 * b + 2 + side]  # a numpy sum: from +0.0
                out[i, 2 * b + side] = 1.0 - pair / two_ps
    return out


@njit(**_JIT)
def side_sums(Q):  # pragma: no cover
    """``Q_L + Q_R`` of each wheelset of (n, 8) wheel forces, (n, 4)
    (``indices.wheelset_lateral_force``)."""
    n = Q.shape[0]
    out = np.empty((n, 4))
    for i in range(n):
        for w in range(4):
            out[i, w] = (0.0 + Q[i, 2 * w]) + Q[i, 2 * w + 1]  # numpy's sum starts from +0.0
    return out


@njit(**_JIT)
def sample_fractions(P, Q, F, thr):  # pragma: no cover
    """Samples (rows) with a wheel below ``thr`` (lifted), with a NaN in P or Q (invalid), and
    with a non-zero flange force (``F`` may have no rows: not counted)."""
    n, m = P.shape
    lifted = invalid = flange = 0
    for i in range(n):
        lf = inv = fl = False
        for k in range(m):
            p = P[i, k]
            lf = lf or p < thr
            inv = inv or p != p or Q[i, k] != Q[i, k]
            if F.shape[0]:
                fl = fl or abs(F[i, k]) > 0.0
        lifted += lf
        invalid += inv
        flange += fl
    return lifted, invalid, flange
