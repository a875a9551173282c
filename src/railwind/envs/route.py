"""Routes: tangents, clothoid transition curves with linear cant ramps, circular curves.

A :class:`Route` is a sequence of :class:`Segment` objects laid end to end along the arc length
s [m] of the track centre line. It answers, at any s, the signed curvature kappa [1/m], the cant
[rad], the line speed limit [m/s] and the heading [rad] (:meth:`Route.at`), which is what the
environments feed the 31-DOF model and the observation preview.

Sign convention (that of the model, spec §1.1): +y points to the **left** of the direction of
travel; a curve with kappa > 0 turns **right**, so its outer (high) rail is the left one (+y),
the frame of the paper's curve. A left-hand curve has kappa < 0 and a negative cant (its right
rail is raised). The model is mirror-symmetric in (kappa, cant, wind side), checked in the tests,
so both hands are simulated by the same equations. The heading h(s) turns counter-clockwise
positive, dh/ds = -kappa(s).

Transitions are clothoids: the curvature and the cant vary linearly in s from the end values of
the previous segment to the start values of the next (a linear cant ramp, the usual practice
alongside a clothoid; EN 13803 allows other ramp shapes, not modelled here).

Routes load from TOML (:func:`load_route`)::

    [route]
    name = "example"
    line_speed_kmh = 120.0            # default speed limit of every segment

    [[route.segments]]
    type = "tangent"
    length_m = 300.0

    [[route.segments]]
    type = "transition"
    length_m = 100.0

    [[route.segments]]
    type = "curve"
    length_m = 800.0
    radius_m = 6250.0
    cant_rad = 0.0873
    direction = "right"               # or "left"
    speed_limit_kmh = 110.0           # optional, overrides line_speed_kmh

Unknown keys are errors that name the closest valid key.
"""

from __future__ import annotations

import bisect
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from railwind.envs.config import unknown_key_error
from railwind.errors import ParameterError, check_choice, check_range

__all__ = [
    "Segment",
    "Route",
    "load_route",
    "route_from_dict",
    "builtin_route",
    "BUILTIN_ROUTES",
    "SEGMENT_TYPES",
]

SEGMENT_TYPES: tuple[str, ...] = ("tangent", "transition", "curve")
DIRECTIONS: tuple[str, ...] = ("right", "left")
#: Smallest radius [m] accepted: the range of :func:`railwind.simulate` (EN 14363's Y/Q limit of
#: 0.8 also applies from R = 250 m; tighter curves need the quasi-static 1.2 rule).
MIN_RADIUS_M = 100.0
#: Largest |cant| [rad] accepted (the range of :func:`railwind.simulate`; 0.2 rad = 287 mm).
MAX_CANT_RAD = 0.2
MAX_SPEED_LIMIT_KMH = 400.0

#: Built-in routes, shipped as package data (``railwind/data/route_<name>.toml``); the scenario
#: files of the repository's top-level ``envs/`` directory carry the same routes.
BUILTIN_ROUTES: tuple[str, ...] = ("default", "paper_curve")

_ROUTE_KEYS = ("name", "description", "line_speed_kmh", "segments")
_SEGMENT_KEYS = (
    "type",
    "length_m",
    "radius_m",
    "cant_rad",
    "direction",
    "speed_limit_kmh",
    "name",
)


@dataclass(frozen=True)
class Segment:
    """One piece of track.

    Attributes
    ----------
    kind : {"tangent", "transition", "curve"}
        Straight track, clothoid transition or circular curve.
    length_m : float
        Length along the centre line [m], > 0.
    radius_m : float
        Curve radius [m] (curves only; ``inf`` otherwise).
    cant_rad : float
        Cant (superelevation angle) of a curve [rad], >= 0, applied to its outer rail.
    direction : {"right", "left"}
        Hand of a curve (right: kappa > 0, the model's frame).
    speed_limit_kmh : float or None
        Line speed limit on this segment [km/h]; None takes the route's ``line_speed_kmh``.
    name : str
        Optional label.
    """

    kind: str
    length_m: float
    radius_m: float = math.inf
    cant_rad: float = 0.0
    direction: str = "right"
    speed_limit_kmh: float | None = None
    name: str = ""

    def __post_init__(self) -> None:
        check_choice("segment type", self.kind, SEGMENT_TYPES)
        object.__setattr__(self, "length_m", check_range("length_m", self.length_m, 0.0, 1e6, unit="m"))
        check_choice("direction", self.direction, DIRECTIONS)
        if self.kind == "curve":
            r = self.radius_m
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not (MIN_RADIUS_M <= r < math.inf):
                raise ParameterError(
                    f"radius_m={r!r} of a curve is outside the allowed range [{MIN_RADIUS_M:g}, inf) m"
                )
            object.__setattr__(self, "radius_m", float(r))
            c = check_range("cant_rad", self.cant_rad, 0.0, MAX_CANT_RAD, low_inclusive=True, unit="rad")
            object.__setattr__(self, "cant_rad", c)
        else:
            if self.radius_m != math.inf or self.cant_rad != 0.0:
                raise ParameterError(
                    f"a {self.kind} takes no radius_m or cant_rad (a transition takes its "
                    "curvature and cant from its neighbours)"
                )
        if self.speed_limit_kmh is not None:
            v = check_range("speed_limit_kmh", self.speed_limit_kmh, 0.0, MAX_SPEED_LIMIT_KMH, unit="km/h")
            object.__setattr__(self, "speed_limit_kmh", v)

    @property
    def kappa_1m(self) -> float:
        """Signed curvature of a curve [1/m] (0 for a tangent; a transition has none)."""
        if self.kind != "curve":
            return 0.0
        return (1.0 if self.direction == "right" else -1.0) / self.radius_m

    @property
    def signed_cant_rad(self) -> float:
        """Cant with the curvature's sign (the model's frame) [rad]."""
        if self.kind != "curve":
            return 0.0
        return self.cant_rad if self.direction == "right" else -self.cant_rad


@dataclass(frozen=True)
class Route:
    """A route: segments end to end, with a default line speed.

    Attributes
    ----------
    segments : tuple of Segment
        In running order; the car CG starts at s = 0, the start of the first segment.
    line_speed_kmh : float
        Speed limit [km/h] of segments that do not set their own.
    name, description : str
        Labels.

    Notes
    -----
    Beyond the last segment the route continues as tangent track with the last speed limit
    (the episode is truncated at :attr:`length_m`; the rear wheelsets and the preview look past
    it). Before s = 0 it is tangent track with the first segment's limit.
    """

    segments: tuple[Segment, ...]
    line_speed_kmh: float = 120.0
    name: str = ""
    description: str = ""
    # derived tables, filled in __post_init__
    _start: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _k0: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _dk: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _c0: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _dc: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _h0: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _vlim: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _sched0: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        segs = tuple(self.segments)
        if not segs:
            raise ParameterError("a route needs at least one segment")
        for seg in segs:
            if not isinstance(seg, Segment):
                raise ParameterError(f"route segments must be Segment objects, got {seg!r}")
        object.__setattr__(self, "segments", segs)
        object.__setattr__(
            self,
            "line_speed_kmh",
            check_range("line_speed_kmh", self.line_speed_kmh, 0.0, MAX_SPEED_LIMIT_KMH, unit="km/h"),
        )
        for a, b in zip(segs, segs[1:], strict=False):
            if a.kind == "transition" and b.kind == "transition":
                raise ParameterError(
                    "two transitions in a row: a transition runs from the end of the previous "
                    "segment to the start of the next, so it needs a tangent or curve on each side"
                )
        start, k0, dk, c0, dc, h0, vlim, sched = [], [], [], [], [], [], [], []
        s = h = tau = 0.0
        n = len(segs)
        for i, seg in enumerate(segs):
            if seg.kind == "transition":
                prev = segs[i - 1] if i > 0 else None
                nxt = segs[i + 1] if i + 1 < n else None
                ka = prev.kappa_1m if prev is not None else 0.0
                kb = nxt.kappa_1m if nxt is not None else 0.0
                ca = prev.signed_cant_rad if prev is not None else 0.0
                cb = nxt.signed_cant_rad if nxt is not None else 0.0
                slope_k, slope_c = (kb - ka) / seg.length_m, (cb - ca) / seg.length_m
            else:
                ka, ca, slope_k, slope_c = seg.kappa_1m, seg.signed_cant_rad, 0.0, 0.0
            v = seg.speed_limit_kmh if seg.speed_limit_kmh is not None else self.line_speed_kmh
            start.append(s)
            k0.append(ka)
            dk.append(slope_k)
            c0.append(ca)
            dc.append(slope_c)
            h0.append(h)
            vlim.append(v / 3.6)
            sched.append(tau)
            L = seg.length_m
            h -= ka * L + 0.5 * slope_k * L * L  # dh/ds = -kappa
            tau += L / (v / 3.6)
            s += L
        for name, val in (
            ("_start", start),
            ("_k0", k0),
            ("_dk", dk),
            ("_c0", c0),
            ("_dc", dc),
            ("_h0", h0),
            ("_vlim", vlim),
            ("_sched0", sched),
        ):
            object.__setattr__(self, name, tuple(val))
        object.__setattr__(self, "_length", s)
        object.__setattr__(self, "_end_heading", h)

    # ------------------------------------------------------------------ queries
    @property
    def length_m(self) -> float:
        """Total length [m]."""
        return self._length  # type: ignore[attr-defined]

    def _index(self, s_m: float) -> int:
        return max(0, bisect.bisect_right(self._start, s_m) - 1)

    def at(self, s_m: float) -> tuple[float, float, float, float]:
        """(kappa [1/m], cant [rad], speed limit [m/s], heading [rad]) at arc length ``s_m``."""
        i = self._index(s_m)
        L = self.segments[i].length_m
        u = s_m - self._start[i]
        if u < 0.0:  # before the route: tangent with the start heading
            return 0.0, 0.0, self._vlim[0], self._h0[0]
        if u > L:  # past the end: tangent, the heading at the end
            return 0.0, 0.0, self._vlim[i], self._end_heading  # type: ignore[attr-defined]
        kappa = self._k0[i] + self._dk[i] * u
        cant = self._c0[i] + self._dc[i] * u
        heading = self._h0[i] - (self._k0[i] * u + 0.5 * self._dk[i] * u * u)
        return kappa, cant, self._vlim[i], heading

    def curvature(self, s_m: float | np.ndarray) -> np.ndarray:
        """Signed curvature [1/m] at arc length(s) ``s_m`` (vectorised)."""
        return self.sample(s_m)[0]

    def sample(self, s_m: float | np.ndarray) -> tuple[np.ndarray, ...]:
        """Vectorised :meth:`at`: arrays of kappa, cant, speed limit [m/s], heading [rad]."""
        s = np.atleast_1d(np.asarray(s_m, dtype=np.float64))
        out = np.array([self.at(float(v)) for v in s.ravel()]).reshape(*s.shape, 4)
        return out[..., 0], out[..., 1], out[..., 2], out[..., 3]

    def speed_limit_ms(self, s_m: float) -> float:
        """Line speed limit at ``s_m`` [m/s]."""
        return self._vlim[self._index(s_m)]

    def schedule_time_s(self, s_m: float) -> float:
        """Time [s] the line-speed schedule takes from s = 0 to ``s_m`` (running at the limit).

        The progress reward of :class:`~railwind.envs.SpeedAdvisoryEnv` is the growth of this
        quantity per control step: 1 s per s when running at the line speed.
        """
        if s_m <= 0.0:
            return s_m / self._vlim[0]
        i = self._index(s_m)
        return self._sched0[i] + (s_m - self._start[i]) / self._vlim[i]

    def braking_curve_ms(self, s_m: float, decel_ms2: float) -> float:
        """Highest speed at ``s_m`` [m/s] from which braking at ``decel_ms2`` [m/s^2] meets every
        lower limit ahead at its start: min(V_lim(s), min_i sqrt(V_i^2 + 2 b (s_i - s)))."""
        i = self._index(s_m)
        v = self._vlim[i]
        two_b = 2.0 * decel_ms2
        for j in range(i + 1, len(self._start)):
            vj = self._vlim[j]
            if vj < v:
                v = min(v, math.sqrt(vj * vj + two_b * (self._start[j] - s_m)))
        return v

    @property
    def max_speed_limit_ms(self) -> float:
        """Highest line speed limit on the route [m/s]."""
        return max(self._vlim)

    def describe(self) -> str:
        """A one-line-per-segment text summary."""
        lines = [f"route {self.name!r}: {self.length_m:.0f} m, line speed {self.line_speed_kmh:g} km/h"]
        for i, seg in enumerate(self.segments):
            extra = ""
            if seg.kind == "curve":
                extra = f" R={seg.radius_m:g} m {seg.direction}, cant {seg.cant_rad:g} rad"
            lim = seg.speed_limit_kmh if seg.speed_limit_kmh is not None else self.line_speed_kmh
            lines.append(
                f"  {self._start[i]:7.0f} m  {seg.kind:<10} {seg.length_m:6.0f} m{extra}, limit {lim:g} km/h"
            )
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The TOML-shaped dict that :func:`route_from_dict` reads back."""
        segs = []
        for seg in self.segments:
            d: dict[str, Any] = {"type": seg.kind, "length_m": seg.length_m}
            if seg.kind == "curve":
                d.update(radius_m=seg.radius_m, cant_rad=seg.cant_rad, direction=seg.direction)
            if seg.speed_limit_kmh is not None:
                d["speed_limit_kmh"] = seg.speed_limit_kmh
            if seg.name:
                d["name"] = seg.name
            segs.append(d)
        return {
            "name": self.name,
            "description": self.description,
            "line_speed_kmh": self.line_speed_kmh,
            "segments": segs,
        }


# ------------------------------------------------------------------------------ loading


def route_from_dict(data: dict[str, Any], *, where: str = "route") -> Route:
    """Build a :class:`Route` from a TOML-shaped dict (the ``[route]`` table).

    Raises
    ------
    ParameterError
        Unknown keys (with the closest valid key), missing or bad values; the message names the
        segment number.
    """
    if not isinstance(data, dict):
        raise ParameterError(f"{where} must be a table, got {type(data).__name__}")
    for key in data:
        if key not in _ROUTE_KEYS:
            raise unknown_key_error(key, _ROUTE_KEYS, where)
    raw = data.get("segments")
    if not isinstance(raw, list) or not raw:
        raise ParameterError(f"{where} needs a non-empty list of segments ([[route.segments]])")
    segments = []
    for i, item in enumerate(raw):
        label = f"{where} segment {i}"
        if not isinstance(item, dict):
            raise ParameterError(f"{label} must be a table, got {item!r}")
        for key in item:
            if key not in _SEGMENT_KEYS:
                raise unknown_key_error(key, _SEGMENT_KEYS, label)
        if "type" not in item or "length_m" not in item:
            raise ParameterError(f"{label} needs 'type' and 'length_m'")
        kw = {k: v for k, v in item.items() if k != "type"}
        if item["type"] == "curve":
            for req in ("radius_m", "cant_rad"):
                if req not in item:
                    raise ParameterError(f"{label}: a curve needs {req!r}")
        try:
            segments.append(Segment(kind=item["type"], **kw))
        except ParameterError as e:
            raise ParameterError(f"{label}: {e}") from None
    name = data.get("name", "")
    desc = data.get("description", "")
    if not isinstance(name, str) or not isinstance(desc, str):
        raise ParameterError(f"{where} name and description must be strings")
    return Route(tuple(segments), data.get("line_speed_kmh", 120.0), name, desc)


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ParameterError(f"route file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(f"route file {str(path)!r} is not valid TOML: {e}") from None


def builtin_route(name: str = "default") -> Route:
    """A route shipped with railwind (:data:`BUILTIN_ROUTES`)."""
    check_choice("route", name, BUILTIN_ROUTES)
    text = resources.files("railwind").joinpath("data", f"route_{name}.toml").read_text("utf-8")
    data = tomllib.loads(text)
    return route_from_dict(data["route"], where=f"route {name!r}")


def load_route(source: str | Path | Route | dict) -> Route:
    """A route from a built-in name, a TOML file (with a ``[route]`` table), a dict or a Route.

    Parameters
    ----------
    source : str, Path, dict or Route
        ``"default"`` or another name of :data:`BUILTIN_ROUTES`; a path to a ``.toml`` file
        (route or scenario file; its ``[route]`` table is read); a TOML-shaped dict; a Route.

    Raises
    ------
    ParameterError
        Unknown name, missing file, bad TOML or an invalid route.
    """
    if isinstance(source, Route):
        return source
    if isinstance(source, dict):
        return route_from_dict(source.get("route", source))
    if isinstance(source, str) and source in BUILTIN_ROUTES:
        return builtin_route(source)
    if isinstance(source, (str, Path)):
        path = Path(source)
        if path.suffix != ".toml":
            raise ParameterError(
                f"route={str(source)!r} is neither a built-in route "
                f"({', '.join(BUILTIN_ROUTES)}) nor a .toml file"
            )
        data = _read_toml(path)
        if "route" not in data:
            raise ParameterError(f"route file {str(path)!r} has no [route] table")
        return route_from_dict(data["route"], where=f"route in {path.name}")
    raise ParameterError(f"route must be a name, a .toml path, a dict or a Route, got {source!r}")
