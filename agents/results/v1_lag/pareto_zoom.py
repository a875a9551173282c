"""The sixth pass's Pareto plot (2,000 held-out paired episodes), zoomed on the policies between
80 and 101 km/h, from the merge ``headline65``'s episodes (both lag_advisor rounds, risk_advisor,
the baselines of v1_level1/baselines2000).

    PYTHONPATH=$PWD:$PWD/src python agents/results/v1_lag/pareto_zoom.py
"""

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO))

from agents.report import pareto_zoom  # noqa: E402

out = pareto_zoom(
    Path(__file__).parent / "headline65" / "episodes.csv",
    REPO / "docs" / "figures" / "agents_v1_level1_s6_pareto.png",
    "railwind/SpeedAdvisory-v1, level 1, 2,000 held-out paired episodes",
)
print(out)
