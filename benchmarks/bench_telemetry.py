"""Benchmark of the rerun recordings (issue 5). A script, not a test: prints figures and ratios.

For each case (a 10 s run at 120 km/h in the default cross-wind, the paper's worst case at
300 km/h, 90°, low irregularities, nonlinear creep, 10 s, and the same 10 s at the full
integration rate), it prints, as medians of repeats on one core:

* the simulation time of ``railwind.simulate`` (numba kernels already compiled),
* the time of ``record_result`` and its ratio to the simulation time (the recording overhead),
* the file size and the number of rows per entity.

A fourth case is a whole default run (1000 m statistics window at 120 km/h, 33 s simulated).

The first ``record_result`` in a process also pays ``import rerun`` (printed separately).

Run: ``python benchmarks/bench_telemetry.py [--repeats 5] [--json]`` (about 30 s).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

CASES = {
    "120 km/h, 17.2 m/s at 90°, 10 s, 50 Hz": dict(speed=120.0, kw={}, rate=50.0),
    "worst case 300 km/h, 90°, low irr., nonlinear creep, 10 s, 50 Hz": dict(
        speed=300.0, kw=dict(creep="nonlinear", irregularities="low"), rate=50.0
    ),
    "worst case, 10 s, full rate (2000 Hz)": dict(
        speed=300.0, kw=dict(creep="nonlinear", irregularities="low"), rate=None
    ),
    "120 km/h, 10 m/s at 90°, default 1000 m window (33 s), 50 Hz": dict(
        speed=120.0,
        kw=dict(wind_speed_ms=10.0, duration_s=None, eval_length_m=1000.0),
        rate=50.0,
    ),
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration-s", type=float, default=10.0)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    import railwind

    railwind.simulate(120.0, duration_s=0.1, eval_length_m=10.0)  # compile / load the cache
    t0 = time.perf_counter()
    import rerun  # noqa: F401

    from railwind.telemetry import record_result

    import_s = time.perf_counter() - t0
    out: dict[str, dict] = {"import_rerun_s": {"value": import_s}}
    with tempfile.TemporaryDirectory() as tmp:
        for label, case in CASES.items():
            sim_t, rec_t = [], []
            for i in range(args.repeats):
                t0 = time.perf_counter()
                kw = dict(
                    wind_angle_deg=90.0, wind_speed_ms=17.2, duration_s=args.duration_s, eval_length_m=10.0
                )
                kw.update(case["kw"])
                r = railwind.simulate(case["speed"], **kw)
                sim_t.append(time.perf_counter() - t0)
                path = Path(tmp) / f"{i}.rrd"
                t0 = time.perf_counter()
                record_result(r, path, display_rate_hz=case["rate"])
                rec_t.append(time.perf_counter() - t0)
            sim_s, rec_s = statistics.median(sim_t), statistics.median(rec_t)
            n_rows = r.t_s.size if case["rate"] is None else None
            out[label] = {
                "simulated_s": float(r.t_s[-1]),
                "outcome": r.outcome,
                "simulate_s": sim_s,
                "record_s": rec_s,
                "overhead": rec_s / sim_s,
                "file_MB": path.stat().st_size / 1e6,
                "samples": int(r.t_s.size),
                "rows_per_entity": n_rows or int(round(r.t_s[-1] * case["rate"])) + 1,
            }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"import rerun (first recording in a process only): {import_s:.3f} s")
    print(f"medians of {args.repeats} repeats\n")
    for label, o in out.items():
        if label == "import_rerun_s":
            continue
        print(label)
        print(
            f"  simulated {o['simulated_s']:.2f} s ({o['outcome']}), {o['samples']} samples, "
            f"~{o['rows_per_entity']} rows per entity"
        )
        print(
            f"  simulate {o['simulate_s']:.3f} s, record {o['record_s']:.3f} s, "
            f"overhead {100 * o['overhead']:.1f} % of the simulation time"
        )
        print(f"  file {o['file_MB']:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
