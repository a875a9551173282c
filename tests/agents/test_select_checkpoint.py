"""Model selection on training seeds (agents/select_checkpoint.py): the rule picks the known
answer on synthetic tables, and a tiny-budget run saves checkpoints that load, validate and
select, with the zero-action reference equal to the rule as evaluate.py runs it."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from agents.select_checkpoint import main as select_main  # noqa: E402
from agents.select_checkpoint import select, selection_table, validate_rule  # noqa: E402

WK = "wrapper_kwargs={mode: residual_hold, residual_rule: tuned_rule, residual_scale: 0.05, hold_bias: 0.5}"
REF = {"violations": 5, "episodes": 1000, "mean_speed_kmh": 85.2}


def _c(name: str, steps: int, v: int, speed: float, n: int = 1000) -> dict:
    return {"name": name, "steps": steps, "violations": v, "episodes": n, "mean_speed_kmh": speed}


def test_fastest_eligible_is_chosen_not_the_fastest() -> None:
    cands = [
        _c("a", 100, 4, 85.3),
        _c("b", 200, 7, 85.6),  # allowance 5 + 2 = 7: eligible, the fastest eligible
        _c("c", 300, 8, 86.0),  # faster, one violation too many
        _c("d", 400, 2, 85.1),
    ]
    out = select(cands, REF, margin_points=0.2)
    assert out["allowance_violations"] == 7
    assert out["chosen"] == "b" and out["why"] == "fastest eligible"
    assert [c["eligible"] for c in out["candidates"]] == [True, True, False, True]
    table = selection_table([out]).splitlines()
    assert len(table) == 2 + 4 and "**chosen**" in table[3] and "**chosen**" not in table[4]
    # no margin: the allowance is the rule's own count, so b drops out and a is the fastest left
    assert select(cands, REF, margin_points=0.0)["chosen"] == "a"


def test_ties_and_the_fallback() -> None:
    tie = [_c("early", 100, 3, 85.4), _c("late", 200, 3, 85.4)]
    assert select(tie, REF, 0.2)["chosen"] == "late"
    none_ok = [_c("x", 100, 12, 86.0), _c("y", 200, 9, 85.0), _c("z", 300, 9, 85.5)]
    out = select(none_ok, REF, 0.2)
    assert out["chosen"] == "z" and out["why"].startswith("none eligible")


def test_unpaired_candidates_are_refused() -> None:
    with pytest.raises(ValueError, match="share the validation seeds"):
        select([_c("a", 100, 1, 85.0, n=500)], REF, 0.2)
    with pytest.raises(ValueError):
        select([], REF, 0.2)


def test_tiny_run_checkpoints_load_validate_and_select(tmp_path: Path) -> None:
    from agents.common import env_config, load_hyperparams, with_level
    from agents.evaluate import run_episodes
    from agents.train import main as train_main

    run = tmp_path / "run"
    rc = train_main(
        [
            "--algo", "ppo_lag", "--env", "railwind/SpeedAdvisory-v1", "--level", "2", "--seed", "0",
            "--n-timesteps", "256", "--n-envs", "2", "--quiet", "--run-dir", str(run),
            "--checkpoint-every", "128",
            "--hp", "n_steps=64", "batch_size=64", "n_epochs=1",
            WK,
            "--env-config", "time_limit_s=8", "initial_speed_kmh=60",
        ]
    )  # fmt: skip
    assert rc == 0
    ckpts = sorted((run / "checkpoints").iterdir())
    # written into hidden folders and renamed into place: no temporary folder is left behind
    assert [p.name for p in ckpts] == ["0000128", "0000256"]
    assert json.loads((ckpts[0] / "checkpoint.json").read_text())["steps"] == 128
    for p in ckpts:
        assert (p / "model.zip").is_file() and (p / "vecnormalize.pkl").is_file()
    # the last checkpoint is the final model: the same parameters as the run's model.zip
    from agents.common import load_run

    a, b, first = load_run(ckpts[-1]), load_run(run), load_run(ckpts[0])
    pa = [t.detach().numpy() for t in a.model.policy.parameters()]
    pb = [t.detach().numpy() for t in b.model.policy.parameters()]
    pf = [t.detach().numpy() for t in first.model.policy.parameters()]
    assert all((x == y).all() for x, y in zip(pa, pb, strict=True))
    assert any((x != y).any() for x, y in zip(pa, pf, strict=True))  # one update apart

    n = 3
    rule_json = tmp_path / "rule.json"
    select_main(["validate", *map(str, ckpts), "--episodes", str(n)])
    select_main(["rule", str(run), "--episodes", str(n), "--out", str(rule_json)])
    sel_json = tmp_path / "sel.json"
    chosen = tmp_path / "ppo_lag_level2_sel_0"
    select_main(
        [
            "select",
            *map(str, ckpts),
            "--rule",
            str(rule_json),
            "--out",
            str(sel_json),
            "--copy-to",
            str(chosen),
        ]
    )
    sel = json.loads(sel_json.read_text())
    assert sel["chosen"] in {str(p) for p in ckpts}
    src = Path(sel["chosen"])
    assert (chosen / "model.zip").read_bytes() == (src / "model.zip").read_bytes()
    assert sel["seeds"] == [99000, 99000 + n - 1]

    # the reference (zero action through the run's residual advisor, native vector env) is the
    # tuned rule itself: evaluate.py's rows of tuned_rule on the same seeds agree
    ref = validate_rule(run, n)["rows"]
    hp = load_hyperparams("ppo_lag", "railwind/SpeedAdvisory-v1")
    cfg = with_level(env_config(hp, "railwind/SpeedAdvisory-v1"), 2)
    cfg["reward_cost_weight"] = 0.0
    ev = run_episodes("tuned_rule", "railwind/SpeedAdvisory-v1", 2, cfg, {}, [r["seed"] for r in ref])
    for r, e in zip(ref, ev, strict=True):
        assert r["violated"] == bool(e["violation"])
        assert r["trip_time_s"] == pytest.approx(e["trip_time_s"], abs=1e-6)
