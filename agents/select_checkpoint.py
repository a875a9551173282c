"""Model selection on training seeds (issue 13, levels 0 and 2): pick one checkpoint of a run by
a rule fixed before any held-out seed is looked at.

    # the deterministic policy of each candidate (train.py --checkpoint-every) and the run's
    # residual rule (the zero action: a = 0 is the rule) on the validation seeds 99000 + i
    python agents/select_checkpoint.py validate RUN/checkpoints/0184320 RUN --episodes 500
    python agents/select_checkpoint.py rule RUN --episodes 500 --out rule_val.json
    # the choice
    python agents/select_checkpoint.py select RUN/checkpoints/0184320 RUN --rule rule_val.json \\
        --margin-points 0.2 --out selection.json

The rule (:func:`select`): a candidate is *eligible* if its violations on the validation seeds
are at most the reference rule's on the same seeds plus ``margin_points`` percentage points of
the episodes; the choice is the fastest eligible candidate (ties: the later checkpoint); if none
is eligible, the one with the fewest violations (ties: the faster). The reference is the run's
residual rule (``wrapper_kwargs.residual_rule``, the level's ``tuned_rule``), run as the zero
action through the same advisor, so the two are paired seed by seed.

Seeds: ``99000 + i`` (``validate.py``), below the held-out range (>= 100000), which no step of
this module reads.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `agents` importable from the repo root
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from agents.evaluate import HELD_OUT_MIN_SEED  # noqa: E402
from agents.validate import VALIDATION_BASE_SEED, run_batched, summarize, validate_run  # noqa: E402


def _seeds(episodes: int, base_seed: int) -> list[int]:
    if not (0 < episodes and 0 <= base_seed and base_seed + episodes <= HELD_OUT_MIN_SEED):
        raise ValueError(
            f"episodes={episodes!r} from {base_seed} must stay below the held-out {HELD_OUT_MIN_SEED}"
        )
    return list(range(base_seed, base_seed + episodes))


def validate_rule(run_dir: str | Path, episodes: int, base_seed: int = VALIDATION_BASE_SEED) -> dict:
    """The run's residual rule (the zero action through the run's advisor) on the validation
    seeds: the reference :func:`select` compares the checkpoints with."""
    cfg = yaml.safe_load((Path(run_dir) / "config.yml").read_text("utf-8"))
    wk = dict(cfg["hyperparams"].get("wrapper_kwargs") or {})
    if wk.get("mode", "absolute") == "absolute":
        raise ValueError(f"{run_dir}: an absolute advisor has no rule to compare with")
    n_act = 2 if wk["mode"] in ("residual_hold", "residual_staged") else 1

    def act(obs: np.ndarray) -> np.ndarray:
        return np.zeros((obs.shape[0], n_act), dtype=np.float32)

    seeds = _seeds(episodes, base_seed)
    rows = run_batched(act, cfg, seeds)
    return {
        "rule": wk["residual_rule"],
        "of_run": str(run_dir),
        "seeds": [seeds[0], seeds[-1]],
        "summary": summarize(rows),
        "rows": rows,
    }


def select(
    candidates: list[dict[str, Any]], reference: dict[str, Any], margin_points: float
) -> dict[str, Any]:
    """The choice among ``candidates`` (each: ``name``, ``steps``, ``violations``, ``episodes``,
    ``mean_speed_kmh``, on the same seeds as ``reference``: ``violations``, ``episodes``,
    ``mean_speed_kmh``). See the module doc for the rule."""
    if not candidates:
        raise ValueError("no candidates")
    n = int(reference["episodes"])
    if any(int(c["episodes"]) != n for c in candidates):
        raise ValueError("candidates and reference must share the validation seeds (episode counts differ)")
    if margin_points < 0:
        raise ValueError(f"margin_points={margin_points!r} must be >= 0")
    allowance = int(reference["violations"]) + math.floor(margin_points / 100.0 * n + 1e-9)
    table = []
    for c in candidates:
        table.append({**c, "eligible": bool(int(c["violations"]) <= allowance)})
    eligible = [c for c in table if c["eligible"]]
    if eligible:
        best = max(eligible, key=lambda c: (c["mean_speed_kmh"], c["steps"]))
        why = "fastest eligible"
    else:
        best = min(table, key=lambda c: (c["violations"], -c["mean_speed_kmh"]))
        why = "none eligible: fewest violations"
    return {
        "chosen": best["name"],
        "chosen_steps": best["steps"],
        "why": why,
        "allowance_violations": allowance,
        "margin_points": margin_points,
        "reference": {k: reference[k] for k in ("violations", "episodes", "mean_speed_kmh")},
        "candidates": table,
    }


def _steps_of(path: Path) -> int:
    ck = path / "checkpoint.json"
    if ck.is_file():
        return int(json.loads(ck.read_text("utf-8"))["steps"])
    return int(json.loads((path / "train_summary.json").read_text("utf-8"))["n_timesteps"])


def _candidate(path: Path) -> dict[str, Any]:
    val = json.loads((path / "validation.json").read_text("utf-8"))
    s = val["summary"]
    return {
        "name": str(path),
        "steps": _steps_of(path),
        "seeds": val["seeds"],
        "violations": int(s["violations"]),
        "episodes": int(s["episodes"]),
        "violation_rate": s["violation_rate"],
        "mean_speed_kmh": s["mean_speed_kmh"],
        "hold_rate": s["hold_rate"],
    }


def selection_table(selections: list[dict[str, Any]]) -> str:
    """One row per candidate of each selection: steps, validation violations and speed, the
    reference's, eligibility, and which was chosen."""
    head = (
        "| run | candidate (steps) | validation violations | rate | mean speed [km/h] "
        "| rule: violations, speed | allowance | eligible | chosen |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|---|"]
    for sel in selections:
        ref = sel["reference"]
        for c in sel["candidates"]:
            p = Path(c["name"])
            run = p.parent.parent.name if p.parent.name == "checkpoints" else p.name
            n, v = c["episodes"], c["violations"]
            cells = [
                run,
                f"{c['steps']:,}",
                f"{v} / {n}",
                f"{100 * v / n:.2f} %",
                f"{c['mean_speed_kmh']:.2f}",
                f"{ref['violations']}, {ref['mean_speed_kmh']:.2f}",
                str(sel["allowance_violations"]),
                "yes" if c["eligible"] else "no",
                "**chosen**" if c["name"] == sel["chosen"] else "",
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _copy_run(src: Path, dst: Path) -> None:
    import shutil

    dst.mkdir(parents=True, exist_ok=True)
    for f in ("model.zip", "vecnormalize.pkl", "config.yml", "args.yml", "validation.json"):
        if (src / f).is_file():
            shutil.copy(src / f, dst / f)
    (dst / "selected_from.txt").write_text(f"{src}\n", "utf-8")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Model selection on training seeds (module doc).")
    sub = p.add_subparsers(dest="cmd", required=True)
    v = sub.add_parser("validate", help="validation.json in each candidate folder")
    v.add_argument("runs", nargs="+")
    r = sub.add_parser("rule", help="the run's residual rule on the validation seeds")
    r.add_argument("run")
    r.add_argument("--out", required=True)
    for q in (v, r):
        q.add_argument("--episodes", type=int, default=500)
        q.add_argument("--base-seed", type=int, default=VALIDATION_BASE_SEED)
    s = sub.add_parser("select", help="apply the rule to validated candidates")
    s.add_argument("runs", nargs="+")
    s.add_argument("--rule", required=True, help="the json written by `rule`")
    s.add_argument("--margin-points", type=float, default=0.2)
    s.add_argument("--out", required=True)
    s.add_argument(
        "--copy-to",
        default=None,
        help="copy the chosen folder's model files here (its name is evaluate.py's policy label)",
    )
    t = sub.add_parser("table", help="a markdown table of selection files")
    t.add_argument("selections", nargs="+")
    a = p.parse_args(argv)
    if a.cmd == "table":
        print(selection_table([json.loads(Path(x).read_text("utf-8")) for x in a.selections]))
        return 0
    import torch

    torch.set_num_threads(1)
    if a.cmd == "validate":
        for run in a.runs:
            t0, c0 = time.perf_counter(), time.process_time()
            val = validate_run(run, a.episodes, a.base_seed)
            val["wall_s"], val["cpu_s"] = (
                round(time.perf_counter() - t0, 1),
                round(time.process_time() - c0, 1),
            )
            (Path(run) / "validation.json").write_text(json.dumps(val, indent=1) + "\n", "utf-8")
            print(json.dumps({"run": run, **val["summary"], "wall_s": val["wall_s"], "cpu_s": val["cpu_s"]}))
    elif a.cmd == "rule":
        t0, c0 = time.perf_counter(), time.process_time()
        val = validate_rule(a.run, a.episodes, a.base_seed)
        val["wall_s"], val["cpu_s"] = round(time.perf_counter() - t0, 1), round(time.process_time() - c0, 1)
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(val, indent=1) + "\n", "utf-8")
        print(
            json.dumps(
                {"rule": val["rule"], **val["summary"], "wall_s": val["wall_s"], "cpu_s": val["cpu_s"]}
            )
        )
    else:
        ref = json.loads(Path(a.rule).read_text("utf-8"))
        cands = [_candidate(Path(x)) for x in a.runs]
        if any(c["seeds"] != ref["seeds"] for c in cands):
            raise SystemExit("candidates and the rule were validated on different seeds")
        out = select(cands, {**ref["summary"], "rule": ref["rule"]}, a.margin_points)
        out["rule"] = ref["rule"]
        out["seeds"] = ref["seeds"]
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(out, indent=1) + "\n", "utf-8")
        if a.copy_to:
            _copy_run(Path(out["chosen"]), Path(a.copy_to))
        print(json.dumps({k: out[k] for k in ("chosen", "chosen_steps", "why", "allowance_violations")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
