"""The seventh to ninth passes' Pareto plots (2,000 held-out paired episodes, seeds
100000-101999), zoomed on the policies between ~80 and 101 km/h: level 1, the ninth pass (lag9_l1_*
and the baselines of v1_level1/baselines2000) and the seventh and eighth (lag3_l1_*, lag8_l1_*), and
level 2 (lag3_l2_* and v1_levels/level2_baselines2000).

    PYTHONPATH=$PWD:$PWD/src python agents/results/v1_lag3/pareto_zoom.py
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[2]
sys.path.insert(0, str(REPO))

from agents.report import ZOOM_LEFT_OUT, pareto_zoom  # noqa: E402

R = REPO / "agents" / "results"
FAR = (
    *ZOOM_LEFT_OUT,
    "cwc",
    "cwc_m0.1",
    "cwc_m0.2",
    "cwc_m0.3",
    "cwc_m0.4",
)  # level 2's fast, unsafe margins
BASE1 = R / "v1_level1" / "baselines2000" / "episodes.csv"
print(
    pareto_zoom(
        [HERE / "l9_heldout_runs" / "episodes.csv", BASE1],
        REPO / "docs" / "figures" / "agents_v1_level1_s9_pareto.png",
        "railwind/SpeedAdvisory-v1, level 1, 2,000 held-out paired episodes",
    )
)
print(
    pareto_zoom(
        [HERE / "l1_heldout_runs" / "episodes.csv", HERE / "l8_heldout_runs" / "episodes.csv"]
        + [R / "v1_level1" / "baselines2000" / "episodes.csv"],
        REPO / "docs" / "figures" / "agents_v1_level1_s7_pareto.png",
        "railwind/SpeedAdvisory-v1, level 1, 2,000 held-out paired episodes",
    )
)
print(
    pareto_zoom(
        [
            HERE / "l2_heldout_runs" / "episodes.csv",
            R / "v1_levels" / "level2_baselines2000" / "episodes.csv",
        ],
        REPO / "docs" / "figures" / "agents_v1_level2_s7_pareto.png",
        "railwind/SpeedAdvisory-v1, level 2, 2,000 held-out paired episodes",
        left_out=FAR,
    )
)
