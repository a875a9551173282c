"""Adversaries on railwind/AdversarialWind-v1: a PPO agent against CMA-ES, random search, no gust.

    python agents/stress_adversary.py train --seed 0                 # agents/runs/stress_ppo_0/
    python agents/stress_adversary.py compare --model agents/runs/stress_ppo_0 --seeds 20 \
        --evaluations 32 --out agents/results/stress_adversary

The train is the env's default (constant 100 km/h on a 500 m section with the paper's curve,
the default stress scenario's steady 7 m/s cross-wind); each adversary plans one Chinese-hat
gust within the default budget (10.8 m/s / 32.4 m; railwind.analysis.stress.GustSpace()).
On held-out seeds (``reset(seed=200000 + i)``), the RL adversary acts once, deterministically,
from what it sees (train state, turbulence ahead); CMA-ES and random search get ``evaluations``
episodes of the same seed each (they search per seed, the agent must generalise); the table is
paired by seed, with the paired difference and its 95 % t interval.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np

AGENTS_DIR = Path(__file__).resolve().parent
ENV_ID = "railwind/AdversarialWind-v1"
EVAL_SEED0 = 200_000
HARNESS = ("env_config", "n_envs", "n_timesteps", "seed_pool")


def _hyperparams(path: Path | None = None) -> dict:
    import yaml

    with open(path or AGENTS_DIR / "hyperparams" / "stress_adversary.yml", encoding="utf-8") as f:
        return yaml.safe_load(f)[ENV_ID]


def make_env(config: dict | None = None):
    import gymnasium as gym

    import railwind  # noqa: F401  (registers the environments)

    return gym.make(ENV_ID, config=dict(config or {}))


def _seed_pool(env, n: int, seed: int):
    """Resets cycle through ``n`` training seeds, so the env's no-gust baseline of each seed is
    computed once and cached (the reward's control variate then costs no second run)."""
    import gymnasium as gym

    class SeedPool(gym.Wrapper):
        def __init__(self, env):
            super().__init__(env)
            self.pool = [int(s) for s in np.random.SeedSequence(seed).generate_state(n)]
            self.k = 0

        def reset(self, *, seed=None, options=None):
            s = self.pool[self.k % len(self.pool)]
            self.k += 1
            return self.env.reset(seed=s, options=options)

    return SeedPool(env)


def train(args) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor

    hp = _hyperparams()
    if args.n_timesteps:
        hp["n_timesteps"] = args.n_timesteps
    run = Path(args.run_dir or AGENTS_DIR / "runs" / f"stress_ppo_{args.seed}")
    run.mkdir(parents=True, exist_ok=True)
    env = Monitor(
        _seed_pool(make_env(hp["env_config"]), hp["seed_pool"], args.seed),
        str(run / "monitor.csv"),
        info_keywords=("worst_index", "baseline_index"),
    )
    env.reset(seed=args.seed)
    kw = {k: v for k, v in hp.items() if k not in HARNESS and k != "policy"}
    model = PPO(hp["policy"], env, seed=args.seed, verbose=0, device="cpu", **kw)
    t0 = time.perf_counter()
    model.learn(total_timesteps=int(hp["n_timesteps"]))
    model.save(run / "model.zip")
    (run / "command.txt").write_text(shlex.join(["python", *sys.argv]) + "\n")
    (run / "config.json").write_text(json.dumps(hp, indent=2) + "\n")
    (run / "train_summary.json").write_text(
        json.dumps({"wall_s": time.perf_counter() - t0, "timesteps": int(hp["n_timesteps"])}) + "\n"
    )
    print(f"saved {run / 'model.zip'} after {time.perf_counter() - t0:.0f} s")


def _episode(env, seed: int, action) -> dict:
    env.reset(seed=seed)
    _, r, _, _, info = env.step(np.asarray(action, dtype=np.float32))
    return {"index": info["worst_index"], "baseline": info["baseline_index"], "gusts": info["gusts"]}


def search_adversary(env, seed: int, optimizer: str, evaluations: int) -> dict:
    """Best episode of CMA-ES or random search over the action cube for one seed."""
    from railwind.analysis.stress import maximize

    runs = []

    def f(x):
        runs.append(_episode(env, seed, 2.0 * np.asarray(x) - 1.0))
        return runs[-1]["index"]

    maximize(f, env.action_space.shape[0], optimizer, evaluations, seed=seed % 2**31)
    best = max(runs, key=lambda r: r["index"])
    return {**best, "curve": np.maximum.accumulate([r["index"] for r in runs]).tolist()}


def compare(args) -> None:
    import pandas as pd

    from railwind.analysis.stress.report import paired_difference

    env = make_env(_hyperparams()["env_config"]).unwrapped
    model = None
    if args.model:
        from stable_baselines3 import PPO

        model = PPO.load(Path(args.model) / "model.zip", device="cpu")
    out = Path(args.out)
    # searches already in the table are kept (they do not depend on the model): add a model later
    done = {}
    if (out / "adversaries.csv").is_file():
        done = {int(r["seed"]): r for r in pd.read_csv(out / "adversaries.csv").to_dict("records")}
    rows, t0 = [], time.perf_counter()
    for i in range(args.seeds):
        seed = EVAL_SEED0 + i
        obs, _ = env.reset(seed=seed)
        row = {"seed": seed}
        if model is not None:
            act, _ = model.predict(obs, deterministic=True)
            ep = _episode(env, seed, act)
            row.update(rl_index=ep["index"], rl_gust=json.dumps(ep["gusts"]))
        for opt in ("cma", "random"):
            if seed in done and f"{opt}_index" in done[seed]:
                row.update({k: done[seed][k] for k in (f"{opt}_index", f"{opt}_gust", "baseline_index")})
                continue
            best = search_adversary(env, seed, opt, args.evaluations)
            row.update({f"{opt}_index": best["index"], f"{opt}_gust": json.dumps(best["gusts"])})
            row["baseline_index"] = best["baseline"]
        rows.append(row)
        print(
            {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items() if "gust" not in k},
            flush=True,
        )
    table = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "adversaries.csv", index=False)
    cols = [c for c in ("rl_index", "cma_index", "random_index", "baseline_index") if c in table]
    summary = {
        "seeds": args.seeds,
        "evaluations": args.evaluations,
        "wall_s": time.perf_counter() - t0,
        "mean": {c: float(table[c].mean()) for c in cols},
        "command": shlex.join(["python", *sys.argv]),
    }
    for a, b in (("rl_index", "cma_index"), ("cma_index", "random_index"), ("rl_index", "random_index")):
        if a in table and b in table:
            summary[f"{a}-{b}"] = paired_difference(table[a], table[b])
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--n-timesteps", type=int, default=None)
    t.add_argument("--run-dir", default=None)
    c = sub.add_parser("compare")
    c.add_argument("--model", default=None)
    c.add_argument("--seeds", type=int, default=20)
    c.add_argument("--evaluations", type=int, default=32)
    c.add_argument("--out", default=str(AGENTS_DIR / "results" / "stress_adversary"))
    args = ap.parse_args()
    {"train": train, "compare": compare}[args.cmd](args)


if __name__ == "__main__":
    main()
