"""Hindsight oracle of ``railwind/SpeedAdvisory-v1``: the fastest safe constant advice per seed.

For each seed the episode is replayed at every constant advised speed of a grid and with a
hold; the same seed gives the same wind, rails and load in every replay, so the oracle knows
the episode's future exactly. It is the ceiling an agent is judged against (no constant advice
does better in hindsight), and ``feasible`` is the floor: whether some action is safe at all.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from railwind.errors import ParameterError, check_choice

__all__ = ["hindsight_oracle", "rollout_constant", "speed_column", "SEARCH_MODES"]

SEARCH_MODES = ("full", "fastest")


def speed_column(speed_kmh: float) -> str:
    """Column of the worst index at a grid speed: ``worst_<V>`` (V in km/h, ``%g``)."""
    return f"worst_{speed_kmh:g}"


def rollout_constant(env: Any, seed: int, action: np.ndarray) -> dict[str, Any]:
    """One episode of ``env`` from ``reset(seed=seed)`` at a constant action.

    Returns the episode's worst index (the maximum over steps of the three indices), whether it
    reached the cost limit, the trip time [s], the outcome and the number of steps.
    """
    _, info = env.reset(seed=int(seed))
    worst, steps = float(info["worst_index"]), 0
    while True:
        _, _, terminated, truncated, info = env.step(action)
        steps += 1
        worst = max(worst, float(info["worst_index"]))
        if terminated or truncated:
            break
    return {
        "worst": worst,
        "violated": bool(info["violated"]),
        "trip_time_s": float(info["trip_time_s"]),
        "outcome": str(info["outcome"]),
        "steps": steps,
        "load": info["load"],
        "wind_mean_ms": float(info["wind_mean_ms"]),
        "wind_direction_deg": float(info["wind_direction_deg"]),
        "importance_weight": float(info["importance_weight"]),
    }


def _safe(run: dict[str, Any]) -> bool:
    return not run["violated"] and run["outcome"] in ("arrived", "held")


def _oracle_seed(env: Any, seed: int, speeds: Sequence[float], search: str) -> dict[str, Any]:
    """The oracle's row for one seed (see :func:`hindsight_oracle`)."""
    u = env.unwrapped
    row: dict[str, Any] = {"seed": int(seed)}
    best: tuple[str, float, float] | None = None  # (action, speed, trip time)
    meta: dict[str, Any] | None = None
    for v in sorted(speeds, reverse=True):
        col = speed_column(v)
        if search == "fastest" and best is not None:
            row[col] = math.nan
            continue
        run = rollout_constant(u, seed, u.action_for_speed(v))
        meta = meta or run
        row[col] = run["worst"]
        if _safe(run) and (best is None or run["trip_time_s"] < best[2]):
            best = (f"{v:g}", float(v), run["trip_time_s"])
    hold = None
    if search == "full" or best is None:
        hold = rollout_constant(u, seed, np.array([-1.0], dtype=np.float32))
        meta = meta or hold
        row["worst_hold"] = hold["worst"]
        if _safe(hold) and (best is None or hold["trip_time_s"] < best[2]):
            best = ("hold", math.nan, hold["trip_time_s"])
    else:
        row["worst_hold"] = math.nan
    row["feasible"] = best is not None
    row["best_action"] = best[0] if best else "none"
    row["best_speed_kmh"] = best[1] if best else math.nan
    row["best_trip_time_s"] = best[2] if best else math.nan
    for key in ("load", "wind_mean_ms", "wind_direction_deg", "importance_weight"):
        row[key] = meta[key]
    return row


def _worker(args: tuple[str, list[int], list[float], str, dict[str, Any]]) -> list[dict[str, Any]]:
    import gymnasium as gym

    import railwind.envs  # noqa: F401  (registers the ids in a spawned worker)

    env_id, seeds, speeds, search, make_kwargs = args
    env = gym.make(env_id, **make_kwargs)
    try:
        return [_oracle_seed(env, s, speeds, search) for s in seeds]
    finally:
        env.close()


def hindsight_oracle(
    env_id: str,
    seeds: Iterable[int],
    speeds_kmh: Sequence[float] | None = None,
    *,
    search: str = "full",
    n_workers: int = 1,
    **make_kwargs: Any,
):
    """The fastest safe constant action of each seed, in hindsight.

    Parameters
    ----------
    env_id : str
        A ``railwind/SpeedAdvisory-v1`` id (or an alias that fixes the level).
    seeds : iterable of int
        Episodes: ``reset(seed=seed)``.
    speeds_kmh : sequence of float, optional
        Constant advised speeds [km/h]; default every 10 km/h from ``min_speed_kmh`` to the
        route's highest limit (``env.unwrapped.speed_grid_kmh``).
    search : {"full", "fastest"}
        ``"full"`` runs every speed and the hold to the end of the episode. ``"fastest"`` runs
        the speeds from the fastest down and stops at the first safe one (the hold only if none
        is), so the worst index of a speed below the best is NaN; with
        ``terminate_on_violation=True`` in ``make_kwargs`` an unsafe replay also stops at its
        first exceedance (its worst index is then that step's, a lower bound). The best action
        and its trip time are the same in both modes: a faster constant advice never takes
        longer.
    n_workers : int
        Processes (spawned; seeds split into contiguous blocks).
    **make_kwargs
        Passed to ``gymnasium.make`` (``level=...``, ``config=...``).

    Returns
    -------
    pandas.DataFrame
        One row per seed: ``seed``, ``feasible`` (some action stays below the cost limit and
        completes the episode), ``best_action`` (the grid speed as text, ``"hold"`` or
        ``"none"``), ``best_speed_kmh`` (NaN for a hold), ``best_trip_time_s`` (a hold's is its
        stop time plus ``hold_delay_s``), ``worst_<V>`` for each grid speed V and
        ``worst_hold`` (the episode's largest index), and the episode's ``load``,
        ``wind_mean_ms``, ``wind_direction_deg``, ``importance_weight``.
    """
    import gymnasium as gym
    import pandas as pd

    check_choice("search", search, SEARCH_MODES)
    seeds = [int(s) for s in seeds]
    if not isinstance(n_workers, int) or n_workers < 1:
        raise ParameterError(f"n_workers={n_workers!r} must be a positive integer")
    if speeds_kmh is None:
        probe = gym.make(env_id, **make_kwargs)
        speeds = [float(v) for v in probe.unwrapped.speed_grid_kmh]
        probe.close()
    else:
        speeds = [float(v) for v in speeds_kmh]
        if not speeds or any(not math.isfinite(v) or v <= 0.0 for v in speeds):
            raise ParameterError(f"speeds_kmh={speeds_kmh!r} must be positive, finite speeds")
    if n_workers == 1 or len(seeds) < 2:
        rows = _worker((env_id, seeds, speeds, search, make_kwargs))
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        blocks = [list(b) for b in np.array_split(np.array(seeds), n_workers) if len(b)]
        jobs = [(env_id, [int(s) for s in b], speeds, search, make_kwargs) for b in blocks]
        with ProcessPoolExecutor(len(jobs), mp_context=mp.get_context("spawn")) as pool:
            rows = [r for part in pool.map(_worker, jobs) for r in part]
    cols = ["seed", "feasible", "best_action", "best_speed_kmh", "best_trip_time_s"]
    cols += [speed_column(v) for v in speeds] + [
        "worst_hold",
        "load",
        "wind_mean_ms",
        "wind_direction_deg",
        "importance_weight",
    ]
    return pd.DataFrame(rows, columns=cols)
