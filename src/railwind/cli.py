"""The ``railwind`` command line. Each command only parses options and calls the Python API."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer

from railwind.errors import ParameterError, SimulationDiverged

app = typer.Typer(
    help="railwind: railway running safety under cross-wind (31-DOF freight wagon).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts carry units in brackets, e.g. [km/h]
)


def fail(message: str) -> None:
    """Print a clear error and exit with status 2 (bad input), no traceback."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code=2)


@app.command()
def simulate(
    speed_kmh: Annotated[float, typer.Option(help="Vehicle speed [km/h].")] = 120.0,
    radius_m: Annotated[float, typer.Option(help="Curve radius [m]; inf = tangent.")] = 6250.0,
    cant_rad: Annotated[float, typer.Option(help="Cant angle [rad].")] = 0.0873,
    wind_speed_ms: Annotated[float, typer.Option(help="Mean wind speed [m/s]; 0 = no wind.")] = 17.2,
    wind_angle_deg: Annotated[
        float, typer.Option(help="Angle between travel and where the wind blows to [deg].")
    ] = 90.0,
    turbulence: Annotated[bool, typer.Option(help="Simiu-Scanlan turbulence.")] = True,
    wind_mode: Annotated[
        str | None, typer.Option(help="paper | relative (default: from --switches).")
    ] = None,
    wind_to: Annotated[
        int | None, typer.Option(help="+1 towards the outer rail, -1 the other way.")
    ] = None,
    irregularities: Annotated[str, typer.Option(help="none | low | high (ORE B176).")] = "low",
    creep: Annotated[
        str | None, typer.Option(help="linear | nonlinear | paper (default: from --switches).")
    ] = None,
    duration_s: Annotated[
        float | None, typer.Option(help="Simulated time [s] (default: ramps + 1000 m).")
    ] = None,
    dt_s: Annotated[float | None, typer.Option(help="RK4 step [s].")] = None,
    seed: Annotated[int, typer.Option(help="Seed of irregularities and turbulence.")] = 0,
    preset: Annotated[str, typer.Option(help="appendix2 | loaded.")] = "appendix2",
    switches: Annotated[str, typer.Option(help="physical | paper.")] = "physical",
    eval_length_m: Annotated[float, typer.Option(help="Statistics window length [m].")] = 1000.0,
    kick_mm: Annotated[float, typer.Option(help="Initial lateral wheelset offset [mm].")] = 0.0,
    aero_table: Annotated[str, typer.Option(help="sin2 | bluff_box | low_yaw | CSV path.")] = "sin2",
    out: Annotated[
        Path | None, typer.Option(help="Write time histories (.parquet or .csv).")
    ] = None,
    plot: Annotated[Path | None, typer.Option(help="Write a PNG of the indices.")] = None,
    rrd: Annotated[Path | None, typer.Option(help="Write a rerun recording (.rrd).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    gust: Annotated[list[str] | None, typer.Option(
        help="A Chinese-hat gust on the seed's turbulence (as railwind stress prints it); repeatable.",
    )] = None,
    turbulence_index: Annotated[int, typer.Option(help="With --gust: alternative turbulence k.")] = 0,
) -> None:
    """Simulate one constant-speed run and print its derailment indices."""
    from railwind.simulation import simulate as run

    try:
        wind_series = None
        if gust:  # railwind.analysis.stress.gust_wind_series: the path of the stress analysis
            from railwind.analysis.stress import gust_wind_series, gusts_from_specs

            wind_series = gust_wind_series(
                gusts_from_specs(gust), wind_speed_ms=wind_speed_ms, wind_angle_deg=wind_angle_deg,
                speed_kmh=speed_kmh, seed=seed, turbulence=turbulence, turbulence_index=turbulence_index)
        result = run(
            speed_kmh, radius_m=radius_m, cant_rad=cant_rad, wind_speed_ms=wind_speed_ms,
            wind_angle_deg=wind_angle_deg, turbulence=turbulence, wind_mode=wind_mode,
            wind_to=wind_to, irregularities=irregularities, creep=creep, duration_s=duration_s,
            dt_s=dt_s, seed=seed, preset_name=preset, switches=switches,
            eval_length_m=eval_length_m, kick_mm=kick_mm, aero_table=aero_table,
            on_divergence="report", wind_series=wind_series,
        )  # fmt: skip
    except ParameterError as exc:
        fail(str(exc))
    except SimulationDiverged as exc:
        fail(f"simulation diverged: {exc}")
    if out is not None:
        result.save(str(out))
    if plot is not None:
        from railwind.plots import plot_indices

        plot_indices(result, plot)
    if rrd is not None:
        from railwind.telemetry import record_result

        record_result(result, rrd)
    if as_json:
        typer.echo(json.dumps(_jsonable(result.summary), sort_keys=True))
    else:
        _print_summary(result.summary)
        for label, path in (("time histories", out), ("plot", plot), ("recording", rrd)):
            if path is not None:
                typer.echo(f"{label}: {path}")


def _jsonable(d: dict) -> dict:
    def conv(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        return v

    return conv(d)


def _print_summary(s: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title="railwind simulate", show_header=True)
    t.add_column("index")
    t.add_column("max", justify="right")
    t.add_column("where / when")
    t.add_column("limit", justify="right")

    def fmt(v):
        return "-" if v is None else f"{v:.3f}"

    rows = (
        ("derailment quotient Q/P", "max_derailment_quotient"),
        ("offload factor dP/Ps", "max_offload_factor"),
        ("overturn factor D", "max_overturn_factor"),
    )
    for label, key in rows:
        where = s.get(f"{key}_wheel") or s.get(f"{key}_wheelset") or ""
        when = s.get(f"{key}_time_s")
        t.add_row(label, fmt(s.get(key)), f"{where} {'' if when is None else f'{when:.2f} s'}",
                  "0.8")  # fmt: skip
    Console().print(t)
    typer.echo(
        f"outcome: {s['outcome']}  safe: {s['safe']}  window: {s['window_s'][0]:.2f}-"
        f"{s['window_s'][1]:.2f} s  dt: {s['dt_s']} s  steps: {s['steps']}  "
        f"contact: {s.get('contact')}"
    )


@app.command()
def stability(
    preset: Annotated[str, typer.Option(help="appendix2 | loaded.")] = "appendix2",
    low_ms: Annotated[float, typer.Option(help="Lower bracket [m/s].")] = 5.0,
    high_ms: Annotated[float, typer.Option(help="Upper bracket [m/s].")] = 150.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Linear critical (hunting) speed on tangent track (eigenvalues of the Jacobian)."""
    from railwind.physics.params import preset as get_preset
    from railwind.physics.stability import critical_speed

    try:
        cs = critical_speed(get_preset(preset), low_ms=low_ms, high_ms=high_ms)
    except ParameterError as exc:
        fail(str(exc))
    out = {
        "critical_speed_ms": cs.critical_speed_ms,
        "critical_speed_kmh": cs.critical_speed_kmh,
        "hunting_frequency_hz": cs.hunting_frequency_hz,
        "hunting_wavelength_m": cs.hunting_wavelength_m,
        "preset": preset,
    }
    if as_json:
        typer.echo(json.dumps(out, sort_keys=True))
    else:
        typer.echo(
            f"critical speed {cs.critical_speed_kmh:.1f} km/h ({cs.critical_speed_ms:.2f} m/s), "
            f"hunting frequency {cs.hunting_frequency_hz:.3f} Hz, "
            f"wavelength {cs.hunting_wavelength_m:.2f} m"
        )


def _register_optional_commands() -> None:
    # The analyzer adds its own commands (sweep, cwc, risk) when it is present.
    import importlib.util

    if importlib.util.find_spec("railwind.analysis") is None:
        return
    if importlib.util.find_spec("railwind.analysis.cli") is None:
        return
    from railwind.analysis.cli import register

    register(app)


_register_optional_commands()


def main() -> None:  # pragma: no cover - console entry point
    app()
