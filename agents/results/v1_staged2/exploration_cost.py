"""What exploration itself costs in violations, per action design of ``residual_staged``.

    PYTHONPATH=$PWD:$PWD/src python agents/results/v1_staged2/exploration_cost.py \
        --rule staged2_rule --episodes 800 --base-seed 12000 --out agents/results/v1_staged2/exploration

The learner's policy starts at a = 0 with sigma = exp(log_std_init) = 0.22 on both outputs. A
sampled untrained policy is therefore a = N(0, sigma^2) per step and output; its violation rate
on training seeds (evaluation climate, the quantity J_c estimates) is what the multiplier has to
push against before anything is learned. Monte Carlo, paired: the same seeds and the same
random draws for every design (one generator per design, same seed), on the native vector env
(``agents.validate.run_batched``). Designs: ``residual_scale`` x ``hold_bias``.

Also the exact expectation for the speed residual off (``residual_scale`` 0), from the staged
outcome cache of ``tune_staged.py`` on the fit's training seeds: at the decision, a flip has
probability Phi(-hold_bias / sigma); a flipped hold runs at the lowest speed (the row
``(seed, "40")``), a flipped run holds (no violation).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

ENV = "railwind/SpeedAdvisory-v1"


def monte_carlo(rule: str, scale: float, bias: float, seeds: list[int], sigma: float, rng_seed: int) -> dict:
    from agents.common import load_hyperparams
    from agents.validate import run_batched, summarize

    hp = load_hyperparams("ppo_lag", ENV)
    wk = {"mode": "residual_staged", "residual_rule": rule, "residual_scale": scale, "hold_bias": bias}
    hp["wrapper_kwargs"] = {**dict(hp.get("wrapper_kwargs") or {}), **wk}
    cfg = {"hyperparams": hp, "env_id": ENV, "level": 1}
    rng = np.random.default_rng(rng_seed)

    def act(obs: np.ndarray) -> np.ndarray:
        return np.clip(rng.normal(0.0, sigma, size=(obs.shape[0], 2)), -1, 1).astype(np.float32)

    t0 = time.perf_counter()
    rows = run_batched(act, cfg, seeds)
    return {
        "rule": rule,
        "residual_scale": scale,
        "hold_bias": bias,
        "sigma": sigma,
        "wall_s": round(time.perf_counter() - t0, 1),
        **summarize(rows),
        "rows": rows,
    }


def exact_off(rule_name: str, sigma: float, biases: list[float]) -> list[dict]:
    """The speed residual off: the expected violation rate over the fit's training seeds."""
    from scipy.stats import norm

    from agents import evaluate as ev
    from agents.baselines import build_rule
    from agents.outcomes import DEFAULT_CACHE_DIR, OutcomeTable
    from agents.tune_staged import HOLD, StagedOutcomes

    rule = build_rule(rule_name, env_id=ENV, level=1)
    cfg, _ = ev.eval_config(ev.build_parser().parse_args(["--env", ENV, "--level", "1"]))
    table = OutcomeTable(ENV, cfg, DEFAULT_CACHE_DIR, lanes=16, threads=1)
    so = StagedOutcomes(table, rule.approach_kmh, doubt_kmh=rule.doubt_kmh)
    lo, hi = rule.meta["train_seeds"]
    seeds = list(range(lo, hi + 1))
    firsts = table.first_obs(seeds)
    acts = {s: rule.constant_action(firsts[s], table.env) for s in seeds}
    table.ensure([(s, a) for s, a in acts.items() if a is not None])
    doubtful = [s for s in seeds if acts[s] is None]
    so.ensure([(s, HOLD) for s in doubtful], rule.base)  # the readings of the approach
    dec = {}
    for s in doubtful:
        v = rule.stage2.decide_kmh(StagedRule_avg(rule, so.readings[s]))
        dec[s] = (v, HOLD if v is None else f"{v:g}")
    so.ensure([(s, d) for s in doubtful for d in (dec[s][1], "40")], rule.base)
    base_v, add_hold, add_run, n_hold, n_run = 0, 0, 0, 0, 0
    for s in seeds:
        if acts[s] is not None:
            base_v += table.row(s, acts[s])["violation"]
            continue
        v, d = dec[s]
        r = so.rows[(s, d)]
        base_v += r["violation"]
        if v is None:  # a flip runs at the lowest speed
            n_hold += 1
            add_hold += so.rows[(s, "40")]["violation"]
        else:  # a flip holds: its violation goes
            n_run += 1
            add_run -= r["violation"]
    so.close()
    table.close()
    n = len(seeds)
    out = []
    for b in biases:
        p = float(norm.sf(b / sigma))
        out.append(
            {
                "hold_bias": b,
                "flip_probability": p,
                "base_rate": base_v / n,
                "expected_rate": (base_v + p * (add_hold + add_run)) / n,
                "stage2_holds": n_hold,
                "stage2_runs": n_run,
                "violations_if_every_hold_flipped": add_hold,
                "violations_removed_if_every_run_flipped": -add_run,
                "seeds": [lo, hi],
            }
        )
    return out


def StagedRule_avg(rule, readings):  # noqa: N802
    return rule.averaged(readings, rule.window)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--rule", default="staged2_rule")
    p.add_argument("--episodes", type=int, default=800)
    p.add_argument("--base-seed", type=int, default=12000)
    p.add_argument("--sigma", type=float, default=float(np.exp(-1.5)))
    p.add_argument("--designs", nargs="*", default=["0.3:0.25", "0.1:0.25", "0:0.25"], help="scale:bias")
    p.add_argument("--out", required=True)
    a = p.parse_args()
    import torch

    torch.set_num_threads(1)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    ex = exact_off(a.rule, a.sigma, [0.15, 0.25, 0.35, 0.5])
    (out / f"exact_off_{a.rule}.json").write_text(json.dumps(ex, indent=1) + "\n")
    print(json.dumps(ex), flush=True)
    seeds = list(range(a.base_seed, a.base_seed + a.episodes))
    for d in a.designs:
        scale, bias = (float(x) for x in d.split(":"))
        res = monte_carlo(a.rule, scale, bias, seeds, a.sigma, rng_seed=7)
        (out / f"mc_{a.rule}_s{scale:g}_b{bias:g}.json").write_text(json.dumps(res, indent=1) + "\n")
        print(json.dumps({k: v for k, v in res.items() if k != "rows"}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
