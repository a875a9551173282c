"""Fit ``tuned_rule``: the CWC rule on a level's information, margins per source, band and load.

    python agents/tune_rule.py --env railwind/SpeedAdvisory-v1 --level 1 --seeds 1000

The rule (:class:`agents.baselines.TunedRule`) posts one restriction per passage, decided from
the first observation (a grid speed or the hold): the highest grid speed whose U_crit stands
``max over sources s of (1 + m_s) U_s``, with a margin per source, direction band and load.
The sources are what the learner observes at the level (:data:`SOURCES_BY_LEVEL`): the
anemometer's mean and gust and, at level 1, the forecast's peak cross-wind.

Its outcome on a seed is the outcome of that constant action, so every candidate is a lookup
in the outcome table of :mod:`agents.outcomes` on the TRAINING seeds (``reset(seed=10000 +
i)``, disjoint from the held-out seeds >= 100000 of ``evaluate.py``), in the evaluation's env
config (its Weibull climate). The pairs a generation of candidates asks for and the table lacks
are replayed in one batch (cached on disk, so a later fit reuses them).

**Objective.** Maximise the mean speed (``evaluate.py``'s: route length / trip time per episode,
a hold's trip time with its delay; so a hold counts as a slow passage) subject to a violation
rate <= ``--limit`` on the training seeds (default 0.007: below the 1 % of the issue, so the
rule keeps it out of sample). Every feasible candidate ranks above every infeasible one; the
infeasible rank by their violation rate. CMA-ES (``cma``) starts from the fastest plain CWC
margin that meets the limit on the same seeds (``cwc_m<m>``: the mean source with four equal
margins, the others off), and that start is scored exactly, so the fit is at least as good as
every ``cwc_m<m>`` of the scan on the training seeds.

Writes ``agents/data/tuned_rule_<env>_level<L>.json`` (the margins, the training figures, the
plain-CWC scan, the command and the wall time), which ``evaluate.py`` loads as ``tuned_rule``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from agents.baselines import TunedRule, first_observation, tuned_rule_path  # noqa: E402

TRAIN_BASE_SEED = 10_000  # training seeds of the rule; evaluation seeds start at 100000
#: The information each level's learner observes (the default observation blocks).
SOURCES_BY_LEVEL = {0: ("mean",), 1: ("mean", "gust", "forecast"), 2: ("mean", "gust")}
OFF = -1.0  # a margin of -1: (1 + m) U = 0, the source never binds
LAYOUT = "[empty, abs(abs(theta) - 90) < 15 deg; empty, else; loaded, < 15; loaded, else]; -1: off"
OBJECTIVE = "max mean speed (route length / trip time, a hold with its delay) s.t. violations <= limit"
#: The plain CWC margins scanned for the start: around the 55-65 % that met 1 % on 500 and 200
#: held-out seeds before (docs/v1-study, docs/agents.md); each margin costs replays on the windy seeds.
CWC_SCAN = (0.5, 0.55, 0.6, 0.65, 0.7, 0.8, 0.9, 1.0)
CWC_SCAN_MORE = ((1.1, 1.2, 1.35, 1.5), (1.75, 2.0, 2.5, 3.0))
#: Level 0's steady wind needs little margin (the curve is found on the level-0 env itself; the
#: anemometer noise is 0.5 m/s), so its scan starts at the plain rule; then on as above.
CWC_SCAN_BY_LEVEL = {0: (0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5)}


class MarginGrid:
    """The CWC rule's decisions on a list of observations, vectorised: per observation the U of
    each source, the margin slot and U_crit at each grid speed; the same arithmetic as
    :meth:`TunedRule.need_ms` (``(1 + m) * max(U, 0)``, then the maximum), so the same bits.
    The tuned rule's fit runs it on first observations, the staged rule's on averaged readings."""

    def __init__(self, observations: list[dict[str, Any]], sources: tuple[str, ...]) -> None:
        from railwind.envs.rules import CWCRule

        self.sources = tuple(sources)
        rule = CWCRule(None, margin=0.0)
        self.u = np.array(
            [[max(TunedRule.source_wind_ms(f, s), 0.0) for s in self.sources] for f in observations]
        )
        self.slot = np.array([TunedRule.slot(f) for f in observations])
        self.u_crit = np.stack([rule.u_crit_at(f["direction_deg"], f["load"]) for f in observations])
        self.speeds = rule.speeds

    def margins(self, x: np.ndarray) -> dict[str, list[float]]:
        x = np.asarray(x, dtype=float).reshape(len(self.sources), TunedRule.N_MARGINS)
        return {s: [float(v) for v in row] for s, row in zip(self.sources, x, strict=True)}

    def choice(self, x: np.ndarray) -> np.ndarray:
        """Per observation the index of the posted grid speed (len(speeds): hold)."""
        m = np.asarray(x, dtype=float).reshape(len(self.sources), TunedRule.N_MARGINS)
        need = np.zeros(len(self.slot))
        for j in range(len(self.sources)):
            need = np.maximum(need, (1.0 + m[j, self.slot]) * self.u[:, j])
        ok = self.u_crit >= need[:, None]
        last = ok.shape[1] - 1 - np.argmax(ok[:, ::-1], axis=1)
        return np.where(ok.any(axis=1), last, len(self.speeds))


class Candidates(MarginGrid):
    """The tuned rule's decisions on the training seeds (:class:`MarginGrid` on their first
    observations) and their outcome-table rows."""

    def __init__(self, table: Any, seeds: list[int], sources: tuple[str, ...]) -> None:
        from agents.common import speed_action
        from railwind.envs.speed_advisory_v1 import HOLD_ACTION

        self.table, self.seeds = table, list(seeds)
        env = table.env
        super().__init__([first_observation(o, env) for o in table.first_obs(self.seeds).values()], sources)
        self.actions = [speed_action(env, float(v) / 3.6) for v in self.speeds]
        self.actions.append(np.array([HOLD_ACTION], dtype=np.float32))  # index len(speeds): hold

    def pairs(self, choices: np.ndarray) -> list[tuple[int, np.ndarray]]:
        return [(s, self.actions[c]) for s, c in zip(self.seeds, choices, strict=True)]

    def figures(self, choices: np.ndarray) -> tuple[float, float, float]:
        """(violation rate, mean speed [km/h], mean trip time [s]) of per-seed choices."""
        rows = [self.table.row(s, a) for s, a in self.pairs(choices)]
        viol = float(np.mean([r["violation"] for r in rows]))
        speed = float(np.mean([r["mean_speed_kmh"] for r in rows]))
        return viol, speed, float(np.nanmean([r["trip_time_s"] for r in rows]))


def score(cands: Candidates, xs: list[np.ndarray], limit: float) -> list[tuple[float, float, float, float]]:
    """(CMA-ES value, violation rate, speed, trip time) of each candidate; the table's missing
    pairs of the whole generation are replayed in one batch first."""
    choices = [cands.choice(x) for x in xs]
    cands.table.ensure(p for c in choices for p in cands.pairs(c))
    out = []
    for c in choices:
        viol, speed, trip = cands.figures(c)
        out.append((-speed if viol <= limit else 1000.0 * (1.0 + viol - limit), viol, speed, trip))
    return out


def cwc_scan(
    cands: Candidates, limit: float, first: tuple[float, ...] = CWC_SCAN
) -> tuple[list[dict[str, float]], float]:
    """The plain CWC rule (mean wind, one margin) over ``first`` on the training seeds (and on
    up by :data:`CWC_SCAN` and :data:`CWC_SCAN_MORE` while no margin meets ``limit``), and the
    fastest margin that meets ``limit``."""
    n = len(cands.sources)
    scan: list[dict[str, float]] = []
    more = tuple(m for m in CWC_SCAN if m > max(first))
    for margins in (first, *((more,) if more else ()), *CWC_SCAN_MORE):
        xs = []
        for m in margins:
            x = np.full((n, TunedRule.N_MARGINS), OFF)
            x[cands.sources.index("mean")] = m
            xs.append(x.ravel())
        res = score(cands, xs, limit)
        scan += [
            {"margin": m, "violation_rate": v, "mean_speed_kmh": sp, "trip_time_s": tr}
            for m, (_, v, sp, tr) in zip(margins, res, strict=True)
        ]
        feasible = [r for r in scan if r["violation_rate"] <= limit]
        if feasible:
            return scan, max(feasible, key=lambda r: r["mean_speed_kmh"])["margin"]
        print(f"plain CWC: no margin up to {margins[-1]} meets {limit:.3%}; scanning on", flush=True)
    raise SystemExit(f"no CWC margin up to {CWC_SCAN_MORE[-1][-1]} meets the limit {limit}")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="railwind/SpeedAdvisory-v1")
    p.add_argument("--level", type=int, default=1)
    p.add_argument("--seeds", type=int, default=1000, help=f"training seeds {TRAIN_BASE_SEED} + i")
    p.add_argument("--base-seed", type=int, default=TRAIN_BASE_SEED)
    p.add_argument("--sources", nargs="+", default=None, choices=("mean", "gust", "forecast"))
    p.add_argument("--limit", type=float, default=0.007, help="violation rate allowed on the training seeds")
    p.add_argument("--sigma0", type=float, default=0.15)
    p.add_argument("--popsize", type=int, default=12)
    p.add_argument("--maxiter", type=int, default=40)
    p.add_argument("--seed", type=int, default=1, help="CMA-ES seed")
    p.add_argument("--max-seconds", type=float, default=None, help="stop after the generation past this")
    p.add_argument("--lanes", type=int, default=16)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--outcome-cache", default=None, metavar="DIR", help="default agents/data/outcomes")
    p.add_argument("--out", default=None)
    return p.parse_args(argv)


def cma_search(
    a: argparse.Namespace,
    x0: np.ndarray,
    upper: float,
    score: Callable[[list], list[tuple]],
    describe: Callable[[int, tuple, list[tuple]], str],
    t0: float,
) -> tuple[np.ndarray, tuple, Any]:
    """CMA-ES (``a.sigma0``, ``a.popsize``, ``a.maxiter``, ``a.seed``, ``a.max_seconds``) from
    ``x0`` within [OFF, ``upper``]: the best point seen (x0 included, scored exactly) by the first
    element of its ``score`` tuple (lower is better), its tuple and the strategy; ``describe``
    prints a line per generation."""
    import cma

    best_x, best = np.asarray(x0, dtype=float), score([x0])[0]
    es = cma.CMAEvolutionStrategy(
        list(x0),
        a.sigma0,
        {"bounds": [OFF, upper], "popsize": a.popsize, "maxiter": a.maxiter, "seed": a.seed, "verbose": -9},
    )
    while not es.stop() and (a.max_seconds is None or time.perf_counter() - t0 < a.max_seconds):
        xs = es.ask()
        res = score(xs)
        es.tell(xs, [r[0] for r in res])
        for x, r in zip(xs, res, strict=True):
            if r[0] < best[0]:
                best_x, best = np.asarray(x, dtype=float), r
        print(f"{describe(es.countiter, best, res)}, {time.perf_counter() - t0:.0f} s", flush=True)
    return best_x, best, es


def fit(a: argparse.Namespace, cands: Candidates, x0: np.ndarray, t0: float) -> tuple[np.ndarray, Any, int]:
    """CMA-ES from ``x0``; the best feasible point seen (x0 included, scored exactly)."""

    def describe(it: int, best: tuple, res: list[tuple]) -> str:
        return (
            f"iteration {it}: best {best[2]:.2f} km/h at {100 * best[1]:.2f} % "
            f"(generation {min(r[0] for r in res):.2f}), {cands.table.replays} replays"
        )

    best_x, _, es = cma_search(a, x0, 2.0, lambda xs: score(cands, xs, a.limit), describe, t0)
    return best_x, es, int(es.countiter)


def main(argv: list[str] | None = None) -> int:
    from agents import evaluate as ev
    from agents.outcomes import DEFAULT_CACHE_DIR, OutcomeTable

    a = parse_args(argv)
    sources = tuple(a.sources or SOURCES_BY_LEVEL[a.level])
    if "mean" not in sources:
        raise SystemExit("--sources must include mean (the fit starts from the plain CWC rule)")
    cfg, _ = ev.eval_config(ev.build_parser().parse_args(["--env", a.env, "--level", str(a.level)]))
    cache = a.outcome_cache or DEFAULT_CACHE_DIR
    table = OutcomeTable(
        a.env, cfg, None if str(cache) == "none" else cache, lanes=a.lanes, threads=a.threads
    )
    seeds = [a.base_seed + i for i in range(a.seeds)]
    if seeds[-1] >= ev.HELD_OUT_MIN_SEED:
        raise SystemExit(f"training seeds must stay below {ev.HELD_OUT_MIN_SEED}")
    t0 = time.perf_counter()
    cands = Candidates(table, seeds, sources)
    scan, m_best = cwc_scan(cands, a.limit, CWC_SCAN_BY_LEVEL.get(a.level, CWC_SCAN))
    print(f"plain CWC: fastest margin within {a.limit:.3%}: {m_best}", flush=True)
    x0 = np.full((len(sources), TunedRule.N_MARGINS), OFF)
    x0[sources.index("mean")] = m_best
    best_x, es, iters = fit(a, cands, x0.ravel(), t0)
    margins = cands.margins(best_x)
    rule = TunedRule(margins["mean"], "mean", extra={k: v for k, v in margins.items() if k != "mean"})
    posted = [rule.decide_kmh(first_observation(o, table.env)) for o in table.first_obs(seeds).values()]
    check = np.array(
        [cands.speeds.size if v is None else int(np.flatnonzero(cands.speeds == v)[0]) for v in posted]
    )
    if not np.array_equal(check, cands.choice(best_x)):
        raise RuntimeError("TunedRule.decide_kmh disagrees with the vectorised fit")
    viol, speed, trip = cands.figures(check)
    out = {
        "env": a.env,
        "level": a.level,
        "source": "mean",
        "margins": margins["mean"],
        "extra_sources": {k: v for k, v in margins.items() if k != "mean"},
        "margin_layout": LAYOUT,
        "objective": OBJECTIVE,
        "limit": a.limit,
        "climate": cfg.get("wind_climate", "weibull"),
        "train_seeds": [seeds[0], seeds[-1]],
        "train_violation_rate": viol,
        "train_mean_speed_kmh": speed,
        "train_trip_time_s": trip,
        "train_hold_rate": float(np.mean(check == cands.speeds.size)),
        "start_cwc_margin": m_best,
        "cwc_scan": scan,
        "cma_evaluations": int(es.result.evaluations),
        "cma_iterations": iters,
        "replays": table.replays,
        "wall_s": round(time.perf_counter() - t0, 1),
        "command": "python agents/tune_rule.py " + " ".join(shlex.quote(x) for x in sys.argv[1:]),
    }
    table.close()
    dest = Path(a.out) if a.out else tuned_rule_path(a.env, a.level)
    dest.write_text(json.dumps(out, indent=1) + "\n", "utf-8")
    print(json.dumps({k: v for k, v in out.items() if k != "cwc_scan"}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
