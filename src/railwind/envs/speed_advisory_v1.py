"""``railwind/SpeedAdvisory-v1``: advise a speed, or hold, for an exposed section in a storm.

The v1 task fixes what made v0 unsolvable (issue 10): the train starts on sheltered track with
room to brake to the lowest speed or to stop at the home signal, a hold is always safe, the
wind climate is bounded, level 1 adds a wind-warning forecast, and the cost can be a chance
constraint (1 at the first exceedance of the limit in an episode). The physics, the index
stream, the start equilibrium and the config machinery are v0's (:mod:`railwind.envs.
speed_advisory`), reused by inheritance; v0 itself is unchanged.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from importlib import resources
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from railwind.criteria.streaming import IndexStream
from railwind.envs.config import Field, choice, integer, number, number_list, optional, resolve_config
from railwind.envs.route import Route, load_route, route_from_dict
from railwind.envs.speed_advisory import (
    COST_TERMS,
    IRREGULARITY_MARGIN_M,
    OBSERVATION_BOUNDS,
    OUTCOMES,
    TERMINAL_OUTCOMES,
    SpeedAdvisoryEnv,
    observation_bounds,
    substeps,
)
from railwind.envs.speed_advisory import FIELDS as V0_FIELDS
from railwind.envs.wind_climate import WIND_DT_S, EpisodeWind, draw_episode_wind
from railwind.errors import ParameterError
from railwind.physics.aero import load_aero_table
from railwind.physics.irregularities import generate_irregularities
from railwind.physics.params import preset, switch_preset
from railwind.physics.simulator import V_MIN_MS, Simulator, WindInput

__all__ = [
    "SpeedAdvisoryV1Env",
    "V1_FIELDS",
    "V1_REWARD_TERMS",
    "OBSERVATION_TYPES",
    "LEVEL_OBSERVATIONS",
    "HOLD_ACTION",
    "LOAD_PRESETS",
]

#: Named reward terms in ``info``; the reward is their sum in this order.
V1_REWARD_TERMS: tuple[str, ...] = ("reward_time", "reward_hold", "reward_cost")
#: Observation blocks (HighwayEnv-style types), in the order they appear in the vector.
OBSERVATION_TYPES = ("kinematics", "route_preview", "anemometer", "forecast", "oracle", "load")
#: The blocks each level observes by default (``observations=None``).
LEVEL_OBSERVATIONS: dict[int, tuple[str, ...]] = {
    0: ("kinematics", "route_preview", "anemometer", "load"),
    1: ("kinematics", "route_preview", "anemometer", "forecast", "load"),
    2: ("kinematics", "route_preview", "anemometer", "load"),
}
#: The action that requests a hold (any action below ``hold_action_below`` does).
HOLD_ACTION = -1.0
#: Vehicle preset of each load state (``info["load"]``; the ``load`` observation is 1 loaded).
LOAD_PRESETS: dict[str, str] = {"empty": "appendix2", "loaded": "loaded"}
LEVEL_NAMES = ("steady", "forecast", "blind")
#: Values of ``info["outcome"]``: v0's, with "arrived" and "held" for its "end_of_route".
OUTCOMES_V1: tuple[str, ...] = ("running", "arrived", "held") + tuple(
    o for o in OUTCOMES if o not in ("running", "end_of_route")
)

BUILTIN_ROUTE = "exposed_section"
HOLD_MARGIN_M = 20.0  # [m] the train must be able to stop this far before the home signal
WIND_SCALE_MS = 30.0  # [m/s] observation scale of wind speeds
KAPPA_SCALE_1M = 1e-3  # [1/m]
CANT_SCALE_RAD = 0.1  # [rad]
DIST_SCALE_M = 1000.0  # [m]
# The sector the storm blows across the line from, either side: |angle to the route's initial
# heading| in [60, 120] deg, so the cross-wind component is at least sin 60 = 0.87 of the wind.
SECTOR_DEG = (60.0, 120.0)


def _with_default(name: str, default: Any, doc: str | None = None) -> Field:
    f = V0_FIELDS[name]
    return dataclasses.replace(f, default=default, doc=doc if doc is not None else f.doc)


def _v1_fields() -> dict[str, Field]:
    F, n = Field, number
    shared = {
        k: V0_FIELDS[k]
        for k in (
            "physics_dt_s",
            "switches",
            "creep",
            "irregularity_channels",
            "cost_limit",
            "terminate_on_violation",
            "terminate_derailment_quotient",
        )
    }

    def opt_m(hi: float) -> Any:
        return optional(n(0.0, hi, unit="m"))

    def opt_kmh(hi: float) -> Any:
        return optional(n(0.0, hi, unit="km/h"))

    return {
        "level": F(1, integer(0, 2), "0 steady mean wind, 1 turbulent + forecast, 2 turbulent, blind"),
        "route": F(BUILTIN_ROUTE, lambda k, v: v, "route: 'exposed_section', a .toml path, dict or Route"),
        "exposed_start_m": F(None, opt_m(1e5), "exposed section = home signal [m]; None: end of seg. 0"),
        "exposure_ramp_m": F(30.0, n(0.0, 500.0, unit="m"), "the wind ramps in over this length [m]"),
        "control_dt_s": _with_default("control_dt_s", 1.0),
        **shared,
        "time_limit_s": _with_default("time_limit_s", 150.0),
        "initial_speed_kmh": F(None, opt_kmh(400.0), "start speed [km/h]; None: the line speed there"),
        "min_speed_kmh": F(40.0, n(5.0, 200.0, unit="km/h"), "lowest advised speed [km/h]"),
        "max_traction_ms2": _with_default("max_traction_ms2", 0.8),
        "max_braking_ms2": _with_default("max_braking_ms2", 1.0),
        "hold_action_below": F(-0.9, n(-1.0, 0.0), "actions below this request a hold"),
        "hold_delay_s": F(300.0, n(0.0, 36000.0, unit="s"), "delay of a held train [s]"),
        "load": F("random", choice("random", "empty", "loaded"), "wagon load; random: per episode"),
        "loaded_fraction": F(0.5, n(0.0, 1.0), "P(loaded) when load='random'"),
        "aero_table": _with_default("aero_table", "low_yaw"),
        "irregularities": _with_default("irregularities", "low"),
        "rails": F(
            "level",
            choice("level", "fixed", "drawn"),
            "rail irregularities: fixed (those of reset(seed=rails_seed)), drawn per "
            "episode, or the level's (0: fixed, 1 and 2: drawn)",
        ),
        "rails_seed": F(0, integer(0, 2**31 - 1), "seed of the fixed rails"),
        "wind_climate": F("weibull", choice("weibull", "uniform"), "mean wind: Weibull or uniform (train)"),
        "wind_speed_ms": F(None, optional(n(0.0, 60.0, unit="m/s")), "fixed mean wind [m/s]"),
        "wind_weibull_scale_ms": _with_default("wind_weibull_scale_ms", 8.0),
        "wind_weibull_shape": _with_default("wind_weibull_shape", 2.0),
        "wind_speed_max_ms": F(14.0, n(0.0, 60.0, unit="m/s"), "bound of the mean wind [m/s]"),
        "wind_direction_deg": F(
            None,
            optional(n(-360.0, 360.0, unit="deg")),
            "direction the wind blows to, from the route's initial heading "
            "[deg]; None: |angle| uniform in [60, 120], either side",
        ),
        "anemometer_noise_ms": _with_default("anemometer_noise_ms", 0.5),
        "forecast_horizon_s": F(20.0, n(1.0, 120.0, unit="s"), "T_f of the forecast [s]"),
        "forecast_noise_ms": F(1.0, n(0.0, 10.0, unit="m/s"), "sigma_f of the forecast [m/s]"),
        "oracle_window_s": F(5.0, n(0.5, 60.0, unit="s"), "window of the oracle block [s]"),
        "oracle_windows": F(6, integer(1, 24), "number of oracle windows ahead"),
        "preview_m": F(
            (100.0, 250.0, 500.0),
            number_list(0.0, 5000.0, max_len=8, increasing=True),
            "route preview distances ahead of the car CG [m]",
        ),
        "observations": F(None, optional(_observation_types), "observation blocks; None: the level's"),
        "cost_mode": F(
            "chance",
            choice("chance", "indicator", "margin"),
            "chance: 1 at the first exceedance of an episode; or v0's per criterion",
        ),
        "reward_time_weight": F(1.0, n(0.0, 1e3), "reward -= weight * time [min]"),
        "reward_cost_weight": F(0.0, n(0.0, 1e6), "reward -= weight * cost"),
    }


def _observation_types(name: str, value: Any) -> tuple[str, ...]:
    if isinstance(value, str) or not hasattr(value, "__iter__"):
        raise ParameterError(f"{name} must be a list of observation types, got {value!r}")
    out = tuple(value)
    for v in out:
        choice(*OBSERVATION_TYPES)(f"{name} entry", v)
    if len(set(out)) != len(out) or not out:
        raise ParameterError(f"{name}={value!r} must name each type at most once, and at least one")
    return tuple(t for t in OBSERVATION_TYPES if t in out)


V1_FIELDS: dict[str, Field] = _v1_fields()
_RESET_OPTIONS = ("wind_speed_ms", "wind_direction_deg", "load", "irregularities")


def builtin_v1_route() -> Route:
    """The ``exposed_section`` route (package data ``railwind/data/route_exposed_section.toml``)."""
    text = resources.files("railwind").joinpath("data", "route_exposed_section.toml").read_text("utf-8")
    return route_from_dict(tomllib.loads(text)["route"], where="route 'exposed_section'")


def truncated_weibull_pdf(u_ms: float, scale_ms: float, shape: float, u_max_ms: float) -> float:
    """Density [1/(m/s)] of the Weibull(k, c) mean wind truncated to [0, u_max]."""
    k, c = shape, scale_ms
    mass = -math.expm1(-((u_max_ms / c) ** k))
    if not 0.0 <= u_ms <= u_max_ms:
        return 0.0
    return (k / c) * (u_ms / c) ** (k - 1.0) * math.exp(-((u_ms / c) ** k)) / mass


class StepPlan(NamedTuple):
    """One control step's inputs to the physics (:meth:`SpeedAdvisoryV1Env._before_physics`)."""

    integrate: bool  # False: the train is stopping below V_min (kinematics only)
    v_run: float  # [m/s] the step's constant speed
    kappa: float  # [1/m]
    cant: float  # [rad]
    accel: float  # [m/s^2] the commanded acceleration
    v1: float  # [m/s] the speed at the end of the step
    s0: float  # [m]
    t0: float  # [s]
    peak: float  # [m/s] the largest acting wind of the step
    clipped: bool  # the action was clipped to the action space


_SHARED_BOUNDS = ("speed", "accel", "route_progress", "time_fraction", "curvature", "cant")
_WIND_BOUNDS = ("wind_mean", "wind_gust", "wind_dir_cos", "wind_dir_sin")
#: Bounds (low, high) of each observation entry (v0's where the entry is v0's).
V1_OBSERVATION_BOUNDS: dict[str, tuple[float, float]] = {
    **{k: OBSERVATION_BOUNDS[k] for k in _SHARED_BOUNDS + _WIND_BOUNDS},
    "signal_distance": (-10.0, 10.0),
    "hold_available": (0.0, 1.0),
    "speed_limit": (0.0, 1.0),
    "exposure": (0.0, 1.0),
    "forecast_crosswind": (0.0, 3.0),
    "oracle_crosswind": (0.0, 3.0),
    "loaded": (0.0, 1.0),
}


class SpeedAdvisoryV1Env(SpeedAdvisoryEnv):
    r"""Speed advisory (or hold) for an exposed section under a bounded storm climate.

    ## Description

    A freight wagon (empty or loaded, the 31-DOF model of :mod:`railwind.physics`) approaches
    an exposed section at line speed on sheltered track (no wind), past the home signal at
    ``exposed_start_m``; there the wind ramps in over ``exposure_ramp_m`` and the section's
    curves, tangents and restrictions follow (route ``exposed_section``: R 1000 m right with
    80 mrad cant, R 500 m left with 100 mrad at 90 km/h, R 2500 m right with 50 mrad). Each
    control step (1 s = 2000 RK4 steps) the agent advises a speed or requests a hold; a speed
    controller (ATO) follows the advice at the traction and braking limits, under the line
    speed's braking curve (ATP). The episode's mean wind is steady at level 0 and turbulent
    (Simiu-Scanlan) at levels 1 and 2; level 1 adds a wind-warning forecast.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``. ``a >= hold_action_below`` (-0.9) advises
    ``V* = V_lo + (a - h) / (1 - h) (V_top - V_lo)``, h = ``hold_action_below``, V_lo =
    ``min_speed_kmh`` (40), V_top the route's highest limit (120 km/h); ``a < h`` requests a
    **hold**: the train brakes to a stop before the home signal and the episode ends
    (``"held"``), provided it can still stop ``HOLD_MARGIN_M`` (20 m) before the signal at full
    braking (``obs hold_available``); past that point a hold request advises V_lo. A constant
    action is a constant advised speed (:meth:`action_for_speed`).

    ## Observation Space

    Flat ``Box(float32)``, the blocks of ``observations`` (None: the level's) in this order
    (names in ``env.unwrapped.observation_names``):

    * ``kinematics``: speed / V_top; accel / a_max; distance to the home signal / 1 km
      (negative past it); route progress s / L; time / time_limit_s; hold_available (0 or 1).
    * ``route_preview``: speed limit / V_top, curvature / (1e-3 1/m), cant / 0.1 rad and
      exposure (0 sheltered to 1 exposed) at the car CG and at each ``preview_m`` ahead.
    * ``anemometer``: 10-min mean wind + N(0, ``anemometer_noise_ms``), 3-s gust + noise (both
      / 30 m/s); cos and sin of the wind direction relative to the track (sin > 0: to the left).
    * ``forecast``: max cross-wind over the next ``forecast_horizon_s`` (20 s) + N(0,
      ``forecast_noise_ms``) (1 m/s), / 30 m/s.
    * ``oracle``: the true max cross-wind in each of ``oracle_windows`` (6) consecutive windows
      of ``oracle_window_s`` (5 s) ahead, / 30 m/s.
    * ``load``: 1 loaded, 0 empty.

    Level defaults: 0 and 2: kinematics, route_preview, anemometer, load; 1: those and forecast.
    The cross-wind is the horizontal wind (mean + turbulence) times abs(sin) of its angle to the
    track at the car CG, the wind at the exposed section whether or not the train is there.

    ## Rewards

    ``reward_time`` = -w_t dt / 60 s per step; ``reward_hold`` = -w_t ``hold_delay_s`` / 60 s
    at the hold; ``reward_cost`` = -w_c cost. Undiscounted, the return is -w_t (trip time / 1
    min) - w_c (episode cost).

    ## Cost

    ``cost_mode="chance"`` (default): ``info["cost"]`` = 1 at the first step of the episode in
    which any index (0.05 s Q/P, dP/P_s, wheelset D) reaches ``cost_limit`` (0.8), else 0, so
    ``info["episode_cost"]`` is 0 or 1 and its mean the violation probability. ``"indicator"``
    and ``"margin"`` are v0's per-criterion costs. Per-criterion indicators
    (``cost_derailment_quotient``, ``cost_offload``, ``cost_overturn``: index >= limit in the
    step) and margins (``margin_<index>`` = (limit - index) / limit) are in ``info`` always.

    ## Starting State

    Car CG at s = 0 on the sheltered tangent at ``initial_speed_kmh`` (the line speed), in the
    curving equilibrium; rail irregularities ORE B176 ``irregularities``, at level 0 the fixed
    realisation of ``reset(seed=rails_seed)`` (the rails the task's CWC was computed on: a line's
    measured geometry is the same for every train), at levels 1 and 2 drawn per episode
    (``rails``); the load, the mean wind
    (``wind_climate``: a Weibull(k, c) truncated to [0, ``wind_speed_max_ms``], or uniform on
    it, with ``info["importance_weight"]`` = Weibull density / uniform density) and the
    direction drawn per episode.

    ## Episode End

    Terminated: ``"arrived"`` (car CG past the route end; ``info["trip_time_s"]`` = t),
    ``"held"`` (stopped at the signal; trip time = t + ``hold_delay_s``), and v0's
    ``"derailed"``, ``"overturned"``, ``"diverged"``, ``"hard_limit"``, ``"violation"``
    (with ``terminate_on_violation``). Truncated: ``"time_limit"``.

    ## Arguments

    ``gymnasium.make("railwind/SpeedAdvisory-v1", level=1, ...)`` or ``config={...}``; keys in
    :meth:`default_config`. ``reset(options=...)`` may set ``wind_speed_ms``,
    ``wind_direction_deg``, ``load`` and ``irregularities`` for one episode.

    ## Version History

    * v1: this task (issue 10). v0 is unchanged.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 1}
    #: the config keys (default_config and config_doc read them)
    config_fields = V1_FIELDS

    def __init__(
        self, config: dict[str, Any] | None = None, render_mode: str | None = None, **kwargs: Any
    ) -> None:
        gym.Env.__init__(self)
        self.config = c = resolve_config(V1_FIELDS, config, kwargs, caller=type(self).__name__)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ParameterError(
                f"render_mode={render_mode!r} is not supported; choose None, 'ansi' or 'rgb_array'"
            )
        self.render_mode = render_mode
        self.route: Route = builtin_v1_route() if c["route"] == BUILTIN_ROUTE else load_route(c["route"])
        self._n_sub = substeps(c["control_dt_s"], c["physics_dt_s"])
        self.metadata = {**self.metadata, "render_fps": 1.0 / c["control_dt_s"]}
        self._check_config()
        self._v_max = self.route.max_speed_limit_ms
        self._v_lo = c["min_speed_kmh"] / 3.6
        self._a_max = max(c["max_traction_ms2"], c["max_braking_ms2"])
        self.switches = switch_preset(
            c["switches"],
            irregularity_channels=c["irregularity_channels"],
            **({"creep": c["creep"]} if c["creep"] is not None else {}),
        )
        self._aero = load_aero_table(c["aero_table"])
        self._params_by_load = {k: preset(p) for k, p in LOAD_PRESETS.items()}
        self._caches: dict[str, dict] = {k: {} for k in LOAD_PRESETS}
        self._dt_checked_by_load: set[str] = set()
        self.params = self._params_by_load["empty"]
        self.observation_types = c["observations"] or LEVEL_OBSERVATIONS[c["level"]]
        self.observation_names = self._observation_names()
        low, high = self._observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._obs_low, self._obs_high = low, high
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.sim: Simulator | None = None
        self._needs_reset = True
        self._next_gust = None
        self._stand_sim = None
        self._last_wheel = self._last_aero = None

    def _check_config(self) -> None:
        c = self.config
        if c["exposed_start_m"] is None:
            self.exposed_start_m = self.route.segments[0].length_m
        else:
            self.exposed_start_m = c["exposed_start_m"]
        if not 0.0 < self.exposed_start_m < self.route.length_m:
            raise ParameterError(
                f"exposed_start_m={self.exposed_start_m!r} must lie inside the route "
                f"(0, {self.route.length_m:g}) m"
            )
        if c["time_limit_s"] < c["control_dt_s"]:
            raise ParameterError(
                f"time_limit_s={c['time_limit_s']!r} is shorter than control_dt_s={c['control_dt_s']!r}"
            )
        top = self.route.max_speed_limit_ms * 3.6
        if c["min_speed_kmh"] >= top:
            raise ParameterError(
                f"min_speed_kmh={c['min_speed_kmh']!r} must be below the route's "
                f"highest speed limit {top:g} km/h"
            )
        v0 = c["initial_speed_kmh"]
        if v0 is not None and v0 > top:
            raise ParameterError(f"initial_speed_kmh={v0!r} exceeds the route's limit {top:g} km/h")

    @property
    def level(self) -> int:
        """The task level (0 steady, 1 forecast, 2 blind)."""
        return self.config["level"]

    @property
    def speed_grid_kmh(self) -> np.ndarray:
        """The oracle's default grid: every 10 km/h from the lowest speed to the top limit."""
        top = self._v_max * 3.6
        return np.arange(self.config["min_speed_kmh"], top + 1e-9, 10.0)

    def action_for_speed(self, speed_kmh: float) -> np.ndarray:
        """The action that advises ``speed_kmh`` (clipped to [V_lo, V_top])."""
        h = self.config["hold_action_below"]
        frac = (speed_kmh / 3.6 - self._v_lo) / (self._v_max - self._v_lo)
        return np.array([h + (1.0 - h) * min(1.0, max(0.0, frac))], dtype=np.float32)

    def advised_speed_ms(self, action_value: float) -> float | None:
        """The speed [m/s] an action value advises, None for a hold request."""
        h = self.config["hold_action_below"]
        if action_value < h:
            return None
        return self._v_lo + (action_value - h) / (1.0 - h) * (self._v_max - self._v_lo)

    # ------------------------------------------------------------------ observation layout
    def _observation_names(self) -> tuple[str, ...]:
        c = self.config
        blocks = {
            "kinematics": [
                "speed",
                "accel",
                "signal_distance",
                "route_progress",
                "time_fraction",
                "hold_available",
            ],
            "route_preview": [
                f"{q}_ahead_{d:g}"
                for d in (0.0, *c["preview_m"])
                for q in ("speed_limit", "curvature", "cant", "exposure")
            ],
            "anemometer": ["wind_mean", "wind_gust", "wind_dir_cos", "wind_dir_sin"],
            "forecast": ["forecast_crosswind"],
            "oracle": [f"oracle_crosswind_{k}" for k in range(c["oracle_windows"])],
            "load": ["loaded"],
        }
        return tuple(n for t in self.observation_types for n in blocks[t])

    def _observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        # every oracle entry (oracle_crosswind_<k>) shares one bound
        names = [
            "oracle_crosswind" if n.startswith("oracle_crosswind") else n for n in self.observation_names
        ]
        return observation_bounds(names, V1_OBSERVATION_BOUNDS)

    def exposure(self, s_m: float | np.ndarray) -> float | np.ndarray:
        """Exposure factor (0 sheltered, 1 exposed) at arc length ``s_m``: a cosine ramp over
        ``exposure_ramp_m`` from the home signal (the train leaves the cutting)."""
        ramp = self.config["exposure_ramp_m"]
        if np.ndim(s_m) == 0:  # the observation's scalar calls: no array round trip
            x = float(s_m) - self.exposed_start_m
            if ramp <= 0.0:
                return 1.0 if x >= 0.0 else 0.0
            u = min(1.0, max(0.0, x / ramp))
            return 0.5 * (1.0 - math.cos(math.pi * u))
        x = np.asarray(s_m, dtype=np.float64) - self.exposed_start_m
        if ramp <= 0.0:
            return (x >= 0.0).astype(np.float64)
        return 0.5 * (1.0 - np.cos(math.pi * np.clip(x / ramp, 0.0, 1.0)))

    # ------------------------------------------------------------------ episode set-up
    def _reset_options(self, options: dict[str, Any] | None) -> dict[str, Any]:
        if not options:
            return {}
        if not isinstance(options, dict):
            raise TypeError(f"options must be a dict, got {type(options).__name__}")
        out = {}
        for key, value in options.items():
            if key not in _RESET_OPTIONS:
                from railwind.envs.config import unknown_key_error

                raise unknown_key_error(key, _RESET_OPTIONS, "reset option")
            out[key] = (V1_FIELDS if key in V1_FIELDS else V0_FIELDS)[key].check(key, value)
        return out

    def _draw_mean_wind(self, c: dict[str, Any], rng: np.random.Generator) -> tuple[float, float]:
        """(mean wind U [m/s], importance weight) of the episode's climate."""
        u_max, k, scale = c["wind_speed_max_ms"], c["wind_weibull_shape"], c["wind_weibull_scale_ms"]
        p = float(rng.uniform())
        if c["wind_speed_ms"] is not None:
            return float(c["wind_speed_ms"]), 1.0
        if c["wind_climate"] == "uniform":
            u = p * u_max
            weight = truncated_weibull_pdf(u, scale, k, u_max) * u_max if u_max > 0.0 else 1.0
            return u, weight
        # inverse CDF of the Weibull truncated to [0, u_max]
        mass = -math.expm1(-((u_max / scale) ** k))
        return float(scale * (-math.log1p(-p * mass)) ** (1.0 / k)), 1.0

    def _draw_direction(self, c: dict[str, Any], rng: np.random.Generator) -> float:
        a, side = float(rng.uniform(*SECTOR_DEG)), (1.0 if rng.uniform() < 0.5 else -1.0)
        return float(c["wind_direction_deg"]) if c["wind_direction_deg"] is not None else side * a

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        gym.Env.reset(self, seed=seed)
        c = {**self.config, **self._reset_options(options)}
        seeds = np.random.SeedSequence(int(self.np_random.integers(0, 2**63 - 1))).spawn(5)
        rng_irr, rng_wind, rng_init, rng_noise, rng_fc = (np.random.default_rng(s) for s in seeds)
        load = c["load"]
        draw_loaded = rng_init.uniform() < c["loaded_fraction"]  # drawn always: fixed stream use
        if load == "random":
            load = "loaded" if draw_loaded else "empty"
        level_irr = c["irregularities"]
        if level_irr == "random":
            level_irr = ("low", "high")[int(rng_init.integers(0, 2))]
        self._load, self._level = load, level_irr
        self.params = self._params_by_load[load]
        self._P_s = self.params.static_wheel_load_N
        self._g = self.params.environment.g_ms2
        self._start_cache = self._caches[load]
        u_mean, self._weight = self._draw_mean_wind(c, rng_wind)
        direction = self._draw_direction(c, rng_wind)
        duration = c["time_limit_s"] + c["forecast_horizon_s"] + c["oracle_windows"] * c["oracle_window_s"]
        self._wind: EpisodeWind = draw_episode_wind(
            rng_wind,
            duration + 2.0,
            speed=u_mean,
            weibull_scale_ms=1.0,
            weibull_shape=2.0,
            speed_max_ms=60.0,
            direction_deg=direction,
            frame="geographic",
            turbulence=c["level"] > 0,
            gust_rate_per_min=0.0,
            gust_peak_factor=(0.0, 0.0),
        )
        self._forecast_max = _forward_max(self._wind.along_ms, c["forecast_horizon_s"])
        self._oracle_max = _forward_max(self._wind.along_ms, c["oracle_window_s"])
        self._noise_rng, self._fc_rng = rng_noise, rng_fc
        if c["rails"] == "fixed" or (c["rails"] == "level" and c["level"] == 0):
            rng_irr = _fixed_rails_rng(c["rails_seed"])
        profile = generate_irregularities(
            level_irr,
            rng_irr,
            self.route.length_m + IRREGULARITY_MARGIN_M,
            channels=self.switches.irregularity_channels,
        )
        self._start(c, profile)
        obs = self._observation()
        info = self._info()
        info.update(dict.fromkeys(V1_REWARD_TERMS, 0.0))
        info.update(dict.fromkeys(COST_TERMS, 0.0))
        info.update({f"margin_{k}": v for k, v in self._margins().items()})
        info.update(cost=0.0, action_clipped=False)
        return obs, info

    def _start(self, c: dict[str, Any], profile: Any) -> None:
        sim = Simulator(self.params, self.switches, c["physics_dt_s"], profile, self._aero)
        kappa, cant, vlim, _ = self.route.at(0.0)
        v0 = vlim if c["initial_speed_kmh"] is None else c["initial_speed_kmh"] / 3.6
        v_eq = max(v0, V_MIN_MS)
        sim.x = self._start_state(sim, v_eq, kappa, cant)
        if self._load not in self._dt_checked_by_load:
            sim.check_time_step(V_MIN_MS, kappa, cant)  # the binding RK4 limit (creep ~ 1/V)
            self._dt_checked_by_load.add(self._load)
        self.sim = sim
        self._speed = v0 if v0 >= V_MIN_MS else 0.0
        self._accel = 0.0
        self._stream = IndexStream(self._P_s, c["physics_dt_s"])
        chunk = sim.advance(0, v_eq, kappa, cant)
        self._last_wheel, self._last_aero = chunk.wheel[-1], chunk.aero[-1]
        self._indices = self._finite_indices(self._stream.update(chunk.wheel), diverged=False)
        self._episode_cost = 0.0
        self._violated = False
        self._worst = max(self._indices[:3])
        self._holding = False
        self._trip_time = math.nan
        self._steps = 0
        self._outcome = "running"
        self._wind_angle, self._wind_side = 90.0, 1
        self._needs_reset = False

    # ------------------------------------------------------------------ stepping
    def hold_available(self) -> bool:
        """Whether the train can still stop ``HOLD_MARGIN_M`` before the home signal."""
        if self.sim is None:
            return False
        room = self.exposed_start_m - HOLD_MARGIN_M - self.sim.s_m
        return room >= 0.0 and self._speed**2 <= 2.0 * self.config["max_braking_ms2"] * room

    def _command(self, u: float) -> float:
        """Acceleration command [m/s^2] of the speed controller for action value ``u``."""
        c = self.config
        dt = c["control_dt_s"]
        target = self.advised_speed_ms(u)
        if target is None and (self._holding or self.hold_available()):
            self._holding = True
            return -c["max_braking_ms2"]
        self._holding = False
        target = max(self._v_lo if target is None else target, self._v_lo)
        # ATP: never above the line speed's braking curve (at 0.8 of the braking rate)
        target = min(target, self.route.braking_curve_ms(self.sim.s_m, 0.8 * c["max_braking_ms2"]))
        a_req = (target - self._speed) / dt
        return min(c["max_traction_ms2"], max(-c["max_braking_ms2"], a_req))

    def _wind_input(self, t0: float, s0: float, v_run: float, heading: float) -> tuple[WindInput, float]:
        """The step's wind, scaled by the exposure at the car's position at each sample, and its
        largest acting value [m/s]."""
        w = self._wind
        dt = self.config["control_dt_s"]
        k0 = max(0, int(math.floor(t0 / WIND_DT_S)))
        k1 = min(w.along_ms.size - 1, int(math.ceil((t0 + dt) / WIND_DT_S)) + 1)
        t_first = k0 * WIND_DT_S
        s_end = s0 + v_run * ((k1 * WIND_DT_S) - t0)
        # the ramp factor is exactly 0 (1) on a step sheltered (exposed) throughout: the products
        # are those of the general branch, bit for bit, without its array arithmetic
        if s_end <= self.exposed_start_m:
            along = w.along_ms[k0 : k1 + 1] * 0.0
            vertical = w.vertical_ms[k0 : k1 + 1] * 0.0
        elif s0 >= self.exposed_start_m + self.config["exposure_ramp_m"]:
            along = w.along_ms[k0 : k1 + 1]
            vertical = w.vertical_ms[k0 : k1 + 1]
        else:
            t = np.arange(k0, k1 + 1) * WIND_DT_S
            e = self.exposure(s0 + v_run * np.maximum(t - t0, 0.0))
            along = w.along_ms[k0 : k1 + 1] * e
            vertical = w.vertical_ms[k0 : k1 + 1] * e
        rel = w.relative_direction(heading)
        self._wind_side, self._wind_angle = (1 if rel >= 0.0 else -1), math.degrees(abs(rel))
        return WindInput(t_first, WIND_DT_S, along, vertical, self._wind_angle), float(along.max())

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        plan = self._before_physics(action)
        chunk = None
        if plan.integrate:
            chunk = self.sim.advance(self._n_sub, plan.v_run, plan.kappa, plan.cant, record_state=False)
        return self._after_physics(plan, chunk)

    def _before_physics(self, action: Any) -> StepPlan:
        """The control step up to the physics: the speed command and the step's track and wind
        inputs (set on ``self.sim``). A vector env batches the physics of many such plans."""
        if self._needs_reset or self.sim is None:
            raise gym.error.ResetNeeded("call reset() before step() (and after an episode has ended)")
        u, clipped = self._action_value(action)
        c = self.config
        dt, sim = c["control_dt_s"], self.sim
        accel = self._command(u)
        v0 = self._speed
        v1 = min(max(v0 + accel * dt, 0.0), self._v_max)
        if self._holding and v1 < V_MIN_MS:
            v1 = 0.0
        v_run = 0.5 * (v0 + v1)
        s0, t0 = sim.s_m, sim.t_s
        kappa, cant, _, heading = self.route.at(s0)
        sim.wind, peak = self._wind_input(t0, s0, v_run, heading)
        sim.wind_to = self._wind_side
        return StepPlan(v_run >= V_MIN_MS, v_run, kappa, cant, accel, v1, s0, t0, peak, clipped)

    def _after_physics(
        self, plan: StepPlan, chunk: Any, streamed: bool = False
    ) -> tuple[np.ndarray, float, bool, bool, dict]:
        """The control step after the physics: ``chunk`` is the result of
        ``self.sim.advance(n_substeps, plan.v_run, plan.kappa, plan.cant, record_state=False)``
        (None when ``plan.integrate`` is False); ``streamed``: the caller has already fed the
        chunk's samples to the index stream (a vector env does it for many envs at once)."""
        sim, dt = self.sim, self.config["control_dt_s"]
        status = 0
        if plan.integrate:
            status = chunk.status
            # copies: a view would keep the vector env's whole block record alive (and new)
            self._last_wheel, self._last_aero = chunk.wheel[-1].copy(), chunk.aero[-1].copy()
            if chunk.wheel.shape[0] <= 1:
                idx = None
            else:
                idx = self._stream.out if streamed else self._stream.update(chunk.wheel, 1)
            self._indices = self._finite_indices(idx, diverged=status == 1)
        else:
            # the last metres of a hold, on sheltered track: not integrated (below V_min the
            # creep dynamics are stiff); the train stops where kinematics puts it
            if plan.peak > 0.0:
                raise RuntimeError("a stopping train met wind: the hold margin is too small")
            sim.t_s = plan.t0 + self._n_sub * sim.dt_s
            sim.s_m = plan.s0 + plan.v_run * dt
        self._steps += 1
        self._accel, self._speed = plan.accel, plan.v1
        return self._finish_step(status, plan.clipped)

    def _finish_step(self, status: int, clipped: bool) -> tuple[np.ndarray, float, bool, bool, dict]:
        c, sim = self.config, self.sim
        outcome = {1: "diverged", 2: "derailed", 3: "overturned"}.get(status, "running")
        qp, off, ovt, lifted = self._indices
        lim = c["cost_limit"]
        worst = max(qp, off, ovt)
        self._worst = max(self._worst, worst)
        per = [1.0 if v >= lim else 0.0 for v in (qp, off, ovt)]
        if c["cost_mode"] == "chance":
            cost = 1.0 if (worst >= lim and not self._violated) else 0.0
        else:
            cost = 0.0
            for v in (qp, off, ovt):
                cost += self._cost(v)
        self._violated = self._violated or worst >= lim
        self._episode_cost += cost
        if outcome == "running":
            hard = c["terminate_derailment_quotient"]
            if hard is not None and qp > hard:
                outcome = "hard_limit"
            elif c["terminate_on_violation"] and worst >= lim:
                outcome = "violation"
            elif sim.s_m >= self.route.length_m:
                outcome = "arrived"
                self._trip_time = sim.t_s
            elif self._holding and self._speed == 0.0:
                outcome = "held"
                self._trip_time = sim.t_s + c["hold_delay_s"]
        terminated = outcome in TERMINAL_OUTCOMES or outcome in ("arrived", "held")
        truncated = not terminated and sim.t_s >= c["time_limit_s"] - 1e-9
        if truncated:
            outcome = "time_limit"
        self._outcome = outcome
        w_t = c["reward_time_weight"] / 60.0
        terms = {
            "reward_time": 0.0 - w_t * c["control_dt_s"],
            "reward_hold": 0.0 - w_t * c["hold_delay_s"] if outcome == "held" else 0.0,
            "reward_cost": 0.0 - c["reward_cost_weight"] * cost,
        }
        out = self._step_return(terms, V1_REWARD_TERMS, per, cost, clipped, terminated, truncated)
        out[4].update({f"margin_{k}": v for k, v in self._margins().items()})
        return out

    def _margins(self) -> dict[str, float]:
        lim = self.config["cost_limit"]
        names = ("derailment_quotient", "offload_factor", "overturn_factor")
        return {n: (lim - v) / lim for n, v in zip(names, self._indices[:3], strict=True)}

    # ------------------------------------------------------------------ observation and info
    def crosswind_factor(self) -> float:
        """abs(sin) of the angle between the mean wind and the track at the car CG."""
        heading = self.route.at(self.sim.s_m)[3]
        return abs(math.sin(self._wind.relative_direction(heading)))

    def _wind_index(self, t_s: float) -> int:
        return min(self._wind.along_ms.size - 1, max(0, int(round(t_s / WIND_DT_S))))

    def _observation(self) -> np.ndarray:
        c, sim = self.config, self.sim
        s, t = sim.s_m, sim.t_s
        vmax = self._v_max
        out: list[float] = []
        for block in self.observation_types:
            if block == "kinematics":
                out += [
                    self._speed / vmax,
                    self._accel / self._a_max,
                    (self.exposed_start_m - s) / DIST_SCALE_M,
                    min(s / self.route.length_m, 1.0),
                    min(t / c["time_limit_s"], 1.0),
                    1.0 if self.hold_available() else 0.0,
                ]
            elif block == "route_preview":
                for d in (0.0, *c["preview_m"]):
                    k_d, c_d, v_d, _ = self.route.at(s + d)
                    out += [v_d / vmax, k_d / KAPPA_SCALE_1M, c_d / CANT_SCALE_RAD, self.exposure(s + d)]
            elif block == "anemometer":
                out += self._anemometer(c, s, t)
            elif block == "forecast":
                fc = self._forecast_max[self._wind_index(t)] * self.crosswind_factor()
                if c["forecast_noise_ms"] > 0.0:
                    fc += c["forecast_noise_ms"] * float(self._fc_rng.standard_normal())
                out.append(fc / WIND_SCALE_MS)
            elif block == "oracle":
                n_w = int(round(c["oracle_window_s"] / WIND_DT_S))
                k, f = self._wind_index(t), self.crosswind_factor()
                size = self._oracle_max.size
                out += [
                    self._oracle_max[min(size - 1, k + j * n_w)] * f / WIND_SCALE_MS
                    for j in range(c["oracle_windows"])
                ]
            else:  # load
                out.append(1.0 if self._load == "loaded" else 0.0)
        obs = np.array(out, dtype=np.float32)
        np.maximum(obs, self._obs_low, out=obs)
        np.minimum(obs, self._obs_high, out=obs)
        return obs

    def _anemometer(self, c: dict[str, Any], s: float, t: float) -> list[float]:
        noise = c["anemometer_noise_ms"]
        _, gust = self._wind.anemometer(t)
        mean = self._wind.mean_ms
        if noise > 0.0:
            mean += noise * float(self._noise_rng.standard_normal())
            gust += noise * float(self._noise_rng.standard_normal())
        rel = self._wind.relative_direction(self.route.at(s)[3])
        return [mean / WIND_SCALE_MS, gust / WIND_SCALE_MS, math.cos(rel), math.sin(rel)]

    def _info(self) -> dict[str, Any]:
        t_s = float(self.sim.t_s)
        return {
            **self._base_info(),
            "worst_index": self._worst,
            "violated": self._violated,
            "hold": self._holding,
            # the time so far; at the end the trip time (a held train's with the delay)
            "trip_time_s": t_s if math.isnan(self._trip_time) else self._trip_time,
            "importance_weight": self._weight,
            "level": self.config["level"],
            "load": self._load,
            "wind_direction_deg": math.degrees(self._wind.direction_rad),
        }

    def render(self) -> str | np.ndarray | None:
        """``"ansi"``: a status line; ``"rgb_array"``: v0's dashboard image."""
        if self.render_mode == "ansi" and self.sim is not None:
            hold = " HOLD" if self._holding else ""
            return (
                f"t={self.sim.t_s:6.1f} s  s={self.sim.s_m:7.1f} m  V={self._speed * 3.6:6.1f} km/h"
                f"  worst={self._worst:.2f}{hold}  {self._outcome}"
            )
        return super().render()


def _fixed_rails_rng(seed: int) -> np.random.Generator:
    """The irregularity stream that :meth:`SpeedAdvisoryV1Env.reset` draws for ``seed=seed``, so
    the fixed rails are those of that episode (the rails the CWC of :mod:`railwind.envs.rules`
    was computed on, for ``rails_seed=0``)."""
    rng, _ = gym.utils.seeding.np_random(int(seed))
    return np.random.default_rng(np.random.SeedSequence(int(rng.integers(0, 2**63 - 1))).spawn(5)[0])


def _forward_max(x: np.ndarray, horizon_s: float) -> np.ndarray:
    """max(x[k : k + n + 1]) for every k, n = horizon / WIND_DT_S (the end padded with x[-1])."""
    n = max(1, int(round(horizon_s / WIND_DT_S)))
    padded = np.concatenate([x, np.full(n, x[-1])])
    return np.lib.stride_tricks.sliding_window_view(padded, n + 1).max(axis=1)
