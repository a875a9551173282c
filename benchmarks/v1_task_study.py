"""What ``railwind/SpeedAdvisory-v1`` must show (issue 10), measured: the CWC of the task, the
hindsight oracle on held-out seeds, the CWC rule at level 0 and the rule-against-oracle gap at
level 1. CPU-heavy: run in the background; every step writes its CSV/JSON under
``docs/v1-study/`` with the command and the wall time.

    python benchmarks/v1_task_study.py cwc --loads empty --directions -120 -90 -60 --out a.csv
    python benchmarks/v1_task_study.py oracle --level 1 --seeds 100000 100500 --out o.csv
    python benchmarks/v1_task_study.py rule --level 0 --margin 0.1 --seeds 100000 100500
    python benchmarks/v1_task_study.py gap --oracle o.csv --level 1      # margins vs oracle
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE.parent / "docs" / "v1-study"


def _stamp(path: Path, wall_s: float, extra: dict | None = None) -> None:
    cmd = "python benchmarks/v1_task_study.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    meta = {"command": cmd, "wall_s": round(wall_s, 1), **(extra or {})}
    path.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n", "utf-8")


def cmd_cwc(a: argparse.Namespace) -> None:
    from railwind.envs.rules import v1_cwc_table

    t = time.perf_counter()
    df = v1_cwc_table(directions_deg=a.directions, loads=a.loads, seed=a.seed, u_max_ms=a.u_max, tol_ms=a.tol)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    _stamp(out, time.perf_counter() - t, {"episodes": int(df["episodes"].sum())})
    print(df.to_string())


def cmd_oracle(a: argparse.Namespace) -> None:
    """The oracle in blocks of ``--block`` seeds, appended to the CSV (resumable: seeds already
    in it are skipped), so a long run can be read while it goes."""
    import pandas as pd

    from railwind.envs.oracle import hindsight_oracle

    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = set(pd.read_csv(out)["seed"]) if out.exists() else set()
    todo = [s for s in range(a.seeds[0], a.seeds[1]) if s not in done]
    kw = {"terminate_on_violation": True} if a.search == "fastest" else {}
    t = time.perf_counter()
    for i in range(0, len(todo), a.block):
        df = hindsight_oracle(
            "railwind/SpeedAdvisory-v1",
            todo[i : i + a.block],
            search=a.search,
            n_workers=a.workers,
            level=a.level,
            **kw,
        )
        df.to_csv(out, mode="a", header=not out.exists(), index=False)
        print(f"{len(done) + i + len(df)} seeds, {time.perf_counter() - t:.0f} s", flush=True)
    df = pd.read_csv(out)
    prev = json.loads(out.with_suffix(".json").read_text()) if out.with_suffix(".json").exists() else {}
    _stamp(out, prev.get("wall_s", 0.0) + time.perf_counter() - t, {"seeds": len(df)})
    print(df["best_action"].value_counts(normalize=True).to_string())
    print("feasible", df["feasible"].mean(), "mean best trip", df["best_trip_time_s"].mean())


def _first_obs(level: int, seeds: list[int]) -> dict[int, tuple[float, float, str]]:
    """Per seed, what the CWC rule reads at the reset: mean wind [m/s], direction [deg], load."""
    import gymnasium as gym
    import numpy as np

    import railwind.envs  # noqa: F401

    env = gym.make("railwind/SpeedAdvisory-v1", level=level)
    names = env.unwrapped.observation_names
    out = {}
    for s in seeds:
        obs, _ = env.reset(seed=s)
        d = float(np.degrees(np.arctan2(obs[names.index("wind_dir_sin")], obs[names.index("wind_dir_cos")])))
        out[s] = (
            float(obs[names.index("wind_mean")]) * 30.0,
            d,
            "loaded" if obs[names.index("loaded")] > 0.5 else "empty",
        )
    return out


def trip_time_of(speed_kmh: float | None) -> float:
    """Trip time [s] of a constant advice (the ATO's speed profile does not depend on the wind;
    None: the hold)."""
    import gymnasium as gym

    import railwind.envs  # noqa: F401
    from railwind.envs.oracle import rollout_constant

    env = gym.make("railwind/SpeedAdvisory-v1", level=0, wind_speed_ms=0.0).unwrapped
    a = env.action_for_speed(speed_kmh) if speed_kmh is not None else [-1.0]
    import numpy as np

    return rollout_constant(env, 0, np.asarray(a, dtype=np.float32))["trip_time_s"]


def cmd_gap(a: argparse.Namespace) -> None:
    """The CWC rule at each margin against the oracle on the oracle's seeds. A rule's advice is
    one constant action (a grid speed or the hold) per seed, so its verdict is that of the
    oracle's replay at the same speed where the oracle ran it (speeds at or above the best) and
    a new replay otherwise (cached in ``--cache``)."""
    import gymnasium as gym
    import numpy as np
    import pandas as pd

    import railwind.envs  # noqa: F401
    from railwind.envs.oracle import rollout_constant, speed_column
    from railwind.envs.rules import CWCRule

    t = time.perf_counter()
    orc = pd.concat([pd.read_csv(p) for p in a.oracle]).drop_duplicates("seed").set_index("seed")
    seeds = list(orc.index)
    first = _first_obs(a.level, seeds)
    margins = [round(m, 3) for m in np.arange(0.0, a.max_margin + 1e-9, a.step)]
    cache_p = Path(a.cache)
    cache = (
        pd.read_csv(cache_p) if cache_p.exists() else pd.DataFrame(columns=["seed", "speed_kmh", "violated"])
    )
    known = {(int(r.seed), float(r.speed_kmh)): bool(r.violated) for r in cache.itertuples()}
    env = gym.make("railwind/SpeedAdvisory-v1", level=a.level, terminate_on_violation=True).unwrapped
    trip: dict = {}

    def trip_time(v):
        if v not in trip:
            trip[v] = trip_time_of(v)
        return trip[v]

    def verdict(s, v):
        """True/False, or None if neither the oracle nor the cache has run seed s at v."""
        worst = orc.loc[s, speed_column(v)]
        if np.isfinite(worst):
            return bool(worst >= 0.8)  # the oracle's replay (an unsafe outcome reads >= the limit)
        return known.get((s, v))

    rows = []
    for m in margins:
        rule = CWCRule(a.table, margin=m)
        posted = {s: rule.restriction_kmh(*first[s]) for s in seeds}
        runs = [(s, v) for s, v in posted.items() if v is not None]
        lower = sum(bool(verdict(s, v)) for s, v in runs)
        unknown = [(s, v) for s, v in runs if verdict(s, v) is None]
        exact = not unknown
        # a margin whose known violations alone exceed the rate fails whatever the rest give;
        # otherwise replay the rest
        if unknown and lower / len(seeds) <= a.max_rate:
            for s, v in unknown:
                known[(s, v)] = bad = rollout_constant(env, s, env.action_for_speed(v))["violated"]
                pd.DataFrame([{"seed": s, "speed_kmh": v, "violated": bad}]).to_csv(
                    cache_p, mode="a", header=not cache_p.exists(), index=False
                )
            lower, exact = sum(bool(verdict(s, v)) for s, v in runs), True
        times = [trip_time(v) for v in posted.values()]
        rows.append(
            {
                "margin": m,
                "violations": int(lower),
                "exact": exact,
                "violation_rate": lower / len(seeds),
                "mean_trip_time_s": float(np.mean(times)),
                "holds": len(seeds) - len(runs),
                "replays_needed": len(unknown),
            }
        )
        print(rows[-1], flush=True)
        if exact and lower / len(seeds) <= a.max_rate and not a.all:
            break  # trip times grow with the margin: the first qualifying margin is the fastest rule
    res = pd.DataFrame(rows)
    out = Path(a.out)
    res.to_csv(out, index=False)
    ok = res[res["exact"] & (res["violation_rate"] <= a.max_rate)]
    best = ok.loc[ok["mean_trip_time_s"].idxmin()] if len(ok) else None
    o_mean = float(orc["best_trip_time_s"].mean())
    extra = {"oracle_mean_trip_time_s": o_mean, "seeds": len(seeds)}
    if best is not None:
        extra.update(
            rule_margin=float(best["margin"]),
            rule_mean_trip_time_s=float(best["mean_trip_time_s"]),
            rule_violation_rate=float(best["violation_rate"]),
            oracle_shorter_by=1.0 - o_mean / float(best["mean_trip_time_s"]),
        )
    _stamp(out, time.perf_counter() - t, extra)
    print(res.to_string())
    print(json.dumps(extra, indent=2))


def cmd_rule(a: argparse.Namespace) -> None:
    """Rollouts of the CWC rule policy (as an agent would run it) on the seeds; per-episode CSV."""
    import gymnasium as gym
    import pandas as pd
    from scipy.stats import binomtest

    import railwind.envs  # noqa: F401
    from railwind.envs.rules import CWCRule, CWCRulePolicy

    t = time.perf_counter()
    env = gym.make("railwind/SpeedAdvisory-v1", level=a.level, rails=a.rails)
    policy = CWCRulePolicy(CWCRule(a.table, margin=a.margin))
    rows = []
    for s in range(a.seeds[0], a.seeds[1]):
        obs, info = env.reset(seed=s)
        policy.reset()
        while True:
            obs, _, term, trunc, info = env.step(policy(obs, env))
            if term or trunc:
                break
        rows.append(
            {
                "seed": s,
                "posted_kmh": policy.posted_kmh,
                "violated": info["violated"],
                "worst_index": info["worst_index"],
                "trip_time_s": info["trip_time_s"],
                "outcome": info["outcome"],
                "load": info["load"],
                "wind_mean_ms": info["wind_mean_ms"],
            }
        )
    df = pd.DataFrame(rows)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    k, n = int(df["violated"].sum()), len(df)
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    extra = {
        "episodes": n,
        "violations": k,
        "clopper_pearson_upper_95": ci.high,
        "mean_trip_time_s": float(df["trip_time_s"].mean()),
        "margin": a.margin,
    }
    _stamp(out, time.perf_counter() - t, extra)
    print(json.dumps(extra, indent=2))


def cmd_report(a: argparse.Namespace) -> None:
    """Markdown tables of the results in ``docs/v1-study/`` (pasted into docs/envs.md)."""
    import pandas as pd

    for level in (1, 2):
        p = OUT / f"oracle_level{level}.csv"
        if not p.exists():
            continue
        full = pd.read_csv(p)
        for n in sorted({200, len(full)}):
            _report_oracle(level, full.iloc[:n])


def _report_oracle(level: int, df) -> None:
    n = len(df)
    order = [c[len("worst_") :] for c in df.columns if c.startswith("worst_") and c != "worst_hold"]
    frac = df["best_action"].astype(str).value_counts()
    cells = [f"{100 * frac.get(k, 0) / n:.1f} %" for k in [*order, "hold"]]
    print(
        f"level {level}, {n} seeds: feasible {df['feasible'].mean():.3f}; mean best trip time "
        f"{df['best_trip_time_s'].mean():.1f} s"
    )
    print("| " + " | ".join([f"{k} km/h" for k in order] + ["hold"]) + " |")
    print("|" + "---|" * (len(order) + 1))
    print("| " + " | ".join(cells) + " |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("cwc")
    c.add_argument("--directions", type=float, nargs="+", default=[-120, -90, -60, 60, 90, 120])
    c.add_argument("--loads", nargs="+", default=["empty", "loaded"])
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--u-max", type=float, default=25.0)
    c.add_argument("--tol", type=float, default=0.25)
    c.add_argument("--out", default=str(OUT / "cwc.csv"))
    o = sub.add_parser("oracle")
    o.add_argument("--level", type=int, default=1)
    o.add_argument("--seeds", type=int, nargs=2, default=[100000, 100500])
    o.add_argument("--search", default="fastest")
    o.add_argument("--workers", type=int, default=1)
    o.add_argument("--block", type=int, default=25)
    o.add_argument("--out", default=None)
    g = sub.add_parser("gap")
    g.add_argument("--oracle", nargs="+", default=[str(OUT / "oracle_level1.csv")])
    g.add_argument("--all", action="store_true", help="all margins, not up to the first qualifying one")
    g.add_argument("--level", type=int, default=1)
    g.add_argument("--table", default=None, help="CWC CSV (default: the committed one)")
    g.add_argument("--max-margin", type=float, default=1.5)
    g.add_argument("--step", type=float, default=0.05)
    g.add_argument("--max-rate", type=float, default=0.01)
    g.add_argument("--cache", default=str(OUT / "rule_replays_level1.csv"))
    g.add_argument("--out", default=str(OUT / "gap_level1.csv"))
    r = sub.add_parser("rule")
    r.add_argument("--level", type=int, default=0)
    r.add_argument("--margin", type=float, default=0.1)
    r.add_argument("--table", default=None)
    r.add_argument("--rails", default="level", choices=("level", "fixed", "drawn"))
    r.add_argument("--seeds", type=int, nargs=2, default=[100000, 100500])
    r.add_argument("--out", default=None)
    sub.add_parser("report")
    a = p.parse_args(argv)
    if a.cmd == "rule" and a.out is None:
        a.out = str(OUT / f"rule_level{a.level}_margin{a.margin:g}.csv")
    if a.cmd == "oracle" and a.out is None:
        a.out = str(OUT / f"oracle_level{a.level}.csv")
    {"cwc": cmd_cwc, "oracle": cmd_oracle, "gap": cmd_gap, "rule": cmd_rule, "report": cmd_report}[a.cmd](a)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
