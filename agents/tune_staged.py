"""Fit ``staged_rule``: the tuned rule, and where it holds a slow approach and a late decision.

    python agents/tune_staged.py --env railwind/SpeedAdvisory-v1 --level 1 --seeds 2000

The rule (:class:`agents.baselines.StagedRule`): stage 1 is ``tuned_rule`` on the first
observation; where it would hold, the train approaches at ``--approach-kmh`` (the hold stays
possible ~22 s longer than at 120 km/h), and at the last step at which it can still stop before
the home signal, stage 2 (a :class:`agents.baselines.TunedRule` with margins of its own per
source, band and load) decides on the means of the last ``window`` readings: a grid speed for
the rest of the passage, or the hold.

Where stage 1 runs, the staged rule *is* the tuned rule (same actions, same episode), so the fit
concerns only the doubtful seeds. There the approach is the same for every decision (the ATO's
speed profile on the sheltered approach does not depend on the wind), so the readings up to the
decision and, per (seed, decision), the episode are fixed: one replay per seed of the hold
(which records the readings) and, lazily, one per (seed, speed) a candidate asks for, batched
per CMA-ES generation (:class:`agents.rollouts.LaneRunner`, ``StagedRule(force=...)``) and
cached in ``agents/data/outcomes/staged_<table>_a<approach>.csv.gz``.

**Objective**, on the TRAINING seeds ``reset(seed=10000 + i)`` (held-out seeds are >= 100000):
maximise the mean speed over the doubtful seeds (route length / trip time, a hold with its
delay) subject to at most ``--extra-violations`` (as a fraction of ALL the training seeds,
default 0.0015) violations among them: the tuned rule holds there and never violates, so these
are violations the staged rule adds. (On 2,000 paired episodes McNemar's exact test finds 6
added violations and none removed significant, p = 0.031, and 5 not, p = 0.063.) CMA-ES (``cma``)
per ``window`` of ``--windows`` from stage 2 = the tuned rule's margins; the start (all of them
hold where the tuned rule does, on the first observation) is scored exactly.

Writes ``agents/data/staged_rule_<env>_level<L>.json``, which ``evaluate.py`` loads as
``staged_rule``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from agents.baselines import (  # noqa: E402
    SOURCES,
    StagedRule,
    TunedRule,
    build_rule,
    first_observation,
    tuned_rule_path,
)
from agents.tune_rule import OFF, MarginGrid, cma_search  # noqa: E402

TRAIN_BASE_SEED = 10_000
HOLD = "hold"


class StagedOutcomes:
    """Per doubtful seed the approach's readings and, per decision (a grid speed or the hold),
    the episode's row, replayed lazily in batches and cached on disk."""

    def __init__(self, table: Any, approach_kmh: float, cache: bool = True, doubt_kmh: float = 0.0) -> None:
        self.table = table  # agents.outcomes.OutcomeTable: the env config, first observations
        self.approach_kmh = float(approach_kmh)
        # the approach and the forced decision fix the episode whatever stage 1 posted, so one
        # cache serves every doubt_kmh (a doubt only adds seeds)
        self.doubt_kmh = float(doubt_kmh)
        self.rows: dict[tuple[int, str], dict[str, Any]] = {}
        self.readings: dict[int, list[dict[str, Any]]] = {}
        self.replays, self.replay_s, self.steps = 0, 0.0, 0
        self.path = None
        if cache and table.path is not None:
            stem = table.path.name.replace(".csv.gz", "")
            self.path = table.path.with_name(f"staged_{stem}_a{int(self.approach_kmh)}.csv.gz")
            self._rpath = table.path.with_name(f"staged_{stem}_a{int(self.approach_kmh)}.readings.csv.gz")
            self._load()
        self._runner = None

    def _load(self) -> None:
        import pandas as pd

        if self.path.is_file():
            f = pd.read_csv(self.path, keep_default_na=False)
            # an episode that ends in a violation has no trip time (NaN, written empty)
            f["trip_time_s"] = pd.to_numeric(f["trip_time_s"], errors="coerce")
            for r in f.to_dict("records"):
                r["violation"], r["held"] = bool(r["violation"]), bool(r["held"])
                self.rows[(int(r["seed"]), str(r["force"]))] = r
        if self._rpath.is_file():
            f = pd.read_csv(self._rpath)
            for seed, g in f.groupby("seed"):
                self.readings[int(seed)] = (
                    g.sort_values("step").drop(columns=["seed", "step"]).to_dict("records")
                )

    def save(self) -> None:
        import pandas as pd

        from agents.outcomes import _atomic_csv

        if self.path is None:
            return
        _atomic_csv(pd.DataFrame([self.rows[k] for k in sorted(self.rows)]), self.path)
        rr = [
            {"seed": s, "step": j, **r} for s in sorted(self.readings) for j, r in enumerate(self.readings[s])
        ]
        _atomic_csv(pd.DataFrame(rr), self._rpath)

    def ensure(self, pairs: list[tuple[int, str]], base: Any) -> None:
        """Replay the (seed, decision) pairs not known yet; decision ``"hold"`` or ``"<km/h>"``."""
        from agents.evaluate import lane_row
        from agents.outcomes import ROW_KEYS
        from agents.rollouts import Job, LaneRunner, rule_actor

        todo = sorted({p for p in pairs if p not in self.rows})
        if not todo:
            return
        t0 = time.perf_counter()
        if self._runner is None:
            t = self.table
            self._runner = LaneRunner(t.env_id, t.config, lanes=t.lanes, threads=t.threads)
        runner = self._runner
        proto = StagedRule(base, base, self.approach_kmh, doubt_kmh=self.doubt_kmh, force=HOLD)
        act, on_reset, copies = rule_actor(proto, runner)
        lane_of: dict[int, int] = {}

        def reset(i: int, job: Job, obs: np.ndarray) -> None:
            lane_of[id(job)] = i
            on_reset(i, job, obs)
            copies[i].force = job.tag if job.tag == HOLD else float(job.tag)

        def done(job: Job, summary: dict[str, Any]) -> None:
            rule = copies[lane_of[id(job)]]
            row = lane_row("staged", job.seed, summary, runner.route_length_m)
            if rule.decision is None:
                raise RuntimeError(f"seed {job.seed}: stage 1 did not defer (not a doubtful seed)")
            self.rows[(job.seed, job.tag)] = {
                "seed": job.seed,
                "force": job.tag,
                "decision_step": rule.decision["step"],
                **{k: row[k] for k in ROW_KEYS},
            }
            if job.seed not in self.readings:
                self.readings[job.seed] = [
                    {
                        k: r[k]
                        for k in ("wind_mean_ms", "wind_gust_ms", "forecast_ms", "direction_deg", "load")
                    }
                    for r in rule.readings
                ]
            self.replays += 1

        steps0 = runner.env_steps
        runner.run([Job(int(s), tag=f) for s, f in todo], done, act=act, on_reset=reset)
        self.steps += runner.env_steps - steps0
        self.replay_s += time.perf_counter() - t0
        self.save()

    def close(self) -> None:
        if self._runner is not None:
            self._runner.close()


class LatchedOutcomes:
    """The ablation of the late decision: stage 2 decides on the FIRST observation and its
    verdict is posted from the start (a constant action: the outcome table's rows). The same
    interface as :class:`StagedOutcomes` (``rows``, ``readings``, ``ensure``)."""

    def __init__(self, table: Any, seeds: list[int]) -> None:
        from agents.common import speed_action
        from railwind.envs.speed_advisory_v1 import HOLD_ACTION

        self.table, self.replays, self.steps = table, 0, 0
        firsts = table.first_obs(seeds)
        self.readings = {s: [first_observation(o, table.env)] for s, o in firsts.items()}
        self.action = {HOLD: np.array([HOLD_ACTION], dtype=np.float32)}
        for v in table.unwrapped.speed_grid_kmh:
            self.action[f"{v:g}"] = speed_action(table.env, float(v) / 3.6)
        self.rows = _RowView(self)

    def ensure(self, pairs: list[tuple[int, str]], base: Any) -> None:
        before = self.table.replays
        self.table.ensure((s, self.action[d]) for s, d in pairs)
        self.replays += self.table.replays - before

    def close(self) -> None:
        self.table.save()


class _RowView:
    def __init__(self, o: LatchedOutcomes) -> None:
        self.o = o

    def __getitem__(self, key: tuple[int, str]) -> dict[str, Any]:
        return self.o.table.row(key[0], self.o.action[key[1]])


class Fit(MarginGrid):
    """Stage 2's verdicts on the doubtful seeds: :class:`MarginGrid` (the arithmetic of
    :meth:`TunedRule.need_ms` and :meth:`TunedRule.decide_kmh`) on :meth:`StagedRule.averaged`
    inputs."""

    def __init__(self, outcomes: StagedOutcomes, seeds: list[int], window: int, sources: tuple[str, ...]):
        self.o, self.seeds, self.window = outcomes, list(seeds), int(window)
        avg = [StagedRule.averaged(outcomes.readings[s], self.window) for s in self.seeds]
        for a in avg:
            a["load"] = str(a["load"])
        self.avg = avg
        super().__init__(avg, sources)

    def rule(self, x: np.ndarray) -> TunedRule:
        m = self.margins(x)
        first = self.sources[0]
        return TunedRule(m[first], first, extra={k: v for k, v in m.items() if k != first})

    def decisions(self, x: np.ndarray) -> list[str]:
        n = len(self.speeds)
        return [f"{self.speeds[k]:g}" if k < n else HOLD for k in self.choice(x)]

    def figures(self, dec: list[str]) -> tuple[int, float, float]:
        rows = [self.o.rows[(s, d)] for s, d in zip(self.seeds, dec, strict=True)]
        return (
            int(sum(r["violation"] for r in rows)),
            float(np.sum([r["mean_speed_kmh"] for r in rows])),
            float(np.mean([d != HOLD for d in dec])),
        )


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="railwind/SpeedAdvisory-v1")
    p.add_argument("--level", type=int, default=1)
    p.add_argument("--seeds", type=int, default=2000, help=f"training seeds {TRAIN_BASE_SEED} + i")
    p.add_argument("--base-seed", type=int, default=TRAIN_BASE_SEED)
    p.add_argument("--base", default="tuned_rule", help="stage 1 (a latched rule name)")
    p.add_argument("--approach-kmh", type=float, default=40.0)
    p.add_argument(
        "--doubt-kmh",
        type=float,
        default=0.0,
        help="stage 1 postings at or below this speed are doubtful too (0: only its holds)",
    )
    p.add_argument(
        "--start",
        default=None,
        metavar="JSON",
        help="CMA-ES start: the stage 2 of this staged-rule file (default: the base's margins)",
    )
    p.add_argument(
        "--name",
        default="staged_rule",
        help="without --out: writes agents/data/<name>_<env>_level<L>.json",
    )
    p.add_argument("--windows", type=int, nargs="+", default=[1, 3, 5])
    p.add_argument("--sources", nargs="+", default=list(SOURCES), choices=SOURCES)
    p.add_argument(
        "--extra-violations",
        type=float,
        default=0.0015,
        help="violations allowed on the doubtful seeds, as a fraction of all training seeds",
    )
    p.add_argument("--sigma0", type=float, default=0.2)
    p.add_argument("--popsize", type=int, default=12)
    p.add_argument("--maxiter", type=int, default=30)
    p.add_argument("--seed", type=int, default=1, help="CMA-ES seed")
    p.add_argument(
        "--max-seconds", type=float, default=None, help="per window: stop after the generation past this"
    )
    p.add_argument("--lanes", type=int, default=16)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--outcome-cache", default=None, metavar="DIR", help="default agents/data/outcomes")
    p.add_argument("--out", default=None)
    p.add_argument(
        "--latched",
        action="store_true",
        help="ablation: stage 2 on the first observation, posted from the start (outcome-table rows); "
        "writes only --out",
    )
    p.add_argument(
        "--check",
        type=int,
        nargs=2,
        default=None,
        metavar=("BASE_SEED", "N"),
        help="no fit: run the fitted rule on the doubtful seeds of training seeds BASE_SEED + i "
        "(i < N; not the fit's) and report what it adds to stage 1 there",
    )
    return p.parse_args(argv)


def check(a: argparse.Namespace, table: Any) -> dict[str, Any]:
    """The fitted rule on the doubtful seeds of another range of training seeds: stage 1 holds
    there (safe, 300 s), so every violation is one the rule adds."""
    from agents.rollouts import LaneRunner, run_rule

    path = Path(a.out) if a.out else tuned_rule_path(a.env, a.level, a.name)
    rule = StagedRule.load(path, a.env, a.level)
    base0, n = a.check
    seeds = [base0 + i for i in range(n)]
    if seeds[-1] >= TRAIN_BASE_SEED * 10:
        raise SystemExit("check seeds must be training seeds (< 100000)")
    fitted = rule.meta.get("train_seeds", [0, -1])
    if fitted[0] <= seeds[-1] and seeds[0] <= fitted[1]:
        raise SystemExit(f"check seeds {seeds[0]}-{seeds[-1]} overlap the fit's {fitted}")
    t0 = time.perf_counter()
    firsts = table.first_obs(seeds)
    doubtful = [s for s, o in firsts.items() if rule.constant_action(o, table.env) is None]
    runner = LaneRunner(table.env_id, table.config, lanes=a.lanes, threads=a.threads)
    verdicts: dict[int, Any] = {}
    out = run_rule(
        rule, runner, doubtful, on_episode=lambda job, r: verdicts.__setitem__(job.seed, r.decision)
    )
    runner.close()
    info = [out[s]["info"] for s in doubtful]
    trips = [float(i["trip_time_s"]) for i in info]
    base_rows = _base_rows(table, rule.base, firsts, doubtful)
    viol = int(sum(bool(i["violated"]) for i in info))
    base_viol = int(sum(r["violation"] for r in base_rows))
    res = {
        "check_seeds": [seeds[0], seeds[-1]],
        "doubtful": len(doubtful),
        "doubt_kmh": rule.doubt_kmh,
        "released": int(sum(verdicts[s]["verdict_kmh"] is not None for s in doubtful)),
        "violations_on_doubtful": viol,
        "base_violations_on_doubtful": base_viol,
        "added_violations": viol - base_viol,
        "added_violation_rate_of_all": float((viol - base_viol) / n),
        "base_doubtful_trip_time_s": float(np.nanmean([float(r["trip_time_s"]) for r in base_rows])),
        "doubtful_trip_time_s": float(np.mean(trips)),
        "doubtful_mean_speed_kmh": float(np.mean([3.6 * runner.route_length_m / t for t in trips])),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
    print(json.dumps(res, indent=1))
    return res


def _base_rows(table: Any, base: Any, firsts: dict[int, np.ndarray], seeds: list[int]) -> list[dict]:
    """Stage 1's own episodes (outcome-table rows: a latched rule) on ``seeds``."""
    from agents.common import speed_action

    acts = {}
    for s in seeds:
        v = base.decide_kmh(first_observation(firsts[s], table.env))
        acts[s] = speed_action(table.env, None if v is None else v / 3.6)
    table.ensure((s, acts[s]) for s in seeds)
    return [table.row(s, acts[s]) for s in seeds]


def fit_window(a: argparse.Namespace, fit: Fit, base: Any, x0: np.ndarray, allowed: int) -> dict[str, Any]:
    """CMA-ES on one window: the best feasible candidate seen (x0 scored exactly)."""

    def score(xs: list[np.ndarray]) -> list[tuple[float, int, float, float]]:
        decs = [fit.decisions(x) for x in xs]
        fit.o.ensure([(s, d) for dec in decs for s, d in zip(fit.seeds, dec, strict=True)], base)
        out = []
        for dec in decs:
            viol, speed_sum, released = fit.figures(dec)
            val = -speed_sum if viol <= allowed else 1e6 * (1 + viol - allowed)
            out.append((val, viol, speed_sum / len(fit.seeds), released))
        return out

    def describe(it: int, best: tuple, res: list[tuple]) -> str:
        return (
            f"window {fit.window} iteration {it}: best {best[2]:.2f} km/h on the doubtful seeds, "
            f"{best[1]} violations, {100 * best[3]:.1f} % released; {fit.o.replays} replays"
        )

    best_x, best, es = cma_search(a, x0, 3.0, score, describe, time.perf_counter())
    return {
        "window": fit.window,
        "x": best_x,
        "violations": best[1],
        "doubtful_mean_speed_kmh": best[2],
        "released": best[3],
        "cma_evaluations": int(es.result.evaluations),
        "cma_iterations": int(es.countiter),
    }


def main(argv: list[str] | None = None) -> int:
    from agents import evaluate as ev
    from agents.outcomes import DEFAULT_CACHE_DIR, OutcomeTable

    a = parse_args(argv)
    t0 = time.perf_counter()
    cfg, _ = ev.eval_config(ev.build_parser().parse_args(["--env", a.env, "--level", str(a.level)]))
    cache = a.outcome_cache or DEFAULT_CACHE_DIR
    table = OutcomeTable(
        a.env, cfg, None if str(cache) == "none" else cache, lanes=a.lanes, threads=a.threads
    )
    if a.check:
        res = check(a, table)
        table.close()
        dest = Path(a.out or tuned_rule_path(a.env, a.level, a.name)).with_suffix(".check.json")
        dest.write_text(json.dumps(res, indent=1) + "\n", "utf-8")
        return 0
    seeds = [a.base_seed + i for i in range(a.seeds)]
    if seeds[-1] >= ev.HELD_OUT_MIN_SEED:
        raise SystemExit(f"training seeds must stay below {ev.HELD_OUT_MIN_SEED}")
    base = build_rule(a.base, env_id=a.env, level=a.level)
    firsts = {s: first_observation(o, table.env) for s, o in table.first_obs(seeds).items()}
    table.save()
    posted = {s: base.decide_kmh(firsts[s]) for s in seeds}
    doubtful = [s for s in seeds if posted[s] is None or posted[s] <= a.doubt_kmh]
    n_hold = sum(posted[s] is None for s in doubtful)
    print(
        f"{len(doubtful)} of {len(seeds)} training seeds doubtful (stage 1 holds on {n_hold}, "
        f"posts <= {a.doubt_kmh:g} km/h on {len(doubtful) - n_hold})",
        flush=True,
    )
    raw_firsts = table.first_obs(doubtful)
    base_rows = _base_rows(table, base, raw_firsts, doubtful)
    base_viol = int(sum(r["violation"] for r in base_rows))
    if a.latched:  # the ablation: the same fit, decided and posted at the first observation
        outcomes = LatchedOutcomes(table, doubtful)
        a.windows = [1]
    else:
        outcomes = StagedOutcomes(table, a.approach_kmh, cache=str(cache) != "none", doubt_kmh=a.doubt_kmh)
        outcomes.ensure([(s, HOLD) for s in doubtful], base)  # the readings of the approach
    sources = tuple(a.sources)
    x0 = np.full((len(sources), TunedRule.N_MARGINS), OFF)
    start = StagedRule.load(a.start, a.env, a.level).stage2 if a.start else base
    for j, src in enumerate(sources):  # default: stage 2 = the base's margins (holds where it does)
        if src in getattr(start, "sources", {}):
            x0[j] = start.sources[src]
    # the base's own violations on the doubtful seeds (its low postings can violate) plus the
    # violations the staged rule may add
    allowed = base_viol + int(np.floor(a.extra_violations * len(seeds) + 1e-9))
    results = []
    for w in a.windows:
        fit = Fit(outcomes, doubtful, w, sources)
        results.append(fit_window(a, fit, base, x0.ravel(), allowed))
    best = max(results, key=lambda r: (r["violations"] <= allowed, r["doubtful_mean_speed_kmh"]))
    fit = Fit(outcomes, doubtful, best["window"], sources)
    stage2 = fit.rule(best["x"])
    # the fitted rule's own decisions must be the vectorised ones
    if a.latched and not a.out:
        raise SystemExit("--latched writes the ablation's figures to --out only")
    fitted = StagedRule(base, stage2, a.approach_kmh, doubt_kmh=a.doubt_kmh, window=best["window"])
    for s, avg, d in zip(doubtful, fit.avg, fit.decisions(best["x"]), strict=True):
        v = fitted.stage2.decide_kmh(avg)
        if (HOLD if v is None else f"{v:g}") != d:
            raise RuntimeError(f"seed {s}: StagedRule's stage 2 disagrees with the vectorised fit")
    dec = fit.decisions(best["x"])
    rows = [outcomes.rows[(s, d)] for s, d in zip(doubtful, dec, strict=True)]
    m = fit.margins(best["x"])
    out = {
        "env": a.env,
        "level": a.level,
        "base": a.base,
        "approach_kmh": None if a.latched else a.approach_kmh,
        "latched_ablation": bool(a.latched),
        "doubt_kmh": a.doubt_kmh,
        "start": a.start,
        "window": best["window"],
        "stage2": {
            "source": sources[0],
            "margins": m[sources[0]],
            "extra_sources": {k: v for k, v in m.items() if k != sources[0]},
        },
        "margin_layout": "as tuned_rule: [empty, abs(abs(theta) - 90) < 15 deg; empty, else; loaded, < 15; "
        "loaded, else]; -1: off",
        "objective": "max mean speed on the doubtful training seeds s.t. added violations <= allowed",
        "train_seeds": [seeds[0], seeds[-1]],
        "doubtful_seeds": len(doubtful),
        "allowed_violations": allowed,
        "allowed_added_violations": allowed - base_viol,
        "base_violations_on_doubtful": base_viol,
        "base_doubtful_mean_speed_kmh": float(np.mean([r["mean_speed_kmh"] for r in base_rows])),
        "base_doubtful_trip_time_s": float(np.nanmean([float(r["trip_time_s"]) for r in base_rows])),
        "train_added_violations": int(sum(r["violation"] for r in rows)) - base_viol,
        "train_released": int(sum(d != HOLD for d in dec)),
        "train_doubtful_mean_speed_kmh": float(np.mean([r["mean_speed_kmh"] for r in rows])),
        "train_doubtful_trip_time_s": float(np.nanmean([r["trip_time_s"] for r in rows])),
        "train_doubtful_hold_only_trip_time_s": float(
            np.nanmean([outcomes.rows[(s, HOLD)]["trip_time_s"] for s in doubtful])
        ),
        "per_window": [
            {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()} for r in results
        ],
        "replays": outcomes.replays,
        "replay_env_steps": outcomes.steps,
        "wall_s": round(time.perf_counter() - t0, 1),
        "command": "python agents/tune_staged.py " + " ".join(shlex.quote(x) for x in sys.argv[1:]),
    }
    outcomes.close()
    table.close()
    dest = Path(a.out) if a.out else tuned_rule_path(a.env, a.level, a.name)
    dest.write_text(json.dumps(out, indent=1) + "\n", "utf-8")
    print(json.dumps({k: v for k, v in out.items() if k != "per_window"}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
