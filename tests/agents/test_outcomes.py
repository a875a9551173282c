"""The fast evaluation engines give the per-episode path's rows bit for bit.

* Outcome table (agents/outcomes.py): a latched rule's or the oracle's rows, looked up in the
  table of (seed, constant action) filled by batched replays, equal ``evaluate.run_episodes``
  (one env, scalar kernel, episode by episode) on the same seeds, and the table reloaded from
  disk answers without a replay.
* Batched rollouts (agents/rollouts.py): a model folder, and a residual-mode policy, run on
  the lanes equal the episode-by-episode rollouts.

The seeds are chosen from the 200-episode level-1 table: 100014 is a strong-wind seed that the
CWC rule with a 65 % margin holds on, 100135 one on which that rule violates, 100030 a violation
of the earlier tuned rule.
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
from agents.baselines import build_rule  # noqa: E402
from agents.outcomes import OutcomeTable, fixed_speed_floor  # noqa: E402
from agents.rollouts import Job, LaneRunner, run_model  # noqa: E402

ENV = "railwind/SpeedAdvisory-v1"
SEEDS = [100014, 100135, 100030]
MODEL = REPO / "agents" / "models" / "ppo_lag_decide_level1"  # a policy network: the lanes path

pytestmark = pytest.mark.slow


def _config():
    args = ev.build_parser().parse_args(["--env", ENV, "--level", "1", "--policies", "x"])
    return ev.eval_config(args)


def _same(a: dict, b: dict) -> bool:
    """Equal rows (NaN equals NaN: a trip time of an episode that did not finish)."""
    if a.keys() != b.keys():
        return False
    return all(
        x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
        for x, y in ((a[k], b[k]) for k in a)
    )


def test_table_rows_equal_direct_rollouts(tmp_path: Path) -> None:
    cfg, wk = _config()
    table = OutcomeTable(ENV, cfg, tmp_path, lanes=4, threads=1)
    specs = ["line_speed", "cwc_m0.65", "hold_always", "oracle"]
    for spec in specs:
        rule = build_rule(spec, env_id=ENV, level=1)
        if hasattr(rule, "configure"):
            rule.configure(cfg)
        got = table.policy_rows(spec, rule, SEEDS)
        want = ev.run_episodes(spec, ENV, 1, cfg, wk, SEEDS)
        assert len(got) == len(want) == len(SEEDS)
        for g, w in zip(got, want, strict=True):
            assert _same(g, w), (spec, g, w)
    assert any(r["violation"] for r in table.rows.values())  # the sample has both outcomes
    assert any(r["held"] for r in table.rows.values())
    floor = fixed_speed_floor(table, SEEDS)  # no replay: the oracle's search is in the table
    oracle = {
        r["seed"]: r for r in table.policy_rows("oracle", build_rule("oracle", env_id=ENV, level=1), SEEDS)
    }
    assert floor["seed_list"] == [s for s in SEEDS if oracle[s]["held"] or oracle[s]["violation"]]
    table.close()
    again = OutcomeTable(ENV, cfg, tmp_path, lanes=4, threads=1)
    rows = again.policy_rows("oracle", build_rule("oracle", env_id=ENV, level=1), SEEDS)
    assert again.replays == 0  # everything came from disk
    assert all(
        _same(r, w) for r, w in zip(rows, ev.run_episodes("oracle", ENV, 1, cfg, wk, SEEDS), strict=True)
    )


def test_batched_model_equals_episode_by_episode() -> None:
    cfg, wk = _config()
    spec = str(MODEL)
    runner = LaneRunner(ENV, cfg, lanes=2, threads=1)  # 3 seeds on 2 lanes: a lane takes a second job
    out = run_model(ev.build_policy(spec, ENV, 1), runner, SEEDS, ev.wrapper_kwargs_for(spec, wk))
    want = ev.run_episodes(spec, ENV, 1, cfg, wk, SEEDS)
    for w in want:
        e = out[w["seed"]]
        got = ev._episode_row(spec, w["seed"], e["ret"], e["steps"], False, e["worst_start"], e["info"], 1.0)
        got["mean_speed_kmh"] = w["mean_speed_kmh"]  # route length given as 1.0 above
        assert _same(got, w)


class _Constant:
    """A stand-in model: ModelPolicy's interface, one action whatever the observation."""

    obs_rms = None

    def __init__(self, a: float) -> None:
        self.a = np.array([a], dtype=np.float32)

    def __call__(self, obs, env):
        return self.a


def test_batched_residual_mode_equals_the_wrapper() -> None:
    from agents.common import INDEX_KEYS, make_env

    cfg, _ = _config()
    wk = {"mode": "residual", "residual_rule": "cwc_m0.3", "residual_scale": 0.3}
    runner = LaneRunner(ENV, cfg, lanes=2, threads=1)
    out = run_model(_Constant(0.4), runner, SEEDS, wk)
    env = make_env(ENV, cfg, wk, monitor=False)
    for s in SEEDS:
        obs, info = env.reset(seed=s)
        ret, steps = 0.0, 0
        while True:
            obs, r, term, trunc, info = env.step(np.array([0.4], dtype=np.float32))
            ret, steps = ret + float(r), steps + 1
            if term or trunc:
                break
        e = out[s]
        assert (e["ret"], e["steps"]) == (ret, steps)
        assert all(e["info"][f"max_{k}"] == info[f"max_{k}"] for k in INDEX_KEYS)
        assert e["info"]["trip_time_s"] == info["trip_time_s"] or math.isnan(info["trip_time_s"])


def test_lane_runner_refuses_bad_sizes() -> None:
    cfg, _ = _config()
    with pytest.raises(ValueError, match="lanes"):
        LaneRunner(ENV, cfg, lanes=0)
    with pytest.raises(ValueError, match="predict"):
        run_model(_Constant(0.0), LaneRunner(ENV, cfg, lanes=1), [100000], None, predict="fast")
    assert Job(1).action is None


def test_table_checks_itself_when_the_code_changes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A table written by other code is kept if replaying its rows gives the same bits, and
    refused (StaleOutcomeTable) if a stored value differs: the name no longer carries the code."""
    import json

    import pandas as pd

    from agents import outcomes

    cfg, _ = _config()
    table = OutcomeTable(ENV, cfg, tmp_path, lanes=4, threads=1)
    table.ensure(
        [(SEEDS[1], np.array([1.0], dtype=np.float32)), (SEEDS[1], np.array([0.5], dtype=np.float32))]
    )
    table.first_obs(SEEDS[1:2])
    table.close()
    meta_path = table.path.with_name(table.path.name.replace(".csv.gz", ".json"))
    here = json.loads(meta_path.read_text())["code"]
    assert here == outcomes.code_fingerprint()

    monkeypatch.setattr(outcomes, "code_fingerprint", lambda: "feedfacefeedface")  # "other code"
    again = OutcomeTable(ENV, cfg, tmp_path, lanes=4, threads=1)
    assert again.code == "feedfacefeedface" and json.loads(meta_path.read_text())["code"] == again.code
    again.close()

    rows = pd.read_csv(table.path)
    rows.loc[0, "max_offload_factor"] = np.nextafter(rows.loc[0, "max_offload_factor"], 9.0)  # one ulp
    rows.to_csv(table.path, index=False, compression="gzip")
    monkeypatch.setattr(outcomes, "code_fingerprint", lambda: "0123456789abcdef")
    with pytest.raises(outcomes.StaleOutcomeTable, match="max_offload_factor"):
        OutcomeTable(ENV, cfg, tmp_path, lanes=4, threads=1)
