"""The streaming index kernel agrees with railwind.criteria sample by sample."""

from __future__ import annotations

import numpy as np
import pytest

from railwind import criteria
from railwind.criteria.streaming import I_LIFTED, I_OFFLOAD, I_OVERTURN, I_QP_INST, I_QP_MA, IndexStream

P_S = 16203.0
DT = 5e-4


def _record(n: int, seed: int, lift_fraction: float, spread: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    """Random wheel loads around P_s (relative standard deviation ``spread``, negative loads
    clipped to 0) with some wheels lifted (P = 0) and flange-like Q."""
    rng = np.random.default_rng(seed)
    P = P_S * (1.0 + spread * rng.standard_normal((n, 8)))
    P[rng.random((n, 8)) < lift_fraction] = 0.0
    P = np.maximum(P, 0.0)
    Q = 8000.0 * rng.standard_normal((n, 8))
    return P, Q


@pytest.mark.parametrize("lift_fraction", [0.0, 0.3, 0.7])
def test_stream_matches_criteria(lift_fraction):
    n, chunk = 1000, 200
    P, Q = _record(n + 1, 3, lift_fraction)
    qp = criteria.derailment_quotient(P, Q, P_S)
    ma = criteria.derailment_quotient_moving_average(qp, DT)
    off = criteria.offload_factor(P, P_S)
    d = np.abs(criteria.overturn_factor(P))
    stream = IndexStream(P_S, DT)
    first = stream.update_pq(P[:1], Q[:1]).copy()  # the start sample, as at reset
    assert first[I_OFFLOAD] == pytest.approx(np.nanmax(off[0]), rel=1e-14)
    for k in range(1, n + 1, chunk):
        sl = slice(k, k + chunk)
        out = stream.update_pq(P[sl], Q[sl])

        def nanmax(a):
            return np.nan if np.all(np.isnan(a)) else np.nanmax(a)

        for got, want in (
            (out[I_QP_MA], nanmax(ma[sl])),
            (out[I_QP_INST], nanmax(qp[sl])),
            (out[I_OFFLOAD], nanmax(off[sl])),
            (out[I_OVERTURN], nanmax(d[sl])),
        ):
            if np.isnan(want):
                assert np.isnan(got)
            else:
                assert got == pytest.approx(want, rel=1e-9, abs=1e-12)
        lifted = bool((P[sl] < criteria.MIN_LOAD_FRACTION * P_S).any())
        assert bool(out[I_LIFTED]) == lifted


def test_window_length_and_reset():
    stream = IndexStream(P_S, DT)
    assert stream.window == 100 and stream.need == 50
    P = np.full((99, 8), P_S)
    Q = np.full((99, 8), -0.5 * P_S)  # L wheels (s = +1) push outwards: Q/P = 0.5
    out = stream.update_pq(P, Q)
    assert np.isnan(out[I_QP_MA])  # fewer than 100 samples: no average yet (as criteria)
    assert out[I_QP_INST] == pytest.approx(0.5)
    out = stream.update_pq(P[:1], Q[:1])
    assert out[I_QP_MA] == pytest.approx(0.5)
    stream.reset()
    assert np.isnan(stream.update_pq(P[:1], Q[:1])[I_QP_MA])


@pytest.mark.parametrize("w_lanes", [6, 16, 40])
def test_block_streams_equal_single_streams_bit_for_bit(w_lanes):
    # a vector env feeds many streams from the batched kernel's block-major record
    # (n, rows, 8, W) at once: each stream must end in the same state with the same maxima as
    # its own IndexStream.update on its lane, over three calls (the window spans them; 301 rows
    # are three laps of the 100-sample ring and a bit, so the write positions differ by lane
    # after the first call), with lanes of different lengths (a vehicle that stopped early, one
    # of a single row: no sample after the first; one whose window fills at its last sample),
    # lifted wheels (none in two lanes, whose offload maxima are then not 1) and NaN forces. 16 lanes is the
    # kernel's block (W) read in place; 6 and 40 go through the copy to blocks of W.
    from railwind.criteria.streaming import update_streams
    from railwind.physics.equations import N_WHEEL_ROWS, W_P, W_Q

    n = 301
    lanes = np.array([0, 2, 3, 4, w_lanes - 1])
    n_rows = np.array([301, 301, 40, 1, 101])  # 101: the window fills at the last sample
    single = [IndexStream(P_S * (1 + 0.1 * j), DT) for j in range(len(lanes))]
    many = [IndexStream(P_S * (1 + 0.1 * j), DT) for j in range(len(lanes))]
    for call in range(3):
        rec = np.zeros((n, N_WHEEL_ROWS, 8, w_lanes))
        for v in range(w_lanes):
            calm = v in (0, w_lanes - 1)
            P, Q = _record(n, 10 * call + v, 0.0 if calm else 0.2, 0.2 if calm else 0.6)
            rec[:, W_P, :, v], rec[:, W_Q, :, v] = P, Q
        rec[7 + call, W_Q, 1, 2] = np.nan  # a NaN force: not a valid Q/P sample
        update_streams(many, rec, lanes, n_rows, first=1)
        for j, v in enumerate(lanes):
            want = single[j].update(rec[: n_rows[j], :, :, v], 1)
            assert np.array_equal(many[j].out, want, equal_nan=True)
            assert np.array_equal(many[j].ring, single[j].ring)
            assert np.array_equal(many[j].ring_valid, single[j].ring_valid)
            assert np.array_equal(many[j].state, single[j].state)
    assert np.isfinite(many[0].out[I_QP_MA]) and many[0].out[I_LIFTED] == 0.0 and many[1].out[I_LIFTED] == 1.0


def test_block_stream_kernel_uses_packed_vector_instructions():
    # issue 11: the lane loops of the block stream kernel must compile to packed (ymm/zmm)
    # arithmetic, not only be faster. A fresh compile (the cached one has no assembly to show)
    # with the kernel's own options; LLVM fully unrolled the 16-lane loops of short bodies and
    # left them scalar until the wheel loops moved inside the lane loop.
    import re

    from numba import njit

    from railwind.criteria import streaming
    from railwind.physics.batched import JIT_BATCH, W
    from railwind.physics.equations import N_WHEEL_ROWS

    fresh = njit(**dict(JIT_BATCH, cache=False))(streaming.chunk_indices_lanes.py_func)
    w = 4
    st = np.zeros(streaming._S_ROWS * W)
    fresh(np.zeros((3, N_WHEEL_ROWS, 8, W)), 1, 0, 1, np.ones(8), 0.05, w, 2, st, np.zeros(2 * w * 16 * W))
    asm = next(iter(fresh.inspect_asm().values()))
    packed_div = len(re.findall(r"\bvdivpd\s[^\n]*%[yz]mm", asm))
    assert packed_div >= 3, packed_div  # Q/P, offload, moving average, overturn: all packed
