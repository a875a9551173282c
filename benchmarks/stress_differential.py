"""Differential stress example: the gust that breaks the empty wagon but not the loaded one.

Same seed (rails and turbulence), same speed (the default stress scenario: 100 km/h on the
paper's curve, steady 7 m/s cross-wind), one Chinese-hat gust within the default budget;
A = the empty ``appendix2`` wagon, B = the ``loaded`` preset. Writes ``docs/stress/differential/``:
``differential.json`` (the gust, both indices and baselines, the two ``railwind simulate``
commands, every evaluation) and, with ``--record``, ``a.rrd`` and ``b.rrd``::

    python benchmarks/stress_differential.py --seed 0 --evaluations 48 --record
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--evaluations", type=int, default=48)
    ap.add_argument("--optimizer", default="cma")
    ap.add_argument("--record", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "stress" / "differential")
    args = ap.parse_args()

    from railwind.analysis.stress import run_differential

    t0 = time.perf_counter()
    res = run_differential(
        {"preset": "appendix2"},
        {"preset": "loaded"},
        seed=args.seed,
        optimizer=args.optimizer,
        evaluations=args.evaluations,
        out=args.out,
        record=args.record,
    )
    meta = {"command": " ".join(["python", *sys.argv]), "wall_s": time.perf_counter() - t0}
    (args.out / "command.json").write_text(json.dumps(meta, indent=2) + "\n")
    print(json.dumps({**res.to_dict(), **meta}, indent=2))


if __name__ == "__main__":
    main()
