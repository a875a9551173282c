"""The rule a railway uses today on ``railwind/SpeedAdvisory-v1``: a characteristic-wind-curve
(CWC) speed restriction with a wind margin, and the curve it reads.

**The curve** (:func:`v1_cwc_table`) is U_crit(V, theta, load): the steady mean wind at which a
constant advised speed V first takes any index (Q/P, dP/P_s, D) to the cost limit (0.8)
anywhere on the v1 route, for the wind direction theta (the direction the wind blows to,
relative to the route's initial heading: the track turns under it through the curves) and the
wagon's load. It is found on the level-0 env itself (steady wind, the route, the wagon and the
criterion of the task), by bisection on the verdict of whole episodes, like
:func:`railwind.analysis.run_cwc` does on one curve of fixed radius and cant (which cannot
follow a route whose curvature, cant and relative wind angle change along it).

**The rule** (:class:`CWCRule`): when the train approaches the home signal, the wind-warning
system posts the highest speed V of the 10 km/h grid with U_crit(V, theta) >= (1 + margin) U,
U the anemometer's mean wind and theta its direction (between two of the table's directions the
lower of their two curves); if no grid speed qualifies, the train is held. The posted
restriction stands for the whole passage (a speed restriction is not changed under a running
train), so the rule is a constant action: :class:`CWCRulePolicy` latches it at
the first observation of an episode. Both the study (``benchmarks/v1_task_study.py``) and the
agents (``agents/``) use these classes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from railwind.errors import ParameterError

__all__ = ["CWCRule", "CWCRulePolicy", "v1_cwc_table", "u_crit_bisection", "DEFAULT_CWC_TABLE"]

#: The committed curve of the default v1 task (``python benchmarks/v1_task_study.py cwc``).
DEFAULT_CWC_TABLE = Path(__file__).resolve().parents[1] / "data" / "cwc_speed_advisory_v1.csv"
WIND_SCALE_MS = 30.0  # [m/s] the env's observation scale of wind speeds


def u_crit_bisection(
    env: Any,
    speed_kmh: float,
    direction_deg: float,
    load: str,
    *,
    seed: int = 0,
    u_max_ms: float = 25.0,
    tol_ms: float = 0.25,
) -> tuple[float, str, int]:
    """U_crit [m/s] of one (speed, direction, load) on a level-0 env, its status and the number
    of episodes run.

    The verdict of an episode is ``info["violated"]`` (any index at the cost limit). Status
    ``"bisected"`` (U_crit is the midpoint of the last bracket, narrower than ``tol_ms``),
    ``"safe_at_u_max"`` (U_crit >= ``u_max_ms``, reported as ``u_max_ms``) or
    ``"unsafe_without_wind"`` (U_crit = 0).
    """
    from railwind.envs.oracle import rollout_constant  # noqa: F401  (same episode definition)

    u = env.unwrapped
    action = u.action_for_speed(speed_kmh)
    runs = 0

    def unsafe(wind: float) -> bool:
        nonlocal runs
        runs += 1
        env.reset(
            seed=seed, options={"wind_speed_ms": wind, "wind_direction_deg": direction_deg, "load": load}
        )
        while True:
            _, _, terminated, truncated, info = env.step(action)
            if info["violated"]:
                return True
            if terminated or truncated:
                return info["outcome"] not in ("arrived", "held")

    if not unsafe(u_max_ms):
        return u_max_ms, "safe_at_u_max", runs
    if unsafe(0.0):
        return 0.0, "unsafe_without_wind", runs
    lo, hi = 0.0, u_max_ms
    while hi - lo > tol_ms:
        mid = 0.5 * (lo + hi)
        if unsafe(mid):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi), "bisected", runs


def v1_cwc_table(
    speeds_kmh: Sequence[float] | None = None,
    directions_deg: Sequence[float] = (-120.0, -90.0, -60.0, 60.0, 90.0, 120.0),
    loads: Sequence[str] = ("empty", "loaded"),
    *,
    seed: int = 0,
    u_max_ms: float = 25.0,
    tol_ms: float = 0.25,
    **make_kwargs: Any,
):
    """The characteristic wind curve of the v1 task on its level-0 env (see the module doc).

    Returns a DataFrame with columns ``load``, ``direction_deg``, ``speed_kmh``, ``u_crit_ms``,
    ``status``, ``episodes``. ``terminate_on_violation`` is set, so an unsafe episode stops at
    its first exceedance.
    """
    import gymnasium as gym
    import pandas as pd

    import railwind.envs  # noqa: F401

    env = gym.make(
        "railwind/SpeedAdvisory-v1",
        **{"level": 0, "terminate_on_violation": True, "anemometer_noise_ms": 0.0, **make_kwargs},
    )
    speeds = list(env.unwrapped.speed_grid_kmh) if speeds_kmh is None else list(speeds_kmh)
    rows = []
    for load in loads:
        for d in directions_deg:
            for v in speeds:
                uc, status, n = u_crit_bisection(env, v, d, load, seed=seed, u_max_ms=u_max_ms, tol_ms=tol_ms)
                rows.append(
                    {
                        "load": load,
                        "direction_deg": float(d),
                        "speed_kmh": float(v),
                        "u_crit_ms": uc,
                        "status": status,
                        "episodes": n,
                    }
                )
    env.close()
    return pd.DataFrame(rows)


class CWCRule:
    """The CWC speed restriction with a wind margin (module doc).

    Parameters
    ----------
    table : path or DataFrame, optional
        A :func:`v1_cwc_table` result (CSV or frame); default :data:`DEFAULT_CWC_TABLE`.
    margin : float
        Wind margin m >= 0: a speed qualifies if U_crit >= (1 + m) U.
    interpolation : {"envelope", "linear"}
        How U_crit is read between the table's wind directions (:meth:`u_crit_at`). The
        envelope is the conservative reading: on level 0, 500 episodes, the linear one let one
        episode through at 0.83 (the curve falls steeply between -60 and -90 deg).
    """

    def __init__(self, table: Any = None, margin: float = 0.1, interpolation: str = "envelope") -> None:
        import pandas as pd

        from railwind.errors import check_choice

        check_choice("interpolation", interpolation, ("envelope", "linear"))
        self.interpolation = interpolation

        if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 0.0):
            raise ParameterError(f"margin={margin!r} must be a finite number >= 0")
        df = (
            pd.read_csv(DEFAULT_CWC_TABLE if table is None else table)
            if not isinstance(table, pd.DataFrame)
            else table
        )
        self.margin = float(margin)
        self.speeds = np.array(sorted(df["speed_kmh"].unique()), dtype=float)
        self.directions = np.array(sorted(df["direction_deg"].unique()), dtype=float)
        self.u_crit: dict[str, np.ndarray] = {}
        for load, part in df.groupby("load"):
            grid = part.pivot(index="speed_kmh", columns="direction_deg", values="u_crit_ms")
            grid = grid.reindex(index=self.speeds, columns=self.directions)
            if grid.isna().to_numpy().any():
                raise ParameterError(f"the CWC table of load {load!r} is not a full speed x direction grid")
            self.u_crit[str(load)] = grid.to_numpy()

    def u_crit_at(self, direction_deg: float, load: str) -> np.ndarray:
        """U_crit [m/s] at each table speed for a wind blowing to ``direction_deg``: with
        ``interpolation="envelope"`` (default) the lower of the two table directions that bracket
        it on its side, with ``"linear"`` the linear interpolation between them; outside the
        table's directions the nearest one."""
        grid = self.u_crit[load]
        side = self.directions > 0.0 if direction_deg > 0.0 else self.directions < 0.0
        dirs, cols = self.directions[side], grid[:, side]
        if dirs.size == 0:
            raise ParameterError(f"the CWC table has no direction on the side of {direction_deg!r} deg")
        if self.interpolation == "linear":
            return np.array([np.interp(direction_deg, dirs, row) for row in cols])
        j = int(np.searchsorted(dirs, direction_deg))
        lo, hi = max(0, j - 1), min(dirs.size - 1, j)
        if dirs[min(j, dirs.size - 1)] == direction_deg:  # on a table direction
            lo = hi = min(j, dirs.size - 1)
        return np.minimum(cols[:, lo], cols[:, hi])

    def restriction_kmh(self, wind_ms: float, direction_deg: float, load: str) -> float | None:
        """The posted speed [km/h] (a table speed), or None: hold."""
        need = (1.0 + self.margin) * max(wind_ms, 0.0)
        ok = np.flatnonzero(self.u_crit_at(direction_deg, load) >= need)
        return float(self.speeds[ok[-1]]) if ok.size else None


class CWCRulePolicy:
    """:class:`CWCRule` as a policy ``policy(obs, env) -> action`` for the v1 env.

    It reads the anemometer's mean wind and direction and the load from the first observation
    after a reset (call :meth:`reset` with the env's reset, or let it detect ``time_fraction
    == 0``) and keeps the restriction for the episode. The observation must hold the
    ``anemometer`` and ``load`` blocks and ``kinematics`` (all levels do by default).
    """

    def __init__(self, rule: CWCRule) -> None:
        self.rule = rule
        self._action: np.ndarray | None = None
        self.posted_kmh: float | None = None

    def reset(self) -> None:
        self._action = None

    def decide(self, obs: np.ndarray, env: Any) -> np.ndarray:
        u = env.unwrapped
        names = u.observation_names
        wind = float(obs[names.index("wind_mean")]) * WIND_SCALE_MS
        direction = math.degrees(
            math.atan2(float(obs[names.index("wind_dir_sin")]), float(obs[names.index("wind_dir_cos")]))
        )
        load = "loaded" if obs[names.index("loaded")] > 0.5 else "empty"
        self.posted_kmh = self.rule.restriction_kmh(wind, direction, load)
        if self.posted_kmh is None:
            return np.array([-1.0], dtype=np.float32)
        return u.action_for_speed(self.posted_kmh)

    def __call__(self, obs: np.ndarray, env: Any) -> np.ndarray:
        names = env.unwrapped.observation_names
        if self._action is None or float(obs[names.index("time_fraction")]) == 0.0:
            self._action = self.decide(obs, env)
        return self._action
