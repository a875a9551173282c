"""``railwind simulate --rrd``: the CLI calls record_result and the file reads back."""

from __future__ import annotations

from typer.testing import CliRunner

from railwind.cli import app

from ._rrd import load


def test_simulate_writes_a_recording(tmp_path):
    out = tmp_path / "worst.rrd"
    args = [
        "simulate",
        "--speed-kmh",
        "300",
        "--wind-angle-deg",
        "90",
        "--irregularities",
        "low",
        "--creep",
        "nonlinear",
        "--duration-s",
        "1",
        "--eval-length-m",
        "10",
        "--rrd",
        str(out),
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert f"recording: {out}" in res.output
    e = load(out)
    assert e["dofs/c.phi"].seconds()[-1] == 1.0
    assert "vehicle/wheelset/w22/wheel/R" in e
