"""How narrow level 1's pass window is: the learned latched advisors' speed gain over
``tuned_rule`` against their violation rate, on every committed 2,000-episode paired set.

Reads each evaluation's ``criteria.json`` (``v1_lag/criteria.py``: the sixth pass's two rounds, the
seventh and eighth passes) and fits, per seed set, speed gain = a + b * rate [%] (least squares)
over the advisors evaluated on it (sets with at least 6). On one set the advisors lie near one
line (a faster advisor violates on more of the same seeds); the line moves from set to set. Per
set: the fit, its residual sd, the violation count at which the fitted gain is +3 km/h (k3), and
so the window of counts k3 <= k <= 20 in which an advisor on that line meets both "+3 km/h" and
"<= 1 %", with the counts the advisors had.

    python agents/results/v1_lag3/frontier.py      # writes frontier.json beside it
"""

import json
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
R = HERE.parent
SETS = {
    "held out 100000-101999": [
        "v1_lag/headline",
        "v1_lag/headline65",
        "v1_lag3/l1_heldout",
        "v1_lag3/l8_heldout",
    ],
    "fresh 300000-301999": ["v1_lag/fresh300k", "v1_lag/fresh300k65"],
    "fresh 400000-401999": ["v1_lag/fresh400k65"],
    "fresh 500000-501999": ["v1_lag3/l1_fresh500k"],
    "fresh 600000-601999": ["v1_lag3/l8_fresh600k"],
}


def points(dirs: list[str]) -> list[tuple[str, float, float]]:
    out = []
    for d in dirs:
        f = R / d / "criteria.json"
        if f.is_file():
            for r in json.loads(f.read_text())["runs"]:
                out.append(
                    (f"{d}:{r['policy']}", 100 * r["violation_rate"], r["speed_diff_kmh"]["mean_diff"])
                )
    return out


def main() -> None:
    res = {}
    for name, dirs in SETS.items():
        pts = points(dirs)
        r = {"n": len(pts), "points": pts}
        if len(pts) >= 6:  # a line through fewer advisors says little
            rate, gain = np.array([p[1] for p in pts]), np.array([p[2] for p in pts])
            b, a = np.polyfit(rate, gain, 1)
            k3 = max(0, math.ceil((3 - a) / b / 100 * 2000 - 1e-9))
            counts = [round(p[1] / 100 * 2000) for p in pts]
            r |= {
                "a_kmh": a,
                "b_kmh_per_pct": b,
                "residual_sd_kmh": float(np.std(gain - (a + b * rate), ddof=2)),
                "k3": k3,
                "window": [k3, 20],
                "counts": counts,
                "in_window": sum(k3 <= k <= 20 for k in counts),
            }
        res[name] = r
        print(name, json.dumps({k: v for k, v in r.items() if k != "points"}))
    (HERE / "frontier.json").write_text(json.dumps(res, indent=1) + "\n", "utf-8")


if __name__ == "__main__":
    main()
