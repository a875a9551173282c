"""Levels 0 and 2 in the harness (issue 13).

* ``agents/derive_table.py``: level-2 rows are level-1 rows (same dynamics, the forecast is an
  observation with its own stream): replayed at level 2 they come out bitwise the same, so the
  copy goes through; a tampered row is caught and nothing is copied; level 0 (steady wind,
  fixed rails) and configs that differ beyond the observation are refused.
* ``agents/tune_rule.py``: level 0's plain-CWC scan starts at the plain rule (margin 0) and
  goes on up to level 1's scan; the fit runs end to end at level 0 and 2 on a tiny budget.
* ``agents/evaluate.py`` runs the rules and the oracle at levels 0 and 2.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
pytest.importorskip("stable_baselines3")

from agents.derive_table import check_compatible, derive, stratified_sample  # noqa: E402
from agents.outcomes import OutcomeTable  # noqa: E402

ENV = "railwind/SpeedAdvisory-v1"
# short episodes (15 control steps) keep the replays quick; both levels share every other key
SHORT = {"reward_cost_weight": 0.0, "time_limit_s": 15.0}
SEEDS = [100014, 100135]


def test_check_compatible_refuses_other_dynamics() -> None:
    check_compatible({**SHORT, "level": 1}, {**SHORT, "level": 2})
    check_compatible({**SHORT, "level": 2}, {**SHORT, "level": 2, "observations": ["kinematics"]})
    with pytest.raises(ValueError, match="different dynamics"):
        check_compatible({**SHORT, "level": 1}, {**SHORT, "level": 0})
    with pytest.raises(ValueError, match="time_limit_s"):
        check_compatible({**SHORT, "level": 1}, {**SHORT, "level": 2, "time_limit_s": 20.0})


def test_stratified_sample_takes_each_kind() -> None:
    rows = {(s, 0.0): {"violation": s < 3, "held": 3 <= s < 6} for s in range(30)}
    keys = stratified_sample(rows, 9, seed=0)
    assert len(keys) == len(set(keys)) == 9
    assert sum(rows[k]["violation"] for k in keys) == 3
    assert sum(rows[k]["held"] for k in keys) == 3
    assert stratified_sample(rows, 9, seed=0) == keys  # seeded


@pytest.mark.slow
def test_level2_rows_are_level1_rows_and_a_changed_row_is_caught() -> None:
    src = OutcomeTable(ENV, {**SHORT, "level": 1}, None, lanes=2, threads=1)
    src.ensure((s, np.array([a], dtype=np.float32)) for s in SEEDS for a in (1.0, -1.0))
    rows = dict(src.rows)
    src.close()
    rec = derive(
        ENV, {**SHORT, "level": 1}, {**SHORT, "level": 2}, None, n_check=4, lanes=2, source_rows=rows
    )
    assert rec["differences"] == 0 and rec["rows_new"] == 4 and len(rec["checked"]) == 4
    assert rec["target_rows"] == rows
    bad = {k: dict(r) for k, r in rows.items()}
    for r in bad.values():
        r["worst_index"] += 1e-12
    with pytest.raises(RuntimeError, match="differ"):
        derive(ENV, {**SHORT, "level": 1}, {**SHORT, "level": 2}, None, n_check=4, lanes=2, source_rows=bad)


@pytest.mark.slow
@pytest.mark.parametrize("level", [0, 2])
def test_evaluate_rules_and_oracle_at_level(tmp_path: Path, level: int) -> None:
    out = tmp_path / f"l{level}"
    cmd = [sys.executable, str(REPO / "agents" / "evaluate.py"), "--env", ENV, "--level", str(level)]
    cmd += ["--policies", "line_speed", "cwc_m0.2", "hold_always", "oracle", "--episodes", "2"]
    cmd += ["--outcome-cache", "none", "--threads", "1", "--json", "--no-plots", "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=REPO)
    got = {d["policy"]: d for d in json.loads(res.stdout.strip().splitlines()[-1])}
    assert set(got) == {"line_speed", "cwc_m0.2", "hold_always", "oracle"}
    assert got["hold_always"]["hold_rate"] == 1.0 and got["oracle"]["violation_rate"] == 0.0


def test_level0_scan_starts_at_the_plain_rule() -> None:
    from agents import tune_rule

    class Fake:
        """Candidates stand-in: only the plain margin m >= ``ok`` meets the limit."""

        sources = ("mean",)
        ok = 0.15

    def fake_score(cands, xs, limit):
        ms = [float(np.asarray(x)[0]) for x in xs]
        return [(0.0, 0.0 if m >= cands.ok else 1.0, 100.0 - 10 * m, 40.0) for m in ms]

    orig = tune_rule.score
    tune_rule.score = fake_score
    try:
        scan, best = tune_rule.cwc_scan(Fake(), 0.007, tune_rule.CWC_SCAN_BY_LEVEL[0])
        assert scan[0]["margin"] == 0.0 and best == 0.15
        Fake.ok = 0.62  # past level 0's scan: it goes on with level 1's margins above 0.5
        scan, best = tune_rule.cwc_scan(Fake(), 0.007, tune_rule.CWC_SCAN_BY_LEVEL[0])
        assert best == 0.65 and [r["margin"] for r in scan][-7:] == [0.55, 0.6, 0.65, 0.7, 0.8, 0.9, 1.0]
        scan, _ = tune_rule.cwc_scan(Fake(), 0.007)  # level 1 and 2: as before
        assert [r["margin"] for r in scan][:8] == list(tune_rule.CWC_SCAN)
    finally:
        tune_rule.score = orig


@pytest.mark.slow
def test_level2_residual_on_the_level2_tuned_rule_trains_and_evaluates(tmp_path: Path) -> None:
    """PPO-Lag at level 2 as a residual on ``tuned_rule`` resolves the rule to the level-2 fit
    (its sources: the anemometer's mean and gust, no forecast), and evaluate.py runs the model
    beside the rule; episodes cut to 10 control steps, entered at 20 km/h (a hold completes)."""
    from agents.baselines import build_rule

    rule = build_rule("tuned_rule", env_id=ENV, level=2)
    assert set(rule.sources) == {"mean", "gust"} and rule.meta["level"] == 2
    short = ["--env-config", "time_limit_s=10.0", "initial_speed_kmh=20.0"]
    run = tmp_path / "ppo_lag_level2_0"
    train = [sys.executable, str(REPO / "agents" / "train.py"), "--algo", "ppo_lag", "--env", ENV]
    train += ["--level", "2", "--n-timesteps", "32", "--n-envs", "2", "--hp", "n_steps=16", "batch_size=16"]
    train += ["n_epochs=1", "wrapper_kwargs={mode: residual_hold, residual_rule: tuned_rule}"]
    subprocess.run(
        [*train, "--run-dir", str(run), "--quiet", *short], check=True, cwd=REPO, capture_output=True
    )
    cmd = [sys.executable, str(REPO / "agents" / "evaluate.py"), "--env", ENV, "--level", "2", "--policies"]
    cmd += ["tuned_rule", str(run), "--episodes", "2", "--workers", "1", "--json", "--no-plots"]
    cmd += ["--outcome-cache", "none", "--out", str(tmp_path / "eval"), *short]
    res = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=REPO)
    got = {d["policy"]: d for d in json.loads(res.stdout.strip().splitlines()[-1])}
    assert got["ppo_lag_level2_0"]["episodes"] == got["tuned_rule"]["episodes"] == 2


def _summary(rows: list[tuple[str, float, int, float]]):
    import pandas as pd

    return pd.DataFrame(
        [{"policy": p, "violation_rate": v, "violations": n, "mean_speed_kmh": s} for p, v, n, s in rows]
    )


def test_level2_criteria_dominance_and_floor() -> None:
    from agents.level_criteria import level2

    s = _summary(
        [
            ("cwc_m0.5", 0.012, 24, 90.0),  # faster, more violations: does not dominate
            ("cwc_m0.6", 0.008, 16, 86.0),  # faster with as many: dominates
            ("cwc_m0.8", 0.004, 8, 80.0),  # safer but slower: does not
            ("tuned_rule", 0.001, 2, 99.0),  # not of the CWC family
            ("oracle", 0.0, 0, 100.0),
            ("learned_0", 0.008, 16, 85.0),
        ]
    )
    c = level2(s, "learned_0")
    assert c["dominated_by"] == ["cwc_m0.6"] and not c["no_cwc_rule_dominates"]
    assert c["within_floor_plus_1_point"] and c["hindsight_floor"] == 0.0
    assert not level2(_summary([("oracle", 0.0, 0, 1.0), ("x", 0.0101, 1, 1.0)]), "x")[
        "within_floor_plus_1_point"
    ]


def test_level0_criteria_against_the_fastest_rule_within_the_limit() -> None:
    from agents.level_criteria import level0

    s = _summary(
        [
            ("line_speed", 0.2, 40, 106.0),  # too many violations to be the best rule
            ("cwc", 0.009, 18, 101.0),
            ("tuned_rule", 0.002, 4, 100.0),
            ("oracle", 0.0, 0, 104.0),  # not a rule
            ("learned_0", 0.015, 30, 99.5),
        ]
    )
    c = level0(s, "learned_0")
    assert c["best_rule"] == "cwc" and c["within_2_kmh"] and c["within_1_point"] and c["holds"]
    assert abs(c["speed_diff_kmh"] + 1.5) < 1e-12 and abs(c["violation_diff_points"] - 0.6) < 1e-9
    s.loc[s.policy == "learned_0", "mean_speed_kmh"] = 98.9
    assert not level0(s, "learned_0")["holds"]
