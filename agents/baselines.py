"""Rule-based policies by name, for the evaluation harness and as the base of residual learners.

Names (``evaluate.py --policies``):

* ``line_speed``: the line speed regardless of wind.
* ``fixed_<km/h>`` (also ``fixed:<km/h>``): a fixed advised speed.
* ``cwc``, ``cwc_m<margin>`` (also ``cwc:<margin>``): the characteristic-wind-curve rule,
  the highest V with U_crit(V, theta) >= (1 + margin) U_measured.
* ``tuned_rule``: the CWC rule on the information the learner has at that level, with margins
  per direction band fitted on training seeds (``agents/tune_rule.py``; parameters in
  ``agents/data/tuned_rule_<env>_level<L>.json``).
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

RULE_NAMES = ("line_speed", "fixed_<km/h>", "cwc", "cwc_m<margin>", "tuned_rule", "hold_always", "oracle")
TUNED_DIR = AGENTS_DIR / "data"


def env_slug(env_id: str | None) -> str:
    """``railwind/SpeedAdvisory-v1`` -> ``speedadvisory_v1`` (file names)."""
    return re.sub(r"[^a-z0-9]+", "_", (env_id or "none").split("/")[-1].lower()).strip("_")


def tuned_rule_path(env_id: str | None, level: int | None) -> Path:
    lv = "" if level is None else f"_level{int(level)}"
    return TUNED_DIR / f"tuned_rule_{env_slug(env_id)}{lv}.json"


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
