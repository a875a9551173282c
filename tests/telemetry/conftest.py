"""Fixtures: one short worst-case run and its recording, made once per session."""

from __future__ import annotations

import pytest

pytest.importorskip("rerun")

import railwind  # noqa: E402
from railwind.telemetry import record_result  # noqa: E402

from ._rrd import load  # noqa: E402

# The paper's worst case (90 deg, irregularities on, nonlinear creep) for 2 s: the wind ramps in
# from 0.8 s at 300 km/h, so the recording has wind, irregularities and moving indices.
WORST_SHORT = dict(
    speed_kmh=300.0,
    wind_angle_deg=90.0,
    irregularities="low",
    creep="nonlinear",
    duration_s=2.0,
    eval_length_m=10.0,
)


@pytest.fixture(scope="session")
def worst_result():
    kw = dict(WORST_SHORT)
    return railwind.simulate(kw.pop("speed_kmh"), **kw)


@pytest.fixture(scope="session")
def worst_rrd(worst_result, tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "worst.rrd"
    record_result(worst_result, path)
    return path


@pytest.fixture(scope="session")
def worst_entities(worst_rrd):
    return load(worst_rrd)
