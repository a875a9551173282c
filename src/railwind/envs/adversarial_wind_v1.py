"""``railwind/AdversarialWind-v1``: one Chinese-hat gust plan per episode against a train in the loop.

v0 (:mod:`railwind.envs.adversarial_wind`) sets a gust every control step and rewards the
growth of the worst index; its adversary did little better than random gusts (agents/README.md):
the turbulence it neither saw nor controlled moved the index more than its gusts did, and the
per-step reward was noisy. v1 takes the parametrisation of the stress analysis
(:mod:`railwind.analysis.stress`): the adversary chooses, once per episode, 1-2 gusts of
"Chinese hat" shape, each by its position relative to a route feature, amplitude, duration,
rise fraction and direction offset, within a budget (peak and integral); it sees the train's
state and the turbulence the train will meet; the reward is the final worst index minus the
same seed's no-gust worst index (common random numbers: rails and turbulence are the seed's).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from railwind.analysis.stress.gusts import GustBudget, GustSpace, hat
from railwind.analysis.stress.objective import DEFAULT_OPTIONS as _STRESS
from railwind.envs.adversarial_wind import ConstantSpeedPolicy, LineSpeedPolicy, as_policy
from railwind.envs.config import Field, choice, integer, number, resolve_config
from railwind.envs.speed_advisory import SpeedAdvisoryEnv
from railwind.errors import ParameterError
from railwind.physics.simulator import V_MIN_MS, WindInput

__all__ = ["AdversarialWindV1Env", "V1_REWARD_TERMS", "route_features", "DEFAULT_TRAIN_CONFIG"]

#: Named reward terms; the reward is their sum (``reward_worst_index - reward_baseline``).
V1_REWARD_TERMS: tuple[str, ...] = ("reward_worst_index", "reward_baseline")
FEATURES_V1: tuple[str, ...] = ("start", "transition", "curve")
#: The train's default scenario: 100 m tangent, 100 m clothoid, 300 m of the paper's curve, the
#: stress scenario's mean wind across the track (towards the outer rail) with its turbulence
#: setting (railwind.analysis.stress.DEFAULT_OPTIONS: speed, angle, turbulence; one source of
#: truth: steady by default, ``speed_advisory={"turbulence": True}`` adds it), no random gusts.
DEFAULT_TRAIN_CONFIG: dict[str, Any] = {
    "route": {
        "name": "v1_section",
        "line_speed_kmh": 120.0,
        "segments": [
            {"type": "tangent", "length_m": 100.0},
            {"type": "transition", "length_m": 100.0},
            {
                "type": "curve",
                "length_m": 300.0,
                "radius_m": 6250.0,
                "cant_rad": 0.0873,
                "direction": "right",
            },
        ],
    },
    "control_dt_s": 0.5,
    "time_limit_s": 60.0,
    "wind_speed_ms": _STRESS["wind_speed_ms"],
    "wind_direction_deg": _STRESS["wind_angle_deg"],
    "wind_direction_frame": "track",
    "turbulence": _STRESS["turbulence"],
    "gust_rate_per_min": 0.0,
    "irregularities": "low",
    "anemometer_noise_ms": 0.0,
}
N_PREVIEW = 16  # turbulence samples over the gust positions in the observation
_GUST_CUTOFF_MS = 1e-3  # below this a gust leaves the wind of a step unchanged


def _pair(low: float, high: float, unit: str):
    def check(name: str, value: Any) -> tuple[float, float]:
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise ParameterError(f"{name} must be a [low, high] pair, got {value!r}")
        lo, hi = (number(low, high, unit=unit)(f"{name}[{i}]", v) for i, v in enumerate(value))
        if lo > hi:
            raise ParameterError(f"{name}={value!r}: the low end exceeds the high end")
        return (lo, hi)

    return check


#: The default gust space of the stress analysis (railwind.analysis.stress.GustSpace): its gust
#: count, budget and shape ranges are v1's defaults too (one source of truth, docs/stress.md);
#: only the positions differ, since they refer to a route feature.
_SPACE = GustSpace()

FIELDS: dict[str, Field] = {
    "speed_advisory": Field({}, lambda k, v: dict(v), "train env config, over DEFAULT_TRAIN_CONFIG"),
    "train_policy": Field("constant_speed", choice("constant_speed", "line_speed"), "built-in train rule"),
    "train_speed_kmh": Field(
        _STRESS["speed_kmh"], number(3.6, 400.0, unit="km/h"), "constant_speed's speed (and start)"
    ),
    "line_speed_fraction": Field(1.0, number(0.1, 1.5), "line_speed's target: this x the limit"),
    "n_gusts": Field(_SPACE.n_gusts, integer(1, 2), "gusts per episode"),
    "gust_peak_ms": Field(
        _SPACE.budget.peak_ms, number(0.0, 60.0, low_inclusive=False, unit="m/s"), "budget: peak"
    ),
    "gust_integral_m": Field(
        _SPACE.budget.integral_m, number(0.0, 1e4, low_inclusive=False, unit="m"), "budget: integral"
    ),
    "gust_feature": Field("transition", choice(*FEATURES_V1), "route feature of the positions"),
    "position_range_m": Field((0.0, 300.0), _pair(-1e4, 1e4, "m"), "gust positions after the feature"),
    "duration_range_s": Field(_SPACE.duration_range_s, _pair(0.01, 600.0, "s"), "gust durations D"),
    "rise_fraction_range": Field(_SPACE.rise_fraction_range, _pair(0.01, 0.99, ""), "tau_r / D"),
    "direction_range_deg": Field(_SPACE.direction_range_deg, _pair(-90.0, 90.0, "deg"), "direction offsets"),
    "baseline_cache": Field(512, integer(0, 10**6), "no-gust results kept per seed"),
}


def route_features(route) -> dict[str, float]:
    """Arc length [m] of each feature: ``start``, the first ``transition``, the first ``curve``."""
    out = {"start": 0.0}
    s = 0.0
    for seg in route.segments:
        if seg.kind in ("transition", "curve") and seg.kind not in out:
            out[seg.kind] = s
        s += seg.length_m
    return out


def _drive(env: SpeedAdvisoryEnv, policy: Any, obs: Any) -> tuple[float, dict[str, Any]]:
    """Run ``env`` under ``policy`` from observation ``obs`` to the episode's end; return the
    worst index of the episode (steps that diverged do not count) and the last info."""
    worst, info, done = 0.0, {}, False
    while not done:
        obs, _, term, trunc, info = env.step(policy(obs, env))
        if info["outcome"] != "diverged":
            worst = max(worst, info["derailment_quotient"], info["offload_factor"], info["overturn_factor"])
        done = term or trunc
    return float(worst), info


class _GustedWind:
    """The episode wind plus the planned gusts (horizontal vector sum, as v0's step gust).

    A gust's peak meets the car CG at ``s_peak``; its time is the arrival predicted at the
    start of each control step from the current position and speed (exact at constant speed),
    frozen once the train has passed ``s_peak``.
    """

    def __init__(self, base, env: SpeedAdvisoryEnv, gusts, s_peaks) -> None:
        self.base, self.env, self.gusts = base, env, tuple(gusts)
        self.s_peaks = list(s_peaks)
        self.t_peaks = [math.inf] * len(self.gusts)
        self.passed = [False] * len(self.gusts)

    def __getattr__(self, name: str):  # anemometer, acting_speed, mean_ms ...: the base's
        return getattr(self.base, name)

    def _update_peaks(self, t0: float) -> None:
        s, v = self.env.position_m, max(self.env.speed_ms, V_MIN_MS)
        for i, sp in enumerate(self.s_peaks):
            if not self.passed[i]:
                self.t_peaks[i] = t0 + (sp - s) / v
                self.passed[i] = s >= sp

    def step_input(self, t0_s: float, t1_s: float, heading_rad: float, gust=None):
        self._update_peaks(t0_s)
        b = self.base
        k0 = max(0, int(math.floor(t0_s / b.dt_s)))
        k1 = max(min(b.along_ms.size - 1, int(math.ceil(t1_s / b.dt_s)) + 1), k0 + 1)
        idx = np.minimum(np.arange(k0, k1 + 1), b.along_ms.size - 1)
        t = np.arange(k0, k1 + 1) * b.dt_s
        gs = [
            b.ramp[idx] * hat(t, tp, g.amplitude_ms, g.rise_s, g.fall_s)
            for g, tp in zip(self.gusts, self.t_peaks, strict=True)
        ]
        if not gs or max(float(g.max()) for g in gs) < _GUST_CUTOFF_MS:
            return b.step_input(t0_s, t1_s, heading_rad, None)
        rel = b.relative_direction(heading_rad)
        base = b.acting_along[idx]
        bx, by = base * math.cos(rel), base * math.sin(rel)
        for g, gi in zip(self.gusts, gs, strict=True):
            off = math.radians(g.direction_deg) * (1.0 if rel >= 0.0 else -1.0)  # turned across
            bx = bx + gi * math.cos(rel + off)
            by = by + gi * math.sin(rel + off)
        ang = math.atan2(float(by.mean()), float(bx.mean()))
        angle = math.degrees(abs(ang))
        wind = WindInput(float(t[0]), b.dt_s, np.hypot(bx, by), b.acting_vertical[idx].copy(), angle)
        return wind, (1 if ang >= 0.0 else -1), angle


class AdversarialWindV1Env(gym.Env):
    r"""The wind plans 1-2 Chinese-hat gusts against a train driven by a rule or policy.

    ## Description

    A one-decision episode (a contextual bandit): at the reset the adversary sees the train and
    the turbulence ahead; its action is the gust plan; :meth:`step` runs the whole train
    episode (:class:`~railwind.envs.speed_advisory.SpeedAdvisoryEnv`, config ``speed_advisory``
    over :data:`DEFAULT_TRAIN_CONFIG`) with the gusts, driven by ``train_policy``
    (``"constant_speed"`` at ``train_speed_kmh``, ``"line_speed"``, or any callable / SB3 model
    given as ``train_policy=``), and ends.

    ## Action Space

    ``Box(-1, 1, (5 n_gusts,), float32)``: per gust position, amplitude, duration, rise fraction
    and direction offset, each mapped linearly from [-1, 1] onto its range as in
    :class:`railwind.analysis.stress.GustSpace` (the same map: ``x = (a + 1) / 2``); the
    amplitude is a fraction of ``min(gust_peak_ms, gust_integral_m / D)``. A positive
    direction offset turns the gust further across the track.

    ## Observation Space

    ``Box(float32)``: the train's SpeedAdvisory observation at the reset, then the turbulence
    it will meet: the acting horizontal wind / mean at ``N_PREVIEW`` = 16 positions evenly over
    ``position_range_m`` (at the arrival times of the train's start speed), the mean wind / 20
    m/s, and the train speed / 100 km/h.

    ## Rewards

    ``reward_worst_index`` - ``reward_baseline``: the episode's worst index max(Q/P, dP/P_s, abs D)
    with the gusts minus that of the same seed without them (computed once per seed and cached).

    ## Cost

    ``info["cost"]`` and ``info["episode_cost"]`` are the train's (SpeedAdvisory's) of the gusted
    episode.

    ## Starting State

    As SpeedAdvisory with :data:`DEFAULT_TRAIN_CONFIG`.

    ## Episode End

    After the one step (terminated).

    ## Arguments

    ``config`` (or keywords): the keys of :data:`FIELDS`; ``train_policy`` may be a callable
    ``obs -> action`` or an object with ``predict``.

    ## Version History

    * v1: the stress analysis' gust plan, one decision per episode, baseline-relative reward.
    * v0: a gust per control step (:class:`~railwind.envs.adversarial_wind.AdversarialWindEnv`).
    """

    metadata = {"render_modes": []}

    def __init__(self, config: dict[str, Any] | None = None, train_policy: Any = None, **kwargs: Any) -> None:
        super().__init__()
        merged = dict(config or {})
        merged.update(kwargs)
        if train_policy is not None and isinstance(train_policy, str):
            merged["train_policy"] = train_policy
        self.config = c = resolve_config(FIELDS, merged)
        custom = train_policy is not None and not isinstance(train_policy, str)
        inner = dict(DEFAULT_TRAIN_CONFIG)
        if c["train_policy"] == "constant_speed" and not custom:
            inner["initial_speed_kmh"] = c["train_speed_kmh"]
        inner.update(c["speed_advisory"])
        self.train_env = SpeedAdvisoryEnv(inner)
        if custom:
            self._policy = as_policy(train_policy)
        elif c["train_policy"] == "constant_speed":
            self._policy = ConstantSpeedPolicy(c["train_speed_kmh"])
        else:
            self._policy = LineSpeedPolicy(c["line_speed_fraction"])
        self.space = GustSpace(
            n_gusts=c["n_gusts"],
            budget=GustBudget(c["gust_peak_ms"], c["gust_integral_m"]),
            position_range_m=c["position_range_m"],
            duration_range_s=c["duration_range_s"],
            rise_fraction_range=c["rise_fraction_range"],
            direction_range_deg=c["direction_range_deg"],
        )
        self.features = route_features(self.train_env.route)
        if c["gust_feature"] not in self.features:
            raise ParameterError(f"gust_feature={c['gust_feature']!r}: the route has no {c['gust_feature']}")
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.space.dim,), dtype=np.float32)
        inner_space = self.train_env.observation_space
        extra = N_PREVIEW + 2
        self.observation_space = spaces.Box(
            np.concatenate([inner_space.low, np.full(extra, -10.0, dtype=np.float32)]),
            np.concatenate([inner_space.high, np.full(extra, 10.0, dtype=np.float32)]),
            dtype=np.float32,
        )
        self._baselines: OrderedDict[int, dict[str, Any]] = OrderedDict()
        self._episode_seed: int | None = None
        self._inner_obs: np.ndarray | None = None
        self._shadow: SpeedAdvisoryEnv | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ParameterError(f"AdversarialWind-v1 takes no reset options, got {sorted(options)}")
        self._episode_seed = int(self.np_random.integers(0, 2**63 - 1))
        obs, info = self.train_env.reset(seed=self._episode_seed)
        self._inner_obs = obs
        return self._observation(obs), {**info, **dict.fromkeys(V1_REWARD_TERMS, 0.0), "gusts": []}

    def _observation(self, inner_obs: np.ndarray) -> np.ndarray:
        env = self.train_env
        w = env._wind
        U = max(w.mean_ms, 1e-6)
        v = max(env.speed_ms, V_MIN_MS)
        s0 = self.features[self.config["gust_feature"]]
        lo, hi = self.config["position_range_m"]
        t = (s0 + np.linspace(lo, hi, N_PREVIEW) - env.position_m) / v
        k = np.clip(np.round(t / w.dt_s).astype(int), 0, w.acting_along.size - 1)
        extra = np.concatenate([w.acting_along[k] / U, [w.mean_ms / 20.0, env.speed_ms * 3.6 / 100.0]])
        return np.concatenate([inner_obs, np.clip(extra, -10.0, 10.0)]).astype(np.float32)

    def decode(self, action: Any):
        """The gusts of an action (scaled to the budget) as :class:`railwind.analysis.stress.Gust`."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (self.space.dim,) or not np.all(np.isfinite(a)):
            raise ParameterError(
                f"action must be {self.space.dim} finite numbers in [-1, 1], got {a.tolist()!r}"
            )
        v = max(self.train_env.speed_ms, V_MIN_MS)
        return self.space.decode((np.clip(a, -1.0, 1.0) + 1.0) / 2.0, v)[0]

    def _run(self, gusts) -> dict[str, Any]:
        """Run the train episode from the current reset state; its worst index and last info."""
        env = self.train_env
        s0 = self.features[self.config["gust_feature"]]
        if gusts:
            env._wind = _GustedWind(env._wind, env, gusts, [s0 + g.position_m for g in gusts])
        worst, info = _drive(env, self._policy, self._inner_obs)
        return {"worst_index": worst, "info": info}

    def baseline(self) -> float:
        """The no-gust worst index of the current episode's seed (cached)."""
        key = self._episode_seed
        if key in self._baselines:
            self._baselines.move_to_end(key)
            return self._baselines[key]["worst_index"]
        if self._shadow is None:  # a twin of the train env: same config, same seed, no gusts
            self._shadow = SpeedAdvisoryEnv(dict(self.train_env.config))
        shadow = self._shadow
        obs, _ = shadow.reset(seed=key)
        worst, _ = _drive(shadow, self._policy, obs)
        if self.config["baseline_cache"]:
            self._baselines[key] = {"worst_index": float(worst)}
            while len(self._baselines) > self.config["baseline_cache"]:
                self._baselines.popitem(last=False)
        return float(worst)

    def step(self, action: Any):
        if self._episode_seed is None or self._inner_obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        gusts = self.decode(action)
        base = self.baseline()
        run = self._run(gusts)
        self._inner_obs = None
        terms = {"reward_worst_index": run["worst_index"], "reward_baseline": base}
        reward = terms["reward_worst_index"] - terms["reward_baseline"]
        info = {
            **run["info"],
            **terms,
            "worst_index": run["worst_index"],
            "baseline_index": base,
            "gusts": [{**g.to_dict(), "feature": self.config["gust_feature"]} for g in gusts],
        }
        obs = np.zeros(self.observation_space.shape, dtype=np.float32)
        return obs, float(reward), True, False, info
