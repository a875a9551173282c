"""``railwind sweep | cwc | risk``: option parsing only; the work is in :mod:`railwind.analysis`.

:func:`register` is called by :mod:`railwind.cli` when this module exists. Imports of the
analyzer, pandas and matplotlib happen inside the commands so that ``railwind --help`` and
``railwind simulate`` stay fast.

Every option defaults to "not given" (None), so a ``--config`` TOML file provides the values and
flags override it; both go through the same validation (an unknown key or a bad value is an
error naming the field and the allowed values, exit status 2, before any case runs).
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

# ---------------------------------------------------------------------------------------------
# Shared options (pass-through of `railwind simulate`, engine, output)
# ---------------------------------------------------------------------------------------------

RadiusM = Annotated[float | None, typer.Option("--radius-m", help="Curve radius [m]; inf = tangent.")]
CantRad = Annotated[float | None, typer.Option("--cant-rad", help="Cant angle [rad].")]
Turbulence = Annotated[
    bool | None, typer.Option("--turbulence/--no-turbulence", help="Simiu-Scanlan turbulence.")
]
WindMode = Annotated[
    str | None, typer.Option("--wind-mode", help="paper | relative (default: from --switches).")
]
DurationS = Annotated[
    float | None, typer.Option("--duration-s", help="Simulated time [s] (default: ramps + eval length).")
]
DtS = Annotated[float | None, typer.Option("--dt-s", help="RK4 step [s].")]
Preset = Annotated[str | None, typer.Option("--preset", help="appendix2 | loaded.")]
Switches = Annotated[str | None, typer.Option("--switches", help="physical | paper.")]
AeroTable = Annotated[
    str | None, typer.Option("--aero-table", help="sin2 | bluff_box | low_yaw | CSV path.")
]
EvalLength = Annotated[float | None, typer.Option("--eval-length-m", help="Statistics window [m].")]
KickMm = Annotated[float | None, typer.Option("--kick-mm", help="Initial lateral wheelset offset [mm].")]
Config = Annotated[
    Path | None, typer.Option("--config", help="TOML file with the study's fields (flags override).")
]
Workers = Annotated[
    int | None, typer.Option("--workers", help="Local worker processes (default: all cores; 1 = serial).")
]
Scheduler = Annotated[
    str | None, typer.Option("--scheduler", help="Dask scheduler address, tcp://host:port.")
]
DaskLocal = Annotated[
    int | None, typer.Option("--dask-local", help="Start a Dask LocalCluster with N workers.")
]
Plots = Annotated[bool, typer.Option("--plots/--no-plots", help="Write the PNG figures.")]
ShowProgress = Annotated[
    bool, typer.Option("--progress/--no-progress", help="Progress bar (plain lines without a TTY).")
]


def _fail(message: str, code: int = 2) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code=code)


def _floats(name: str, text: str | None) -> list[float] | None:
    from railwind.analysis._config import parse_number_list

    return None if text is None else parse_number_list(name, text)


def _ints(name: str, text: str | None) -> list[int] | None:
    from railwind.analysis._config import parse_number_list

    return None if text is None else parse_number_list(name, text, integer=True)


def _strs(text: str | None) -> list[str] | None:
    from railwind.analysis._config import parse_str_list

    return None if text is None else parse_str_list(text)


def _sim_overrides(radius_m, cant_rad, turbulence, wind_mode, duration_s, dt_s, preset, switches,
                   aero_table, eval_length_m, kick_mm) -> dict[str, Any]:  # fmt: skip
    return dict(radius_m=radius_m, cant_rad=cant_rad, turbulence=turbulence, wind_mode=wind_mode,
                duration_s=duration_s, dt_s=dt_s, preset=preset, switches=switches,
                aero_table=aero_table, eval_length_m=eval_length_m, kick_mm=kick_mm)  # fmt: skip


def _build(cls, config: Path | None, overrides: dict[str, Any]):
    base = cls() if config is None else cls.from_toml(config)
    return base.replace(**overrides)


def _engine(workers, scheduler, dask_local):
    from railwind.analysis.engine import make_engine

    return make_engine(workers, scheduler, dask_local)


def _write_command(out: Path) -> None:
    # Written once the options are valid and the engine is up, before the first case runs.
    from railwind._io import atomic_write_bytes

    atomic_write_bytes(out / "command.txt", (shlex.join(["railwind", *sys.argv[1:]]) + "\n").encode())


def _guard(fn):
    """Run ``fn`` and turn the analyzer's input errors into exit status 2 (no traceback)."""
    from railwind.analysis.engine import MissingExtraError
    from railwind.analysis.runner import CaseFailed
    from railwind.errors import ParameterError

    try:
        return fn()
    except (ParameterError, MissingExtraError) as exc:
        _fail(str(exc))
    except CaseFailed as exc:
        _fail(str(exc), code=1)


# ---------------------------------------------------------------------------------------------
# sweep
# ---------------------------------------------------------------------------------------------


def sweep(
    speeds_kmh: Annotated[
        str | None, typer.Option(help="Speeds [km/h]: 60,80,100 or 60:300:20 (default: the paper's).")
    ] = None,
    angles_deg: Annotated[
        str | None, typer.Option(help="Wind angles [deg], 0 = no wind (default 0,30,60,90).")
    ] = None,
    wind_speed_ms: Annotated[
        str | None, typer.Option(help="Mean wind speed(s) U [m/s] (default 17.2).")
    ] = None,
    irregularities: Annotated[
        str | None, typer.Option(help="none,low,high (default none,low).")
    ] = None,
    creep: Annotated[
        str | None, typer.Option(help="linear,nonlinear,paper (default linear,nonlinear).")
    ] = None,
    seeds: Annotated[str | None, typer.Option(help="Seeds: 0,1,2 or 0:9 (default 0).")] = None,
    wind_to: Annotated[
        str | None, typer.Option(help="Wind direction(s): 1 (towards the outer rail), -1, or 1,-1.")
    ] = None,
    limit_set: Annotated[
        str | None, typer.Option(help="Verdict of the summary: paper | en14363 | en14067 | jnr.")
    ] = None,
    duration_s: DurationS = None,
    radius_m: RadiusM = None,
    cant_rad: CantRad = None,
    turbulence: Turbulence = None,
    wind_mode: WindMode = None,
    dt_s: DtS = None,
    preset: Preset = None,
    switches: Switches = None,
    aero_table: AeroTable = None,
    eval_length_m: EvalLength = None,
    kick_mm: KickMm = None,
    config: Config = None,
    out: Annotated[Path, typer.Option(help="Output folder (resumes what is already there).")] = Path(
        "out/sweep"
    ),
    workers: Workers = None,
    scheduler: Scheduler = None,
    dask_local: DaskLocal = None,
    rrd_dir: Annotated[
        Path | None, typer.Option(help="Record each computed case to a rerun .rrd file here.")
    ] = None,
    rrd_unsafe_only: Annotated[bool, typer.Option(help="Record only the unsafe cases.")] = False,
    plots: Plots = True,
    progress: ShowProgress = True,
) -> None:
    """Run the classic derailment sweep (the paper's Figures 10-14) in parallel, resumably."""

    def work():
        from railwind.analysis.grid import SweepGrid
        from railwind.analysis.sweep import check_recording_available, run_sweep
        from railwind.analysis.tables import SUMMARY_HEADERS, print_frame

        grid = _build(SweepGrid, config, dict(
            speeds_kmh=_floats("speeds_kmh", speeds_kmh), angles_deg=_floats("angles_deg", angles_deg),
            wind_speed_ms=_floats("wind_speed_ms", wind_speed_ms),
            irregularities=_strs(irregularities), creep=_strs(creep), seeds=_ints("seeds", seeds),
            wind_to=_ints("wind_to", wind_to), limit_set=limit_set,
            **_sim_overrides(radius_m, cant_rad, turbulence, wind_mode, duration_s, dt_s, preset,
                             switches, aero_table, eval_length_m, kick_mm),
        ))  # fmt: skip
        if rrd_dir is not None:
            check_recording_available()
        with _engine(workers, scheduler, dask_local) as eng:
            _write_command(out)
            res = run_sweep(grid, out, engine=eng, rrd_dir=rrd_dir, rrd_unsafe_only=rrd_unsafe_only,
                            progress=progress, plots=plots)  # fmt: skip
            engine_name = eng.describe()
        print_frame(res.summary, f"railwind sweep: verdict of limit set {grid.limit_set!r}, "
                                 "maxima over speed per curve", headers=SUMMARY_HEADERS)  # fmt: skip
        typer.echo(
            f"{res.n_cases} cases ({res.n_computed} computed, {res.n_skipped} from the store) in "
            f"{res.wall_s:.1f} s ({res.cases_per_s:.2f} cases/s) on {engine_name}"
        )
        typer.echo(f"table: {out / 'sweep.parquet'} and .csv"
                   + (f"; figures: {out / 'figures'}" if plots else ""))  # fmt: skip
        errors = res.table[res.table["outcome"] == "error"]
        if len(errors):
            typer.echo(f"warning: {len(errors)} case(s) could not be simulated (outcome 'error', "
                       f"not stored; recomputed next run), e.g. {errors['error'].iloc[0]}",
                       err=True)  # fmt: skip

    _guard(work)


# ---------------------------------------------------------------------------------------------
# cwc
# ---------------------------------------------------------------------------------------------


def cwc(
    speeds_kmh: Annotated[
        str | None, typer.Option(help="Vehicle speeds [km/h] (default 60:300:40).")
    ] = None,
    angles_deg: Annotated[str | None, typer.Option(help="Wind angles [deg] (default 90,60,30).")] = None,
    scenario: Annotated[
        str | None, typer.Option(help="steady (5 s ramp) | step (1.5 s ramp) | turbulent | gust.")
    ] = None,
    criterion: Annotated[
        str | None, typer.Option(help="Limit set: en14067 (default) | paper | en14363 | jnr.")
    ] = None,
    wind_to: Annotated[str | None, typer.Option(help="Directions (default 1,-1; worse reported).")] = None,
    irregularities: Annotated[str | None, typer.Option(help="none (default) | low | high.")] = None,
    creep: Annotated[str | None, typer.Option(help="nonlinear (default) | linear | paper.")] = None,
    seeds: Annotated[str | None, typer.Option(help="Seeds (default 0).")] = None,
    u_max_ms: Annotated[float | None, typer.Option(help="Upper end of the bracket [m/s] (60).")] = None,
    tol_ms: Annotated[float | None, typer.Option(help="Final bracket width [m/s] (0.25).")] = None,
    ramp_s: Annotated[float | None, typer.Option(help="Ramp of the steady wind [s] (5).")] = None,
    gust_peak_factor: Annotated[
        float | None, typer.Option(help="Gust peak factor g (default: Davenport).")
    ] = None,
    gust_time_constant_s: Annotated[
        float | None, typer.Option(help="Gust time constant [s] (default: T_u).")
    ] = None,
    duration_s: DurationS = None,
    radius_m: RadiusM = None,
    cant_rad: CantRad = None,
    wind_mode: WindMode = None,
    dt_s: DtS = None,
    preset: Preset = None,
    switches: Switches = None,
    aero_table: AeroTable = None,
    eval_length_m: EvalLength = None,
    kick_mm: KickMm = None,
    config: Config = None,
    out: Annotated[Path, typer.Option(help="Output folder (resumable).")] = Path("out/cwc"),
    workers: Workers = None,
    scheduler: Scheduler = None,
    dask_local: DaskLocal = None,
    plots: Plots = True,
    progress: ShowProgress = True,
) -> None:
    """Characteristic wind curves: critical mean wind speed per vehicle speed and angle."""

    def work():
        from railwind.analysis.cwc import CWCConfig, run_cwc
        from railwind.analysis.tables import print_frame

        cfg = _build(CWCConfig, config, dict(
            speeds_kmh=_floats("speeds_kmh", speeds_kmh), angles_deg=_floats("angles_deg", angles_deg),
            scenario=scenario, criterion=criterion, wind_to=_ints("wind_to", wind_to),
            irregularities=irregularities, creep=creep, seeds=_ints("seeds", seeds),
            u_max_ms=u_max_ms, tol_ms=tol_ms, ramp_s=ramp_s, gust_peak_factor=gust_peak_factor,
            gust_time_constant_s=gust_time_constant_s,
            **_sim_overrides(radius_m, cant_rad, None, wind_mode, duration_s, dt_s, preset,
                             switches, aero_table, eval_length_m, kick_mm),
        ))  # fmt: skip
        with _engine(workers, scheduler, dask_local) as eng:
            _write_command(out)
            res = run_cwc(cfg, out, engine=eng, progress=progress, plots=plots)
        cols = ["speed_kmh", "wind_angle_deg", "u_crit_ms", "worse_wind_to", "status"]
        print_frame(res.summary[cols], f"railwind cwc: {cfg.scenario} wind, criterion {cfg.criterion}",
                    float_fmt="{:.2f}")  # fmt: skip
        typer.echo(f"{res.n_evaluations} evaluations ({res.n_computed} computed) in {res.wall_s:.1f} s; "
                   f"balance speed {res.balance_speed_kmh:.1f} km/h")  # fmt: skip
        typer.echo(f"curves: {out / 'cwc_summary.csv'}; per direction: {out / 'cwc.csv'}")

    _guard(work)


# ---------------------------------------------------------------------------------------------
# risk
# ---------------------------------------------------------------------------------------------


def risk(
    speed_kmh: Annotated[float | None, typer.Option(help="Vehicle speed [km/h] (120).")] = None,
    wind_speed_ms: Annotated[float | None, typer.Option(help="Mean wind speed U [m/s] (10).")] = None,
    wind_angle_deg: Annotated[float | None, typer.Option(help="Wind angle [deg] (90).")] = None,
    irregularities: Annotated[str | None, typer.Option(help="none | low (default) | high.")] = None,
    creep: Annotated[str | None, typer.Option(help="nonlinear (default) | linear | paper.")] = None,
    wind_to: Annotated[str | None, typer.Option(help="Directions (default 1,-1; worse reported).")] = None,
    n_samples: Annotated[
        int | None, typer.Option("--n-samples", "-n", help="Number of seeds N (100).")
    ] = None,
    base_seed: Annotated[int | None, typer.Option(help="Root seed of the sample seeds (0).")] = None,
    duration_s: DurationS = None,
    radius_m: RadiusM = None,
    cant_rad: CantRad = None,
    turbulence: Turbulence = None,
    wind_mode: WindMode = None,
    dt_s: DtS = None,
    preset: Preset = None,
    switches: Switches = None,
    aero_table: AeroTable = None,
    eval_length_m: EvalLength = None,
    kick_mm: KickMm = None,
    config: Config = None,
    out: Annotated[Path, typer.Option(help="Output folder (resumable).")] = Path("out/risk"),
    workers: Workers = None,
    scheduler: Scheduler = None,
    dask_local: DaskLocal = None,
    plots: Plots = True,
    progress: ShowProgress = True,
) -> None:
    """Monte Carlo exceedance probabilities at an operating point (Wilson 95 % intervals)."""

    def work():
        from railwind.analysis.risk import RiskConfig, run_risk
        from railwind.analysis.tables import print_frame

        cfg = _build(RiskConfig, config, dict(
            speed_kmh=speed_kmh, wind_speed_ms=wind_speed_ms, wind_angle_deg=wind_angle_deg,
            irregularities=irregularities, creep=creep, wind_to=_ints("wind_to", wind_to),
            n_samples=n_samples, base_seed=base_seed,
            **_sim_overrides(radius_m, cant_rad, turbulence, wind_mode, duration_s, dt_s, preset,
                             switches, aero_table, eval_length_m, kick_mm),
        ))  # fmt: skip
        with _engine(workers, scheduler, dask_local) as eng:
            _write_command(out)
            res = run_risk(cfg, out, engine=eng, progress=progress, plots=plots)
        e = res.estimates
        shown = e[e["wind_to"] == "worse"][["quantity", "k", "n", "p", "lo", "hi", "worse_wind_to",
                                            "errors"]]  # fmt: skip
        print_frame(shown, f"railwind risk: P(exceedance), worse of wind_to {list(cfg.wind_to)}")
        typer.echo(f"{len(res.samples)} runs ({res.n_computed} computed) in {res.wall_s:.1f} s; "
                   f"estimates: {out / 'risk.csv'}")  # fmt: skip

    _guard(work)


def register(app: typer.Typer) -> None:
    """Add ``sweep``, ``cwc`` and ``risk`` to the ``railwind`` command line."""
    app.command()(sweep)
    app.command()(cwc)
    app.command()(risk)
    __import__("railwind.analysis.stress_cli", fromlist=["register"]).register(app)
