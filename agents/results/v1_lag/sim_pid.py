"""A check of the PID gains before the runs: the loop simulated on a synthetic cost curve.

J(lambda) = 0.7 % * (lambda / 1250) ** -1.5 (capped at 25 %; 25 % at lambda = 0) is a power-law
fit to the fifth pass's out-of-fold cost curve of mu on the training seeds (risk_advisor_1's
``mu_curve``: 1.2 % at 800, 0.7 % at 1,250, 0.6 % at 1,370). Per setting, 2,000 simulated runs of
19 iterations of a Binomial(B, J(lambda)) cost; printed: the true cost of the final policy (lambda
averaged over the last 20 % of the iterations), its median and 10-90 % range, the median final
lambda, and the share of runs whose sampled last-20 % cost lies in L +- 20 %.

    python agents/results/v1_lag/sim_pid.py
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from agents.lag_advisor import PID  # noqa: E402


def J(lam: float) -> float:
    return 0.25 if lam <= 1 else min(0.25, 0.007 * (lam / 1250) ** -1.5)


L = 0.0075
SETTINGS = [(100, 120, 0, 400, 19), (0, 120, 0, 400, 19), (200, 100, 0, 400, 19), (100, 80, 0, 400, 19)]
for kp, ki, kd, B, n in SETTINGS:
    res, lf, inb = [], [], []
    for r in range(2000):
        rng = np.random.default_rng(r)
        pid = PID(kp, ki, kd, L)
        lams, costs = [], []
        for _ in range(n):
            c = rng.binomial(B, J(pid.lam)) / B
            lams.append(pid.lam)
            costs.append(J(pid.lam))
            pid.update(c)
        t = max(1, round(0.2 * n))
        sampled = rng.binomial(B * t, np.mean(costs[-t:])) / (B * t)
        lf.append(np.mean(lams[-t:]))
        res.append(J(np.mean(lams[-t:])))
        inb.append(0.8 * L <= sampled <= 1.2 * L)
    q10, q90 = np.quantile(res, [0.1, 0.9])
    print(
        f"Kp {kp} Ki {ki} Kd {kd} B {B} n {n}: final true cost median {np.median(res):.4f} "
        f"[10-90 %: {q10:.4f}, {q90:.4f}], final lambda median {np.median(lf):.0f}, "
        f"P(last 20 % in the band) {np.mean(inb):.2f}"
    )
