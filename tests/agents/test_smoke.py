"""Smoke tests of the example agents: the real CLIs through a subprocess at a tiny budget.

Episodes are cut to a few control steps (``time_limit_s``) so that each CLI call costs seconds;
full training is a documented command (agents/README.md), not part of the suite.
"""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
AGENTS = REPO / "agents"
SHORT = ["--env-config", "time_limit_s=6.0"]  # 6 control steps of 1 s per episode

pytest.importorskip("stable_baselines3")


def _run(script: str, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, str(AGENTS / script), *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)  # fmt: skip
    assert proc.returncode == 0, f"{script} {' '.join(args)} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def lagrangian_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("runs") / "ppo_lagrangian_0"
    _run("train.py", "--algo", "ppo_lagrangian", "--seed", "0", "--n-timesteps", "48", "--n-envs", "2",
         "--hp", "n_steps=12", "batch_size=12", "n_epochs=1", "--run-dir", str(run), "--quiet", *SHORT)
    return run


@pytest.mark.slow
def test_train_saves_the_run_files(lagrangian_run: Path) -> None:
    for name in ("config.yml", "args.yml", "command.txt", "model.zip", "vecnormalize.pkl",
                 "episodes.csv", "lagrange.csv", "train_summary.json"):  # fmt: skip
        assert (lagrangian_run / name).is_file(), name
    cfg = yaml.safe_load((lagrangian_run / "config.yml").read_text())
    assert cfg["env_id"] == "railwind/SpeedAdvisory-v0"
    assert cfg["env_config"]["time_limit_s"] == 6.0
    assert cfg["env_config"]["aero_table"] == "low_yaw"  # from envs/agents_speed_advisory.toml
    assert yaml.safe_load((lagrangian_run / "args.yml").read_text())["algo"] == "ppo_lagrangian"
    assert "--algo ppo_lagrangian" in (lagrangian_run / "command.txt").read_text()
    rows = list(csv.DictReader((lagrangian_run / "lagrange.csv").open()))
    assert rows and all(float(r["lambda"]) >= 0.0 for r in rows)


@pytest.mark.slow
def test_evaluate_runs_baselines_and_the_model(lagrangian_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "eval"
    proc = _run("evaluate.py", "--policies", "line_speed", "fixed:60", "cwc", str(lagrangian_run),
                "--episodes", "2", "--workers", "1", "--out", str(out), *SHORT)
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(rows) == 8
    assert {r["policy"] for r in rows} == {"line_speed", "fixed:60", "cwc", "ppo_lagrangian_0"}
    # the same held-out seeds for every policy
    policies = {r["policy"] for r in rows}
    seeds = {p: sorted(r["seed"] for r in rows if r["policy"] == p) for p in policies}
    assert len({tuple(v) for v in seeds.values()}) == 1
    summary = list(csv.DictReader((out / "summary.csv").open()))
    assert [s["policy"] for s in summary] == ["line_speed", "fixed:60", "cwc", "ppo_lagrangian"]
    for s in summary:
        assert 0.0 <= float(s["violation_rate"]) <= 1.0
    assert "| policy |" in proc.stdout and (out / "summary.md").is_file()
    assert (out / "figures" / "tradeoff.png").is_file()


@pytest.mark.slow
def test_sac_and_the_adversary_train_and_evaluate(tmp_path: Path) -> None:
    sac = tmp_path / "sac_0"
    _run("train.py", "--algo", "sac", "--n-timesteps", "24", "--n-envs", "1", "--hp", "learning_starts=8",
         "batch_size=8", "--run-dir", str(sac), "--quiet", *SHORT)
    assert (sac / "model.zip").is_file() and (sac / "vecnormalize.pkl").is_file()
    adv = tmp_path / "ppo_adversary_0"
    _run("train.py", "--algo", "ppo", "--env", "railwind/AdversarialWind-v0", "--n-timesteps", "16",
         "--n-envs", "1", "--hp", "n_steps=8", "batch_size=8", "n_epochs=1", "--run-dir", str(adv),
         "--quiet", *SHORT)  # fmt: skip
    out = tmp_path / "adv_eval"
    proc = _run("evaluate.py", "--env", "railwind/AdversarialWind-v0", "--policies", "random_gust",
                str(adv), "--episodes", "1", "--workers", "1", "--out", str(out), "--no-plots", *SHORT)
    assert "worst index found" in proc.stdout
    assert len(list(csv.DictReader((out / "episodes.csv").open()))) == 2


def test_bad_input_is_a_clear_error(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, str(AGENTS / "evaluate.py"), "--policies", "warp_speed",
                           "--episodes", "1", "--out", str(tmp_path)], cwd=REPO, capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert proc.returncode != 0
    assert "unknown policy 'warp_speed'" in proc.stderr
