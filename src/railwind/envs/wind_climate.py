"""Episode wind: a mean wind drawn from a climate, turbulence, discrete gusts, an anemometer.

Per episode (:func:`draw_episode_wind`, all randomness from the Generator given):

* mean speed U [m/s] at 4 m: fixed, uniform in a range, or Weibull(k, c) (the usual
  distribution of 10-min mean wind speeds), clipped to ``wind_speed_max_ms``;
* mean direction: fixed or uniform. It is the direction the wind **blows to**, counter-clockwise
  from the route's initial heading in the ``"geographic"`` frame (the relative angle then turns
  with the track through curves), or relative to the current direction of travel in the
  ``"track"`` frame (what :func:`railwind.simulate` does);
* turbulence u(t), w(t) from :func:`railwind.physics.wind.generate_turbulence` (Simiu-Scanlan,
  spec §7.1) over the whole episode;
* discrete gusts at Poisson times, each of the "Chinese hat" shape of
  :func:`railwind.physics.wind.chinese_hat_gust` with a peak factor drawn from a range.

The horizontal speed U + u + gusts is ramped in with a 1.5 s cosine (spec §14.13) so the start
equilibrium meets no step load; the anemometer (a station beside the line, not a vehicle sensor)
reads the unramped wind.

Per control step (:meth:`EpisodeWind.step_input`) the wind becomes a
:class:`~railwind.physics.simulator.WindInput` for the kernel. The kernel takes one wind angle
and one side (``wind_to``) per call, so the relative direction is evaluated at the car CG at the
start of the step and held for the step, like curvature and cant. An optional adversarial gust
(speed and direction offset, linear in time over the step) is added as a horizontal vector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from railwind.physics.simulator import WindInput
from railwind.physics.wind import chinese_hat_gust, cosine_ramp, generate_turbulence

__all__ = ["EpisodeWind", "draw_episode_wind", "WIND_DT_S", "WIND_RAMP_S", "WIND_RAMP_START_S"]

WIND_DT_S = 0.05  # [s] wind sample step: resolves the 10 Hz upper band edge (Nyquist)
WIND_RAMP_S = 1.5  # [s] cosine ramp of mean wind, turbulence and gusts (spec §14.13)
WIND_RAMP_START_S = 0.5  # [s] ramp start after the reset (the train starts in equilibrium)
GUST_WINDOW_S = 3.0  # [s] WMO gust averaging: the anemometer's gust is the 3-s maximum


def _wrap(angle_rad: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    a = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


@dataclass
class EpisodeWind:
    """The wind of one episode, sampled at ``t = k WIND_DT_S`` from the reset.

    Attributes
    ----------
    mean_ms : float
        Mean speed U [m/s].
    direction_rad : float
        Direction the mean wind blows to [rad] (frame: see ``frame``).
    frame : {"geographic", "track"}
        Reference of ``direction_rad``.
    along_ms : ndarray
        Horizontal speed U + u + gusts [m/s], unramped (what the anemometer sees).
    vertical_ms : ndarray
        Vertical turbulence w [m/s], unramped.
    ramp : ndarray
        Cosine ramp factor of the same samples.
    """

    mean_ms: float
    direction_rad: float
    frame: str
    along_ms: np.ndarray
    vertical_ms: np.ndarray
    ramp: np.ndarray

    def __post_init__(self) -> None:
        self.dt_s = WIND_DT_S
        self.acting_along = self.ramp * self.along_ms
        self.acting_vertical = self.ramp * self.vertical_ms
        # trailing 3-s maximum of every sample, so the anemometer read is a lookup per step
        w = int(round(GUST_WINDOW_S / self.dt_s)) + 1
        padded = np.concatenate([np.full(w - 1, -np.inf), self.along_ms])
        self.gust_ms = np.lib.stride_tricks.sliding_window_view(padded, w).max(axis=1)

    def relative_direction(self, heading_rad: float) -> float:
        """Mean-wind direction relative to the direction of travel, wrapped to (-pi, pi] [rad]
        (positive: blowing to the left of travel, +y)."""
        if self.frame == "track":
            return _wrap(self.direction_rad)
        return _wrap(self.direction_rad - heading_rad)

    def step_input(
        self,
        t0_s: float,
        t1_s: float,
        heading_rad: float,
        gust: tuple[float, float, float] | None = None,
    ) -> tuple[WindInput, int, float]:
        """Wind input for the control step [t0, t1], its side (wind_to) and relative angle.

        Parameters
        ----------
        t0_s, t1_s : float
            Start and end of the control step [s].
        heading_rad : float
            Heading of the track at the car CG [rad].
        gust : (g0, g1, offset_rad), optional
            An added gust of speed g0 at t0 rising linearly to g1 at t1 [m/s], blowing at
            ``offset_rad`` from the mean direction.

        Returns
        -------
        wind : WindInput
            For :attr:`railwind.physics.simulator.Simulator.wind`.
        wind_to : int
            +1: the wind blows towards +y (left of travel), -1: towards -y.
        angle_deg : float
            Angle between the direction of travel and where the wind blows to [deg], [0, 180].
        """
        rel = self.relative_direction(heading_rad)
        if gust is None or (gust[0] == 0.0 and gust[1] == 0.0):
            side = 1 if rel >= 0.0 else -1
            angle = math.degrees(abs(rel))
            # the whole record: the kernel interpolates at t and holds beyond the ends
            return WindInput(0.0, self.dt_s, self.acting_along, self.acting_vertical, angle), side, angle
        g0, g1, offset = gust
        k0 = max(0, int(math.floor(t0_s / self.dt_s)))
        k1 = min(self.along_ms.size - 1, int(math.ceil(t1_s / self.dt_s)) + 1)
        k1 = max(k1, k0 + 1)
        t = np.arange(k0, k1 + 1) * self.dt_s
        idx = np.minimum(np.arange(k0, k1 + 1), self.along_ms.size - 1)
        base = self.acting_along[idx]
        span = max(t1_s - t0_s, 1e-12)
        g = g0 + (g1 - g0) * np.clip((t - t0_s) / span, 0.0, 1.0)
        # horizontal vector sum in the travel frame: mean direction rel, gust at rel + offset
        bx = base * math.cos(rel) + g * math.cos(rel + offset)
        by = base * math.sin(rel) + g * math.sin(rel + offset)
        speed = np.hypot(bx, by)
        # one direction per call (the kernel's wind angle is a scalar): that of the step mean
        ang = math.atan2(float(by.mean()), float(bx.mean()))
        side = 1 if ang >= 0.0 else -1
        angle = math.degrees(abs(ang))
        wind = WindInput(float(t[0]), self.dt_s, speed, self.acting_vertical[idx].copy(), angle)
        return wind, side, angle

    def acting_speed(self, t0_s: float, t1_s: float) -> float:
        """Largest ramped horizontal wind speed acting in [t0, t1] [m/s]."""
        k0 = max(0, int(math.floor(t0_s / self.dt_s)))
        k1 = min(self.along_ms.size - 1, int(math.ceil(t1_s / self.dt_s)))
        return float(self.acting_along[k0 : k1 + 1].max())

    def anemometer(self, t_s: float) -> tuple[float, float]:
        """(current speed, 3-s gust) [m/s] of the unramped wind at time ``t_s``."""
        k = min(self.along_ms.size - 1, max(0, int(round(t_s / self.dt_s))))
        return float(self.along_ms[k]), float(self.gust_ms[k])


def draw_episode_wind(
    rng: np.random.Generator,
    duration_s: float,
    *,
    speed: float | tuple[float, float] | None,
    weibull_scale_ms: float,
    weibull_shape: float,
    speed_max_ms: float,
    direction_deg: float | tuple[float, float] | None,
    frame: str,
    turbulence: bool,
    gust_rate_per_min: float,
    gust_peak_factor: tuple[float, float],
) -> EpisodeWind:
    """Draw the wind of one episode (see the module docstring).

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of every draw, in a fixed order: speed, direction, gusts, turbulence phases.
    duration_s : float
        Length of the record [s] (the episode time limit plus margin).
    speed : float, (low, high) or None
        Mean speed [m/s]: fixed, uniform in a range, or None for Weibull.
    weibull_scale_ms, weibull_shape : float
        Weibull scale c [m/s] and shape k.
    speed_max_ms : float
        Upper clip of a drawn speed [m/s].
    direction_deg : float, (low, high) or None
        Direction the wind blows to [deg]: fixed, uniform in a range, or None for uniform in
        [0, 360).
    frame : {"geographic", "track"}
        Reference of the direction.
    turbulence : bool
        Add Simiu-Scanlan turbulence.
    gust_rate_per_min : float
        Mean number of discrete gusts per minute (Poisson).
    gust_peak_factor : (low, high)
        Range of the gusts' peak factor g (gust amplitude g I_u U).
    """
    if speed is None:
        U = float(weibull_scale_ms * rng.weibull(weibull_shape))
    elif isinstance(speed, tuple):
        U = float(rng.uniform(speed[0], speed[1]))
    else:
        U = float(speed)
    U = min(max(U, 0.0), speed_max_ms)
    if direction_deg is None:
        direction = float(rng.uniform(0.0, 360.0))
    elif isinstance(direction_deg, tuple):
        direction = float(rng.uniform(direction_deg[0], direction_deg[1]))
    else:
        direction = float(direction_deg)
    n = int(math.ceil(duration_s / WIND_DT_S)) + 2
    t = np.arange(n) * WIND_DT_S
    along = np.full(n, U)
    n_gusts = int(rng.poisson(gust_rate_per_min * duration_s / 60.0)) if U > 0.0 else 0
    for _ in range(n_gusts):
        tp = float(rng.uniform(0.0, duration_s))
        g = float(rng.uniform(gust_peak_factor[0], gust_peak_factor[1]))
        along += chinese_hat_gust(t, U, t_peak_s=tp, peak_factor=g) - U
    if turbulence and U > 0.0:
        u, w = generate_turbulence(U, t[-1], WIND_DT_S, rng)
        along += u[:n]
        vertical = np.ascontiguousarray(w[:n])
    else:
        vertical = np.zeros(n)
    ramp = cosine_ramp(t, WIND_RAMP_START_S, WIND_RAMP_S)
    return EpisodeWind(U, math.radians(direction), frame, along, vertical, np.asarray(ramp))
