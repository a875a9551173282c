"""Differential stress: the gust that breaks run A but not run B (same seed, same gust).

A and B are two sets of run options of :func:`railwind.simulate` that differ in the vehicle
(``preset="appendix2"`` against ``"loaded"``) or the speed; the rails and turbulence are
those of the seed for both. The objective is

    m(gust) = min(I_A - 0.8, 0.8 - I_B),

positive exactly when the gust takes A to its limit (I_A >= 0.8) and leaves B below it
(I_B < 0.8), and the optimiser (:func:`railwind.analysis.stress.maximize`) maximises it. Each
evaluation costs two simulations.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from railwind.analysis.stress.gusts import Gust, GustSpace
from railwind.analysis.stress.objective import evaluate_gusts, option, resolve_options, run_gusts
from railwind.analysis.stress.report import LIMIT_INDEX, reproduce_command
from railwind.analysis.stress.search import maximize

__all__ = ["DifferentialResult", "run_differential"]


@dataclass
class DifferentialResult:
    """The best gust found for "breaks A, not B".

    Attributes
    ----------
    found : bool
        A gust within the budget with I_A >= 0.8 > I_B was found.
    gusts : tuple of Gust
    index_a, index_b : float
        Worst indices of A and B under the gusts.
    baseline_a, baseline_b : float
        Their no-gust indices on the seed.
    history : list of dict
        Every evaluation (x, gusts, index_a, index_b, margin).
    commands : dict
        ``railwind simulate`` commands of A and B with the gusts.
    """

    found: bool
    gusts: tuple[Gust, ...]
    index_a: float
    index_b: float
    baseline_a: float
    baseline_b: float
    history: list
    commands: dict
    wall_s: float
    files: list[Path] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "found": self.found,
            "gusts": [g.to_dict() for g in self.gusts],
            "index_a": self.index_a,
            "index_b": self.index_b,
            "baseline_a": self.baseline_a,
            "baseline_b": self.baseline_b,
            "evaluations": len(self.history),
            "commands": self.commands,
            "wall_s": self.wall_s,
        }


def run_differential(
    options_a: Mapping[str, Any],
    options_b: Mapping[str, Any],
    *,
    seed: int = 0,
    optimizer: str = "cma",
    evaluations: int = 64,
    space: GustSpace | None = None,
    limit_set: str = "paper",
    out: str | Path | None = None,
    record: bool = True,
) -> DifferentialResult:
    """Search the gust that breaks A but not B (module docstring).

    Parameters
    ----------
    options_a, options_b : mapping
        Run options of :func:`railwind.simulate` on top of the default stress scenario.
    seed : int
        Seed of rails and turbulence, shared by A and B.
    optimizer, evaluations, space, limit_set
        As in :func:`railwind.analysis.stress.run_stress` (each evaluation runs A and B).
    out : path, optional
        Writes ``differential.json`` and, with ``record``, ``a.rrd`` and ``b.rrd`` of the gust.

    Returns
    -------
    DifferentialResult
    """
    t0 = time.perf_counter()
    oa, ob = resolve_options(options_a), resolve_options(options_b)
    space = GustSpace() if space is None else space
    va, vb = (float(option(o, "speed_kmh")) / 3.6 for o in (oa, ob))
    base_a = evaluate_gusts(oa, seed, (), limit_set=limit_set)["index"]
    base_b = evaluate_gusts(ob, seed, (), limit_set=limit_set)["index"]
    hist: list[dict[str, Any]] = []

    def f(x):
        # positions are in metres of track: both runs meet the same gust field at their speeds
        gusts, k = space.decode(x, min(va, vb))
        ia = evaluate_gusts(oa, seed, gusts, turbulence_index=k, limit_set=limit_set)["index"]
        ib = evaluate_gusts(ob, seed, gusts, turbulence_index=k, limit_set=limit_set)["index"]
        m = min(ia - LIMIT_INDEX, LIMIT_INDEX - ib)
        hist.append(
            {
                "x": [float(a) for a in x],
                "gusts": [g.to_dict() for g in gusts],
                "turbulence_index": k,
                "index_a": ia,
                "index_b": ib,
                "margin": m,
            }
        )
        return m

    maximize(
        f,
        space.dim,
        optimizer,
        evaluations,
        seed,
        default=space.default_point(),
        position_axes=[5 * i for i in range(space.n_gusts)],
    )
    best = max(hist, key=lambda h: h["margin"])
    gusts = tuple(Gust(**g) for g in best["gusts"])
    k = best["turbulence_index"]
    cmds = {"a": reproduce_command(oa, seed, gusts, k), "b": reproduce_command(ob, seed, gusts, k)}
    res = DifferentialResult(
        found=best["margin"] > 0,
        gusts=gusts,
        index_a=best["index_a"],
        index_b=best["index_b"],
        baseline_a=base_a,
        baseline_b=base_b,
        history=hist,
        commands=cmds,
        wall_s=time.perf_counter() - t0,
    )
    if out is not None:
        res.files = _write(Path(out), res, oa, ob, seed, k, record)
    return res


def _write(out: Path, res: DifferentialResult, oa, ob, seed: int, k: int, record: bool) -> list[Path]:
    from railwind._io import atomic_write_json

    files = [out / "differential.json"]
    atomic_write_json(
        files[0],
        json.loads(
            json.dumps(
                {**res.to_dict(), "options_a": oa, "options_b": ob, "seed": seed, "history": res.history}
            )
        ),
    )
    if record:
        from railwind.telemetry import record_result

        for name, o in (("a", oa), ("b", ob)):
            r = run_gusts(o, seed, res.gusts, turbulence_index=k, record_state=True)
            files.append(record_result(r, out / f"{name}.rrd"))
    return files
