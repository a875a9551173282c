"""Figures of the analyzer: the paper's Figures 10-14, characteristic wind curves, risk.

Figures are built with :class:`matplotlib.figure.Figure` (no pyplot, no GUI backend, safe in
worker processes and headless CI) and written as PNG.

The paper's figures (seed paper, "Numerical results"):

* Fig. 10 (a) Q/P, (b) offload vs speed, no irregularities, one line per angle of attack;
* Fig. 11 (a) Q/P, (b) offload vs speed, with irregularities;
* Fig. 12 overturn factor D vs speed, (a) without, (b) with irregularities;
* Fig. 13 Q/P, linear vs nonlinear creep, 30° and 60°, no irregularities;
* Fig. 14 offload, linear vs nonlinear creep, 30° and 60°, no irregularities.

Figures 10-12 use the nonlinear (heuristic) creep model, the paper's main model. With several
seeds, each point is the maximum over the seeds (the conservative reading of a single-sample
figure). Wind angle 0 is the no-wind reference, drawn in every wind-speed set.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from railwind.criteria import LIMIT

ANGLE_COLORS = {0.0: "black", 30.0: "tab:blue", 60.0: "tab:orange", 90.0: "tab:red"}
CREEP_STYLES = {"nonlinear": "-", "linear": "--", "paper": ":"}
INDICES = {
    "max_derailment_quotient": "derailment quotient Q/P",
    "max_offload_factor": "offload factor ΔP/Ps",
    "max_overturn_factor": "overturn factor D",
}
FAILED = ("overturned", "derailed", "diverged")


def _figure(nrows: int, ncols: int, w: float = 5.2, h: float = 3.9):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w * ncols, h * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _color(angle: float, i: int) -> str:
    return ANGLE_COLORS.get(float(angle), f"C{i % 10}")


def _decorate(ax, ylabel: str, ymax: float) -> None:
    ax.axhspan(0.0, LIMIT, color="tab:green", alpha=0.08, lw=0, label=f"safe (< {LIMIT:g})")
    ax.axhline(LIMIT, color="tab:red", ls="-.", lw=1.2, label=f"limit {LIMIT:g}")
    ax.set_xlabel("vehicle speed [km/h]")
    ax.set_ylabel(ylabel)
    ax.set_ylim(0.0, ymax)
    ax.grid(alpha=0.3)


def _ytop(values: list[np.ndarray]) -> float:
    finite = [v[np.isfinite(v)] for v in values if v.size]
    m = max((float(v.max()) for v in finite if v.size), default=1.0)
    # Q/P after an overturn reaches 2-4: show up to 2 and draw clipped points on the edge.
    return min(max(1.2, 1.05 * m), 2.0)


def _curve(sub, index: str):
    """(speed, value, failed outcome, wheel lift) for one curve, max over the other axes."""
    g = sub.groupby("speed_kmh", sort=True)
    v = g[index].max()
    failed = g["outcome"].agg(lambda s: bool(np.isin(s.to_numpy(), FAILED).any()))
    lift = g["outcome"].agg(lambda s: bool((s.to_numpy() == "wheel_lift").any()))
    return v.index.to_numpy(float), v.to_numpy(float), failed.to_numpy(bool), lift.to_numpy(bool)


def _panel(
    ax,
    table,
    index: str,
    *,
    irregular: bool,
    creeps: tuple[str, ...],
    angles: tuple[float, ...] | None,
    title: str,
) -> None:
    irr = table["irregularities"]
    sub = table[(irr != "none") if irregular else (irr == "none")]
    if irregular and len(sub):
        # The paper has one irregularity class; use the mildest present (low before high).
        lvl = "low" if (sub["irregularities"] == "low").any() else sub["irregularities"].iloc[0]
        sub = sub[sub["irregularities"] == lvl]
        title = f"{title} ({lvl})"
    values: list[np.ndarray] = []
    curves: list[tuple[Any, ...]] = []
    all_angles = sorted(sub["wind_angle_deg"].unique()) if len(sub) else []
    for i, angle in enumerate(all_angles):
        if angles is not None and angle not in angles:
            continue
        for creep in creeps:
            c = sub[(sub["wind_angle_deg"] == angle) & (sub["creep"] == creep)]
            if not len(c):
                continue
            x, y, failed, lift = _curve(c, index)
            values.append(y)
            curves.append((angle, creep, x, y, failed, lift, i))
    top = _ytop(values)
    for angle, creep, x, y, failed, lift, i in curves:
        label = ("no wind" if angle == 0 else f"{angle:g}°") + (f", {creep}" if len(creeps) > 1 else "")
        yc = np.minimum(y, top * 0.995)
        ax.plot(
            x,
            yc,
            CREEP_STYLES.get(creep, "-"),
            color=_color(angle, i),
            marker="o",
            ms=3.5,
            lw=1.6,
            label=label,
        )
        if failed.any():
            ax.plot(x[failed], yc[failed], "x", color=_color(angle, i), ms=8, mew=2)
        if lift.any():
            ax.plot(x[lift], yc[lift], "o", mfc="none", color=_color(angle, i), ms=8)
    _decorate(ax, INDICES[index], top)
    ax.set_title(title, fontsize=10)
    if not curves:
        ax.text(0.5, 0.5, "no data in this sweep", transform=ax.transAxes, ha="center")
    else:
        handles, labels = ax.get_legend_handles_labels()
        ax.legend(handles, labels, fontsize=7, loc="upper left", ncol=2)


#: (file stem, panel title, index, irregular, creeps, angles)
PANELS = {
    "fig10a": ("Fig. 10(a) Q/P, no irregularities", "max_derailment_quotient", False, ("nonlinear",), None),
    "fig10b": ("Fig. 10(b) offload, no irregularities", "max_offload_factor", False, ("nonlinear",), None),
    "fig11a": ("Fig. 11(a) Q/P, irregularities", "max_derailment_quotient", True, ("nonlinear",), None),
    "fig11b": ("Fig. 11(b) offload, irregularities", "max_offload_factor", True, ("nonlinear",), None),
    "fig12a": ("Fig. 12(a) D, no irregularities", "max_overturn_factor", False, ("nonlinear",), None),
    "fig12b": ("Fig. 12(b) D, irregularities", "max_overturn_factor", True, ("nonlinear",), None),
    "fig13": (
        "Fig. 13 Q/P, linear vs nonlinear creep",
        "max_derailment_quotient",
        False,
        ("linear", "nonlinear"),
        (30.0, 60.0),
    ),
    "fig14": (
        "Fig. 14 offload, linear vs nonlinear creep",
        "max_offload_factor",
        False,
        ("linear", "nonlinear"),
        (30.0, 60.0),
    ),
}
FIGURES = {
    "fig10": ("fig10a", "fig10b"),
    "fig11": ("fig11a", "fig11b"),
    "fig12": ("fig12a", "fig12b"),
    "fig13": ("fig13",),
    "fig14": ("fig14",),
}


def _paper_panel(ax: Any, sub: Any, key: str) -> None:
    """Draw the paper's panel ``key`` of :data:`PANELS` from the rows ``sub``."""
    title, index, irregular, creeps, angles = PANELS[key]
    creeps = _available_creeps(sub, creeps)
    _panel(ax, sub, index, irregular=irregular, creeps=creeps, angles=angles, title=title)


def _available_creeps(table, wanted: tuple[str, ...]) -> tuple[str, ...]:
    have = set(table["creep"].unique())
    got = tuple(c for c in wanted if c in have)
    if not got and len(wanted) == 1:  # a sweep of one other creep law: plot that one
        got = tuple(sorted(have))[:1]
    return got


def paper_figures(table, out_dir: str | os.PathLike, *, dpi: int = 110) -> list[Path]:
    """Write Figures 10-14 (one PNG each) and all panels side by side (``paper_figures.png``).

    With several mean wind speeds or wind directions in the table, one set is written per
    combination, with a ``_U<speed>_to<dir>`` suffix.

    Returns
    -------
    list of Path
        The PNG files.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    windy = table[table["wind_speed_ms"] > 0]
    calm = table[table["wind_speed_ms"] == 0]
    combos = sorted(
        {(float(u), int(w)) for u, w in zip(windy["wind_speed_ms"], windy["wind_to"], strict=True)}
    )
    if not combos:
        combos = [(math.nan, 1)]
    files: list[Path] = []
    nseeds = table["seed"].nunique()
    for U, wt in combos:
        import pandas as pd

        sub = pd.concat([calm, windy[(windy["wind_speed_ms"] == U) & (windy["wind_to"] == wt)]])
        suffix = "" if len(combos) == 1 else f"_U{U:g}_to{wt:+d}"
        note = (f"U = {U:g} m/s, wind_to = {wt:+d}" if not math.isnan(U) else "no wind") + (
            f", max over {nseeds} seeds" if nseeds > 1 else ""
        )
        for stem, panels in FIGURES.items():
            fig, axes = _figure(1, len(panels))
            for ax, key in zip(axes[0], panels, strict=True):
                _paper_panel(ax, sub, key)
            fig.suptitle(f"railwind sweep: {note}", fontsize=10)
            path = out / f"{stem}{suffix}.png"
            fig.savefig(path, dpi=dpi)
            files.append(path)
        fig, axes = _figure(2, 4, w=4.6, h=3.6)
        for ax, key in zip(axes.ravel(), PANELS, strict=True):
            _paper_panel(ax, sub, key)
        fig.suptitle(
            f"railwind: the paper's Figures 10-14 side by side ({note}; "
            "x = overturned/derailed, o = wheel lift)",
            fontsize=11,
        )
        path = out / f"paper_figures{suffix}.png"
        fig.savefig(path, dpi=dpi)
        files.append(path)
    return files


def cwc_figure(curves, path: str | os.PathLike, *, title: str, dpi: int = 110) -> Path:
    """Characteristic wind curves: critical mean wind speed vs vehicle speed, one per angle.

    ``curves`` is the summary of :func:`railwind.analysis.run_cwc` (the worse direction, solid)
    with the per-direction rows (thin dashed/dotted) when present.
    """
    fig, axes = _figure(1, 1, w=7.0, h=4.8)
    ax = axes[0, 0]
    for i, (angle, g) in enumerate(curves.summary.groupby("wind_angle_deg", sort=True)):
        col = _color(angle, i + 1)
        g = g.sort_values("speed_kmh")
        ax.plot(
            g["speed_kmh"], g["u_crit_ms"], "-o", color=col, ms=4, lw=2, label=f"{angle:g}° (worse direction)"
        )
        d = curves.by_direction
        for wt, ls in ((1, "--"), (-1, ":")):
            h = d[(d["wind_angle_deg"] == angle) & (d["wind_to"] == wt)]
            if len(h):
                h = h.groupby("speed_kmh", sort=True)["u_crit_ms"].min()
                ax.plot(
                    h.index,
                    h.to_numpy(),
                    ls,
                    color=col,
                    lw=1,
                    alpha=0.8,
                    label=f"{angle:g}°, wind_to {wt:+d}",
                )
    if curves.balance_speed_kmh is not None and math.isfinite(curves.balance_speed_kmh):
        ax.axvline(curves.balance_speed_kmh, color="grey", lw=1, ls="-.")
        ax.annotate(
            "balance speed",
            (curves.balance_speed_kmh, ax.get_ylim()[1]),
            rotation=90,
            va="top",
            ha="right",
            fontsize=8,
            color="grey",
        )
    ax.set_xlabel("vehicle speed [km/h]")
    ax.set_ylabel("critical mean wind speed [m/s]")
    ax.set_title(title, fontsize=10)
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def risk_figure(convergence, path: str | os.PathLike, *, title: str, dpi: int = 110) -> Path:
    """Convergence of the exceedance probabilities: p-hat and the Wilson 95 % band vs N."""
    quantities = list(dict.fromkeys(convergence["quantity"]))
    fig, axes = _figure(1, 1, w=7.0, h=4.8)
    ax = axes[0, 0]
    for i, q in enumerate(quantities):
        g = convergence[convergence["quantity"] == q]
        ax.plot(g["n"], g["p"], color=f"C{i}", lw=1.6, label=q)
        ax.fill_between(g["n"], g["lo"], g["hi"], color=f"C{i}", alpha=0.15, lw=0)
    ax.set_xlabel("number of samples N")
    ax.set_ylabel("exceedance probability (Wilson 95 % band)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
