"""Per-control-step running-safety indices, streamed across steps (njit).

The environments need, after every control step, the maxima over that step of the three indices
of :mod:`railwind.criteria`: the 0.05 s trailing moving average of Q/P (and its instantaneous
value), the offload factor and the wheelset overturn factor |D|. Calling the numpy functions of
:mod:`railwind.criteria` on each 200-sample chunk costs about 55 µs, 6 % of the 0.9 ms physics
step; this kernel does the same arithmetic in one pass in about 2 µs and carries the moving
average's window across steps (a ring buffer of the last w - 1 samples per wheel).

Definitions (identical to :mod:`railwind.criteria`, checked sample by sample in
``tests/criteria/test_streaming.py``):

* Q/P_k = max(-s_k Q_k, 0) / P_k where P_k >= 0.05 P_s, NaN (flagged: wheel lifted) otherwise;
* the moving average at a sample averages the valid samples of the trailing window of w samples;
  it is NaN while fewer than w samples have been seen since the reset or when fewer than
  ceil(0.5 w) of them are valid (``criteria.moving_average`` with its default
  ``min_valid_fraction``, :data:`~railwind.criteria.windows.MIN_VALID_FRACTION`); w is
  :data:`~railwind.criteria.windows.JNR_WINDOW_S` in samples
  (:func:`~railwind.criteria.windows.window_samples`);
* offload_k = (P_s - P_k) / P_s;
* D_j = (P_L - P_R) / (P_L + P_R) per wheelset, NaN where P_L + P_R <= 0.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from railwind.criteria.indices import MIN_LOAD_FRACTION, WHEEL_SIGN
from railwind.criteria.windows import JNR_WINDOW_S, samples_needed, window_samples
from railwind.physics.batched import JIT_BATCH, W, _prefer_wide_vectors
from railwind.physics.equations import W_P, W_Q

__all__ = [
    "I_QP_MA",
    "I_QP_INST",
    "I_OFFLOAD",
    "I_OVERTURN",
    "I_LIFTED",
    "I_N",
    "N_OUT",
    "IndexStream",
    "chunk_indices",
    "chunk_indices_lanes",
    "update_streams",
]

# Output slots of :func:`chunk_indices`.
I_QP_MA, I_QP_INST, I_OFFLOAD, I_OVERTURN, I_LIFTED, I_N = 0, 1, 2, 3, 4, 5
N_OUT = 6

_SIGN = np.ascontiguousarray(WHEEL_SIGN, dtype=np.float64)


@njit(cache=True, error_model="numpy")
def chunk_indices(
    wheel, first, rp, rq, P_s, sign, min_frac, ring, ring_valid, state, need, out
):  # pragma: no cover
    """Maxima of the indices over the samples ``wheel[first:]`` of one control step.

    Parameters
    ----------
    wheel : ndarray (n, rows, 8)
        Per-sample wheel quantities in time order (``Chunk.wheel``).
    first : int
        First row to use (1 skips the repeated start sample of a ``Simulator.advance`` chunk).
    rp, rq : int
        Rows of the wheel vertical load P and lateral force Q [N] in ``wheel``.
    P_s : float
        Static wheel load [N].
    sign : ndarray (8,)
        s_k of each wheel (+1 L, -1 R).
    min_frac : float
        Lift flag threshold as a fraction of P_s (0.05).
    ring, ring_valid : ndarray (w, 8)
        Ring buffer of the last w Q/P samples and their validity (w = window in samples).
    state : ndarray (2,) int64
        [samples seen since reset, ring write position]; updated in place.
    need : int
        Valid samples needed in a window, ceil(0.5 w).
    out : ndarray (N_OUT,)
        Receives max MA Q/P, max instantaneous Q/P, max offload, max |D| (NaN if no valid
        value), 1.0 if any wheel was flagged lifted, and the number of samples.
    """
    n = wheel.shape[0] - first
    w = ring.shape[0]
    nan = math.nan
    best_ma = nan
    best_qp = nan
    best_off = nan
    best_d = nan
    lifted = 0.0
    seen = state[0]
    pos = state[1]
    # exact window sums from the buffer (no drift over long episodes)
    sums = np.zeros(8)
    cnts = np.zeros(8)
    for r in range(w):
        for k in range(8):
            if ring_valid[r, k] != 0.0:
                sums[k] += ring[r, k]
                cnts[k] += 1.0
    thr = min_frac * P_s
    for i in range(first, wheel.shape[0]):
        for k in range(8):
            p = wheel[i, rp, k]
            qd = -sign[k] * wheel[i, rq, k]
            if qd < 0.0:
                qd = 0.0
            valid = p >= thr and math.isfinite(qd)
            if not p >= thr:
                lifted = 1.0
            qp = qd / p if valid else nan
            # drop the sample leaving the window, add the new one
            if ring_valid[pos, k] != 0.0:
                sums[k] -= ring[pos, k]
                cnts[k] -= 1.0
            if valid:
                ring[pos, k] = qp
                ring_valid[pos, k] = 1.0
                sums[k] += qp
                cnts[k] += 1.0
                if not qp <= best_qp:
                    best_qp = qp
            else:
                ring[pos, k] = 0.0
                ring_valid[pos, k] = 0.0
            off = (P_s - p) / P_s
            if not off <= best_off and off == off:
                best_off = off
        seen += 1
        pos += 1
        if pos == w:
            pos = 0
        if seen >= w:
            for k in range(8):
                if cnts[k] >= need:
                    m = sums[k] / cnts[k]
                    if not m <= best_ma:
                        best_ma = m
        for j in range(4):
            pl = wheel[i, rp, 2 * j]
            pr = wheel[i, rp, 2 * j + 1]
            tot = pl + pr
            if tot > 0.0:
                d = abs(pl - pr) / tot
                if not d <= best_d:
                    best_d = d
    state[0] = seen
    state[1] = pos
    out[I_QP_MA] = best_ma
    out[I_QP_INST] = best_qp
    out[I_OFFLOAD] = best_off
    out[I_OVERTURN] = best_d
    out[I_LIFTED] = lifted
    out[I_N] = n


# Rows (of W lanes each) of the per-lane state of chunk_indices_lanes: fed samples (+ first),
# static load, ring write position, samples seen, the step maxima, the lift flag, the window
# sums and counts per wheel.
_S_NROWS, _S_PS, _S_POS, _S_SEEN, _S_MA, _S_QP, _S_OFF, _S_D, _S_LIFT = range(9)
_S_SUM = 9
_S_CNT = _S_SUM + 8
_S_ROWS = _S_CNT + 8


@njit(**JIT_BATCH)
def _rotate_lane(ring, w, v, by):  # pragma: no cover
    """Rotate lane ``v``'s ring (Q/P and validity rows) so that position r holds what position
    (r + by) mod w held, through the scratch copy after the ring's w positions."""
    row = 16 * W
    tmp0 = w * row
    src = by
    for r in range(w):
        for k in range(16):
            ring[tmp0 + r * row + k * W + v] = ring[src * row + k * W + v]
        src = src + 1 if src + 1 < w else 0
    for r in range(w):
        for k in range(16):
            ring[r * row + k * W + v] = ring[tmp0 + r * row + k * W + v]


@njit(**JIT_BATCH)
def _ring_in(st, ring, w):  # pragma: no cover
    """Start of :func:`chunk_indices_lanes`: per lane the window sums in the ring's physical
    order (as :func:`chunk_indices`), the ring rotated to start at the lane's write position,
    the step maxima reset."""
    row = 16 * W
    nan = math.nan
    for v in range(W):
        for r in range(w):
            for k in range(8):
                if ring[r * row + (8 + k) * W + v] != 0.0:
                    st[(_S_SUM + k) * W + v] += ring[r * row + k * W + v]
                    st[(_S_CNT + k) * W + v] += 1.0
        _rotate_lane(ring, w, v, int(st[_S_POS * W + v]))
        st[_S_MA * W + v] = nan
        st[_S_QP * W + v] = nan
        st[_S_OFF * W + v] = nan
        st[_S_D * W + v] = nan
        st[_S_LIFT * W + v] = 0.0


@njit(**JIT_BATCH)
def _ring_out(st, ring, w):  # pragma: no cover
    """End of :func:`chunk_indices_lanes`: each lane's ring rotated back (its first position to
    the lane's start position)."""
    for v in range(W):
        start = int(st[_S_POS * W + v])
        _rotate_lane(ring, w, v, (w - start) % w)


@njit(**JIT_BATCH)  # nogil: a vector env runs one call per block per thread
def chunk_indices_lanes(wheel, first, rp, rq, sign, min_frac, w, need, st, ring):  # pragma: no cover
    """:func:`chunk_indices` of the vehicles in the W lanes of one block-major record, all lanes
    in one pass with the lanes innermost, so that LLVM vectorises across them: branch-free
    selects, and every per-lane quantity a row of W values at a constant offset in one of two
    flat arrays (``st``: the state rows ``_S_*``; ``ring``: per ring position 8 rows of Q/P and
    8 of their validity, then a scratch copy of it all), so that the lane loops need no alias
    checks within an array. A lane's ring is rotated to start at its write position for the
    call, so that every lane writes the same ring position at a sample.

    ``wheel`` (n, rows, 8, W) holds lane v's samples at ``wheel[:n_v, :, :, v]``
    (``BatchSimulator``'s record), n_v = ``st[_S_NROWS, v]``; n_v <= ``first`` leaves lane v
    as it is. Per lane the same operations in the same order as :func:`chunk_indices` (the same
    bits): an update it skips is a kept value here, never an added or subtracted 0.0."""
    _prefer_wide_vectors()
    n = wheel.shape[0]
    row = 16 * W  # one ring position: 8 Q/P rows, then 8 validity rows
    nan = math.nan
    inf = math.inf
    _ring_in(st, ring, w)
    fw = float(w)
    # Samples in laps of the ring. Every index inside a lane loop is a constant row offset plus
    # the lane, in a 1-d view made outside it (the sample's ring position, its wheel rows): a
    # computed index would carry numba's negative-index wraparound, a select that leaves the
    # address non-affine, and the loop scalar.
    i0 = first
    while i0 < n:
        for pos in range(min(w, n - i0)):
            i = i0 + pos
            fi = float(i)
            rg = ring[pos * row : (pos + 1) * row]
            for k in range(8):
                sk = -sign[k]
                pk = wheel[i, rp, k]
                qk = wheel[i, rq, k]
                for v in range(W):
                    act = fi < st[_S_NROWS * W + v]
                    p = pk[v]
                    qd = sk * qk[v]
                    qd = 0.0 if qd < 0.0 else qd
                    ps = st[_S_PS * W + v]
                    ok = p >= min_frac * ps
                    valid = ok & (abs(qd) < inf)
                    lift = st[_S_LIFT * W + v]
                    st[_S_LIFT * W + v] = 1.0 if act & (not ok) else lift
                    ratio = qd / p
                    qp = ratio if valid else nan
                    old = rg[k * W + v]
                    old_valid = rg[(8 + k) * W + v]
                    drop = act & (old_valid != 0.0)
                    add = act & valid
                    s0 = st[(_S_SUM + k) * W + v]
                    s1 = s0 - old if drop else s0
                    st[(_S_SUM + k) * W + v] = s1 + qp if add else s1
                    c0 = st[(_S_CNT + k) * W + v]
                    c1 = c0 - 1.0 if drop else c0
                    st[(_S_CNT + k) * W + v] = c1 + 1.0 if add else c1
                    rg[k * W + v] = (qp if valid else 0.0) if act else old
                    rg[(8 + k) * W + v] = (1.0 if valid else 0.0) if act else old_valid
                    bq = st[_S_QP * W + v]
                    st[_S_QP * W + v] = qp if add & (not qp <= bq) else bq
                    off = (ps - p) / ps
                    bo = st[_S_OFF * W + v]
                    st[_S_OFF * W + v] = off if act & (not off <= bo) & (off == off) else bo
            # one lane loop for the rest of the sample, the wheels unrolled inside it: a lane loop
            # around a short body is unrolled whole by LLVM and then left scalar (numba runs no
            # SLP vectoriser)
            pl_rows = wheel[i, rp]
            for v in range(W):
                act = fi < st[_S_NROWS * W + v]
                seen = st[_S_SEEN * W + v] + 1.0 if act else st[_S_SEEN * W + v]
                st[_S_SEEN * W + v] = seen
                bm = st[_S_MA * W + v]
                for k in range(8):
                    c = st[(_S_CNT + k) * W + v]
                    ma = st[(_S_SUM + k) * W + v] / c
                    bm = ma if act & (seen >= fw) & (c >= need) & (not ma <= bm) else bm
                st[_S_MA * W + v] = bm
                bd = st[_S_D * W + v]
                for q in range(4):
                    pl = pl_rows[2 * q, v]
                    pr = pl_rows[2 * q + 1, v]
                    tot = pl + pr
                    d = abs(pl - pr) / tot
                    bd = d if act & (tot > 0.0) & (not d <= bd) else bd
                st[_S_D * W + v] = bd
        i0 += w
    _ring_out(st, ring, w)


def update_streams(
    streams: list[IndexStream], wheel: np.ndarray, lanes: np.ndarray, n_rows: np.ndarray, first: int = 0
) -> None:
    """:meth:`IndexStream.update` of each stream on the first ``n_rows[j]`` samples of its lane
    ``lanes[j]`` of a block-major record ``wheel`` (n, rows, 8, L) (:func:`chunk_indices_lanes`,
    the same bits); each stream's ``out`` then holds its step maxima. The streams must share
    the window length; a lane feeds at most one stream. A record of L != W lanes
    (:data:`railwind.physics.batched.W`) is copied to blocks of W first."""
    w = streams[0].window
    if any(s.window != w or s.need != streams[0].need for s in streams):
        raise ValueError("update_streams: the streams must share one window length")
    n_l = wheel.shape[3]
    lanes = np.asarray(lanes)
    if len(set(lanes.tolist())) != len(lanes) or lanes.min() < 0 or lanes.max() >= n_l:
        raise ValueError(f"update_streams: lanes {lanes.tolist()} must be distinct lanes of 0..{n_l - 1}")
    if n_l != W or wheel.dtype != np.float64 or not wheel.flags.c_contiguous:
        for b0 in range(0, n_l, W):
            mine = (lanes >= b0) & (lanes < b0 + W)
            if mine.any():
                block = np.zeros((wheel.shape[0], wheel.shape[1], 8, W))
                block[..., : min(W, n_l - b0)] = wheel[..., b0 : b0 + W]
                mine_streams = [s for s, m in zip(streams, mine, strict=True) if m]
                update_streams(mine_streams, block, lanes[mine] - b0, n_rows[mine], first)
        return
    st = np.zeros((_S_ROWS, W))
    ring = np.zeros((2, w, 2, 8, W))  # per position Q/P and validity rows; a scratch copy
    st[_S_PS] = 1.0  # lanes not fed: a unit load (their values are not read)
    for s, v, r in zip(streams, lanes, n_rows, strict=True):
        st[_S_NROWS, v], st[_S_PS, v], st[_S_POS, v], st[_S_SEEN, v] = r, s.P_s_N, s.state[1], s.state[0]
        ring[0, :, 0, :, v], ring[0, :, 1, :, v] = s.ring, s.ring_valid
    need = streams[0].need
    chunk_indices_lanes(wheel, first, W_P, W_Q, _SIGN, MIN_LOAD_FRACTION, w, need, st.ravel(), ring.ravel())
    for s, v, r in zip(streams, lanes, n_rows, strict=True):
        fed = int(r) - first
        s.out[:] = st[_S_MA : _S_LIFT + 1, v].tolist() + [fed]  # I_QP_MA .. I_LIFTED, I_N
        if fed <= 0:  # no sample: as chunk_indices, the state stays
            continue
        s.ring[:], s.ring_valid[:] = ring[0, :, 0, :, v], ring[0, :, 1, :, v]
        s.state[0], s.state[1] = int(st[_S_SEEN, v]), (int(s.state[1]) + fed) % w


class IndexStream:
    """Streams per-step index maxima over an episode (the moving average spans steps).

    Parameters
    ----------
    P_s_N : float
        Static wheel load [N].
    sample_dt_s : float
        Spacing of the samples fed to :meth:`update` [s].
    window_s : float, default :data:`~railwind.criteria.windows.JNR_WINDOW_S`
        Q/P averaging window [s] (0.05 s, the Japanese criterion).
    """

    def __init__(self, P_s_N: float, sample_dt_s: float, window_s: float = JNR_WINDOW_S) -> None:
        self.P_s_N = float(P_s_N)
        self.window = window_samples(window_s, sample_dt_s)
        self.need = samples_needed(self.window)
        self.ring = np.zeros((self.window, 8))
        self.ring_valid = np.zeros((self.window, 8))
        self.state = np.zeros(2, dtype=np.int64)
        self.out = np.zeros(N_OUT)

    def reset(self) -> None:
        self.ring[:] = 0.0
        self.ring_valid[:] = 0.0
        self.state[:] = 0

    def update(self, wheel: np.ndarray, first: int = 0) -> np.ndarray:
        """Feed the samples ``wheel[first:]`` of a (n, rows, 8) array whose rows ``W_P`` and
        ``W_Q`` are P and Q (``Chunk.wheel`` layout); return the N_OUT step maxima (a view of
        a buffer that the next call overwrites)."""
        chunk_indices(
            wheel,
            first,
            W_P,
            W_Q,
            self.P_s_N,
            _SIGN,
            MIN_LOAD_FRACTION,
            self.ring,
            self.ring_valid,
            self.state,
            self.need,
            self.out,
        )
        return self.out

    def update_pq(self, P: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Feed P and Q arrays (n, 8) [N]; as :meth:`update`."""
        wheel = np.zeros((np.shape(P)[0], max(W_P, W_Q) + 1, 8))
        wheel[:, W_P, :] = P
        wheel[:, W_Q, :] = Q
        return self.update(wheel)
