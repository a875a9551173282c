"""Issue 13's level-1 criteria for the sixth pass's ``lag_advisor`` runs, from a merged evaluation.

    python agents/results/v1_lag/criteria.py EVAL_DIR [--runs agents/results/v1_lag/advisors]

EVAL_DIR is an ``evaluate.py --merge ... --reference tuned_rule`` folder whose ``stats.json``
holds the policies ``lag_advisor_<S>``, ``tuned_rule``, ``oracle`` and ``hold_always`` on the
same paired seeds. Per run: the violation rate and its Clopper-Pearson 95 % interval (<= 1 %,
upper <= 2 %), the mean speed difference with ``tuned_rule`` and its paired bootstrap CI (>= +3,
CI above 0), McNemar's test (p two-sided > 0.05; the one-sided "less safe" p beside it), the
share of the oracle's trip-time gain over ``hold_always`` (>= 90 %), and the multiplier
criterion of the run's ``summary.json`` (the training cost over the last 20 % of the episodes
within +-20 % of the limit). Writes ``criteria.json`` and ``criteria.md`` into EVAL_DIR.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("eval_dir", type=Path)
    p.add_argument("--runs", type=Path, default=HERE / "advisors")
    p.add_argument("--prefix", default="lag_advisor_", help="the runs' policy names start with this")
    a = p.parse_args(argv)
    st = json.loads((a.eval_dir / "stats.json").read_text())
    pol = {r["policy"]: r for r in st["policies"]}
    paired = {r["policy"]: r for r in st["paired"] if r["reference"] == "tuned_rule"}
    t_hold, t_orc = pol["hold_always"]["trip_time_s"], pol["oracle"]["trip_time_s"]
    out, lines = [], []
    lines.append(
        "| run | violation rate [95 % CP] | mean speed [km/h] | speed − tuned_rule [km/h] | "
        "McNemar (run / tuned only) | p two-sided | p less safe | trip [s] | oracle gain | "
        "training cost, last 20 % | all level-1 criteria |"
    )
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in sorted(n for n in pol if n.startswith(a.prefix)):
        r, pr = pol[name], paired[name]
        run = json.loads((a.runs / name / "summary.json").read_text())
        share = (t_hold - r["trip_time_s"]) / (t_hold - t_orc)
        sd, mc = pr["speed_diff_kmh"], pr["mcnemar"]
        c = {
            "rate_le_1pct": r["violation_rate"] <= 0.01,
            "cp_upper_le_2pct": r["violation_ci95"][1] <= 0.02,
            "speed_ge_plus3": sd["mean_diff"] >= 3.0,
            "speed_ci_above_0": sd["ci_low"] > 0.0,
            "mcnemar_p_gt_005": mc["p_two_sided"] > 0.05,
            "oracle_gain_ge_90pct": share >= 0.9,
            "multiplier_settles": run["settle"]["within_band"],
        }
        out.append(
            {
                "policy": name,
                "violation_rate": r["violation_rate"],
                "violation_ci95": r["violation_ci95"],
                "mean_speed_kmh": r["mean_speed_kmh"],
                "trip_time_s": r["trip_time_s"],
                "speed_diff_kmh": sd,
                "mcnemar": mc,
                "oracle_gain_share": share,
                "settle": run["settle"],
                "env_steps": run["env_steps"],
                "criteria": c,
                "all_met": all(c.values()),
            }
        )
        s = run["settle"]
        verdict = "yes" if all(c.values()) else "no: " + ", ".join(k for k, v in c.items() if not v)
        lines.append(
            f"| {name} | {100 * r['violation_rate']:.2f} % [{100 * r['violation_ci95'][0]:.2f}, "
            f"{100 * r['violation_ci95'][1]:.2f}] | {r['mean_speed_kmh']:.2f} | {sd['mean_diff']:+.2f} "
            f"[{sd['ci_low']:+.2f}, {sd['ci_high']:+.2f}] | {mc['a_only']} / {mc['b_only']} | "
            f"{mc['p_two_sided']:.3g} | {mc['p_a_worse']:.3g} | {r['trip_time_s']:.1f} | "
            f"{100 * share:.1f} % | "
            f"{100 * s['cost']:.2f} % ({s['violations']} / {s['episodes']}; band {100 * s['band'][0]:.2f}-"
            f"{100 * s['band'][1]:.2f} %) | {verdict} |"
        )
    ref = pol["tuned_rule"]
    lines.append(
        f"| tuned_rule | {100 * ref['violation_rate']:.2f} % [{100 * ref['violation_ci95'][0]:.2f}, "
        f"{100 * ref['violation_ci95'][1]:.2f}] | {ref['mean_speed_kmh']:.2f} | | | | | "
        f"{ref['trip_time_s']:.1f} | "
        f"{100 * (t_hold - ref['trip_time_s']) / (t_hold - t_orc):.1f} % | | |"
    )
    res = {"eval_dir": str(a.eval_dir), "seeds": st["seeds"], "runs": out}
    (a.eval_dir / "criteria.json").write_text(json.dumps(res, indent=1) + "\n")
    (a.eval_dir / "criteria.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
