"""Geometry of the recordings: the curve, the canted track frame, body poses, colours."""

from __future__ import annotations

import math

import numpy as np
import pytest

from railwind.errors import ParameterError
from railwind.physics import dofs
from railwind.physics.params import VehicleParams
from railwind.telemetry import geometry as geo


def _rotate(q, v):
    """Rotate vectors v (n, 3) by quaternions q (n, 4), (x, y, z, w)."""
    u, w = q[:, :3], q[:, 3:]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def test_centreline_is_the_circle_turning_right():
    R = 500.0
    s = np.linspace(-50.0, 800.0, 11)
    p, heading = geo.centreline(s, 1.0 / R)
    # on the circle of radius R about (0, -R): the curve centre is on the -y side (spec §1.1)
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1] + R), R, rtol=1e-12)
    np.testing.assert_allclose(heading, -s / R)
    # unit speed along s, tangent = heading
    ds = 1e-4
    p2, _ = geo.centreline(s + ds, 1.0 / R)
    tangent = (p2 - p) / ds
    np.testing.assert_allclose(tangent[:, :2], np.c_[np.cos(heading), np.sin(heading)], atol=1e-6)
    # tangent track: the x axis
    p0, h0 = geo.centreline(s, 0.0)
    np.testing.assert_array_equal(p0, np.c_[s, np.zeros_like(s), np.zeros_like(s)])
    assert not h0.any()


def test_cant_raises_the_outer_rail():
    cant = 0.0873
    a = 0.7175
    L = geo.track_to_world([0.0], [0.0, a, 0.0], 1.0 / 6250.0, cant)[0]
    Rr = geo.track_to_world([0.0], [0.0, -a, 0.0], 1.0 / 6250.0, cant)[0]
    assert L[2] == pytest.approx(a * math.sin(cant)) and Rr[2] == pytest.approx(-a * math.sin(cant))
    assert L[1] == pytest.approx(a * math.cos(cant))


def test_quaternion_of_the_track_frame_matches_track_to_world():
    s = np.array([0.0, 120.0, 900.0])
    kappa, cant = 1.0 / 300.0, 0.1
    q = geo.track_quaternion(s, kappa, cant)
    for v in ([1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [0.3, -2.0, 1.5]):
        v = np.tile(v, (3, 1))
        o, _ = geo.centreline(s, kappa)
        np.testing.assert_allclose(_rotate(q, v) + o, geo.track_to_world(s, v, kappa, cant), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0)


def test_body_pose_signs_follow_the_spec():
    # spec §1.1: roll raises +y, pitch positive nose down, yaw positive nose towards +y
    p = VehicleParams()
    x = np.zeros((3, dofs.N_STATE))
    x[0, dofs.index("c.phi")] = 0.1
    x[1, dofs.index("c.theta")] = 0.1
    x[2, dofs.index("c.psi")] = 0.1
    _, q = geo.body_poses("c", x, np.zeros(3), p, 0.0, 0.0)
    left = _rotate(q[:1], np.array([[0.0, 1.0, 0.0]]))[0]
    nose = _rotate(q[1:], np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    assert left[2] > 0  # roll: +y side up
    assert nose[0, 2] < 0  # pitch: nose down
    assert nose[1, 1] > 0  # yaw: nose to +y


def test_body_stations_heights_and_exaggeration():
    p = VehicleParams()
    g = p.geometry
    assert geo.body_station_m("c", p) == 0.0
    assert geo.body_station_m("t1", p) == g.l_c_m and geo.body_station_m("t2", p) == -g.l_c_m
    assert geo.body_station_m("w11", p) == pytest.approx(g.l_c_m + g.l_w_m)
    assert geo.body_station_m("w22", p) == pytest.approx(-g.l_c_m - g.l_w_m)
    x = np.zeros((1, dofs.N_STATE))
    x[0, dofs.index("w12.y")] = 0.004
    x[0, dofs.index("w12.z")] = -0.001
    tr, q = geo.body_poses("w12", x, [100.0], p, 0.0, 0.0, exaggeration=10.0)
    np.testing.assert_allclose(tr[0], [100.0 + g.l_c_m - g.l_w_m, 0.04, p.wheelset.r0_m - 0.01])
    np.testing.assert_allclose(q[0], [0, 0, 0, 1])


def test_criticality_and_colours():
    qp = np.array([0.0, 0.6, np.nan, 0.1, -0.2])
    off = np.array([-0.3, 0.2, 0.1, 0.9, -0.1])
    c = geo.criticality(qp, off)
    np.testing.assert_allclose(c, [0.0, 0.75, np.inf, 1.125, 0.0])
    rgba = geo.criticality_rgba(c)
    assert rgba[0] == 0x28AA46FF  # green
    assert rgba[1] == 0xF5C828FF  # yellow at 75 % of the limit
    assert rgba[2] == rgba[3] == 0xE11E1EFF  # red: lifted, and over the limit
    assert geo.criticality_rgba(np.array([np.nan]))[0] == 0x808080FF
    # no data (P unknown, e.g. an env's reset frame) is grey, not "lifted"
    assert np.isnan(geo.criticality(np.nan, np.nan))


def test_sampled_track_matches_the_closed_form_curve():
    R, cant = 300.0, 0.1
    s_grid = np.arange(-60.0, 1500.0, 1.0)
    sampled = geo.Track.sampled(s_grid, np.full(s_grid.size, 1 / R), np.full(s_grid.size, cant))
    exact = geo.Track.curve(R, cant)
    s = np.linspace(-50.0, 1490.0, 97)
    for a, b in zip(sampled.frames(s), exact.frames(s), strict=True):
        # between nodes positions are chords: sagitta ds^2 / (8 R) = 0.42 mm
        np.testing.assert_allclose(a, b, atol=5e-4)
    # left-hand curves: negative curvature turns towards +y
    p, _ = geo.centreline([100.0], geo.Track(-1 / R, -cant))
    assert p[0, 1] > 0


def test_sampled_track_heading_of_a_clothoid_is_exact():
    # curvature rising linearly (a transition): trapezoidal heading is exact, h = -(k' s^2 / 2)
    s = np.linspace(0.0, 120.0, 121)
    k1 = 1 / 1200.0
    track = geo.Track.sampled(s, k1 * s / 120.0, 0.09 * s / 120.0)
    q = np.array([0.0, 33.0, 60.0, 119.0])  # nodes: exact; between nodes: linear interpolation
    _, heading, cant = track.frames(q)
    np.testing.assert_allclose(heading, -0.5 * k1 / 120.0 * q**2, atol=1e-15)
    np.testing.assert_allclose(cant, 0.09 * q / 120.0, atol=1e-15)
    _, heading, _ = track.frames([33.5])
    np.testing.assert_allclose(heading, -0.5 * k1 / 120.0 * 33.5**2, atol=1e-6)
    # beyond the grid the track goes on straight and level along the end tangent
    o, h, c = track.frames([130.0])
    o_end, h_end, _ = track.frames([120.0])
    np.testing.assert_allclose(o[0, :2] - o_end[0, :2], 10.0 * np.r_[np.cos(h_end), np.sin(h_end)])
    assert h[0] == h_end[0] and c[0] == 0.0


def test_sampled_track_rejects_a_bad_grid():
    with pytest.raises(ParameterError, match="s_grid_m must be increasing"):
        geo.Track.sampled([0.0, 0.0, 1.0], 0.0, 0.0)
