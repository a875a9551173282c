"""Tests of railwind.criteria against hand-computed references.

Every expected number states where it comes from: spec = /work/shared/spec/model.md, "hand" =
arithmetic written out in the test.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from railwind import criteria as cr
from railwind.errors import ParameterError
from railwind.physics import dofs

P_S = 16203.0  # static wheel load [N], spec §8.2
DT = 1e-3  # sample step of the synthetic records [s]
L, R = 0, 1  # sides


def wheel(ws: str, side: int) -> int:
    """Column of wheel ``ws`` side ``side`` (k = 2 * wheelset + side, dofs.py)."""
    return dofs.WHEEL_NAMES.index(f"{ws}{'LR'[side]}")


def record(n: int, P: float = P_S) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n samples at DT with every wheel at load P and no lateral force."""
    t = np.arange(n) * DT
    return t, np.full((n, 8), P), np.zeros((n, 8))


def set_qp(Q: np.ndarray, P: np.ndarray, k: int, qp: np.ndarray | float, rows=slice(None)) -> None:
    """Set Q of wheel k so that its flange-climbing Q/P is ``qp`` (Q^d = -s Q, spec §8.1)."""
    Q[rows, k] = -cr.WHEEL_SIGN[k] * np.asarray(qp) * P[rows, k]


# --- static state --------------------------------------------------------------------------


def static_state(n: int = 200):
    """Spec §5.9: P = 16 220.6 N on every wheel, Q_L = -456.3 N, Q_R = +456.3 N."""
    t, P, Q = record(n, 16220.6)
    Q[:, 0::2] = -456.3
    Q[:, 1::2] = +456.3
    return t, P, Q


def test_static_state_indices():
    t, P, Q = static_state()
    qp = cr.derailment_quotient(P, Q, P_S)
    # spec §5.9: Q/P = 0.0281 on both wheels in the flange direction; hand: 456.3/16220.6.
    np.testing.assert_allclose(qp, 456.3 / 16220.6)
    assert qp[0, 0] == pytest.approx(0.0281, abs=5e-5)
    # hand: (16203 - 16220.6) / 16203 = -1.086e-3
    np.testing.assert_allclose(cr.offload_factor(P, P_S), -17.6 / 16203)
    assert cr.offload_factor(P, P_S)[0, 0] == pytest.approx(-0.00108, abs=1e-5)
    for level, shape in (("wheelset", (len(t), 4)), ("bogie", (len(t), 2)), ("vehicle", (len(t),))):
        D = cr.overturn_factor(P, level)
        assert D.shape == shape
        np.testing.assert_array_equal(D, 0.0)


def test_static_state_summary():
    t, P, Q = static_state()
    s = cr.summarize(t, P, Q, P_S, window_start_s=0.0, dt_s=DT)
    assert s["max_derailment_quotient"] == pytest.approx(456.3 / 16220.6)  # spec §5.9
    assert s["max_derailment_quotient_instant"] == pytest.approx(456.3 / 16220.6)
    assert s["max_derailment_quotient_wheel"] == "w11L"  # ties: lowest wheel index
    # the trailing 0.05 s mean first exists at sample 49 (hand: 50 samples of 1 ms)
    assert s["max_derailment_quotient_time_s"] == pytest.approx(0.049)
    assert s["max_offload_factor"] == pytest.approx(-17.6 / 16203)
    assert s["max_overturn_factor"] == 0.0
    assert s["lifted_fraction"] == 0.0
    assert s["flange_contact_fraction"] is None
    assert s["safe"] is True
    assert s["window_s"] == [0.0, pytest.approx(0.199)]


def test_single_sample_inputs_broadcast():
    """Element-wise indices accept one sample (8,), as an environment step would pass."""
    _, P, Q = static_state(1)
    assert cr.derailment_quotient(P[0], Q[0], P_S).shape == (8,)
    assert cr.overturn_factor(P[0], "bogie").shape == (2,)
    assert cr.overturn_factor(P[0], "vehicle").shape == ()


def test_inner_direction_force_gives_zero_quotient():
    """A wheel pushed towards the track centre does not climb: max(Q^d, 0) = 0 (spec §8.1)."""
    _, P, Q = record(1)
    Q[0, wheel("w11", L)] = +5000.0  # L wheel pushed to +y: Q^d = -5000
    Q[0, wheel("w11", R)] = -5000.0  # R wheel pushed to -y: Q^d = -5000
    Q[0, wheel("w12", L)] = -5000.0  # L wheel pushed outwards: Q^d = +5000
    qp = cr.derailment_quotient(P, Q, P_S)[0]
    assert qp[wheel("w11", L)] == 0.0
    assert qp[wheel("w11", R)] == 0.0
    assert qp[wheel("w12", L)] == pytest.approx(5000.0 / P_S)


# --- load transfer -------------------------------------------------------------------------

# Hand-built wheel loads [N], (L, R) per wheelset.
LOADS = {
    "w11": (20000.0, 12000.0),
    "w12": (18000.0, 14000.0),
    "w21": (16000.0, 16000.0),
    "w22": (10000.0, 22000.0),
}


def load_transfer(n: int = 100):
    t, P, Q = record(n)
    for ws, (pl, pr) in LOADS.items():
        P[:, wheel(ws, L)], P[:, wheel(ws, R)] = pl, pr
    return t, P, Q


def test_overturn_factor_levels():
    _, P, _ = load_transfer(3)
    # hand: (20-12)/32 = 0.25, (18-14)/32 = 0.125, 0, (10-22)/32 = -0.375
    np.testing.assert_allclose(cr.overturn_factor(P, "wheelset")[0], [0.25, 0.125, 0.0, -0.375])
    # hand: t1 = (38-26)/64 = 0.1875, t2 = (26-38)/64 = -0.1875
    np.testing.assert_allclose(cr.overturn_factor(P, "bogie")[0], [0.1875, -0.1875])
    # hand: vehicle (64-64)/128 = 0
    np.testing.assert_allclose(cr.overturn_factor(P, "vehicle"), 0.0)


def test_overturn_factor_in_summary():
    t, P, Q = load_transfer()
    s = cr.summarize(t, P, Q, P_S, window_start_s=0.0, dt_s=DT)
    assert s["max_overturn_factor"] == pytest.approx(0.375)
    assert s["max_overturn_factor_wheel"] == "w22"
    assert s["max_overturn_factor_signed"] == pytest.approx(-0.375)
    assert s["max_overturn_factor_bogie"] == pytest.approx(0.1875)
    assert s["max_overturn_factor_bogie_wheel"] == "t1"  # |t1| = |t2|: first index
    assert s["max_overturn_factor_vehicle"] == pytest.approx(0.0)
    assert s["max_overturn_factor_vehicle_wheel"] == "c"
    # hand: w22L at 10 000 N gives (16203 - 10000)/16203 = 0.3828
    assert s["max_offload_factor"] == pytest.approx(6203.0 / 16203.0)
    assert s["max_offload_factor_wheel"] == "w22L"


def test_overturn_factor_undefined_when_both_wheels_lifted():
    _, P, _ = record(1)
    P[0, wheel("w21", L)] = P[0, wheel("w21", R)] = 0.0
    D = cr.overturn_factor(P, "wheelset")[0]
    assert np.isnan(D[2]) and np.all(D[[0, 1, 3]] == 0.0)


# --- wheel lift ----------------------------------------------------------------------------


def test_wheel_lift_flagged():
    t, P, Q = static_state(100)
    k = wheel("w12", R)
    P[40:60, k] = 0.04 * P_S  # below the 0.05 P_s flag (spec §14.11)
    qp = cr.derailment_quotient(P, Q, P_S)
    assert np.isnan(qp[40:60, k]).all() and np.isfinite(qp[:40]).all()
    assert np.isfinite(np.delete(qp[40:60], k, axis=1)).all()
    assert cr.offload_factor(P, P_S)[50, k] == pytest.approx(0.96)  # hand: 1 - 0.04
    s = cr.summarize(t, P, Q, P_S, window_start_s=0.0, dt_s=DT)
    assert s["max_offload_factor"] >= 0.95
    assert s["max_offload_factor_wheel"] == "w12R"
    assert s["lifted_fraction"] == pytest.approx(0.2)  # hand: 20 of 100 samples
    # the moving average of the other valid samples is unchanged
    assert s["max_derailment_quotient"] == pytest.approx(456.3 / 16220.6)
    assert s["safe"] is False  # offload 0.96 >= 0.8


def test_all_wheels_lifted_raises():
    t, P, Q = record(100, 0.0)
    with pytest.raises(ParameterError, match="NaN.*every sample"):
        cr.summarize(t, P, Q, P_S, window_start_s=0.0, dt_s=DT)


def test_flange_contact_fraction():
    t, P, Q = static_state(100)
    F = np.zeros((100, 8))
    F[10:35, wheel("w11", L)] = -2000.0  # hand: 25 of 100 samples in contact
    s = cr.summarize(t, P, Q, P_S, window_start_s=0.0, dt_s=DT, flange_N=F)
    assert s["flange_contact_fraction"] == pytest.approx(0.25)


# --- moving averages -----------------------------------------------------------------------


def test_moving_average_spike_reduced_by_japanese_window():
    """A 0.02 s spike of 1.5 averaged over 0.05 s: hand 1.5 * 0.02 / 0.05 = 0.6."""
    x = np.zeros(300)
    x[100:120] = 1.5
    avg = cr.derailment_quotient_moving_average(x, DT)
    assert np.nanmax(avg) == pytest.approx(0.6)
    # trailing: first 49 samples have no full window; the plateau ends at the spike's end + 49
    assert np.isnan(avg[:49]).all() and avg[49] == 0.0
    assert int(np.nanargmax(avg)) == 119
    centred = cr.derailment_quotient_moving_average(x, DT, mode="centred")
    assert np.nanmax(centred) == pytest.approx(0.6)
    assert np.isnan(centred[:25]).all() and np.isnan(centred[-24:]).all()


def test_moving_average_nan_aware():
    x = np.array([1.0, np.nan, 3.0, np.nan, np.nan, np.nan])
    out = cr.moving_average(x, 2, min_valid_fraction=0.5)
    # hand: windows [1,nan] -> 1, [nan,3] -> 3, [3,nan] -> 3, [nan,nan] -> NaN
    np.testing.assert_array_equal(out[:4], [np.nan, 1.0, 3.0, 3.0])
    assert np.isnan(out[4:]).all()
    strict = cr.moving_average(x, 2, min_valid_fraction=1.0)
    assert np.isnan(strict).all()


def test_moving_average_rejects_bad_window():
    with pytest.raises(ParameterError, match="window_samples"):
        cr.moving_average(np.zeros(5), 0)
    with pytest.raises(ParameterError, match="mode"):
        cr.moving_average(np.zeros(5), 2, mode="forward")


def test_sliding_mean_distance_matches_time_average_at_constant_speed():
    """At v = 20 m/s and dt = 1 ms, 2 m is 100 samples (hand: 2 / 0.02)."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 3))
    np.testing.assert_allclose(
        cr.sliding_mean_distance(x, 20.0, DT, 2.0), cr.moving_average(x, 100), atol=1e-12
    )


def test_sliding_mean_distance_variable_speed():
    """Half the record at 10 m/s, then 40 m/s: the 2 m window spans 200, then 50 samples."""
    v = np.r_[np.full(400, 10.0), np.full(400, 40.0)]
    x = np.r_[np.zeros(400), np.ones(400)]
    out = cr.sliding_mean_distance(x, v, DT, 2.0)
    assert np.isnan(out[:199]).all() and out[199] == 0.0
    # hand: 25 samples at 40 m/s = 1 m, rest (1 m) at 10 m/s with x = 0 -> distance mean 0.5
    assert out[424] == pytest.approx(0.5)
    assert out[449] == pytest.approx(1.0)  # 50 samples at 40 m/s = 2 m


def test_all_valid_fast_paths_equal_the_nan_aware_sums_bit_for_bit():
    """Without NaN the windows skip the valid-sample counts (they are the window length, or the
    covered distance); the reference is the NaN-aware computation itself, forced by one NaN in
    an extra column (columns are independent): the other columns must agree exactly."""
    rng = np.random.default_rng(3)
    x = 0.3 + 0.05 * rng.normal(size=(4000, 8))
    v = 30.0 + rng.uniform(-5.0, 5.0, size=4000)  # variable speed: uneven windows along the track
    with_nan = np.c_[x, x[:, :1]]
    with_nan[1000, 8] = np.nan
    for fast, ref in (
        (cr.moving_average(x, 50), cr.moving_average(with_nan, 50)),
        (cr.sliding_mean_distance(x, v, 5e-4, 2.0), cr.sliding_mean_distance(with_nan, v, 5e-4, 2.0)),
    ):
        assert np.isfinite(fast[-1]).all()
        np.testing.assert_array_equal(fast, ref[:, :8])


# --- limit sets ----------------------------------------------------------------------------


def test_jnr_short_peak_passes_and_long_peak_fails():
    """Japanese rule (spec §8.1): a 0.02 s peak may reach 0.04/0.02 = 2.0; >= 0.05 s -> 0.8."""
    t, P, Q = record(1000)
    k = wheel("w21", L)
    set_qp(Q, P, k, 0.1)
    set_qp(Q, P, k, 1.5, slice(300, 320))  # 20 samples = 0.02 s
    res = cr.evaluate_limits("jnr", t, P, Q, P_S, speed_ms=20.0, window_start_s=0.0, dt_s=DT)
    c = res["criteria"]["derailment_quotient_duration"]
    assert c["duration_s"] == pytest.approx(0.02)
    assert c["limit"] == pytest.approx(2.0)
    assert c["value"] == pytest.approx(1.5)
    assert c["margin"] == pytest.approx(0.5) and c["passed"] and res["passed"]
    assert c["location"] == "w21L"

    set_qp(Q, P, k, 0.9, slice(600, 700))  # 100 samples = 0.1 s >= 0.05 s
    res = cr.evaluate_limits("jnr", t, P, Q, P_S, speed_ms=20.0, window_start_s=0.0, dt_s=DT)
    c = res["criteria"]["derailment_quotient_duration"]
    assert c["limit"] == pytest.approx(0.8) and c["value"] == pytest.approx(0.9)
    assert c["margin"] == pytest.approx(-0.1) and not c["passed"] and not res["passed"]
    assert c["n_exceedances"] == 2
    assert c["time_s"] == pytest.approx(0.6)


def test_jnr_allowed_quotient():
    np.testing.assert_allclose(cr.jnr_allowed_quotient([0.01, 0.02, 0.05, 1.0]), [4, 2, 0.8, 0.8])


def test_jnr_exceedance_at_window_edge_is_judged_at_08():
    t, P, Q = record(200)
    set_qp(Q, P, 0, 1.0, slice(190, 200))  # 0.01 s, but cut by the end of the record
    res = cr.evaluate_limits("jnr", t, P, Q, P_S, speed_ms=20.0, window_start_s=0.0, dt_s=DT)
    c = res["criteria"]["derailment_quotient_duration"]
    assert c["truncated"] and c["limit"] == 0.8 and not c["passed"]


def test_en14067_bogie_side_mean():
    """Hand: t1L has front 0.2 P_s and rear 0.6 P_s -> 1 - 0.8/2 = 0.6 (single wheel 0.8)."""
    t, P, Q = record(100)
    P[:, wheel("w11", L)] = 0.2 * P_S
    P[:, wheel("w12", L)] = 0.6 * P_S
    u = cr.bogie_side_unloading(P, P_S)
    assert u.shape == (100, 2, 2)
    np.testing.assert_allclose(u[0], [[0.6, 0.0], [0.0, 0.0]])
    res = cr.evaluate_limits("en14067", t, P, Q, P_S, speed_ms=20.0, window_start_s=0.0, dt_s=DT)
    c = res["criteria"]["wheel_unloading_bogie_side"]
    assert c["value"] == pytest.approx(0.6) and c["location"] == "t1L"
    assert c["limit"] == 0.9 and c["margin"] == pytest.approx(0.3) and c["passed"]

    # t2R: w21R lifted (0) and w22R at 0.1 P_s -> 1 - 0.1/2 = 0.95 > 0.9
    P[50:, wheel("w21", R)] = 0.0
    P[50:, wheel("w22", R)] = 0.1 * P_S
    res = cr.evaluate_limits("en14067", t, P, Q, P_S, speed_ms=20.0, window_start_s=0.0, dt_s=DT)
    c = res["criteria"]["wheel_unloading_bogie_side"]
    assert c["value"] == pytest.approx(0.95) and c["location"] == "t2R"
    assert c["time_s"] == pytest.approx(0.05)
    assert c["margin"] == pytest.approx(-0.05) and not c["passed"]


def test_prudhomme_limit():
    """EN 14363: alpha (10 + P0/3) kN with P0 = 2 P_s = 32.406 kN the static axle load.

    Hand: 0.85 (10 + 32.406/3) = 0.85 * 20.802 = 17.682 kN. (Equivalently UIC 518's
    0.85 (10 + 2 Q0/3) with Q0 = 16.203 kN the wheel load. Inserting the axle load into the
    wheel-load form would give 0.85 (10 + 2 * 32.406 / 3) = 26.86 kN, which counts the axle twice.)
    """
    assert cr.prudhomme_limit_N(P_S) == pytest.approx(17681.7, abs=0.1)
    assert cr.prudhomme_limit_N(P_S, alpha=1.0) == pytest.approx(20802.0)


def test_en14363_criteria():
    t, P, Q = static_state(1000)  # internal forces: sum(Y) = 0 (spec §5.9)
    P[:] = P_S
    # 10 kN track-shift force on w12 (shared equally by its wheels), all times
    Q[:, wheel("w12", L)] += 5000.0
    Q[:, wheel("w12", R)] += 5000.0
    # Y/Q of w22L: 1.0 for 1 m of track (50 samples at 20 m/s, dt 1 ms), else 0.0281
    k = wheel("w22", L)
    set_qp(Q, P, k, 1.0, slice(500, 550))
    res = cr.evaluate_limits("en14363", t, P, Q, P_S, speed_ms=20.0, window_start_s=0.0, dt_s=DT)
    crit = res["criteria"]
    sy = crit["sum_y_2m_kN"]
    assert sy["value"] == pytest.approx(10.0) and sy["location"] == "w12"
    assert sy["limit"] == pytest.approx(17.6817, abs=1e-4) and sy["unit"] == "kN"
    assert sy["margin"] == pytest.approx(7.6817, abs=1e-4) and sy["passed"]
    # hand: 2 m mean = (1 m x 1.0 + 1 m x 456.3/16203) / 2 m
    yq = crit["y_q_2m"]
    assert yq["value"] == pytest.approx(0.5 + 0.5 * 456.3 / P_S)
    assert yq["location"] == "w22L" and yq["passed"]
    assert yq["margin"] == pytest.approx(0.8 - yq["value"])
    assert crit["wheel_unloading"]["value"] == pytest.approx(0.0)
    assert res["passed"]


def test_paper_set_matches_summary_and_margin_sign():
    t, P, Q = load_transfer(200)
    P[:, wheel("w21", L)] = P[:, wheel("w21", R)] = 0.1 * P_S  # offload 0.9 > 0.8, D = 0
    res = cr.evaluate_limits("paper", t, P, Q, P_S, speed_ms=20.0, window_start_s=0.0, dt_s=DT)
    s = cr.summarize(t, P, Q, P_S, window_start_s=0.0, dt_s=DT)
    crit = res["criteria"]
    assert crit["offload_factor"]["value"] == pytest.approx(s["max_offload_factor"])
    assert crit["offload_factor"]["margin"] == pytest.approx(0.8 - 0.9)  # negative: unsafe
    assert not crit["offload_factor"]["passed"]
    assert crit["overturn_factor"]["value"] == pytest.approx(s["max_overturn_factor"])
    assert crit["overturn_factor"]["margin"] > 0 and crit["overturn_factor"]["passed"]
    assert crit["derailment_quotient"]["margin"] == pytest.approx(0.8)  # no lateral force
    assert not res["passed"] and res["critical"] == "offload_factor"
    assert s["safe"] is False


def test_paper_limit_is_strict():
    """Paper eq. (32): each index < 0.8, so exactly 0.8 fails."""
    t, P, Q = record(100, 16000.0)
    P[:, 0] = P[:, 1] = 3200.0  # hand: offload (16000 - 3200)/16000 = 0.8 exactly in binary
    res = cr.evaluate_limits("paper", t, P, Q, 16000.0, speed_ms=20.0, window_start_s=0.0, dt_s=DT)
    c = res["criteria"]["offload_factor"]
    assert c["value"] == 0.8 and c["margin"] == 0.0 and not c["passed"]
    en = cr.evaluate_limits("en14067", t, P, Q, 16000.0, speed_ms=20.0, window_start_s=0.0, dt_s=DT)
    assert en["criteria"]["wheel_unloading_bogie_side"]["passed"]  # <= 0.9 (0.4 here)


def test_unknown_limit_set_lists_names():
    t, P, Q = record(100)
    with pytest.raises(ParameterError, match="'paper', 'en14363', 'en14067', 'jnr'"):
        cr.evaluate_limits("uic", t, P, Q, P_S, speed_ms=20.0, window_start_s=0.0, dt_s=DT)


def test_registry_contents():
    assert set(cr.LIMIT_SETS) >= {"paper", "en14363", "en14067", "jnr"}
    for ls in cr.LIMIT_SETS.values():
        assert ls.references and ls.criteria
    with pytest.raises(ParameterError, match="already registered"):
        cr.register_limit_set(cr.LIMIT_SETS["paper"])


# --- windows, serialisation, errors --------------------------------------------------------


def test_window_excludes_start_transient():
    t, P, Q = static_state(1000)
    P[:100, wheel("w11", L)] = 0.0  # start transient before the window
    s = cr.summarize(t, P, Q, P_S, window_start_s=0.2, dt_s=DT)
    assert s["window_s"] == [pytest.approx(0.2), pytest.approx(0.999)]
    assert s["n_samples"] == 800
    assert s["max_offload_factor"] < 0 and s["lifted_fraction"] == 0.0
    assert s["max_derailment_quotient_time_s"] == pytest.approx(0.249)


def test_summary_and_limits_are_json_serialisable():
    t, P, Q = load_transfer(500)
    set_qp(Q, P, wheel("w11", L), 0.3)
    F = np.zeros_like(P)
    s = cr.summarize(t, P, Q, P_S, window_start_s=0.1, dt_s=DT, flange_N=F)
    text = json.dumps(s, allow_nan=False)
    assert json.loads(text) == s
    for key in ("max_derailment_quotient", "max_offload_factor", "max_overturn_factor"):
        assert type(s[key]) is float and type(s[f"{key}_wheel"]) is str
        assert type(s[f"{key}_time_s"]) is float
    assert type(s["safe"]) is bool
    for name in cr.LIMIT_SETS:
        res = cr.evaluate_limits(name, t, P, Q, P_S, speed_ms=20.0, window_start_s=0.1, dt_s=DT)
        json.dumps(res, allow_nan=False)
        for c in res["criteria"].values():
            assert math.isclose(c["margin"], c["limit"] - c["value"])
            assert c["passed"] == (c["margin"] > 0 if c["comparison"] == "<" else c["margin"] >= 0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"window_start_s": 5.0}, "contains no samples"),
        ({"window_start_s": 0.08}, "fewer than the 0.05 s"),
        ({"dt_s": 2e-3}, "constant step dt_s"),
        ({"P_s_N": -1.0}, "P_s_N"),
    ],
)
def test_summary_errors(kwargs, match):
    t, P, Q = static_state(100)
    args = {"window_start_s": 0.0, "dt_s": DT, "P_s_N": P_S} | kwargs
    P_s = args.pop("P_s_N")
    with pytest.raises(ParameterError, match=match):
        cr.summarize(t, P, Q, P_s, **args)


def test_shape_errors_name_the_argument():
    with pytest.raises(ParameterError, match=r"P_N must have shape \(\.\.\., 8\)"):
        cr.derailment_quotient(np.ones((3, 4)), np.ones((3, 4)), P_S)
    with pytest.raises(ParameterError, match="overturn|level"):
        cr.overturn_factor(np.ones(8), "train")
    t, P, Q = static_state(100)
    with pytest.raises(ParameterError, match="speed_ms"):
        cr.evaluate_limits("en14363", t, P, Q, P_S, speed_ms=0.0, window_start_s=0.0, dt_s=DT)
    with pytest.raises(ParameterError, match="less than the 2 m"):
        cr.evaluate_limits("en14363", t, P, Q, P_S, speed_ms=10.0, window_start_s=0.0, dt_s=DT)
