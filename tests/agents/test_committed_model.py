"""The committed level-1 model, ``agents/models/advisor_v1_level1`` (issue 13, ninth pass).

* It loads by its folder's path in ``evaluate.py`` (a latched advisor of ``agents/lag_advisor.py``,
  fitted at level 1, its model file's SHA-256 checked on load) and refuses level 2.
* ``evaluate.py`` on its first held-out seeds, with the episodes replayed from scratch (an
  in-memory outcome table, nothing cached), gives the rows of the committed headline evaluation
  (``agents/results/v1_lag3/l9_heldout_runs/episodes.csv``, the run ``lag9_l1_0`` that became the
  model) value for value: the committed table is what this model does.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
pytest.importorskip("sklearn")

ENV = "railwind/SpeedAdvisory-v1"
MODEL = REPO / "agents" / "models" / "advisor_v1_level1"
HEADLINE = REPO / "agents" / "results" / "v1_lag3" / "l9_heldout_runs" / "episodes.csv"
COMPARED = ("seed", "violation", "outcome", "steps", "mean_speed_kmh", "trip_time_s", "worst_index")


def test_the_committed_model_loads_by_path_at_level_1_only() -> None:
    from agents.evaluate import build_policy, is_advisor_spec

    assert is_advisor_spec(str(MODEL))
    adv = build_policy(str(MODEL), ENV, 1)
    assert adv.meta["method"] == "lagrangian_loop" and adv.meta["level"] == 1 and adv.mu > 0.0
    assert adv.meta["critic_bag"] == 5 and adv.meta["final_rule"]["rule"] == "poisson"
    with pytest.raises(ValueError, match="fitted at level 1"):
        build_policy(str(MODEL), ENV, 2)


def _num(x: str) -> float:
    return float(x) if x not in ("", "nan") else math.nan


@pytest.mark.slow
def test_the_committed_model_reproduces_the_headline_rows(tmp_path: Path) -> None:
    n = 6
    cmd = [sys.executable, str(REPO / "agents" / "evaluate.py"), "--env", ENV, "--level", "1"]
    cmd += ["--policies", str(MODEL), "--episodes", str(n), "--base-seed", "100000", "--json"]
    cmd += ["--no-plots", "--outcome-cache", "none", "--lanes", "6", "--out", str(tmp_path / "ev")]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary[0]["policy"] == "advisor_v1_level1" and summary[0]["episodes"] == n
    with (tmp_path / "ev" / "episodes.csv").open() as f:
        got = list(csv.DictReader(f))
    with HEADLINE.open() as f:
        ref = {r["seed"]: r for r in csv.DictReader(f) if r["policy"] == "lag9_l1_0"}
    assert len(got) == n
    for row in got:
        want = ref[row["seed"]]
        for k in COMPARED:
            a, b = row[k], want[k]
            if k in ("mean_speed_kmh", "trip_time_s", "worst_index"):
                a, b = _num(a), _num(b)
                assert a == b or (math.isnan(a) and math.isnan(b)), (row["seed"], k, a, b)
            else:
                assert a == b, (row["seed"], k, a, b)
