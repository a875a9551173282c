"""record_result: entity paths, time range and logged values read back from the .rrd file."""

from __future__ import annotations

import dataclasses
import math
import shutil
import subprocess

import numpy as np
import pytest
import rerun as rr

import railwind
from railwind.errors import ParameterError
from railwind.physics import dofs
from railwind.physics.irregularities import generate_irregularities
from railwind.telemetry import (
    Trajectory,
    paths,
    record_result,
    sweep_case_name,
    write_trajectory,
)
from railwind.telemetry import geometry as geo
from railwind.telemetry.recording import _rows, decimation_stride

from ._rrd import load

SCALAR = "Scalars:scalars"


def _rows_of(result, rate_hz=50.0):
    return _rows(result.t_s.size, decimation_stride(result.t_s, rate_hz))


def _same(a, b, **kw):
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), equal_nan=True, **kw)


def test_entity_paths_mirror_the_vehicle(worst_entities):
    ents = set(worst_entities)
    expected = {
        "vehicle/car",
        "vehicle/bogie/t1",
        "vehicle/bogie/t2",
        "track/rail/L",
        "track/rail/R",
        "track/sleepers",
        "wind/arrow",
        "summary",
        "indices/qp/limit",
        "indices/offload/limit",
        "indices/overturn/limit_pos",
        "indices/overturn/limit_neg",
        "motion/speed_kmh",
        "wind/speed_ms",
        "wind/yaw_deg",
        "wind/angle_deg",
    }
    expected |= {f"vehicle/wheelset/{w}" for w in dofs.WHEELSETS}
    expected |= {f"vehicle/wheelset/{w[:-1]}/wheel/{w[-1]}" for w in dofs.WHEEL_NAMES}
    for root in ("indices/qp", "indices/qp_mean", "indices/offload", "forces/P", "forces/Q"):
        expected |= {f"{root}/{w}" for w in dofs.WHEEL_NAMES}
    expected |= {f"indices/overturn/{w}" for w in dofs.WHEELSETS}
    expected |= {f"dofs/{n}" for n in dofs.DOF_NAMES}  # the DOF map's names, all 31
    assert expected <= ents, sorted(expected - ents)
    assert "vehicle/wheelset/w11/wheel/L" == paths.wheel("w11L")
    assert paths.dof("c.phi") == "dofs/c.phi"
    with pytest.raises(KeyError, match="unknown DOF"):
        paths.dof("c.roll")


def test_time_range_and_decimation(worst_result, worst_entities):
    t = worst_result.t_s
    rows = _rows_of(worst_result)
    # 2000 Hz integration thinned to 50 Hz: one sample in 40, plus the last sample
    assert decimation_stride(t, 50.0) == 40
    for name in ("vehicle/car", "indices/qp/w11L", "dofs/c.phi", "wind/arrow"):
        got = worst_entities[name].times["sim_time"]
        np.testing.assert_array_equal(got, np.round(t[rows] * 1e9).astype(np.int64))
    got = worst_entities["dofs/c.phi"].seconds()
    assert got[0] == pytest.approx(t[0], abs=1e-9) and got[-1] == pytest.approx(t[-1], abs=1e-9)
    lim = worst_entities["indices/qp/limit"]
    assert lim.seconds()[[0, -1]] == pytest.approx([t[0], t[-1]], abs=1e-9)
    _same(lim.values(SCALAR), [0.8, 0.8])
    assert lim.static["SeriesLines:names"] == ["limit 0.8"]
    _same(worst_entities["indices/overturn/limit_neg"].values(SCALAR), [-0.8, -0.8])


def test_logged_values_equal_the_simulation(worst_result, worst_entities):
    r, e = worst_result, worst_entities
    rows = _rows_of(r)
    qp, off, d = r.derailment_quotient(), r.offload_factor(), r.overturn_factor("wheelset")
    for k, w in enumerate(dofs.WHEEL_NAMES):
        _same(e[f"indices/qp/{w}"].values(SCALAR), qp[rows, k], rtol=0, atol=0)
        _same(e[f"indices/offload/{w}"].values(SCALAR), off[rows, k], rtol=0, atol=0)
        _same(e[f"forces/P/{w}"].values(SCALAR), r.P_N[rows, k], rtol=0, atol=0)
        _same(e[f"forces/Q/{w}"].values(SCALAR), r.Q_N[rows, k], rtol=0, atol=0)
    for j, w in enumerate(dofs.WHEELSETS):
        _same(e[f"indices/overturn/{w}"].values(SCALAR), d[rows, j], rtol=0, atol=0)
    for name in dofs.DOF_NAMES:
        _same(e[f"dofs/{name}"].values(SCALAR), r.dof(name)[rows], rtol=0, atol=0)
    _same(e["wind/speed_ms"].values(SCALAR), r.aero[rows, 3], rtol=0, atol=0)
    _same(e["wind/yaw_deg"].values(SCALAR), r.aero[rows, 4], rtol=0, atol=0)
    _same(e["motion/speed_kmh"].values(SCALAR), np.full(rows.size, 300.0), rtol=0, atol=0)
    # the 0.05 s mean is taken at the full rate before thinning, and its maximum over the
    # statistics window is the summary's headline Q/P
    qp_mean = np.stack([e[f"indices/qp_mean/{w}"].values(SCALAR) for w in dofs.WHEEL_NAMES], 1)
    assert np.nanmax(qp_mean) <= r.summary["max_derailment_quotient"] + 1e-12
    # the wind does blow in this run, and the DOFs move
    assert np.nanmax(e["wind/speed_ms"].values(SCALAR)) > 10.0
    assert np.ptp(e["dofs/c.phi"].values(SCALAR)) > 1e-4


def test_poses_are_the_exaggerated_dofs_in_the_curve_frame(worst_result, worst_entities):
    r = worst_result
    rows = _rows_of(r)
    s_car = 300.0 / 3.6 * r.t_s[rows]
    kappa, cant = 1.0 / r.config["radius_m"], r.config["cant_rad"]
    for body in geo.BODIES:
        ent = worst_entities[paths.body(body)]
        tr, q = geo.body_poses(body, r.x[rows], s_car, r.params, kappa, cant, 10.0)
        _same(ent.values("Transform3D:translation"), tr, rtol=0, atol=1e-3)  # float32, ~1 km
        _same(ent.values("Transform3D:quaternion"), q, rtol=0, atol=1e-6)
    # the car CG sits h_c above the rail plane, displaced by 10 * (y, z) in the canted frame
    tr = worst_entities["vehicle/car"].values("Transform3D:translation")
    o, _ = geo.centreline(s_car, kappa)
    n = np.stack([np.sin(kappa * s_car), np.cos(kappa * s_car)], 1)  # left normal
    lateral = np.sum((tr[:, :2] - o[:, :2]) * n, axis=1)
    h = r.params.geometry.h_c_m + 10 * r.dof("c.z")[rows]
    expected = np.cos(cant) * 10 * r.dof("c.y")[rows] - np.sin(cant) * h
    _same(lateral, expected, rtol=0, atol=2e-3)


def test_wheel_colours_follow_criticality(worst_result, worst_entities):
    r = worst_result
    rows = _rows_of(r)
    crit = geo.criticality(r.derailment_quotient(), r.offload_factor())[rows]
    for k, w in enumerate(dofs.WHEEL_NAMES):
        got = worst_entities[paths.wheel(w)].values("Boxes3D:colors")
        np.testing.assert_array_equal(got, geo.criticality_rgba(crit[:, k]))
        assert worst_entities[paths.wheel(w)].static["Boxes3D:half_sizes"] is not None


def test_blueprint_and_cli_verify(worst_rrd):
    reader = rr.chunk.RrdReader(worst_rrd)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    views = set()
    for chunk in reader.stream(store=reader.blueprints()[0]):
        rb = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.schema.names:
            views.update(v[0] for v in rb.column("ViewBlueprint:class_identifier").to_pylist())
    assert {"3D", "TimeSeries"} <= views
    exe = shutil.which("rerun")
    if exe is None:
        pytest.skip("rerun CLI not on PATH")
    out = subprocess.run([exe, "rrd", "verify", str(worst_rrd)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_ten_second_run_stays_under_a_few_mb(tmp_path):
    r = railwind.simulate(120.0, duration_s=10.0, eval_length_m=10.0)
    path = record_result(r, tmp_path / "ten.rrd")
    size = path.stat().st_size
    assert r.t_s[-1] == pytest.approx(10.0)
    assert size < 3.0e6, f"{size / 1e6:.2f} MB"


def test_irregularities_are_drawn_exaggerated(tmp_path):
    # tangent, level track: the L rail's y is a + k_irr * y_rL(s) and its z is k_irr * z_rL(s)
    prof = generate_irregularities("low", 3, 200.0)
    t = np.linspace(0.0, 2.0, 5)
    traj = Trajectory(t_s=t, x=np.zeros((5, dofs.N_STATE)), speed_kmh=np.full(5, 180.0), irregularities=prof)
    write_trajectory(traj, tmp_path / "irr.rrd", exaggeration=1.0, irregularity_exaggeration=50.0)
    e = load(tmp_path / "irr.rrd")
    pts = np.asarray(e["track/rail/L"].static["LineStrips3D:strips"][0])
    vals, _ = prof.evaluate(pts[:, 0])
    a = traj.params.wheelset.a_m
    _same(pts[:, 1], a + 50.0 * vals[0], rtol=0, atol=1e-5)
    _same(pts[:, 2], 50.0 * vals[2], rtol=0, atol=1e-5)
    assert np.ptp(pts[:, 2]) > 0.05  # mm irregularities, visible at x50
    assert pts[0, 0] < -5.4 and pts[-1, 0] > 100.0 + 5.4  # the track covers every wheelset


def test_result_without_profile_draws_a_perfect_track(worst_result, tmp_path):
    flat = dataclasses.replace(worst_result, irregularities=None)
    e = load(record_result(flat, tmp_path / "flat.rrd"))
    pts = np.asarray(e["track/rail/R"].static["LineStrips3D:strips"][0])
    kappa, cant = 1.0 / 6250.0, worst_result.config["cant_rad"]
    a = worst_result.params.wheelset.a_m
    expected = geo.track_to_world(_arc(pts, kappa), np.array([0.0, -a, 0.0]), kappa, cant)
    _same(pts, expected, rtol=0, atol=2e-3)
    assert "perfect" in e["summary"].static["TextDocument:text"][0]


def _arc(pts, kappa):
    # arc length of a point near the curve centred at (0, -R)
    return np.arctan2(pts[:, 0], pts[:, 1] + 1.0 / kappa) / kappa


def test_full_rate_option_keeps_every_sample(worst_result, tmp_path):
    e = load(record_result(worst_result, tmp_path / "full.rrd", display_rate_hz=None))
    assert e["dofs/c.y"].times["sim_time"].size == worst_result.t_s.size


def test_sweep_case_naming(worst_result):
    name = sweep_case_name(worst_result.config)
    assert name == "v300_wind90deg_17.2ms_R6250_irr-low_creep-nonlinear_seed0"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(exaggeration=-1.0), "exaggeration"),
        (dict(exaggeration=math.nan), "exaggeration"),
        (dict(irregularity_exaggeration=0.0), "irregularity_exaggeration"),
        (dict(display_rate_hz=0.0), "display_rate_hz"),
        (dict(wind_arrow_m_per_ms=-0.1), "wind_arrow_m_per_ms"),
    ],
)
def test_bad_options_raise_naming_the_value(worst_result, tmp_path, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        record_result(worst_result, tmp_path / "bad.rrd", **kwargs)
    assert not list(tmp_path.iterdir())


def test_trajectory_shapes_are_checked():
    with pytest.raises(ParameterError, match=r"P_N must have shape \(3, 8\)"):
        Trajectory(t_s=np.zeros(3), P_N=np.zeros((3, 4)))
    with pytest.raises(ParameterError, match="t_s must hold"):
        Trajectory(t_s=np.zeros(0))
