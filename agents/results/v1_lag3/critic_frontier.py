"""Are the three level-1 critics equally good off their training data? Each run's final critic on
training seeds 99000-99999 (the validation block: never in a run's offline or on-policy data, never
held out), every option's outcome replayed where the top speed is not safe (the monotone labels
elsewhere, as ``risk_advisor.training_labels``): per critic and multiplier, the policy's
violations and mean nominal speed on those 1,000 seeds, the same seeds for every critic (paired),
for the seventh pass's runs ``lag3_l1_*`` at a common grid of lambda and at each run's own final
lambda (``lag3``: geometric mean; ``lag8``: Poisson regression).

    python agents/results/v1_lag3/critic_frontier.py --cache runs/cache_val   # ~5 min on a copy of a table
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))

from agents import evaluate as ev  # noqa: E402
from agents.baselines import V1CWC  # noqa: E402
from agents.outcomes import OutcomeTable  # noqa: E402
from agents.risk_advisor import (  # noqa: E402
    ENV,
    N_SPEEDS,
    RiskAdvisor,
    choose,
    table_features,
    training_labels,
)

SEEDS = list(range(99000, 100000))
LAMS = (700, 1000, 1400, 2000, 2800)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cache", type=Path, required=True, help="an outcome-table folder (a copy: it grows)")
    a = p.parse_args()
    cfg, _ = ev.eval_config(ev.build_parser().parse_args(["--env", ENV, "--level", "1"]))
    table = OutcomeTable(ENV, cfg, a.cache, lanes=16, threads=1)
    cwc, grid = V1CWC(0.0).rule, [r for _, r in table.oracle_grid()]
    X = table_features(table, SEEDS, cwc)
    table.ensure([(s, grid[0]) for s in SEEDS])
    from agents.outcomes import _safe

    table.ensure([(s, g) for s in SEEDS if not _safe(table.row(s, grid[0])) for g in grid[1:]])
    table.save()
    y = training_labels(table, SEEDS, grid)
    out = {"seeds": [SEEDS[0], SEEDS[-1]], "runs": {}}
    for s in range(3):
        runs = {k: RiskAdvisor.load(HERE / "advisors" / f"{k}_l1_{s}", 1) for k in ("lag3", "lag8")}
        adv = runs["lag3"]
        nom = adv.nominal
        risk = adv.model.predict_proba(X.reshape(-1, X.shape[-1]))[:, 1].reshape(X.shape[:2])
        rows = {}
        for name, lam in [*((str(v), float(v)) for v in LAMS), *((k, r.mu) for k, r in runs.items())]:
            idx = choose(risk, nom, "lagrangian", lam)
            v = np.where(idx < N_SPEEDS, y[np.arange(len(idx)), np.minimum(idx, N_SPEEDS - 1)], 0)
            rows[name] = {
                "lam": lam,
                "violations": int(v.sum()),
                "mean_nominal_speed_kmh": float(nom[idx].mean()),
            }
        out["runs"][f"lag3_l1_{s}"] = rows
        print(
            f"lag3_l1_{s}",
            " | ".join(
                f"{k}: {r['violations']} / {r['mean_nominal_speed_kmh']:.2f}" for k, r in rows.items()
            ),
        )
    table.close()
    (HERE / "critic_frontier.json").write_text(json.dumps(out, indent=1) + "\n", "utf-8")


if __name__ == "__main__":
    main()
