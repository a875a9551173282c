"""Issue 13's criteria for levels 0 and 2, from an evaluation's ``summary.csv``.

    python agents/level_criteria.py agents/results/v1_levels/level2_headline --level 2 --policy L2_RUN

* **Level 2** (turbulent wind, the anemometer only): no CWC rule with a margin (``cwc``,
  ``cwc_m<m>``: the plain rule's family) *dominates* the learned policy, i.e. is faster (higher
  mean speed) with at most as many violations on the same paired seeds; and the learned
  policy's violation rate is at most the hindsight floor + 1 point, the floor being the
  hindsight oracle's violation rate on the same seeds (the oracle may hold, so it is 0 where a
  hold is safe).
* **Level 0** (steady mean wind): the learned policy is within 1 point and 2 km/h of the best
  rule: its violation rate at most the best rule's + 1 point and its mean speed at least the
  best rule's - 2 km/h, the best rule being the fastest rule (``line_speed``, ``fixed_<V>``,
  ``cwc*``, ``tuned_rule``; not ``hold_always``, not the oracle) with a violation rate of at
  most 1 % (the issue's limit) on the same seeds.

Prints a JSON object (and writes ``criteria_level<L>.json`` beside the summary).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

CWC_FAMILY = re.compile(r"^cwc(_m[0-9.]+)?$")
RULE = re.compile(r"^(line_speed|fixed_[0-9.]+|cwc(_m[0-9.]+)?|tuned_rule)$")
LIMIT = 0.01  # the violation limit: 1 % of the episodes
POINT = 0.01  # one percentage point
SPEED_TOL_KMH = 2.0


def _rows(summary: Any) -> dict[str, dict[str, Any]]:
    return {str(r["policy"]): dict(r) for r in summary.to_dict("records")}


def level2(summary: Any, policy: str) -> dict[str, Any]:
    """Dominance by the CWC family and the hindsight floor (module doc)."""
    rows = _rows(summary)
    me = rows[policy]
    family = {p: r for p, r in rows.items() if CWC_FAMILY.match(p)}
    dominators = [
        p
        for p, r in family.items()
        if r["mean_speed_kmh"] > me["mean_speed_kmh"] and r["violations"] <= me["violations"]
    ]
    floor = float(rows["oracle"]["violation_rate"])
    return {
        "policy": policy,
        "violation_rate": me["violation_rate"],
        "mean_speed_kmh": me["mean_speed_kmh"],
        "cwc_rules_compared": sorted(family),
        "dominated_by": dominators,
        "no_cwc_rule_dominates": not dominators,
        "hindsight_floor": floor,
        "floor_plus_1_point": floor + POINT,
        "within_floor_plus_1_point": bool(me["violation_rate"] <= floor + POINT + 1e-12),
        "excess_over_floor_plus_1_point": me["violation_rate"] - floor - POINT,
    }


def level0(summary: Any, policy: str) -> dict[str, Any]:
    """Distance to the best rule (module doc)."""
    rows = _rows(summary)
    me = rows[policy]
    rules = {p: r for p, r in rows.items() if RULE.match(p) and r["violation_rate"] <= LIMIT + 1e-12}
    if not rules:
        raise SystemExit(f"no rule in the summary has a violation rate <= {LIMIT:.0%}")
    best = max(rules, key=lambda p: rules[p]["mean_speed_kmh"])
    b = rules[best]
    d_viol = me["violation_rate"] - b["violation_rate"]
    d_speed = me["mean_speed_kmh"] - b["mean_speed_kmh"]
    return {
        "policy": policy,
        "violation_rate": me["violation_rate"],
        "mean_speed_kmh": me["mean_speed_kmh"],
        "best_rule": best,
        "best_rule_violation_rate": b["violation_rate"],
        "best_rule_mean_speed_kmh": b["mean_speed_kmh"],
        "violation_diff_points": 100.0 * d_viol,
        "speed_diff_kmh": d_speed,
        "within_1_point": bool(d_viol <= POINT + 1e-12),
        "within_2_kmh": bool(d_speed >= -SPEED_TOL_KMH),
        "holds": bool(d_viol <= POINT + 1e-12 and d_speed >= -SPEED_TOL_KMH),
    }


def main(argv: list[str] | None = None) -> int:
    import pandas as pd

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("results", help="an evaluate.py output folder (its summary.csv)")
    p.add_argument("--level", type=int, required=True, choices=(0, 2))
    p.add_argument("--policy", nargs="+", required=True, help="the learned policy's label(s)")
    a = p.parse_args(argv)
    summary = pd.read_csv(Path(a.results) / "summary.csv")
    check = level2 if a.level == 2 else level0
    out = {"level": a.level, "results": str(a.results), "criteria": [check(summary, q) for q in a.policy]}
    (Path(a.results) / f"criteria_level{a.level}.json").write_text(json.dumps(out, indent=1) + "\n", "utf-8")
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
