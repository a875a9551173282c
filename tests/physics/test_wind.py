"""Tests of railwind.physics.wind against spec §7.1 and exact integrals of the spectra."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from railwind.errors import ParameterError
from railwind.physics.wind import (
    band_variance_longitudinal,
    chinese_hat_gust,
    cosine_ramp,
    friction_velocity,
    generate_turbulence,
    gust_peak_factor,
    integral_time_scale_u,
    psd_longitudinal,
    psd_vertical,
    turbulence_intensity,
)

# Spec §7.1 check case.
U, Z, Z0 = 17.2, 4.0, 0.05
DT = 0.05  # [s] resolves the 10 Hz band edge (Nyquist)
N_PERIOD = 1 << 16  # FFT period of records up to 2**16 samples (wind._N_FFT_BASE)
BAND = (0.005, 10.0)  # [Hz] spec §7.1


def integral(f, a: float, b: float) -> float:
    """Numerical integral split at 1 Hz (the spectra fall by decades across the range)."""
    if b <= 1.0 or a >= 1.0:
        return quad(f, a, b, limit=500, epsabs=0.0)[0]
    return quad(f, a, 1.0, limit=500, epsabs=0.0)[0] + quad(f, 1.0, b, limit=500, epsabs=0.0)[0]


@pytest.fixture(scope="module")
def record() -> tuple[np.ndarray, np.ndarray]:
    # exactly one FFT period: t = 0 .. (2**16 - 1) dt, i.e. 3276.75 s
    return generate_turbulence(U, (N_PERIOD - 1) * DT, DT, 2024)


def test_friction_velocity_spec_value():
    # Expected: spec §7.1, u* = 0.4 U / ln(z/z0) = 1.570 m/s at U = 17.2, z = 4, z0 = 0.05.
    assert friction_velocity(U, Z, Z0) == pytest.approx(1.570, abs=5e-4)
    assert friction_velocity(0.0) == 0.0


def test_spectra_exact_variances():
    # Expected: spec §7.1 "checks (exact integrals)": sigma_u^2 = 6 u*^2 (exact identity of the
    # Kaimal form) and sigma_w^2 = 1.673 u*^2 (printed to 4 digits), over 0..inf.
    us2 = friction_velocity(U, Z, Z0) ** 2
    var_u = integral(lambda n: psd_longitudinal(n, U, Z, Z0), 0.0, np.inf)
    var_w = integral(lambda n: psd_vertical(n, U, Z, Z0), 0.0, np.inf)
    assert var_u / us2 == pytest.approx(6.0, rel=1e-6)
    assert var_w / us2 == pytest.approx(1.673, abs=5e-4)
    # spec §7.1: sigma_u = 3.85 m/s (I_u = 0.224), sigma_w = 2.03 m/s
    assert math.sqrt(var_u) == pytest.approx(3.85, abs=5e-3)
    assert math.sqrt(var_w) == pytest.approx(2.03, abs=5e-3)
    assert turbulence_intensity(Z, Z0) == pytest.approx(0.224, abs=5e-4)


def test_band_variance_helper_equals_quad():
    # Expected: spec §7.1 band formula 6 u*^2 [(1+50 f1)^(-2/3) - (1+50 f2)^(-2/3)] is the exact
    # integral of S_uu: compare with quadrature for several bands.
    for n1, n2 in ((0.005, 10.0), (0.0, 0.1), (0.5, 5.0), (0.0, np.inf)):
        ref = integral(lambda n: psd_longitudinal(n, U, Z, Z0), n1, n2)
        assert band_variance_longitudinal(n1, n2, U, Z, Z0) == pytest.approx(ref, rel=1e-9)


def test_spectra_forms_at_one_point():
    # Expected: hand evaluation of spec §7.1 at f = 1 (n = U/z): n S_uu / u*^2 = 200 / 51^(5/3),
    # n S_ww / u*^2 = 3.36 / 11 (the corrected vertical form, not 3.36 / 11^(5/3)).
    us2 = friction_velocity(U, Z, Z0) ** 2
    n = U / Z
    assert n * psd_longitudinal(n, U, Z, Z0) / us2 == pytest.approx(200.0 / 51.0 ** (5 / 3))
    assert n * psd_vertical(n, U, Z, Z0) / us2 == pytest.approx(3.36 / 11.0)


def test_generated_variance_equals_band_integral(record):
    # Expected: the variance of u in the generated band equals the band integral of spec §7.1.
    # Needed length: for a Gaussian record of length D the sample variance scatters by
    # var/sigma^4 = int S^2 dn / (D sigma^4) = 9.52 (z/U) / D for the Kaimal form, i.e. 2.5 %
    # at one hour and 1 % only after 6 h. Over one whole FFT period the random-phase sum has
    # exactly the variance sum(a_k^2)/2, the midpoint sum of the band integral (error ~ dn^2),
    # so a one-period record (3276.75 s) is compared at 0.5 %.
    u, w = record
    assert u.size == N_PERIOD
    var_u_ref = band_variance_longitudinal(*BAND, U, Z, Z0)
    var_w_ref = integral(lambda n: psd_vertical(n, U, Z, Z0), *BAND)
    assert np.var(u) == pytest.approx(var_u_ref, rel=5e-3)
    assert np.var(w) == pytest.approx(var_w_ref, rel=5e-3)
    assert abs(np.mean(u)) < 1e-9 and abs(np.mean(w)) < 1e-9  # no n = 0 term


def test_u_and_w_are_independent(record):
    # Expected: independent phases, so the sample correlation over one period is a sum of
    # random cosines with zero mean and variance (dn / 2) int S_uu S_ww dn / (sigma_u^2 sigma_w^2)
    # (dn = 1 / (2**16 dt)); tolerance 4 sigma.
    u, w = record
    dn = 1.0 / (N_PERIOD * DT)
    cross = integral(lambda n: psd_longitudinal(n, U, Z, Z0) * psd_vertical(n, U, Z, Z0), *BAND)
    sigma = math.sqrt(0.5 * dn * cross / (np.var(u) * np.var(w)))
    assert abs(np.corrcoef(u, w)[0, 1]) < 4.0 * sigma


def test_welch_spectrum_matches_psd(record):
    # Expected: Welch estimate / PSD has relative standard deviation sqrt((1 + 2 * 0.167**2) / K)
    # per bin (Hann, 50 % overlap, K segments, Welch 1967) and about m/2 independent bins in an
    # octave band of m bins (adjacent Hann bins' powers correlate with 4/9): 4 sigma per band.
    # Bands start 7 bins above the 0.005 Hz band edge and end at half the 10 Hz edge.
    u, w = record
    nperseg = 4096  # 204.8 s segments, 0.0049 Hz resolution
    n_seg = (u.size - nperseg) // (nperseg // 2) + 1
    for x, psd in ((u, psd_longitudinal), (w, psd_vertical)):
        f, pxx = welch(x, fs=1.0 / DT, window="hann", nperseg=nperseg)
        edges = 0.04 * 2.0 ** np.arange(8)  # 0.04 ... 5.12 Hz
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            sel = (f >= lo) & (f < min(hi, 5.0))
            ratio = np.mean(pxx[sel] / psd(f[sel], U, Z, Z0))
            sigma = math.sqrt((1.0 + 2.0 * 0.167**2) / (n_seg * sel.sum() / 2.0))
            assert abs(ratio - 1.0) < 4.0 * sigma, (psd.__name__, lo, ratio, sigma)


def test_record_length_and_prefix():
    # Expected: samples at t = k dt, k = 0..ceil(duration/dt) (the brief); a shorter record is a
    # prefix of a longer one for the same seed (fixed 2**16-sample FFT period).
    u, w = generate_turbulence(U, 3.0, 5e-3, 1, n_max_hz=10.0)
    assert u.shape == w.shape == (601,)
    u1, _ = generate_turbulence(U, 60.0, DT, 3)
    u2, _ = generate_turbulence(U, 600.0, DT, 3)
    assert u1.size == 1201
    np.testing.assert_array_equal(u1, u2[: u1.size])


def test_same_seed_identical_different_seed_differs():
    # Expected: style habit 6 - all randomness from the Generator.
    a = generate_turbulence(U, 100.0, DT, 5)
    b = generate_turbulence(U, 100.0, DT, np.random.default_rng(5))
    c = generate_turbulence(U, 100.0, DT, 6)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.allclose(a[0], c[0])


def test_zero_wind_gives_zeros():
    # Expected: U = 0 means no turbulence (u* = 0), and nothing is drawn from the Generator.
    gen = np.random.default_rng(0)
    state = gen.bit_generator.state
    u, w = generate_turbulence(0.0, 10.0, DT, gen)
    assert u.shape == (201,) and np.all(u == 0.0) and np.all(w == 0.0)
    assert gen.bit_generator.state == state
    assert np.all(psd_longitudinal(np.array([0.0, 1.0]), 0.0) == 0.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(dt_s=0.1), r"dt_s=0.1 is outside the allowed range \(0, 0.05\] s"),
        (dict(dt_s=0.02, n_max_hz=30.0), "dt_s=0.02"),
        (dict(U_ms=-1.0), "U_ms=-1.0"),
        (dict(duration_s=-1.0), "duration_s=-1.0"),
        (dict(z0_m=5.0), "z_m=4.0"),
        (dict(z0_m=0.0), "z0_m=0.0"),
        (dict(n_min_hz=20.0), "n_max_hz=10.0"),
        (dict(dn_hz=0.0), "dn_hz=0.0"),
        (dict(rng=1.5), "rng=1.5"),
    ],
)
def test_bad_inputs_raise_parameter_error(kwargs, match):
    # Expected: style habit 11 - ParameterError naming the parameter, its value and the range;
    # dt must resolve n_max (dt <= 1 / (2 n_max), spec §7.1 band up to 10 Hz).
    args = dict(U_ms=U, duration_s=10.0, dt_s=DT, rng=0) | kwargs
    with pytest.raises(ParameterError, match=match):
        generate_turbulence(**args)
    with pytest.raises(ParameterError, match="n_hz=-1.0"):
        psd_vertical([1.0, -1.0], U)


def test_cosine_ramp():
    # Expected: spec §7.1/§14.13 cosine ramp: 0 before, 1/2 (1 - cos) during, 1 after.
    t = np.array([0.0, 1.0, 1.375, 1.75, 2.5, 9.0])
    r = cosine_ramp(t, 1.0, 1.5)
    np.testing.assert_allclose(r, [0.0, 0.0, 0.5 * (1 - math.cos(math.pi / 4)), 0.5, 1.0, 1.0])
    assert r[-1] == 1.0 and r[1] == 0.0
    assert cosine_ramp(0.5, 1.0, 0.0) == 0.0 and cosine_ramp(1.0, 1.0, 0.0) == 1.0
    with pytest.raises(ParameterError, match="ramp_s=-1"):
        cosine_ramp(t, 0.0, -1.0)


def test_integral_time_scale():
    # Expected: T_u = S_uu(0) / (4 sigma_u^2) (one-sided S in Hz) with sigma_u^2 = 6 u*^2,
    # computed here from the PSD itself; 25 z / (3 U) = 1.94 s at 17.2 m/s.
    s0 = psd_longitudinal(0.0, U, Z, Z0)
    assert integral_time_scale_u(U, Z) == pytest.approx(s0 / (4.0 * 6.0 * friction_velocity(U, Z, Z0) ** 2))
    assert integral_time_scale_u(U, Z) == pytest.approx(1.938, abs=1e-3)


def test_gust_peak_factor_matches_davenport_by_quadrature():
    # Expected: Davenport (1964) g = sqrt(2 ln nu T) + 0.5772 / sqrt(2 ln nu T) with the moments
    # of the 1-s moving-average spectrum S_uu sinc^2(n tau), computed here by scipy quad
    # (independent of the trapezoid rule inside the function); tolerance 0.3 %.
    tau, T = 1.0, 600.0

    def filt(n: float, p: int) -> float:
        return n**p * psd_longitudinal(n, U, Z, Z0) * np.sinc(n * tau) ** 2

    m0 = integral(lambda n: filt(n, 0), 0.0, 50.0)
    m2 = integral(lambda n: filt(n, 2), 0.0, 50.0)
    a = math.sqrt(2.0 * math.log(math.sqrt(m2 / m0) * T))
    g_ref = (a + 0.5772 / a) * math.sqrt(m0) / (turbulence_intensity(Z, Z0) * U)
    assert gust_peak_factor(U, Z, Z0, averaging_s=tau, period_s=T) == pytest.approx(g_ref, rel=3e-3)
    assert g_ref == pytest.approx(2.71, abs=0.01)  # value quoted in the docstring


def test_chinese_hat_gust_shape():
    # Expected: the documented form U + g I_u U exp(-|t - t_p| / T): peak at t_p, 1/e of the
    # amplitude at t_p +- T, symmetric, back to the mean far away; explicit g and T here.
    g, T, tp = 2.0, 1.5, 10.0
    amp = g * turbulence_intensity(Z, Z0) * U
    t = np.array([tp, tp - T, tp + T, tp - 40.0, tp + 40.0])
    gust = chinese_hat_gust(t, U, t_peak_s=tp, peak_factor=g, time_constant_s=T)
    np.testing.assert_allclose(gust[:3], [U + amp, U + amp / math.e, U + amp / math.e])
    np.testing.assert_allclose(gust[3:], U, atol=1e-9 * U)
    # defaults: the Davenport factor and the integral time scale of the §7.1 spectrum
    d = chinese_hat_gust(np.array([tp, tp + integral_time_scale_u(U, Z)]), U, t_peak_s=tp)
    amp_d = gust_peak_factor(U, Z, Z0) * turbulence_intensity(Z, Z0) * U
    np.testing.assert_allclose(d, [U + amp_d, U + amp_d / math.e])
    assert d[0] / U == pytest.approx(1.61, abs=0.01)  # gust factor quoted in the docstring
    assert chinese_hat_gust(3.0, 0.0, t_peak_s=1.0) == 0.0
