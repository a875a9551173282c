"""Plots of single runs (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from railwind import criteria
from railwind.physics import dofs

#: The headline indices: summary key, axis label, what the envelope runs over.
PANELS = (
    ("derailment_quotient", "derailment quotient Q/P\n(0.05 s mean) [-]", "wheels"),
    ("offload_factor", "offload factor ΔP/Ps [-]", "wheels"),
    ("overturn_factor", "overturn factor |D| [-]", "wheelsets"),
)


def index_series(result) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
    """Per-wheel time histories of the three headline indices as the summary evaluates them:
    Q/P as its trailing 0.05 s mean, offload per wheel, |D| per wheelset."""
    t = result.t_s
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    qp = criteria.derailment_quotient_moving_average(result.derailment_quotient(), dt)
    return {
        "derailment_quotient": (qp, dofs.WHEEL_NAMES),
        "offload_factor": (result.offload_factor(), dofs.WHEEL_NAMES),
        "overturn_factor": (np.abs(result.overturn_factor("wheelset")), dofs.WHEELSETS),
    }


def envelope(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(max over columns, index of the column holding it) per sample; NaN columns are skipped
    and a sample with no finite value is NaN (index -1)."""
    finite = np.isfinite(y)
    filled = np.where(finite, y, -np.inf)
    idx = np.argmax(filled, axis=1)
    env = filled[np.arange(y.shape[0]), idx]
    none = ~finite.any(axis=1)
    return np.where(none, np.nan, env), np.where(none, -1, idx)


def plot_indices(result, path: str | Path, *, per_wheel: bool = False) -> Path:
    """PNG of Q/P, offload factor and overturn factor over time, and the wind.

    Each index is drawn as its envelope over the wheels (wheelsets for D), with the worst wheel
    and its maximum named, the limit, the statistics window shaded, the settled value over the
    end of the window and the time of the outcome (overturning, derailment) marked. The axes
    show 0 to just above the limit, so the approach to it is visible; a peak above the scale is
    named in its panel.

    Parameters
    ----------
    result : railwind.simulation.SimulationResult
        The run.
    path : path
        Where to write the PNG.
    per_wheel : bool
        Also draw every wheel's own line (thin) behind the envelope.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = result.summary
    fig, axes = plt.subplots(
        4, 1, figsize=(10, 9.5), sharex=True, gridspec_kw={"height_ratios": [1, 1, 1, 0.6]}
    )
    series = index_series(result)
    for ax, (name, label, over) in zip(axes, PANELS, strict=False):
        y, names = series[name]
        _index_panel(ax, result.t_s, y, names, s, name, over, per_wheel)
        ax.set_ylabel(label)
    _wind_panel(axes[3], result)
    for ax in axes:
        _mark_window_and_outcome(ax, s)
    handles, labels = axes[1].get_legend_handles_labels()
    fig.suptitle(_title(result), fontsize=9.5, y=0.995)
    fig.legend(
        handles,
        labels,
        loc="upper center",
        ncol=min(len(labels), 6),
        fontsize=8,
        bbox_to_anchor=(0.5, 0.962),
        frameon=False,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.935))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _index_panel(
    ax: Any,
    t: np.ndarray,
    y: np.ndarray,
    names: tuple[str, ...],
    s: dict,
    name: str,
    over: str,
    per_wheel: bool,
) -> None:
    limit = float(s.get("limit") or criteria.LIMIT)
    if per_wheel:
        for k, wheel in enumerate(names):
            ax.plot(t, y[:, k], lw=0.5, alpha=0.5, label=wheel)
    env, _ = envelope(y)
    ax.plot(
        t,
        env,
        color="k",
        lw=0.8,
        label=f"max over {over}" if name == "offload_factor" or over == "wheelsets" else "max over wheels",
    )
    ax.axhline(limit, color="tab:red", ls="--", lw=1.4, label=f"limit {limit:g}")
    # 0 to just above 1 (offload and D cannot exceed 1): the approach to the limit stays visible
    top = max(1.1, 1.375 * limit)
    lines = []
    peak, wheel, when = s.get(f"max_{name}"), s.get(f"max_{name}_wheel"), s.get(f"max_{name}_time_s")
    if peak is not None and when is not None:
        ax.plot(
            [when],
            [min(peak, 0.98 * top)],
            marker="v" if peak > top else "o",
            ls="none",
            color="tab:red",
            ms=7,
            mec="w",
            zorder=5,
            label="maximum",
        )
        lines.append(
            f"max {peak:.2f}: {wheel} at {when:.2f} s" + (" (above the scale)" if peak > top else "")
        )
    settled, window = s.get(f"settled_{name}"), s.get("settle_window_s")
    if settled is not None and window:
        ax.hlines(settled, *window, color="tab:blue", lw=2.5, zorder=4, label="settled value")
        lines.append(
            f"settled {settled:.2f}: {s.get(f'settled_{name}_wheel')} "
            f"(mean over {window[0]:.1f}-{window[1]:.1f} s)"
        )
    if lines:
        ax.text(
            0.01,
            0.96,
            "\n".join(lines),
            transform=ax.transAxes,
            va="top",
            fontsize=8.5,
            bbox={"boxstyle": "round", "fc": "w", "ec": "0.7", "alpha": 0.9},
            zorder=6,
        )
    # per-wheel lines show the loaded wheels too (negative offload), down to -1 at most
    bottom = max(-1.0, float(np.nanmin(y))) if per_wheel and np.isfinite(y).any() else 0.0
    ax.set_ylim(min(bottom, 0.0), top)
    ax.grid(alpha=0.3)


def _wind_panel(ax: Any, result) -> None:
    ax.plot(result.t_s, result.aero[:, 3], color="tab:blue", lw=0.8)
    ax.set_ylabel("wind U+u [m/s]")
    ax.set_xlabel("time t [s]")
    ax.grid(alpha=0.3)


def _mark_window_and_outcome(ax: Any, s: dict) -> None:
    ax.axvspan(s["window_s"][0], s["window_s"][1], color="0.93", zorder=-1)
    when = s.get("outcome_time_s")
    if when is not None and s.get("outcome") not in ("completed", "wheel_lift"):
        ax.axvline(when, color="tab:purple", lw=1.6, label=f"{s['outcome']} at {when:.2f} s")
    lift = s.get("first_wheel_lift_s")
    if lift is not None:
        ax.axvline(lift, color="tab:purple", lw=0.9, ls=":", label=f"first wheel lift {lift:.2f} s")


def _title(result) -> str:
    c, s = result.config, result.summary
    return (
        f"{c['speed_kmh']:.0f} km/h, R = {c['radius_m']:g} m, wind {c['wind_speed_ms']:g} m/s at "
        f"{c['wind_angle_deg']:g}°{' turbulent' if c.get('turbulence') else ''}, irregularities "
        f"{c['irregularities']}, creep {c['creep']}: outcome {s['outcome']}, safe {s['safe']}\n"
        f"grey: statistics window {s['window_s'][0]:.2f}-{s['window_s'][1]:.2f} s; black: the worst "
        "wheel at each instant"
    )
