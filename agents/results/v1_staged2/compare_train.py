"""tuned_rule, staged_rule and the staged rule with doubt to 60 km/h (staged2_fit.json) on the fit's
training seeds 10000-11999, from the outcome tables (lookups; a missing row is replayed).

    PYTHONPATH=$PWD:$PWD/src python agents/results/v1_staged2/compare_train.py
"""

import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from agents import evaluate as ev  # noqa: E402
from agents.baselines import build_rule  # noqa: E402
from agents.outcomes import DEFAULT_CACHE_DIR, OutcomeTable  # noqa: E402
from agents.tune_staged import HOLD, StagedOutcomes  # noqa: E402

ENV = "railwind/SpeedAdvisory-v1"
cfg, _ = ev.eval_config(ev.build_parser().parse_args(["--env", ENV, "--level", "1"]))
table = OutcomeTable(ENV, cfg, DEFAULT_CACHE_DIR, lanes=16, threads=1)
seeds = list(range(10000, 12000))
firsts = table.first_obs(seeds)
res = {}
for name in ("staged_rule", f"staged:{Path(__file__).parent / 'staged2_fit.json'}"):
    rule = build_rule(name, env_id=ENV, level=1)
    so = StagedOutcomes(table, rule.approach_kmh, doubt_kmh=rule.doubt_kmh)
    acts = {s: rule.constant_action(firsts[s], table.env) for s in seeds}
    table.ensure([(s, a) for s, a in acts.items() if a is not None])
    doubt = [s for s in seeds if acts[s] is None]
    so.ensure([(s, HOLD) for s in doubt], rule.base)
    dec = {}
    for s in doubt:
        v = rule.stage2.decide_kmh(rule.averaged(so.readings[s], rule.window))
        dec[s] = HOLD if v is None else f"{v:g}"
    so.ensure(list(dec.items()), rule.base)
    rows = [table.row(s, acts[s]) if acts[s] is not None else so.rows[(s, dec[s])] for s in seeds]
    so.close()
    res[name.split("/")[-1]] = {
        "violations": int(sum(bool(r["violation"]) for r in rows)),
        "mean_speed_kmh": float(np.mean([r["mean_speed_kmh"] for r in rows])),
        "hold_rate": float(np.mean([r["outcome"] == "held" for r in rows])),
        "doubtful": len(doubt),
    }
tuned = build_rule("tuned_rule", env_id=ENV, level=1)
rows = [table.row(s, tuned(firsts[s], table.env)) for s in seeds]
res["tuned_rule"] = {
    "violations": int(sum(bool(r["violation"]) for r in rows)),
    "mean_speed_kmh": float(np.mean([r["mean_speed_kmh"] for r in rows])),
    "hold_rate": float(np.mean([r["outcome"] == "held" for r in rows])),
}
table.close()
print(json.dumps(res, indent=1))
(Path(__file__).parent / "compare_train.json").write_text(json.dumps(res, indent=1) + "\n")
