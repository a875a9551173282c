"""Rail irregularities: ORE B176 spectra, generation in space, C¹ interpolation for the kernel.

The rails are a displacement input (spec §5.1): at arc length s the lateral position of rail k is
``s_k a + y_rk(s)`` and its top is at height ``z_rk(s)``. This module

* evaluates the one-sided ORE B176 ("German") spectra of spec §6.1 (:func:`ore_psd`) and their
  band variances in closed form (:func:`ore_band_variance`);
* generates one realisation per seed **in space** (spec §6.2, §14.10) by an inverse FFT with
  random phases, together with its exact spectral derivative (:func:`generate_irregularities`);
* interpolates the sampled profile with a C¹ cubic Hermite spline, in numpy
  (:meth:`IrregularityProfile.evaluate`) and as an allocation-free njit function for the
  right-hand side (:func:`hermite_eval`). The two agree to round-off.

Rail channels (rows of ``values``/``slopes``): ``[y_rL, y_rR, z_rL, z_rR]`` in [m], L = outer
(high) rail, +y lateral towards the outer rail, z up (spec §1.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from railwind.errors import ParameterError, check_choice, check_range
from railwind.physics._spectral import RngLike, as_generator, band_bins, fft_length

__all__ = [
    "CHANNELS",
    "CHANNEL_MODES",
    "LEVELS",
    "ORE_B176",
    "RAIL_CHANNELS",
    "IrregularityProfile",
    "generate_irregularities",
    "hermite_eval",
    "hermite_rails",
    "ore_band_variance",
    "ore_psd",
]

# ORE B176 (1989) spectra as reproduced in the "German track spectra" implementations, spec §6.1.
# The same constants appear in public codes of the code index (a NumPy ``PowerSpectrum_German``
# with high/low interference sets; a train-bridge generator with A_v = 4.032e-7 / 10.80e-7,
# Omega_r = 0.0206, Omega_c = 0.8246; TTB-2D, D. Cantero, SoftwareX 20 (2022), citing Guo, Xia,
# De Roeck & Liu, Computers & Structures 112-113 (2012) 205-216). A_g only in the Chinese set.
# Units: A_* [m rad] (so that S is in m^2/(rad/m)), Omega_* [rad/m].
ORE_B176: dict[str, dict[str, float]] = {
    "low": {  # low irregularity, good track
        "A_a": 2.119e-7,
        "A_v": 4.032e-7,
        "A_g": 5.32e-8,
        "Omega_c": 0.8246,
        "Omega_r": 0.0206,
        "Omega_s": 0.4380,
    },
    "high": {  # high irregularity, poor track
        "A_a": 6.125e-7,
        "A_v": 1.080e-6,
        "A_g": 1.032e-7,
        "Omega_c": 0.8246,
        "Omega_r": 0.0206,
        "Omega_s": 0.4380,
    },
}

#: Half distance used to turn the vertical spectrum into the cross-level angle (spec §6.1) [m].
B_CROSS_LEVEL_M = 0.75

CHANNELS: tuple[str, ...] = ("alignment", "vertical", "cross_level", "gauge")
LEVELS: tuple[str, ...] = ("none", "low", "high")
CHANNEL_MODES: tuple[str, ...] = ("default", "full")
RAIL_CHANNELS: tuple[str, ...] = ("y_rL", "y_rR", "z_rL", "z_rR")

# Frequency resolution rule of spec §6.2 (dOmega <= 0.005 rad/m) [rad/m].
_D_OMEGA_MAX = 0.005
# Minimum FFT length in samples: every profile up to 2**17 ds (6.55 km at 0.05 m) is a prefix of
# the same realisation, so the same seed gives the same track at every speed (spec §14.11).
_N_FFT_BASE = 1 << 17
_N_FFT_MAX = 1 << 26


def _level_constants(level: str) -> dict[str, float]:
    check_choice("level", level, ("low", "high"))
    return ORE_B176[level]


def ore_psd(omega_rad_m: float | np.ndarray, channel: str, level: str) -> float | np.ndarray:
    r"""One-sided ORE B176 spectral density of one irregularity channel.

    .. math::

        S_{a,v}(\Omega) = \frac{A_{a,v}\,\Omega_c^2}
        {(\Omega^2+\Omega_r^2)(\Omega^2+\Omega_c^2)},
        \qquad
        S_{c,g}(\Omega) = \frac{K_{c,g}\,\Omega_c^2\,\Omega^2}
        {(\Omega^2+\Omega_r^2)(\Omega^2+\Omega_c^2)(\Omega^2+\Omega_s^2)}

    with ``K_c = A_v / b**2`` (b = 0.75 m) and ``K_g = A_g``.

    Parameters
    ----------
    omega_rad_m : float or array_like
        Spatial angular frequency Omega = 2 pi / wavelength [rad/m], >= 0.
    channel : {"alignment", "vertical", "cross_level", "gauge"}
        Lateral alignment, vertical profile, cross-level angle, gauge.
    level : {"low", "high"}
        Track quality (good / poor track).

    Returns
    -------
    float or ndarray
        S(Omega) [m^2/(rad/m)]; for ``cross_level`` [rad^2/(rad/m)]. Integrate over Omega in
        [0, inf) for the variance (one-sided).

    References
    ----------
    ORE B176, "Bogies with steered or steering wheelsets", Report No. 1 (1989); spec model.md §6.1.
    Guo, Xia, De Roeck & Liu, Computers & Structures 112-113 (2012) 205-216.
    """
    check_choice("channel", channel, CHANNELS)
    c = _level_constants(level)
    om = np.asarray(omega_rad_m, dtype=np.float64)
    if not np.all(np.isfinite(om)) or np.any(om < 0.0):
        bad = om[~(np.isfinite(om) & (om >= 0.0))].ravel()[0]
        raise ParameterError(f"omega_rad_m={float(bad)!r} is outside the allowed range [0, inf) rad/m")
    o2 = om * om
    base = c["Omega_c"] ** 2 / ((o2 + c["Omega_r"] ** 2) * (o2 + c["Omega_c"] ** 2))
    if channel == "alignment":
        s = c["A_a"] * base
    elif channel == "vertical":
        s = c["A_v"] * base
    else:
        k = c["A_v"] / B_CROSS_LEVEL_M**2 if channel == "cross_level" else c["A_g"]
        s = k * base * o2 / (o2 + c["Omega_s"] ** 2)
    return float(s) if s.ndim == 0 else s


def ore_band_variance(channel: str, level: str, wavelength_min_m: float, wavelength_max_m: float) -> float:
    """Exact variance of one ORE channel in a wavelength band.

    The rational spectrum is split into partial fractions in u = Omega**2,
    ``S = sum_i alpha_i / (Omega**2 + p_i)``, each integrating to
    ``alpha_i / sqrt(p_i) * atan(Omega / sqrt(p_i))``.

    Parameters
    ----------
    channel : {"alignment", "vertical", "cross_level", "gauge"}
    level : {"low", "high"}
    wavelength_min_m, wavelength_max_m : float
        Band limits [m], ``0 < min < max``; ``max = inf`` integrates down to Omega = 0.

    Returns
    -------
    float
        Variance [m^2] (cross-level: [rad^2]). Spec §6.1: sqrt gives 1.86 / 2.57 mm (low,
        alignment / vertical, 1-120 m) and 3.17 / 4.21 mm (high).

    References
    ----------
    Spec model.md §6.1 (the 0-inf closed form A pi Omega_c / (2 Omega_r (Omega_r + Omega_c))).
    """
    check_choice("channel", channel, CHANNELS)
    c = _level_constants(level)
    lo = check_range("wavelength_min_m", wavelength_min_m, 0.0, None, unit="m")
    if wavelength_max_m == np.inf:  # the whole spectrum down to Omega = 0
        om_lo = 0.0
    else:
        om_lo = 2.0 * np.pi / check_range("wavelength_max_m", wavelength_max_m, lo, None, unit="m")
    om_hi = 2.0 * np.pi / lo
    if channel in ("alignment", "vertical"):
        amp = c["A_a"] if channel == "alignment" else c["A_v"]
        poles = [c["Omega_r"] ** 2, c["Omega_c"] ** 2]
        numer = 1.0  # numerator polynomial N(u) = 1

        def n_of(u: float) -> float:
            return numer
    else:
        amp = c["A_v"] / B_CROSS_LEVEL_M**2 if channel == "cross_level" else c["A_g"]
        poles = [c["Omega_r"] ** 2, c["Omega_c"] ** 2, c["Omega_s"] ** 2]

        def n_of(u: float) -> float:
            return u  # N(u) = u

    total = 0.0
    for i, p in enumerate(poles):
        alpha = n_of(-p)
        for j, q in enumerate(poles):
            if j != i:
                alpha /= q - p
        r = np.sqrt(p)
        total += alpha / r * (np.arctan(om_hi / r) - np.arctan(om_lo / r))
    return float(amp * c["Omega_c"] ** 2 * total)


# ---------------------------------------------------------------------------------------------
# The sampled profile and its interpolation
# ---------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy", inline="always")
def hermite_basis(t, ds_m, inv_ds):  # pragma: no cover - njit
    """Cubic Hermite basis at the local coordinate ``t`` in [0, 1) of a uniform grid (njit):
    value = y0 + h01 (y1 - y0) + h10 m0 + h11 m1 (h10, h11 carry the ds factor) and its
    derivative d/ds = d01 (y1 - y0) + d10 m0 + d11 m1. Returns (h01, h10, h11, d01, d10, d11);
    shared by :func:`hermite_eval` and the batched kernel's rail lookup (the same bits)."""
    t2 = t * t
    h01 = t2 * (3.0 - 2.0 * t)
    h10 = (t2 * t - 2.0 * t2 + t) * ds_m
    h11 = (t2 * t - t2) * ds_m
    d01 = 6.0 * (t - t2) * inv_ds
    d10 = 3.0 * t2 - 4.0 * t + 1.0
    d11 = 3.0 * t2 - 2.0 * t
    return h01, h10, h11, d01, d10, d11


# inline="always": numba pastes the body into the caller's IR, so the right-hand side does not
# pay a call that marshals four array structs (measured 19 -> 11 ns per call in a njit loop).
# No fast-math, like the right-hand side (equations.FASTMATH): results must not depend on inlining.
@njit(cache=True, error_model="numpy", inline="always")
def hermite_eval(s0_m, ds_m, values, slopes, s_m, out_val, out_slope):  # pragma: no cover - njit
    """Rail values and slopes at one arc length, C¹ cubic Hermite on a uniform grid (njit).

    Writes ``out_val[c]`` [m] and ``out_slope[c]`` [m/m] for the four rail channels
    ``[y_rL, y_rR, z_rL, z_rR]``; no allocation. Same rule as
    :meth:`IrregularityProfile.evaluate`: zero before the first node, the last node's value with
    zero slope beyond the last node, NaN for a NaN ``s_m`` (a diverged state stays visible).

    Parameters
    ----------
    s0_m, ds_m : float
        First node [m] and node spacing [m].
    values, slopes : ndarray (4, N), float64, C-contiguous
        Node values [m] and slopes [m/m].
    s_m : float
        Arc length [m].
    out_val, out_slope : ndarray (4,), float64
        Outputs.
    """
    rail = hermite_rails(s0_m, ds_m, values, slopes, s_m)
    for c in range(4):
        out_val[c] = rail[c]
        out_slope[c] = rail[4 + c]


@njit(cache=True, error_model="numpy", inline="always")
def hermite_rails(s0_m, ds_m, values, slopes, s_m):  # pragma: no cover - njit
    """:func:`hermite_eval` returning the values: (y_rL, y_rR, z_rL, z_rR) [m] then their slopes
    [m/m] as one 8-tuple (the right-hand side keeps them in registers: no stores into a scratch
    array, no array views)."""
    n = values.shape[1]
    inv_ds = 1.0 / ds_m  # one division instead of two (called 16 times per RK4 step)
    x = (s_m - s0_m) * inv_ds
    if not x >= 0.0:  # before the start, or NaN
        f = x if x != x else 0.0
        return f, f, f, f, f, f, f, f
    if x >= n - 1:  # hold the last value beyond the end
        j = n - 1
        return values[0, j], values[1, j], values[2, j], values[3, j], 0.0, 0.0, 0.0, 0.0
    i = int(x)
    h01, h10, h11, d01, d10, d11 = hermite_basis(x - i, ds_m, inv_ds)
    d = (
        values[0, i + 1] - values[0, i],
        values[1, i + 1] - values[1, i],
        values[2, i + 1] - values[2, i],
        values[3, i + 1] - values[3, i],
    )
    return (
        values[0, i] + h01 * d[0] + h10 * slopes[0, i] + h11 * slopes[0, i + 1],
        values[1, i] + h01 * d[1] + h10 * slopes[1, i] + h11 * slopes[1, i + 1],
        values[2, i] + h01 * d[2] + h10 * slopes[2, i] + h11 * slopes[2, i + 1],
        values[3, i] + h01 * d[3] + h10 * slopes[3, i] + h11 * slopes[3, i + 1],
        d01 * d[0] + d10 * slopes[0, i] + d11 * slopes[0, i + 1],
        d01 * d[1] + d10 * slopes[1, i] + d11 * slopes[1, i + 1],
        d01 * d[2] + d10 * slopes[2, i] + d11 * slopes[2, i + 1],
        d01 * d[3] + d10 * slopes[3, i] + d11 * slopes[3, i + 1],
    )


def _readonly(a: np.ndarray, name: str) -> np.ndarray:
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] != 4 or arr.shape[1] < 2:
        raise ParameterError(f"{name} must have shape (4, N) with N >= 2, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} contains non-finite values")
    view = arr.view()  # a view, so the caller's array keeps its own flags
    view.flags.writeable = False
    return view


@dataclass(frozen=True)
class IrregularityProfile:
    """Rail irregularities sampled on a uniform arc-length grid.

    Attributes
    ----------
    s0_m : float
        Arc length of the first node [m].
    ds_m : float
        Node spacing [m].
    values : ndarray (4, N), float64, C-contiguous, read-only
        Rail channels ``[y_rL, y_rR, z_rL, z_rR]`` [m] at ``s0_m + j ds_m``; L = outer (high)
        rail, +y towards the outer rail, z up.
    slopes : ndarray (4, N), float64, C-contiguous, read-only
        d/ds of the same channels [m/m] (exact spectral derivative, not a finite difference).
    level : str
        ``"none"``, ``"low"`` or ``"high"``.
    seed : int or None
        The int seed if one was given to :func:`generate_irregularities`, else None.
    channels : str
        ``"default"`` (alignment and vertical, identical on both rails) or ``"full"``.

    Notes
    -----
    Outside the grid: zero before ``s0_m``; beyond the last node the last value is held with
    zero slope (a slope jump there: generate the profile longer than the run needs).
    Rates for the contact (spec §14.2): ``ydot_rk = V * slope``.
    """

    s0_m: float
    ds_m: float
    values: np.ndarray
    slopes: np.ndarray
    level: str
    seed: int | None = None
    channels: str = "default"

    def __post_init__(self) -> None:
        object.__setattr__(self, "s0_m", check_range("s0_m", self.s0_m, unit="m"))
        object.__setattr__(self, "ds_m", check_range("ds_m", self.ds_m, 0.0, None, unit="m"))
        values = _readonly(self.values, "values")
        slopes = _readonly(self.slopes, "slopes")
        if values.shape != slopes.shape:
            raise ParameterError(f"values {values.shape} and slopes {slopes.shape} must have the same shape")
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "slopes", slopes)
        check_choice("level", self.level, LEVELS)
        check_choice("channels", self.channels, CHANNEL_MODES)

    @property
    def n_nodes(self) -> int:
        """Number of grid nodes N."""
        return int(self.values.shape[1])

    @property
    def s_end_m(self) -> float:
        """Arc length of the last node [m]."""
        return self.s0_m + (self.n_nodes - 1) * self.ds_m

    @property
    def s_grid_m(self) -> np.ndarray:
        """Arc length of every node [m]."""
        return self.s0_m + self.ds_m * np.arange(self.n_nodes)

    def evaluate(self, s_m: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rail values and slopes at arc lengths ``s_m`` (C¹ cubic Hermite, vectorised).

        Parameters
        ----------
        s_m : float or array_like
            Arc length(s) [m]; flattened.

        Returns
        -------
        values : ndarray (4, n)
            ``[y_rL, y_rR, z_rL, z_rR]`` [m].
        slopes : ndarray (4, n)
            Their derivatives d/ds [m/m] (the derivative of the interpolating cubic).

        Notes
        -----
        Same arithmetic as :func:`hermite_eval`: zero before the first node, last value held
        (zero slope) after the last node, NaN for NaN input.
        """
        s = np.asarray(s_m, dtype=np.float64).ravel()
        n = self.n_nodes
        x = (s - self.s0_m) / self.ds_m
        out_v = np.zeros((4, s.size))
        out_s = np.zeros((4, s.size))
        nan = np.isnan(x)
        out_v[:, nan] = np.nan
        out_s[:, nan] = np.nan
        after = x >= n - 1
        out_v[:, after] = self.values[:, n - 1 : n]
        inside = (x >= 0.0) & ~after
        xi = x[inside]
        i = xi.astype(np.intp)
        t = xi - i
        t2 = t * t
        h01 = t2 * (3.0 - 2.0 * t)
        h10 = (t2 * t - 2.0 * t2 + t) * self.ds_m
        h11 = (t2 * t - t2) * self.ds_m
        d01 = 6.0 * (t - t2) / self.ds_m
        d10 = 3.0 * t2 - 4.0 * t + 1.0
        d11 = 3.0 * t2 - 2.0 * t
        y0 = self.values[:, i]
        dy = self.values[:, i + 1] - y0
        m0 = self.slopes[:, i]
        m1 = self.slopes[:, i + 1]
        out_v[:, inside] = y0 + h01 * dy + h10 * m0 + h11 * m1
        out_s[:, inside] = d01 * dy + d10 * m0 + d11 * m1
        return out_v, out_s


# ---------------------------------------------------------------------------------------------
# Generation
# ---------------------------------------------------------------------------------------------


def _cosine_taper(s: np.ndarray, start: float, length: float) -> tuple[np.ndarray, np.ndarray]:
    """Taper w(s): 0 before ``start``, ½(1 - cos) over ``length``, 1 after; and dw/ds."""
    xi = np.clip((s - start) / length, 0.0, 1.0)
    w = 0.5 * (1.0 - np.cos(np.pi * xi))
    inside = (xi > 0.0) & (xi < 1.0)
    dw = np.where(inside, 0.5 * np.pi / length * np.sin(np.pi * xi), 0.0)
    w[xi >= 1.0] = 1.0  # exactly 1 after the ramp, so the profile there is untouched
    return w, dw


def generate_irregularities(
    level: str,
    rng: RngLike,
    length_m: float,
    *,
    s_start_m: float = -30.0,
    ramp_start_m: float = 10.0,
    ramp_length_m: float = 40.0,
    wavelength_min_m: float = 1.0,
    wavelength_max_m: float = 120.0,
    ds_m: float = 0.05,
    channels: str = "default",
) -> IrregularityProfile:
    r"""Generate one realisation of ORE B176 rail irregularities in space.

    Each channel is a random-phase Fourier series

    .. math:: x(s) = \sum_k \sqrt{2 S(\Omega_k)\,\Delta\Omega_k}\,
              \cos(\Omega_k (s - s_0) + \varphi_k),\qquad \varphi_k \sim U(0, 2\pi),

    restricted to the wavelength band and summed by one inverse real FFT (spec §6.2). The FFT
    period is the smallest power of two of samples that is >= 2**17, >= the profile and
    >= 2 pi / 0.005 rad/m, so dOmega <= 0.005 rad/m and the profile of a shorter request is a
    prefix of a longer one (same seed, same ``ds_m`` and band, up to 6.55 km at 0.05 m): the same
    track at every speed. Bins at the band edges carry only their overlap with the band. The
    slopes are the exact derivative of the same series (each term times ``i Omega_k``). The mean
    over a full period is exactly zero (no Omega = 0 term).

    Parameters
    ----------
    level : {"none", "low", "high"}
        ORE level (spec §6.1); ``"none"`` gives a perfect track (zeros everywhere).
    rng : int, numpy.random.SeedSequence or numpy.random.Generator
        Source of every random draw (phases of alignment, vertical, cross-level and gauge, in
        that order, drawn in both channel modes so "default" and "full" share y_a and z_v).
    length_m : float
        Track length [m] covered from s = 0: the last node is at s >= ``length_m``.
    s_start_m : float
        First node [m] (negative: room for the rear wheelsets behind s = 0).
    ramp_start_m, ramp_length_m : float
        Cosine taper (spec §6.2): the profile is exactly 0 for s < ``ramp_start_m`` and untouched
        for s >= ``ramp_start_m + ramp_length_m`` [m]; the slopes follow the product rule.
    wavelength_min_m, wavelength_max_m : float
        Wavelength band [m] (default 1-120 m, spec §0). ``wavelength_min_m >= 4 ds_m`` so the
        shortest wave has 4+ nodes (Hermite error <= 1.6 % there; 2e-5 at 20 nodes).
    ds_m : float
        Node spacing [m] (spec §14.10: <= 0.05 m recommended).
    channels : {"default", "full"}
        ``"default"``: y_rL = y_rR = y_a, z_rL = z_rR = z_v (the paper's input). ``"full"``
        adds the cross-level angle chi and the gauge g (spec §14.10):
        z_rL,R = z_v ± b chi (b = 0.75 m), y_rL,R = y_a ± g/2.

    Returns
    -------
    IrregularityProfile

    Raises
    ------
    ParameterError
        For an unknown level or channel mode, a bad ``rng``, or a value outside its range.

    References
    ----------
    Spec model.md §6.1, §6.2, §14.10, §14.11. Shinozuka & Deodatis, "Simulation of stochastic
    processes by spectral representation", Appl. Mech. Rev. 44 (1991) 191-204.
    """
    check_choice("level", level, LEVELS)
    check_choice("channels", channels, CHANNEL_MODES)
    gen = as_generator(rng)
    seed = int(rng) if isinstance(rng, int | np.integer) else None
    ds = check_range("ds_m", ds_m, 0.0, 1.0, unit="m")
    s0 = check_range("s_start_m", s_start_m, unit="m")
    end = check_range("length_m", length_m, s0 + ds, None, low_inclusive=True, unit="m")
    lam_min = check_range("wavelength_min_m", wavelength_min_m, 4.0 * ds, None, low_inclusive=True, unit="m")
    lam_max = check_range("wavelength_max_m", wavelength_max_m, lam_min, None, unit="m")
    r0 = check_range("ramp_start_m", ramp_start_m, s0, None, low_inclusive=True, unit="m")
    rl = check_range("ramp_length_m", ramp_length_m, 0.0, None, unit="m")

    if level == "none":
        zeros = np.zeros((4, 2))
        return IrregularityProfile(s0, ds, zeros, zeros, "none", seed, channels)

    n_out = int(np.ceil((end - s0) / ds - 1e-9)) + 1
    n_fft = fft_length(
        max(n_out, int(np.ceil(2.0 * np.pi / (_D_OMEGA_MAX * ds)))),
        _N_FFT_BASE,
        _N_FFT_MAX,
        "the irregularity profile",
    )
    d_omega = 2.0 * np.pi / (n_fft * ds)
    k, width, mid = band_bins(n_fft, d_omega, 2.0 * np.pi / lam_max, 2.0 * np.pi / lam_min)
    omega = k * d_omega
    phases = gen.uniform(0.0, 2.0 * np.pi, size=(len(CHANNELS), k.size))

    def synth(channel: str, row: int) -> tuple[np.ndarray, np.ndarray]:
        amp = np.sqrt(2.0 * ore_psd(mid, channel, level) * width)
        # irfft(X)[j] = (1/N) sum X_k e^{2 pi i k j / N} + c.c.: X_k = (N/2) a_k e^{i phi_k}
        # gives sum_k a_k cos(Omega_k s_j + phi_k) with s_j = j ds.
        spec = np.zeros(n_fft // 2 + 1, dtype=np.complex128)
        spec[k] = 0.5 * n_fft * amp * np.exp(1j * phases[row])
        x = np.fft.irfft(spec, n=n_fft)[:n_out]
        spec[k] *= 1j * omega  # exact derivative of every term
        dx = np.fft.irfft(spec, n=n_fft)[:n_out]
        return x, dx

    y_a, dy_a = synth("alignment", 0)
    z_v, dz_v = synth("vertical", 1)
    values = np.empty((4, n_out))
    slopes = np.empty((4, n_out))
    if channels == "full":
        chi, dchi = synth("cross_level", 2)
        g, dg = synth("gauge", 3)
        b = B_CROSS_LEVEL_M
        values[0], values[1] = y_a + 0.5 * g, y_a - 0.5 * g
        slopes[0], slopes[1] = dy_a + 0.5 * dg, dy_a - 0.5 * dg
        values[2], values[3] = z_v + b * chi, z_v - b * chi
        slopes[2], slopes[3] = dz_v + b * dchi, dz_v - b * dchi
    else:
        values[0] = values[1] = y_a
        slopes[0] = slopes[1] = dy_a
        values[2] = values[3] = z_v
        slopes[2] = slopes[3] = dz_v

    # Ramp-in (spec §6.2): a non-zero rail input under a wheel at t = 0 is a K_rz z_r impulse.
    s = s0 + ds * np.arange(n_out)
    w, dw = _cosine_taper(s, r0, rl)
    slopes = slopes * w + values * dw
    values = values * w
    return IrregularityProfile(s0, ds, values, slopes, level, seed, channels)
