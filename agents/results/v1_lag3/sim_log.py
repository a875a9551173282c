"""The seventh pass's controller choice, made before its runs on a synthetic cost curve.

J(lambda) = 0.7 % * s * (lambda / 1250) ** -1.5 (capped at 25 %) is the sixth pass's power-law fit
to the fifth pass's out-of-fold cost curve (``v1_lag/sim_pid.py``), with a run-specific factor
s = exp(N(0, 0.3)) (critics differ) and a starting multiplier lam0 = 1688 exp(N(0, 0.3)) (1688:
the committed ``risk_advisor``'s mu, fitted on the training seeds). A run is 8,400 episodes (the
sixth pass's budget); each batch's violations are Binomial(batch, J(lambda)). Per controller and
limit L, over 3,000 simulated runs: P(the last 20 % of the episodes' observed cost lies in
L +- 20 %), the final policy's true cost (median and 10-90 %), P(2,000 held-out episodes of the
final policy have <= 20 violations), and the product of the two cubed (all three training seeds).

    python agents/results/v1_lag3/sim_log.py      # ~8 s
"""

import sys
from pathlib import Path

import numpy as np
from scipy.stats import binom

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

from agents.lag_advisor import PID, LogIntegral  # noqa: E402

N = 8400


def J(lam: float, scale: float) -> float:
    return 0.25 if lam <= 1 else min(0.25, 0.007 * scale * (lam / 1250) ** -1.5)


def run(make, lam0: float, batch: int, rng, scale: float) -> tuple[float, float]:
    ctl, lams, counts = make(lam0), [], []
    for _ in range(N // batch):
        k = int(rng.binomial(batch, J(ctl.lam, scale)))
        lams.append(ctl.lam)
        counts.append(k)
        ctl.step(k, batch)
    t = max(1, round(0.2 * len(lams)))
    return sum(counts[-t:]) / (t * batch), J(ctl.final(np.array(lams[-t:])), scale)


def controllers(L: float):
    """(name, batch, factory of lam0) of each controller compared; each ends as the loop does
    (``final``: the PID's mean, the log controller's geometric mean of the last 20 %)."""
    yield "pid Kp 100 Ki 120, batch 400", 400, lambda lam0: PID(100.0, 120.0, 0.0, L)
    for k in (0.3, 0.6, 0.9):
        yield f"log kappa {k}, batch 32", 32, lambda lam0, k=k: LogIntegral(lam0, k, L)


def main() -> None:
    for L in (0.0065, 0.0075):
        for name, batch, make in controllers(L):
            inb, fin = [], []
            for r in range(3000):
                rng = np.random.default_rng(r)
                scale, lam0 = np.exp(rng.normal(0, 0.3)), 1688 * np.exp(rng.normal(0, 0.3))
                obs, true = run(make, lam0, batch, rng, scale)
                inb.append(0.8 * L <= obs <= 1.2 * L)
                fin.append(true)
            fin = np.array(fin)
            p_band, p_ho = float(np.mean(inb)), float(np.mean(binom.cdf(20, 2000, fin)))
            print(
                f"L {L:.4f} {name:30s} P(band) {p_band:.2f}  final true cost {np.median(fin):.4f} "
                f"[{np.quantile(fin, 0.1):.4f}, {np.quantile(fin, 0.9):.4f}]  P(held out <= 1 %) "
                f"{p_ho:.3f}  P(both, 3 seeds) {(p_band * p_ho) ** 3:.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
