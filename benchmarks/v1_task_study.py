"""What ``railwind/SpeedAdvisory-v1`` must show (issue 10), measured: the CWC of the task, the
hindsight oracle on held-out seeds, the CWC rule at level 0 and the rule-against-oracle gap at
level 1. CPU-heavy: run in the background; every step writes its CSV/JSON under
``docs/v1-study/`` with the command and the wall time.

    python benchmarks/v1_task_study.py cwc --loads empty --directions -120 -90 -60 --out a.csv
    python benchmarks/v1_task_study.py oracle --level 1 --seeds 100000 100500 --out o.csv
    python benchmarks/v1_task_study.py rule --level 0 --margin 0.1 --seeds 100000 100500
    python benchmarks/v1_task_study.py gap --oracle o.csv --level 1      # margins vs oracle
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE.parent / "docs" / "v1-study"


def _stamp(path: Path, wall_s: float, extra: dict | None = None) -> None:
    cmd = "python benchmarks/v1_task_study.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    meta = {"command": cmd, "wall_s": round(wall_s, 1), **(extra or {})}
    path.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n", "utf-8")


def cmd_cwc(a: argparse.Namespace) -> None:
    from railwind.envs.rules import v1_cwc_table

    t = time.perf_counter()
    df = v1_cwc_table(directions_deg=a.directions, loads=a.loads, seed=a.seed, u_max_ms=a.u_max,
                      tol_ms=a.tol)  # fmt: skip
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    _stamp(out, time.perf_counter() - t, {"episodes": int(df["episodes"].sum())})
    print(df.to_string())


def cmd_oracle(a: argparse.Namespace) -> None:
    from railwind.envs.oracle import hindsight_oracle

    t = time.perf_counter()
    seeds = range(a.seeds[0], a.seeds[1])
    kw = {"terminate_on_violation": True} if a.search == "fastest" else {}
    df = hindsight_oracle("railwind/SpeedAdvisory-v1", seeds, search=a.search, n_workers=a.workers,
                          level=a.level, **kw)  # fmt: skip
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    _stamp(out, time.perf_counter() - t)
    print(df["best_action"].value_counts(normalize=True).to_string())
    print("feasible", df["feasible"].mean(), "mean best trip", df["best_trip_time_s"].mean())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("cwc")
    c.add_argument("--directions", type=float, nargs="+", default=[-120, -90, -60, 60, 90, 120])
    c.add_argument("--loads", nargs="+", default=["empty", "loaded"])
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--u-max", type=float, default=25.0)
    c.add_argument("--tol", type=float, default=0.25)
    c.add_argument("--out", default=str(OUT / "cwc.csv"))
    o = sub.add_parser("oracle")
    o.add_argument("--level", type=int, default=1)
    o.add_argument("--seeds", type=int, nargs=2, default=[100000, 100500])
    o.add_argument("--search", default="fastest")
    o.add_argument("--workers", type=int, default=1)
    o.add_argument("--out", default=None)
    a = p.parse_args(argv)
    if a.cmd == "oracle" and a.out is None:
        a.out = str(OUT / f"oracle_level{a.level}.csv")
    {"cwc": cmd_cwc, "oracle": cmd_oracle}[a.cmd](a)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
