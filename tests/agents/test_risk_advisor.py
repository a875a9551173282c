"""The learned latched advisor (agents/risk_advisor.py): its choice rule, its tuning of the
multiplier, and the committed fit.

* ``choose``: by hand on risks made up for the test (the threshold rule takes the fastest option
  at or under tau, else the hold; the Lagrangian one the largest speed - mu * risk, so mu -> 0
  is the top speed and a huge mu the hold wherever every risk is > 0).
* ``tune`` on a made-up table whose violations are known: the multiplier it returns is the
  fastest one of its scan within the violation budget, counted on the table's rows.
* The committed advisor loads by name, is a latched rule (outcome-table lookups in the harness),
  and on the first observations of held-out seeds posts what ``agents/results/v1_bound/bound.py``
  chose with the same model (its ``heldout_choices.csv.gz``, gbm / lagrangian / limit 0.007).
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
pytest.importorskip("sklearn")

from agents.risk_advisor import N_SPEEDS, RiskAdvisor, choose, tune  # noqa: E402

NOMINAL = np.array([106.0, 102.0, 98.0, 92.0, 83.0, 75.0, 66.0, 58.0, 49.0, 14.4])


def test_threshold_takes_the_fastest_option_under_tau_else_the_hold() -> None:
    p = np.array([[0.5, 0.2, 0.01, 0.0, 0, 0, 0, 0, 0], [0.9] * 9, [0.0] * 9])
    assert choose(p, NOMINAL, "threshold", 0.05).tolist() == [2, N_SPEEDS, 0]
    assert choose(p, NOMINAL, "threshold", 0.3).tolist() == [1, N_SPEEDS, 0]


def test_lagrangian_trades_speed_against_risk() -> None:
    p = np.array([[0.02, 0.01, 0.0, 0, 0, 0, 0, 0, 0], [0.5] * 9])
    # mu = 100: 106 - 2 = 104 > 102 - 1 = 101 > 98: the top speed; the second seed 106 - 50 = 56 > 14.4
    assert choose(p, NOMINAL, "lagrangian", 100.0).tolist() == [0, 0]
    # mu = 1000: 106 - 20 = 86, 102 - 10 = 92, 98 - 0 = 98: the third option; 106 - 500 < 14.4: hold
    assert choose(p, NOMINAL, "lagrangian", 1000.0).tolist() == [2, N_SPEEDS]


class _Table:
    """A made-up outcome table: seed i violates at option k iff k < fast[i] (and never held)."""

    def __init__(self, fast: np.ndarray) -> None:
        self.fast = fast
        self.ensured = 0

    def ensure(self, pairs) -> None:
        self.ensured += len(list(pairs))

    def row(self, seed: int, action: np.ndarray) -> dict:
        k = int(round(float(action[0])))
        held = k == N_SPEEDS
        viol = (not held) and k < self.fast[seed]
        return {
            "violation": viol,
            "mean_speed_kmh": NOMINAL[k],
            "trip_time_s": 1330 / NOMINAL[k] * 3.6,
            "outcome": "held" if held else "arrived",
        }


def test_tune_returns_the_fastest_multiplier_within_the_budget() -> None:
    from agents.risk_advisor import Outcomes

    rng = np.random.default_rng(0)
    n = 400
    fast = np.where(rng.random(n) < 0.2, rng.integers(1, N_SPEEDS + 1, n), 0)  # 20 % need a slower option
    y = (np.arange(N_SPEEDS)[None, :] < fast[:, None]).astype(int)
    p = np.clip(y * 0.6 + rng.normal(0.0, 0.15, y.shape), 0.001, 0.999)  # an informative, noisy risk
    table = _Table(fast)
    out = Outcomes(table, list(range(n)), [np.array([float(k)], dtype=np.float32) for k in range(N_SPEEDS)])
    out.options[N_SPEEDS] = np.array([float(N_SPEEDS)], dtype=np.float32)
    (mu, s), curve = tune(p, y, NOMINAL, "lagrangian", out, limit_count=4)
    assert s["violations"] <= 4
    # every checked multiplier that is faster than the returned one breaks the budget
    for c in curve:
        if c["mean_speed_kmh"] > s["mean_speed_kmh"]:
            assert c["violations"] > 4
    # and the returned one's figures are those of its choices on the table
    idx = choose(p, NOMINAL, "lagrangian", mu)
    rows = [table.row(i, out.options[k]) for i, k in enumerate(idx)]
    assert sum(r["violation"] for r in rows) == s["violations"]


def test_committed_advisor_posts_the_bound_scripts_choices() -> None:
    import pandas as pd

    from agents.baselines import build_rule, first_observation
    from agents.common import make_env
    from agents.outcomes import DEFAULT_CACHE_DIR, is_latched

    rule = build_rule("risk_advisor", env_id="railwind/SpeedAdvisory-v1", level=1)
    assert isinstance(rule, RiskAdvisor) and is_latched(rule)
    ch = pd.read_csv(REPO / "agents/results/v1_bound/heldout_choices.csv.gz").set_index("seed")
    first = pd.read_csv(next(DEFAULT_CACHE_DIR.glob("speedadvisory_v1_level1_*.first.csv.gz"))).set_index(
        "seed"
    )
    env = make_env("railwind/SpeedAdvisory-v1", {"level": 1}, None, monitor=False)
    speeds = [120.0, 110.0, 100.0, 90.0, 80.0, 70.0, 60.0, 50.0, 40.0, None]
    seeds = list(range(100000, 100400))
    obs = first.loc[seeds, [f"obs_{j}" for j in range(first.shape[1])]].to_numpy(np.float32)
    got = [rule.decide_kmh(first_observation(o, env)) for o in obs]
    want = [speeds[int(k)] for k in ch.loc[seeds, "gbm_lagrangian_0.007"]]
    assert got == want
    # both ends occur (38 holds, 136 at 120 km/h)
    assert sum(v is None for v in got) > 0 and sum(v == 120.0 for v in got) > 100


def test_a_changed_model_file_is_refused(tmp_path: Path) -> None:
    from agents.baselines import tuned_rule_path

    src = tuned_rule_path("railwind/SpeedAdvisory-v1", 1, "risk_advisor")
    shutil.copy(src, tmp_path / "advisor.json")
    (tmp_path / "advisor.joblib").write_bytes(src.with_suffix(".joblib").read_bytes() + b"\0")
    with pytest.raises(ValueError, match="SHA-256"):
        RiskAdvisor.load(tmp_path)
    d = json.loads(src.read_text("utf-8"))
    with pytest.raises(ValueError, match="mu > 0"):
        RiskAdvisor(None, 0.0, np.asarray(d["nominal_speed_kmh"]))
