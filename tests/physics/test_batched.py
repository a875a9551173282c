"""The batched RK4 kernel against the scalar one (railwind.physics.batched).

Expected numbers come from the scalar kernel itself: each lane of a batch must give the same
bits as ``Simulator.advance`` on the same inputs (same IEEE operations in the same order, no
fast-math), for every outcome a lane can reach.
"""

from __future__ import annotations

import numpy as np
import pytest

from railwind.errors import ParameterError
from railwind.physics.batched import BatchSimulator
from railwind.physics.integrator import (
    EV_LIFT_STEPS,
    STATUS_DERAILED,
    STATUS_DIVERGED,
    STATUS_OK,
    STATUS_OVERTURNED,
)
from railwind.physics.irregularities import generate_irregularities
from railwind.physics.params import preset, switch_preset
from railwind.physics.simulator import Simulator, WindInput
from railwind.physics.wind import generate_turbulence

KAPPA, CANT = 1 / 6250.0, 0.0873
DT = 5e-4

# (switch overrides, speed [m/s], mean wind [m/s], wind angle [deg], seed, flange height [m])
LANES = [
    ({}, 33.3, 10.0, 90.0, 1, None),
    ({}, 27.0, 17.2, 60.0, 2, None),
    ({"contact": "hertz", "creep": "paper", "wind_to": -1, "gyroscopic": False}, 30.0, 15.0, 120.0, 3, None),
    (
        {"creep": "linear", "pdelta": False, "bump_stop": False, "wind_mode": "paper"},
        40.0,
        12.0,
        75.0,
        4,
        None,
    ),
    ({"flange": False, "creep_vertical": False}, 22.0, 5.0, 90.0, 5, None),
    ({}, 33.3, 38.0, 90.0, 6, None),  # lifts, then overturns (lift on one side for 0.1 s)
    ({}, 33.3, 30.0, 90.0, 7, 0.0005),  # derails: a lifted wheel above a 0.5 mm "flange"
    ({"contact": "linear_stiff"}, 33.3, 10.0, 90.0, 8, None),  # diverges: dt above its RK4 limit
    ({}, 45.0, 32.0, 80.0, 9, None),
    ({"wind_mode": "paper"}, 15.0, 0.0, 90.0, 10, None),  # calm: the wind record is 2 samples
    ({}, 36.0, 20.0, 100.0, 11, None),
]


def _lane(i: int, profiles: dict) -> Simulator:
    over, speed, wind, angle, seed, hf = LANES[i]
    if seed not in profiles:
        profiles[seed] = generate_irregularities("low", np.random.default_rng(seed), 400.0)
    sim = Simulator(preset(), switch_preset("physical", **over), DT, profiles[seed])
    sim.x = sim.equilibrium(speed, KAPPA, CANT)
    # s = 0: the rails ramp in under the moving vehicle (the equilibrium is on smooth track)
    sim.s_m = 0.0
    if hf is not None:
        sim.override(HF=hf)
    if wind > 0.0:
        u, w = generate_turbulence(wind, 40.0, 0.05, np.random.default_rng(100 + seed))
        ramp = np.clip(np.arange(u.size) * 0.05 / 1.5, 0.0, 1.0)
        sim.wind = WindInput(0.0, 0.05, ramp * (wind + u), ramp * w, angle)
    return sim


@pytest.fixture(scope="module")
def pairs():
    profiles: dict = {}
    batch = [_lane(i, profiles) for i in range(len(LANES))]
    scalar = [_lane(i, profiles) for i in range(len(LANES))]
    return batch, scalar


def _assert_same(cb, cs, sb, ss):
    assert cb.status == cs.status
    assert np.array_equal(cb.t_s, cs.t_s)
    assert np.array_equal(cb.x, cs.x, equal_nan=True)
    assert np.array_equal(cb.wheel, cs.wheel, equal_nan=True)
    assert np.array_equal(cb.aero, cs.aero, equal_nan=True)
    assert np.array_equal(cb.status_time_s, cs.status_time_s, equal_nan=True)
    assert np.array_equal(sb.x, ss.x, equal_nan=True)
    assert np.array_equal(sb.events, ss.events, equal_nan=True)
    assert sb.t_s == ss.t_s and sb.s_m == ss.s_m


def test_mixed_batch_lanes_bit_identical_to_scalar(pairs):
    batch, scalar = pairs
    bs = BatchSimulator(batch, threads=2)  # 11 lanes: one full block and a padded one
    statuses = []
    for n_steps, every in ((1500, 1), (2500, 7)):  # two calls: events and time carry over
        chunks = bs.advance(n_steps, [lane[1] for lane in LANES], KAPPA, CANT, record_every=every)
        for cb, sb, ss, lane in zip(chunks, batch, scalar, LANES, strict=True):
            cs = ss.advance(n_steps, lane[1], KAPPA, CANT, record_every=every)
            _assert_same(cb, cs, sb, ss)
        statuses.append([c.status for c in chunks])
        # outcomes come mid-run (after the wind ramp), not from a start transient
        assert all(c.status_time_s > 0.5 for c in chunks if c.status != STATUS_OK)
    seen = set(statuses[0]) | set(statuses[1])
    # the batch really holds every outcome, and lanes that stop do not stop the others
    assert {STATUS_OK, STATUS_DIVERGED, STATUS_DERAILED, STATUS_OVERTURNED} <= seen
    assert statuses[1].count(STATUS_OK) >= 5
    assert any(s.events[EV_LIFT_STEPS] > 0 for s in batch)


def test_threads_and_state_only_recording_agree():
    profiles: dict = {}
    a = [_lane(i, profiles) for i in (0, 2, 3)]
    b = [_lane(i, profiles) for i in (0, 2, 3)]
    ca = BatchSimulator(a, threads=1).advance(400, 30.0, KAPPA, CANT, record_state=False)
    cb = BatchSimulator(b, threads=3).advance(400, 30.0, KAPPA, CANT, record_state=False)
    for x, y, sx, sy in zip(ca, cb, a, b, strict=True):
        assert np.array_equal(x.wheel, y.wheel) and np.array_equal(sx.x, sy.x)
        assert x.x.shape == (1, 62) and np.array_equal(x.x[0], sx.x)


def test_bad_inputs_raise():
    profiles: dict = {}
    sims = [_lane(0, profiles), _lane(1, profiles)]
    with pytest.raises(ParameterError, match=r"speed_ms\[1\]=0\.5"):
        BatchSimulator(sims).advance(10, [30.0, 0.5], KAPPA, CANT)
    other = Simulator(preset(), switch_preset("physical"), 1e-4, profiles[1])
    with pytest.raises(ParameterError, match="dt_s"):
        BatchSimulator([sims[0], other])
    with pytest.raises(ParameterError, match="at least one"):
        BatchSimulator([])


def test_hot_loop_uses_packed_vector_instructions():
    # issue 11: check the compiled loop, not only the speed. The cached kernel has no assembly
    # to show, so compile a fresh copy of the contact stage (the largest loop across vehicles;
    # benchmarks/bench_core.py reports the other stages too).
    from railwind.physics import batched

    counts = batched.packed_instruction_counts(batched.batch_contact)
    assert counts["packed"] >= 100, counts


def _advance_in_child(_):
    profiles: dict = {}
    sims = [_lane(i, profiles) for i in (0, 1)]
    BatchSimulator(sims, threads=2).advance(50, 30.0, KAPPA, CANT)
    return sims[0].x.tobytes()


def test_fork_after_threaded_batch_is_safe():
    # ecosystem notes: numba's OpenMP layer kills a child forked after it ran; the batched
    # kernel uses a thread pool over GIL-free calls instead, created anew in each process.
    import multiprocessing

    expected = _advance_in_child(0)  # the parent runs its threads first
    with multiprocessing.get_context("fork").Pool(1) as pool:
        assert pool.map(_advance_in_child, [0])[0] == expected


def test_new_wind_between_calls_is_used():
    # an env sets a new wind record every control step: the batch must repack it (and only
    # it) and still equal the scalar kernel; two lanes share one profile object.
    profiles: dict = {}
    batch = [_lane(1, profiles), _lane(1, profiles)]
    scalar = [_lane(1, profiles), _lane(1, profiles)]
    bs = BatchSimulator(batch, threads=1)
    for k in range(3):
        if k > 0:  # after the start transient (a wind applied at t = 0 trips the guards)
            wind = WindInput.steady(10.0 + 5.0 * k, 70.0 + 10.0 * k)
            batch[0].wind = scalar[0].wind = wind
        chunks = bs.advance(200, LANES[1][1], KAPPA, CANT, record_state=False)
        for cb, sb, ss in zip(chunks, batch, scalar, strict=True):
            cs = ss.advance(200, LANES[1][1], KAPPA, CANT, record_state=False)
            _assert_same(cb, cs, sb, ss)
            assert cb.status == STATUS_OK
        if k == 0:
            windows = list(bs._win)
    assert bs._win == windows  # a new wind does not refill the rail windows
    assert not np.array_equal(batch[0].x, batch[1].x)


def test_record_reused_only_when_no_chunk_holds_it():
    # issue 11: the batch writes each call's record into the last call's arrays when nothing
    # refers to them any more (warm memory, no page faults); a chunk the caller still holds
    # must never be overwritten, and reused or not, the records equal the scalar kernel's.
    profiles: dict = {}
    batch = [_lane(1, profiles), _lane(2, profiles)]
    scalar = [_lane(1, profiles), _lane(2, profiles)]
    bs = BatchSimulator(batch, threads=1)
    kept = bs.advance(100, LANES[1][1], KAPPA, CANT)  # held: the next call needs new arrays
    kept_copy = [(c.wheel.copy(), c.aero.copy(), c.x.copy()) for c in kept]
    first = bs._records[1]
    for sb, ss, c in zip(batch, scalar, kept, strict=True):
        _assert_same(c, ss.advance(100, LANES[1][1], KAPPA, CANT), sb, ss)
    bs.advance(100, LANES[1][1], KAPPA, CANT)  # dropped at once: its arrays are free again
    assert bs._records[1] is not first
    second = bs._records[1]
    for c, (w, a, x) in zip(kept, kept_copy, strict=True):
        assert np.array_equal(c.wheel, w) and np.array_equal(c.aero, a) and np.array_equal(c.x, x)
    for ss in scalar:
        ss.advance(100, LANES[1][1], KAPPA, CANT)
    chunks = bs.advance(100, LANES[1][1], KAPPA, CANT)
    assert bs._records[1] is second  # reused
    for sb, ss, c in zip(batch, scalar, chunks, strict=True):
        _assert_same(c, ss.advance(100, LANES[1][1], KAPPA, CANT), sb, ss)
    del chunks, c
    view = bs.record_wheel  # a view the caller keeps blocks reuse too
    bs.advance(100, LANES[1][1], KAPPA, CANT)
    assert bs._records[1] is not second and view.base is second.base


def test_lanes_at_different_times_bit_identical():
    # a vector env's vehicles start at different times, so in a step some lanes' first-stage
    # time repeats the last stage's bit for bit and others' does not: the block then reuses no
    # inputs (_times_repeat) and must still equal the scalar kernel, which recomputes exactly
    # when its own time does not repeat.
    profiles: dict = {}
    picks = [0, 1, 4, 8, 10, 0, 1, 4]
    starts = [0.0, 0.1, 0.3, 1.7, 2.05, 0.0005 * 7, 12.345, 100.0 / 3.0]
    batch = [_lane(i, profiles) for i in picks]
    scalar = [_lane(i, profiles) for i in picks]
    for sb, ss, t0 in zip(batch, scalar, starts, strict=True):
        sb.t_s = ss.t_s = t0
    bs = BatchSimulator(batch, threads=1)
    repeats = []
    for _ in range(2):
        chunks = bs.advance(300, [LANES[i][1] for i in picks], KAPPA, CANT, record_every=2)
        for cb, sb, ss, i in zip(chunks, batch, scalar, picks, strict=True):
            _assert_same(cb, ss.advance(300, LANES[i][1], KAPPA, CANT, record_every=2), sb, ss)
    for t0 in starts:  # the case this test is for: some lanes repeat in a step and some do not
        t = [t0 + k * DT for k in range(301)]
        repeats.append(sum((t[k - 1] + DT) == t[k] for k in range(1, 301)))
    assert 0 < min(repeats) and max(repeats) < 300 and len(set(repeats)) > 1, repeats


def test_rail_windows_across_calls_and_past_the_profile_end():
    # issue 11: each lane looks up its rails in a window of its profile, refilled when a call
    # leaves it. Many short calls walk the lanes across window refills, and a short profile
    # (30 m at up to 40 m/s) takes them past its end, where the last value is held: the lanes
    # must still equal the scalar kernel bit for bit, call by call.
    from railwind.physics.batched import RAIL_WINDOW_NODES

    picks = [0, 1, 4, 8]
    short = generate_irregularities("high", np.random.default_rng(21), 30.0)
    profiles: dict = {LANES[4][4]: short, LANES[8][4]: short}  # lanes 4 and 8 on the short one
    batch = [_lane(i, profiles) for i in picks]
    scalar = [_lane(i, profiles) for i in picks]
    speeds = [LANES[i][1] for i in picks]
    bs = BatchSimulator(batch, threads=1)
    starts = set()
    for _ in range(12):
        chunks = bs.advance(250, speeds, KAPPA, CANT, record_every=5)
        starts.add(bs._win[0][1])
        for cb, sb, ss, v in zip(chunks, batch, scalar, speeds, strict=True):
            _assert_same(cb, ss.advance(250, v, KAPPA, CANT, record_every=5), sb, ss)
    # lane 0 ran over more nodes than a window holds, so it must have been refilled
    assert (batch[0].s_m - batch[0]._irr[0]) / batch[0]._irr[1] > RAIL_WINDOW_NODES
    assert len(starts) > 1, "lane 0 never left its window"
    assert all(s.s_m > 30.0 for s in batch[2:])  # past the short profile's end


def test_two_blocks_on_two_threads_bit_identical():
    # more lanes than one block: the blocks run on two threads (and the last one is padded)
    from railwind.physics.batched import W

    profiles: dict = {}
    picks = [i % 5 for i in range(W + 3)]  # lanes that complete the run
    batch = [_lane(i, profiles) for i in picks]
    scalar = [_lane(i, profiles) for i in picks]
    bs = BatchSimulator(batch, threads=2)
    assert bs.n_blocks == 2 and bs.threads == 2
    chunks = bs.advance(300, [LANES[i][1] for i in picks], KAPPA, CANT, record_every=3)
    for cb, sb, ss, i in zip(chunks, batch, scalar, picks, strict=True):
        _assert_same(cb, ss.advance(300, LANES[i][1], KAPPA, CANT, record_every=3), sb, ss)


def test_replace_sims_packs_only_the_new_profile():
    # a vector env's reset gives one lane a new Simulator on a new profile: the batch keeps
    # the other lanes' rail windows and still equals the scalar kernel
    profiles: dict = {}
    batch = [_lane(0, profiles), _lane(1, profiles)]
    scalar = [_lane(0, profiles), _lane(1, profiles)]
    bs = BatchSimulator(batch, threads=1)
    for cb, sb, ss in zip(bs.advance(200, 30.0, KAPPA, CANT), batch, scalar, strict=True):
        _assert_same(cb, ss.advance(200, 30.0, KAPPA, CANT), sb, ss)
    win0 = bs._win[0]
    batch[1], scalar[1] = _lane(4, profiles), _lane(4, profiles)
    bs.replace_sims(batch)
    for cb, sb, ss in zip(bs.advance(200, 30.0, KAPPA, CANT), batch, scalar, strict=True):
        _assert_same(cb, ss.advance(200, 30.0, KAPPA, CANT), sb, ss)
    assert bs._win[0] == win0 and bs._win[1][0] is batch[1]._irr[2]
    with pytest.raises(ParameterError, match="sims has 0 simulators"):
        bs.replace_sims([])


# Uniform-switch batches run on kernels compiled for their switches (batched.switch_code).
# The default switches with lanes that complete, lift, overturn, derail and diverge (a primary
# vertical stiffness far beyond the RK4 limit of dt), and a second set with every other branch.
UNIFORM = {
    "default": ({}, [(0, {}), (1, {}), (5, {}), (6, {}), (0, {"KPZ": 1e13}), (4, {})]),
    "others": (
        {
            "contact": "hertz",
            "creep": "paper",
            "gyroscopic": False,
            "flange": False,
            "pdelta": False,
            "bump_stop": False,
            "wind_mode": "paper",
        },
        [(0, {}), (2, {}), (9, {}), (5, {})],
    ),
}


def _uniform_lane(i: int, switches: dict, override: dict, profiles: dict) -> Simulator:
    _, speed, _, _, seed, hf = LANES[i]
    lane = _lane(i, profiles)  # its profile and wind
    sim = Simulator(preset(), switch_preset("physical", **switches), DT, profiles[seed])
    sim.x = sim.equilibrium(speed, KAPPA, CANT)
    if hf is not None:
        sim.override(HF=hf)
    if override:
        sim.override(**override)
    sim.s_m, sim.wind = lane.s_m, lane.wind
    return sim


@pytest.mark.parametrize("name", sorted(UNIFORM))
def test_specialised_kernel_bit_identical_to_generic_and_scalar(name):
    from railwind.physics.batched import GENERIC

    switches, picks = UNIFORM[name]
    profiles: dict = {}
    make = [[_uniform_lane(i, switches, over, profiles) for i, over in picks] for _ in range(3)]
    spec, generic, scalar = make
    bs, bg = BatchSimulator(spec, threads=1), BatchSimulator(generic, threads=1, specialise=False)
    speeds = [LANES[i][1] for i, _ in picks]
    assert bs.switch_codes()[0] != GENERIC and bg.switch_codes() == [GENERIC]
    statuses = set()
    for n_steps, every in ((1200, 1), (1800, 5)):
        cs_ = bs.advance(n_steps, speeds, KAPPA, CANT, record_every=every)
        cg_ = bg.advance(n_steps, speeds, KAPPA, CANT, record_every=every)
        for cs, cg, ss, sg, sc, v in zip(cs_, cg_, spec, generic, scalar, speeds, strict=True):
            cc = sc.advance(n_steps, v, KAPPA, CANT, record_every=every)
            _assert_same(cs, cc, ss, sc)
            _assert_same(cg, cc, sg, sc)
            statuses.add(cs.status)
    if name == "default":  # every outcome inside one specialised block
        assert {STATUS_OK, STATUS_DIVERGED, STATUS_DERAILED, STATUS_OVERTURNED} <= statuses
        assert any(s.events[EV_LIFT_STEPS] > 0 for s in spec)


def test_switch_code_is_generic_for_mixed_switches():
    from railwind.physics.batched import GENERIC, SPEC_ROWS, SPEC_WEIGHT, switch_code

    rows = np.zeros((len(SPEC_ROWS), 4))
    assert switch_code(rows) == sum(SPEC_WEIGHT)  # every switch shared, value 0
    rows[1, 2] = 2.0  # one lane's creep law differs: that digit reads the lanes' own rows
    assert switch_code(rows) == sum(SPEC_WEIGHT) - SPEC_WEIGHT[1]
    assert switch_code(np.arange(len(SPEC_ROWS) * 2.0).reshape(-1, 2)) == GENERIC
