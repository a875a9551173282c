"""railwind.analysis.stress: gust shape and budget, optimisers on a toy objective, common random
numbers, bad input, kill + resume, the CLI and the reproduction through ``railwind simulate``."""

from __future__ import annotations

import json
import os
import shlex
import signal
import time

import numpy as np
import pandas as pd
import pytest

from railwind.analysis.stress import (
    Gust,
    GustBudget,
    GustSpace,
    gust_wind_series,
    hat,
    maximize,
    run_differential,
    run_stress,
)
from railwind.errors import ParameterError
from tests.analysis.conftest import cli, run_cli

#: A short scenario: ~5 s of simulated time per run.
SHORT = {"eval_length_m": 40.0, "speed_kmh": 100.0}
SMALL_SPACE = GustSpace(position_range_m=(0.0, 30.0))


# --- gust shape and budget -------------------------------------------------------------------


def test_symmetric_hat_is_the_physics_chinese_hat():
    # railwind.physics.wind.chinese_hat_gust: U + g I_u U exp(-|t - t_p| / T)
    from railwind.physics.wind import chinese_hat_gust, turbulence_intensity

    t = np.linspace(0.0, 20.0, 2001)
    ref = chinese_hat_gust(t, 10.0, t_peak_s=7.0, peak_factor=2.0, time_constant_s=1.5) - 10.0
    amp = 2.0 * turbulence_intensity() * 10.0
    np.testing.assert_allclose(hat(t, 7.0, amp, 1.5, 1.5), ref, rtol=1e-13, atol=1e-13)


def test_gust_integral_is_amplitude_times_duration():
    # int A exp(-|t|/tau) over each flank = A tau: A (tau_r + tau_f) = A D (analytic)
    g = Gust(position_m=0.0, amplitude_ms=6.0, rise_s=0.7, duration_s=3.0)
    t = np.linspace(-60.0, 60.0, 1_200_001)
    assert np.trapezoid(hat(t, 0.0, g.amplitude_ms, g.rise_s, g.fall_s), t) == pytest.approx(18.0, rel=1e-6)
    assert g.integral_m == pytest.approx(18.0)


def test_space_stays_within_budget_and_spec_round_trips():
    rng = np.random.default_rng(3)
    for n in (1, 2):
        space = GustSpace(n_gusts=n, budget=GustBudget(8.0, 20.0))
        for x in rng.uniform(size=(200, space.dim)):
            gusts, k = space.decode(x, 27.0)
            assert k == 0 and space.budget.admits(gusts, 27.0)
            assert all(Gust.from_spec(g.to_spec()) == g for g in gusts)
    # the corner of full amplitude and shortest duration spends the whole peak budget
    g = GustSpace(budget=GustBudget(8.0, 20.0)).decode([0.3, 1.0, 0.0, 0.5, 0.5], 27.0)[0][0]
    assert g.amplitude_ms == 8.0 and g.duration_s == 1.0


def test_direction_offset_enters_through_the_cross_track_component():
    # U along theta = 60 deg; a gust turned +30 deg blows across the track: its cross component
    # A sin 90 = A must appear as A / sin 60 along the mean direction.
    t = np.arange(0.0, 20.0, 0.05)
    g = Gust(position_m=0.0, amplitude_ms=5.0, rise_s=1.0, duration_s=2.0, direction_deg=30.0)
    kw = dict(wind_speed_ms=7.0, wind_angle_deg=60.0, speed_kmh=100.0, seed=0, turbulence=False)
    diff = gust_wind_series([g], **kw)(t, 1.0, 5.0) - gust_wind_series([], **kw)(t, 1.0, 5.0)
    assert diff.max() * np.sin(np.radians(60.0)) == pytest.approx(5.0, rel=1e-12)


def test_no_gust_path_has_simulates_horizontal_wind(compiled):
    # common random numbers: the baseline's horizontal wind is the one simulate draws for the seed
    import railwind
    from railwind.analysis.stress import run_gusts

    plain = railwind.simulate(100.0, wind_speed_ms=7.0, eval_length_m=10.0, seed=5)
    ours = run_gusts({"speed_kmh": 100.0, "wind_speed_ms": 7.0, "eval_length_m": 10.0}, 5)
    np.testing.assert_array_equal(ours.aero[:, 3], plain.aero[:, 3])


# --- optimisers on a toy objective ----------------------------------------------------------


def _toy(space: GustSpace, worst_m: float):
    """Index of a toy: a bump of width 4 m at ``worst_m``, times the gust's amplitude share."""

    def f(x):
        g = space.decode(x, 27.0)[0][0]
        return g.amplitude_ms / space.budget.peak_ms * np.exp(-(((g.position_m - worst_m) / 4.0) ** 2))

    return f


@pytest.mark.parametrize("optimizer,tol_m", [("cma", 1.0), ("grid", 150.0 / 60 / 2 + 1e-9)])
def test_optimizer_finds_the_known_worst_position(optimizer, tol_m):
    space = GustSpace(budget=GustBudget(8.0, 1000.0))
    hist = maximize(_toy(space, 83.0), space.dim, optimizer, 60, seed=1, default=space.default_point())
    assert len(hist) == 60
    x, _ = max(hist, key=lambda h: h[1])
    assert abs(space.decode(x, 27.0)[0][0].position_m - 83.0) <= tol_m


def test_cma_beats_random_on_the_toy_at_equal_budget():
    space = GustSpace(budget=GustBudget(8.0, 1000.0))
    f = _toy(space, 83.0)
    best = {
        o: [max(v for _, v in maximize(f, space.dim, o, 60, seed=s)) for s in range(5)]
        for o in ("cma", "random")
    }
    assert np.mean(best["cma"]) > np.mean(best["random"]) + 0.1


@pytest.mark.parametrize("optimizer", ["cma", "random", "grid"])
def test_batched_search_has_the_one_by_one_history(optimizer):
    # batched=True hands f whole generations / batches; the points and values must not change
    space = GustSpace()
    f = _toy(space, 50.0)
    one = maximize(f, space.dim, optimizer, 21, seed=3, default=space.default_point())

    def f_many(xs):
        return [f(x) for x in xs]

    many = maximize(f_many, space.dim, optimizer, 21, seed=3, default=space.default_point(), batched=True)
    assert len(one) == len(many) == 21
    for (xa, va), (xb, vb) in zip(one, many, strict=True):
        assert np.array_equal(xa, xb) and va == vb


def test_optimizers_are_deterministic():
    space = GustSpace()
    f = _toy(space, 50.0)
    for o in ("cma", "random"):
        a, b = (maximize(f, space.dim, o, 20, seed=7) for _ in range(2))
        assert [v for _, v in a] == [v for _, v in b]


# --- bad input -----------------------------------------------------------------------------


@pytest.mark.parametrize("peak,integral,name", [(0.0, 10.0, "peak_ms"), (8.0, -1.0, "integral_m")])
def test_budget_must_be_positive(peak, integral, name):
    with pytest.raises(ParameterError, match=rf"budget {name}=.* must be a finite number > 0"):
        GustBudget(peak, integral)


def test_unknown_optimizer_and_option_are_errors(tmp_path):
    with pytest.raises(ParameterError, match=r"optimizer='nelder' is not allowed; choose one of 'cma'"):
        run_stress(SHORT, optimizers=("nelder",), out=tmp_path)
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'speed_kph'.*'speed_kmh'"):
        run_stress({"speed_kph": 100.0}, out=tmp_path)
    with pytest.raises(ParameterError, match=r"evaluations=0 must be an integer >= 1"):
        run_stress(SHORT, evaluations=0, out=tmp_path)
    with pytest.raises(ParameterError, match=r"run option 'seed' is set by the stress analysis"):
        run_stress({"seed": 3}, out=tmp_path)
    with pytest.raises(ParameterError, match=r"turbulence_seeds=2 .* turbulence=False"):
        run_stress(SHORT, space=GustSpace(turbulence_seeds=2), out=tmp_path)
    with pytest.raises(ParameterError, match=r"unknown key 'amplitude'.*'amplitude_ms'"):
        Gust.from_spec("position_m=1,amplitude=2,rise_s=1,duration_s=2")
    assert not (tmp_path / "cases").exists()  # nothing ran


def test_cli_bad_budget_exits_2(tmp_path):
    p = run_cli("stress", "--peak-ms", "0", "--out", str(tmp_path / "x"), "--no-progress")
    assert p.returncode == 2 and "budget peak_ms=0.0 must be a finite number > 0" in p.stderr
    p = run_cli("stress", "--optimizer", "cma,bogus", "--out", str(tmp_path / "x"), "--no-progress")
    assert p.returncode == 2 and "optimizer='bogus' is not allowed" in p.stderr


def test_cli_defaults_are_the_default_scenario():
    # one source of truth: railwind stress's flags default to GustSpace() and DEFAULT_EVALUATIONS
    from railwind.analysis.stress.run import DEFAULT_EVALUATIONS
    from railwind.analysis.stress_cli import _stress_parameters

    d = {p.name: p.default for p in _stress_parameters()}
    space = GustSpace()
    assert d["evaluations"] == DEFAULT_EVALUATIONS
    assert (d["n_gusts"], d["peak_ms"], d["integral_m"], d["turbulence_seeds"]) == (
        space.n_gusts,
        space.budget.peak_ms,
        space.budget.integral_m,
        space.turbulence_seeds,
    )


# --- kill, resume, CLI, reproduction -------------------------------------------------------

ARGS = [
    "--speed-kmh",
    "100",
    "--eval-length-m",
    "40",
    "--evaluations",
    "2",
    "--seeds",
    "0:2",
    "--optimizer",
    "random,grid",
    "--no-plots",
    "--no-record",
    "--no-progress",
]


def test_sigkill_then_resume_gives_the_same_table(tmp_path, compiled):
    ref = run_stress(
        SHORT,
        optimizers=("random", "grid"),
        evaluations=2,
        seeds=range(3),
        out=tmp_path / "ref",
        workers=1,
        progress=False,
        plots=False,
        record=False,
    )
    n = 3 * 3  # baselines and searches
    out = tmp_path / "killed"
    args = ["stress", *ARGS, "--workers", "2", "--out", str(out)]
    p = cli(*args)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and p.poll() is None:
        if 2 <= len(list((out / "cases").glob("*.json"))) < n:
            break
        time.sleep(0.005)
    assert p.poll() is None, f"stress ended before it could be killed: {p.communicate()}"
    os.killpg(p.pid, signal.SIGKILL)
    p.wait(timeout=30)
    time.sleep(0.3)
    assert not (out / "stress_table.csv").exists()
    p2 = run_cli(*args[:-2], "--workers", "2", "--out", str(out), "--json")
    assert p2.returncode == 0, p2.stderr
    assert (out / "stress_table.csv").read_bytes() == (ref.out / "stress_table.csv").read_bytes()
    pd.testing.assert_frame_equal(
        pd.read_csv(out / "stress_runs.csv"), pd.read_csv(ref.out / "stress_runs.csv")
    )
    js = json.loads(p2.stdout.strip().splitlines()[-1])
    assert js["best_index"] == {str(k): v for k, v in ref.summary["best_index"].items()}
    assert js["mean_best_index"] == pytest.approx(np.mean(list(ref.summary["best_index"].values())))
    assert set(js["baseline_index"]) == {"0", "1", "2"}


def test_printed_gust_reproduces_through_railwind_simulate(tmp_path, compiled):
    res = run_stress(
        SHORT,
        optimizers=("grid",),
        evaluations=4,
        seeds=(2,),
        out=tmp_path,
        workers=1,
        progress=False,
        plots=False,
        record=False,
    )
    w = res.worst
    assert w["gusts"] and w["index"] > w["baseline_index"]
    p = run_cli(*shlex.split(w["reproduce"])[1:], "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    for k in ("max_derailment_quotient", "max_offload_factor", "max_overturn_factor"):
        assert s[k] == w[k]  # bit for bit, so to every printed digit
    wind = pd.read_csv(tmp_path / "worst_wind.csv")
    assert wind["gust_ms"].max() == pytest.approx(w["gusts"][0]["amplitude_ms"], rel=0.02)


def test_batched_evaluations_give_evaluate_gusts_bits(compiled):
    # BatchSimulator lanes against one railwind.simulate per gust set: the same records, bit for
    # bit, over more than one kernel call, with the no-gust run, two gusts, another turbulence
    # realisation and a gust strong enough to end its run early (a lane that stops)
    from railwind.analysis.stress import evaluate_gusts
    from railwind.analysis.stress.batch import BATCH_LANES, evaluate_gusts_many

    space = GustSpace(n_gusts=2, position_range_m=(0.0, 30.0))
    rng = np.random.default_rng(5)
    sets = [space.decode(x, 100 / 3.6)[0] for x in rng.uniform(size=(BATCH_LANES + 1, space.dim))]
    sets[0] = ()
    sets[1] = (Gust(5.0, 45.0, 0.5, 2.0),)
    ks = [0] * len(sets)
    ks[2] = 1
    for limit_set in ("paper", "en14363"):
        many = evaluate_gusts_many(SHORT, 2, sets, turbulence_indices=ks, limit_set=limit_set)
        one = [
            evaluate_gusts(SHORT, 2, g, turbulence_index=k, limit_set=limit_set)
            for g, k in zip(sets, ks, strict=True)
        ]
        assert many == one
    assert one[1]["outcome"] in ("derailed", "overturned") and one[1]["index"] >= 1.0
    with pytest.raises(ParameterError, match="turbulence_indices"):
        evaluate_gusts_many(SHORT, 2, sets, turbulence_indices=[0])


def test_differential_margin_is_consistent(compiled):
    res = run_differential(
        {**SHORT, "preset": "appendix2"},
        {**SHORT, "preset": "loaded"},
        optimizer="grid",
        evaluations=2,
        space=SMALL_SPACE,
    )
    assert len(res.history) == 2
    for h in res.history:
        assert h["margin"] == min(h["index_a"] - 0.8, 0.8 - h["index_b"])
    assert res.found == (res.index_a >= 0.8 > res.index_b)
    assert "--preset loaded" in res.commands["b"]


def test_turbulence_seed_search_draws_other_realisations():
    from railwind.analysis.stress.gusts import turbulence_rng

    space = GustSpace(turbulence_seeds=3)
    assert space.dim == 6
    ks = {space.decode([0.5, 1.0, 0.5, 0.5, 0.5, u], 27.0)[1] for u in (0.0, 0.34, 0.7, 1.0)}
    assert ks == {0, 1, 2}
    # k = 0 is simulate's own turbulence stream; k > 0 are others, each fixed by (seed, k)
    a0 = turbulence_rng(4, 0).uniform(size=4)
    assert np.array_equal(a0, np.random.default_rng(np.random.SeedSequence(4).spawn(2)[1]).uniform(size=4))
    assert not np.array_equal(a0, turbulence_rng(4, 1).uniform(size=4))
    assert np.array_equal(turbulence_rng(4, 2).uniform(size=4), turbulence_rng(4, 2).uniform(size=4))
