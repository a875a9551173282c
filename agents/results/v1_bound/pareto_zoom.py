"""The fifth pass's Pareto plot, zoomed on the policies between 80 and 101 km/h (line_speed at 25 %
and hold_always at 14 km/h squeeze the rest into a corner), from the headline merge's episodes.

    PYTHONPATH=$PWD:$PWD/src python agents/results/v1_bound/pareto_zoom.py
"""

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO))

from agents.report import pareto_zoom  # noqa: E402

out = pareto_zoom(
    Path(__file__).parent / "headline" / "episodes.csv",
    REPO / "docs" / "figures" / "agents_v1_level1_s5_pareto.png",
    "railwind/SpeedAdvisory-v1, level 1, 2,000 held-out paired episodes",
)
print(out)
