"""How often the PLAN.md rule would let a drifted candidate through, by validation size.

A candidate's validation violations minus the rule's on the same seeds is b - c, b and c the
discordant counts (candidate only / rule only). Taking the held-out discordance rates of the
chosen level-2 policies (level2_headline_sel/summary.md: 10 / 1, 19 / 6, 4 / 5 in 2,000) as the
true rates, b - c on N validation seeds is Skellam(b N / 2000, c N / 2000); eligible iff
b - c <= floor(0.2 % N). Also the chance that a run whose 4 candidates are all like it passes
at least one as eligible (validation noise taken as independent between candidates; with none
eligible the rule still returns the fewest-violation one, so it has no "refuse" outcome).

    python agents/results/v1_sel/power.py > agents/results/v1_sel/power.txt
"""

import math

from scipy.stats import skellam

CASES = {"sel_0 (10 / 1)": (10, 1), "sel_2 (19 / 6)": (19, 6), "sel_1 (4 / 5)": (4, 5)}
print("| validation episodes | allowance | policy (held-out b / c) | P(eligible) | P(>= 1 of 4 eligible) |")
print("|---|---|---|---|---|")
for n in (500, 1000, 2000):
    m = math.floor(0.002 * n + 1e-9)
    for k, (b, c) in CASES.items():
        p = float(skellam.cdf(m, b * n / 2000, c * n / 2000))
        print(f"| {n} | rule + {m} | {k} | {p:.2f} | {1 - (1 - p) ** 4:.2f} |")
