"""Tables, statistics, the worst case's evidence and the convergence figure of a stress run."""

from __future__ import annotations

import json
import math
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from railwind.analysis.stress.gusts import Gust

__all__ = ["paired_difference", "reproduce_command", "summarize", "write_outputs"]

LIMIT_INDEX = 0.8


def reproduce_command(
    options: Mapping[str, Any], seed: int, gusts: Sequence[Gust], turbulence_index: int = 0
) -> str:
    """The ``railwind simulate`` command of a gusted run (floats written exactly)."""
    args = ["railwind", "simulate"]
    for k, v in sorted(options.items()):
        flag = "--" + k.replace("_", "-")  # railwind.cli_options.flag_name
        if isinstance(v, bool):
            args.append(flag if v else "--no-" + flag[2:])
        elif v is not None:
            args += [flag, repr(v) if isinstance(v, float) else str(v)]
    args += ["--seed", str(seed)]
    for g in gusts:
        args += ["--gust", g.to_spec()]
    if turbulence_index:
        args += ["--turbulence-index", str(turbulence_index)]
    return shlex.join(args)


def paired_difference(a: Sequence[float], b: Sequence[float], confidence: float = 0.95) -> dict[str, Any]:
    """Mean of ``a - b`` over paired seeds, its t interval (scipy.stats.ttest_rel) and the
    Wilcoxon signed-rank p-value."""
    from scipy import stats

    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    out: dict[str, Any] = {"n": int(d.size), "mean": float(d.mean()) if d.size else None}
    if d.size >= 2 and np.ptp(d) > 0:
        ci = stats.ttest_rel(a, b).confidence_interval(confidence)
        out.update(ci_low=float(ci.low), ci_high=float(ci.high), wilcoxon_p=float(stats.wilcoxon(d).pvalue))
    else:
        out.update(ci_low=out["mean"], ci_high=out["mean"], wilcoxon_p=None)
    out["confidence"] = confidence
    return out


def _run_row(task: Mapping[str, Any], rec: Mapping[str, Any], baseline: float) -> dict[str, Any]:
    hist = rec["history"]
    i = int(np.argmax([h["index"] for h in hist]))  # first of equal maxima
    best = hist[i]
    gusts = [Gust(**g) for g in best["gusts"]]
    return {
        "seed": task["seed"],
        "optimizer": task["optimizer"],
        "evaluations": len(hist),
        "baseline_index": baseline,
        "best_index": best["index"],
        "gain": best["index"] - baseline,
        "reached_limit": bool(best["index"] >= LIMIT_INDEX),
        "best_evaluation": i + 1,
        "best_outcome": best["outcome"],
        "turbulence_index": best["turbulence_index"],
        "gusts": ";".join(g.to_spec() for g in gusts),
        **{k: best[k] for k in ("max_derailment_quotient", "max_offload_factor", "max_overturn_factor")},
    }


def summarize(tasks: Sequence[Mapping[str, Any]], records: Mapping[str, Mapping[str, Any]]):
    """(runs, table, summary, worst, histories) from the task records."""
    import pandas as pd

    from railwind.analysis.stress.run import task_key

    recs = [records[task_key(t)] for t in tasks]
    base = {
        t["seed"]: r["result"]["index"] for t, r in zip(tasks, recs, strict=True) if t["kind"] == "baseline"
    }
    rows, histories = [], {}
    for t, r in zip(tasks, recs, strict=True):
        if t["kind"] == "search":
            rows.append(_run_row(t, r, base[t["seed"]]))
            histories[(t["seed"], t["optimizer"])] = r["history"]
    runs = pd.DataFrame(rows)
    opts = list(dict.fromkeys(runs["optimizer"]))
    table = pd.DataFrame({"seed": list(base), "baseline_index": list(base.values())})
    for o in opts:
        sub = runs[runs["optimizer"] == o].set_index("seed")
        table[f"{o}_best_index"] = table["seed"].map(sub["best_index"])
        table[f"{o}_evaluations"] = table["seed"].map(sub["evaluations"])
    summary = _statistics(runs, table, opts)
    summary["options"] = dict(tasks[0]["options"])
    summary["limit_set"] = tasks[0]["limit_set"]
    summary["space"] = next(t["space"] for t in tasks if t["kind"] == "search")
    w = runs.loc[int(np.argmax(runs["best_index"].to_numpy()))]
    gusts = [Gust.from_spec(s) for s in w["gusts"].split(";") if s]
    worst = {
        "seed": int(w["seed"]),
        "optimizer": w["optimizer"],
        "index": float(w["best_index"]),
        "baseline_index": float(w["baseline_index"]),
        "outcome": w["best_outcome"],
        "turbulence_index": int(w["turbulence_index"]),
        "gusts": [g.to_dict() for g in gusts],
        **{
            k: (None if pd.isna(w[k]) else float(w[k]))
            for k in ("max_derailment_quotient", "max_offload_factor", "max_overturn_factor")
        },
        "reproduce": reproduce_command(summary["options"], int(w["seed"]), gusts, int(w["turbulence_index"])),
    }
    return runs, table, summary, worst, histories


def _statistics(runs, table, opts: list[str]) -> dict[str, Any]:
    from scipy import stats

    per: dict[str, Any] = {}
    for o in opts:
        sub = runs[runs["optimizer"] == o]
        k, n = int(sub["reached_limit"].sum()), len(sub)
        ci = stats.binomtest(k, n).proportion_ci(0.95, method="exact")  # Clopper-Pearson
        per[o] = {
            "mean_best_index": float(sub["best_index"].mean()),
            "mean_gain": float(sub["gain"].mean()),
            "reached_limit": k,
            "seeds": n,
            "reached_limit_share": k / n,
            "reached_limit_ci95": [float(ci.low), float(ci.high)],
            "evaluations": int(sub["evaluations"].max()),
        }
    pairs = {
        f"{a}-{b}": paired_difference(table[f"{a}_best_index"], table[f"{b}_best_index"])
        for i, a in enumerate(opts)
        for b in opts[i + 1 :]
    }
    return {
        "seeds": [int(s) for s in table["seed"]],
        "mean_baseline_index": float(table["baseline_index"].mean()),
        "optimizers": per,
        "paired_differences": pairs,
        "best_index": {
            int(s): float(max(table.loc[j, f"{o}_best_index"] for o in opts))
            for j, s in enumerate(table["seed"])
        },
        "baseline_index": {
            int(s): float(b) for s, b in zip(table["seed"], table["baseline_index"], strict=True)
        },
    }


def convergence_figure(histories: Mapping, path: Path, *, baseline: float, title: str) -> Path:
    """Best index found so far against evaluations: mean over seeds and 10-90 % band per optimiser."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    for j, o in enumerate(dict.fromkeys(o for _, o in histories)):
        curves = [
            np.maximum.accumulate([h["index"] for h in hist])
            for (_, oo), hist in histories.items()
            if oo == o
        ]
        n = min(len(c) for c in curves)
        c = np.array([c[:n] for c in curves])
        x = np.arange(1, n + 1)
        ax.plot(x, c.mean(axis=0), color=f"C{j}", label=f"{o} (mean of {len(curves)} seeds)")
        ax.fill_between(
            x, np.quantile(c, 0.1, axis=0), np.quantile(c, 0.9, axis=0), color=f"C{j}", alpha=0.15
        )
    ax.axhline(LIMIT_INDEX, color="k", ls="--", lw=1, label="limit 0.8")
    ax.axhline(baseline, color="0.5", ls=":", lw=1, label=f"no gust (mean {baseline:.3f})")
    ax.set_xlabel("evaluations (simulations)")
    ax.set_ylabel("best worst index so far")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def _worst_evidence(
    out: Path, worst: Mapping[str, Any], options: Mapping[str, Any], record: bool
) -> list[Path]:
    import pandas as pd

    from railwind._io import atomic_write_frame
    from railwind.analysis.stress.gusts import gust_wind_series
    from railwind.analysis.stress.objective import option, run_gusts
    from railwind.simulation import WIND_DT_S, schedule

    gusts = [Gust(**g) for g in worst["gusts"]]
    k = worst["turbulence_index"]
    res = run_gusts(options, worst["seed"], gusts, turbulence_index=k, record_state=record)
    t_ramp, _ = schedule(
        float(option(options, "speed_kmh")), res.params, wind_ramp_s=float(option(options, "wind_ramp_s"))
    )
    t_win = float(res.summary["window_s"][0])
    tw = np.arange(int(math.ceil(res.config["duration_s"] / WIND_DT_S)) + 2) * WIND_DT_S
    kw = dict(
        wind_speed_ms=option(options, "wind_speed_ms"),
        wind_angle_deg=option(options, "wind_angle_deg"),
        speed_kmh=option(options, "speed_kmh"),
        seed=worst["seed"],
        turbulence=bool(option(options, "turbulence")),
        turbulence_index=k,
    )
    total = gust_wind_series(gusts, **kw)(tw, t_ramp, t_win)
    calm = gust_wind_series((), **kw)(tw, t_ramp, t_win)
    frame = pd.DataFrame({"t_s": tw, "wind_ms": total, "no_gust_wind_ms": calm, "gust_ms": total - calm})
    files = [out / "worst_wind.csv"]
    atomic_write_frame(frame, files[0])
    if record:
        try:
            from railwind.telemetry import record_result
        except ImportError as exc:  # the viz extra is optional
            print(f"note: no recording of the worst case ({exc}); pip install 'railwind[viz]'")
        else:
            files.append(record_result(res, out / "worst.rrd"))
    return files


def write_outputs(
    out: Path, tasks, runs, table, summary, worst, histories, *, plots: bool, record: bool
) -> list[Path]:
    """Write the tables, the summary, the worst case's evidence and the figure."""
    from railwind._io import atomic_write_frame, atomic_write_json

    files = [
        out / "stress_runs.csv",
        out / "stress_table.csv",
        out / "stress_summary.json",
        out / "worst_gust.json",
        out / "stress_history.json",
    ]
    atomic_write_frame(runs, files[0])
    atomic_write_frame(table, files[1])
    atomic_write_json(files[2], json.loads(json.dumps(summary)))
    atomic_write_json(files[3], worst)
    atomic_write_json(
        files[4],
        [
            {"seed": s, "optimizer": o, "index": [h["index"] for h in hist]}
            for (s, o), hist in histories.items()
        ],
    )
    files += _worst_evidence(out, worst, summary["options"], record)
    if plots:
        o = summary["options"]
        title = (
            f"worst gust search: {o.get('speed_kmh')} km/h, U = {o.get('wind_speed_ms')} m/s at "
            f"{o.get('wind_angle_deg')} deg, budget {summary['space']['budget']['peak_ms']:g} m/s / "
            f"{summary['space']['budget']['integral_m']:g} m, {len(summary['seeds'])} seeds"
        )
        files.append(
            convergence_figure(
                histories,
                out / "figures" / "stress_convergence.png",
                baseline=summary["mean_baseline_index"],
                title=title,
            )
        )
    return files
