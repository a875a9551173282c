"""railwind.options: one RunOptions from which simulate, the analyzer's cases and configs and the
command lines are built; stable store keys; the keyword convention; steady-wind settled values."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import ClassVar

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import railwind
from railwind import options
from railwind.errors import ParameterError
from railwind.options import RunOptions

DOCS = Path(__file__).resolve().parents[1] / "docs"

#: code_fingerprint() of the commit that computed docs/sweep-default (32d4431): the fingerprint
#: changes with any model source, so the case part of the key is checked under this one.
DOCS_SWEEP_FINGERPRINT = "b558e212951f7c66"


def test_every_field_has_a_spec_and_its_default_validates():
    for f in dataclasses.fields(RunOptions):
        s = options.spec(f.name)
        assert s.doc and s.doc.endswith(".")
        assert options.check_option(f.name, f.default) == f.default
    with pytest.raises(dataclasses.FrozenInstanceError):
        RunOptions().speed_kmh = 3.0
    assert set(options.axis_fields()) | set(options.passthrough_fields()) == set(options.option_names())


def test_analyzer_records_are_built_from_run_options():
    from railwind.analysis import Case, CWCConfig, RiskConfig, SweepGrid
    from railwind.analysis._config import SimOptions

    names = options.option_names()
    assert tuple(f.name for f in dataclasses.fields(Case))[: len(names)] == names
    assert tuple(f.name for f in dataclasses.fields(SimOptions)) == options.passthrough_fields()
    for cls in (SweepGrid, CWCConfig, RiskConfig):
        assert set(options.passthrough_fields()) <= set(cls.field_names())
    # the same ranges everywhere: a value RunOptions rejects is rejected by every record
    with pytest.raises(ParameterError, match=r"kick_mm=12(\.0)? is outside the allowed range \[-9, 9\] mm"):
        SweepGrid(kick_mm=12.0)
    with pytest.raises(ParameterError, match=r"speeds_kmh\[0\]=2000(\.0)? is outside .*\[3.6, 1000\] km/h"):
        SweepGrid(speeds_kmh=(2000,))
    with pytest.raises(
        ParameterError, match=r"wind_ramp_s=0(\.0)? is outside the allowed range \(0, 120\] s"
    ):
        Case(100.0, 90.0, 17.2, "none", None, 0, wind_ramp_s=0.0)


def test_key_of_the_default_cases_is_unchanged(monkeypatch):
    # The 208 cases of the default sweep have the keys stored in docs/sweep-default, computed
    # before RunOptions existed: under that code fingerprint the case part of the key is the same.
    import railwind.analysis.case as case_mod
    from railwind.analysis import SweepGrid

    table = pd.read_csv(DOCS / "sweep-default" / "sweep.csv")
    monkeypatch.setattr(case_mod, "code_fingerprint", lambda: DOCS_SWEEP_FINGERPRINT)
    keys = [c.key() for c in SweepGrid().cases()]
    assert keys == table["case_key"].tolist()


def test_new_option_at_its_default_leaves_the_key_alone():
    from railwind.analysis import Case

    base = Case(100.0, 90.0, 17.2, "none", "linear", 0)
    assert "wind_ramp_s" not in base.key_dict()
    assert base.replace(wind_ramp_s=1.5).key() == base.key()
    assert base.replace(wind_ramp_s=5.0).key() != base.key()
    assert Case.from_dict(json.loads(json.dumps(base.to_dict()))) == base


@pytest.mark.parametrize(
    "typo, closest",
    [("speed_kmhh", "speed_kmh"), ("wind_rampp_s", "wind_ramp_s"), ("record_evry", "record_every")],
)
def test_simulate_unknown_keyword_is_a_type_error_with_the_closest(typo, closest):
    with pytest.raises(
        TypeError, match=rf"got an unexpected keyword argument '{typo}'; did you mean '{closest}'"
    ):
        railwind.simulate(**{typo: 1})


def test_analyzer_functions_reject_unknown_keywords(tmp_path):
    from railwind.analysis import (
        Case,
        CWCConfig,
        RiskConfig,
        SweepGrid,
        run_case,
        run_cwc,
        run_risk,
        run_sweep,
    )

    calls = [
        (run_case, (Case(),), "rrd_pth", "rrd_path"),
        (run_sweep, (SweepGrid(), tmp_path), "worker", "workers"),
        (run_cwc, (CWCConfig(), tmp_path), "plot", "plots"),
        (run_risk, (RiskConfig(), tmp_path), "progres", "progress"),
    ]
    for fn, args, typo, closest in calls:
        with pytest.raises(
            TypeError,
            match=rf"{fn.__name__}\(\) got an unexpected keyword argument '{typo}'; "
            rf"did you mean '{closest}'",
        ):
            fn(*args, **{typo: 1})
    assert not any(tmp_path.iterdir())  # nothing ran


def test_bad_values_stay_parameter_errors():
    with pytest.raises(ParameterError, match=r"wind_ramp_s=-1(\.0)? is outside the allowed range"):
        railwind.simulate(wind_ramp_s=-1.0)
    with pytest.raises(
        ParameterError, match=r"radius_m=50(\.0)? is outside the allowed range \[100, inf\] m"
    ):
        RunOptions(radius_m=50.0)
    assert math.isinf(RunOptions(radius_m=math.inf).radius_m)


def test_parse_assignments():
    got = options.parse_assignments(["radius_m=inf", "creep=none", "wind_to=-1", "turbulence=false"])
    assert got == {"radius_m": math.inf, "creep": None, "wind_to": -1, "turbulence": False}
    with pytest.raises(TypeError, match="did you mean 'kick_mm'"):
        options.parse_assignments(["kick_m=1"])
    with pytest.raises(ParameterError, match="turbulence='maybe' is not allowed; true | false"):
        options.parse_assignments(["turbulence=maybe"])


def test_settled_value_is_the_quasi_static_equilibrium():
    """Issue 9: at 100 km/h, 17.2 m/s at 60 deg, no turbulence, no irregularities the maximum
    offload (0.556) holds the ringing after the 1.5 s wind ramp; the settled value (0.3425) is the
    quasi-static equilibrium under the mean wind, solved independently by
    ``Simulator.equilibrium(calm=False)`` (scipy root finding on q_ddot = 0), to 4 digits."""
    from railwind.physics.aero import load_aero_table
    from railwind.physics.equations import W_P
    from railwind.physics.params import preset, switch_preset
    from railwind.physics.simulator import Simulator, WindInput, flat_profile

    kw = dict(
        wind_speed_ms=17.2, wind_angle_deg=60.0, turbulence=False, irregularities="none", eval_length_m=300.0
    )
    s = railwind.simulate(100.0, **kw).summary
    p, sw = preset("appendix2"), switch_preset("physical")
    sim = Simulator(p, sw, sw.default_dt_s, flat_profile(), load_aero_table("sin2"))
    sim.wind = WindInput.steady(17.2, 60.0)
    v, kappa, cant = 100.0 / 3.6, 1.0 / 6250.0, 0.0873
    sim.x = sim.equilibrium(v, kappa, cant, calm=False)
    sim.derivative(0.0, sim.x, v, kappa, cant, calm=False)
    offload = 1.0 - sim.wheel_forces()[W_P] / p.static_wheel_load_N
    assert s["settled_offload_factor"] == pytest.approx(offload.max(), abs=5e-5)
    assert s["settled_offload_factor_wheel"] == railwind.physics.dofs.WHEEL_NAMES[int(np.argmax(offload))]
    assert s["max_offload_factor"] > s["settled_offload_factor"] + 0.15  # the ramp's overshoot
    # a longer ramp (the new option) brings the maximum down to the settled value
    slow = railwind.simulate(100.0, wind_ramp_s=5.0, **kw).summary
    assert slow["max_offload_factor"] - slow["settled_offload_factor"] < 0.01
    assert slow["settled_offload_factor"] == pytest.approx(offload.max(), abs=5e-5)
    assert slow["window_s"][0] == pytest.approx(s["window_s"][0] + 3.5, abs=1e-9)


def test_cli_flags_are_generated_from_run_options():
    from railwind.cli import app

    runner = CliRunner()
    text = runner.invoke(app, ["simulate", "--help"], terminal_width=200).output
    for name in options.option_names():
        assert "--" + name.replace("_", "-") in text, name
    for cmd in ("sweep", "risk"):
        text = runner.invoke(app, [cmd, "--help"], terminal_width=200).output
        for name in options.passthrough_fields():
            assert "--" + name.replace("_", "-") in text, (cmd, name)
    out = runner.invoke(app, ["simulate", "--set", "kick_m=1"])
    assert out.exit_code == 2 and "did you mean 'kick_mm'" in out.output


def test_cli_set_and_flags_reach_simulate(monkeypatch):
    from railwind import cli, simulation

    seen = {}

    def fake(**kw):
        seen.update(kw)
        raise ParameterError("stop here")

    monkeypatch.setattr(simulation, "simulate", fake)
    res = CliRunner().invoke(
        cli.app,
        [
            "simulate",
            "--speed-kmh",
            "90",
            "--set",
            "wind_ramp_s=4",
            "--no-turbulence",
            "--set",
            "creep=linear",
        ],
    )
    assert res.exit_code == 2 and "stop here" in res.output
    assert seen == dict(
        speed_kmh=90.0, wind_ramp_s=4.0, turbulence=False, creep="linear", on_divergence="report"
    )


def test_store_says_why_its_cases_are_not_reused(tmp_path):
    from railwind.analysis import Case, ResultStore

    store = ResultStore(tmp_path)
    old = Case(100.0, 90.0, 17.2, "none", "linear", 0)
    other = Case(120.0, 90.0, 17.2, "none", "linear", 0)
    assert store.explain_misses([old]) is None  # empty store
    # the same case stored by older code: another key, and the store says which code made it
    store.put(
        {"key": "0123456789abcdef", "case": old.to_dict(), "row": {}, "meta": {"code": "feedfacecafebeef"}}
    )
    note = store.explain_misses([old, other])
    assert note.startswith("1 of the 2 cases to compute are in") and "model code feedfacecafebeef" in note
    assert store.explain_misses([other]) is None  # nothing stored matches a new case


def test_a_sweep_axis_is_one_field_and_one_entry():
    # docs/architecture.md (d): a radius axis, written as a subclass here
    from railwind.analysis import SweepGrid

    @dataclasses.dataclass(frozen=True)
    class RadiusGrid(SweepGrid):
        radii_m: tuple[float, ...] = (6250.0, 2000.0)
        AXES: ClassVar[dict[str, str]] = {"radii_m": "radius_m", **SweepGrid.AXES}
        LIST_FIELDS: ClassVar[tuple[str, ...]] = tuple(AXES)

    grid = RadiusGrid(speeds_kmh=(100.0,), angles_deg=(90.0,), irregularities=("none",), creep=("linear",))
    assert [c.radius_m for c in grid.cases()] == [6250.0, 2000.0]
    assert "radius_m" in grid.curve_columns()
    with pytest.raises(
        ParameterError, match=r"radii_m\[0\]=50(\.0)? is outside the allowed range \[100, inf\] m"
    ):
        RadiusGrid(radii_m=(50.0,))
    assert grid.to_dict()["radii_m"] == [6250.0, 2000.0]  # written to grid.toml like the other axes


def test_docs_options_table_is_current():
    text = (DOCS / "analysis.md").read_text(encoding="utf-8")
    table = text.split("<!-- options-table -->\n", 1)[1].split("\n<!-- /options-table -->", 1)[0]
    assert table == options.options_table(), "regenerate with railwind.options.options_table()"


def test_options_import_without_gymnasium():
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['gymnasium'] = None\n"
        "import railwind.options, railwind.cli_options\n"
        "print(railwind.options.RunOptions(speed_kmh=90).speed_kmh)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "90.0"
