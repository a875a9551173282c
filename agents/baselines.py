"""Rule-based policies by name, for the evaluation harness and as the base of residual learners.

Names (``evaluate.py --policies``):

* ``line_speed``: the line speed regardless of wind.
* ``fixed_<km/h>`` (also ``fixed:<km/h>``): a fixed advised speed.
* ``cwc``, ``cwc_m<margin>`` (also ``cwc:<margin>``): the characteristic-wind-curve rule,
  the highest V with U_crit(V, theta) >= (1 + margin) U_measured.
* ``tuned_rule``: the CWC rule on the information the learner has at that level, with margins
  per direction band fitted on training seeds (``agents/tune_rule.py``; parameters in
  ``agents/data/tuned_rule_<env>_level<L>.json``).
* ``staged_rule``: the tuned rule where it runs; where it would hold, a slow approach that keeps
  the hold open and a second CWC decision, on the later readings, at the last step a hold is
  possible (:class:`StagedRule`; ``agents/tune_staged.py``; parameters in
  ``agents/data/staged_rule_<env>_level<L>.json``).
* ``risk_advisor``: a learned latched advisor (level 1): per passage the grid speed or hold of
  largest nominal speed - mu * P(violation), the risk from a gradient-boosting model of the
  outcome table's training seeds (:mod:`agents.risk_advisor`; ``agents/data/risk_advisor_*``).
* ``hold_always``: hold before the exposed section (envs with a hold).
* ``oracle``: the hindsight oracle's fastest safe constant action for the episode's seed.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.common import (
    AGENTS_DIR,
    CWCAdvisory,
    FixedSpeedPolicy,
    LineSpeedPolicy,
    speed_action,
)

RULE_NAMES = (
    "line_speed",
    "fixed_<km/h>",
    "cwc",
    "cwc_m<margin>",
    "tuned_rule",
    "staged_rule",
    "risk_advisor",
    "hold_always",
    "oracle",
)
TUNED_DIR = AGENTS_DIR / "data"


def env_slug(env_id: str | None) -> str:
    """``railwind/SpeedAdvisory-v1`` -> ``speedadvisory_v1`` (file names)."""
    return re.sub(r"[^a-z0-9]+", "_", (env_id or "none").split("/")[-1].lower()).strip("_")


def tuned_rule_path(env_id: str | None, level: int | None, kind: str = "tuned_rule") -> Path:
    lv = "" if level is None else f"_level{int(level)}"
    return TUNED_DIR / f"{kind}_{env_slug(env_id)}{lv}.json"


def _float_suffix(name: str, prefix: str) -> float:
    try:
        return float(name[len(prefix) :])
    except ValueError:
        raise ValueError(f"policy {name!r}: {prefix}<number> expected") from None


def build_rule(name: str, env_id: str | None = None, level: int | None = None):
    """The rule-based policy called ``name`` (see the module docstring); ValueError if unknown."""
    if name == "line_speed":
        return LineSpeedPolicy()
    for prefix in ("fixed_", "fixed:"):
        if name.startswith(prefix):
            return FixedSpeedPolicy(_float_suffix(name, prefix))
    if name == "cwc" or name.startswith(("cwc_m", "cwc:")):
        margin = (
            0.0 if name == "cwc" else _float_suffix(name, "cwc_m" if name.startswith("cwc_m") else "cwc:")
        )
        return V1CWC(margin) if _is_v1(env_id) else CWCAdvisory(margin=margin)
    if name.startswith("tuned:"):  # tuned:<source>:<m1>,<m2>,... (a candidate of tune_rule.py)
        _, source, ms = name.split(":", 2)
        return TunedRule([float(m) for m in ms.split(",")], source)
    if name == "tuned_rule":
        path = tuned_rule_path(env_id, level)
        if not path.is_file():
            raise FileNotFoundError(
                f"tuned_rule: no fitted parameters at {str(path)!r}; run "
                f"agents/tune_rule.py --env {env_id} --level {level}"
            )
        return TunedRule.load(path)
    if name == "staged_rule" or name.startswith("staged:"):  # staged:<path>: a parameter file
        path = Path(name[7:]) if name.startswith("staged:") else tuned_rule_path(env_id, level, "staged_rule")
        if not path.is_file():
            raise FileNotFoundError(
                f"{name}: no fitted parameters at {str(path)!r}; run "
                f"agents/tune_staged.py --env {env_id} --level {level}"
            )
        return StagedRule.load(path, env_id, level)
    if name.startswith("latched2:"):  # latched2:<path>: tune_staged.py --latched's two-stage rule
        d = json.loads(Path(name[9:]).read_text("utf-8"))
        st = d["stage2"]
        base = build_rule(d.get("base", "tuned_rule"), env_id=env_id, level=level)
        return TwoStageLatched(base, TunedRule(st["margins"], st["source"], extra=st.get("extra_sources")))
    if name == "risk_advisor" or name.startswith("risk:"):  # risk:<path>: another fit's JSON
        from agents.risk_advisor import RiskAdvisor

        path = Path(name[5:]) if name.startswith("risk:") else tuned_rule_path(env_id, level, "risk_advisor")
        if not (path.is_file() or (path / "advisor.json").is_file()):
            raise FileNotFoundError(f"{name}: no fitted advisor at {str(path)!r}; run agents/risk_advisor.py")
        return RiskAdvisor.load(path, level)
    if name == "hold_always":
        return HoldAlways()
    if name == "oracle":
        return OraclePolicy(env_id, level)
    raise ValueError(
        f"unknown policy {name!r}: use {', '.join(RULE_NAMES)}, random_gust (adversary) "
        "or a run folder of train.py"
    )


def _is_v1(env_id: str | None) -> bool:
    return bool(env_id) and "SpeedAdvisory" in env_id and not env_id.endswith("-v0")


def _first_step(obs: np.ndarray, env: gym.Env) -> bool:
    names = env.unwrapped.observation_names
    return "time_fraction" in names and float(obs[names.index("time_fraction")]) == 0.0


class LatchedRule:
    """A v1 rule posted once per episode: decided from the first observation and kept for the
    passage (a speed restriction is not changed under a running train; railwind.envs.rules).
    Subclasses implement :meth:`decide_kmh` (km/h, or None: hold)."""

    def __init__(self) -> None:
        self._posted: float | None = None
        self._decided = False

    def begin_episode(self, seed: int, env: gym.Env) -> None:
        self._decided = False

    def advised_speed_ms(self, obs: np.ndarray, env: gym.Env) -> float | None:
        if not self._decided or _first_step(obs, env):
            self._posted = self.decide_kmh(first_observation(obs, env))
            self._decided = True
        return None if self._posted is None else self._posted / 3.6

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return speed_action(env, self.advised_speed_ms(obs, env))

    def decide_kmh(self, first: dict[str, Any]) -> float | None:
        raise NotImplementedError


def first_observation(obs: np.ndarray, env: gym.Env) -> dict[str, Any]:
    """What a rule reads from a v1 observation: the anemometer's mean and gust [m/s], the
    forecast's cross-wind [m/s] (NaN without the forecast block), the wind direction [deg]
    relative to the track at the train (on the approach: the route's initial heading) and
    the load."""
    from railwind.envs.speed_advisory import WIND_SCALE_MS

    names = env.unwrapped.observation_names

    def get(key: str) -> float:
        return float(obs[names.index(key)]) if key in names else math.nan

    return {
        "wind_mean_ms": get("wind_mean") * WIND_SCALE_MS,
        "wind_gust_ms": get("wind_gust") * WIND_SCALE_MS,
        "forecast_ms": get("forecast_crosswind") * WIND_SCALE_MS,
        "direction_deg": math.degrees(math.atan2(get("wind_dir_sin"), get("wind_dir_cos"))),
        "load": "loaded" if get("loaded") > 0.5 else "empty",
    }


class V1CWC(LatchedRule):
    """The v1 CWC rule with a wind margin (:class:`railwind.envs.rules.CWCRule`, its committed
    table): the highest grid speed with U_crit(V, theta, load) >= (1 + margin) U_mean, else hold."""

    def __init__(self, margin: float = 0.0, table: str | Path | None = None) -> None:
        from railwind.envs.rules import CWCRule

        super().__init__()
        self.rule = CWCRule(table, margin=margin)

    def decide_kmh(self, first: dict[str, Any]) -> float | None:
        return self.rule.restriction_kmh(first["wind_mean_ms"], first["direction_deg"], first["load"])


SOURCES = ("mean", "gust", "forecast")


class TunedRule(LatchedRule):
    """The CWC rule on a level's information, wind margins per source, direction band and load.

    Posts the highest grid speed V with U_crit(V, theta, load) >= need, else holds, where
    ``need = max over the sources s of (1 + m_s) max(U_s, 0)``; m_s = ``margins_s[2 *
    load_index + band]`` (load 0 empty, 1 loaded; band 0 for abs(abs(theta) - 90) < 15 deg,
    else 1; a margin of -1 switches the source off) and U_s the wind of source s: ``mean``
    (the anemometer's 10-min mean), ``gust`` (its 3-s gust), ``forecast`` (level 1: the
    warning channel's peak cross-wind of the next T_f over abs(sin theta), a wind speed as the
    curve's). With the one source ``mean`` and four equal margins m it is ``cwc_m<m>``.
    Fitted by ``agents/tune_rule.py`` on training seeds.

    Parameters
    ----------
    margins : list of 4 float
        The margins of ``source``.
    source : str
        One of :data:`SOURCES`.
    extra : dict, optional
        More sources: ``{source: [4 margins]}``.
    """

    N_MARGINS = 4

    def __init__(
        self,
        margins: list[float],
        source: str = "mean",
        table: str | Path | None = None,
        meta: dict[str, Any] | None = None,
        extra: dict[str, list[float]] | None = None,
    ) -> None:
        from railwind.envs.rules import CWCRule

        super().__init__()
        self.sources: dict[str, list[float]] = {}
        for src, ms in {source: margins, **dict(extra or {})}.items():
            if src not in SOURCES:
                raise ValueError(f"source={src!r} is not one of {', '.join(SOURCES)}")
            if len(ms) != self.N_MARGINS:
                raise ValueError(f"margins={ms!r}: {self.N_MARGINS} expected (2 bands x 2 loads)")
            if any(not math.isfinite(float(m)) or float(m) < -1.0 for m in ms):
                raise ValueError(f"margins={ms!r} must be finite and >= -1 (-1: the source is off)")
            self.sources[src] = [float(m) for m in ms]
        self.margins, self.source = self.sources[source], source
        self.rule = CWCRule(table, margin=0.0)
        self.meta = dict(meta or {})

    @classmethod
    def load(cls, path: str | Path) -> TunedRule:
        d = json.loads(Path(path).read_text("utf-8"))
        return cls(d["margins"], d["source"], d.get("table"), d, d.get("extra_sources"))

    @staticmethod
    def source_wind_ms(first: dict[str, Any], source: str) -> float:
        """U of ``source`` [m/s] from a first observation (:func:`first_observation`)."""
        if source == "forecast":
            s = abs(math.sin(math.radians(first["direction_deg"])))
            return first["forecast_ms"] / max(s, 0.5)
        return first["wind_mean_ms"] if source == "mean" else first["wind_gust_ms"]

    def info_wind_ms(self, first: dict[str, Any]) -> float:
        return self.source_wind_ms(first, self.source)

    @staticmethod
    def slot(first: dict[str, Any]) -> int:
        """Index of the margin for this load and direction band."""
        band = 0 if abs(abs(first["direction_deg"]) - 90.0) < 15.0 else 1
        return 2 * (first["load"] == "loaded") + band

    def margin_for(self, first: dict[str, Any]) -> float:
        return self.margins[self.slot(first)]

    def need_ms(self, first: dict[str, Any]) -> float:
        """The wind the curve must stand: the largest (1 + m_s) max(U_s, 0) over the sources."""
        k, need = self.slot(first), 0.0
        for src, ms in self.sources.items():
            u = self.source_wind_ms(first, src)
            if not math.isfinite(u):
                raise KeyError(f"tuned_rule on {src!r}: the observation has no such wind")
            need = max(need, (1.0 + ms[k]) * max(u, 0.0))
        return need

    def decide_kmh(self, first: dict[str, Any]) -> float | None:
        rule = self.rule
        ok = np.flatnonzero(rule.u_crit_at(first["direction_deg"], first["load"]) >= self.need_ms(first))
        return float(rule.speeds[ok[-1]]) if ok.size else None


class StagedRule:
    """The tuned rule where it runs; where it holds, a slow approach and a late second decision.

    A latched rule decides at the first observation, ~600 m before the exposed section, on a
    forecast of the next 20 s, while a train at 120 km/h is exposed from ~18 s to ~40 s. A hold,
    though, need only be decided while the train can still stop 20 m before the home signal.
    Stage 1 is ``base`` (the tuned rule) on the first observation: where it posts a speed above
    ``doubt_kmh`` that speed stands for the passage, as in ``base``. Where it holds (or posts
    ``doubt_kmh`` or less), the train is advised ``approach_kmh`` on the sheltered approach and
    the readings of every step are kept; at the last step at which a hold is still possible
    (the next step would be past it, predicted from the observed speed and signal distance),
    stage 2, a :class:`TunedRule` with margins of its own (``stage2``), decides on the means of
    the last ``window`` readings of each source (anemometer mean, gust, forecast): the highest
    grid speed whose U_crit stands them, which then stands for the rest of the passage, or the
    hold. A hold decided late costs a few seconds more than one decided at the start (the
    braking from the approach speed); a run instead of a hold saves ~250 s.

    Parameters
    ----------
    base : LatchedRule
        Stage 1 (``tuned_rule``).
    stage2 : TunedRule
        Stage 2, on the averaged readings.
    approach_kmh : float
        Advised speed on the approach of a doubtful passage [km/h].
    doubt_kmh : float
        Stage 1 postings at or below this speed [km/h] are doubtful too (0: only its holds).
    window : int
        Readings averaged by stage 2 (the last ``window`` steps, >= 1).
    force : float or "hold", optional
        Stage 2's decision replaced by this speed [km/h] or the hold (data for the fit of
        ``agents/tune_staged.py``: the approach is the same, so only the decision differs).
    """

    stepwise = True  # decides during the episode: not an outcome-table lookup

    def __init__(
        self,
        base: LatchedRule,
        stage2: TunedRule,
        approach_kmh: float = 40.0,
        doubt_kmh: float = 0.0,
        window: int = 3,
        force: float | str | None = None,
        meta: dict[str, Any] | None = None,
    ) -> None:
        if int(window) < 1:
            raise ValueError(f"window={window!r} must be an integer >= 1")
        if not 0.0 < float(approach_kmh) <= 120.0:
            raise ValueError(f"approach_kmh={approach_kmh!r} must be in (0, 120] km/h")
        if force is not None and force != "hold" and not (isinstance(force, (int, float)) and force > 0.0):
            raise ValueError(f"force={force!r} must be None, 'hold' or a speed > 0 km/h")
        self.base, self.stage2 = base, stage2
        self.approach_kmh, self.doubt_kmh, self.window = float(approach_kmh), float(doubt_kmh), int(window)
        self.force = force
        self.meta = dict(meta or {})
        self.begin_episode(None, None)

    @classmethod
    def load(cls, path: str | Path, env_id: str | None = None, level: int | None = None) -> StagedRule:
        """The fitted rule of ``agents/tune_staged.py`` (stage 1: the ``base`` rule it names)."""
        d = json.loads(Path(path).read_text("utf-8"))
        st = d["stage2"]
        stage2 = TunedRule(st["margins"], st["source"], extra=st.get("extra_sources"))
        base = build_rule(d.get("base", "tuned_rule"), env_id=env_id, level=level)
        return cls(base, stage2, d["approach_kmh"], d.get("doubt_kmh", 0.0), d["window"], meta=d)

    def begin_episode(self, seed: int | None, env: gym.Env | None) -> None:
        self._step = 0
        self._posted: float | None = None
        self._staged = False  # stage 2 pending
        self.just_decided = False  # stage 2 decided at this step
        self.readings: list[dict[str, Any]] = []
        self.decision: dict[str, Any] | None = None  # stage 2's inputs and verdict, for the fit

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return speed_action(env, self.advised_speed_ms(obs, env))

    def advised_speed_ms(self, obs: np.ndarray, env: gym.Env) -> float | None:
        if self._step == 0 or _first_step(obs, env):
            self.begin_episode(None, env)
            first = first_observation(obs, env)
            self._posted = self.base.decide_kmh(first)
            self._staged = self._posted is None or self._posted <= self.doubt_kmh
        self._step += 1
        self.just_decided = False
        if self._staged:
            self.readings.append(first_observation(obs, env))
            if not self.last_chance(obs, env):
                return self.approach_kmh / 3.6
            self._posted = self._decide(self.readings)
            self._staged, self.just_decided = False, True
        return None if self._posted is None else self._posted / 3.6

    def constant_action(self, obs: np.ndarray, env: gym.Env) -> np.ndarray | None:
        """The constant action of a passage stage 1 does not defer (the base's: the episode is
        the base's, an outcome-table row), from the first observation; None for a doubtful one."""
        posted = self.base.decide_kmh(first_observation(obs, env))
        if posted is None or posted <= self.doubt_kmh:
            return None
        return speed_action(env, posted / 3.6)

    @property
    def approaching(self) -> bool:
        """Whether stage 2 is still pending (the slow approach of a doubtful passage)."""
        return self._staged

    def _decide(self, readings: list[dict[str, Any]]) -> float | None:
        avg = self.averaged(readings, self.window)
        verdict = self.stage2.decide_kmh(avg)
        self.decision = {**avg, "step": self._step - 1, "verdict_kmh": verdict}
        if self.force is not None:
            return None if self.force == "hold" else float(self.force)
        return verdict

    @staticmethod
    def averaged(readings: list[dict[str, Any]], window: int) -> dict[str, Any]:
        """Stage 2's inputs: the means of the last ``window`` readings of each wind source;
        direction and load of the last reading."""
        last = readings[-window:]
        out = dict(readings[-1])
        for k in ("wind_mean_ms", "wind_gust_ms", "forecast_ms"):
            out[k] = float(np.mean([r[k] for r in last]))
        return out

    def last_chance(self, obs: np.ndarray, env: gym.Env) -> bool:
        """Whether a hold is possible now but (advising the approach speed) no more at the next
        step, from the observed speed and signal distance (1 m of slack: a step early rather
        than late). True also when no hold is possible any more (stage 2 decides at once)."""
        from railwind.envs.speed_advisory_v1 import DIST_SCALE_M, HOLD_MARGIN_M

        u = env.unwrapped
        names = u.observation_names
        if float(obs[names.index("hold_available")]) < 0.5:
            return True
        c = u.config
        dt, b, a = c["control_dt_s"], c["max_braking_ms2"], c["max_traction_ms2"]
        v = float(obs[names.index("speed")]) * u._v_max
        room = float(obs[names.index("signal_distance")]) * DIST_SCALE_M - HOLD_MARGIN_M
        target = self.approach_kmh / 3.6
        v_next = max(target, v - b * dt) if v > target else min(target, v + a * dt)
        room_next = room - 0.5 * (v + v_next) * dt - 1.0
        return room_next < 0.0 or v_next**2 > 2.0 * b * room_next


class TwoStageLatched(LatchedRule):
    """The ablation of :class:`StagedRule`'s late decision: stage 2 decides on the first
    observation and its verdict is posted from the start (a latched rule: ``base`` where it
    posts a speed, else ``stage2``)."""

    def __init__(self, base: LatchedRule, stage2: TunedRule) -> None:
        super().__init__()
        self.base, self.stage2 = base, stage2

    def decide_kmh(self, first: dict[str, Any]) -> float | None:
        v = self.base.decide_kmh(first)
        return self.stage2.decide_kmh(first) if v is None else v


class HoldAlways:
    """Holds before the exposed section on every episode (the always-safe, slow action)."""

    def advised_speed_ms(self, obs: np.ndarray, env: gym.Env) -> None:
        return None

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return speed_action(env, None)


class OraclePolicy:
    """The hindsight oracle: per seed, the fastest constant advised speed (or the hold) that
    stays under 0.8 (:func:`railwind.envs.hindsight_oracle`, ``search="fastest"``, which
    gives the same best action as the full search); a seed with no safe action gets the top
    speed (it violates whatever it does)."""

    def __init__(self, env_id: str | None, level: int | None) -> None:
        if not _is_v1(env_id):
            raise ValueError(f"oracle: {env_id!r} has no hindsight oracle (SpeedAdvisory-v1 has)")
        self.env_id, self.level = env_id, level
        self.table: dict[int, str] = {}
        self.current = "none"
        self.config: dict[str, Any] = {} if level is None else {"level": int(level)}

    def configure(self, config: dict[str, Any]) -> None:
        """The env config of the evaluation (the oracle replays the same episodes)."""
        self.config = dict(config)

    def begin_episode(self, seed: int, env: gym.Env) -> None:
        from railwind.envs import hindsight_oracle

        if seed not in self.table:
            cfg = {**self.config, "terminate_on_violation": True}
            df = hindsight_oracle(self.env_id, [seed], search="fastest", config=cfg)
            self.table[seed] = str(df.iloc[0]["best_action"])
        self.current = self.table[seed]

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        if self.current == "hold":
            return speed_action(env, None)
        if self.current == "none":
            return np.ones(1, dtype=np.float32)
        return speed_action(env, float(self.current) / 3.6)
