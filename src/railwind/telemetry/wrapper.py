"""``RecordRerun``: record Gymnasium episodes to ``.rrd`` files, like ``RecordVideo`` does videos.

The wrapper is generic: it works with any env and records more the more the env exposes. Each
step it builds one *frame* from, in order of precedence,

1. ``env.unwrapped.telemetry_frame()`` if the env defines it (a dict with :data:`FRAME_KEYS`),
2. the step's ``info`` dict (the same keys),
3. a :class:`railwind.physics.simulator.Simulator` held by ``env.unwrapped`` (any attribute):
   its state ``x``, time ``t_s``, arc length ``s_m``, ``params``, ``irregularities``, and from
   its current wind input the wind speed U + u, the angle and the wind side,
4. attributes of ``env.unwrapped``: ``params``, ``irregularities``, ``radius_m``, ``cant_rad``.

The track is drawn from, in order: ``env.unwrapped.track_geometry(s) -> (kappa, cant)``; a
``route`` attribute with ``sample(s) -> (kappa, cant, ...)`` (railwind's
:class:`~railwind.envs.route.Route`); per-step ``kappa_1m``/``cant_rad`` keys; constant
``radius_m``/``cant_rad``.

Every other numeric scalar in ``info`` (reward terms, ``cost``, ``episode_cost``, ...) is recorded
as a time series ``env/info/<key>`` (nested dicts as ``env/info/<key>/<sub>``), with the reward at
``env/reward`` and the action's components at ``env/action/<i>``. The episode is written when it
terminates or is truncated (or at the next ``reset``/``close``), at one frame per env step, thinned
by ``decimate``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from railwind import criteria
from railwind.errors import ParameterError
from railwind.physics import dofs
from railwind.physics.params import VehicleParams
from railwind.telemetry import paths
from railwind.telemetry.geometry import Track
from railwind.telemetry.recording import (
    DEFAULT_EXAGGERATION,
    DEFAULT_WIND_ARROW_M_PER_MS,
    Trajectory,
    write_trajectory,
)

__all__ = ["FRAME_KEYS", "RecordRerun", "capped_cubic_schedule"]

#: Keys read from ``telemetry_frame()`` or ``info`` (all optional), with their meaning.
FRAME_KEYS: dict[str, str] = {
    "t_s": "simulated time at the end of the step [s] (default: step * env.unwrapped.dt)",
    "x": "(62,) state in DOF-map order [m, rad, m/s, rad/s]",
    "s_m": "arc length of the car CG [m] (default: integrated speed)",
    "speed_ms": "vehicle speed [m/s] (or speed_kmh [km/h])",
    "speed_kmh": "vehicle speed [km/h]",
    "P_N": "(8,) wheel vertical loads [N], dofs.WHEEL_NAMES order",
    "Q_N": "(8,) wheel lateral forces [N], +y towards the outer rail",
    "wind_speed_ms": "wind speed U + u [m/s]",
    "yaw_deg": "relative-wind yaw angle [deg]",
    "wind_angle_deg": "wind angle of attack theta_w [deg]",
    "aero": "(5,) F_D [N], F_L [N], M_ov [N m], wind speed [m/s], yaw [deg], as result.aero",
    "wind_to": "+1 wind towards +y (the left rail), -1 the other way (alias: wind_side)",
    "kappa_1m": "signed curvature at the car [1/m], > 0 turns right (if the track varies)",
    "cant_rad": "cant at the car [rad], > 0 raises the left rail",
    "radius_m": "curve radius [m] of a constant curve (first frame wins)",
    "derailment_quotient": "worst-wheel Q/P of the step [-] (plotted as indices/qp/worst)",
    "offload_factor": "worst-wheel offload of the step [-] (indices/offload/worst)",
    "overturn_factor": "worst-wheelset overturn factor of the step [-] (indices/overturn/worst)",
}
_ALIASES = {"wind_side": "wind_to"}
_WORST = {
    "derailment_quotient": f"{paths.QP}/worst",
    "offload_factor": f"{paths.OFFLOAD}/worst",
    "overturn_factor": f"{paths.OVERTURN}/worst",
}
_TRACK_DS_M = 1.0  # [m] sampling of a route's curvature for the drawing (clothoids, R >= 100 m)
_ARRAY_KEYS = {"x": dofs.N_STATE, "P_N": dofs.N_WHEELS, "Q_N": dofs.N_WHEELS, "aero": 5}


def capped_cubic_schedule(episode_id: int) -> bool:
    """Gymnasium's ``capped_cubic_video_schedule``: episodes 0, 1, 8, 27, ... 729, then every
    1000th (re-implemented: gymnasium's module needs moviepy)."""
    if episode_id < 1000:
        return int(round(episode_id ** (1.0 / 3))) ** 3 == episode_id
    return episode_id % 1000 == 0


def _find_simulator(env: Any) -> Any:
    from railwind.physics.simulator import Simulator

    for name in ("sim", "simulator", "_sim", "_simulator"):
        obj = getattr(env, name, None)
        if isinstance(obj, Simulator):
            return obj
    for obj in vars(env).values() if hasattr(env, "__dict__") else ():
        if isinstance(obj, Simulator):
            return obj
    return None


def _simulator_wind(sim: Any) -> dict[str, float]:
    """Wind speed U + u [m/s] at the simulator's time, angle [deg] and side of its wind input."""

    w = getattr(sim, "wind", None)
    out: dict[str, float] = {}
    if w is None:
        return out
    along = np.asarray(w.along_ms, dtype=np.float64)
    if along.size:
        times = w.t0_s + w.dt_s * np.arange(along.size)
        out["wind_speed_ms"] = float(np.interp(sim.t_s, times, along))
    out["wind_angle_deg"] = float(w.angle_deg)
    # the kernel reads the side from the packed parameters (an env may change it per step)
    out["wind_to"] = float(sim.wind_to)
    return out


def _route_track(env: Any, s_lo: float, s_hi: float) -> Any:
    """A sampled Track from ``env.track_geometry(s)`` or ``env.route.sample(s)``, else None."""
    # from s = 0 at least, so that the world origin is the route's origin in every episode
    s = np.arange(min(s_lo, 0.0), max(s_hi, 0.0) + _TRACK_DS_M, _TRACK_DS_M)
    fn = getattr(env, "track_geometry", None)
    route = getattr(env, "route", None)
    if callable(fn):
        kappa, cant = fn(s)[:2]
    elif route is not None and callable(getattr(route, "sample", None)):
        kappa, cant = route.sample(s)[:2]
    else:
        return None
    return Track.sampled(s, kappa, cant)


def _flat_scalars(prefix: str, d: Mapping[str, Any], out: dict[str, float]) -> None:
    for key, v in d.items():
        name = f"{prefix}/{paths_part(str(key))}"
        if isinstance(v, Mapping):
            _flat_scalars(name, v, out)
        elif isinstance(v, (bool, np.bool_)):
            out[name] = float(v)
        elif isinstance(v, (int, float, np.integer, np.floating)):
            out[name] = float(v)
        elif isinstance(v, np.ndarray) and v.ndim == 0 and np.issubdtype(v.dtype, np.number):
            out[name] = float(v)


def paths_part(key: str) -> str:
    """An info key as one entity path part (rerun's escaping, e.g. ``/`` -> ``\\/``)."""
    import rerun as rr

    return rr.escape_entity_path_part(key)


def _frame_column(frames: list[dict[str, Any]], key: str) -> np.ndarray | None:
    """The ``key`` of every frame stacked, or None if no frame has it."""
    # a channel some frames lack (the reset frame has no wheel forces) is NaN there
    have = [f[key] for f in frames if key in f]
    if not have:
        return None
    blank = np.full(np.shape(have[0]), math.nan)
    return np.array([f.get(key, blank) for f in frames], dtype=np.float64)


def _step_dt(env: Any) -> float:
    """The env's control step [s]: its ``dt``, else 1 / ``render_fps``, else 1."""
    dt = getattr(env.unwrapped, "dt", None)
    if dt is None:
        fps = env.metadata.get("render_fps") if env.metadata else None
        dt = 1.0 / fps if fps else 1.0
    return float(dt)


def _index_summary(
    t: np.ndarray, P: np.ndarray | None, Q: np.ndarray | None, params: VehicleParams
) -> dict[str, Any]:
    """:func:`railwind.criteria.summarize` of the episode's per-step wheel forces, if defined."""
    if P is None or Q is None or t.size < 2:
        return {}
    try:
        return criteria.summarize(
            t, P, Q, params.static_wheel_load_N, window_start_s=float(t[0]), dt_s=float(np.median(np.diff(t)))
        )
    except (ParameterError, ValueError):
        return {}


def _episode_track(
    env: Any,
    params: VehicleParams,
    s_m: np.ndarray | None,
    kappa: np.ndarray | None,
    cant: np.ndarray | None,
    radius: float,
    cant_rad: float,
) -> Track:
    """The drawn track of an episode over the car's arc lengths ``s_m`` [m]."""
    # the track: the env's route or track_geometry, else per-step kappa/cant, else constant
    track = None
    if s_m is not None and np.isfinite(s_m).any():
        g = params.geometry
        reach = g.l_c_m + g.l_w_m + 25.0  # [m] past the end wheelsets, as the drawing
        lo, hi = float(np.nanmin(s_m)) - reach, float(np.nanmax(s_m)) + reach
        track = _route_track(env, lo, hi)
        if track is None and kappa is not None and cant is not None:
            ok = np.isfinite(s_m) & np.isfinite(kappa) & np.isfinite(cant)
            su, first = np.unique(s_m[ok], return_index=True)
            if su.size >= 2:  # held at the end values over the drawn margins
                k_s, c_s = kappa[ok][first], cant[ok][first]
                track = Track.sampled(
                    np.concatenate([[min(lo, su[0] - 1.0)], su, [max(hi, su[-1] + 1.0)]]),
                    np.concatenate([k_s[:1], k_s, k_s[-1:]]),
                    np.concatenate([c_s[:1], c_s, c_s[-1:]]),
                )
    if track is None:  # a constant curve: the first per-step value, else the constants

        def first(v: np.ndarray | None, default: float) -> float:
            ok = v[np.isfinite(v)] if v is not None else np.empty(0)
            return float(ok[0]) if ok.size else default

        k0 = first(kappa, 0.0 if math.isinf(radius) else 1.0 / radius)
        track = Track(k0, first(cant, cant_rad))
    return track


class RecordRerun(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Record selected episodes of an env to ``.rrd`` files (one per episode), headless.

    Modelled on :class:`gymnasium.wrappers.RecordVideo`: ``episode_trigger`` picks the episodes
    (default: 0, 1, 8, 27, ..., 729, then every 1000th), files are named
    ``{name_prefix}-episode-{n}.rrd`` in the folder ``path``.

    Parameters
    ----------
    env : gymnasium.Env
        The env to record; see the module docstring for what it should expose.
    path : str or PathLike
        Folder for the recordings (created).
    episode_trigger : callable, optional
        ``episode_id -> bool``: record this episode (ids count resets from 0).
    name_prefix : str
        File name prefix.
    decimate : int
        Keep every n-th step in the file (the first and last are always kept).
    max_steps : int, optional
        Stop recording an episode after this many steps (the file holds the first ones).
    exaggeration, irregularity_exaggeration, wind_arrow_m_per_ms
        Drawing factors, as in :func:`railwind.telemetry.record_result`.
    record_obs : bool
        Also record the observation components as ``env/obs/<i>`` (1-D observations only).

    Attributes
    ----------
    episode_id : int
        Id of the current episode (-1 before the first reset).
    recording : bool
        Whether the current episode is being recorded.
    recorded_paths : list of pathlib.Path
        Files written so far.

    Examples
    --------
    >>> import gymnasium as gym
    >>> from railwind.telemetry import RecordRerun
    >>> env = RecordRerun(gym.make("railwind/SpeedAdvisory-v0"), "runs/rrd",
    ...                   episode_trigger=lambda e: e % 100 == 0, decimate=2)  # doctest: +SKIP
    """

    def __init__(
        self,
        env: gym.Env,
        path: str | os.PathLike,
        episode_trigger: Callable[[int], bool] | None = None,
        *,
        name_prefix: str = "railwind",
        decimate: int = 1,
        max_steps: int | None = None,
        exaggeration: float = DEFAULT_EXAGGERATION,
        irregularity_exaggeration: float | None = None,
        wind_arrow_m_per_ms: float = DEFAULT_WIND_ARROW_M_PER_MS,
        record_obs: bool = False,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            path=str(path),
            episode_trigger=episode_trigger,
            name_prefix=name_prefix,
            decimate=decimate,
            max_steps=max_steps,
            exaggeration=exaggeration,
            irregularity_exaggeration=irregularity_exaggeration,
            wind_arrow_m_per_ms=wind_arrow_m_per_ms,
            record_obs=record_obs,
        )
        gym.Wrapper.__init__(self, env)
        if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or decimate < 1:
            raise ParameterError(f"decimate={decimate!r} must be an integer >= 1")
        if max_steps is not None and (not isinstance(max_steps, (int, np.integer)) or max_steps < 1):
            raise ParameterError(f"max_steps={max_steps!r} must be None or an integer >= 1")
        if episode_trigger is not None and not callable(episode_trigger):
            raise TypeError(f"episode_trigger={episode_trigger!r} must be callable or None")
        self.folder = Path(path)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.episode_trigger = episode_trigger or capped_cubic_schedule
        self.name_prefix = name_prefix
        self.decimate = int(decimate)
        self.max_steps = max_steps
        self.draw = dict(
            exaggeration=exaggeration,
            irregularity_exaggeration=irregularity_exaggeration,
            wind_arrow_m_per_ms=wind_arrow_m_per_ms,
        )
        self.record_obs = record_obs
        self.episode_id = -1
        self.recording = False
        self.recorded_paths: list[Path] = []
        self._frames: list[dict[str, Any]] = []
        self._constants: dict[str, Any] = {}
        self._step_in_episode = 0
        self._return = 0.0
        self._ended: dict[str, bool] = {}

    # -- gymnasium API ------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = super().reset(seed=seed, options=options)
        if self.recording:
            self._write()
        self.episode_id += 1
        self._step_in_episode = 0
        self._return = 0.0
        self.recording = bool(self.episode_trigger(self.episode_id))
        if self.recording:
            self._frames = []
            self._constants = {}
            self._ended = {"terminated": False, "truncated": False}
            self._capture(obs, info, reward=math.nan, action=None)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        self._step_in_episode += 1
        self._return += float(reward)
        if self.recording:
            self._capture(obs, info, reward=float(reward), action=action)
            self._ended = {"terminated": bool(terminated), "truncated": bool(truncated)}
            full = self.max_steps is not None and self._step_in_episode >= self.max_steps
            if terminated or truncated or full:
                self._write()
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        if self.recording:
            self._write()
        super().close()

    # -- capture ------------------------------------------------------------------------------

    def _capture(self, obs: Any, info: Mapping[str, Any], *, reward: float, action: Any) -> None:
        u = self.env.unwrapped
        frame: dict[str, Any] = {"step": self._step_in_episode, "reward": reward}
        hook = getattr(u, "telemetry_frame", None)
        src: dict[str, Any] = dict(hook()) if callable(hook) else {}
        for key in FRAME_KEYS:
            if key not in src and key in info:
                src[key] = info[key]
        for alias, key in _ALIASES.items():
            if key not in src and alias in info:
                src[key] = info[alias]
        sim = _find_simulator(u)
        if sim is not None:
            src.setdefault("x", sim.x)
            src.setdefault("t_s", sim.t_s)
            src.setdefault("s_m", sim.s_m)
            self._constants.setdefault("params", sim.params)
            self._constants.setdefault("irregularities", sim.irregularities)
            for key, value in _simulator_wind(sim).items():
                src.setdefault(key, value)
        for attr in ("params", "irregularities", "radius_m", "cant_rad"):
            v = getattr(u, attr, None)
            if v is not None:
                self._constants.setdefault(attr, v)
        if "radius_m" in src:
            self._constants.setdefault("radius_m", src.pop("radius_m"))
        if "cant_rad" in src:  # also a constant fallback for a constant curve
            self._constants.setdefault("cant_rad", src["cant_rad"])
        for key, width in _ARRAY_KEYS.items():
            if key in src:
                a = np.asarray(src[key], dtype=np.float64).ravel()
                if a.size != width:
                    raise ParameterError(f"frame key {key!r} must have {width} values, got {a.size}")
                frame[key] = a.copy()
        for key in (
            "t_s",
            "s_m",
            "speed_ms",
            "speed_kmh",
            "wind_speed_ms",
            "yaw_deg",
            "wind_angle_deg",
            "wind_to",
            "kappa_1m",
            "cant_rad",
            *_WORST,
        ):
            if key in src and src[key] is not None:
                try:
                    frame[key] = float(src[key])
                except (TypeError, ValueError):
                    pass
        scalars: dict[str, float] = {}
        rest = {k: v for k, v in info.items() if k not in FRAME_KEYS and k not in _ALIASES}
        _flat_scalars(paths.ENV_INFO, rest, scalars)
        if action is not None:
            for i, a in enumerate(np.asarray(action, dtype=np.float64).ravel()):
                scalars[f"{paths.ENV_ACTION}/{i}"] = float(a)
        if self.record_obs:
            o = np.asarray(obs)
            if o.ndim == 1 and np.issubdtype(o.dtype, np.number):
                for i, v in enumerate(o):
                    scalars[f"env/obs/{i}"] = float(v)
        frame["scalars"] = scalars
        self._frames.append(frame)

    # -- writing ------------------------------------------------------------------------------

    def _trajectory(self) -> Trajectory:
        frames = self._frames
        step = np.array([f["step"] for f in frames], dtype=np.int64)

        def column(key: str) -> np.ndarray | None:
            return _frame_column(frames, key)

        t = column("t_s")
        if t is None:
            t = step * _step_dt(self.env)
        speed_kmh = column("speed_kmh")
        if speed_kmh is None and (v := column("speed_ms")) is not None:
            speed_kmh = 3.6 * v
        aero = column("aero")
        wind, yaw = column("wind_speed_ms"), column("yaw_deg")
        if aero is not None:
            wind = aero[:, 3] if wind is None else wind
            yaw = aero[:, 4] if yaw is None else yaw
        scalar_keys = sorted({k for f in frames for k in f["scalars"]})
        scalars = {k: np.array([f["scalars"].get(k, math.nan) for f in frames]) for k in scalar_keys}
        scalars[paths.ENV_REWARD] = np.array([f["reward"] for f in frames])
        c = self._constants
        params = c.get("params")
        if not isinstance(params, VehicleParams):
            params = VehicleParams()
        spec = getattr(self.env, "spec", None)
        title = (
            f"{spec.id if spec is not None else type(self.env.unwrapped).__name__} episode {self.episode_id}"
        )
        P, Q = column("P_N"), column("Q_N")
        summary: dict[str, Any] = {
            "episode": self.episode_id,
            "steps": int(step[-1]),
            "return": self._return,
            **self._ended,
        }
        summary.update(_index_summary(t, P, Q, params))
        radius = c.get("radius_m", math.inf)
        radius = float(radius) if radius and radius > 0 else math.inf
        for key, ent in _WORST.items():
            if (v := column(key)) is not None:
                scalars[ent] = v
                if np.isfinite(v).any():
                    summary[f"episode_max_{key}"] = float(np.nanmax(v))
        kappa, cant = column("kappa_1m"), column("cant_rad")
        cant0 = float(c.get("cant_rad", 0.0))
        track = _episode_track(self.env.unwrapped, params, column("s_m"), kappa, cant, radius, cant0)
        side = column("wind_to")
        wind_to = (
            np.where(np.isfinite(side), np.sign(side), 1.0) if side is not None else int(c.get("wind_to", 1))
        )
        return Trajectory(
            t_s=t,
            params=params,
            x=column("x"),
            s_m=column("s_m"),
            speed_kmh=speed_kmh,
            P_N=P,
            Q_N=Q,
            wind_speed_ms=wind,
            yaw_deg=yaw,
            wind_angle_deg=column("wind_angle_deg"),
            aero=aero[:, :3] if aero is not None else None,
            radius_m=radius,
            cant_rad=float(track.cant_rad),
            track=track,
            wind_to=wind_to,
            irregularities=c.get("irregularities"),
            step=step,
            scalars=scalars,
            summary=summary,
            title=title,
        )

    def _write(self) -> None:
        self.recording = False
        if not self._frames:
            return
        target = self.folder / f"{self.name_prefix}-episode-{self.episode_id}.rrd"
        traj = self._trajectory()
        self._frames = []
        write_trajectory(traj, target, stride=self.decimate, **self.draw)
        self.recorded_paths.append(target)
