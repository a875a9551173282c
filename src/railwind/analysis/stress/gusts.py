"""Discrete gusts of "Chinese hat" shape on a turbulent mean wind, within a budget.

A gust is an exponential cusp (the shape of :func:`railwind.physics.wind.chinese_hat_gust`, an
approximation of the EN 14067-6 scenario) with separate time constants for its two flanks::

    g(t) = A exp(-(t_p - t) / tau_r)   for t <= t_p        (rise time constant tau_r)
    g(t) = A exp(-(t - t_p) / tau_f)   for t >  t_p        (fall, tau_f = D - tau_r)

so that its integral is ``A (tau_r + tau_f) = A D``: the *duration* D is the length of the
rectangular gust of the same amplitude and impulse. With ``tau_r = tau_f = T`` this is exactly
``chinese_hat_gust`` minus the mean wind (a test checks it).

The peak passes the train ``position_m / V`` after a route feature; for a constant-speed run of
:func:`railwind.simulate` the feature is ``"window"``, the opening of the statistics window
(mean wind and turbulence fully ramped in, :func:`railwind.simulation.schedule`).

Direction. The gust blows ``direction_deg`` away from the mean wind (positive: towards the
direction of travel's normal, i.e. further across the track for a mean angle below 90 deg).
:func:`railwind.simulate` takes one wind angle per run, so the gust enters through its
cross-track component: the horizontal wind fed along the mean direction theta is
``U + u(t) + sum_i g_i(t) sin(theta + delta_i) / sin(theta)``, which gives the exact cross-track
wind. With a coefficient table of ``sin^2`` shape (the default ``sin2``) the loads depend on the
cross-track component only (``q C(beta) ~ (U sin theta)^2``), so this is exact; for other tables
the along-track part of the gust is neglected.

Common random numbers: the turbulence u(t) is the one :func:`railwind.simulate` draws for the
seed (``SeedSequence(seed).spawn(2)[1]``), bit for bit; ``turbulence_index = k > 0`` draws the
k-th alternative realisation (``SeedSequence(seed, spawn_key=(1, k))``) with the same rails.
The vertical turbulence is zero on this path (``simulate``'s ``wind_series`` input), for the
baseline too, so gust and no-gust runs differ only by the gust.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields

import numpy as np

from railwind.errors import ParameterError, check_choice, check_range, closest_key

__all__ = [
    "FEATURES",
    "Gust",
    "GustBudget",
    "GustSpace",
    "gust_wind_series",
    "gusts_from_specs",
    "hat",
    "turbulence_rng",
]

#: Features a gust position refers to: ``window`` (the opening of the statistics window of a
#: railwind.simulate run) and the route features of railwind/AdversarialWind-v1 (``start``, the
#: first ``transition``, the first ``curve``; arc length of the car CG).
FEATURES: tuple[str, ...] = ("window", "start", "transition", "curve")
#: Mean wind angles [deg] at which the cross-track projection is used (sin theta >= 0.17).
ANGLE_RANGE_DEG = (10.0, 170.0)


@dataclass(frozen=True)
class Gust:
    """One Chinese-hat gust.

    Attributes
    ----------
    position_m : float
        Track distance [m] from the route feature to where the train meets the gust peak.
    amplitude_ms : float
        Peak gust speed A [m/s] on top of mean wind and turbulence, >= 0.
    rise_s : float
        Time constant tau_r [s] of the rising flank, ``0 < rise_s < duration_s``.
    duration_s : float
        D = tau_r + tau_f [s]; the gust's integral is ``A D`` [m].
    direction_deg : float
        Offset [deg] of the gust direction from the mean wind direction, in [-90, 90].
    feature : str
        Route feature of ``position_m`` (:data:`FEATURES`).
    """

    position_m: float
    amplitude_ms: float
    rise_s: float
    duration_s: float
    direction_deg: float = 0.0
    feature: str = "window"

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m", check_range("position_m", self.position_m, unit="m"))
        object.__setattr__(
            self,
            "amplitude_ms",
            check_range("amplitude_ms", self.amplitude_ms, 0.0, 60.0, low_inclusive=True, unit="m/s"),
        )
        object.__setattr__(
            self, "duration_s", check_range("duration_s", self.duration_s, 0.0, 600.0, unit="s")
        )
        object.__setattr__(
            self,
            "rise_s",
            check_range("rise_s", self.rise_s, 0.0, self.duration_s, high_inclusive=False, unit="s"),
        )
        object.__setattr__(
            self,
            "direction_deg",
            check_range("direction_deg", self.direction_deg, -90.0, 90.0, low_inclusive=True, unit="deg"),
        )
        check_choice("feature", self.feature, FEATURES)

    @property
    def fall_s(self) -> float:
        """Time constant tau_f = D - tau_r [s] of the falling flank."""
        return self.duration_s - self.rise_s

    @property
    def integral_m(self) -> float:
        """Integral of the gust over time, A D [m]."""
        return self.amplitude_ms * self.duration_s

    def to_dict(self) -> dict:
        return asdict(self)

    def to_spec(self) -> str:
        """``key=value,...`` with every float written exactly (``repr``): :meth:`from_spec`
        gives back the same gust, bit for bit."""
        return ",".join(f"{k}={v!r}" if isinstance(v, float) else f"{k}={v}" for k, v in asdict(self).items())

    @classmethod
    def from_spec(cls, text: str) -> Gust:
        """Parse ``position_m=..,amplitude_ms=..,rise_s=..,duration_s=..[,direction_deg=..]``."""
        names = [f.name for f in fields(cls)]
        kw: dict = {}
        for part in (p.strip() for p in str(text).split(",") if p.strip()):
            key, sep, val = part.partition("=")
            key = key.strip()
            if not sep:
                raise ParameterError(f"gust {text!r}: {part!r} is not key=value")
            if key not in names:
                close = closest_key(key, names, cutoff=0.6)  # difflib's default cutoff
                hint = f" (did you mean {close!r}?)" if close else ""
                raise ParameterError(f"gust {text!r}: unknown key {key!r}{hint}; allowed: {', '.join(names)}")
            kw[key] = val.strip() if key == "feature" else _number(key, val)
        missing = [n for n in ("position_m", "amplitude_ms", "rise_s", "duration_s") if n not in kw]
        if missing:
            raise ParameterError(f"gust {text!r}: missing {', '.join(missing)}")
        return cls(**kw)


def _number(key: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ParameterError(f"gust field {key}={text!r} must be a number") from None


def gusts_from_specs(specs: Sequence[str] | None) -> tuple[Gust, ...]:
    """Gusts from ``--gust`` texts (:meth:`Gust.from_spec`)."""
    return tuple(Gust.from_spec(s) for s in (specs or ()))


def hat(t_s: np.ndarray, t_peak_s: float, amplitude_ms: float, rise_s: float, fall_s: float) -> np.ndarray:
    """The asymmetric exponential cusp g(t) [m/s] (module docstring)."""
    dt = np.asarray(t_s, dtype=np.float64) - t_peak_s
    return amplitude_ms * np.where(
        dt <= 0.0, np.exp(np.minimum(dt, 0.0) / rise_s), np.exp(-np.maximum(dt, 0.0) / fall_s)
    )


@dataclass(frozen=True)
class GustBudget:
    """What the gusts may spend together.

    Attributes
    ----------
    peak_ms : float
        Largest sum of the gust speeds at any time [m/s], > 0.
    integral_m : float
        Largest integral of the sum over time, ``sum_i A_i D_i`` [m], > 0.
    """

    # the default budget (docs/stress.md, "Calibration"): D = 3 s at full peak uses the integral
    peak_ms: float = 10.8
    integral_m: float = 32.4

    def __post_init__(self) -> None:
        for name, unit in (("peak_ms", "m/s"), ("integral_m", "m")):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not v > 0 or not math.isfinite(v):
                raise ParameterError(f"budget {name}={v!r} must be a finite number > 0 {unit}")
            object.__setattr__(self, name, float(v))

    def peak_of(self, gusts: Sequence[Gust], speed_ms: float) -> float:
        """Largest sum of the gusts [m/s]: reached at one of the peaks (each flank is convex)."""
        t = np.array([g.position_m / speed_ms for g in gusts])
        return (
            float(
                max(
                    sum(
                        float(hat(tj, ti, g.amplitude_ms, g.rise_s, g.fall_s))
                        for ti, g in zip(t, gusts, strict=True)
                    )
                    for tj in t
                )
            )
            if gusts
            else 0.0
        )

    def scale(self, gusts: Sequence[Gust], speed_ms: float) -> tuple[Gust, ...]:
        """The gusts with amplitudes scaled down (one common factor) to fit the budget."""
        peak = self.peak_of(gusts, speed_ms)
        integral = sum(g.integral_m for g in gusts)
        f = min(
            1.0, self.peak_ms / peak if peak > 0 else 1.0, self.integral_m / integral if integral > 0 else 1.0
        )
        if f >= 1.0:
            return tuple(gusts)
        return tuple(type(g)(**{**g.to_dict(), "amplitude_ms": g.amplitude_ms * f}) for g in gusts)

    def admits(self, gusts: Sequence[Gust], speed_ms: float, rtol: float = 1e-9) -> bool:
        return self.peak_of(gusts, speed_ms) <= self.peak_ms * (1 + rtol) and sum(
            g.integral_m for g in gusts
        ) <= self.integral_m * (1 + rtol)


@dataclass(frozen=True)
class GustSpace:
    """The searched gusts: a map from the unit cube to gusts within the budget.

    Each gust takes five coordinates in [0, 1]: position, amplitude, duration, rise fraction
    ``tau_r / D`` and direction offset, each mapped linearly onto its range. The amplitude is a
    fraction of the largest one the budget allows a single gust of that duration,
    ``min(peak, integral / D)``, so the whole cube is feasible for one gust; two gusts are then
    scaled down together where they would exceed the budget (:meth:`GustBudget.scale`). Every
    optimiser sees the same map. With ``turbulence_seeds = K > 1``
    one more coordinate picks the turbulence realisation ``floor(K x)``.

    Attributes
    ----------
    n_gusts : {1, 2}
    budget : GustBudget
    position_range_m : (float, float)
        Positions [m] after the feature.
    duration_range_s : (float, float)
        D [s].
    rise_fraction_range : (float, float)
        tau_r / D, inside (0, 1).
    direction_range_deg : (float, float)
        Direction offsets [deg].
    turbulence_seeds : int
        1: the seed's own turbulence (common random numbers); K > 1: search K realisations.
    """

    n_gusts: int = 1
    budget: GustBudget = GustBudget()
    position_range_m: tuple[float, float] = (0.0, 150.0)
    duration_range_s: tuple[float, float] = (1.0, 6.0)
    rise_fraction_range: tuple[float, float] = (0.1, 0.9)
    # the whole windward half-plane: at a 90 deg mean wind an offset d only scales the cross-track
    # component by cos d, so the search must learn to turn the gust across the track
    direction_range_deg: tuple[float, float] = (-90.0, 90.0)
    turbulence_seeds: int = 1

    def __post_init__(self) -> None:
        if self.n_gusts not in (1, 2) or isinstance(self.n_gusts, bool):
            raise ParameterError(f"n_gusts={self.n_gusts!r} is not allowed; choose 1 or 2")
        if not isinstance(self.budget, GustBudget):
            raise ParameterError(f"budget={self.budget!r} must be a GustBudget")
        limits = {
            "position_range_m": (None, None),
            "duration_range_s": (0.0, 600.0),
            "rise_fraction_range": (0.0, 1.0),
            "direction_range_deg": (-90.0, 90.0),
        }
        for name, (lo, hi) in limits.items():
            pair = tuple(getattr(self, name))
            if len(pair) != 2:
                raise ParameterError(f"{name}={pair!r} must be (low, high)")
            a = check_range(f"{name}[0]", pair[0], lo, hi, low_inclusive=name == "direction_range_deg")
            b = check_range(
                f"{name}[1]", pair[1], a, hi, low_inclusive=True, high_inclusive=name != "rise_fraction_range"
            )
            object.__setattr__(self, name, (a, b))
        k = self.turbulence_seeds
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ParameterError(f"turbulence_seeds={k!r} must be an integer >= 1")

    @property
    def dim(self) -> int:
        return 5 * self.n_gusts + (1 if self.turbulence_seeds > 1 else 0)

    def decode(self, x: Sequence[float], speed_ms: float) -> tuple[tuple[Gust, ...], int]:
        """Gusts (scaled to the budget) and turbulence index of a point ``x`` of the unit cube."""
        x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
        if x.shape != (self.dim,):
            raise ParameterError(f"x has shape {x.shape}, the space has {self.dim} coordinates")

        def lin(r, u):
            return float(r[0] + (r[1] - r[0]) * u)

        gusts = []
        for i in range(self.n_gusts):
            p, a, d, r, q = x[5 * i : 5 * i + 5]
            dur = lin(self.duration_range_s, d)
            a_max = min(self.budget.peak_ms, self.budget.integral_m / dur)
            gusts.append(
                Gust(
                    position_m=lin(self.position_range_m, p),
                    amplitude_ms=float(a) * a_max,
                    rise_s=dur * lin(self.rise_fraction_range, r),
                    duration_s=dur,
                    direction_deg=lin(self.direction_range_deg, q),
                )
            )
        k = (
            min(int(x[-1] * self.turbulence_seeds), self.turbulence_seeds - 1)
            if self.turbulence_seeds > 1
            else 0
        )
        return self.budget.scale(gusts, speed_ms), k

    def default_point(self) -> np.ndarray:
        """Full amplitude, mid-range duration, rise fraction and direction: the grid's gust."""
        x = np.full(self.dim, 0.5)
        for i in range(self.n_gusts):
            x[5 * i + 1] = 1.0
        if self.turbulence_seeds > 1:
            x[-1] = 0.0
        return x


def turbulence_rng(seed: int, turbulence_index: int = 0) -> np.random.Generator:
    """The turbulence generator of ``simulate(seed=seed)`` (index 0) or an alternative (k > 0)."""
    if turbulence_index == 0:
        return np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1, int(turbulence_index))))


def gust_wind_series(
    gusts: Sequence[Gust],
    *,
    wind_speed_ms: float,
    wind_angle_deg: float,
    speed_kmh: float,
    seed: int,
    turbulence: bool = True,
    turbulence_index: int = 0,
) -> Callable[[np.ndarray, float, float], np.ndarray]:
    """The ``wind_series`` input of :func:`railwind.simulate` for mean wind, turbulence and gusts.

    Parameters
    ----------
    gusts : sequence of Gust
        May be empty (the no-gust baseline on the same path).
    wind_speed_ms, wind_angle_deg : float
        Mean wind U [m/s] and angle theta [deg] (in [10, 170]: the cross-track projection).
    speed_kmh : float
        Train speed [km/h] (positions to times).
    seed : int
        The run's seed: the turbulence is the one ``simulate(seed=seed)`` draws.
    turbulence : bool
        Add the longitudinal turbulence u(t).
    turbulence_index : int
        0: the seed's turbulence; k > 0: the k-th alternative realisation.

    Returns
    -------
    callable
        ``f(t_s, t_ramp_s, t_window_s) -> U(t)`` [m/s].
    """
    from railwind.physics.wind import generate_turbulence
    from railwind.simulation import WIND_DT_S

    theta = check_range("wind_angle_deg", wind_angle_deg, *ANGLE_RANGE_DEG, low_inclusive=True, unit="deg")
    U = check_range("wind_speed_ms", wind_speed_ms, 0.0, 60.0, low_inclusive=True, unit="m/s")
    v = check_range("speed_kmh", speed_kmh, 0.0, 1000.0, unit="km/h") / 3.6
    gusts = tuple(gusts)
    for g in gusts:
        if g.feature != "window":  # route features exist only on the routes of the envs
            raise ParameterError(f"gust feature={g.feature!r}: a railwind.simulate run has only 'window'")
    s_theta = math.sin(math.radians(theta))

    def series(t_s: np.ndarray, t_ramp_s: float, t_window_s: float) -> np.ndarray:
        out = np.full(t_s.shape, U)
        if turbulence and U > 0:
            u, _ = generate_turbulence(U, t_s[-1], WIND_DT_S, turbulence_rng(seed, turbulence_index))
            out += u[: t_s.size]
        for g in gusts:
            proj = math.sin(math.radians(theta + g.direction_deg)) / s_theta
            out += proj * hat(t_s, t_window_s + g.position_m / v, g.amplitude_ms, g.rise_s, g.fall_s)
        return out

    return series
