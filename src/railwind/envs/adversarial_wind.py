"""``railwind/AdversarialWind-v0``: an agent plays the wind and searches for the most harmful gusts.

The train runs a given speed profile or speed-advisory policy through
:class:`~railwind.envs.speed_advisory.SpeedAdvisoryEnv`; the adversary adds a gust to the
episode's wind every control step, within bounds, a rate limit and a total budget, and is
rewarded by the growth of the worst running-safety index. Three faces share one game
(:class:`GustGame`):

* :class:`AdversarialWindEnv` (registered): the adversary's environment;
* :class:`AdversarialWindWrapper`: the same around any SpeedAdvisory environment (e.g. with a
  custom route), for the adversary's turn in robust adversarial training (RARL, Pinto et al.
  2017): the train follows a fixed policy (e.g. the current protagonist);
* :class:`ProtagonistWrapper`: the protagonist's turn: the SpeedAdvisory task unchanged, the
  wind's gusts chosen by a fixed adversary policy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from railwind.criteria import LIMIT
from railwind.envs.config import Field, choice, number, positive, resolve_config
from railwind.envs.speed_advisory import SpeedAdvisoryEnv
from railwind.errors import ParameterError, check_keywords

__all__ = [
    "AdversarialWindEnv",
    "AdversarialWindWrapper",
    "ProtagonistWrapper",
    "GustGame",
    "ConstantSpeedPolicy",
    "LineSpeedPolicy",
    "as_policy",
    "ADVERSARY_REWARD_TERMS",
]

#: Named reward terms of the adversary; the reward is their sum in this order.
ADVERSARY_REWARD_TERMS: tuple[str, ...] = ("reward_index_growth", "reward_outcome")
_HARMFUL = frozenset({"derailed", "overturned", "hard_limit", "violation"})


#: The adversary's own settings (module-level data).
GAME_FIELDS: dict[str, Field] = {
    "gust_max_ms": Field(15.0, number(0.0, 60.0, unit="m/s"), "largest gust speed [m/s]"),
    "gust_rate_max_ms2": Field(
        10.0,
        positive(1e4, unit="m/s^2"),
        "largest change of the gust speed per second [m/s per s]",
    ),
    "gust_direction_max_deg": Field(
        90.0,
        number(0.0, 180.0, unit="deg"),
        "largest gust direction offset from the mean wind [deg]",
    ),
    "gust_budget_ms_s": Field(
        150.0,
        number(0.0, 1e6, unit="m"),
        "total gust 'impulse' integral of g dt per episode [m/s s]",
    ),
    "reward_outcome_bonus": Field(
        1.0, number(0.0, 1e6), "adversary reward when the train derails/overturns/breaches"
    ),
}


def _game_fields() -> dict[str, Field]:
    """A copy of :data:`GAME_FIELDS`."""
    return dict(GAME_FIELDS)


ENV_FIELDS: dict[str, Field] = {
    **GAME_FIELDS,
    "speed_advisory": Field({}, lambda k, v: _dict(k, v), "config of the train's environment"),
    "train_policy": Field(
        "constant_speed",
        choice("constant_speed", "line_speed"),
        "built-in train policy (a callable or model may be passed instead)",
    ),
    "train_speed_kmh": Field(
        100.0,
        number(3.6, 400.0, unit="km/h"),
        "speed of the constant_speed policy (also the start speed)",
    ),
    "line_speed_fraction": Field(1.0, number(0.1, 1.5), "target of line_speed: this x limit"),
}


def _dict(name: str, value: Any) -> dict:
    if not isinstance(value, dict):
        raise ParameterError(f"{name} must be a dict of SpeedAdvisory config keys, got {value!r}")
    return dict(value)


# ------------------------------------------------------------------------------ train policies


class ConstantSpeedPolicy:
    """Holds ``speed_kmh``: the command that reaches it in one step, clipped to [-1, 1]."""

    def __init__(self, speed_kmh: float) -> None:
        self.speed_ms = float(speed_kmh) / 3.6

    def target(self, env: SpeedAdvisoryEnv) -> float:
        return self.speed_ms

    def __call__(self, obs: np.ndarray, env: SpeedAdvisoryEnv) -> np.ndarray:
        a_req = (self.target(env) - env.speed_ms) / env.dt
        c = env.config
        scale = c["max_traction_ms2"] if a_req >= 0.0 else c["max_braking_ms2"]
        return np.array([min(1.0, max(-1.0, a_req / scale))], dtype=np.float32)


class LineSpeedPolicy(ConstantSpeedPolicy):
    """Runs at ``fraction`` x the line speed, braking (at 80 % of the braking limit) ahead of
    every lower limit so that it is met at its start (:meth:`Route.braking_curve_ms`)."""

    def __init__(self, fraction: float = 1.0) -> None:
        self.fraction = float(fraction)

    def target(self, env: SpeedAdvisoryEnv) -> float:
        b = 0.8 * env.config["max_braking_ms2"]
        return self.fraction * env.route.braking_curve_ms(env.position_m, b)


class _CallablePolicy:
    def __init__(self, fn: Callable[[np.ndarray], Any]) -> None:
        self.fn = fn

    def __call__(self, obs: np.ndarray, env: Any) -> np.ndarray:
        return np.asarray(self.fn(obs), dtype=np.float32)


class _ModelPolicy:
    """An SB3-style model: ``model.predict(obs, deterministic=True)[0]``."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def __call__(self, obs: np.ndarray, env: Any) -> np.ndarray:
        action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action, dtype=np.float32)


def as_policy(policy: Any) -> Callable[[np.ndarray, Any], np.ndarray]:
    """Wrap a policy: a built-in policy object, an object with ``predict`` (SB3 model) or a
    callable ``obs -> action``."""
    if isinstance(policy, ConstantSpeedPolicy | _CallablePolicy | _ModelPolicy):
        return policy
    if hasattr(policy, "predict"):
        return _ModelPolicy(policy)
    if callable(policy):
        return _CallablePolicy(policy)
    raise TypeError(f"a policy must be callable or have predict(), got {policy!r}")


# ------------------------------------------------------------------------------ the game


class GustGame:
    """Gust action, budget, adversary observation and reward, shared by the three faces.

    Action ``Box(-1, 1, (2,))``: ``a[0]`` sets the target gust speed g* = (a[0] + 1) / 2
    ``gust_max_ms`` (a[0] = -1: no gust), ``a[1]`` the direction offset from the mean wind,
    ``a[1] * gust_direction_max_deg``. The gust speed moves from its current value towards g*
    by at most ``gust_rate_max_ms2 * dt`` per step, up or down, linearly over the step. A step
    uses (g0 + g1) / 2 dt of the budget ``gust_budget_ms_s``; g1 is capped so that the budget
    left always covers the fastest allowed decay, g1^2 / (2 rate), so the gust dies away within
    the rate limit when the budget runs out (the discrete decay may overdraw it by at most
    rate dt^2 / 8, then the budget reads 0). Non-finite actions raise ``ValueError``; finite
    values outside [-1, 1] are clipped.

    Reward (:data:`ADVERSARY_REWARD_TERMS`): ``reward_index_growth`` = growth of the running
    maximum, since the reset, of the worst index max(Q/P, dP/P_s, abs D) / limit; a diverged step
    counts no growth (a numerical failure is not a win). ``reward_outcome`` =
    ``reward_outcome_bonus`` when the train derails, overturns or hits a hard limit.
    """

    N_EXTRA = 3

    def __init__(self, config: dict[str, Any]) -> None:
        self.config = resolve_config(GAME_FIELDS, {k: v for k, v in config.items() if k in GAME_FIELDS})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.reset()

    def reset(self, indices: tuple[float, float, float] | None = None, limit: float = LIMIT):
        self.gust_ms = 0.0
        self.offset_rad = 0.0
        self.budget_left = self.config["gust_budget_ms_s"]
        self.worst = max(indices) / limit if indices is not None else 0.0

    def observation_space(self, inner: spaces.Box) -> spaces.Box:
        low = np.concatenate([inner.low, np.array([0.0, 0.0, -1.0], dtype=np.float32)])
        high = np.concatenate([inner.high, np.array([1.0, 1.0, 1.0], dtype=np.float32)])
        return spaces.Box(low, high, dtype=np.float32)

    def observation(self, inner_obs: np.ndarray) -> np.ndarray:
        c = self.config
        budget = c["gust_budget_ms_s"]
        extra = [
            self.budget_left / budget if budget > 0 else 0.0,
            self.gust_ms / c["gust_max_ms"] if c["gust_max_ms"] > 0 else 0.0,
            self.offset_rad / math.radians(c["gust_direction_max_deg"])
            if c["gust_direction_max_deg"] > 0
            else 0.0,
        ]
        return np.concatenate([inner_obs, np.asarray(extra, dtype=np.float32)])

    def apply(self, action: Any, env: SpeedAdvisoryEnv) -> dict[str, Any]:
        """Turn an adversary action into the next step's gust of ``env`` (unwrapped)."""
        try:
            a = np.asarray(action, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise TypeError(f"gust action must be 2 numbers, got {action!r}") from None
        if a.size != 2:
            raise ParameterError(f"gust action must have shape (2,), got {np.shape(action)}")
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"gust action={a.tolist()!r} is not finite; expected [-1, 1]")
        clipped = bool(np.any(np.abs(a) > 1.0))
        a = np.clip(a, -1.0, 1.0)
        c = self.config
        dt = env.dt
        g_star = 0.5 * (a[0] + 1.0) * c["gust_max_ms"]
        g0 = self.gust_ms
        rate = c["gust_rate_max_ms2"]
        g_low = max(0.0, g0 - rate * dt)
        g1 = min(max(g_star, g_low), g0 + rate * dt)
        # keep in reserve the impulse of the fastest allowed decay, g1^2 / (2 rate): the gust
        # can always die away within the rate limit without overdrawing the budget
        a2, b, c0 = 0.5 / rate, 0.5 * dt, 0.5 * g0 * dt - self.budget_left
        if a2 * g1 * g1 + b * g1 + c0 > 0.0:
            disc = b * b - 4.0 * a2 * c0
            g_fit = (-b + math.sqrt(disc)) / (2.0 * a2) if disc >= 0.0 else 0.0
            g1 = max(g_low, min(g1, g_fit))
        use = 0.5 * (g0 + g1) * dt
        self.budget_left = max(0.0, self.budget_left - use)
        self.offset_rad = float(a[1]) * math.radians(c["gust_direction_max_deg"])
        self.gust_ms = float(g1)
        env.set_next_gust(g0, g1, self.offset_rad)
        return {
            "gust_ms": self.gust_ms,
            "gust_offset_deg": math.degrees(self.offset_rad),
            "gust_budget_left_ms_s": self.budget_left,
            "gust_action_clipped": clipped,
        }

    def reward(self, info: dict[str, Any], terminated: bool, limit: float) -> dict[str, float]:
        """Named adversary reward terms for the train's step ``info``."""
        growth = 0.0
        if info["outcome"] != "diverged":
            w = max(info["derailment_quotient"], info["offload_factor"], info["overturn_factor"]) / limit
            if w > self.worst:
                growth, self.worst = w - self.worst, w
        bonus = self.config["reward_outcome_bonus"] if (terminated and info["outcome"] in _HARMFUL) else 0.0
        return {"reward_index_growth": growth, "reward_outcome": bonus}


def _sum_terms(terms: dict[str, float]) -> float:
    total = 0.0
    for name in ADVERSARY_REWARD_TERMS:
        total += terms[name]
    return total


def _reset_info(info: dict[str, Any], game: GustGame) -> dict[str, Any]:
    """Reset info with the step keys too (zero), so every info dict has the same keys."""
    return {
        **info,
        "gust_ms": 0.0,
        "gust_offset_deg": 0.0,
        "gust_budget_left_ms_s": game.budget_left,
        "gust_action_clipped": False,
        **dict.fromkeys(ADVERSARY_REWARD_TERMS, 0.0),
        "train_reward": 0.0,
    }


def _train_policy_from_config(cfg: dict[str, Any]) -> ConstantSpeedPolicy:
    if cfg["train_policy"] == "constant_speed":
        return ConstantSpeedPolicy(cfg["train_speed_kmh"])
    return LineSpeedPolicy(cfg["line_speed_fraction"])


# ------------------------------------------------------------------------------ the faces


class AdversarialWindEnv(gym.Env):
    r"""The wind as an adversary of a train that runs a given speed profile or policy.

    ## Description

    The train (a :class:`~railwind.envs.speed_advisory.SpeedAdvisoryEnv`, config key
    ``speed_advisory``) runs its route under the episode's drawn wind climate, driven by a fixed
    policy: ``"constant_speed"`` (``train_speed_kmh``, default 100 km/h, also the start speed),
    ``"line_speed"`` (``line_speed_fraction`` x the limit with braking curves ahead of lower
    limits), or any callable / SB3 model given as ``train_policy=`` (it receives the
    SpeedAdvisory observation). The agent adds a gust each control step and learns the most
    harmful gust sequence within the budget.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: target gust speed and direction offset, see
    :class:`GustGame` (default: up to 15 m/s, rising at up to 10 m/s per s, within +-90 deg of
    the mean wind direction, 150 m/s s of budget per episode).

    ## Observation Space

    ``Box(float32)``: the SpeedAdvisory observation (27 entries by default; its docstring has
    the table) followed by the budget left (fraction), the current gust speed / ``gust_max_ms``
    and the current direction offset / ``gust_direction_max_deg``.

    ## Rewards

    ``reward_index_growth`` + ``reward_outcome`` (:data:`ADVERSARY_REWARD_TERMS`, in ``info``):
    the growth of the running maximum of the worst index max(Q/P, dP/P_s, abs D) / ``cost_limit`` (0.8) since
    the reset (so an episode's return is the worst index reached minus its start value), and a
    bonus (default 1) when the train derails, overturns or breaches a hard limit.

    ## Cost

    ``info["cost"]``, ``info["episode_cost"]`` and the per-criterion terms are the **train's**
    (SpeedAdvisory's), for analysis.

    ## Starting State

    As SpeedAdvisory; no gust, full budget.

    ## Episode End

    As SpeedAdvisory (termination on derailment, overturning, divergence, hard limits;
    truncation at the end of the route or the time limit).

    ## Arguments

    ``config`` (or keyword arguments): the keys of :meth:`default_config`; ``train_policy``
    may also be a callable ``obs -> action`` or an object with ``predict`` (SB3).

    ## Version History

    * v0: initial version (railwind 0.1).
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        config: dict[str, Any] | None = None,
        render_mode: str | None = None,
        train_policy: Any = None,
        **kwargs: Any,
    ) -> None:
        super().__init__()
        if train_policy is not None and not isinstance(train_policy, str):
            self._policy = as_policy(train_policy)
            policy_cfg = None
        else:
            policy_cfg = train_policy
            self._policy = None
        check_keywords(kwargs, ENV_FIELDS, type(self).__name__)
        merged = dict(config or {})
        merged.update(kwargs)
        if policy_cfg is not None:
            merged["train_policy"] = policy_cfg
        self.config = resolve_config(ENV_FIELDS, merged)
        c = self.config
        inner = (
            {"initial_speed_kmh": c["train_speed_kmh"]}
            if (c["train_policy"] == "constant_speed" and self._policy is None)
            else {}
        )
        inner.update(c["speed_advisory"])
        self.train_env = SpeedAdvisoryEnv(inner, render_mode=render_mode)
        if self._policy is None:
            self._policy = _train_policy_from_config(c)
        self.game = GustGame(c)
        self.render_mode = render_mode
        self.action_space = self.game.action_space
        self.observation_space = self.game.observation_space(self.train_env.observation_space)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.train_env.dt}
        self._inner_obs: np.ndarray | None = None

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """The default configuration (a new dict)."""
        return {
            k: (dict(f.default) if isinstance(f.default, dict) else f.default) for k, f in ENV_FIELDS.items()
        }

    @property
    def dt(self) -> float:
        """Control interval [s]."""
        return self.train_env.dt

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        inner_seed = int(self.np_random.integers(0, 2**63 - 1))
        obs, info = self.train_env.reset(seed=inner_seed, options=options)
        lim = self.train_env.config["cost_limit"]
        self.game.reset((info["derailment_quotient"], info["offload_factor"], info["overturn_factor"]), lim)
        self._inner_obs = obs
        return self.game.observation(obs), _reset_info(info, self.game)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._inner_obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        gust_info = self.game.apply(action, self.train_env)
        train_action = self._policy(self._inner_obs, self.train_env)
        obs, train_reward, terminated, truncated, info = self.train_env.step(train_action)
        self._inner_obs = None if (terminated or truncated) else obs
        terms = self.game.reward(info, terminated, self.train_env.config["cost_limit"])
        reward = _sum_terms(terms)
        info = {**info, **gust_info, **terms, "train_reward": train_reward}
        return self.game.observation(obs), reward, terminated, truncated, info

    def render(self) -> str | np.ndarray | None:
        out = self.train_env.render()
        if isinstance(out, str):
            return f"{out}  gust={self.game.gust_ms:5.1f} m/s"
        return out


class AdversarialWindWrapper(gym.Wrapper):
    """The adversary's face around a SpeedAdvisory environment (any route or config).

    Parameters
    ----------
    env : gymnasium.Env
        A :class:`SpeedAdvisoryEnv`, possibly wrapped (e.g. from ``gymnasium.make``).
    train_policy : callable, SB3 model or ConstantSpeedPolicy
        Drives the train from its observation (e.g. the current protagonist in RARL).
    config : dict, optional
        :class:`GustGame` keys (``gust_max_ms`` ...).
    """

    def __init__(self, env: gym.Env, train_policy: Any, config: dict[str, Any] | None = None):
        super().__init__(env)
        if not isinstance(env.unwrapped, SpeedAdvisoryEnv):
            raise TypeError("AdversarialWindWrapper needs a SpeedAdvisory environment")
        for key in config or {}:
            if key not in GAME_FIELDS:
                from railwind.envs.config import unknown_key_error

                raise unknown_key_error(key, GAME_FIELDS, "gust config")
        self.game = GustGame(config or {})
        self._policy = as_policy(train_policy)
        self.action_space = self.game.action_space
        self.observation_space = self.game.observation_space(env.observation_space)
        self._inner_obs: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        lim = self.env.unwrapped.config["cost_limit"]
        self.game.reset((info["derailment_quotient"], info["offload_factor"], info["overturn_factor"]), lim)
        self._inner_obs = obs
        return self.game.observation(obs), _reset_info(info, self.game)

    def step(self, action: Any):
        if self._inner_obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        inner = self.env.unwrapped
        gust_info = self.game.apply(action, inner)
        obs, train_reward, terminated, truncated, info = self.env.step(self._policy(self._inner_obs, inner))
        self._inner_obs = None if (terminated or truncated) else obs
        terms = self.game.reward(info, terminated, inner.config["cost_limit"])
        reward = _sum_terms(terms)
        info = {**info, **gust_info, **terms, "train_reward": train_reward}
        return self.game.observation(obs), reward, terminated, truncated, info


class ProtagonistWrapper(gym.Wrapper):
    """The protagonist's face: SpeedAdvisory unchanged, gusts from a fixed adversary policy.

    Parameters
    ----------
    env : gymnasium.Env
        A :class:`SpeedAdvisoryEnv`, possibly wrapped.
    adversary_policy : callable, SB3 model or None
        Maps the adversary observation (SpeedAdvisory observation + budget, gust, offset) to a
        gust action; None: no gusts.
    config : dict, optional
        :class:`GustGame` keys.
    """

    def __init__(
        self, env: gym.Env, adversary_policy: Any = None, config: dict[str, Any] | None = None
    ) -> None:
        super().__init__(env)
        if not isinstance(env.unwrapped, SpeedAdvisoryEnv):
            raise TypeError("ProtagonistWrapper needs a SpeedAdvisory environment")
        self.game = GustGame(config or {})
        self._adversary = None if adversary_policy is None else as_policy(adversary_policy)
        self._obs: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.game.reset()
        self._obs = obs
        return obs, info

    def step(self, action: Any):
        if self._obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        gust_info: dict[str, Any] = {}
        if self._adversary is not None:
            adv_obs = self.game.observation(self._obs)
            gust_info = self.game.apply(self._adversary(adv_obs, self.env.unwrapped), self.env.unwrapped)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._obs = None if (terminated or truncated) else obs
        return obs, reward, terminated, truncated, {**info, **gust_info}
