"""Smoke tests of the example agents: the real CLIs through a subprocess at a tiny budget.

Episodes are cut to a few control steps (``time_limit_s``) so that each CLI call costs seconds;
full training is a documented command (agents/README.md), not part of the suite.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
AGENTS = REPO / "agents"
SHORT = ["--env-config", "time_limit_s=6.0"]  # 6 control steps of 1 s per episode

pytest.importorskip("stable_baselines3")


def _run(script: str, *args: str, timeout: float = 400.0) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, str(AGENTS / script), *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, f"{script} {' '.join(args)} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.fixture(scope="module")
def lagrangian_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("runs") / "ppo_lagrangian_0"
    _run(
        "train.py",
        "--algo",
        "ppo_lagrangian",
        "--seed",
        "0",
        "--n-timesteps",
        "48",
        "--n-envs",
        "2",
        "--hp",
        "n_steps=12",
        "batch_size=12",
        "n_epochs=1",
        "--run-dir",
        str(run),
        "--quiet",
        *SHORT,
    )
    return run


@pytest.mark.slow
def test_train_saves_the_run_files(lagrangian_run: Path) -> None:
    for name in (
        "config.yml",
        "args.yml",
        "command.txt",
        "model.zip",
        "vecnormalize.pkl",
        "episodes.csv",
        "lagrange.csv",
        "train_summary.json",
    ):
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
    proc = _run(
        "evaluate.py",
        "--policies",
        "line_speed",
        "fixed:60",
        "cwc",
        str(lagrangian_run),
        "--episodes",
        "2",
        "--workers",
        "1",
        "--out",
        str(out),
        *SHORT,
    )
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(rows) == 8
    assert {r["policy"] for r in rows} == {"line_speed", "fixed:60", "cwc", "ppo_lagrangian_0"}
    # the same held-out seeds for every policy
    policies = {r["policy"] for r in rows}
    seeds = {p: sorted(r["seed"] for r in rows if r["policy"] == p) for p in policies}
    assert len({tuple(v) for v in seeds.values()}) == 1
    summary = list(csv.DictReader((out / "summary.csv").open()))
    assert [s["policy"] for s in summary] == ["line_speed", "fixed:60", "cwc", "ppo_lagrangian_0"]
    for s in summary:
        assert 0.0 <= float(s["violation_rate"]) <= 1.0
    assert "| policy |" in proc.stdout and (out / "summary.md").is_file()
    assert (out / "figures" / "pareto.png").is_file()


@pytest.fixture(scope="module")
def ppo_lag_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("runs") / "ppo_lag_0"
    _run(
        "train.py",
        "--algo",
        "ppo_lag",
        "--seed",
        "0",
        "--n-timesteps",
        "48",
        "--n-envs",
        "2",
        "--hp",
        "n_steps=12",
        "batch_size=12",
        "n_epochs=1",
        "--run-dir",
        str(run),
        "--quiet",
        *SHORT,
    )
    return run


def test_ppo_lag_writes_lambda_and_speed(ppo_lag_run: Path) -> None:
    for name in (
        "config.yml",
        "args.yml",
        "command.txt",
        "model.zip",
        "vecnormalize.pkl",
        "episodes.csv",
        "lagrange.csv",
        "train_summary.json",
    ):
        assert (ppo_lag_run / name).is_file(), name
    summary = json.loads((ppo_lag_run / "train_summary.json").read_text())
    assert summary["n_timesteps"] == 48 and summary["wall_s"] > 0 and summary["steps_per_s"] > 0
    rows = list(csv.DictReader((ppo_lag_run / "lagrange.csv").open()))
    assert len(rows) == 2  # one multiplier update per rollout of 2 x 12 steps
    # 6-step episodes at the rule's speed do not violate: J_c = 0 < 0.01, so lambda falls
    lam = [float(r["lambda"]) for r in rows]
    assert all(float(r["episode_cost"]) == 0.0 for r in rows) and lam[1] < lam[0]
    cfg = yaml.safe_load((ppo_lag_run / "config.yml").read_text())
    assert cfg["hyperparams"]["wrapper_kwargs"]["mode"] == "residual"


def test_evaluate_json_is_the_last_line(ppo_lag_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "eval"
    proc = _run(
        "evaluate.py",
        "--policies",
        "fixed_60",
        "cwc_m0.3",
        str(ppo_lag_run),
        "--episodes",
        "3",
        "--workers",
        "2",
        "--json",
        "--out",
        str(out),
        *SHORT,
    )
    results = json.loads(proc.stdout.strip().splitlines()[-1])
    assert [r["policy"] for r in results] == ["fixed_60", "cwc_m0.3", "ppo_lag_0"]
    for r in results:
        assert set(r) == {
            "policy",
            "episodes",
            "violation_rate",
            "violation_ci95",
            "mean_speed_kmh",
            "trip_time_s",
            "hold_rate",
        }
        lo, hi = r["violation_ci95"]
        assert r["episodes"] == 3 and 0.0 <= lo <= r["violation_rate"] <= hi
    stats = json.loads((out / "stats.json").read_text())
    assert {p["policy"] for p in stats["paired"]} == {"cwc_m0.3", "ppo_lag_0"}  # against fixed_60
    assert (out / "figures" / "pareto.png").is_file() and (out / "by_wind.csv").is_file()
    # the residual model at a = 0 is its rule: at worst a fraction of the rule's speed away
    rule_speed = results[1]["mean_speed_kmh"]
    assert abs(results[2]["mean_speed_kmh"] - rule_speed) < 0.3 * rule_speed


def test_evaluation_refuses_training_seeds(tmp_path: Path) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            str(AGENTS / "evaluate.py"),
            "--policies",
            "fixed_60",
            "--episodes",
            "1",
            "--base-seed",
            "5",
            "--out",
            str(tmp_path),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode != 0 and "training seeds" in proc.stderr


@pytest.mark.slow
def test_sac_and_the_adversary_train_and_evaluate(tmp_path: Path) -> None:
    sac = tmp_path / "sac_0"
    _run(
        "train.py",
        "--algo",
        "sac",
        "--n-timesteps",
        "24",
        "--n-envs",
        "1",
        "--hp",
        "learning_starts=8",
        "batch_size=8",
        "--run-dir",
        str(sac),
        "--quiet",
        *SHORT,
    )
    assert (sac / "model.zip").is_file() and (sac / "vecnormalize.pkl").is_file()
    sac_lag = tmp_path / "sac_lag_0"
    _run(
        "train.py",
        "--algo",
        "sac_lag",
        "--n-timesteps",
        "24",
        "--n-envs",
        "1",
        "--hp",
        "learning_starts=8",
        "batch_size=8",
        "lambda_update_interval=2",
        "--run-dir",
        str(sac_lag),
        "--quiet",
        *SHORT,
    )
    assert len(list(csv.DictReader((sac_lag / "lagrange.csv").open()))) > 0
    adv = tmp_path / "ppo_adversary_0"
    _run(
        "train.py",
        "--algo",
        "ppo",
        "--env",
        "railwind/AdversarialWind-v0",
        "--n-timesteps",
        "16",
        "--n-envs",
        "1",
        "--hp",
        "n_steps=8",
        "batch_size=8",
        "n_epochs=1",
        "--run-dir",
        str(adv),
        "--quiet",
        *SHORT,
    )
    out = tmp_path / "adv_eval"
    proc = _run(
        "evaluate.py",
        "--env",
        "railwind/AdversarialWind-v0",
        "--policies",
        "random_gust",
        str(adv),
        "--episodes",
        "1",
        "--workers",
        "1",
        "--out",
        str(out),
        "--no-plots",
        *SHORT,
    )
    assert "worst index found" in proc.stdout
    assert len(list(csv.DictReader((out / "episodes.csv").open()))) == 2


def test_bad_input_is_a_clear_error(tmp_path: Path) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            str(AGENTS / "evaluate.py"),
            "--policies",
            "warp_speed",
            "--episodes",
            "1",
            "--out",
            str(tmp_path),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode != 0
    assert "unknown policy 'warp_speed'" in proc.stderr


def test_v1_level1_train_and_evaluate_with_json(tmp_path: Path) -> None:
    """SpeedAdvisory-v1 level 1 through both CLIs: PPO-Lag (absolute advice, the env's own
    action) and the rules, with the JSON list last; episodes cut to 10 control steps, entered
    at 20 km/h so that a hold completes within them (stop at 1 m/s^2 in 5.6 s)."""
    short = ["--env-config", "time_limit_s=10.0", "initial_speed_kmh=20.0"]
    run = tmp_path / "ppo_lag_level1_0"
    _run(
        "train.py",
        "--algo",
        "ppo_lag",
        "--env",
        "railwind/SpeedAdvisory-v1",
        "--level",
        "1",
        "--n-timesteps",
        "32",
        "--n-envs",
        "2",
        "--hp",
        "n_steps=16",
        "batch_size=16",
        "n_epochs=1",
        "wrapper_kwargs={mode: absolute}",
        "--run-dir",
        str(run),
        "--quiet",
        *short,
    )
    cfg = yaml.safe_load((run / "config.yml").read_text())
    assert cfg["level"] == 1 and cfg["env_config"]["wind_climate"] == "uniform"  # train_env_config
    out = tmp_path / "eval"
    proc = _run(
        "evaluate.py",
        "--env",
        "railwind/SpeedAdvisory-v1",
        "--level",
        "1",
        "--policies",
        "fixed_60",
        "hold_always",
        str(run),
        "--episodes",
        "2",
        "--workers",
        "1",
        "--json",
        "--out",
        str(out),
        *short,
    )
    results = {r["policy"]: r for r in json.loads(proc.stdout.strip().splitlines()[-1])}
    assert results["hold_always"]["hold_rate"] == 1.0 and results["fixed_60"]["hold_rate"] == 0.0
    assert results["hold_always"]["violation_rate"] == 0.0  # a hold is safe by construction
    assert results["ppo_lag_level1_0"]["episodes"] == 2
    stats = json.loads((out / "stats.json").read_text())
    assert stats["level"] == 1 and stats["seeds"] == [100000, 100001]
