"""Shared pieces of the example agents: env factory, wrappers, PPO-Lagrangian, baselines.

Not part of the installed package (``agents/`` is a plain folder run from the repository root);
``train.py`` and ``evaluate.py`` are thin CLIs over this module.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

import railwind.envs  # noqa: F401  (registers railwind/SpeedAdvisory-v0 and AdversarialWind-v0)

AGENTS_DIR = Path(__file__).resolve().parent
REPO = AGENTS_DIR.parent
HYPERPARAMS_DIR = AGENTS_DIR / "hyperparams"
CWC_TABLE = AGENTS_DIR / "data" / "cwc_low_yaw_turbulent.csv"
SPEED_ENV = "railwind/SpeedAdvisory-v0"
ADVERSARY_ENV = "railwind/AdversarialWind-v0"
ALGOS = ("ppo", "ppo_lagrangian", "sac", "ppo_lag", "sac_lag")
INDEX_KEYS = ("derailment_quotient", "offload_factor", "overturn_factor")
#: ``wrapper_kwargs.mode`` of :class:`TargetSpeedWrapper`.
ADVICE_MODES = ("absolute", "residual", "residual_hold", "residual_staged")

# Keys of a hyperparameter entry that configure the harness, not the SB3 constructor.
HARNESS_KEYS = frozenset(
    {
        "n_envs",
        "n_timesteps",
        "normalize",
        "scenario",
        "env_config",
        "wrapper_kwargs",
        "lagrangian",
        "policy",
        "chance_cost",
        "level",
        "train_env_config",
        "algo_class",
    }
)


# ----------------------------------------------------------------------------- hyperparameters


def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The entry for ``env_id`` in ``hyperparams/<algo>.yml`` (rl-baselines3-zoo layout)."""
    if algo not in ALGOS:
        raise ValueError(f"algo={algo!r} is not one of {', '.join(ALGOS)}")
    p = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not p.is_file():
        raise FileNotFoundError(f"hyperparameter file {str(p)!r} does not exist")
    data = yaml.safe_load(p.read_text("utf-8")) or {}
    if env_id not in data:
        raise KeyError(f"{p.name} has no entry for env {env_id!r}; it has {', '.join(data) or 'none'}")
    return dict(data[env_id])


def env_config(hp: dict[str, Any], env_id: str, train: bool = False) -> dict[str, Any]:
    """The env config of a hyperparameter entry: the scenario file, then ``env_config`` on top,
    then (``train``) ``train_env_config``: keys for training only, e.g. a climate that
    oversamples strong winds; evaluation never sees them.

    For the adversary the scenario becomes the train's ``speed_advisory`` config.
    """
    from railwind.envs import load_scenario

    base: dict[str, Any] = {}
    if hp.get("scenario"):
        scen = Path(hp["scenario"])
        scen = scen if scen.is_absolute() else REPO / scen
        base = load_scenario(str(scen))
    extra = dict(hp.get("env_config") or {})
    if train:
        extra.update(dict(hp.get("train_env_config") or {}))
    if env_id == ADVERSARY_ENV:
        inner = {**base, **dict(extra.pop("speed_advisory", {}) or {})}
        return {**extra, "speed_advisory": inner}
    return {**base, **extra}


def apply_env_overrides(cfg: dict[str, Any], overrides: dict[str, Any], env_id: str) -> dict[str, Any]:
    """``cfg`` with ``overrides`` on top; for the adversary, keys of the train's env (any key
    that is not a game key) go into ``speed_advisory``."""
    out = {**cfg}
    if env_id == ADVERSARY_ENV:
        from railwind.envs.adversarial_wind import ENV_FIELDS

        inner = dict(out.get("speed_advisory", {}))
        for k, v in overrides.items():
            if k in ENV_FIELDS:
                out[k] = v
            else:
                inner[k] = v
        out["speed_advisory"] = inner
        return out
    out.update(overrides)
    return out


# ----------------------------------------------------------------------------- wrappers


class TargetSpeedWrapper(gym.Wrapper):
    """The agent advises a speed; a speed controller turns it into the env's acceleration.

    Action ``Box(-1, 1, (1,))``. ``mode="absolute"``: target speed ``V* = min_speed + (a + 1) / 2
    (max_speed - min_speed)`` [km/h] with ``max_speed`` the env's ``max_speed_kmh``.
    ``mode="residual"``: ``V* = V_rule (1 + residual_scale a)`` with ``V_rule`` the advised speed
    of the rule ``residual_rule`` (a policy name of ``evaluate.py``, e.g. ``cwc_m0.3``) on the
    same observation, so a zero action *is* the rule and learning starts from it. Either way V*
    is capped at the line speed's braking curve (the advisory never asks for overspeed), and
    the inner action is the command that reaches V* in one control step, clipped to [-1, 1]
    (full traction or braking otherwise), as
    :class:`railwind.envs.adversarial_wind.ConstantSpeedPolicy` does.

    Why: an advisory outputs a speed, and a driver or ATO follows it. Learning on the speed
    directly makes a constant action mean a constant speed, so exploration noise does not
    random-walk the speed and PPO learns the wind -> speed map in a few hundred episodes.
    """

    def __init__(
        self,
        env: gym.Env,
        min_speed_kmh: float = 20.0,
        mode: str = "absolute",
        residual_rule: str | None = None,
        residual_scale: float = 0.3,
        hold_bias: float = 0.5,
        *,
        env_id: str | None = None,
    ) -> None:
        super().__init__(env)
        inner = env.unwrapped
        # an env that takes an advised speed itself (v1: its own ATO, ATP and hold) gets the
        # speed through its action_for_speed; v0 takes an acceleration, made here
        self.native = hasattr(inner, "action_for_speed")
        if self.native:
            min_speed_kmh = inner.config["min_speed_kmh"]
        self.min_speed_ms = float(min_speed_kmh) / 3.6
        top_kmh = float(inner.speed_grid_kmh[-1]) if self.native else inner.config["max_speed_kmh"]
        self.max_speed_ms = top_kmh / 3.6
        if not 0.0 <= self.min_speed_ms < self.max_speed_ms:
            raise ValueError(
                f"min_speed_kmh={min_speed_kmh!r} must be in [0, max_speed_kmh="
                f"{inner.config['max_speed_kmh']!r})"
            )
        if mode not in ADVICE_MODES:
            raise ValueError(f"mode={mode!r} is not one of {', '.join(map(repr, ADVICE_MODES))}")
        if mode != "absolute" and not residual_rule:
            raise ValueError(f"mode={mode!r} needs residual_rule (e.g. 'cwc_m0.3')")
        # 0 switches the speed residual off: with a hold output the decision is the only lever
        lo_ok = mode in ("residual_hold", "residual_staged")
        if not (0.0 <= float(residual_scale) <= 1.0 and (lo_ok or float(residual_scale) > 0.0)):
            raise ValueError(
                f"residual_scale={residual_scale!r} must be in (0, 1] (in [0, 1] for the hold modes)"
            )
        if mode in ("residual_hold", "residual_staged") and not self.native:
            raise ValueError(f"mode={mode!r} needs an env with a hold (SpeedAdvisory-v1)")
        if not 0.0 <= float(hold_bias) <= 1.0:
            raise ValueError(f"hold_bias={hold_bias!r} must be in [0, 1]")
        self.mode, self.residual_scale, self.hold_bias = mode, float(residual_scale), float(hold_bias)
        self.rule = None
        if mode != "absolute":
            from agents.baselines import build_rule

            spec = inner.spec.id if inner.spec else env_id  # a native vector's envs have no spec
            self.rule = build_rule(str(residual_rule), env_id=spec, level=inner.config.get("level"))
        if mode == "residual_staged" and not hasattr(self.rule, "just_decided"):
            raise ValueError(
                f"mode='residual_staged' needs a staged rule (staged_rule), not {residual_rule!r}"
            )
        self._released = False
        n_act = 2 if mode in ("residual_hold", "residual_staged") else 1
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(n_act,), dtype=np.float32)
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        self._begin(kwargs.get("seed"))
        return obs, info

    def _begin(self, seed: int | None = None) -> None:
        """A new episode (after the env's reset): a latched rule decides anew."""
        if self.rule is not None and hasattr(self.rule, "begin_episode"):
            self.rule.begin_episode(seed, self)

    def step(self, action: Any):
        obs, r, term, trunc, info = self.env.step(self.action(action))
        self._obs = obs
        return obs, r, term, trunc, info

    def _cap(self, v: float) -> float:
        inner = self.env.unwrapped
        cap = inner.route.braking_curve_ms(inner.position_m, 0.8 * inner.config["max_braking_ms2"])
        return min(v, cap)

    def target_ms(self, action: np.ndarray) -> float | None:
        """The advised speed [m/s] of ``action``; None: hold (the residual's rule holds, or in
        ``residual_hold`` mode the policy's hold preference says so)."""
        flat = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        a = float(flat[0])
        if self.mode == "residual_hold":
            return self._residual_hold_ms(a, float(flat[1]))
        if self.mode == "residual_staged":
            return self._residual_staged_ms(a, float(flat[1]))
        if self.mode == "residual":
            v_rule = self.rule.advised_speed_ms(self._obs, self)
            if v_rule is None:
                return None
            v = max(self.min_speed_ms, min(v_rule, self.max_speed_ms) * (1.0 + self.residual_scale * a))
        else:
            v = self.min_speed_ms + 0.5 * (a + 1.0) * (self.max_speed_ms - self.min_speed_ms)
        return v if self.native else self._cap(v)

    def _residual_hold_ms(self, a_speed: float, a_hold: float) -> float | None:
        """``residual_hold``: hold iff ``a_hold + b > 0`` with b = +hold_bias where the rule
        holds and -hold_bias where it runs, so a = 0 is the rule's decision; the decision is
        taken while a hold is possible and kept once the train holds. Running where the rule
        would hold, the residual applies to the lowest speed."""
        inner = self.env.unwrapped
        v_rule = self.rule.advised_speed_ms(self._obs, self)
        if inner._holding:  # a hold once begun is kept (no train is released half-braked)
            return None
        if inner.hold_available():
            bias = self.hold_bias if v_rule is None else -self.hold_bias
            if a_hold + bias > 0.0:
                return None
        base = self.min_speed_ms if v_rule is None else min(v_rule, self.max_speed_ms)
        return max(self.min_speed_ms, base * (1.0 + self.residual_scale * a_speed))

    def _residual_staged_ms(self, a_speed: float, a_hold: float) -> float | None:
        """``residual_staged`` (on :class:`agents.baselines.StagedRule`): the policy's hold
        preference counts only at the step at which stage 2 decides (the last step a hold is
        possible on a doubtful passage): hold iff ``a_hold + b > 0``, b = +hold_bias where
        stage 2 holds and -hold_bias where it runs, so a = 0 is the rule. The approach speed is
        the rule's (a faster one would lose the hold before the decision); elsewhere V = V_rule
        (1 + residual_scale a_speed), on the lowest speed where the policy runs and the rule
        would hold (``residual_scale`` 0: the rule's speed, so the decision is the only lever and
        exploration costs violations only where it releases a hold). A hold once begun is kept."""
        inner, rule = self.env.unwrapped, self.rule
        v_rule = rule.advised_speed_ms(self._obs, self)
        if rule._step == 1:
            self._released = False
        if inner._holding:
            return None
        if rule.just_decided:
            bias = self.hold_bias if v_rule is None else -self.hold_bias
            if a_hold + bias > 0.0:
                return None
            self._released = v_rule is None
        elif rule.approaching:
            return v_rule
        if v_rule is None and not self._released:
            return None
        base = self.min_speed_ms if v_rule is None else min(v_rule, self.max_speed_ms)
        return max(self.min_speed_ms, base * (1.0 + self.residual_scale * a_speed))

    def hold_action(self) -> np.ndarray:
        """The env's hold request (v1); ValueError on an env without a hold."""
        if not self.native:
            raise ValueError(f"the env {self.env.unwrapped.spec.id!r} has no hold action")
        from railwind.envs.speed_advisory_v1 import HOLD_ACTION

        return np.array([HOLD_ACTION], dtype=np.float32)

    def speed_action(self, speed_ms: float | None) -> np.ndarray:
        """The *inner* env's action that advises ``speed_ms`` (None: hold)."""
        if speed_ms is None:
            return self.hold_action()
        if self.native:
            return self.env.unwrapped.action_for_speed(min(speed_ms, self.max_speed_ms) * 3.6)
        return self.command_for(self._cap(speed_ms))

    def command_for(self, target_ms: float) -> np.ndarray:
        """The env's acceleration command that reaches ``target_ms`` in one control step."""
        inner = self.env.unwrapped
        a_req = (target_ms - inner.speed_ms) / inner.dt
        c = inner.config
        scale = c["max_traction_ms2"] if a_req >= 0.0 else c["max_braking_ms2"]
        return np.array([min(1.0, max(-1.0, a_req / scale))], dtype=np.float32)

    def action(self, action: np.ndarray) -> np.ndarray:
        if not np.all(np.isfinite(np.asarray(action, dtype=np.float64))):
            raise ValueError(f"action={action!r} is not finite; expected a float in [-1, 1]")
        return self.speed_action(self.target_ms(action))

    def speed_to_action(self, speed_ms: float) -> np.ndarray:
        """The absolute-mode action of this wrapper whose target is ``speed_ms`` (v0 rules)."""
        frac = (speed_ms - self.min_speed_ms) / (self.max_speed_ms - self.min_speed_ms)
        return np.array([float(np.clip(2.0 * frac - 1.0, -1.0, 1.0))], dtype=np.float32)


class ChanceCostWrapper(gym.Wrapper):
    """Episode cost as a chance constraint on an env that counts criterion-steps (v0).

    ``info["cost"]`` becomes 1 at the first step at which any index reaches ``limit`` and 0
    otherwise, and ``info["episode_cost"]`` their sum, so the mean episode cost is the
    violation probability (what SpeedAdvisory-v1's ``cost_mode="chance"`` gives natively). The
    env's own cost moves to ``info["cost_criteria"]``.
    """

    def __init__(self, env: gym.Env, limit: float = 0.8) -> None:
        super().__init__(env)
        self.limit = float(limit)
        self._violated = False

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._violated = max(float(info[k]) for k in INDEX_KEYS) >= self.limit
        return obs, {
            **info,
            "cost_criteria": info.get("cost", 0.0),
            "cost": 0.0,
            "episode_cost": float(self._violated),
        }

    def step(self, action: Any):
        obs, r, term, trunc, info = self.env.step(action)
        now = max(float(info[k]) for k in INDEX_KEYS) >= self.limit
        cost = 1.0 if (now and not self._violated) else 0.0
        self._violated = self._violated or now
        info = {
            **info,
            "cost_criteria": info.get("cost", 0.0),
            "cost": cost,
            "episode_cost": float(self._violated),
        }
        return obs, r, term, trunc, info


class EpisodeStatsWrapper(gym.Wrapper):
    """Adds the episode's running maxima of the three indices to ``info`` (``max_<index>``),
    so the last info of an episode carries them (SB3's Monitor keeps only the last info)."""

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._max = {k: float(info[k]) for k in INDEX_KEYS}
        return obs, {**info, **{f"max_{k}": v for k, v in self._max.items()}}

    def step(self, action: Any):
        obs, r, term, trunc, info = self.env.step(action)
        for k in INDEX_KEYS:
            self._max[k] = max(self._max[k], float(info[k]))
        return obs, r, term, trunc, {**info, **{f"max_{k}": v for k, v in self._max.items()}}


def is_speed_env(env_id: str) -> bool:
    """Whether ``env_id`` is a speed-advisory env (v0, v1 or a level alias of v1)."""
    return "SpeedAdvisory" in env_id


def with_level(config: dict[str, Any], level: int | None) -> dict[str, Any]:
    """``config`` with the env's ``level`` key set (v1); ``None`` leaves it out (v0 has none)."""
    return dict(config) if level is None else {**config, "level": int(level)}


def make_env(
    env_id: str,
    config: dict[str, Any],
    wrapper_kwargs: dict[str, Any] | None = None,
    monitor: bool = True,
    chance_cost: bool = False,
) -> gym.Env:
    """One env: ``gym.make`` -> (target speed) -> (chance cost) -> index maxima -> Monitor.

    The adversary keeps its own action space (gusts); v0 gets the :class:`TargetSpeedWrapper`
    always, v1 (whose action is an advised speed already) only in the residual modes. ``chance_cost``
    adds :class:`ChanceCostWrapper` (for v0, whose cost counts criterion-steps; v1 has
    ``cost_mode = "chance"`` itself).
    """
    from stable_baselines3.common.monitor import Monitor

    env = gym.make(env_id, config=config)
    wk = dict(wrapper_kwargs or {})
    if is_speed_env(env_id):
        native = hasattr(env.unwrapped, "action_for_speed")
        if not native or wk.get("mode", "absolute") != "absolute":
            env = TargetSpeedWrapper(env, **wk)
    if chance_cost:
        env = ChanceCostWrapper(env, float(config.get("cost_limit", 0.8)))
    env = EpisodeStatsWrapper(env)
    if monitor:
        env = Monitor(env, info_keywords=("episode_cost",))
    return env


def make_vec_env(
    env_id: str,
    config: dict[str, Any],
    n_envs: int,
    seed: int,
    wrapper_kwargs: dict[str, Any] | None = None,
    subproc: bool = False,
    chance_cost: bool = False,
):
    """An SB3 vector env (not a Gymnasium one, which SB3 rejects). ``subproc`` uses
    ``forkserver`` workers: numba's OpenMP layer does not survive ``fork``."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [_EnvFn(env_id, config, wrapper_kwargs, chance_cost) for _ in range(n_envs)]
    venv = SubprocVecEnv(fns, start_method="forkserver") if subproc else DummyVecEnv(fns)
    venv.seed(seed)
    return venv


#: Native training envs of run ``seed`` start from ``reset(seed=NATIVE_SEED_STRIDE * seed + i)``
#: (env i), then draw from each env's own stream: runs of different seeds share no env stream,
#: and every seed stays below the held-out range (>= 100000).
NATIVE_SEED_STRIDE = 1000
#: Training seeds for validation (agents/validate.py): never a native run's first seed.
VALIDATION_SEEDS = (99000, 100000)


def is_native_vec_env(env_id: str) -> bool:
    """Whether ``env_id`` has the native vector env (SpeedAdvisory-v1 and its level aliases)."""
    return is_speed_env(env_id) and env_id.endswith("-v1")


def make_native_vec_env(
    env_id: str,
    config: dict[str, Any],
    n_envs: int,
    seed: int,
    wrapper_kwargs: dict[str, Any] | None = None,
    threads: int = 1,
):
    """The SB3 vector env of SpeedAdvisory-v1 on the native vector env (one batched physics
    call per step, :mod:`railwind.envs.sb3_vec`): native env -> (advice modes of
    :class:`TargetSpeedWrapper`, per env) -> episode index maxima -> VecMonitor.

    Seeds: env i starts at ``reset(seed=NATIVE_SEED_STRIDE * seed + i)``; ValueError if that
    could reach the validation seeds (:data:`VALIDATION_SEEDS`) or the held-out ones (>= 100000)."""
    from stable_baselines3.common.vec_env import VecMonitor

    from railwind.envs.sb3_vec import make_sb3_vec_env

    if not is_native_vec_env(env_id):
        raise ValueError(f"env {env_id!r} has no native vector env (SpeedAdvisory-v1 has)")
    base = NATIVE_SEED_STRIDE * int(seed)
    if seed < 0 or n_envs > NATIVE_SEED_STRIDE or base + n_envs > VALIDATION_SEEDS[0]:
        raise ValueError(
            f"seed={seed!r} with n_envs={n_envs!r} reaches the validation seeds ({VALIDATION_SEEDS[0]}+) "
            f"or the held-out ones (>= 100000); use 0 <= seed < {VALIDATION_SEEDS[0] // NATIVE_SEED_STRIDE} "
            f"and n_envs <= {NATIVE_SEED_STRIDE}"
        )
    cfg = {**config}
    level_alias = {"SpeedAdvisoryL0-v1": 0, "SpeedAdvisoryL1-v1": 1, "SpeedAdvisoryL2-v1": 2}
    short = env_id.split("/")[-1]
    if short in level_alias:
        cfg["level"] = level_alias[short]
    venv = make_sb3_vec_env(n_envs, seed=base, config=cfg, threads=threads)
    wk = dict(wrapper_kwargs or {})
    venv = VecEpisodeStats(venv)
    if wk.get("mode", "absolute") != "absolute":
        venv = VecAdvice(venv, wk, env_id)
    return VecMonitor(venv, info_keywords=("episode_cost",))


def _native(venv):
    """The :class:`railwind.envs.sb3_vec.NativeVecEnv` under SB3 vector-env wrappers."""
    from railwind.envs.sb3_vec import NativeVecEnv

    while not isinstance(venv, NativeVecEnv):
        venv = venv.venv
    return venv


def _vec_env_wrapper_base():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    return VecEnvWrapper


class VecAdvice(_vec_env_wrapper_base()):
    """The advice modes of :class:`TargetSpeedWrapper` on a native vector env: one wrapper
    object per env (over the vector's own env object), so the mapping from the policy's action
    to the env's action is that of the single env, bit for bit."""

    def __init__(self, venv, wrapper_kwargs: dict[str, Any], env_id: str) -> None:
        envs = _native(venv).venv.envs  # NativeVecEnv -> SpeedAdvisoryV1VectorEnv -> its envs
        self.advisors = [TargetSpeedWrapper(e, **wrapper_kwargs, env_id=env_id) for e in envs]
        super().__init__(venv, action_space=self.advisors[0].action_space)
        self._obs: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        for w in self.advisors:
            w._begin()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        out = np.empty((self.num_envs, 1), dtype=np.float32)
        for i, w in enumerate(self.advisors):
            w._obs = self._obs[i]
            out[i] = w.action(actions[i])
        self.venv.step_async(out)

    def step_wait(self):
        obs, rew, dones, infos = self.venv.step_wait()
        self._obs = obs
        for i in np.flatnonzero(dones):
            self.advisors[i]._begin()
        return obs, rew, dones, infos


class VecEpisodeStats(_vec_env_wrapper_base()):
    """:class:`EpisodeStatsWrapper` for a vector env: the running maxima of the three indices
    in every info (``max_<index>``), so an episode's last info carries them."""

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._max = np.zeros((self.num_envs, len(INDEX_KEYS)))
        for i, info in enumerate(_native(self.venv).reset_infos):
            self._max[i] = [float(info.get(k, 0.0)) for k in INDEX_KEYS]
        return obs

    def step_wait(self):
        obs, rew, dones, infos = self.venv.step_wait()
        for i, info in enumerate(infos):
            now = np.array([float(info[k]) for k in INDEX_KEYS])
            self._max[i] = np.maximum(self._max[i], now)
            info.update({f"max_{k}": float(v) for k, v in zip(INDEX_KEYS, self._max[i], strict=True)})
            if dones[i]:
                reset = _native(self.venv).reset_infos[i]
                self._max[i] = [float(reset.get(k, 0.0)) for k in INDEX_KEYS]
        return obs, rew, dones, infos


class _EnvFn:
    """Picklable env constructor (a closure would not pickle into forkserver workers)."""

    def __init__(
        self,
        env_id: str,
        config: dict[str, Any],
        wrapper_kwargs: dict[str, Any] | None,
        chance_cost: bool = False,
    ):
        self.env_id, self.config, self.wrapper_kwargs = env_id, config, wrapper_kwargs
        self.chance_cost = chance_cost

    def __call__(self) -> gym.Env:
        return make_env(self.env_id, self.config, self.wrapper_kwargs, chance_cost=self.chance_cost)


# ----------------------------------------------------------------------------- PPO-Lagrangian


def cost_penalty_vec_env(venv):
    """A VecEnvWrapper whose rewards are ``r - lam * info["cost"]`` (``lam`` is set from outside
    by :class:`LagrangeCallback`). It sits below VecNormalize, so the normalised reward is the
    penalised one, as the Lagrangian objective asks."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class CostPenaltyVecEnv(VecEnvWrapper):
        def __init__(self, venv):
            super().__init__(venv)
            self.lam = 0.0

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            obs, rew, done, infos = self.venv.step_wait()
            cost = np.array([float(i.get("cost", 0.0)) for i in infos], dtype=np.float32)
            return obs, rew - self.lam * cost, done, infos

    return CostPenaltyVecEnv(venv)


def make_lagrange_callback(
    penalty_env,
    cost_limit: float,
    lambda_init: float = 0.0,
    kp: float = 0.0,
    ki: float = 0.05,
    kd: float = 0.0,
    lambda_max: float = 100.0,
    window: int = 20,
):
    """PID-Lagrangian multiplier update (Stooke, Achiam & Abbeel 2020), once per rollout.

    e = J_c - d with J_c the mean episode cost of the last ``window`` finished episodes and d
    = ``cost_limit``; I <- max(0, I + ki e); lam = clip(kp e + I + kd max(0, dJ_c), 0,
    ``lambda_max``). With kp = kd = 0 it is the plain gradient-ascent Lagrangian of PPO-Lag
    (Ray, Achiam & Amodei 2019); the P term damps the overshoot of lam that makes plain
    Lagrangian runs oscillate between too safe and too fast.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    class LagrangeCallback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.integral = float(lambda_init)
            self.prev_jc: float | None = None
            self.costs: list[float] = []
            self.history: list[dict[str, float]] = []
            penalty_env.lam = float(lambda_init)

        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
                if done:
                    self.costs.append(float(info.get("episode_cost", 0.0)))
            return True

        def _on_rollout_end(self) -> None:
            if not self.costs:
                return
            jc = float(np.mean(self.costs[-window:]))
            e = jc - cost_limit
            self.integral = max(0.0, self.integral + ki * e)
            deriv = 0.0 if self.prev_jc is None else max(0.0, jc - self.prev_jc)
            self.prev_jc = jc
            lam = float(np.clip(kp * e + self.integral + kd * deriv, 0.0, lambda_max))
            penalty_env.lam = lam
            self.logger.record("lagrange/lambda", lam)
            self.logger.record("lagrange/episode_cost", jc)
            self.history.append({"timesteps": int(self.num_timesteps), "lambda": lam, "episode_cost": jc})

    return LagrangeCallback()


def make_episode_log_callback():
    """Collects (timesteps, return, length, episode_cost, max indices) of every finished
    training episode from the Monitor's ``info["episode"]`` and the last info."""
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeLogCallback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.rows: list[dict[str, float]] = []

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                ep = info.get("episode")
                if ep is not None:
                    self.rows.append(
                        {
                            "timesteps": int(self.num_timesteps),
                            "return": float(ep["r"]),
                            "length": int(ep["l"]),
                            "episode_cost": float(info.get("episode_cost", 0.0)),
                            "importance_weight": float(info.get("importance_weight", 1.0)),
                            "outcome": str(info.get("outcome", "")),
                            **{f"max_{k}": float(info.get(f"max_{k}", float("nan"))) for k in INDEX_KEYS},
                        }
                    )
            return True

    return EpisodeLogCallback()


# ----------------------------------------------------------------------------- baselines


def _obs_index(env: gym.Env, name: str) -> int:
    return env.unwrapped.observation_names.index(name)


class FixedSpeedPolicy:
    """Advises ``speed_kmh`` whatever the wind (capped at the line speed by the wrapper)."""

    def __init__(self, speed_kmh: float) -> None:
        self.speed_ms = float(speed_kmh) / 3.6

    def advised_speed_ms(self, obs: np.ndarray, env: gym.Env) -> float:
        return self.speed_ms

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return speed_action(env, self.advised_speed_ms(obs, env))


class LineSpeedPolicy(FixedSpeedPolicy):
    """The line speed regardless of wind (the top of the action range, capped by the wrapper)."""

    def __init__(self) -> None:
        super().__init__(math.inf)

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return np.ones(1, dtype=np.float32)  # the top of the range: v0 and v1 cap it


class CWCAdvisory:
    """Rule-based advisory: the highest speed that the characteristic wind curve calls safe.

    ``U_crit(V, theta)`` is read from the analyzer's CWC table (``agents/make_cwc.py``; the
    worse of both wind directions); the policy advises the highest V with
    ``U_crit(V, theta) >= (1 + margin) U_measured``, interpolating linearly in V between the
    table's speeds and in theta between its angles (angles outside the table take the nearest
    one), and the lowest table speed if none qualifies. ``U_measured`` is the anemometer's mean
    wind, ``theta`` the measured mean direction relative to the track.
    """

    def __init__(self, table: str | Path = CWC_TABLE, margin: float = 0.0) -> None:
        path = Path(table)
        if not path.is_file():
            raise FileNotFoundError(f"CWC table {str(path)!r} does not exist; run agents/make_cwc.py")
        rows = list(csv.DictReader(path.open(encoding="utf-8")))
        self.speeds = np.array(sorted({float(r["speed_kmh"]) for r in rows}))
        self.angles = np.array(sorted({float(r["wind_angle_deg"]) for r in rows}))
        u_max = 30.0
        grid = np.full((len(self.speeds), len(self.angles)), np.nan)
        for r in rows:
            i = int(np.searchsorted(self.speeds, float(r["speed_kmh"])))
            j = int(np.searchsorted(self.angles, float(r["wind_angle_deg"])))
            u = r["u_crit_ms"]
            # NaN / empty: still safe at the bracket's top (u_max), so U_crit >= u_max
            grid[i, j] = float(u) if u not in ("", "nan", "NaN") else u_max
        if np.isnan(grid).any():
            raise ValueError(f"CWC table {str(path)!r} is not a full speed x angle grid")
        self.u_crit = grid
        self.margin = float(margin)

    def u_crit_at(self, angle_deg: float) -> np.ndarray:
        """U_crit [m/s] at each table speed for wind angle ``angle_deg``."""
        a = float(np.clip(angle_deg, self.angles[0], self.angles[-1]))
        return np.array([np.interp(a, self.angles, row) for row in self.u_crit])

    def advised_speed_kmh(self, wind_ms: float, angle_deg: float) -> float:
        """Highest speed [km/h] with U_crit >= (1 + margin) U (inf: safe at the table's top)."""
        need = (1.0 + self.margin) * wind_ms
        u = self.u_crit_at(angle_deg)
        ok = np.flatnonzero(u >= need)
        if ok.size == 0:
            # nothing qualifies: the speed the curve rates best (low speeds are not always
            # safer: on a canted curve the cant excess adds to a wind towards the inner rail)
            return float(self.speeds[int(np.argmax(u))])
        k = int(ok[-1])
        if k == len(self.speeds) - 1:
            return math.inf  # safe at the table's top speed: the line speed (the wrapper caps it)
        # between the highest qualifying speed and the next one, U_crit is taken as linear
        v0, v1, u0, u1 = self.speeds[k], self.speeds[k + 1], u[k], u[k + 1]
        return float(v0 + (v1 - v0) * (u0 - need) / (u0 - u1))

    def advised_speed_ms(self, obs: np.ndarray, env: gym.Env) -> float:
        from railwind.envs.speed_advisory import WIND_SCALE_MS

        wind = float(obs[_obs_index(env, "wind_mean")]) * WIND_SCALE_MS
        cos_t = float(obs[_obs_index(env, "wind_dir_cos")])
        sin_t = float(obs[_obs_index(env, "wind_dir_sin")])
        angle = math.degrees(math.atan2(abs(sin_t), cos_t))  # (0, 180]: 90 = pure cross-wind
        v = self.advised_speed_kmh(wind, angle)
        return v / 3.6 if math.isfinite(v) else 1e9

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return speed_action(env, self.advised_speed_ms(obs, env))


def speed_action(env: gym.Env, speed_ms: float | None) -> np.ndarray:
    """The action of ``env`` (as the policy sees it) that advises ``speed_ms`` (None: hold).

    v1 takes an advised speed (``action_for_speed``); v0 goes through the absolute-mode
    :class:`TargetSpeedWrapper`.
    """
    inner = env.unwrapped
    if hasattr(inner, "action_for_speed"):
        if speed_ms is None:
            from railwind.envs.speed_advisory_v1 import HOLD_ACTION

            return np.array([HOLD_ACTION], dtype=np.float32)
        top = float(inner.speed_grid_kmh[-1])
        return inner.action_for_speed(min(speed_ms * 3.6, top))
    if speed_ms is None:
        raise ValueError(f"the env {inner.spec.id if inner.spec else inner!r} has no hold action")
    return _target_wrapper(env).speed_to_action(speed_ms)


def _target_wrapper(env: gym.Env) -> TargetSpeedWrapper:
    e = env
    while not isinstance(e, TargetSpeedWrapper):
        if not hasattr(e, "env"):
            raise TypeError("rule-based policies need an env wrapped in TargetSpeedWrapper")
        e = e.env
    return e


class RandomGustPolicy:
    """Uniform random gust actions (the adversary's baseline: same budget, no learning)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=2).astype(np.float32)


class ModelPolicy:
    """A trained SB3 model with its VecNormalize observation statistics, deterministic."""

    def __init__(self, model: Any, obs_rms: Any | None, clip_obs: float = 10.0, eps: float = 1e-8):
        self.model, self.obs_rms, self.clip_obs, self.eps = model, obs_rms, clip_obs, eps

    def check_env(self, env: gym.Env) -> None:
        """The model must have been trained on this observation layout."""
        want, got = self.model.observation_space.shape, env.observation_space.shape
        if want != got:
            raise ValueError(
                f"the model observes shape {want}, the env gives {got}: evaluate it on the "
                "env id, level and observation config it was trained on"
            )

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """The observation (or a batch of them) as the model saw it in training: VecNormalize's
        statistics applied and clipped, float32."""
        x = np.asarray(obs, dtype=np.float32)
        if self.obs_rms is None:
            return x
        z = (x - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.eps)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        action, _ = self.model.predict(self.normalize(obs), deterministic=True)
        return np.asarray(action, dtype=np.float32)


def algo_class(algo: str):
    """The SB3 algorithm class of ``train.py --algo``."""
    from stable_baselines3 import PPO, SAC

    if algo == "ppo_lag":
        from agents.ppo_lag import PPOLag

        return PPOLag
    if algo == "sac_lag":
        from agents.sac_lag import SACLag

        return SACLag
    if algo not in ALGOS:
        raise ValueError(f"algo={algo!r} is not one of {', '.join(ALGOS)}")
    return SAC if algo == "sac" else PPO


def load_run(run_dir: str | Path, device: str = "cpu") -> ModelPolicy:
    """The policy saved by ``train.py`` in ``run_dir`` (model.zip + vecnormalize.pkl)."""
    import pickle

    d = Path(run_dir)
    args = yaml.safe_load((d / "args.yml").read_text("utf-8"))
    cls = algo_class(args["algo"])
    model_path = d / "model.zip"
    if not model_path.is_file():
        raise FileNotFoundError(f"no model.zip in {str(d)!r}")
    model = cls.load(model_path, device=device)
    obs_rms, clip_obs = None, 10.0
    vn = d / "vecnormalize.pkl"
    if vn.is_file():
        with vn.open("rb") as f:
            norm = pickle.load(f)
        if norm.norm_obs:
            obs_rms, clip_obs = norm.obs_rms, norm.clip_obs
    return ModelPolicy(model, obs_rms, clip_obs)


PolicyFn = Callable[[np.ndarray, gym.Env], np.ndarray]
