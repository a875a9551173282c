"""The Lagrangian latched advisor's loop (agents/lag_advisor.py).

* The PID multiplier settles on synthetic one-decision problems whose answer is known: a cost
  J(lambda) = J0 exp(-lambda / s) has the root lambda* = s ln(J0 / L); from lambda = 0 the
  controller must end within 2 % of it, with the cost of its last 20 % of iterations within
  +-20 % of L (noise-free), and within 10 % of lambda* on a Bernoulli-sampled cost with large
  batches. A controller that does not integrate (Ki = 0, pure P) must fail the same check, so the
  test can tell a working loop from one that does not settle.
* The multiplicative integral controller (``LogIntegral``) has the same known root on the same
  curve; its state is the run's count of violations over L, so the observed cost of a long stretch
  of Bernoulli episodes is held at L to within a few violations, much closer than the binomial
  noise of a fixed policy at L (the reason for the seventh pass).
* ``settle`` counts the last 20 % of the episodes and compares their mean with L +- 20 %.
* A tiny-budget run of the CLI on a copy of the committed outcome table writes the advisor, which
  loads as a ``risk:<folder>`` latched rule, and logs whose steps add up to the summary's; at
  level 2 it is fitted without the forecast features, loads by its folder's path in
  ``evaluate.py`` and refuses to advise at level 1.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
pytest.importorskip("sklearn")

from agents.lag_advisor import PID, Critic, LogIntegral, settle  # noqa: E402

L = 0.0075


def _cost(lam: float, j0: float = 0.25, scale: float = 200.0) -> float:
    return j0 * math.exp(-lam / scale)


def _run_pid(pid: PID, n: int, rng=None, batch: int = 0) -> tuple[list[float], list[float]]:
    lams, costs = [], []
    for _ in range(n):
        j = _cost(pid.lam)
        lams.append(pid.lam)
        costs.append(j)
        pid.update(rng.binomial(batch, j) / batch if rng is not None else j)
    return lams, costs


def test_pid_settles_on_the_known_root() -> None:
    root = 200.0 * math.log(0.25 / L)  # 701.3
    lams, costs = _run_pid(PID(kp=100.0, ki=120.0, kd=0.0, limit=L), 200)
    assert abs(lams[-1] - root) / root < 0.02
    tail = costs[-40:]
    assert all(0.8 * L <= c <= 1.2 * L for c in tail), (min(tail), max(tail))


def test_pid_settles_under_bernoulli_noise() -> None:
    root = 200.0 * math.log(0.25 / L)
    lams, _ = _run_pid(PID(kp=50.0, ki=40.0, kd=0.0, limit=L), 300, np.random.default_rng(0), 20000)
    assert abs(np.mean(lams[-60:]) - root) / root < 0.10


def test_a_controller_without_integral_does_not_settle() -> None:
    lams, costs = _run_pid(PID(kp=100.0, ki=0.0, kd=0.0, limit=L), 200)
    tail = costs[-40:]
    assert not all(0.8 * L <= c <= 1.2 * L for c in tail)


def test_pid_error_is_clipped_and_multiplier_nonnegative() -> None:
    pid = PID(kp=10.0, ki=1.0, kd=0.0, limit=0.01)
    pid.update(1.0)  # e would be 99: clipped to E_MAX = 3
    assert pid.history[-1]["e"] == 3.0 and pid.lam == pytest.approx(10 * 3 + 1 * 3)
    for _ in range(10):
        pid.update(0.0)  # e = -1: the integral stops at 0, lambda at 0
    assert pid.integral == 0.0 and pid.lam == 0.0


def test_log_integral_settles_on_the_known_root() -> None:
    # noise-free with a fractional "count": d(log lambda) = kappa (J - L) n per batch, a stable
    # loop around lambda* = s ln(J0 / L) (the same curve as the PID's test)
    root = 200.0 * math.log(0.25 / L)
    ctl = LogIntegral(lam0=300.0, kappa=0.5, limit=L)
    for _ in range(400):
        j = _cost(ctl.lam)
        ctl.update(j * 32, 32)
    assert abs(ctl.lam - root) / root < 0.02
    assert ctl.integral == pytest.approx(math.log(ctl.lam / 300.0) / 0.5)


def test_log_integral_holds_the_running_cost_at_the_limit() -> None:
    # Bernoulli episodes in batches of 32: the integral is (violations - L * episodes) so far, and
    # it stays within a few violations, so the observed cost of the last 2,000 episodes sits
    # within +-20 % of L; a fixed policy at exactly L misses that band a third of the time
    # (Binomial(2000, L): P(12 <= k <= 18) = 0.64)
    rng = np.random.default_rng(1)
    ctl, viol = LogIntegral(lam0=300.0, kappa=0.6, limit=L), []
    for _ in range(8000 // 32):
        k = int(rng.binomial(32, _cost(ctl.lam)))
        viol += [1] * k + [0] * (32 - k)
        ctl.update(k, 32)
    assert abs(ctl.integral - (sum(viol) - L * len(viol))) < 1e-9
    assert max(abs(h["integral"]) for h in ctl.history[50:]) < 8.0
    tail = np.array(viol[-2000:])
    assert 0.8 * L <= tail.mean() <= 1.2 * L, tail.mean()


def test_log_integral_refuses_a_zero_start() -> None:
    with pytest.raises(ValueError, match="lam0"):
        LogIntegral(lam0=0.0, kappa=0.6, limit=L)
    with pytest.raises(ValueError, match="kappa"):
        LogIntegral(lam0=10.0, kappa=0.0, limit=L)


def test_a_bagged_critic_is_the_mean_of_its_members() -> None:
    from agents.risk_advisor import MeanClassifier, make_model

    rng = np.random.default_rng(0)
    X = rng.normal(size=(600, 9, 3))
    y = (rng.random((600, 9)) < 1 / (1 + np.exp(-3 * X[..., 0] - 2))).astype(int)
    c = Critic(X, y, seed=2, bag=3)
    c.fit()
    assert isinstance(c.model, MeanClassifier) and len(c.model.models) == 3
    members = [make_model(20 + j).fit(X.reshape(-1, 3), y.reshape(-1)) for j in range(3)]
    want = np.mean([m.predict_proba(X[:5].reshape(-1, 3))[:, 1] for m in members], axis=0)
    np.testing.assert_allclose(c.risks(X[:5]).reshape(-1), want, rtol=0, atol=0)
    single = Critic(X, y, seed=2)
    single.fit()
    assert not isinstance(single.model, MeanClassifier)
    with pytest.raises(ValueError, match="bag"):
        Critic(X, y, seed=2, bag=0)


def test_settle_counts_the_last_fifth() -> None:
    costs = np.zeros(1000, dtype=int)
    costs[:100] = 1  # the early violations do not count
    costs[800:808] = 1  # 8 of the last 200: 4 %
    s = settle(costs, limit=0.04)
    assert s["episodes"] == 200 and s["violations"] == 8 and s["within_band"]
    assert not settle(costs, limit=0.02)["within_band"]


@pytest.mark.slow
def test_cli_tiny_budget(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    cache.mkdir()
    for f in (REPO / "agents" / "data" / "outcomes").glob("speedadvisory_v1_level1_*"):
        if not f.name.startswith("staged"):
            shutil.copy(f, cache / f.name)
    out = tmp_path / "run"
    cmd = [sys.executable, str(REPO / "agents" / "lag_advisor.py"), "--seed", "0", "--steps", "150"]
    cmd += ["--batch", "3", "--cache", str(cache), "--out", str(out)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    with (out / "train_log.csv").open() as f:
        episodes = list(csv.DictReader(f))
    assert summary["episodes"] == len(episodes) and len(episodes) % 3 == 0
    assert summary["env_steps"] == sum(int(e["steps"]) for e in episodes) >= 150
    assert all(int(e["seed"]) >= 12000 for e in episodes)
    from agents.baselines import build_rule

    rule = build_rule(f"risk:{out}", env_id="railwind/SpeedAdvisory-v1", level=1)
    assert rule.mu == pytest.approx(summary["mu"]) and rule.mu > 0.0
    with (out / "iterations.csv").open() as f:
        iters = list(csv.DictReader(f))
    assert float(iters[0]["lam_used"]) == 0.0  # lambda starts at 0: every passage at the top speed
    assert all(int(e["option"]) == 0 for e in episodes if int(e["iteration"]) == 0)


@pytest.mark.slow
def test_cli_level2_log_controller(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    cache.mkdir()
    for f in (REPO / "agents" / "data" / "outcomes").glob("speedadvisory_v1_level2_*"):
        shutil.copy(f, cache / f.name)
    out = tmp_path / "run2"
    cmd = [sys.executable, str(REPO / "agents" / "lag_advisor.py"), "--seed", "1", "--steps", "150"]
    cmd += ["--level", "2", "--controller", "log", "--lam0", "900", "--kappa", "0.6", "--batch", "2"]
    cmd += ["--refit-every", "2", "--cache", str(cache), "--out", str(out)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    meta = json.loads((out / "advisor.json").read_text())
    assert meta["level"] == 2 and meta["controller"] == "log"
    assert not any(f.startswith("forecast") for f in meta["features"])
    with (out / "iterations.csv").open() as f:
        iters = list(csv.DictReader(f))
    assert float(iters[0]["lam_used"]) == 900.0
    for a, b in zip(iters, iters[1:], strict=False):  # lambda = lam0 exp(kappa I), I the excess count
        assert float(b["lam_used"]) == pytest.approx(900.0 * math.exp(0.6 * float(a["integral"])))
    from agents.evaluate import build_policy, is_advisor_spec, is_model_spec

    assert is_advisor_spec(str(out)) and not is_model_spec(str(out))
    adv = build_policy(str(out), "railwind/SpeedAdvisory-v1", 2)
    assert adv.mu == pytest.approx(meta["mu"])
    with pytest.raises(ValueError, match="fitted at level 2"):
        build_policy(str(out), "railwind/SpeedAdvisory-v1", 1)


@pytest.mark.slow
def test_the_same_seed_gives_the_same_advisor_in_another_process(tmp_path: Path) -> None:
    # the ninth pass's settings at a tiny budget, run twice in separate processes on separate
    # copies of the table: the same episodes, multipliers and critic bytes (the model's SHA-256)
    outs = []
    for k in range(2):
        cache = tmp_path / f"cache{k}"
        cache.mkdir()
        for f in (REPO / "agents" / "data" / "outcomes").glob("speedadvisory_v1_level1_*"):
            shutil.copy(f, cache / f.name)
        out = tmp_path / f"run{k}"
        cmd = [sys.executable, str(REPO / "agents" / "lag_advisor.py"), "--seed", "3", "--steps", "120"]
        cmd += [
            "--controller",
            "log",
            "--lam0",
            "1688",
            "--kappa",
            "0.6",
            "--batch",
            "2",
            "--refit-every",
            "1",
        ]
        cmd += ["--bag", "2", "--cache", str(cache), "--out", str(out)]
        proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        outs.append(out)
    a, b = (json.loads((o / "advisor.json").read_text()) for o in outs)
    assert a["model_sha256"] == b["model_sha256"] and a["mu"] == b["mu"]
    assert (outs[0] / "train_log.csv").read_bytes() == (outs[1] / "train_log.csv").read_bytes()
    drop = ("wall_s", "cpu_s")  # timings differ; every other field is the same to the byte
    rows = [
        [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader((o / "iterations.csv").open())]
        for o in outs
    ]
    assert rows[0] == rows[1] and len(rows[0]) > 1
