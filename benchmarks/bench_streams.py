"""Benchmark of the index streams (issue 11): a vector env's block pass against per-env streams.

One block of W = 16 lanes of a 2,001-sample record (the 1 s control step at 5e-4 s, plus the
repeated first sample), random loads and forces with lifted wheels. Timed, interleaved over
rounds, medians, one thread:

* ``block``: :func:`railwind.criteria.streaming.update_streams`, all 16 streams in one pass of
  the lane-vectorised kernel (what the native vector env runs per block);
* ``per-env``: :meth:`IndexStream.update` of each stream on its lane's view of the same record
  (what a single env runs on its own chunk, here strided as in the block record).

Both must leave the streams in the same state with the same maxima (checked). Prints ns per
vehicle-sample and the ratio.

Run: ``python benchmarks/bench_streams.py`` (a few seconds); ``--json`` prints a JSON object last.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from railwind.criteria.streaming import IndexStream, update_streams
from railwind.physics.batched import W
from railwind.physics.equations import N_WHEEL_ROWS, W_P, W_Q

P_S_N, DT_S, N_SAMPLES = 16203.0, 5e-4, 2001


def record(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rec = np.zeros((N_SAMPLES, N_WHEEL_ROWS, 8, W))
    P = P_S_N * (1.0 + 0.4 * rng.standard_normal((N_SAMPLES, 8, W)))
    P[rng.random(P.shape) < 0.02] = 0.0
    rec[:, W_P] = np.maximum(P, 0.0)
    rec[:, W_Q] = 6000.0 * rng.standard_normal((N_SAMPLES, 8, W))
    return rec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=21)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rec = record(0)
    lanes, rows = np.arange(W), np.full(W, N_SAMPLES)
    block = [IndexStream(P_S_N, DT_S) for _ in range(W)]
    single = [IndexStream(P_S_N, DT_S) for _ in range(W)]
    times: dict[str, list[float]] = {"block": [], "per-env": []}
    for r in range(args.rounds + 1):  # round 0 compiles / loads the kernels
        t0 = time.perf_counter()
        update_streams(block, rec, lanes, rows, first=1)
        t1 = time.perf_counter()
        for v, s in enumerate(single):
            s.update(rec[:, :, :, v], 1)
        t2 = time.perf_counter()
        if r:
            times["block"].append(t1 - t0)
            times["per-env"].append(t2 - t1)
        for a, b in zip(block, single, strict=True):
            same = np.array_equal(a.out, b.out, equal_nan=True) and np.array_equal(a.ring, b.ring)
            if not (same and np.array_equal(a.state, b.state)):
                raise SystemExit("block and per-env streams differ")
    per = W * (N_SAMPLES - 1)
    med = {k: statistics.median(v) / per * 1e9 for k, v in times.items()}
    ratio = statistics.median(b / a for a, b in zip(times["block"], times["per-env"], strict=True))
    print(
        f"index streams, one block of {W} lanes x {N_SAMPLES - 1} samples, {args.rounds} interleaved rounds, "
        f"medians: block pass {med['block']:.1f} ns, per-env streams {med['per-env']:.1f} ns per "
        f"vehicle-sample; per-env / block = {ratio:.2f}x; same states and maxima: True"
    )
    if args.json:
        print(
            json.dumps(
                {
                    "block_ns_per_vehicle_sample": med["block"],
                    "per_env_ns_per_vehicle_sample": med["per-env"],
                    "ratio": ratio,
                }
            )
        )


if __name__ == "__main__":
    main()
