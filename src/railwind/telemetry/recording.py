"""Write a run (a :class:`~railwind.simulation.SimulationResult` or an env episode) to ``.rrd``.

Everything time-dependent goes out with ``send_columns``, one call per entity per run (no
``rr.log`` per step); geometry, styles and the summary are logged once as static data. The file is
written headless to a temporary name next to ``path`` and renamed when complete, so a reader or a
resumed sweep never sees half a recording.

What the recording holds (entity paths in :mod:`railwind.telemetry.paths`):

* 3D, in a world frame that follows the curve or route (:mod:`railwind.telemetry.geometry`):
  both rails with the irregularities times ``irregularity_exaggeration``, sleepers every 3 m, the
  car body, two bogie frames and four wheelsets as boxes posed from the 31 DOFs times
  ``exaggeration``, each wheel coloured by ``max(Q/P, dP/P_s) / 0.8`` (green 0, yellow 0.75,
  red >= 1 or lifted), a wind arrow of ``wind_arrow_m_per_ms`` metres per m/s of the current wind
  speed U + u pointing where the wind blows to.
* Time series: Q/P (instantaneous and 0.05 s trailing mean) and offload per wheel, signed
  overturn factor per wheelset, with the 0.8 limits; wheel forces P, Q; the 31 DOFs by name;
  speed, arc length; wind speed, relative-wind yaw angle and wind angle of attack; aerodynamic
  loads.
* A blueprint: the 3D view (camera tracking the car) beside the Q/P, offload and overturn plots,
  with tabs for wind, speed, Q/P mean, forces, DOFs and the summary.
"""

from __future__ import annotations

import json
import math
import os
import uuid
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from railwind import criteria
from railwind.errors import ParameterError, check_range
from railwind.physics import dofs
from railwind.physics.params import VehicleParams
from railwind.telemetry import geometry as geo
from railwind.telemetry import paths

if TYPE_CHECKING:  # pragma: no cover
    from railwind.physics.irregularities import IrregularityProfile
    from railwind.simulation import SimulationResult

__all__ = [
    "DEFAULT_DISPLAY_RATE_HZ",
    "DEFAULT_EXAGGERATION",
    "DEFAULT_WIND_ARROW_M_PER_MS",
    "Trajectory",
    "trajectory_from_result",
    "decimation_stride",
    "record_result",
    "sweep_case_name",
    "write_trajectory",
    "default_blueprint",
]

#: Default display rate [Hz]: 2000 Hz integration samples are thinned to this (one in 40).
DEFAULT_DISPLAY_RATE_HZ = 50.0
#: Default factor on the DOFs' displacements and angles (and, unless set, the irregularities).
DEFAULT_EXAGGERATION = 10.0
#: Default wind arrow length per wind speed [m per m/s] (17.2 m/s -> 8.6 m, car width 3.38 m).
DEFAULT_WIND_ARROW_M_PER_MS = 0.5
TRACK_DS_M = 0.25  # [m] rail polyline spacing (shortest irregularity wavelength 1 m)
SLEEPER_SPACING_M = 3.0  # [m] visual only (real sleepers are 0.6 m apart)
TRACK_MARGIN_M = 20.0  # [m] rail drawn beyond the first and last wheelset positions
LIMIT = criteria.LIMIT

Array = NDArray[np.float64]


@dataclass
class Trajectory:
    """Time histories to record, at any sample rate, every channel but time optional.

    Attributes
    ----------
    t_s : ndarray (n,)
        Simulated time [s].
    params : VehicleParams
        Geometry of the drawing and the static wheel load P_s of the indices.
    x : ndarray (n, 62), optional
        States in DOF-map order; without it there is no 3D vehicle and no DOF plots.
    s_m : ndarray (n,), optional
        Arc length of the car CG [m]; default ``speed * t``.
    speed_kmh : ndarray (n,), optional
        Vehicle speed [km/h].
    P_N, Q_N : ndarray (n, 8), optional
        Wheel vertical and lateral forces [N], wheels in ``dofs.WHEEL_NAMES`` order.
    wind_speed_ms, yaw_deg, wind_angle_deg : ndarray (n,), optional
        Wind speed U + u [m/s], relative-wind yaw angle [deg], angle of attack theta_w [deg].
    aero : ndarray (n, 3), optional
        F_D [N], F_L [N], M_ov [N m].
    radius_m, cant_rad : float
        Curve radius [m] (``inf`` tangent) and cant [rad] of a constant curve.
    track : Track, optional
        A varying track (a route); overrides ``radius_m`` and ``cant_rad``.
    wind_to : int or ndarray (n,)
        +1: the wind blows towards +y (the outer rail of a right-hand curve), -1 the other way.
    irregularities : IrregularityProfile, optional
        Rail profiles; None draws a perfect track.
    step : ndarray (n,) of int, optional
        Env step index (adds the ``step`` sequence timeline).
    scalars : dict
        Extra time series, entity path -> (n,) values (env reward, actions, info terms).
    summary : dict, optional
        Headline figures shown in the ``summary`` document.
    title : str
        Recording name shown in the viewer.
    """

    t_s: Array
    params: VehicleParams = field(default_factory=VehicleParams)
    x: Array | None = None
    s_m: Array | None = None
    speed_kmh: Array | None = None
    P_N: Array | None = None
    Q_N: Array | None = None
    wind_speed_ms: Array | None = None
    yaw_deg: Array | None = None
    wind_angle_deg: Array | None = None
    aero: Array | None = None
    radius_m: float = math.inf
    cant_rad: float = 0.0
    track: geo.Track | None = None
    wind_to: int | Array = 1
    irregularities: IrregularityProfile | None = None
    step: NDArray[np.int64] | None = None
    scalars: dict[str, Array] = field(default_factory=dict)
    summary: dict | None = None
    title: str = "railwind"

    def __post_init__(self) -> None:
        self.t_s = np.asarray(self.t_s, dtype=np.float64).ravel()
        n = self.t_s.size
        if n < 1:
            raise ParameterError("t_s must hold at least one sample, got an empty array")
        for name, width in (
            ("x", dofs.N_STATE),
            ("P_N", dofs.N_WHEELS),
            ("Q_N", dofs.N_WHEELS),
            ("aero", 3),
        ):
            v = getattr(self, name)
            if v is not None:
                v = np.asarray(v, dtype=np.float64)
                if v.shape != (n, width):
                    raise ParameterError(f"{name} must have shape ({n}, {width}), got {v.shape}")
                setattr(self, name, v)
        for name in ("s_m", "speed_kmh", "wind_speed_ms", "yaw_deg", "wind_angle_deg"):
            v = getattr(self, name)
            if v is not None:
                v = np.broadcast_to(np.asarray(v, dtype=np.float64), (n,))
                setattr(self, name, v)
        for key, v in self.scalars.items():
            a = np.asarray(v, dtype=np.float64)
            if a.shape != (n,):
                raise ParameterError(f"scalars[{key!r}] must have shape ({n},), got {a.shape}")
            self.scalars[key] = a
        if self.step is not None:
            self.step = np.asarray(self.step, dtype=np.int64).ravel()
            if self.step.shape != (n,):
                raise ParameterError(f"step must have shape ({n},), got {self.step.shape}")
        if np.ndim(self.wind_to) > 0:
            side = np.asarray(self.wind_to, dtype=np.float64).ravel()
            if side.shape != (n,):
                raise ParameterError(f"wind_to must be +-1 or have shape ({n},), got {side.shape}")
            self.wind_to = side
        if not (self.radius_m > 0):
            raise ParameterError(f"radius_m={self.radius_m!r} must be > 0 (inf for tangent track)")

    @property
    def n(self) -> int:
        return int(self.t_s.size)

    @property
    def geometry(self) -> geo.Track:
        """The track: ``track`` if given, else the constant curve ``radius_m``, ``cant_rad``."""
        return self.track if self.track is not None else geo.Track.curve(self.radius_m, self.cant_rad)

    def car_arc_length_m(self) -> Array:
        """Arc length of the car CG [m]: ``s_m``, else integrated from the speed, else 0."""
        if self.s_m is not None:
            return self.s_m
        if self.speed_kmh is not None:
            v = self.speed_kmh / 3.6
            dt = np.diff(self.t_s, prepend=self.t_s[0])
            return self.t_s[0] * v[0] + np.cumsum(v * dt)
        return np.zeros(self.n)


def trajectory_from_result(result: SimulationResult) -> Trajectory:
    """The :class:`Trajectory` of a :func:`railwind.simulate` result (all samples).

    The car CG is at s = 0 at t = 0 and the speed is constant (spec §6.2), so ``s = V t``. The
    irregularities are ``result.irregularities`` when the result carries them, else a perfect
    track is drawn (the summary says so).
    """
    cfg = result.config
    v_kmh = float(cfg["speed_kmh"])
    t = np.asarray(result.t_s, dtype=np.float64)
    n = t.size
    irr = getattr(result, "irregularities", None)
    summary = dict(result.summary)
    if irr is None and cfg.get("irregularities", "none") != "none":
        summary["note"] = "result has no irregularity profile: the track is drawn perfect"
    aero = np.asarray(result.aero, dtype=np.float64)
    return Trajectory(
        t_s=t,
        params=result.params,
        x=result.x,
        s_m=v_kmh / 3.6 * t,
        speed_kmh=np.full(n, v_kmh),
        P_N=result.P_N,
        Q_N=result.Q_N,
        wind_speed_ms=aero[:, 3],
        yaw_deg=aero[:, 4],
        wind_angle_deg=np.full(n, float(cfg.get("wind_angle_deg", 90.0))),
        aero=aero[:, :3],
        radius_m=float(cfg.get("radius_m", math.inf)),
        cant_rad=float(cfg.get("cant_rad", 0.0)),
        wind_to=int(cfg.get("wind_to", 1)),
        irregularities=irr,
        summary=summary,
        title=sweep_case_name(cfg),
    )


def decimation_stride(t_s: Array, display_rate_hz: float | None) -> int:
    """Keep one sample in ``stride`` so that the rate is at most ``display_rate_hz`` [Hz].

    ``None`` keeps every sample. The sample interval is the median of ``diff(t_s)``.
    """
    if display_rate_hz is None or t_s.size < 2:
        return 1
    rate = check_range("display_rate_hz", display_rate_hz, 0.0, None, unit="Hz")
    dt = float(np.median(np.diff(t_s)))
    if not dt > 0:
        return 1
    return max(1, int(math.floor(1.0 / (rate * dt) + 1e-9)))


def _rows(n: int, stride: int) -> NDArray[np.intp]:
    """Every ``stride``-th sample from the first, plus the last one (so the time range is whole)."""
    idx = np.arange(0, n, stride)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


# ----------------------------------------------------------------------------------------------
# Styling
# ----------------------------------------------------------------------------------------------

_WHEELSET_RGB = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189))
_LIMIT_RGB = (200, 0, 0)
_CAR_RGBA = (170, 180, 195, 70)
_BOGIE_RGBA = (80, 80, 90, 255)
_AXLE_RGBA = (120, 120, 120, 255)
_RAIL_RGB = (90, 90, 100)
_SLEEPER_RGB = (150, 120, 90)
_WIND_RGB = (40, 130, 230)
_WORST_RGB = (30, 30, 30)


def _wheel_rgb(k: int) -> tuple[int, int, int]:
    """Series colour of wheel k: the wheelset's hue, L solid, R lighter."""
    r, g, b = _WHEELSET_RGB[k // 2]
    if k % 2 == 1:
        r, g, b = (int(c + 0.45 * (255 - c)) for c in (r, g, b))
    return r, g, b


def default_blueprint(
    *,
    vehicle: bool = True,
    env: bool = False,
    look_at_m: tuple[float, float, float] | None = None,
) -> Any:
    """The layout: 3D view (camera tracking the car) beside the index plots, tabs below.

    Parameters
    ----------
    vehicle : bool
        Include the 3D view and the DOF plots.
    env : bool
        Include a tab with the env's reward, actions and info terms.
    look_at_m : tuple of float, optional
        World position of the car at the start [m]: the camera starts 30 m behind it, 22 m
        to its right (-y, the inner-rail side) and 12 m up, looking at it, then follows the car.
    """
    import rerun.blueprint as rrb

    def series(name: str, origin: str | None = None, contents: Any = None):
        # no fixed y range: an exceedance must be visible without zooming (the limit lines keep
        # 0.8 inside the auto-fitted range)
        kw: dict[str, Any] = {"name": name, "plot_legend": rrb.PlotLegend(visible=True)}
        if origin is not None:
            kw["origin"] = origin
        if contents is not None:
            kw["contents"] = contents
        return rrb.TimeSeriesView(**kw)

    indices = rrb.Vertical(
        series(f"Q/P per wheel (limit {LIMIT:g})", paths.QP),
        series(f"offload dP/Ps per wheel (limit {LIMIT:g})", paths.OFFLOAD),
        series(f"overturn factor D per wheelset (limits ±{LIMIT:g})", paths.OVERTURN),
    )
    tabs = [
        series("wind speed U+u [m/s]", contents=[paths.WIND_SPEED]),
        series("wind direction [deg]", contents=[paths.WIND_YAW, paths.WIND_ANGLE]),
        series("speed [km/h]", contents=[paths.SPEED_KMH]),
        series("Q/P 0.05 s mean", paths.QP_MEAN),
        series("wheel load P [N]", paths.FORCES_P),
        series("lateral force Q [N]", paths.FORCES_Q),
        series("aero loads", "aero"),
    ]
    if vehicle:
        for d in dofs.BODY_DOFS:
            unit = "m" if d in ("y", "z") else "rad"
            names = [paths.dof(n) for n in dofs.DOF_NAMES if n.endswith(f".{d}")]
            tabs.append(series(f"DOF {d} [{unit}]", contents=names))
    if env:
        tabs.append(series("env reward, actions, info", "env"))
    tabs.append(rrb.TextDocumentView(origin=paths.SUMMARY, name="summary"))
    right = rrb.Vertical(indices, rrb.Tabs(*tabs), row_shares=[3, 2])
    eye: dict[str, Any] = {}
    if look_at_m is not None:
        cx, cy, cz = (float(v) for v in look_at_m)
        eye = dict(
            position=[cx - 30.0, cy - 22.0, cz + 12.0],
            look_target=[cx, cy, cz],
            eye_up=[0.0, 0.0, 1.0],
        )
    if vehicle:
        view3d = rrb.Spatial3DView(
            name="vehicle on the track",
            origin="/",
            contents=[f"{paths.TRACK}/**", f"{paths.VEHICLE}/**", paths.WIND_ARROW],
            eye_controls=rrb.EyeControls3D(tracking_entity=paths.body(dofs.CAR), **eye),
        )
        layout = rrb.Horizontal(view3d, right, column_shares=[3, 2])
    else:
        layout = right
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=paths.TIMELINE), collapse_panels=False)


# ----------------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------------


def _summary_markdown(traj: Trajectory, opts: Mapping[str, Any]) -> str:
    lines = [f"# {traj.title}", ""]
    s = traj.summary or {}
    heads = (
        ("derailment quotient Q/P (0.05 s mean)", "max_derailment_quotient"),
        ("offload factor dP/Ps", "max_offload_factor"),
        ("overturn factor D", "max_overturn_factor"),
    )
    if any(k in s for _, k in heads):
        lines += ["| index | max | where | when [s] | limit |", "|---|---|---|---|---|"]
        for label, key in heads:
            v = s.get(key)
            where = s.get(f"{key}_wheel") or s.get(f"{key}_wheelset") or ""
            when = s.get(f"{key}_time_s")
            lines.append(
                f"| {label} | {'-' if v is None else f'{v:.3f}'} | {where} | "
                f"{'' if when is None else f'{when:.2f}'} | {LIMIT} |"
            )
        lines += ["", f"outcome: **{s.get('outcome', '?')}**, safe: {s.get('safe', '?')}", ""]
    lines += [
        "## Drawing",
        f"- DOF displacements and angles x{opts['exaggeration']:g}; "
        f"rail irregularities x{opts['irregularity_exaggeration']:g}.",
        f"- Wheel colour: max(Q/P, dP/Ps) / {LIMIT:g} -- green 0, yellow 0.75, red >= 1 (or lifted).",
        f"- Wind arrow: {opts['wind_arrow_m_per_ms']:g} m per m/s of U + u, pointing where the "
        "wind blows to.",
        f"- One sample in {opts['stride']} of the run ({opts['rate_hz']:.4g} Hz shown).",
        "",
        "## Settings",
        "```json",
        json.dumps(
            {k: v for k, v in s.items() if not k.startswith("max_")},
            indent=1,
            sort_keys=True,
            default=str,
        ),
        "```",
    ]
    return "\n".join(lines)


def _send_series(rec: Any, entity: str, index: list[Any], values: Array) -> None:
    import rerun as rr

    rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=values))


def _style(name: str, rgb: tuple[int, int, int], width: float = 1.5) -> Any:
    """Static SeriesLines columns; built once and sent to every entity that shares them."""
    import rerun as rr

    return rr.SeriesLines.columns(colors=[rgb], names=[name], widths=[width])


def _send_style(rec: Any, entity: str, style: Any) -> None:
    # send_columns without an index writes static data, ~6x cheaper than rr.log(static=True)
    rec.send_columns(entity, indexes=[], columns=style)


def _log_track(rec: Any, traj: Trajectory, s_car: Array, k_irr: float) -> None:
    import rerun as rr

    p = traj.params
    stations = [geo.body_station_m(b, p) for b in geo.BODIES]
    lo = float(np.nanmin(s_car)) + min(stations) - TRACK_MARGIN_M
    hi = float(np.nanmax(s_car)) + max(stations) + TRACK_MARGIN_M
    n = max(2, int(math.ceil((hi - lo) / TRACK_DS_M)) + 1)
    s = np.linspace(lo, hi, n)
    if traj.irregularities is not None:
        irr, _ = traj.irregularities.evaluate(s)
    else:
        irr = np.zeros((4, n))
    a = p.wheelset.a_m
    tk = traj.geometry
    zeros = np.zeros(n)
    rails = {}
    for side, sign, row in (("L", 1.0, 0), ("R", -1.0, 1)):
        local = np.stack([zeros, sign * a + k_irr * irr[row], k_irr * irr[2 + row]], axis=1)
        rails[side] = local
        world = geo.track_to_world(s, local, tk)
        rec.log(
            paths.RAIL[side],
            rr.LineStrips3D([world], radii=[0.035], colors=[_RAIL_RGB]),
            static=True,
        )
    # sleepers: a strip across both rails every SLEEPER_SPACING_M, a little below the rail top
    j = np.arange(0, n, max(1, int(round(SLEEPER_SPACING_M / TRACK_DS_M))))
    ends = []
    for side, sign in (("R", -1.0), ("L", 1.0)):
        e = rails[side][j].copy()
        e[:, 1] += sign * 0.45
        e[:, 2] -= 0.12
        ends.append(geo.track_to_world(s[j], e, tk))
    strips = np.stack(ends, axis=1)  # (m, 2, 3)
    rec.log(paths.SLEEPERS, rr.LineStrips3D(strips, radii=[0.05], colors=[_SLEEPER_RGB]), static=True)


def _log_vehicle(
    rec: Any,
    traj: Trajectory,
    rows: NDArray[np.intp],
    index: list[Any],
    s_car: Array,
    k: float,
    criticality: Array | None,
) -> None:
    import rerun as rr

    p = traj.params
    g, w, c = p.geometry, p.wheelset, p.car
    x = traj.x[rows]
    for body in geo.BODIES:
        ent = paths.body(body)
        tr, q = geo.body_poses(body, x, s_car, p, traj.geometry, exaggeration=k)
        rec.send_columns(ent, indexes=index, columns=rr.Transform3D.columns(translation=tr, quaternion=q))
    # static shapes in the body frames (send_columns without an index = static, one row)
    floor = g.h_s_m + 0.2  # [m] above top of rail: visual choice (the model has no floor)
    top = max(c.height_m, floor + 0.5)
    boxes = rr.Boxes3D.columns
    car = boxes(
        half_sizes=[[c.length_m / 2, c.width_m / 2, (top - floor) / 2]],
        centers=[[0.0, 0.0, (top + floor) / 2 - g.h_c_m]],
        colors=[_CAR_RGBA],
        fill_mode=["transparentfillmajorwireframe"],
        radii=[0.02],
        labels=["car"],
        show_labels=[False],
    )
    rec.send_columns(paths.body(dofs.CAR), indexes=[], columns=car)
    for b in dofs.BOGIES:
        frame = boxes(
            half_sizes=[[g.l_w_m + 0.5, g.d_p_m + 0.1, 0.12]],
            colors=[_BOGIE_RGBA],
            fill_mode=["majorwireframe"],
            radii=[0.03],
            labels=[b],
            show_labels=[False],
        )
        rec.send_columns(paths.body(b), indexes=[], columns=frame)
    for ws in dofs.WHEELSETS:
        axle = boxes(half_sizes=[[0.06, w.a_m, 0.06]], colors=[_AXLE_RGBA], labels=[ws], show_labels=[False])
        rec.send_columns(paths.body(ws), indexes=[], columns=axle)
    for kk, wh in enumerate(dofs.WHEEL_NAMES):
        ent = paths.wheel(wh)
        sign = 1.0 if wh.endswith("L") else -1.0
        offset = rr.Transform3D.columns(translation=[[0.0, sign * w.a_m, 0.0]])
        rec.send_columns(ent, indexes=[], columns=offset)
        disc = boxes(half_sizes=[[w.r0_m, 0.07, w.r0_m]], labels=[wh], show_labels=[False])
        rec.send_columns(ent, indexes=[], columns=disc)
        if criticality is not None:
            colours = geo.criticality_rgba(criticality[:, kk])
        else:
            colours = np.full(rows.size, 0x606060FF, dtype=np.uint32)
        rec.send_columns(ent, indexes=index, columns=rr.Boxes3D.columns(colors=colours))


def _log_wind_arrow(
    rec: Any,
    traj: Trajectory,
    rows: NDArray[np.intp],
    index: list[Any],
    s_car: Array,
    scale: float,
) -> None:
    import rerun as rr

    p = traj.params
    speed = np.nan_to_num(traj.wind_speed_ms[rows])
    theta = np.radians(traj.wind_angle_deg[rows] if traj.wind_angle_deg is not None else 90.0)
    theta = np.broadcast_to(theta, speed.shape)
    side = np.broadcast_to(np.asarray(traj.wind_to, dtype=np.float64), (traj.n,))[rows]
    d_loc = np.stack([np.cos(theta), side * np.sin(theta), np.zeros_like(theta)], axis=1)
    # tip on the car body's outline (box support function in the track plane), at CG height
    reach = np.abs(d_loc[:, 0]) * p.car.length_m / 2 + np.abs(d_loc[:, 1]) * p.car.width_m / 2
    vec_loc = d_loc * (scale * speed)[:, None]
    tip_loc = -d_loc * (reach + 0.3)[:, None]
    tip_loc[:, 2] = p.geometry.h_c_m
    # horizontal wind: heading only, no cant
    tip = geo.track_to_world(s_car, tip_loc, traj.geometry, level=True)
    base = geo.track_to_world(s_car, tip_loc - vec_loc, traj.geometry, level=True)
    rec.send_columns(
        paths.WIND_ARROW,
        indexes=index,
        columns=rr.Arrows3D.columns(
            origins=base,
            vectors=tip - base,
            radii=np.full(rows.size, 0.15, dtype=np.float32),
            colors=np.full(
                rows.size,
                (_WIND_RGB[0] << 24) | (_WIND_RGB[1] << 16) | (_WIND_RGB[2] << 8) | 255,
                dtype=np.uint32,
            ),
        ),
    )


def _check_options(
    traj: Trajectory,
    exaggeration: float,
    irregularity_exaggeration: float | None,
    display_rate_hz: float | None,
    stride: int | None,
    wind_arrow_m_per_ms: float,
) -> tuple[float, float, float, int]:
    """The validated (exaggeration, irregularity exaggeration, arrow scale, stride) of
    :func:`write_trajectory`."""
    k = check_range("exaggeration", exaggeration, 0.0, None, unit="")
    k_irr = (
        k
        if irregularity_exaggeration is None
        else check_range("irregularity_exaggeration", irregularity_exaggeration, 0.0, None, unit="")
    )
    arrow = check_range(
        "wind_arrow_m_per_ms", wind_arrow_m_per_ms, 0.0, None, low_inclusive=True, unit="m/(m/s)"
    )
    if stride is None:
        stride = decimation_stride(traj.t_s, display_rate_hz)
    elif not isinstance(stride, (int, np.integer)) or isinstance(stride, bool) or stride < 1:
        raise ParameterError(f"stride={stride!r} must be an integer >= 1")
    return k, k_irr, arrow, int(stride)


def _log_indices(
    rec: Any,
    traj: Trajectory,
    rows: NDArray[np.intp],
    index: list[Any],
    dt_full: float,
    qp: Array | None,
    off: Array | None,
) -> None:
    """The index plots with their limits, and the wheel forces: one colour per wheel."""
    import rerun as rr

    limit_t = [rr.TimeColumn(paths.TIMELINE, duration=traj.t_s[rows][[0, -1]])]
    worst = {root: f"{root}/worst" in traj.scalars for root in (paths.QP, paths.OFFLOAD, paths.OVERTURN)}
    limits = []
    if qp is not None or worst[paths.QP]:
        limits.append((paths.QP, "limit", LIMIT))
    if off is not None or worst[paths.OFFLOAD]:
        limits.append((paths.OFFLOAD, "limit", LIMIT))
    if off is not None or worst[paths.OVERTURN]:
        limits += [(paths.OVERTURN, "limit_pos", LIMIT), (paths.OVERTURN, "limit_neg", -LIMIT)]
    for root, suffix, value in limits:
        ent = paths.limit(root, suffix)
        label = f"limit {value:+g}" if root == paths.OVERTURN else f"limit {value:g}"
        _send_style(rec, ent, _style(label, _LIMIT_RGB, 2.0))
        _send_series(rec, ent, limit_t, np.full(2, value))
    # one colour per wheel (wheelset hue, R lighter) in every per-wheel plot
    wheel_style = [_style(wh, _wheel_rgb(kk)) for kk, wh in enumerate(dofs.WHEEL_NAMES)]
    if qp is not None:
        qp_mean = criteria.derailment_quotient_moving_average(qp, dt_full) if dt_full > 0 else qp
        for kk, wh in enumerate(dofs.WHEEL_NAMES):
            for root, values in ((paths.QP, qp), (paths.QP_MEAN, qp_mean)):
                _send_style(rec, f"{root}/{wh}", wheel_style[kk])
                _send_series(rec, f"{root}/{wh}", index, values[rows, kk])
    if traj.P_N is not None:
        d = criteria.overturn_factor(traj.P_N, "wheelset")
        for kk, wh in enumerate(dofs.WHEEL_NAMES):
            for root, values in ((paths.OFFLOAD, off), (paths.FORCES_P, traj.P_N)):
                _send_style(rec, f"{root}/{wh}", wheel_style[kk])
                _send_series(rec, f"{root}/{wh}", index, values[rows, kk])
        for j, ws in enumerate(dofs.WHEELSETS):
            _send_style(rec, f"{paths.OVERTURN}/{ws}", _style(ws, _WHEELSET_RGB[j]))
            _send_series(rec, f"{paths.OVERTURN}/{ws}", index, d[rows, j])
    if traj.Q_N is not None:
        for kk, wh in enumerate(dofs.WHEEL_NAMES):
            _send_style(rec, f"{paths.FORCES_Q}/{wh}", wheel_style[kk])
            _send_series(rec, f"{paths.FORCES_Q}/{wh}", index, traj.Q_N[rows, kk])


def _log_channels(
    rec: Any, traj: Trajectory, rows: NDArray[np.intp], index: list[Any], s_car_full: Array
) -> None:
    """The DOFs, the motion, wind and aero channels, and the env's scalars (thinned to ``rows``)."""
    # DOFs by name (unstyled: the viewer names a series by its last path part, "c.phi",
    # and the DOF views' titles carry the units)
    if traj.x is not None:
        for i, name in enumerate(dofs.DOF_NAMES):
            _send_series(rec, paths.dof(name), index, traj.x[rows, i])

    # motion, wind, aero
    single = [
        (paths.SPEED_KMH, "speed [km/h]", traj.speed_kmh),
        (paths.ARC_LENGTH_M, "arc length s [m]", s_car_full),
        (paths.WIND_SPEED, "wind speed U+u [m/s]", traj.wind_speed_ms),
        (paths.WIND_YAW, "relative-wind yaw [deg]", traj.yaw_deg),
        (paths.WIND_ANGLE, "angle of attack theta_w [deg]", traj.wind_angle_deg),
    ]
    if traj.aero is not None:
        single += [(ent, name, traj.aero[:, j]) for j, (name, ent) in enumerate(paths.AERO.items())]
    for i, (ent, name, values) in enumerate(single):
        if values is None:
            continue
        _send_style(rec, ent, _style(name, _WHEELSET_RGB[i % len(_WHEELSET_RGB)]))
        _send_series(rec, ent, index, np.asarray(values, dtype=np.float64)[rows])
    worst_style = _style("worst (env)", _WORST_RGB, 2.0)
    for ent, values in sorted(traj.scalars.items()):  # env terms: default names and colours
        if ent.startswith("indices/") and ent.endswith("/worst"):
            _send_style(rec, ent, worst_style)
        _send_series(rec, ent, index, values[rows])


def write_trajectory(
    traj: Trajectory,
    path: str | os.PathLike,
    *,
    exaggeration: float = DEFAULT_EXAGGERATION,
    irregularity_exaggeration: float | None = None,
    display_rate_hz: float | None = DEFAULT_DISPLAY_RATE_HZ,
    stride: int | None = None,
    wind_arrow_m_per_ms: float = DEFAULT_WIND_ARROW_M_PER_MS,
    application_id: str = "railwind",
    recording_id: str | None = None,
    blueprint: Any = None,
) -> Path:
    """Write ``traj`` to the ``.rrd`` file ``path`` (headless, atomically); return the path.

    Parameters
    ----------
    traj : Trajectory
        The run.
    path : str or PathLike
        Output file, conventionally ``*.rrd``; parent folders are created.
    exaggeration : float
        Factor on the DOF displacements [m] and angles [rad] in the 3D view (> 0).
    irregularity_exaggeration : float, optional
        Factor on the rail irregularities in the 3D view (> 0); default ``exaggeration``, so
        that the wheelsets, whose y and z follow the rails, stay on the drawn rails.
    display_rate_hz : float or None
        Thin the samples to at most this rate [Hz] (None: every sample).
    stride : int, optional
        Keep every ``stride``-th sample instead (overrides ``display_rate_hz``).
    wind_arrow_m_per_ms : float
        Wind arrow length per wind speed [m per m/s].
    application_id, recording_id : str
        Viewer application id and recording id (default: a fresh UUID).
    blueprint : rerun.blueprint.Blueprint, optional
        Layout; default :func:`default_blueprint`.

    Returns
    -------
    pathlib.Path
        ``path``.

    Notes
    -----
    Indices are computed from the full-rate samples before thinning (so the 0.05 s mean is
    exact), then every channel is thinned by the same rows: ``values[::stride]`` plus the last
    sample. Peaks between kept samples are not drawn; ``display_rate_hz=None`` keeps them.
    """
    import rerun as rr

    k, k_irr, arrow, stride = _check_options(
        traj, exaggeration, irregularity_exaggeration, display_rate_hz, stride, wind_arrow_m_per_ms
    )
    rows = _rows(traj.n, stride)
    t = traj.t_s[rows]
    dt_full = float(np.median(np.diff(traj.t_s))) if traj.n > 1 else 0.0
    rate = 1.0 / (dt_full * stride) if dt_full > 0 else float("nan")
    index = [rr.TimeColumn(paths.TIMELINE, duration=t)]
    if traj.step is not None:
        index.append(rr.TimeColumn(paths.STEP_TIMELINE, sequence=traj.step[rows]))
    s_car_full = traj.car_arc_length_m()
    s_car = s_car_full[rows]

    # indices at full rate, then thinned
    P_s = traj.params.static_wheel_load_N
    qp = off = crit = None
    if traj.P_N is not None:
        off = criteria.offload_factor(traj.P_N, P_s)
        if traj.Q_N is not None:
            qp = criteria.derailment_quotient(traj.P_N, traj.Q_N, P_s)
            crit = geo.criticality(qp, off)[rows]
        else:
            crit = geo.criticality(np.zeros_like(off), off)[rows]

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # a unique hidden name beside the target; rerun creates it (umask permissions, not 0600)
    tmp = str(path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp.rrd"))
    rec = rr.RecordingStream(application_id, recording_id=recording_id or str(uuid.uuid4()))
    try:
        if blueprint is None:
            start = geo.track_to_world(s_car[:1], [0.0, 0.0, traj.params.geometry.h_c_m], traj.geometry)[0]
            blueprint = default_blueprint(
                vehicle=traj.x is not None, env=bool(traj.scalars), look_at_m=tuple(start)
            )
        bp = blueprint
        rec.save(tmp, default_blueprint=bp)
        rec.send_recording_name(traj.title)
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        opts = dict(
            exaggeration=k,
            irregularity_exaggeration=k_irr,
            wind_arrow_m_per_ms=arrow,
            stride=int(stride),
            rate_hz=rate,
        )
        rec.log(
            paths.SUMMARY,
            rr.TextDocument(_summary_markdown(traj, opts), media_type="text/markdown"),
            static=True,
        )

        # 3D
        if traj.x is not None:
            _log_track(rec, traj, s_car_full, k_irr)
            _log_vehicle(rec, traj, rows, index, s_car, k, crit)
        if traj.wind_speed_ms is not None:
            _log_wind_arrow(rec, traj, rows, index, s_car, arrow)

        _log_indices(rec, traj, rows, index, dt_full, qp, off)
        _log_channels(rec, traj, rows, index, s_car_full)
        rec.flush()
        rec.disconnect()
        os.replace(tmp, path)
    except BaseException:
        try:
            rec.disconnect()
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        raise
    return path


def record_result(result: SimulationResult, path: str | os.PathLike, **style: Any) -> Path:
    """Record a :func:`railwind.simulate` result to a ``.rrd`` file, headless.

    Parameters
    ----------
    result : SimulationResult
        The run.
    path : str or PathLike
        Output ``.rrd`` file (parent folders are created; written atomically).
    **style
        The keyword arguments of :func:`write_trajectory` (``exaggeration``,
        ``irregularity_exaggeration``, ``display_rate_hz``, ``wind_arrow_m_per_ms``,
        ``recording_id``, ...), with its defaults; an unknown name is a ``TypeError``.

    Returns
    -------
    pathlib.Path
        The written file. Open it with ``rerun FILE``.

    Examples
    --------
    >>> import railwind
    >>> from railwind.telemetry import record_result
    >>> result = railwind.simulate(300, wind_angle_deg=90, creep="nonlinear")  # doctest: +SKIP
    >>> record_result(result, "worst.rrd", display_rate_hz=None)  # doctest: +SKIP
    """
    # one signature (write_trajectory's) instead of a copy that can drift from it
    return write_trajectory(trajectory_from_result(result), path, **style)


def sweep_case_name(config: Mapping[str, Any]) -> str:
    """A stable file stem for one sweep case, e.g. ``v300_wind90deg_17.2ms_irr-low_..._seed0``.

    Built from the keys a sweep varies (speed, wind angle and speed, irregularities, creep,
    radius, seed); missing keys are left out.
    """
    parts = []

    def num(v: Any) -> str:
        return f"{float(v):g}"

    if "speed_kmh" in config:
        parts.append(f"v{num(config['speed_kmh'])}")
    if "wind_angle_deg" in config:
        parts.append(f"wind{num(config['wind_angle_deg'])}deg")
    if "wind_speed_ms" in config:
        parts.append(f"{num(config['wind_speed_ms'])}ms")
    if "radius_m" in config:
        r = float(config["radius_m"])
        parts.append("tangent" if math.isinf(r) else f"R{r:g}")
    for key, label in (("irregularities", "irr"), ("creep", "creep")):
        if config.get(key) is not None:
            parts.append(f"{label}-{config[key]}")
    if "seed" in config:
        parts.append(f"seed{int(config['seed'])}")
    return "_".join(parts) or "run"
