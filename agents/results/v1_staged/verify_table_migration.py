"""The outcome table written before the kernel merges (code fingerprint 9fd6c438) against the
current code (8f16066f): 32 random (seed, action) rows replayed and compared key by key.

    PYTHONPATH=$PWD/src python agents/results/v1_staged/verify_table_migration.py

Run twice: before the first rename (fingerprint 8f16066f, kernel merges) and after the second
(635ba01e: main's env change that drops the info key "reward", which no row reads), and a third
time after the merge of main's batched-kernel rewrite (30766d5c), and a fourth after the batched
kernel's dead batch_derivative was removed (cd556fe2): 32 rows, 0 differences each time.
"""

import time

import numpy as np
import pandas as pd

from agents.outcomes import ROW_KEYS, OutcomeTable

# the table was ..._74bc08214683, then ..._edbf133ebacc, ..._cee58fb3cc5d, ..._a046bf878ee6
OLD = "agents/data/outcomes/speedadvisory_v1_level1_9b1a492a8f80.csv.gz"
old = pd.read_csv(OLD)
rng = np.random.default_rng(0)
sample = old.iloc[rng.choice(len(old), 32, replace=False)]
cfg = {"level": 1, "reward_cost_weight": 0.0}
t = OutcomeTable("railwind/SpeedAdvisory-v1", cfg, None, lanes=16, threads=1)
t0 = time.perf_counter()
t.ensure([(int(r.seed), np.array([r.action], dtype=np.float32)) for r in sample.itertuples()])
print("replay s", time.perf_counter() - t0, t.replay_steps)
bad = 0
for r in sample.to_dict("records"):
    new = t.row(r["seed"], np.array([r["action"]], dtype=np.float32))
    for k in ROW_KEYS:
        a, b = r[k], new[k]
        same = (
            (a == b or (a != a and b != b))
            if isinstance(a, float) and isinstance(b, float)
            else str(a) == str(b)
        )
        if not same:
            bad += 1
            print("DIFF", r["seed"], r["action"], k, a, b)
print("pairs", len(sample), "diffs", bad)
