"""World-frame geometry for the recordings: the curve, the track frames, body poses, colours.

Pure numpy (no rerun), so it is tested on its own. Frames follow the physics spec §1.1: the track
frame at arc length ``s`` has x forward, y towards the outer (high, left) rail, z up, normal to
the canted track plane; the curve centre is on the -y side (a right-hand curve), so the track
heading is ``-kappa s``. The world frame is the track frame at ``s = 0`` before cant: x along the
initial tangent, y to the left, z up (right-handed, ``rr.ViewCoordinates.RIGHT_HAND_Z_UP``).

Body poses: every body's y, psi are relative to the track frame at the body's own station
(spec §1.1), so a body at station ``x_b`` (car 0, bogie ``s_i l_c``, wheelset
``s_i l_c + s_j l_w``) sits in the track frame at ``s_car + x_b``, at its reference height
(wheelset axle r0, bogie CG h_t, car CG h_c above top of rail) plus ``k z``, laterally at ``k y``,
rotated by yaw ``k psi``, pitch ``k theta`` and roll ``k phi`` (intrinsic z-y-x order), with the
exaggeration factor ``k``. Quaternions are ``(x, y, z, w)``, rerun's order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from railwind.criteria import LIMIT
from railwind.errors import ParameterError
from railwind.physics import dofs
from railwind.physics.params import VehicleParams

__all__ = [
    "BODIES",
    "Track",
    "body_station_m",
    "body_height_m",
    "body_dofs",
    "centreline",
    "track_to_world",
    "track_quaternion",
    "quat_axis",
    "quat_mul",
    "body_poses",
    "criticality",
    "criticality_rgba",
]

#: Every rigid body drawn, in DOF-map order: wheelsets, bogies, car.
BODIES: tuple[str, ...] = (*dofs.WHEELSETS, *dofs.BOGIES, dofs.CAR)

Array = NDArray[np.float64]


def body_station_m(body: str, params: VehicleParams) -> float:
    """Longitudinal station of ``body`` relative to the car CG [m], +x forward.

    Car 0, bogie ``t1``/``t2`` at ``+l_c``/``-l_c``, wheelset ``wij`` at ``s_i l_c + s_j l_w``
    with the signs of :data:`railwind.physics.dofs.WHEELSET_BOGIE_SIGN` / ``WHEELSET_AXLE_SIGN``.
    """
    g = params.geometry
    if body == dofs.CAR:
        return 0.0
    if body in dofs.BOGIES:
        return (1.0 if body == dofs.BOGIES[0] else -1.0) * g.l_c_m
    k = dofs.WHEELSETS.index(body)
    return dofs.WHEELSET_BOGIE_SIGN[k] * g.l_c_m + dofs.WHEELSET_AXLE_SIGN[k] * g.l_w_m


def body_height_m(body: str, params: VehicleParams) -> float:
    """Reference height of the body frame above top of rail [m]: r0, h_t or h_c."""
    if body == dofs.CAR:
        return params.geometry.h_c_m
    if body in dofs.BOGIES:
        return params.geometry.h_t_m
    return params.wheelset.r0_m


def body_dofs(x: ArrayLike, body: str) -> dict[str, Array]:
    """Displacements ``y, z, phi, theta, psi`` of ``body`` from states ``x`` (n, >= 31).

    Reads the columns by name from the DOF map; wheelsets have no pitch DOF (theta = 0).
    """
    xa = np.asarray(x, dtype=np.float64)
    out = {}
    for d in dofs.BODY_DOFS:
        name = f"{body}.{d}"
        try:
            out[d] = xa[:, dofs.index(name)]
        except KeyError:
            out[d] = np.zeros(xa.shape[0])
    return out


@dataclass(frozen=True)
class Track:
    """The track centre line in the world frame, as a function of arc length.

    Either a constant curve (``kappa_1m``, ``cant_rad``: closed form) or sampled curvature and
    cant on a grid (``s_grid_m``, ``kappa_grid``, ``cant_grid``: a route with tangents,
    transitions and curves of either hand), integrated once: heading ``h' = -kappa`` by the
    trapezoidal rule, position by the midpoint heading of each cell. World origin and heading 0
    are at ``s = 0`` (or at the grid start if the grid does not reach 0).

    Attributes
    ----------
    kappa_1m : float
        Curvature [1/m] of a constant curve; > 0 turns right (towards -y), spec §1.1.
    cant_rad : float
        Cant [rad] of a constant curve; > 0 raises the +y (left) rail.
    s_grid_m, kappa_grid, cant_grid : ndarray (m,), optional
        Sampled arc length [m] (increasing), signed curvature [1/m] and cant [rad].
    """

    kappa_1m: float = 0.0
    cant_rad: float = 0.0
    s_grid_m: Array | None = None
    kappa_grid: Array | None = None
    cant_grid: Array | None = None
    _tables: tuple[Array, Array, Array] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.s_grid_m is None:
            return
        s = np.asarray(self.s_grid_m, dtype=np.float64).ravel()
        k = np.broadcast_to(np.asarray(self.kappa_grid, dtype=np.float64), s.shape)
        c = np.broadcast_to(np.asarray(self.cant_grid, dtype=np.float64), s.shape)
        if s.size < 2 or not np.all(np.diff(s) > 0) or not np.all(np.isfinite(k + c)):
            raise ParameterError("s_grid_m must be increasing with >= 2 points and finite kappa/cant values")
        ds = np.diff(s)
        h = np.concatenate([[0.0], -np.cumsum(0.5 * (k[1:] + k[:-1]) * ds)])
        hm = 0.5 * (h[1:] + h[:-1])
        xy = np.zeros((s.size, 2))
        xy[1:, 0] = np.cumsum(ds * np.cos(hm))
        xy[1:, 1] = np.cumsum(ds * np.sin(hm))
        # anchor the world frame at s = 0: origin there, heading 0 there
        s_ref = min(max(0.0, s[0]), s[-1])
        h_ref = np.interp(s_ref, s, h)
        o_ref = np.array([np.interp(s_ref, s, xy[:, 0]), np.interp(s_ref, s, xy[:, 1])])
        ch, sh = np.cos(-h_ref), np.sin(-h_ref)
        rel = xy - o_ref
        xy = np.stack([ch * rel[:, 0] - sh * rel[:, 1], sh * rel[:, 0] + ch * rel[:, 1]], 1)
        object.__setattr__(self, "s_grid_m", s)
        object.__setattr__(self, "kappa_grid", np.array(k))
        object.__setattr__(self, "cant_grid", np.array(c))
        object.__setattr__(self, "_tables", (h - h_ref, xy, c))

    @classmethod
    def curve(cls, radius_m: float = math.inf, cant_rad: float = 0.0) -> Track:
        """A constant curve of radius ``radius_m`` [m] (``inf``: tangent) turning right."""
        return cls(0.0 if math.isinf(radius_m) else 1.0 / radius_m, cant_rad)

    @classmethod
    def sampled(cls, s_m: ArrayLike, kappa_1m: ArrayLike, cant_rad: ArrayLike) -> Track:
        """A track from sampled curvature and cant (see the class docstring)."""
        return cls(s_grid_m=s_m, kappa_grid=kappa_1m, cant_grid=cant_rad)

    def frames(self, s_m: ArrayLike) -> tuple[Array, Array, Array]:
        """Track frames at ``s_m``: origin (n, 3) [m], heading (n,) [rad], cant (n,) [rad].

        Beyond a sampled grid the track continues straight along the end tangent, level.
        """
        s = np.asarray(s_m, dtype=np.float64).ravel()
        if self._tables is None:
            ks = self.kappa_1m * s
            # x = sin(ks)/k, y = -(1 - cos(ks))/k, written with sinc: exact at k = 0 too
            px = s * np.sinc(ks / np.pi)
            py = -s * np.sin(0.5 * ks) * np.sinc(ks / (2.0 * np.pi))
            origin = np.stack([px, py, np.zeros_like(s)], axis=1)
            return origin, -ks, np.full(s.size, float(self.cant_rad))
        h, xy, c = self._tables
        g = self.s_grid_m
        sc = np.clip(s, g[0], g[-1])
        heading = np.interp(sc, g, h)
        px, py = np.interp(sc, g, xy[:, 0]), np.interp(sc, g, xy[:, 1])
        beyond = s - sc  # straight continuation outside the grid
        px = px + beyond * np.cos(heading)
        py = py + beyond * np.sin(heading)
        cant = np.where(beyond == 0.0, np.interp(sc, g, c), 0.0)
        return np.stack([px, py, np.zeros_like(s)], axis=1), heading, cant


def _as_track(track: Track | float, cant_rad: float | None) -> Track:
    if isinstance(track, Track):
        return track
    return Track(float(track), 0.0 if cant_rad is None else float(cant_rad))


def centreline(s_m: ArrayLike, kappa_1m: float | Track) -> tuple[Array, Array]:
    """Track centre line at arc length ``s_m`` in the world frame.

    Parameters
    ----------
    s_m : array_like (n,)
        Arc length [m].
    kappa_1m : float or Track
        Curvature 1/R [1/m] (>= 0 turns towards -y; 0 = tangent track), or a :class:`Track`.

    Returns
    -------
    position : ndarray (n, 3)
        Centre line at top-of-rail level [m] (z = 0).
    heading : ndarray (n,)
        Heading of the tangent about +z [rad], ``-kappa s`` for a constant curve.
    """
    origin, heading, _ = _as_track(kappa_1m, 0.0).frames(s_m)
    return origin, heading


def track_to_world(
    s_m: ArrayLike,
    local_m: ArrayLike,
    track: Track | float,
    cant_rad: float | None = None,
    *,
    level: bool = False,
) -> Array:
    """World position of points given in the canted track frame at arc length ``s_m``.

    Parameters
    ----------
    s_m : array_like (n,)
        Arc length of each point's track frame [m].
    local_m : array_like (n, 3) or (3,)
        Points in that track frame ``(x, y, z)`` [m].
    track : Track or float
        The track, or the curvature [1/m] of a constant curve (then ``cant_rad`` is its cant).
    cant_rad : float, optional
        Cant [rad] of a constant curve: the track frame is rolled by it about its x axis,
        which raises the +y (outer) side.
    level : bool
        Ignore the cant: a horizontal frame with the track's heading (the wind).

    Returns
    -------
    ndarray (n, 3)
        World positions [m].
    """
    origin, heading, cant = _as_track(track, cant_rad).frames(s_m)
    if level:
        cant = np.zeros_like(cant)
    p = np.broadcast_to(np.asarray(local_m, dtype=np.float64), origin.shape)
    c, s = np.cos(cant), np.sin(cant)
    # roll by the cant about x, then yaw by the heading about z
    ly = c * p[:, 1] - s * p[:, 2]
    lz = s * p[:, 1] + c * p[:, 2]
    ch, sh = np.cos(heading), np.sin(heading)
    wx = ch * p[:, 0] - sh * ly
    wy = sh * p[:, 0] + ch * ly
    return origin + np.stack([wx, wy, lz], axis=1)


def quat_axis(axis: int, angle_rad: ArrayLike) -> Array:
    """Quaternions ``(x, y, z, w)`` of rotations by ``angle_rad`` about world axis 0, 1 or 2."""
    a = np.asarray(angle_rad, dtype=np.float64).ravel()
    q = np.zeros((a.size, 4))
    q[:, axis] = np.sin(0.5 * a)
    q[:, 3] = np.cos(0.5 * a)
    return q


def quat_mul(a: ArrayLike, b: ArrayLike) -> Array:
    """Hamilton product ``a * b`` of ``(x, y, z, w)`` quaternions, row-wise (broadcasts)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def track_quaternion(s_m: ArrayLike, track: Track | float, cant_rad: float | None = None) -> Array:
    """Orientation of the canted track frame at ``s_m``: heading about z, then cant about x."""
    _, heading, cant = _as_track(track, cant_rad).frames(s_m)
    return quat_mul(quat_axis(2, heading), quat_axis(0, cant))


def body_poses(
    body: str,
    x: ArrayLike,
    s_car_m: ArrayLike,
    params: VehicleParams,
    track: Track | float,
    cant_rad: float | None = None,
    exaggeration: float = 1.0,
) -> tuple[Array, Array]:
    """World poses of one body over time.

    Parameters
    ----------
    body : str
        ``"w11"`` ... ``"w22"``, ``"t1"``, ``"t2"`` or ``"c"`` (see :data:`BODIES`).
    x : array_like (n, 62)
        States in DOF-map order.
    s_car_m : array_like (n,)
        Arc length of the car CG station [m].
    params : VehicleParams
        Geometry (stations and reference heights).
    track : Track or float
        The track, or the curvature [1/m] of a constant curve.
    cant_rad : float, optional
        Cant [rad] of a constant curve (with a float ``track``).
    exaggeration : float
        Factor on every displacement [m] and angle [rad] of the DOF map (1 = true scale).

    Returns
    -------
    translation : ndarray (n, 3)
        Body frame origin in the world [m].
    quaternion : ndarray (n, 4)
        Body orientation ``(x, y, z, w)``.
    """
    q = body_dofs(x, body)
    k = float(exaggeration)
    s = np.asarray(s_car_m, dtype=np.float64).ravel() + body_station_m(body, params)
    local = np.stack([np.zeros_like(s), k * q["y"], body_height_m(body, params) + k * q["z"]], axis=1)
    tk = _as_track(track, cant_rad)
    translation = track_to_world(s, local, tk)
    rot = quat_mul(quat_axis(2, k * q["psi"]), quat_axis(1, k * q["theta"]))
    rot = quat_mul(rot, quat_axis(0, k * q["phi"]))
    return translation, quat_mul(track_quaternion(s, tk), rot)


def criticality(qp: ArrayLike, offload: ArrayLike, limit: float = LIMIT) -> Array:
    """How close a wheel is to its limit: ``max(Q/P, dP/P_s) / limit`` [-].

    0 = unloaded by nothing and pushed nowhere, 1 = at the limit. A NaN Q/P with a known load
    (wheel lifted, P below 5 % of P_s, see :func:`railwind.criteria.derailment_quotient`) counts
    as ``inf``; an unknown load (NaN offload: no data in this sample) gives NaN. Negative values
    (wheel loaded above P_s, pushed towards the track centre) are clipped to 0.
    """
    qp_a = np.asarray(qp, dtype=np.float64)
    off = np.asarray(offload, dtype=np.float64)
    lifted = np.isnan(qp_a) & np.isfinite(off)
    worst = np.fmax(np.where(lifted, np.inf, qp_a), off)
    worst = np.where(np.isnan(off), np.nan, worst)
    return np.maximum(worst, 0.0) / limit


# green (safe) -> yellow (75 % of the limit) -> red (at or over the limit)
_STOPS = np.array([0.0, 0.75, 1.0])
_STOP_RGB = np.array([[40.0, 170.0, 70.0], [245.0, 200.0, 40.0], [225.0, 30.0, 30.0]])


def criticality_rgba(c: ArrayLike) -> NDArray[np.uint32]:
    """Colours ``0xRRGGBBAA`` for criticalities ``c``: green 0, yellow 0.75, red >= 1.

    Linear in between; ``c >= 1`` (at or over the limit, or lifted) is red. NaN (no data) is
    grey.
    """
    ca = np.asarray(c, dtype=np.float64)
    clipped = np.clip(np.nan_to_num(ca, nan=0.0, posinf=1.0), 0.0, 1.0)
    rgb = np.stack([np.interp(clipped, _STOPS, _STOP_RGB[:, i]) for i in range(3)], axis=-1)
    rgb[np.isnan(ca)] = 128.0
    r, g, b = (np.rint(rgb[..., i]).astype(np.uint32) for i in range(3))
    return (r << 24) | (g << 16) | (b << 8) | np.uint32(255)
