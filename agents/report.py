"""Summaries, paired statistics, tables and figures of an evaluation (``evaluate.py``).

Input is the per-episode frame of ``evaluate.py`` (one row per policy and seed); every policy
of a frame met the same seeds, so the comparisons are paired by seed.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from agents.stats import across_seeds, clopper_pearson, mcnemar_paired, paired_bootstrap

VIOLATION_LIMIT = 0.8  # episodes with any index >= this count as violations (the paper's limit)
WIND_BINS_MS = (0.0, 4.0, 8.0, 10.0, 12.0, 14.0, math.inf)
RULE_PREFIXES = (
    "line_speed",
    "fixed",
    "cwc",
    "tuned_rule",
    "staged_rule",
    "latched_two_stage",
    "hold_always",
    "oracle",
)


def policy_label(spec: str) -> str:
    p = Path(spec)
    return p.name if (p.is_dir() or "/" in spec) else spec


def group_of(label: str) -> str:
    """``ppo_lag_2`` -> ``ppo_lag``; rules (``fixed_60``, ``cwc_m0.3``) are their own group."""
    if label.startswith(RULE_PREFIXES):
        return label
    return re.sub(r"_\d+$", "", label)


def _finite_mean(x) -> float:
    a = np.asarray(x, dtype=float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else math.nan


def policy_results(frame) -> list[dict[str, Any]]:
    """One dict per policy label: the JSON object of ``--json`` plus a few more figures."""
    out = []
    for label, d in frame.groupby("policy", sort=False):
        n, k = len(d), int(d["violation"].astype(bool).sum())
        lo, hi = clopper_pearson(k, n)
        out.append(
            {
                "policy": label,
                "episodes": n,
                "violation_rate": k / n,
                "violation_ci95": [lo, hi],
                "mean_speed_kmh": float(d["mean_speed_kmh"].mean()),
                "trip_time_s": _finite_mean(d["trip_time_s"]),
                "hold_rate": float(d["held"].astype(bool).mean()) if "held" in d else 0.0,
                "violations": k,
                "finished_fraction": float(d["trip_time_s"].notna().mean()),
                "mean_speed_std_kmh": float(d["mean_speed_kmh"].std(ddof=0)),
                "episode_cost": float(d["episode_cost"].mean()),
                "worst_index_max": float(d["worst_index"].max()),
            }
        )
    return out


def group_results(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per group of training seeds (>= 2 runs): mean and t-interval across seeds."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in results:
        groups.setdefault(group_of(r["policy"]), []).append(r)
    out = []
    for g, rs in groups.items():
        if len(rs) < 2:
            continue
        row: dict[str, Any] = {"group": g, "runs": [r["policy"] for r in rs]}
        for key in ("violation_rate", "mean_speed_kmh", "trip_time_s", "hold_rate"):
            row[key] = across_seeds([r[key] for r in rs])
        row["worst_run_violation_ci95_high"] = max(r["violation_ci95"][1] for r in rs)
        row["worst_run_violation_rate"] = max(r["violation_rate"] for r in rs)
        out.append(row)
    return out


def paired_results(frame, reference: str) -> list[dict[str, Any]]:
    """Each policy against ``reference`` on the shared seeds: McNemar and bootstrap CIs."""
    ref = frame[frame["policy"] == reference].set_index("seed")
    out = []
    for label, d in frame.groupby("policy", sort=False):
        if label == reference:
            continue
        d = d.set_index("seed")
        seeds = d.index.intersection(ref.index)
        if len(seeds) == 0:
            continue
        a, b = d.loc[seeds], ref.loc[seeds]
        out.append(
            {
                "policy": label,
                "reference": reference,
                "episodes": len(seeds),
                "mcnemar": mcnemar_paired(a["violation"].to_numpy(bool), b["violation"].to_numpy(bool)),
                "speed_diff_kmh": paired_bootstrap(
                    a["mean_speed_kmh"].to_numpy(), b["mean_speed_kmh"].to_numpy()
                ),
                "trip_time_diff_s": paired_bootstrap(
                    a["trip_time_s"].to_numpy(), b["trip_time_s"].to_numpy()
                ),
            }
        )
    return out


def by_wind(frame):
    """Violation rate, mean speed and trip time per policy and mean-wind bin."""
    import pandas as pd

    if "held" not in frame:  # evaluations from before holds existed (v0)
        frame = frame.assign(held=False)
    bins = pd.cut(frame["wind_mean_ms"], WIND_BINS_MS, right=False)
    g = frame.assign(wind_bin=bins.astype(str)).groupby(["policy", "wind_bin"], sort=False, observed=True)
    return g.agg(
        episodes=("seed", "size"),
        violation_rate=("violation", "mean"),
        mean_speed_kmh=("mean_speed_kmh", "mean"),
        trip_time_s=("trip_time_s", "mean"),
        hold_rate=("held", "mean"),
    ).reset_index()


def default_reference(labels: list[str]) -> str:
    if "tuned_rule" in labels:
        return "tuned_rule"
    rules = [lb for lb in labels if lb.startswith(RULE_PREFIXES)]
    return rules[0] if rules else labels[0]


def markdown(results, groups, paired) -> str:
    lines = [
        "| policy | episodes | violations | violation rate [95 % CI] | mean speed [km/h] | "
        "trip time [s] | hold rate |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lo, hi = r["violation_ci95"]
        lines.append(
            f"| {r['policy']} | {r['episodes']} | {r['violations']} | {100 * r['violation_rate']:.2f} % "
            f"[{100 * lo:.2f}, {100 * hi:.2f}] | {r['mean_speed_kmh']:.1f} | {r['trip_time_s']:.1f} | "
            f"{100 * r['hold_rate']:.1f} % |"
        )
    if groups:
        lines += [
            "",
            "| group (training seeds) | runs | violation rate, mean [95 % t-CI] | mean speed "
            "[km/h] | worst run's CP upper bound |",
            "|---|---|---|---|---|",
        ]
        for g in groups:
            v, s = g["violation_rate"], g["mean_speed_kmh"]
            lines.append(
                f"| {g['group']} | {len(g['runs'])} | {100 * v['mean']:.2f} % [{100 * v['ci_low']:.2f}, "
                f"{100 * v['ci_high']:.2f}] | {s['mean']:.1f} [{s['ci_low']:.1f}, {s['ci_high']:.1f}] | "
                f"{100 * g['worst_run_violation_ci95_high']:.2f} % |"
            )
    if paired:
        lines += [
            "",
            f"| policy - {paired[0]['reference']} | McNemar (a only / ref only) | p two-sided | "
            "p (policy less safe) | speed diff [km/h], 95 % CI | trip time diff [s], 95 % CI |",
            "|---|---|---|---|---|---|",
        ]
        for p in paired:
            m, sp, tt = p["mcnemar"], p["speed_diff_kmh"], p["trip_time_diff_s"]
            lines.append(
                f"| {p['policy']} | {m['a_only']} / {m['b_only']} | {m['p_two_sided']:.3g} | "
                f"{m['p_a_worse']:.3g} | {sp['mean_diff']:+.2f} [{sp['ci_low']:+.2f}, "
                f"{sp['ci_high']:+.2f}] | {tt['mean_diff']:+.2f} [{tt['ci_low']:+.2f}, "
                f"{tt['ci_high']:+.2f}] |"
            )
    return "\n".join(lines) + "\n"


def pareto_plot(results: list[dict[str, Any]], path: Path, title: str = "") -> Path:
    """Violation rate (Clopper-Pearson bars) against mean speed, one point per policy; the
    CWC margin family joined by a line, the non-dominated policies ringed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    cwc = sorted((r for r in results if r["policy"].startswith("cwc")), key=lambda r: r["mean_speed_kmh"])
    if len(cwc) > 1:
        ax.plot(
            [r["mean_speed_kmh"] for r in cwc],
            [100 * r["violation_rate"] for r in cwc],
            "-",
            color="0.6",
            lw=1,
            zorder=1,
            label="CWC, margins",
        )
    for r in results:
        lo, hi = r["violation_ci95"]
        v = 100 * r["violation_rate"]
        learned = not r["policy"].startswith(RULE_PREFIXES)
        ax.errorbar(
            r["mean_speed_kmh"],
            v,
            yerr=[[v - 100 * lo], [100 * hi - v]],
            fmt="s" if learned else "o",
            ms=6 if learned else 4,
            capsize=2,
            zorder=3,
        )
        ax.annotate(
            r["policy"], (r["mean_speed_kmh"], v), fontsize=7, xytext=(3, 3), textcoords="offset points"
        )
    for r in results:
        dominated = any(
            o["mean_speed_kmh"] > r["mean_speed_kmh"] and o["violation_rate"] <= r["violation_rate"]
            for o in results
            if o is not r
        )
        if not dominated:
            ax.scatter(
                r["mean_speed_kmh"],
                100 * r["violation_rate"],
                s=120,
                facecolors="none",
                edgecolors="k",
                zorder=4,
            )
    ax.axhline(1.0, color="tab:red", lw=0.8, ls="--", label="1 % limit")
    ax.set_xlabel("mean speed [km/h]")
    ax.set_ylabel("violation rate [%] (episodes with an index >= 0.8), 95 % CP")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


#: Left out of a zoomed Pareto plot: at 25 % and 14 km/h, line_speed and hold_always (and the
#: widest CWC margins) squeeze the policies between 80 and 101 km/h into a corner.
ZOOM_LEFT_OUT = ("line_speed", "hold_always", "cwc_m0.8", "cwc_m1")


def pareto_zoom(
    episodes_csv: Path | list[Path], path: Path, title: str, left_out: tuple[str, ...] = ZOOM_LEFT_OUT
) -> Path:
    """:func:`pareto_plot` of an evaluation's ``episodes.csv`` (or of several on the same seeds,
    concatenated: the inputs of a merge) without the policies ``left_out``."""
    import pandas as pd

    files = episodes_csv if isinstance(episodes_csv, list) else [episodes_csv]
    frame = pd.concat([pd.read_csv(f) for f in files], ignore_index=True)
    frame = frame[~frame["policy"].isin(list(left_out))]
    return pareto_plot(policy_results(frame), path, title)


def training_curves(runs: list[Path], path: Path) -> Path:
    """Rolling mean (40 episodes) of the training episodes' cost and length, and lambda."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    for run in runs:
        ep = pd.read_csv(run / "episodes.csv")
        axes[0].plot(ep["timesteps"], ep["episode_cost"].rolling(40, min_periods=1).mean(), label=run.name)
        axes[1].plot(ep["timesteps"], ep["length"].rolling(40, min_periods=1).mean(), label=run.name)
        lag = run / "lagrange.csv"
        if lag.is_file() and lag.stat().st_size > 0:
            lg = pd.read_csv(lag)
            axes[2].plot(lg["timesteps"], lg["lambda"], label=run.name)
    axes[0].set_ylabel("episode cost (40-episode mean)")
    axes[1].set_ylabel("episode length [control steps]")
    axes[2].set_ylabel("Lagrange multiplier λ")
    for ax in axes:
        ax.set_xlabel("training steps")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def adversary_markdown(frame) -> str:
    head = (
        "| policy | episodes | worst index, mean +- std | worst index found | violation rate |\n"
        "|---|---|---|---|---|\n"
    )
    lines = [
        f"| {p} | {len(d)} | {d['worst_index'].mean():.3f} +- {d['worst_index'].std(ddof=0):.3f} | "
        f"{d['worst_index'].max():.3f} | {d['violation'].mean():.3f} |"
        for p, d in frame.groupby("policy", sort=False)
    ]
    return head + "\n".join(lines) + "\n"


def json_safe(x: Any) -> Any:
    """NaN and infinities -> None (JSON has no NaN), recursively."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if isinstance(x, np.generic):
        return json_safe(x.item())
    return x


def write_report(frame, out: Path, args: argparse.Namespace, argv: list[str] | None, wall: float) -> int:
    """Write every file of an evaluation to ``out``, print the table (and the JSON list last)."""
    out.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out / "episodes.csv", index=False)
    cmd = "python agents/evaluate.py " + " ".join(argv if argv is not None else sys.argv[1:])
    if "SpeedAdvisory" not in args.env:
        table = adversary_markdown(frame)
        (out / "summary.md").write_text(f"<!-- {cmd} -->\n" + table, "utf-8")
        print(table)
        print(f"{len(frame)} episodes in {wall:.0f} s -> {out}")
        return 0
    import pandas as pd

    results = policy_results(frame)
    labels = [r["policy"] for r in results]
    reference = args.reference or default_reference(labels)
    if reference not in labels:
        raise SystemExit(f"--reference {reference!r} was not evaluated; policies: {', '.join(labels)}")
    groups = group_results(results)
    paired = paired_results(frame, reference)
    pd.DataFrame(
        [
            {**r, "violation_ci95_low": r["violation_ci95"][0], "violation_ci95_high": r["violation_ci95"][1]}
            for r in results
        ]
    ).drop(columns="violation_ci95").to_csv(out / "summary.csv", index=False)
    by_wind(frame).to_csv(out / "by_wind.csv", index=False)
    stats = {
        "command": cmd,
        "env": args.env,
        "level": args.level,
        "wall_s": round(wall, 1),
        "seeds": [int(frame["seed"].min()), int(frame["seed"].max())],
        "policies": results,
        "groups": groups,
        "paired": paired,
    }
    (out / "stats.json").write_text(json.dumps(json_safe(stats), indent=1) + "\n", "utf-8")
    table = markdown(results, groups, paired)
    (out / "summary.md").write_text(f"<!-- {cmd} -->\n" + table, "utf-8")
    if not args.no_plots:
        title = (
            f"{args.env}"
            + ("" if args.level is None else f", level {args.level}")
            + f", {len(frame) // len(labels)} episodes"
        )
        pareto_plot(results, out / "figures" / "pareto.png", title)
        if getattr(args, "curves", None):
            training_curves([Path(c) for c in args.curves], out / "figures" / "training.png")
    print(table)
    print(f"{len(frame)} episodes in {wall:.0f} s -> {out}", file=sys.stderr if args.json else sys.stdout)
    if args.json:
        keys = (
            "policy",
            "episodes",
            "violation_rate",
            "violation_ci95",
            "mean_speed_kmh",
            "trip_time_s",
            "hold_rate",
        )
        print(json.dumps(json_safe([{k: r[k] for k in keys} for r in results])))
    return 0
