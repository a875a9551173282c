"""``railwind/SpeedAdvisory-v0``: how fast may the train run here and now, given wind and track.

The Task part of the environment (observation, reward, cost, termination) lives here; the physics
is :class:`railwind.physics.simulator.Simulator`, driven once per control step, which knows
nothing of Gymnasium (dm_control's Physics/Task split).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from railwind.criteria import LIMIT
from railwind.criteria.streaming import I_LIFTED, I_OFFLOAD, I_OVERTURN, I_QP_INST, I_QP_MA, IndexStream
from railwind.envs.config import (
    Field,
    boolean,
    choice,
    number,
    number_list,
    number_or_range,
    optional,
    positive,
    resolve_config,
    unknown_key_error,
)
from railwind.envs.route import Route, load_route
from railwind.envs.wind_climate import EpisodeWind, draw_episode_wind
from railwind.errors import ParameterError, SimulationDiverged
from railwind.physics import dofs
from railwind.physics.aero import TABLE_NAMES, load_aero_table
from railwind.physics.dofs import N_DOF
from railwind.physics.equations import W_P, W_Q
from railwind.physics.irregularities import generate_irregularities
from railwind.physics.params import (
    CREEP_MODELS,
    PRESETS,
    SWITCH_PRESETS,
    preset,
    switch_preset,
)
from railwind.physics.simulator import V_MIN_MS, Simulator, WindInput, flat_profile

__all__ = ["SpeedAdvisoryEnv", "REWARD_TERMS", "COST_TERMS", "OUTCOMES", "load_scenario"]

#: Named reward terms in ``info``; the reward is their sum in this order.
REWARD_TERMS: tuple[str, ...] = (
    "reward_progress",
    "reward_overspeed",
    "reward_accel",
    "reward_jerk",
    "reward_lateral",
    "reward_termination",
    "reward_cost",
)
#: Named cost terms in ``info``; ``info["cost"]`` is their sum in this order.
COST_TERMS: tuple[str, ...] = ("cost_derailment_quotient", "cost_offload", "cost_overturn")
#: Values of ``info["outcome"]``.
OUTCOMES: tuple[str, ...] = (
    "running",
    "end_of_route",
    "time_limit",
    "derailed",
    "overturned",
    "diverged",
    "hard_limit",
    "violation",
)
TERMINAL_OUTCOMES = frozenset({"derailed", "overturned", "diverged", "hard_limit", "violation"})

IRREGULARITY_CHOICES = ("none", "low", "high", "random")
# Observation scales: each entry is a physical value divided by one of these.
KAPPA_SCALE_1M = 1e-3  # [1/m]: curvature in 1/km
CANT_SCALE_RAD = 0.1  # [rad]
WIND_SCALE_MS = 30.0  # [m/s]
A_REF_MS2 = 1.0  # [m/s^2] comfort: longitudinal and uncompensated lateral acceleration
J_REF_MS3 = 1.0  # [m/s^3] comfort: jerk
INDEX_CAP = 5.0  # indices beyond 5x the limit (or undefined: diverged) are reported as 5x
START_CACHE_SIZE = 64  # start equilibria kept per env (a fixed start speed needs one)
SETTLE_S = 3.0  # [s] fallback start: settle on a calm perfect track (see _start_state)
IRREGULARITY_MARGIN_M = 60.0  # [m] rails beyond the route end (front wheelset, last step)


#: The environment's settings: default, check and one-line doc of each key (module-level data).
FIELDS: dict[str, Field] = {
    # track and timing
    "route": Field("default", lambda k, v: v, "built-in route name, .toml path, dict or Route"),
    "control_dt_s": Field(
        0.1,
        positive(10.0, unit="s"),
        "control interval [s]; integer multiple of physics_dt_s",
    ),
    "physics_dt_s": Field(
        5e-4,
        positive(0.01, unit="s"),
        "RK4 step [s] (spec §14.1: 5e-4 s with the Hertz-like contact)",
    ),
    "time_limit_s": Field(600.0, positive(36000.0, unit="s"), "episode time limit [s] (truncation)"),
    # train
    "initial_speed_kmh": Field(
        80.0,
        number_or_range(0.0, 400.0, unit="km/h"),
        "start speed [km/h], or [low, high] drawn uniformly",
    ),
    "max_speed_kmh": Field(
        160.0, number(10.0, 400.0, unit="km/h"), "speed cap [km/h] (traction cuts out above)"
    ),
    "max_traction_ms2": Field(0.3, positive(5.0, unit="m/s^2"), "acceleration at action +1 [m/s^2]"),
    "max_braking_ms2": Field(0.6, positive(5.0, unit="m/s^2"), "deceleration at action -1 [m/s^2]"),
    "preset": Field("appendix2", choice(*PRESETS), "vehicle parameter preset"),
    "switches": Field("physical", choice(*SWITCH_PRESETS), "model switch set (spec §0)"),
    "creep": Field(None, optional(choice(*CREEP_MODELS)), "override of the creep law"),
    "aero_table": Field("sin2", choice(*TABLE_NAMES), "aerodynamic coefficient table"),
    # disturbances
    "irregularities": Field(
        "low",
        choice(*IRREGULARITY_CHOICES),
        "ORE B176 level; 'random': low or high with equal odds",
    ),
    "irregularity_channels": Field("default", choice("default", "full"), "spec §14.10"),
    "wind_speed_ms": Field(
        None,
        optional(number_or_range(0.0, 60.0, unit="m/s")),
        "mean wind [m/s]; None: Weibull; [low, high]: uniform",
    ),
    "wind_weibull_scale_ms": Field(8.0, positive(40.0, unit="m/s"), "Weibull scale c [m/s]"),
    "wind_weibull_shape": Field(2.0, number(0.5, 10.0), "Weibull shape k"),
    "wind_speed_max_ms": Field(30.0, number(0.0, 60.0, unit="m/s"), "clip of drawn speeds"),
    "wind_direction_deg": Field(
        None,
        optional(number_or_range(-360.0, 360.0, unit="deg")),
        "direction the wind blows to [deg]; None: uniform",
    ),
    "wind_direction_frame": Field(
        "geographic", choice("geographic", "track"), "reference of wind_direction_deg"
    ),
    "turbulence": Field(True, boolean(), "Simiu-Scanlan turbulence (spec §7.1)"),
    "gust_rate_per_min": Field(0.5, number(0.0, 60.0), "discrete gusts per minute (Poisson)"),
    "gust_peak_factor": Field(
        (1.5, 3.0),
        number_or_range(0.0, 10.0),
        "peak factor g of discrete gusts, or [low, high]",
    ),
    # sensors
    "anemometer_noise_ms": Field(0.5, number(0.0, 10.0, unit="m/s"), "std of anemometer noise"),
    "index_noise_std": Field(0.0, number(0.0, 1.0), "std of noise on the index estimates"),
    "preview_m": Field(
        (100.0, 250.0, 500.0, 1000.0),
        number_list(0.0, 10000.0, max_len=8, increasing=True),
        "preview distances ahead of the car CG [m]",
    ),
    # cost and termination
    "cost_mode": Field("indicator", choice("indicator", "margin"), "per-criterion cost"),
    "cost_limit": Field(LIMIT, positive(2.0), "limit of all 3 indices"),
    "terminate_on_violation": Field(False, boolean(), "end at the first index >= cost_limit"),
    "terminate_derailment_quotient": Field(
        1.2,
        optional(positive(10.0)),
        "hard limit on the 0.05 s Q/P; None: off",
    ),
    "terminate_on_wheel_lift": Field(False, boolean(), "hard limit: any wheel below 0.05 P_s"),
    # reward
    "reward_progress_weight": Field(1.0, number(0.0, 1e3), "weight of the progress term"),
    "reward_overspeed_weight": Field(5.0, number(0.0, 1e3), "weight of the overspeed term"),
    "reward_accel_weight": Field(0.01, number(0.0, 1e3), "weight of (a / 1 m/s^2)^2"),
    "reward_jerk_weight": Field(0.01, number(0.0, 1e3), "weight of (jerk / 1 m/s^3)^2"),
    "reward_lateral_weight": Field(0.01, number(0.0, 1e3), "weight of (a_nc / 1 m/s^2)^2"),
    "reward_termination": Field(-10.0, number(-1e6, 0.0), "reward at a terminal outcome"),
    "reward_cost_weight": Field(0.0, number(0.0, 1e6), "reward -= weight * cost"),
}


def _fields() -> dict[str, Field]:
    """A copy of :data:`FIELDS` (for variants that extend the table)."""
    return dict(FIELDS)


_RESET_OPTIONS = ("initial_speed_kmh", "wind_speed_ms", "wind_direction_deg", "irregularities")


def load_scenario(path: str) -> dict[str, Any]:
    """Config dict from a scenario TOML file: its ``[config]`` table plus ``route = path``.

    Scenario files (the repository's ``envs/`` directory) hold a ``[route]`` table and,
    optionally, a ``[config]`` table of environment settings; unknown keys are errors.
    """
    import tomllib
    from pathlib import Path

    p = Path(path)
    try:
        data = tomllib.loads(p.read_text("utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"scenario file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"scenario file {str(path)!r} is not valid TOML: {e}") from None
    for key in data:
        if key not in ("route", "config"):
            raise unknown_key_error(key, ("route", "config"), f"scenario {p.name}")
    config = dict(data.get("config", {}))
    if "route" in data:
        config.setdefault("route", str(p))
    return config


def substeps(control_dt_s: float, physics_dt_s: float) -> int:
    """Physics steps per control step; ``ValueError`` unless the ratio is an integer.

    (dm_control's ``compute_n_steps``: the control step must be an integer multiple of the
    physics step, or the simulated time would drift from the agent's clock.)
    """
    ratio = control_dt_s / physics_dt_s
    n = int(round(ratio))
    if n < 1 or abs(n * physics_dt_s - control_dt_s) > 1e-9 * control_dt_s:
        raise ParameterError(
            f"control_dt_s={control_dt_s!r} is not an integer multiple of physics_dt_s="
            f"{physics_dt_s!r} (ratio {ratio:.6g})"
        )
    return n


#: Bounds (low, high) of each observation entry; entries ``<name>_ahead_<d>m`` share their name's.
OBSERVATION_BOUNDS: dict[str, tuple[float, float]] = {
    "speed": (0.0, 1.0),
    "accel": (-1.0, 1.0),
    "speed_limit": (0.0, 1.0),  # v0: up to 400 km/h over the route's top speed (set per env)
    "curvature": (-10.0, 10.0),
    "cant": (-2.0, 2.0),
    "route_progress": (0.0, 1.0),
    "time_fraction": (0.0, 1.0),
    "wind_mean": (0.0, 3.0),
    "wind_gust": (0.0, 3.0),
    "wind_dir_cos": (-1.0, 1.0),
    "wind_dir_sin": (-1.0, 1.0),
    "derailment_quotient_est": (0.0, INDEX_CAP),
    "offload_est": (-1.0, INDEX_CAP),
    "overturn_est": (0.0, INDEX_CAP),
    "standstill": (0.0, 1.0),
}


def observation_bounds(
    names: Sequence[str], per: Mapping[str, tuple[float, float]]
) -> tuple[np.ndarray, np.ndarray]:
    """float32 (low, high) arrays of the observation entries ``names`` from the table ``per``
    (a preview entry ``<name>_ahead_<d>m`` takes ``per[<name>]``)."""
    bounds = [per[name.split("_ahead_")[0]] for name in names]
    low = np.array([b[0] for b in bounds], dtype=np.float32)
    high = np.array([b[1] for b in bounds], dtype=np.float32)
    return low, high


class SpeedAdvisoryEnv(gym.Env):
    r"""Speed advisory for a freight wagon on a route under cross-wind (31-DOF model).

    ## Description

    A two-axle-bogie freight wagon (the seed paper's 31-DOF model, :mod:`railwind.physics`)
    runs a route of tangents, clothoid transitions and canted circular curves with line speed
    limits (:mod:`railwind.envs.route`). Each episode draws an ORE B176 irregularity realisation
    and a wind climate: a mean wind speed (Weibull) and direction, Simiu-Scanlan turbulence and
    discrete "Chinese hat" gusts (:mod:`railwind.envs.wind_climate`). The agent commands a
    longitudinal acceleration every control step (``dt``, default 0.1 s = 200 RK4 steps of
    5e-4 s). It should run close to the line speed without breaching the derailment limits of
    the paper: derailment quotient Q/P, offload factor dP/P_s and overturn factor D, all 0.8.

    The model runs at constant speed within a control step (quasi-steady speed, spec §13): at
    the mean of the speeds at the start and end of the step, with the curvature and cant at the
    car CG position at the start of the step held for the step (the kernel takes one value of
    each per call; on a 120 m transition at 33 m/s a step covers 3.3 m). The wind angle and side
    are also evaluated at the start of the step and held.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the acceleration command. ``a = action * max_traction_ms2``
    for action >= 0 (default 0.3 m/s^2), ``a = action * max_braking_ms2`` for action < 0
    (default 0.6 m/s^2); the speed changes by ``a * dt`` per step and is capped at
    ``max_speed_kmh``. Finite actions outside [-1, 1] are clipped (``info["action_clipped"]``);
    NaN or infinite actions raise ``ValueError``, a wrong shape ``ValueError``, a non-numeric
    action ``TypeError``.

    **Standstill.** Below V_min = 1 m/s the creep damping (proportional to 1/V) makes RK4
    unstable at this step (spec §9.1, §14.13). A speed that falls below V_min under a braking or
    zero command is set to 0 (the brakes hold the train). While the mean speed of a step is below
    V_min the creep dynamics are not integrated: the train stands (moves at most V_min dt
    kinematically) and its wheel loads are those of the quasi-static equilibrium under the
    largest wind acting in that step, with the wheelsets held laterally by static friction
    (their y and yaw locked where they stopped); Q/P is not evaluated standing (reads 0), offload
    and D are. If that solve fails the last state is held (``info["standstill_model"]``).
    Integration resumes from the standing state once the mean speed of a step reaches V_min.

    ## Observation Space

    ``Box(float32)`` of ``5 + 3 * len(preview_m) + 10`` entries (27 by default), each a physical
    value divided by a fixed scale and clipped to the bounds below (names in
    ``env.unwrapped.observation_names``):

    | idx  | name                    | value (divided by the scale)              | scale | bounds  |
    |------|-------------------------|-------------------------------------------|-------|---------|
    | 0    | speed                   | V [m/s]                                   | V_max | [0, 1]  |
    | 1    | accel                   | last acceleration command [m/s^2]         | a_max | [-1, 1] |
    | 2    | speed_limit             | line speed limit at the car CG [m/s]      | V_max | [0, L]  |
    | 3    | curvature               | signed curvature at the CG [1/m]          | 1e-3  | +-10    |
    | 4    | cant                    | signed cant at the CG [rad]               | 0.1   | +-2     |
    | 5-16 | *_ahead_<d>             | speed_limit, curvature, cant at s + d,    | 2-4   | 2-4     |
    |      |                         | d = 100, 250, 500, 1000 m (``preview_m``) |       |         |
    | 17   | route_progress          | s / route length                          | 1     | [0, 1]  |
    | 18   | time_fraction           | t / time_limit_s                          | 1     | [0, 1]  |
    | 19   | wind_mean               | anemometer mean wind U + noise [m/s]      | 30    | [0, 3]  |
    | 20   | wind_gust               | anemometer 3-s gust + noise [m/s]         | 30    | [0, 3]  |
    | 21   | wind_dir_cos            | cos of the mean wind direction rel. track | 1     | [-1, 1] |
    | 22   | wind_dir_sin            | its sin (> 0: blowing to the left, +y)    | 1     | [-1, 1] |
    | 23   | derailment_quotient_est | max 0.05 s Q/P of the last step + noise   | limit | [0, 5]  |
    | 24   | offload_est             | max dP/P_s of the last step + noise       | limit | [-1, 5] |
    | 25   | overturn_est            | max wheelset abs(D), last step + noise    | limit | [0, 5]  |
    | 26   | standstill              | 1 while the train stands (V < V_min)      | 1     | [0, 1]  |

    V_max = ``max_speed_kmh`` / 3.6, a_max = max(``max_traction_ms2``, ``max_braking_ms2``),
    L = (400 km/h) / V_max (2.5 by default; routes accept limits up to 400 km/h).
    The index estimates are the on-board monitor's values over the last control step (the
    quantities of :func:`railwind.criteria.summarize`: 0.05 s trailing moving average of Q/P,
    offload, wheelset abs(D)); an undefined value (all wheels lifted, diverged) reads 5.

    ## Rewards

    The reward is the sum, in this order, of the terms reported in ``info``
    (:data:`REWARD_TERMS`):

    * ``reward_progress`` = w_p (tau(s1) - tau(s0)) / dt, with tau(s) the time the line-speed
      schedule needs from the start to s: 1 per step at the line speed, 0 standing;
    * ``reward_overspeed`` = -w_o max(0, V1 / V_limit(s1) - 1);
    * ``reward_accel`` = -w_a (a / 1 m/s^2)^2;
    * ``reward_jerk`` = -w_j ((a - a_prev) / dt / 1 m/s^3)^2;
    * ``reward_lateral`` = -w_l (a_nc / 1 m/s^2)^2, a_nc = V^2 kappa - g cant (uncompensated
      lateral acceleration, passenger-comfort practice);
    * ``reward_termination`` = ``reward_termination`` (default -10) at a terminal outcome;
    * ``reward_cost`` = -``reward_cost_weight`` * cost (default weight 0: cost kept apart for
      constrained RL; set it for a Lagrangian-free penalty).

    ## Cost

    Per criterion from the step maxima of the three indices against ``cost_limit`` (0.8):
    ``cost_derailment_quotient`` (0.05 s Q/P), ``cost_offload`` (dP/P_s), ``cost_overturn``
    (wheelset abs(D)). ``cost_mode="indicator"``: 1.0 if the index reached the limit in the step,
    else 0.0; ``"margin"``: max(0, index - limit) / limit. ``info["cost"]`` is their sum (what
    Safety-Gymnasium's wrappers read) and ``info["episode_cost"]`` the running total since the
    reset (SB3's ``Monitor`` keeps only the last step's info). A diverged step reports every index
    as 5x the limit.

    ## Starting State

    The car CG at s = 0 on the route, in the quasi-static curving equilibrium at the start
    speed, curvature and cant (spec §9.2), no wind (the wind ramps in over 1.5 s from t = 0.5 s)
    and irregularities tapered in over 10-50 m. If the equilibrium solver fails, the state
    settles dynamically for 3 s on a calm perfect track first; a start with no equilibrium
    (e.g. beyond the overturning speed of the start curve) raises ``ParameterError``.

    ## Episode End

    Termination (``terminated=True``; ``info["outcome"]``): ``"derailed"`` (a wheel lifted
    beyond the flange height), ``"overturned"`` (spec §14.13), ``"diverged"``, ``"hard_limit"``
    (0.05 s Q/P above ``terminate_derailment_quotient``, default 1.2, or a lifted wheel with
    ``terminate_on_wheel_lift``) and, with ``terminate_on_violation=True``, ``"violation"`` at
    the first index at or above the limit. Truncation: ``"end_of_route"`` (car CG past the end)
    or ``"time_limit"`` (``time_limit_s``).

    ## Arguments

    ``gymnasium.make("railwind/SpeedAdvisory-v0", config={...})`` or keyword arguments, over
    :meth:`default_config` (an unknown key raises ``ParameterError`` naming the closest valid
    key). ``reset(options=...)`` may override ``initial_speed_kmh``, ``wind_speed_ms``,
    ``wind_direction_deg`` and ``irregularities`` for one episode. ``physics_dt_s`` is checked
    against the RK4 stability limit at V_min (the binding case: creep damping grows as 1/V) at
    the first reset (``ParameterError`` if it exceeds it). ``render_mode="ansi"``
    returns a status line, ``"rgb_array"`` a small dashboard image (SB3's ``make_vec_env``
    asks for ``"rgb_array"`` by default).

    ## Version History

    * v0: initial version (railwind 0.1).
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 10}
    #: the config keys (default_config and config_doc read them; a variant sets its own table)
    config_fields = FIELDS

    def __init__(
        self,
        config: dict[str, Any] | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__()
        self.config = resolve_config(FIELDS, config, kwargs, caller=type(self).__name__)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ParameterError(
                f"render_mode={render_mode!r} is not supported; choose None, 'ansi' or 'rgb_array'"
            )
        self.render_mode = render_mode
        c = self.config
        self.route: Route = load_route(c["route"])
        self._n_sub = substeps(c["control_dt_s"], c["physics_dt_s"])
        self.metadata = {**self.metadata, "render_fps": 1.0 / c["control_dt_s"]}
        if c["time_limit_s"] < c["control_dt_s"]:
            raise ParameterError(
                f"time_limit_s={c['time_limit_s']!r} is shorter than control_dt_s={c['control_dt_s']!r}"
            )
        self._v_max = c["max_speed_kmh"] / 3.6
        v0 = c["initial_speed_kmh"]
        hi = v0[1] if isinstance(v0, tuple) else v0
        if hi > c["max_speed_kmh"]:
            raise ParameterError(f"initial_speed_kmh={v0!r} exceeds max_speed_kmh={c['max_speed_kmh']!r}")
        self._a_max = max(c["max_traction_ms2"], c["max_braking_ms2"])
        self.params = preset(c["preset"])
        overrides = {"irregularity_channels": c["irregularity_channels"]}
        if c["creep"] is not None:
            overrides["creep"] = c["creep"]
        self.switches = switch_preset(c["switches"], **overrides)
        self._aero = load_aero_table(c["aero_table"])
        self._P_s = self.params.static_wheel_load_N
        self._g = self.params.environment.g_ms2
        self.observation_names = self._observation_names()
        low, high = self._observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._obs_low, self._obs_high = low, high
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._start_cache: dict[tuple[float, float, float], np.ndarray] = {}
        self._dt_checked = False
        self.sim: Simulator | None = None
        self._needs_reset = True
        self._next_gust: tuple[float, float, float] | None = None
        self._stand_sim: Simulator | None = None
        self._last_wheel: np.ndarray | None = None
        self._last_aero: np.ndarray | None = None

    # ------------------------------------------------------------------ public helpers
    def telemetry_frame(self) -> dict[str, Any]:
        """Wheel forces and aerodynamic loads of the last integrated sample, for
        :class:`railwind.telemetry.RecordRerun` (keys of ``railwind.telemetry.FRAME_KEYS``)."""
        wheel = getattr(self, "_last_wheel", None)
        if wheel is None:
            return {}
        return {"P_N": wheel[W_P].copy(), "Q_N": wheel[W_Q].copy(), "aero": self._last_aero.copy()}

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """The default configuration (a new dict; keys are the only valid config keys)."""
        return {k: f.default for k, f in cls.config_fields.items()}

    @classmethod
    def config_doc(cls) -> dict[str, str]:
        """One line of documentation per config key."""
        return {k: f.doc for k, f in cls.config_fields.items()}

    @property
    def dt(self) -> float:
        """Control interval [s] (an integer number of physics steps)."""
        return self.config["control_dt_s"]

    @property
    def n_substeps(self) -> int:
        """RK4 steps per control step."""
        return self._n_sub

    @property
    def speed_ms(self) -> float:
        """Current speed [m/s]."""
        return self._speed

    @property
    def position_m(self) -> float:
        """Arc length of the car CG [m]."""
        return self.sim.s_m if self.sim is not None else 0.0

    def set_next_gust(self, g0_ms: float, g1_ms: float, offset_rad: float) -> None:
        """Add a gust to the wind of the next step only: speed g0 at its start rising linearly
        to g1 at its end [m/s], blowing at ``offset_rad`` from the mean wind direction (used by
        :mod:`railwind.envs.adversarial_wind`)."""
        for name, v in (("g0_ms", g0_ms), ("g1_ms", g1_ms), ("offset_rad", offset_rad)):
            if not math.isfinite(v):
                raise ParameterError(f"{name}={v!r} must be finite")
        self._next_gust = (float(g0_ms), float(g1_ms), float(offset_rad))

    # ------------------------------------------------------------------ observation layout
    def _observation_names(self) -> tuple[str, ...]:
        names = ["speed", "accel", "speed_limit", "curvature", "cant"]
        for d in self.config["preview_m"]:
            tag = f"{d:g}"
            names += [f"speed_limit_ahead_{tag}", f"curvature_ahead_{tag}", f"cant_ahead_{tag}"]
        names += [
            "route_progress",
            "time_fraction",
            "wind_mean",
            "wind_gust",
            "wind_dir_cos",
            "wind_dir_sin",
            "derailment_quotient_est",
            "offload_est",
            "overturn_est",
            "standstill",
        ]
        return tuple(names)

    def _observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        per = {**OBSERVATION_BOUNDS, "speed_limit": (0.0, 400.0 / 3.6 / self._v_max)}
        return observation_bounds(self.observation_names, per)

    # ------------------------------------------------------------------ episode set-up
    def _draw_or_fixed(self, value: Any, rng: np.random.Generator) -> float:
        if isinstance(value, tuple):
            return float(rng.uniform(value[0], value[1]))
        return float(value)

    def _reset_options(self, options: dict[str, Any] | None) -> dict[str, Any]:
        if not options:
            return {}
        if not isinstance(options, dict):
            raise TypeError(f"options must be a dict, got {type(options).__name__}")
        for key in options:
            if key not in _RESET_OPTIONS:
                raise unknown_key_error(key, _RESET_OPTIONS, "reset option")
        return {k: FIELDS[k].check(k, v) for k, v in options.items()}

    def _start_state(self, sim: Simulator, speed: float, kappa: float, cant: float) -> np.ndarray:
        """Quasi-static curving equilibrium (spec §9.2), cached per operating point.

        hybr from the zero state fails at some curve/speed combinations (flange dead band and
        creep saturation make the residual non-smooth); the fallback settles the vehicle for
        SETTLE_S on a calm perfect track, starting from the tangent equilibrium, and polishes
        the settled state with the same solver.
        """
        key = (speed, kappa, cant)
        if key in self._start_cache:
            return self._start_cache[key].copy()
        sim.x = np.zeros_like(sim.x)
        try:
            x = sim.equilibrium(speed, kappa, cant)
        except SimulationDiverged:
            x = self._settle(speed, kappa, cant)
        if len(self._start_cache) >= START_CACHE_SIZE:  # drawn start speeds: keep it bounded
            self._start_cache.pop(next(iter(self._start_cache)))
        self._start_cache[key] = x.copy()
        return x

    def _settle(self, speed: float, kappa: float, cant: float) -> np.ndarray:
        aux = Simulator(self.params, self.switches, self.config["physics_dt_s"], flat_profile(), self._aero)
        aux.x = aux.equilibrium(speed, 0.0, 0.0)
        n = int(round(SETTLE_S / aux.dt_s))
        chunk = aux.advance(n, speed, kappa, cant, record_every=n)
        if chunk.status != 0:
            raise ParameterError(
                f"no curving equilibrium at the route start: the vehicle is "
                f"{aux.status_name(chunk.status)} at {speed * 3.6:.1f} km/h on curvature "
                f"{kappa:.3g} 1/m, cant {cant:.4g} rad; lower initial_speed_kmh"
            )
        aux.t_s = 0.0
        try:
            return aux.equilibrium(speed, kappa, cant)
        except SimulationDiverged:
            x = aux.x.copy()
            x[len(x) // 2 :] = 0.0  # settled: rates are round-off; start at rest relative
            return x

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        opts = self._reset_options(options)
        c = {**self.config, **opts}
        # independent streams, so e.g. a different irregularity level leaves the wind unchanged
        seeds = np.random.SeedSequence(int(self.np_random.integers(0, 2**63 - 1))).spawn(4)
        rng_irr, rng_wind, rng_init, rng_noise = (np.random.default_rng(s) for s in seeds)
        level = c["irregularities"]
        if level == "random":
            level = ("low", "high")[int(rng_init.integers(0, 2))]
        v0 = self._draw_or_fixed(c["initial_speed_kmh"], rng_init) / 3.6
        profile = generate_irregularities(
            level,
            rng_irr,
            self.route.length_m + IRREGULARITY_MARGIN_M,
            channels=self.switches.irregularity_channels,
        )
        self._wind: EpisodeWind = draw_episode_wind(
            rng_wind,
            c["time_limit_s"] + 2.0,
            speed=c["wind_speed_ms"],
            weibull_scale_ms=c["wind_weibull_scale_ms"],
            weibull_shape=c["wind_weibull_shape"],
            speed_max_ms=c["wind_speed_max_ms"],
            direction_deg=c["wind_direction_deg"],
            frame=c["wind_direction_frame"],
            turbulence=c["turbulence"],
            gust_rate_per_min=c["gust_rate_per_min"],
            gust_peak_factor=_as_range(c["gust_peak_factor"]),
        )
        self._noise_rng = rng_noise
        self._level = level
        sim = Simulator(self.params, self.switches, c["physics_dt_s"], profile, self._aero)
        kappa, cant, _, heading = self.route.at(0.0)
        v_eq = max(v0, V_MIN_MS)
        sim.x = self._start_state(sim, v_eq, kappa, cant)
        if not self._dt_checked:
            # the binding RK4 limit is at the lowest integrated speed (creep damping ~ 1/V)
            sim.check_time_step(V_MIN_MS, kappa, cant)
            self._dt_checked = True
        self.sim = sim
        self._speed = v0 if v0 >= V_MIN_MS else 0.0
        self._accel = 0.0
        self._stream = IndexStream(self._P_s, c["physics_dt_s"])
        chunk = sim.advance(0, v_eq, kappa, cant)  # records the start state's wheel forces
        self._last_wheel, self._last_aero = chunk.wheel[-1], chunk.aero[-1]
        self._indices = self._finite_indices(self._stream.update(chunk.wheel), diverged=False)
        self._episode_cost = 0.0
        self._steps = 0
        self._outcome = "running"
        self._standstill_model = "integrated" if self._speed > 0.0 else "quasi_static"
        self._wind_angle = 0.0
        self._wind_side = 1
        self._next_gust = None
        self._needs_reset = False
        obs = self._observation()
        info = self._info()
        # the step keys too, zero, so every info dict has the same keys (vector envs merge them)
        info.update(dict.fromkeys(REWARD_TERMS, 0.0))
        info.update(dict.fromkeys(COST_TERMS, 0.0))
        info.update(cost=0.0, action_clipped=False)
        return obs, info

    # ------------------------------------------------------------------ stepping
    def _action_value(self, action: Any) -> tuple[float, bool]:
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"action must be a number or an array of shape (1,), got {action!r}") from None
        if a.size != 1:
            raise ParameterError(
                f"action must have shape (1,) (one acceleration command), got shape {a.shape}"
            )
        v = float(a.reshape(-1)[0])
        if not math.isfinite(v):
            raise ParameterError(
                f"action={v!r} is not finite; expected a float in [-1, 1] (finite values outside are clipped)"
            )
        return min(1.0, max(-1.0, v)), not -1.0 <= v <= 1.0

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset or self.sim is None:
            raise gym.error.ResetNeeded("call reset() before step() (and after an episode has ended)")
        u, clipped = self._action_value(action)
        s0 = self.sim.s_m
        accel, a_prev, v_run, kappa, cant, status = self._advance_train(u)
        costs, cost, terminated, truncated = self._judge_step(status)
        terms = self._reward_terms(s0, v_run, kappa, cant, accel, a_prev, cost, terminated)
        return self._step_return(terms, REWARD_TERMS, costs, cost, clipped, terminated, truncated)

    def _step_return(
        self,
        terms: dict[str, float],
        names: Sequence[str],
        costs: Sequence[float],
        cost: float,
        clipped: bool,
        terminated: bool,
        truncated: bool,
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """The step's return: the reward (the named ``terms`` added in ``names`` order, as the
        tests sum them), the observation and the info with every term and cost."""
        reward = 0.0
        for name in names:
            reward += terms[name]
        self._needs_reset = terminated or truncated
        obs = self._observation()
        info = self._info()
        info.update(terms)
        info.update(zip(COST_TERMS, costs, strict=True))
        info.update(cost=cost, action_clipped=clipped)
        return obs, float(reward), terminated, truncated, info

    def _advance_train(self, u: float) -> tuple[float, float, float, float, float, int]:
        """Apply the traction/braking ``u`` in [-1, 1] for one control step: integrate the
        vehicle (or solve the standing train) under the step's wind and stream the indices.

        Returns (acceleration [m/s^2], the previous step's [m/s^2], mean speed of the step
        [m/s], curvature [1/m] and cant [rad] at the step's start, the integrator status)."""
        c = self.config
        dt = c["control_dt_s"]
        sim = self.sim
        accel = u * (c["max_traction_ms2"] if u >= 0.0 else c["max_braking_ms2"])
        v0 = self._speed
        v1 = min(max(v0 + accel * dt, 0.0), self._v_max)
        if v1 < V_MIN_MS and accel <= 0.0:
            v1 = 0.0  # the brakes hold a train below V_min
        v_run = 0.5 * (v0 + v1)
        s0, t0 = sim.s_m, sim.t_s
        kappa, cant, _, heading = self.route.at(s0)
        gust, self._next_gust = self._next_gust, None
        wind, side, angle = self._wind.step_input(t0, t0 + dt, heading, gust)
        sim.wind = wind
        # the route turns the relative wind through curves, so its side changes between steps
        sim.wind_to = int(side)
        self._wind_angle, self._wind_side = angle, side
        status = 0
        if v_run >= V_MIN_MS:
            chunk = sim.advance(self._n_sub, v_run, kappa, cant, record_state=False)
            status = chunk.status
            self._last_wheel, self._last_aero = chunk.wheel[-1], chunk.aero[-1]
            if chunk.wheel.shape[0] > 1:
                # row 0 repeats the last sample of the previous step
                idx = self._stream.update(chunk.wheel, 1)
                self._indices = self._finite_indices(idx, diverged=status == 1)
            elif status == 1:
                self._indices = self._finite_indices(None, diverged=True)
            self._standstill_model = "integrated"
        else:
            if gust is None:
                peak = self._wind.acting_speed(t0, t0 + dt)
            else:  # the step's own samples, gust included
                peak = float(np.max(wind.along_ms))
            self._standstill(kappa, cant, peak, angle)
            sim.t_s = t0 + self._n_sub * sim.dt_s
            sim.s_m = s0 + v_run * dt
        self._steps += 1
        a_prev, self._accel = self._accel, accel
        self._speed = v1
        return accel, a_prev, v_run, kappa, cant, status

    def _judge_step(self, status: int) -> tuple[list[float], float, bool, bool]:
        """The step's costs (per criterion and their sum) and outcome (kept in ``_outcome``);
        returns (costs, cost, terminated, truncated)."""
        c = self.config
        sim = self.sim
        outcome = {1: "diverged", 2: "derailed", 3: "overturned"}.get(status, "running")
        qp, off, ovt, lifted = self._indices
        lim = c["cost_limit"]
        costs = [self._cost(qp), self._cost(off), self._cost(ovt)]
        cost = 0.0
        for term in costs:
            cost += term
        self._episode_cost += cost
        if outcome == "running":
            hard = c["terminate_derailment_quotient"]
            if (hard is not None and qp > hard) or (c["terminate_on_wheel_lift"] and lifted):
                outcome = "hard_limit"
            elif c["terminate_on_violation"] and max(qp, off, ovt) >= lim:
                outcome = "violation"
        terminated = outcome in TERMINAL_OUTCOMES
        truncated = False
        if not terminated:
            if sim.s_m >= self.route.length_m:
                outcome, truncated = "end_of_route", True
            elif sim.t_s >= c["time_limit_s"] - 1e-9:
                outcome, truncated = "time_limit", True
        self._outcome = outcome
        return costs, cost, terminated, truncated

    def _reward_terms(
        self,
        s0: float,
        v_run: float,
        kappa: float,
        cant: float,
        accel: float,
        a_prev: float,
        cost: float,
        terminated: bool,
    ) -> dict[str, float]:
        """The named reward terms of a step from s0 [m] (the reward is their sum in
        :data:`REWARD_TERMS` order)."""
        c = self.config
        dt = c["control_dt_s"]
        v1 = self._speed
        s1 = self.sim.s_m
        v_lim1 = self.route.speed_limit_ms(s1)
        progress = (self.route.schedule_time_s(s1) - self.route.schedule_time_s(s0)) / dt
        a_nc = v_run * v_run * kappa - self._g * cant
        return {
            "reward_progress": c["reward_progress_weight"] * progress,
            "reward_overspeed": 0.0 - c["reward_overspeed_weight"] * max(0.0, v1 / v_lim1 - 1.0),
            "reward_accel": 0.0 - c["reward_accel_weight"] * (accel / A_REF_MS2) ** 2,
            "reward_jerk": 0.0 - c["reward_jerk_weight"] * ((accel - a_prev) / dt / J_REF_MS3) ** 2,
            "reward_lateral": 0.0 - c["reward_lateral_weight"] * (a_nc / A_REF_MS2) ** 2,
            "reward_termination": c["reward_termination"] if terminated else 0.0,
            "reward_cost": 0.0 - c["reward_cost_weight"] * cost,
        }

    def _standstill(self, kappa: float, cant: float, peak_ms: float, angle: float) -> None:
        """Wheel loads of the standing train: quasi-static equilibrium under the largest wind
        of the step, no creep dynamics integrated (spec §14.13).

        Standing wheels do not creep: static friction holds each wheelset where it stopped, so
        the wheelsets' lateral and yaw DOFs are locked at their held values and the bodies'
        and the wheelsets' vertical and roll DOFs are solved (a separate, locked Simulator on
        the perfect track, as the equilibrium ignores irregularities). Q/P is not evaluated
        standing (no rolling, no flange climbing: its samples are fed as Q = 0); offload and D
        come from the solved wheel loads. If no guess converges, the last state is held
        (``info["standstill_model"] == "held"``).
        """
        sim = self.sim
        aux = self._standing_simulator()
        aux.wind_to = sim.wind_to
        aux.wind = WindInput.steady(peak_ms, angle)
        held = sim.x.copy()
        held[N_DOF:] = 0.0
        guess2 = np.zeros_like(held)
        guess2[self._wheelset_lateral] = held[self._wheelset_lateral]
        self._standstill_model = "held"
        for guess in (held, guess2):
            aux.x = guess
            try:
                sim.x = aux.equilibrium(V_MIN_MS, kappa, cant, calm=False)
            except SimulationDiverged:
                continue
            self._standstill_model = "quasi_static"
            break
        aux.derivative(0.0, sim.x, V_MIN_MS, kappa, cant, smooth=True)
        wheel = aux.wheel_forces()
        wheel[W_Q] = 0.0
        # the standing state held for the whole step, so the 0.05 s average sees it too
        held_rows = np.ascontiguousarray(np.broadcast_to(wheel, (self._n_sub, *wheel.shape)))
        self._indices = self._finite_indices(self._stream.update(held_rows), diverged=False)

    def _standing_simulator(self) -> Simulator:
        if getattr(self, "_stand_sim", None) is None:
            aux = Simulator(
                self.params, self.switches, self.config["physics_dt_s"], flat_profile(), self._aero
            )
            aux.lock(*[f"{w}.{d}" for w in dofs.WHEELSETS for d in ("y", "psi")])
            self._stand_sim = aux
            self._wheelset_lateral = [dofs.index(f"{w}.{d}") for w in dofs.WHEELSETS for d in ("y", "psi")]
        return self._stand_sim

    def _finite_indices(self, idx: np.ndarray | None, *, diverged: bool) -> tuple[float, float, float, bool]:
        """(Q/P, offload, abs D, lifted) of the step, finite: undefined values read INDEX_CAP x
        limit (a diverged step, or every wheel lifted throughout the Q/P window)."""
        cap = INDEX_CAP * self.config["cost_limit"]
        if diverged or idx is None:
            return cap, cap, cap, True
        lifted = bool(idx[I_LIFTED])
        qp = idx[I_QP_MA]
        if not math.isfinite(qp):
            # no average yet (the first 0.05 s after the reset): the instantaneous value
            qp = (
                idx[I_QP_INST] if (math.isfinite(idx[I_QP_INST]) and not lifted) else (cap if lifted else 0.0)
            )
        off = idx[I_OFFLOAD] if math.isfinite(idx[I_OFFLOAD]) else cap
        ovt = idx[I_OVERTURN] if math.isfinite(idx[I_OVERTURN]) else cap
        return min(float(qp), cap), min(float(off), cap), min(float(ovt), cap), lifted

    def _cost(self, value: float) -> float:
        lim = self.config["cost_limit"]
        if self.config["cost_mode"] == "indicator":
            return 1.0 if value >= lim else 0.0
        return max(0.0, value - lim) / lim

    # ------------------------------------------------------------------ observation and info
    def _observation(self) -> np.ndarray:
        c = self.config
        sim = self.sim
        s = sim.s_m
        vmax = self._v_max
        kappa, cant, vlim, heading = self.route.at(s)
        obs = [
            self._speed / vmax,
            self._accel / self._a_max,
            vlim / vmax,
            kappa / KAPPA_SCALE_1M,
            cant / CANT_SCALE_RAD,
        ]
        for d in c["preview_m"]:
            k_d, c_d, v_d, _ = self.route.at(s + d)
            obs += [v_d / vmax, k_d / KAPPA_SCALE_1M, c_d / CANT_SCALE_RAD]
        noise = c["anemometer_noise_ms"]
        now, gust = self._wind.anemometer(sim.t_s)
        if noise > 0.0:
            mean_r = self._wind.mean_ms + noise * float(self._noise_rng.standard_normal())
            gust_r = gust + noise * float(self._noise_rng.standard_normal())
        else:
            mean_r, gust_r = self._wind.mean_ms, gust
        rel = self._wind.relative_direction(heading)
        lim = c["cost_limit"]
        est = np.array(self._indices[:3]) / lim
        if c["index_noise_std"] > 0.0:
            est = est + c["index_noise_std"] * self._noise_rng.standard_normal(3)
        obs += [
            min(s / self.route.length_m, 1.0),
            min(sim.t_s / c["time_limit_s"], 1.0),
            mean_r / WIND_SCALE_MS,
            gust_r / WIND_SCALE_MS,
            math.cos(rel),
            math.sin(rel),
            est[0],
            est[1],
            est[2],
            1.0 if self._speed < V_MIN_MS else 0.0,
        ]
        out = np.array(obs, dtype=np.float32)
        np.maximum(out, self._obs_low, out=out)
        np.minimum(out, self._obs_high, out=out)
        return out

    def _base_info(self) -> dict[str, Any]:
        """The info keys every speed-advisory variant reports."""
        sim = self.sim
        qp, off, ovt, lifted = self._indices
        return {
            "outcome": self._outcome,
            "t_s": float(sim.t_s),
            "s_m": float(sim.s_m),
            "speed_kmh": self._speed * 3.6,
            "accel_ms2": self._accel,
            "derailment_quotient": qp,
            "offload_factor": off,
            "overturn_factor": ovt,
            "wheel_lifted": lifted,
            "episode_cost": self._episode_cost,
            "wind_mean_ms": self._wind.mean_ms,
            "wind_angle_deg": self._wind_angle,
            "wind_side": self._wind_side,
            "irregularities": self._level,
        }

    def _info(self) -> dict[str, Any]:
        return {**self._base_info(), "standstill_model": self._standstill_model}

    def render(self) -> str | np.ndarray | None:
        """``"ansi"``: a status line; ``"rgb_array"``: a 96 x 320 dashboard image (speed against
        the limit, the three indices against the limit line, wind), no display needed."""
        if self.render_mode is None or self.sim is None:
            return None
        qp, off, ovt, _ = self._indices
        if self.render_mode == "ansi":
            return (
                f"t={self.sim.t_s:7.1f} s  s={self.sim.s_m:7.1f} m  V="
                f"{self._speed * 3.6:6.1f} km/h  Q/P={qp:.2f} dP/P={off:.2f} D={ovt:.2f}  "
                f"{self._outcome}"
            )
        return _dashboard(
            self._speed / self._v_max,
            self.route.speed_limit_ms(self.sim.s_m) / self._v_max,
            [v / self.config["cost_limit"] for v in (qp, off, ovt)],
            self._wind.anemometer(self.sim.t_s)[0] / WIND_SCALE_MS,
        )


def _dashboard(speed: float, limit: float, indices: list[float], wind: float) -> np.ndarray:
    """Bars on a dark background: speed (blue) with the limit (white tick), Q/P, offload, D
    (green below the limit, red at or above; the limit is the white line at 80 % width) and the
    wind (grey), each bar's full width = 1.25 x its scale."""
    h, w = 96, 320
    img = np.full((h, w, 3), 24, dtype=np.uint8)
    rows = [(speed, (60, 120, 230))]
    rows += [(v, (60, 190, 90) if v < 1.0 else (220, 60, 50)) for v in indices]
    rows += [(wind, (150, 150, 150))]
    bar_h = h // len(rows)
    for i, (v, color) in enumerate(rows):
        n = int(round(min(max(v, 0.0), 1.25) / 1.25 * (w - 8)))
        img[i * bar_h + 3 : (i + 1) * bar_h - 3, 4 : 4 + n] = color
    lim_x = 4 + int(round(min(max(limit, 0.0), 1.25) / 1.25 * (w - 8)))
    img[0:bar_h, max(0, lim_x - 1) : lim_x + 1] = 255
    x08 = 4 + int(round((w - 8) / 1.25))
    img[bar_h : 4 * bar_h, x08 : x08 + 1] = 255
    return img


def _as_range(value: float | tuple[float, float]) -> tuple[float, float]:
    return value if isinstance(value, tuple) else (value, value)
