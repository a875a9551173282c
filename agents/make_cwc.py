"""Characteristic wind curve of the agents' scenario, cached as CSV for the rule-based advisory.

The rule-based baseline (``agents/baselines.py::CWCAdvisory``) needs U_crit(V, theta): the mean
wind speed at which the paper's limits (Q/P, dP/P_s, D at 0.8, the env's cost limit) are first
reached at vehicle speed V and wind angle theta. This script asks the analyzer
(:func:`railwind.analysis.run_cwc`) for it on the scenario's critical track (the R = 6250 m
curve with cant 0.0873 rad, worse of both wind directions), with the scenario's aerodynamic
table and irregularity level, and turbulent wind (the env's wind is turbulent), then copies the
summary to ``agents/data/cwc_<name>.csv`` (committed; the full case store stays in ``out/``).

    python agents/make_cwc.py                     # the committed table (about 5-10 min, 2 cores)
    python agents/make_cwc.py --speeds 60 140 --angles 90 --out out/cwc_tiny --csv /tmp/c.csv
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_CSV = HERE / "data" / "cwc_low_yaw_turbulent.csv"


def main(argv: list[str] | None = None) -> int:
    from railwind.analysis import CWCConfig, run_cwc

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--speeds", type=float, nargs="+", default=[20, 40, 60, 70, 90, 100, 110, 120, 130, 140])
    p.add_argument("--angles", type=float, nargs="+", default=[30, 60, 90, 120, 150])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--aero-table", default="low_yaw")
    p.add_argument("--irregularities", default="low")
    p.add_argument("--eval-length-m", type=float, default=300.0)
    p.add_argument("--tol-ms", type=float, default=0.5)
    p.add_argument("--u-max-ms", type=float, default=30.0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default="out/agents_cwc", help="analyzer output (case store, plots)")
    p.add_argument("--csv", default=str(DEFAULT_CSV), help="where to copy the summary table")
    args = p.parse_args(argv)
    cfg = CWCConfig(
        speeds_kmh=tuple(args.speeds),
        angles_deg=tuple(args.angles),
        scenario="turbulent",
        criterion="paper",
        irregularities=args.irregularities,
        seeds=tuple(args.seeds),
        u_max_ms=args.u_max_ms,
        tol_ms=args.tol_ms,
        aero_table=args.aero_table,
        eval_length_m=args.eval_length_m,
        radius_m=6250.0,
        cant_rad=0.0873,
    )
    res = run_cwc(cfg, args.out, workers=args.workers, progress=False)
    # An errored case (e.g. railwind.simulate's start equilibrium failing: it did at 80 km/h on
    # this curve) comes back from run_cwc as "unsafe_without_wind" with no criterion value;
    # that is not a verdict, so the speed is dropped from the table rather than read as U_crit = 0.
    bad = res.by_direction[
        (res.by_direction["status"] == "unsafe_without_wind") & res.by_direction["value_at_u_unsafe"].isna()
    ]
    bad_speeds = sorted(set(bad["speed_kmh"]))
    if bad_speeds:
        print(f"warning: dropping speeds {bad_speeds} km/h: their cases errored (see {args.out}/cases)")
    summary = res.summary[~res.summary["speed_kmh"].isin(bad_speeds)]
    if summary.empty:
        raise SystemExit("every speed of the CWC errored; nothing to write")
    csv = Path(args.csv)
    csv.parent.mkdir(parents=True, exist_ok=True)
    summary.to_csv(csv, index=False)
    csv.with_suffix(".command.txt").write_text(
        "python agents/make_cwc.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:])) + "\n"
        f"# {res.n_evaluations} evaluations in {res.wall_s:.0f} s\n",
        "utf-8",
    )
    print(summary.to_string())
    print(f"wrote {csv} ({res.n_evaluations} evaluations, {res.wall_s:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
