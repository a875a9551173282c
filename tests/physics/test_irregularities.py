"""Tests of railwind.physics.irregularities against spec §6.1/§6.2/§14.10 and analytic results."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from scipy.integrate import quad
from scipy.signal import welch

from railwind.errors import ParameterError
from railwind.physics.irregularities import (
    B_CROSS_LEVEL_M,
    IrregularityProfile,
    generate_irregularities,
    hermite_eval,
    ore_band_variance,
    ore_psd,
)

BAND_M = (1.0, 120.0)  # wavelength band of the default model (spec §0, §6.1 table row "1-120 m")
# Spec §6.1 RMS table, 1-120 m row [mm]: (alignment, vertical) per level.
SPEC_RMS_MM = {"low": (1.86, 2.57), "high": (3.17, 4.21)}
# Spec §6.1 table, 3-25 m (EN 13848 D1) row [mm].
SPEC_RMS_D1_MM = {"low": (0.71, 0.98), "high": (1.21, 1.61)}
LENGTH_M = 6000.0  # profile length for the statistics (a few km, inside one 2**17-sample period)


def quad_band_variance(channel: str, level: str, lam_min: float, lam_max: float) -> float:
    """Reference: numerical integral of the one-sided PSD over the band (independent of the
    closed form in ore_band_variance)."""
    lo, hi = 2.0 * np.pi / lam_max, 2.0 * np.pi / lam_min
    return quad(lambda om: ore_psd(om, channel, level), lo, hi, limit=400, epsabs=0.0)[0]


@pytest.fixture(scope="module")
def profiles() -> dict[str, IrregularityProfile]:
    # one realisation per level, same seed: the statistics below are for this fixed sample
    return {lev: generate_irregularities(lev, 20240601, LENGTH_M) for lev in ("low", "high")}


# --- spectra --------------------------------------------------------------------------------


@pytest.mark.parametrize("level", ["low", "high"])
def test_band_rms_reference_matches_spec_table(level):
    # Expected: spec §6.1 RMS table (one-sided integration of the prototype), 1-120 m and 3-25 m
    # rows; the quad integral of ore_psd must reproduce them to 2 % (they are printed to 3 digits).
    for k, channel in enumerate(("alignment", "vertical")):
        rms = np.sqrt(quad_band_variance(channel, level, *BAND_M)) * 1e3
        assert rms == pytest.approx(SPEC_RMS_MM[level][k], rel=0.02)
        rms_d1 = np.sqrt(quad_band_variance(channel, level, 3.0, 25.0)) * 1e3
        assert rms_d1 == pytest.approx(SPEC_RMS_D1_MM[level][k], rel=0.02)


@pytest.mark.parametrize("level", ["low", "high"])
@pytest.mark.parametrize("channel", ["alignment", "vertical", "cross_level", "gauge"])
def test_closed_form_band_variance_equals_quad(level, channel):
    # Expected: the partial-fraction closed form equals numerical quadrature (analytic identity).
    for band in (BAND_M, (3.0, 25.0), (0.5, 300.0)):
        assert ore_band_variance(channel, level, *band) == pytest.approx(
            quad_band_variance(channel, level, *band), rel=1e-9
        )


@pytest.mark.parametrize("level, sigma_mm", [("low", 5.48), ("high", 8.96)])
def test_total_vertical_rms_matches_spec_closed_form(level, sigma_mm):
    # Expected: spec §6.1 table, row 0-inf, A pi Omega_c / (2 Omega_r (Omega_r + Omega_c)).
    rms = np.sqrt(ore_band_variance("vertical", level, 1e-12, np.inf)) * 1e3
    assert rms == pytest.approx(sigma_mm, abs=0.01)


def test_ore_psd_values_and_validation():
    # Expected: the formula of spec §6.1 evaluated by hand at Omega = Omega_c = 0.8246 rad/m:
    # S_v = A_v / (Omega_c^2 + Omega_r^2) * Omega_c^2 / (2 Omega_c^2) = A_v / (2 (Oc^2 + Or^2)).
    oc, orr = 0.8246, 0.0206
    assert ore_psd(oc, "vertical", "low") == pytest.approx(4.032e-7 / (2 * (oc**2 + orr**2)))
    assert isinstance(ore_psd(1.0, "gauge", "high"), float)
    assert ore_psd(np.array([0.0, 1.0]), "cross_level", "low")[0] == 0.0
    with pytest.raises(ParameterError, match="channel='twist'"):
        ore_psd(1.0, "twist", "low")
    with pytest.raises(ParameterError, match="level='medium'"):
        ore_psd(1.0, "vertical", "medium")
    with pytest.raises(ParameterError, match="omega_rad_m=-1.0"):
        ore_psd([1.0, -1.0], "vertical", "low")


# --- generated profiles ---------------------------------------------------------------------


@pytest.mark.parametrize("level", ["low", "high"])
def test_generated_rms_within_5_percent_of_band_integral(profiles, level):
    # Expected: spec §10.11 (generated RMS within 5 % of §6.1 in the chosen band); reference is
    # the quad band integral. Over 5.95 km of a 6.55 km period the sample RMS scatters by about
    # 1.2 % between seeds (20 seeds: max deviation 3.0 %), so 5 % is about 4 sigma.
    p = profiles[level]
    full = p.s_grid_m >= 50.0  # after the ramp-in (10 + 40 m)
    for row, channel in ((0, "alignment"), (2, "vertical")):
        ref = np.sqrt(quad_band_variance(channel, level, *BAND_M))
        x = p.values[row, full]
        assert np.sqrt(np.mean(x**2)) == pytest.approx(ref, rel=0.05)
        assert abs(np.mean(x)) < 0.05 * ref  # zero mean: no Omega = 0 term


def test_full_period_variance_is_the_midpoint_sum():
    # Expected: with random phases and deterministic amplitudes the variance over one whole FFT
    # period is exactly sum(a_k^2)/2, a midpoint sum of the band integral (error ~ dOmega^2):
    # take a profile covering one period (2**17 samples) with the ramp before the grid start.
    ds = 0.05
    n = 1 << 17
    p = generate_irregularities(
        "low", 7, -30.0 + (n - 1) * ds, s_start_m=-30.0, ramp_start_m=-30.0, ramp_length_m=1e-9
    )
    assert p.n_nodes == n
    x = p.values[2, 1:]  # the first node is inside the (1e-9 m) taper
    ref = quad_band_variance("vertical", "low", *BAND_M)
    assert np.mean(x**2) == pytest.approx(ref, rel=2e-3)


def test_welch_spectrum_matches_ore_psd(profiles):
    # Expected: the Welch estimate scatters around ore_psd with relative standard deviation
    # sqrt((1 + 2 * 0.167**2) / K) per bin (Hann window, 50 % overlap, K segments: Welch 1967,
    # Harris 1978); averaging the ratio over the m bins of an octave band, of which about m/2 are
    # independent (the power of adjacent Hann bins correlates with 4/9), divides it by sqrt(m/2).
    # Tolerance: 4 sigma per band. Bands stay away from the 1 m and 120 m band-edge cliffs.
    p = profiles["low"]
    x = p.values[2, p.s_grid_m >= 50.0]
    nperseg = 8192  # 409.6 m segments: 0.00244 cycles/m resolution
    f, pxx = welch(x, fs=1.0 / p.ds_m, window="hann", nperseg=nperseg)
    n_seg = (x.size - nperseg) // (nperseg // 2) + 1
    s_est = pxx / (2.0 * np.pi)  # per cycle/m -> per rad/m (one-sided both)
    edges = [1 / 64, 1 / 32, 1 / 16, 1 / 8, 1 / 4, 1 / 2, 0.9]  # cycles/m (64 m ... 1.1 m)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (f >= lo) & (f < hi)
        ratio = np.mean(s_est[sel] / ore_psd(2.0 * np.pi * f[sel], "vertical", "low"))
        sigma = np.sqrt((1.0 + 2.0 * 0.167**2) / (n_seg * sel.sum() / 2.0))
        assert abs(ratio - 1.0) < 4.0 * sigma, (lo, hi, ratio, sigma)


def test_slopes_equal_finite_differences_of_values():
    # Expected: slopes are the exact derivative; a 4th-order central difference on the grid has
    # truncation error (Omega ds)^4 / 30 = 3.2e-4 relative at the shortest wave (1 m, ds 5 cm),
    # so the two agree to 1e-3 of the slope scale in every channel, ramp included.
    p = generate_irregularities("high", 3, 1000.0, channels="full")
    v, m = p.values, p.slopes
    fd = (-v[:, 4:] + 8.0 * v[:, 3:-1] - 8.0 * v[:, 1:-3] + v[:, :-4]) / (12.0 * p.ds_m)
    ref = m[:, 2:-2]
    scale = np.sqrt(np.mean(ref**2, axis=1, keepdims=True))
    assert np.all(np.abs(fd - ref) < 1e-3 * scale)


def test_hermite_njit_equals_evaluate():
    # Expected: the njit kernel and the numpy method implement the same cubic; they must agree
    # to 1e-15 m (and m/m) everywhere, including before/after the grid and on the nodes.
    p = generate_irregularities("low", 11, 200.0, channels="full")
    rng = np.random.default_rng(0)
    s = np.concatenate([rng.uniform(p.s0_m - 5.0, p.s_end_m + 5.0, 2000), p.s_grid_m[::97], [p.s_end_m]])
    val, slope = p.evaluate(s)
    ov, os_ = np.empty(4), np.empty(4)
    for j, sj in enumerate(s):
        hermite_eval(p.s0_m, p.ds_m, p.values, p.slopes, sj, ov, os_)
        np.testing.assert_allclose(ov, val[:, j], rtol=0, atol=1e-15)
        np.testing.assert_allclose(os_, slope[:, j], rtol=0, atol=1e-15)


@njit(cache=False)
def _eval_in_njit(s0, ds, values, slopes, s, out_v, out_s):
    # the way the right-hand side calls it: from compiled code, where it is inlined
    ov, os_ = np.empty(4), np.empty(4)
    for j in range(s.size):
        hermite_eval(s0, ds, values, slopes, s[j], ov, os_)
        out_v[:, j] = ov
        out_s[:, j] = os_


@pytest.mark.slow
def test_hermite_inlined_in_njit_equals_evaluate():
    # Expected: same cubic when called (inlined) from another njit function: 1e-15 agreement.
    p = generate_irregularities("high", 12, 150.0, channels="full")
    s = np.random.default_rng(1).uniform(p.s0_m - 2.0, p.s_end_m + 2.0, 5000)
    out_v, out_s = np.empty((4, s.size)), np.empty((4, s.size))
    _eval_in_njit(p.s0_m, p.ds_m, p.values, p.slopes, s, out_v, out_s)
    val, slope = p.evaluate(s)
    np.testing.assert_allclose(out_v, val, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out_s, slope, rtol=0, atol=1e-15)


def test_evaluate_reproduces_nodes_and_outside_rule():
    # Expected: a Hermite spline passes through its node values and slopes (t = 0); outside the
    # grid the documented rule: 0 before the first node, last value with slope 0 after the end.
    p = generate_irregularities("low", 5, 100.0, ramp_start_m=-30.0, ramp_length_m=1.0)
    idx = np.array([3, 500, 1999])
    v, m = p.evaluate(p.s_grid_m[idx])
    # (s - s0) / ds lands within an ulp of the node index: equal to round-off
    np.testing.assert_allclose(v, p.values[:, idx], rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(m, p.slopes[:, idx], rtol=1e-12, atol=1e-18)
    v, m = p.evaluate([p.s0_m - 1.0, p.s_end_m + 3.0, np.nan])
    assert np.all(v[:, 0] == 0.0) and np.all(m[:, 0] == 0.0)
    np.testing.assert_array_equal(v[:, 1], p.values[:, -1])
    assert np.all(m[:, 1] == 0.0)
    assert np.all(np.isnan(v[:, 2])) and np.all(np.isnan(m[:, 2]))
    ov, os_ = np.empty(4), np.empty(4)
    hermite_eval(p.s0_m, p.ds_m, p.values, p.slopes, np.nan, ov, os_)
    assert np.all(np.isnan(ov)) and np.all(np.isnan(os_))


def test_interpolation_accuracy_between_nodes():
    # Expected: two profiles with the same FFT period (2**17 x 0.1 m = 2**18 x 0.05 m = 13.1 km)
    # and seed share every harmonic, so the fine grid holds the exact series at the coarse
    # mid-points. Cubic Hermite with exact slopes errs by <= (Omega h)^4 / 384 of a harmonic's
    # amplitude (4e-4 at the 1 m wave, h = 0.1 m) and linear interpolation by (Omega h)^2 / 8
    # (5 %): the spline must be within 1e-3 of the RMS and far better than the chord.
    kw = dict(ramp_start_m=-30.0, ramp_length_m=1e-9)
    coarse = generate_irregularities("low", 9, 7000.0, ds_m=0.1, **kw)
    fine = generate_irregularities("low", 9, 7000.0, ds_m=0.05, **kw)
    n = coarse.n_nodes - 1
    exact = fine.values[:, 1 : 2 * n : 2]
    v_mid, _ = coarse.evaluate(coarse.s_grid_m[:-1] + 0.5 * coarse.ds_m)
    chord = 0.5 * (coarse.values[:, :-1] + coarse.values[:, 1:])
    rms = np.sqrt(np.mean(coarse.values**2, axis=1, keepdims=True))
    err_spline = np.abs(v_mid - exact)[:, 1:]  # node 0 sits in the (1e-9 m) taper
    err_chord = np.abs(chord - exact)[:, 1:]
    assert np.all(err_spline < 1e-3 * rms)
    assert np.all(err_spline.max(axis=1) < 0.1 * err_chord.max(axis=1))


def test_ramp_zero_before_and_untouched_after():
    # Expected: spec §6.2 ramp-in: exactly 0 for s < ramp_start, equal to the un-ramped
    # realisation (same seed, taper before the grid) for s >= ramp_start + ramp_length.
    kw = dict(s_start_m=-30.0)
    ramped = generate_irregularities("high", 42, 500.0, ramp_start_m=10.0, ramp_length_m=40.0, **kw)
    plain = generate_irregularities("high", 42, 500.0, ramp_start_m=-30.0, ramp_length_m=1e-9, **kw)
    s = ramped.s_grid_m
    before, after, during = s < 10.0, s >= 50.0, (s > 10.0) & (s < 50.0)
    assert np.all(ramped.values[:, before] == 0.0) and np.all(ramped.slopes[:, before] == 0.0)
    np.testing.assert_array_equal(ramped.values[:, after], plain.values[:, after])
    np.testing.assert_array_equal(ramped.slopes[:, after], plain.slopes[:, after])
    assert np.all(np.abs(ramped.values[:, during]) <= np.abs(plain.values[:, during]))
    v, m = ramped.evaluate([-100.0, 0.0, 9.99])
    assert np.all(v == 0.0) and np.all(m == 0.0)


def test_same_seed_bit_identical_different_seed_differs():
    # Expected: style habit 6 - all randomness from the Generator; same seed, same arrays.
    a = generate_irregularities("low", 123, 400.0, channels="full")
    b = generate_irregularities("low", np.random.default_rng(123), 400.0, channels="full")
    c = generate_irregularities("low", 124, 400.0, channels="full")
    assert np.array_equal(a.values, b.values) and np.array_equal(a.slopes, b.slopes)
    assert not np.allclose(a.values, c.values)
    assert a.seed == 123 and b.seed is None


def test_shorter_request_is_a_prefix_of_a_longer_one():
    # Expected: the FFT period comes from a fixed ladder (2**17 samples), so two track lengths on
    # the same rung give the same track (spec §14.11: same seed, same track at every speed).
    short = generate_irregularities("low", 8, 800.0)
    long = generate_irregularities("low", 8, 3000.0)
    np.testing.assert_array_equal(short.values, long.values[:, : short.n_nodes])


def test_full_channels_give_left_right_differences():
    # Expected: spec §14.10 mapping z_rL,R = z_v +- b chi, y_rL,R = y_a +- g/2; the same seed
    # keeps y_a, z_v of the default mode; chi and g have the RMS of their band integrals (5 %).
    d = generate_irregularities("low", 77, LENGTH_M)
    f = generate_irregularities("low", 77, LENGTH_M, channels="full")
    assert np.array_equal(d.values[0], d.values[1]) and np.array_equal(d.values[2], d.values[3])
    assert not np.allclose(f.values[0], f.values[1]) and not np.allclose(f.values[2], f.values[3])
    np.testing.assert_allclose(0.5 * (f.values[0] + f.values[1]), d.values[0], rtol=0, atol=1e-18)
    np.testing.assert_allclose(0.5 * (f.values[2] + f.values[3]), d.values[2], rtol=0, atol=1e-18)
    full = f.s_grid_m >= 50.0
    chi = (f.values[2, full] - f.values[3, full]) / (2.0 * B_CROSS_LEVEL_M)
    gauge = f.values[0, full] - f.values[1, full]
    assert np.sqrt(np.mean(chi**2)) == pytest.approx(
        np.sqrt(quad_band_variance("cross_level", "low", *BAND_M)), rel=0.05
    )
    assert np.sqrt(np.mean(gauge**2)) == pytest.approx(
        np.sqrt(quad_band_variance("gauge", "low", *BAND_M)), rel=0.05
    )


def test_level_none_is_zero_everywhere():
    # Expected: "none" is a perfect track: zero values and slopes at any s (spec §0 switch).
    p = generate_irregularities("none", 0, 10.0)
    v, m = p.evaluate([-1e3, 0.0, 5.0, 1e6])
    assert np.all(v == 0.0) and np.all(m == 0.0)
    ov, os_ = np.full(4, 9.0), np.full(4, 9.0)
    hermite_eval(p.s0_m, p.ds_m, p.values, p.slopes, 123.0, ov, os_)
    assert np.all(ov == 0.0) and np.all(os_ == 0.0)


def test_profile_arrays_are_contiguous_readonly_float64():
    # Expected: the layout the njit kernel is written for (rows = rail channels, C order).
    p = generate_irregularities("low", 1, 100.0)
    for a in (p.values, p.slopes):
        assert a.dtype == np.float64 and a.flags.c_contiguous and not a.flags.writeable
        assert a.shape == (4, p.n_nodes)
    assert p.s0_m == -30.0 and p.s_end_m >= 100.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(level="medium"), "level='medium'"),
        (dict(channels="all"), "channels='all'"),
        (dict(rng="seed"), "rng='seed'"),
        (dict(rng=-1), "rng=-1"),
        (dict(length_m=-40.0), "length_m=-40.0"),
        (dict(ds_m=0.0), "ds_m=0.0"),
        (dict(wavelength_min_m=0.1), "wavelength_min_m=0.1"),
        (dict(wavelength_max_m=0.5), "wavelength_max_m=0.5"),
        (dict(ramp_start_m=-50.0), "ramp_start_m=-50.0"),
        (dict(ramp_length_m=0.0), "ramp_length_m=0.0"),
    ],
)
def test_bad_inputs_raise_parameter_error(kwargs, match):
    # Expected: style habit 11 - ParameterError naming the parameter and value.
    args = dict(level="low", rng=0, length_m=100.0) | kwargs
    with pytest.raises(ParameterError, match=match):
        generate_irregularities(**args)


def test_profile_constructor_validates_shapes():
    # Expected: the dataclass rejects arrays that the kernel would misread.
    with pytest.raises(ParameterError, match="shape"):
        IrregularityProfile(0.0, 0.1, np.zeros((2, 10)), np.zeros((2, 10)), "low")
    with pytest.raises(ParameterError, match="ds_m"):
        IrregularityProfile(0.0, -0.1, np.zeros((4, 10)), np.zeros((4, 10)), "low")
