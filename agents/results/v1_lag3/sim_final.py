"""The eighth pass's final-multiplier rule, chosen before it was applied to any run.

The seventh pass's runs end with lambda = the geometric mean of the last 20 % of the updates,
an average of the log controller's sawtooth: on the synthetic curve of ``sim_log.py`` (the same
runs: L = 0.75 %, kappa 0.6, batch 32, 3,000 simulated runs) the final policy's true cost spans
0.39-0.83 % (10-90 %). This compares that with longer geometric means and with
``agents.lag_advisor.poisson_multiplier`` (a Poisson regression of each update's violation count
on log lambda over the last part of the run, solved for a target cost), and prints per rule the
final policy's true cost (median, 10-90 %), P(<= 20 of 2,000 held out) and P(0.5 % < true cost
< 0.85 %), the range in which the sixth and seventh passes' policies met both the 1 % and the
+3 km/h criteria.

    python agents/results/v1_lag3/sim_final.py      # ~10 s
"""

import sys
from pathlib import Path

import numpy as np
from scipy.stats import binom

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from agents.lag_advisor import LogIntegral, poisson_multiplier  # noqa: E402

N, L, KAPPA, BATCH = 8400, 0.0075, 0.6, 32


def J(lam: float, scale: float) -> float:
    return min(0.25, 0.007 * scale * (max(lam, 1.0) / 1250) ** -1.5)


def main() -> None:
    rules = {"geometric mean, last 20 % (seventh pass)": [], "geometric mean, last 50 %": []}
    rules |= {"geometric mean, all": [], "poisson, last 80 %, target 0.65 %": []}
    rules |= {"poisson, last 80 %, target 0.70 %": [], "poisson, all, target 0.65 %": []}
    for r in range(3000):
        rng = np.random.default_rng(r)
        scale, lam0 = np.exp(rng.normal(0, 0.3)), 1688 * np.exp(rng.normal(0, 0.3))
        ctl, lams, ks = LogIntegral(lam0, KAPPA, L), [], []
        for _ in range(N // BATCH):
            k = int(rng.binomial(BATCH, J(ctl.lam, scale)))
            lams.append(ctl.lam)
            ks.append(k)
            ctl.step(k, BATCH)
        lams, ks, n = np.array(lams), np.array(ks), np.full(len(ks), BATCH)
        for name, share in (("last 20 %", 0.2), ("last 50 %", 0.5), ("all", 1.0)):
            key = "geometric mean, " + name + (" (seventh pass)" if share == 0.2 else "")
            rules[key].append(J(float(np.exp(np.log(lams[-round(share * len(lams)) :]).mean())), scale))
        for key, target, share in (
            ("poisson, last 80 %, target 0.65 %", 0.0065, 0.8),
            ("poisson, last 80 %, target 0.70 %", 0.007, 0.8),
            ("poisson, all, target 0.65 %", 0.0065, 1.0),
        ):
            rules[key].append(J(poisson_multiplier(lams, ks, n, target, share)["lam"], scale))
    for key, v in rules.items():
        v = np.array(v)
        print(
            f"{key:42s} true cost {np.median(v):.4f} [{np.quantile(v, 0.1):.4f}, {np.quantile(v, 0.9):.4f}]  "
            f"P(held out <= 1 %) {np.mean(binom.cdf(20, 2000, v)):.3f}  "
            f"P(0.5 % < cost < 0.85 %) {np.mean((v > 0.005) & (v < 0.0085)):.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
