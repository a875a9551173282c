"""The staged rule (agents/baselines.py ``StagedRule``): behaviour and the batched path.

* Where stage 1 holds, the train approaches at the approach speed and stage 2 decides at the
  last step at which a hold is still possible: with a strong wind (13 m/s, forced by
  ``reset(options=...)``) it holds there, and the hold is the env's (``held``, 300 s delay); in
  calm air (1 m/s) it runs on at the top grid speed. One step later the hold would be gone
  (the forced-run variant's next observation has ``hold_available`` 0).
* Where stage 1 runs, the staged rule's episode is the tuned rule's, action for action.
* ``agents.rollouts.run_rule`` (one kernel call per step for all lanes) gives the rows of the
  per-episode path bit for bit.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
pytest.importorskip("stable_baselines3")

from agents import evaluate as ev  # noqa: E402
from agents.baselines import StagedRule, TunedRule, build_rule  # noqa: E402
from agents.common import make_env  # noqa: E402
from agents.rollouts import LaneRunner, run_model, run_rule  # noqa: E402

ENV = "railwind/SpeedAdvisory-v1"
CFG = {"level": 1, "reward_cost_weight": 0.0}


def _always_doubtful_rule(**kw) -> StagedRule:
    """Stage 1 holds whenever there is wind (a huge margin on the mean); stage 2 holds iff the
    averaged forecast, read as a wind speed, reaches U_crit of some speed... i.e. the plain
    CWC rule on the forecast (margin 0, the other sources off)."""
    base = TunedRule([50.0] * 4, "mean")
    stage2 = TunedRule([0.0] * 4, "forecast", extra={"mean": [-1.0] * 4})
    return StagedRule(base, stage2, approach_kmh=40.0, window=3, **kw)


def _run(env, rule, seed, options):
    obs, info = env.reset(seed=seed, options=options)
    rule.begin_episode(seed, env)
    names = env.unwrapped.observation_names
    trace = []
    while True:
        a = rule(obs, env)
        trace.append((float(obs[names.index("hold_available")]), float(a[0]), bool(info.get("hold", False))))
        obs, r, term, trunc, info = env.step(a)
        if term or trunc:
            trace.append((float(obs[names.index("hold_available")]), math.nan, bool(info["hold"])))
            return info, trace


@pytest.mark.slow
def test_holds_at_the_last_hold_step_in_strong_wind_and_runs_in_calm_air() -> None:
    from railwind.envs.speed_advisory_v1 import HOLD_ACTION

    env = make_env(ENV, CFG, None, monitor=False)
    u = env.unwrapped
    strong = {"wind_speed_ms": 13.0, "wind_direction_deg": 90.0, "load": "empty"}
    rule = _always_doubtful_rule()
    info, trace = _run(env, rule, 10001, strong)
    k = rule.decision["step"]
    assert info["outcome"] == "held" and info["trip_time_s"] > u.config["hold_delay_s"]
    assert rule.decision["verdict_kmh"] is None
    approach = u.action_for_speed(40.0)[0]
    assert all(a == approach for _, a, _ in trace[:k])  # the slow approach, no hold request
    assert trace[k][0] == 1.0 and trace[k][1] == HOLD_ACTION  # the hold asked while it is possible
    assert k > 20  # ~22 s after the start, not at it (a latched rule decides at step 0)
    # one step later it would be too late: the same approach, forced to run, loses the hold
    forced = _always_doubtful_rule(force=40.0)
    _, trace40 = _run(env, forced, 10001, strong)
    assert forced.decision["step"] == k and trace40[k + 1][0] == 0.0

    calm = {"wind_speed_ms": 1.0, "wind_direction_deg": 90.0, "load": "empty"}
    rule = _always_doubtful_rule()
    info, trace = _run(env, rule, 10001, calm)
    assert info["outcome"] == "arrived" and not info["violated"]
    assert rule.decision["verdict_kmh"] == 120.0 and rule.decision["step"] == k
    assert trace[k][1] == u.action_for_speed(120.0)[0]
    env.close()


@pytest.mark.slow
def test_where_stage_one_runs_it_is_the_tuned_rule() -> None:
    env = make_env(ENV, CFG, None, monitor=False)
    tuned = build_rule("tuned_rule", env_id=ENV, level=1)
    staged = StagedRule(tuned, tuned, approach_kmh=40.0)
    obs, _ = env.reset(seed=10001)
    staged.begin_episode(10001, env)
    tuned.begin_episode(10001, env)
    assert tuned(obs, env)[0] != -1.0  # stage 1 runs on this seed
    for _ in range(5):
        a = staged(obs, env)
        assert a == tuned(obs, env)
        obs, *_ = env.step(a)
    assert staged.decision is None and staged.readings == []
    env.close()


@pytest.mark.slow
def test_batched_staged_rule_equals_episode_by_episode() -> None:
    seeds = [10000, 10001, 10002]  # 10000: the tuned rule holds (stage 2 decides), 10001/2: it runs
    rule = StagedRule(
        build_rule("tuned_rule", env_id=ENV, level=1), build_rule("tuned_rule", env_id=ENV, level=1)
    )
    runner = LaneRunner(ENV, CFG, lanes=2, threads=1)  # 3 seeds on 2 lanes: a lane takes a second job
    decisions = {}
    out = run_rule(rule, runner, seeds, on_episode=lambda job, r: decisions.__setitem__(job.seed, r.decision))
    runner.close()
    assert decisions[10000] is not None and decisions[10001] is None
    env = make_env(ENV, CFG, None, monitor=False)
    for s in seeds:
        obs, info = env.reset(seed=s)
        rule.begin_episode(s, env)
        worst_start = max(info[k] for k in ("derailment_quotient", "offload_factor", "overturn_factor"))
        ret, steps = 0.0, 0
        while True:
            obs, r, term, trunc, info = env.step(rule(obs, env))
            ret, steps = ret + float(r), steps + 1
            if term or trunc:
                break
        want = ev._episode_row("s", s, ret, steps, False, worst_start, info, 1330.0)
        e = out[s]
        got = ev._episode_row("s", s, e["ret"], e["steps"], False, e["worst_start"], e["info"], 1330.0)
        assert got.keys() == want.keys()
        for key in got:
            a, b = got[key], want[key]
            assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), key
    env.close()


def test_bad_parameters_are_refused() -> None:
    t = TunedRule([0.0] * 4)
    with pytest.raises(ValueError, match="window"):
        StagedRule(t, t, window=0)
    with pytest.raises(ValueError, match="approach_kmh"):
        StagedRule(t, t, approach_kmh=0.0)
    with pytest.raises(ValueError, match="force"):
        StagedRule(t, t, force="run")
    assert np.isfinite(StagedRule(t, t, force=60.0).approach_kmh)


@pytest.mark.slow
def test_residual_staged_zero_action_is_the_rule_and_the_hold_output_acts_at_the_decision() -> None:
    from agents.baselines import tuned_rule_path

    if not tuned_rule_path(ENV, 1, "staged_rule").is_file():
        pytest.skip("no fitted staged_rule")
    wk = {"mode": "residual_staged", "residual_rule": "staged_rule", "residual_scale": 0.3, "hold_bias": 0.25}
    wrapped = make_env(ENV, CFG, wk, monitor=False)
    plain = make_env(ENV, CFG, None, monitor=False)
    rule = build_rule("staged_rule", env_id=ENV, level=1)
    seed = 10000  # the tuned rule holds; the fitted stage 2 decides on the readings of the approach

    def run(env, act):
        obs, info = env.reset(seed=seed)
        n = 0
        while True:
            obs, r, term, trunc, info = env.step(act(obs, env))
            n += 1
            if term or trunc:
                return info, n

    rule.begin_episode(seed, plain)
    want, n_want = run(plain, rule)
    got, n_got = run(wrapped, lambda o, e: np.zeros(2, dtype=np.float32))
    assert (got["trip_time_s"], got["worst_index"], n_got) == (
        want["trip_time_s"],
        want["worst_index"],
        n_want,
    )
    verdict = rule.decision["verdict_kmh"]
    assert verdict is not None  # on this seed stage 2 releases the hold
    # a hold preference at every step holds at the decision step, not before (on the approach
    # the hold output does nothing): the episode of the rule forced to hold there
    info, _ = run(wrapped, lambda o, e: np.array([0.0, 1.0], dtype=np.float32))
    forced = StagedRule(rule.base, rule.stage2, rule.approach_kmh, window=rule.window, force="hold")
    forced.begin_episode(seed, plain)
    want_hold, _ = run(plain, forced)
    assert info["outcome"] == want_hold["outcome"] == "held"
    assert info["trip_time_s"] == want_hold["trip_time_s"] > plain.unwrapped.config["hold_delay_s"] + 33.0
    wrapped.close()
    plain.close()


@pytest.mark.slow
def test_harness_rows_of_the_staged_rule_equal_the_episode_path(tmp_path: Path) -> None:
    import pandas as pd

    from agents.baselines import tuned_rule_path

    if not tuned_rule_path(ENV, 1, "staged_rule").is_file():
        pytest.skip("no fitted staged_rule")
    common = ["--env", ENV, "--level", "1", "--policies", "staged_rule", "--episodes", "3"]
    common += ["--base-seed", "10000", "--allow-training-seeds", "--workers", "1", "--no-plots"]
    common += ["--outcome-cache", "none", "--lanes", "2", "--threads", "1"]
    ev.main([*common, "--out", str(tmp_path / "auto")])
    ev.main([*common, "--engine", "episode", "--out", str(tmp_path / "episode")])
    a = pd.read_csv(tmp_path / "auto" / "episodes.csv")
    b = pd.read_csv(tmp_path / "episode" / "episodes.csv")
    pd.testing.assert_frame_equal(a, b, check_exact=True)


@pytest.mark.slow
def test_tune_staged_smoke(tmp_path: Path) -> None:
    """The fit at a tiny budget: stage 2 starts at the base's margins (it holds where the base
    holds), so the fit is at least the tuned rule on its seeds and within the allowed count."""
    import json

    from agents import tune_staged

    out = tmp_path / "staged.json"
    argv = ["--seeds", "24", "--windows", "1", "--maxiter", "1", "--popsize", "4", "--outcome-cache", "none"]
    assert tune_staged.main([*argv, "--extra-violations", "0.05", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["doubtful_seeds"] >= 1 and d["train_added_violations"] <= d["allowed_added_violations"]
    hold_only_kmh = 3.6 * 1330.0 / d["train_doubtful_hold_only_trip_time_s"]
    assert d["train_doubtful_mean_speed_kmh"] >= hold_only_kmh - 1e-9
    rule = StagedRule.load(out, ENV, 1)
    assert rule.window == 1 and rule.approach_kmh == 40.0


def test_two_stage_latched_asks_stage_two_only_where_the_base_holds() -> None:
    from agents.baselines import TwoStageLatched

    first = {"wind_mean_ms": 9.0, "wind_gust_ms": 12.0, "forecast_ms": 11.0, "direction_deg": 90.0}
    first["load"] = "empty"
    holds = TunedRule([50.0] * 4)  # (1 + 50) * 9 m/s: nothing stands it
    runs = TunedRule([-1.0] * 4)  # every source off: the top speed
    assert holds.decide_kmh(first) is None and runs.decide_kmh(first) == 120.0
    assert TwoStageLatched(holds, runs).decide_kmh(first) == 120.0
    assert TwoStageLatched(runs, holds).decide_kmh(first) == 120.0  # the base runs: stage 2 unasked
    assert TwoStageLatched(holds, holds).decide_kmh(first) is None


@pytest.mark.slow
def test_tune_staged_doubt_extends_to_low_postings(tmp_path: Path) -> None:
    """``--doubt-kmh 60``: the seeds where the tuned rule posts <= 60 km/h are doubtful too (on
    training seeds 10000-10011 it holds on 10000 and 10007 and posts 60 and 50 on 10001 and
    10010); the base's own violations there count in the allowance, the added ones stay within
    the extra allowed, and the file loads as a rule with that doubt."""
    import json

    from agents import tune_staged

    out = tmp_path / "staged_low.json"
    argv = ["--seeds", "12", "--windows", "1", "--maxiter", "1", "--popsize", "4", "--outcome-cache", "none"]
    argv += ["--doubt-kmh", "60", "--extra-violations", "0.1", "--out", str(out)]
    assert tune_staged.main(argv) == 0
    d = json.loads(out.read_text())
    assert d["doubt_kmh"] == 60.0 and d["doubtful_seeds"] == 4
    assert (
        d["allowed_violations"]
        == d["base_violations_on_doubtful"] + 1
        == d["allowed_added_violations"] + (d["base_violations_on_doubtful"])
    )
    assert d["train_added_violations"] <= d["allowed_added_violations"]
    rule = StagedRule.load(out, ENV, 1)
    assert rule.doubt_kmh == 60.0
    env = make_env(ENV, CFG, None, monitor=False)
    obs, _ = env.reset(seed=10001)  # posted 60 km/h by stage 1: deferred now
    assert rule.constant_action(obs, env) is None
    obs, _ = env.reset(seed=10002)  # posted 100 km/h: the tuned rule's passage
    assert rule.constant_action(obs, env) is not None
    env.close()


def test_zero_residual_scale_only_with_a_hold_output() -> None:
    env = make_env(ENV, CFG, None, monitor=False)
    from agents.common import TargetSpeedWrapper

    with pytest.raises(ValueError, match="residual_scale"):
        TargetSpeedWrapper(env, mode="residual", residual_rule="cwc_m0.3", residual_scale=0.0)
    w = TargetSpeedWrapper(env, mode="residual_hold", residual_rule="cwc_m0.3", residual_scale=0.0)
    assert w.residual_scale == 0.0 and w.action_space.shape == (2,)
    env.close()


@pytest.mark.slow
def test_residual_staged_without_speed_residual_ignores_the_speed_output() -> None:
    """``residual_scale`` 0: whatever a_v, the episode is the rule's (a_h = 0), on a seed where
    stage 2 decides (10000) and one where stage 1 runs (10002); a_h still flips the decision."""
    from agents.baselines import tuned_rule_path

    if not tuned_rule_path(ENV, 1, "staged_rule").is_file():
        pytest.skip("no fitted staged_rule")
    wk = {"mode": "residual_staged", "residual_rule": "staged_rule", "residual_scale": 0.0, "hold_bias": 0.25}
    wrapped = make_env(ENV, CFG, wk, monitor=False)

    def run(seed, a):
        obs, info = wrapped.reset(seed=seed)
        n = 0
        while True:
            obs, r, term, trunc, info = wrapped.step(np.asarray(a, dtype=np.float32))
            n += 1
            if term or trunc:
                return info["trip_time_s"], info["worst_index"], info["outcome"], n

    for seed in (10000, 10002):
        rule_run = run(seed, [0.0, 0.0])
        assert run(seed, [1.0, 0.0]) == rule_run == run(seed, [-1.0, 0.0])
    assert run(10000, [1.0, 0.0])[2] != "held" and run(10000, [1.0, 1.0])[2] == "held"
    wrapped.close()


class _Const2:
    """A stand-in model with two outputs (ModelPolicy's interface): [a_v, a_h] whatever the obs."""

    obs_rms = None

    def __init__(self, a_v: float, a_h: float) -> None:
        self.a = np.array([a_v, a_h], dtype=np.float32)

    def __call__(self, obs, env):
        return self.a


@pytest.mark.slow
def test_zero_scale_model_on_running_passages_is_the_outcome_table_row(tmp_path: Path) -> None:
    """What ``evaluate.base_passages`` relies on: a ``residual_staged`` policy with
    ``residual_scale`` 0 on a passage stage 1 does not defer sends the rule's constant action
    every step, so its lane episode equals the outcome table's row of that action, key by key
    (seeds 10001/10002 run; 10000 is deferred and absent from the lookup)."""
    from agents.baselines import tuned_rule_path
    from agents.outcomes import ROW_KEYS

    if not tuned_rule_path(ENV, 1, "staged_rule").is_file():
        pytest.skip("no fitted staged_rule")
    args = ev.build_parser().parse_args(["--env", ENV, "--level", "1", "--policies", "x", "--lanes", "2"])
    cfg, _ = ev.eval_config(args)
    wk = {"mode": "residual_staged", "residual_rule": "staged_rule", "residual_scale": 0.0, "hold_bias": 0.25}
    seeds = [10000, 10001, 10002]
    base = ev.base_passages("m", wk, args, cfg, tmp_path, seeds)
    assert sorted(base) == [10001, 10002]
    assert ev.base_passages("m", {**wk, "residual_scale": 0.1}, args, cfg, tmp_path, seeds) == {}
    runner = LaneRunner(ENV, cfg, lanes=2, threads=1)
    out = run_model(_Const2(0.9, 0.6), runner, [10001, 10002], wk)
    for s in (10001, 10002):
        e = out[s]
        row = ev._episode_row(
            "m", s, e["ret"], e["steps"], False, e["worst_start"], e["info"], runner.route_length_m
        )
        for k in ROW_KEYS:
            a, b = row[k], base[s][k]
            assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), (s, k)
    runner.close()
