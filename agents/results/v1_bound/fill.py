"""Fill the level-1 outcome table on the training seeds 10000-11999 for the risk-model bound.

Per seed: the oracle's search (grid speeds from 120 km/h down to the first safe one, then the
hold), and on every seed on which 120 km/h is not safe, every grid speed and the hold (so the
risk model sees each option's outcome wherever the choice matters). Rows go to the committed
table (``agents/data/outcomes``); replays are batched on 16 lanes, one thread.

    PYTHONPATH=$PWD:$PWD/src nice -n 10 python agents/results/v1_bound/fill.py [--heldout]

``--heldout`` does the same on the held-out seeds 100000-101999 (only to check the monotone
assumption the bound's labels make; the bound itself is evaluated on the rows its choices need).
"""

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from agents import evaluate as ev  # noqa: E402
from agents.outcomes import DEFAULT_CACHE_DIR, OutcomeTable, _safe  # noqa: E402

ENV = "railwind/SpeedAdvisory-v1"


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--heldout", action="store_true")
    a = p.parse_args()
    base = 100000 if a.heldout else 10000
    seeds = list(range(base, base + 2000))
    cfg, _ = ev.eval_config(ev.build_parser().parse_args(["--env", ENV, "--level", "1"]))
    table = OutcomeTable(ENV, cfg, DEFAULT_CACHE_DIR, lanes=16, threads=1)
    t0 = time.perf_counter()
    table.first_obs(seeds)
    grid = [r for _, r in table.oracle_grid()]  # replay actions, fastest first
    hold = np.array([-1.0], dtype=np.float32)
    top = grid[0]
    table.ensure([(s, top) for s in seeds])
    windy = [s for s in seeds if not _safe(table.row(s, top))]
    print(f"{len(windy)} of {len(seeds)} seeds not safe at the top speed", flush=True)
    table.ensure([(s, g) for s in windy for g in [*grid[1:], hold]])
    table.close()
    out = {
        "seeds": [seeds[0], seeds[-1]],
        "windy": len(windy),
        "replays": table.replays,
        "replay_steps": table.replay_steps,
        "wall_s": time.perf_counter() - t0,
    }
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
