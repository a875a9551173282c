"""The ``railwind`` command line. Each command only parses options and calls the Python API."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import typer

from railwind.cli_options import add_run_options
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
@add_run_options()
def simulate(
    run_options: dict,
    out: Annotated[Path | None, typer.Option(help="Write time histories (.parquet or .csv).")] = None,
    plot: Annotated[Path | None, typer.Option(help="Write a PNG of the indices.")] = None,
    plot_wheels: Annotated[
        bool, typer.Option(help="Draw every wheel in the plot, not only the envelope.")
    ] = False,
    rrd: Annotated[Path | None, typer.Option(help="Write a rerun recording (.rrd).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    gust: Annotated[
        list[str] | None,
        typer.Option(
            help=(
                "A Chinese-hat gust on the run's wind (the seed's turbulence, or the steady mean"
                " wind with --no-turbulence), as railwind stress prints it; repeatable."
            ),
        ),
    ] = None,
    turbulence_index: Annotated[int, typer.Option(help="With --gust: alternative turbulence k.")] = 0,
) -> None:
    """Simulate one constant-speed run and print its derailment indices."""
    from railwind.simulation import simulate as run

    try:
        extra = {}
        if gust:  # railwind.analysis.stress.gust_wind_series: the path of the stress analysis
            from railwind.analysis.stress import gust_wind_series, gusts_from_specs
            from railwind.options import build

            o = build(None, run_options)
            extra["wind_series"] = gust_wind_series(
                gusts_from_specs(gust),
                wind_speed_ms=o.wind_speed_ms,
                wind_angle_deg=o.wind_angle_deg,
                speed_kmh=o.speed_kmh,
                seed=o.seed,
                turbulence=o.turbulence,
                turbulence_index=turbulence_index,
            )
        result = run(**run_options, on_divergence="report", **extra)
    except ParameterError as exc:
        fail(str(exc))
    except SimulationDiverged as exc:
        fail(f"simulation diverged: {exc}")
    if out is not None:
        result.save(str(out))
    if plot is not None:
        from railwind.plots import plot_indices

        plot_indices(result, plot, per_wheel=plot_wheels)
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
    t.add_column("settled", justify="right")
    t.add_column("limit", justify="right")

    def fmt(v):
        return "-" if v is None else f"{v:.3f}"

    rows = (
        ("derailment quotient Q/P", "derailment_quotient"),
        ("offload factor dP/Ps", "offload_factor"),
        ("overturn factor D", "overturn_factor"),
    )
    for label, name in rows:
        key = f"max_{name}"
        where = s.get(f"{key}_wheel") or ""
        when = s.get(f"{key}_time_s")
        at = f"{where} {'' if when is None else f'{when:.2f} s'}"
        settled = s.get(f"settled_{name}")
        settled_at = f"{fmt(settled)} {s.get(f'settled_{name}_wheel') or ''}".rstrip()
        t.add_row(label, fmt(s.get(key)), at, settled_at, f"{s['limit']:g}")
    Console().print(t)
    if s.get("settle_window_s"):
        lo, hi = s["settle_window_s"]
        note = "the maxima also hold the response to the wind ramp"
        typer.echo(f"settled: mean over {lo:.2f}-{hi:.2f} s, the end of the window; {note}")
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
