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


@njit(cache=True, error_model="numpy", nogil=True)  # a vector env runs one call per block per thread
def chunk_indices_lanes(
    wheel, first, lanes, n_rows, rp, rq, P_s, sign, min_frac, rings, rings_valid, states, need, outs
):  # pragma: no cover
    """:func:`chunk_indices` of several vehicles whose records are the lanes of one block-major
    record, sample by sample across the vehicles (the record is read in memory order; a
    vehicle's lane view of it spreads each sample over many cache lines).

    ``wheel`` (n, rows, 8, W) holds the samples of lane ``lanes[j]`` of vehicle j at
    ``wheel[:n_rows[j], :, :, lanes[j]]`` (``BatchSimulator``'s record); ``P_s`` (m,), ``rings`` and
    ``rings_valid`` (m, w, 8), ``states`` (m, 2) and ``outs`` (m, N_OUT) are the per-vehicle
    arguments of :func:`chunk_indices`. Per vehicle the same operations in the same order as
    :func:`chunk_indices` (the same bits); the windows must be of one length w."""
    m = lanes.shape[0]
    w = rings.shape[1]
    nan = math.nan
    best = np.full((m, 4), nan)  # MA Q/P, Q/P, offload, |D|
    lifted = np.zeros(m)
    sums = np.zeros((m, 8))
    cnts = np.zeros((m, 8))
    for j in range(m):
        for r in range(w):
            for k in range(8):
                if rings_valid[j, r, k] != 0.0:
                    sums[j, k] += rings[j, r, k]
                    cnts[j, k] += 1.0
    for i in range(first, wheel.shape[0]):
        for j in range(m):
            if i >= n_rows[j]:
                continue
            v = lanes[j]
            thr = min_frac * P_s[j]
            pos = states[j, 1]
            for k in range(8):
                p = wheel[i, rp, k, v]
                qd = -sign[k] * wheel[i, rq, k, v]
                if qd < 0.0:
                    qd = 0.0
                valid = p >= thr and math.isfinite(qd)
                if not p >= thr:
                    lifted[j] = 1.0
                qp = qd / p if valid else nan
                if rings_valid[j, pos, k] != 0.0:
                    sums[j, k] -= rings[j, pos, k]
                    cnts[j, k] -= 1.0
                if valid:
                    rings[j, pos, k] = qp
                    rings_valid[j, pos, k] = 1.0
                    sums[j, k] += qp
                    cnts[j, k] += 1.0
                    if not qp <= best[j, 1]:
                        best[j, 1] = qp
                else:
                    rings[j, pos, k] = 0.0
                    rings_valid[j, pos, k] = 0.0
                off = (P_s[j] - p) / P_s[j]
                if not off <= best[j, 2] and off == off:
                    best[j, 2] = off
            states[j, 0] += 1
            states[j, 1] = pos + 1 if pos + 1 < w else 0
            if states[j, 0] >= w:
                for k in range(8):
                    if cnts[j, k] >= need:
                        ma = sums[j, k] / cnts[j, k]
                        if not ma <= best[j, 0]:
                            best[j, 0] = ma
            for q in range(4):
                pl = wheel[i, rp, 2 * q, v]
                pr = wheel[i, rp, 2 * q + 1, v]
                tot = pl + pr
                if tot > 0.0:
                    d = abs(pl - pr) / tot
                    if not d <= best[j, 3]:
                        best[j, 3] = d
    for j in range(m):
        outs[j, I_QP_MA] = best[j, 0]
        outs[j, I_QP_INST] = best[j, 1]
        outs[j, I_OFFLOAD] = best[j, 2]
        outs[j, I_OVERTURN] = best[j, 3]
        outs[j, I_LIFTED] = lifted[j]
        outs[j, I_N] = n_rows[j] - first


def update_streams(
    streams: list[IndexStream], wheel: np.ndarray, lanes: np.ndarray, n_rows: np.ndarray, first: int = 0
) -> None:
    """:meth:`IndexStream.update` of each stream on the first ``n_rows[j]`` samples of its lane
    ``lanes[j]`` of a block-major record ``wheel`` (n, rows, 8, W) (:func:`chunk_indices_lanes`,
    the same bits); each stream's ``out`` then holds its step maxima. The streams must share
    the window length."""
    w = streams[0].window
    if any(s.window != w or s.need != streams[0].need for s in streams):
        raise ValueError("update_streams: the streams must share one window length")
    rings = np.stack([s.ring for s in streams])
    valid = np.stack([s.ring_valid for s in streams])
    states = np.stack([s.state for s in streams])
    outs = np.empty((len(streams), N_OUT))
    p_s = np.array([s.P_s_N for s in streams])
    need = streams[0].need
    args = (W_P, W_Q, p_s, _SIGN, MIN_LOAD_FRACTION, rings, valid, states, need, outs)
    chunk_indices_lanes(wheel, first, lanes, n_rows, *args)
    for j, s in enumerate(streams):
        s.ring[:], s.ring_valid[:], s.state[:], s.out[:] = rings[j], valid[j], states[j], outs[j]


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
