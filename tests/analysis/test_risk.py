"""Monte Carlo risk: Wilson intervals, known answers, and coverage of a larger run."""

from __future__ import annotations

import math

import pytest

from railwind.analysis import RiskConfig, make_engine, run_risk, wilson_interval
from railwind.analysis.risk import Z95, sample_seeds
from railwind.errors import ParameterError


def test_wilson_interval_reference_values():
    # Brown, Cai & DasGupta (2001) / any statistics text: k = 5 of n = 10
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    z2 = Z95 * Z95
    assert wilson_interval(0, 20) == (0.0, pytest.approx(z2 / (20 + z2)))
    assert wilson_interval(20, 20) == (pytest.approx(20 / (20 + z2)), 1.0)
    with pytest.raises(ParameterError, match=r"k=11 must be an integer in \[0, n=10\]"):
        wilson_interval(11, 10)


def test_seeds_are_spawned_and_prefix_stable():
    a, b = sample_seeds(7, 5), sample_seeds(7, 50)
    assert a == b[:5] and len(set(b)) == 50


@pytest.fixture(scope="module")
def engine():
    with make_engine(2) as eng:
        yield eng


def test_always_safe_and_always_unsafe(tmp_path, engine, compiled):
    n = 12
    # calm air, perfect track, slow: nothing can exceed
    safe = run_risk(
        RiskConfig(speed_kmh=60.0, wind_speed_ms=0.0, irregularities="none", eval_length_m=40.0, n_samples=n),
        tmp_path / "safe",
        engine=engine,
        progress=False,
    )
    for q in ("unsafe", "paper", "en14067", "jnr"):
        assert safe.p(q) == 0.0
        assert safe.interval(q) == (0.0, pytest.approx(Z95**2 / (n + Z95**2)))
    # 35 m/s cross-wind overturns (or derails) the empty wagon in every sample, both directions
    bad = run_risk(
        RiskConfig(
            speed_kmh=120.0, wind_speed_ms=35.0, irregularities="low", eval_length_m=40.0, n_samples=n
        ),
        tmp_path / "bad",
        engine=engine,
        progress=False,
    )
    assert set(bad.samples["outcome"]) <= {"overturned", "derailed"}
    for q in ("unsafe", "paper", "en14363", "en14067"):
        assert bad.p(q) == 1.0 and bad.p(q, 1) == 1.0 and bad.p(q, -1) == 1.0
        assert bad.interval(q) == (pytest.approx(n / (n + Z95**2)), 1.0)
    assert (bad.out / "figures" / "risk_convergence.png").is_file()
    conv = bad.convergence[bad.convergence["quantity"] == "paper"]
    assert list(conv["n"]) == list(range(1, n + 1)) and (conv["p"] == 1.0).all()


@pytest.mark.slow
def test_interval_covers_a_larger_runs_estimate(tmp_path, engine, compiled):
    # an operating point with an intermediate probability (about 0.3-0.6 of offload > 0.8)
    point = dict(
        speed_kmh=200.0,
        wind_speed_ms=11.0,
        wind_angle_deg=90.0,
        irregularities="low",
        eval_length_m=100.0,
        wind_to=(1,),
    )
    # Independent seed streams (base seeds 1 and 2). With fixed seeds the check is deterministic;
    # it is the 95 % statement itself: a 30-sample interval must contain the estimate of a run
    # eight times larger (standard error about 0.03 there).
    small = run_risk(
        RiskConfig(n_samples=30, base_seed=1, **point),
        tmp_path / "small",
        engine=engine,
        progress=False,
        plots=False,
    )
    large = run_risk(
        RiskConfig(n_samples=240, base_seed=2, **point),
        tmp_path / "large",
        engine=engine,
        progress=False,
        plots=False,
    )
    p_large = large.p("paper")
    assert 0.1 < p_large < 0.9  # not a trivial case
    lo, hi = small.interval("paper")
    assert lo <= p_large <= hi, (lo, small.p("paper"), hi, p_large)
    assert not math.isclose(lo, hi)
    # a larger run with the same base seed reuses the smaller run's samples (prefix of spawn)
    again = run_risk(
        RiskConfig(n_samples=36, base_seed=1, **point),
        tmp_path / "small",
        engine=engine,
        progress=False,
        plots=False,
    )
    assert again.n_computed == 6
