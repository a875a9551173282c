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
    _obs_index,
    speed_action,
)

RULE_NAMES = ("line_speed", "fixed_<km/h>", "cwc", "cwc_m<margin>", "tuned_rule", "hold_always", "oracle")
TUNED_DIR = AGENTS_DIR / "data"

# Direction bands of the tuned rule: |angle - 90 deg| (0: pure cross-wind) [deg], upper edges.
BAND_EDGES_DEG = (15.0, 45.0, 90.0)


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
    if name == "cwc":
        return CWCAdvisory()
    for prefix in ("cwc_m", "cwc:"):
        if name.startswith(prefix):
            return CWCAdvisory(margin=_float_suffix(name, prefix))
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


def information_wind_ms(obs: np.ndarray, env: gym.Env, source: str) -> float:
    """The wind [m/s] a rule reads at this level: ``forecast`` (level 1's warning channel),
    ``gust`` (the anemometer's 3-s gust) or ``mean`` (the anemometer's mean)."""
    from railwind.envs.speed_advisory import WIND_SCALE_MS

    names = env.unwrapped.observation_names
    key = {"forecast": "forecast_max", "gust": "wind_gust", "mean": "wind_mean"}[source]
    if key not in names:
        raise KeyError(f"the env observes no {key!r} (needed by a rule on the {source}); it has {names}")
    return float(obs[names.index(key)]) * WIND_SCALE_MS


class TunedRule(CWCAdvisory):
    """The CWC rule on a level's information with one wind margin per direction band.

    Advises the highest V with U_crit(V, theta) >= (1 + m_b) U_info, with U_info the wind of
    ``source`` (:func:`information_wind_ms`) and m_b the margin of the band of
    |theta - 90 deg| (:data:`BAND_EDGES_DEG`). Fitted by ``agents/tune_rule.py``.
    """

    def __init__(
        self,
        margins: list[float],
        source: str = "mean",
        table: str | Path | None = None,
        meta: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(**({"table": table} if table else {}))
        if len(margins) != len(BAND_EDGES_DEG):
            raise ValueError(f"margins={margins!r}: one per band {BAND_EDGES_DEG} expected")
        self.margins = [float(m) for m in margins]
        self.source = source
        self.meta = dict(meta or {})

    @classmethod
    def load(cls, path: str | Path) -> TunedRule:
        d = json.loads(Path(path).read_text("utf-8"))
        return cls(d["margins"], d.get("source", "mean"), d.get("table"), d)

    def band(self, angle_deg: float) -> int:
        off = abs(angle_deg - 90.0)
        return int(min(np.searchsorted(BAND_EDGES_DEG, off, side="left"), len(BAND_EDGES_DEG) - 1))

    def advised_speed_ms(self, obs: np.ndarray, env: gym.Env) -> float:
        wind = information_wind_ms(obs, env, self.source)
        cos_t = float(obs[_obs_index(env, "wind_dir_cos")])
        sin_t = float(obs[_obs_index(env, "wind_dir_sin")])
        angle = math.degrees(math.atan2(abs(sin_t), cos_t))
        self.margin = self.margins[self.band(angle)]
        v = self.advised_speed_kmh(wind, angle)
        return v / 3.6 if math.isfinite(v) else 1e9


class HoldAlways:
    """Holds before the exposed section on every episode (the always-safe, slow action)."""

    def advised_speed_ms(self, obs: np.ndarray, env: gym.Env) -> None:
        return None

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        return speed_action(env, None)


class OraclePolicy:
    """The hindsight oracle: per seed, the fastest constant advised speed (or the hold) that
    stays under 0.8 (:func:`railwind.envs.hindsight_oracle`); the unsafe seeds get its
    best-rated action."""

    def __init__(self, env_id: str | None, level: int | None) -> None:
        self.env_id, self.level = env_id, level
        self.table: dict[int, Any] = {}
        self.current: Any = None
        self.make_kwargs: dict[str, Any] = {}

    def begin_episode(self, seed: int, env: gym.Env) -> None:
        from railwind.envs import hindsight_oracle

        if seed not in self.table:
            df = hindsight_oracle(self.env_id, [seed], **self.make_kwargs)
            self.table[seed] = df.iloc[0]["best_action"]
        self.current = self.table[seed]

    def __call__(self, obs: np.ndarray, env: gym.Env) -> np.ndarray:
        if self.current == "hold":
            return speed_action(env, None)
        if self.current == "none":  # no safe action: the fastest grid speed (all violate)
            return np.ones(1, dtype=np.float32)
        return speed_action(env, float(self.current) / 3.6)
