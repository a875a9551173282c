"""``railwind sweep | cwc | risk``: option parsing only; the work is in :mod:`railwind.analysis`.

:func:`register` is called by :mod:`railwind.cli` when this module exists. Imports of the
analyzer, pandas and matplotlib happen inside the commands so that ``railwind --help`` and
``railwind simulate`` stay fast.

Every option defaults to "not given" (None), so a ``--config`` TOML file provides the values and
flags override it; both go through the same validation (an unknown key or a bad value is an
error naming the field and the allowed values, exit status 2, before any case runs).
"""

from __future__ import annotations

import inspect
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer

from railwind.cli_options import add_parameters, add_run_options, help_text
from railwind.criteria import LIMIT_SETS
from railwind.options import passthrough_fields

# The pass-through options of every study (radius, cant, dt, preset, ...) are generated from
# railwind.options.RunOptions by add_run_options; only the axes and the study's own settings are
# written out here.

#: cwc's default statistics window differs from simulate's.
CWC_HELP = {"eval_length_m": help_text("eval_length_m", show_default=False) + " Default: 500."}
#: The registered limit sets, for the help of --limit-set and --criterion.
_LIMIT_SET_NAMES = " | ".join(LIMIT_SETS)

# ---------------------------------------------------------------------------------------------
# Shared flags (config, output, engine)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Study:
    """The flags every study shares: config file, output folder, engine, figures, progress."""

    config: Path | None
    out: Path
    workers: int | None
    scheduler: str | None
    dask_local: int | None
    plots: bool
    progress: bool
    batch_size: int | None = None

    def run(self, cls: type, overrides: dict[str, Any], run: Any, **run_kwargs: Any) -> tuple[Any, Any, str]:
        """Build the study's config (``--config`` file, then the flags), then run it on the
        engine the flags ask for; returns (config, result, engine description)."""
        cfg = _build(cls, self.config, overrides)
        if self.batch_size is not None:
            from railwind.analysis.batch import check_batch_size

            run_kwargs["batch_size"] = check_batch_size(self.batch_size)  # before any output
        with _engine(self.workers, self.scheduler, self.dask_local) as eng:
            _write_command(self.out)
            res = run(cfg, self.out, engine=eng, progress=self.progress, plots=self.plots, **run_kwargs)
            return cfg, res, eng.describe()


#: Help of ``--batch-size`` (sweep and risk).
BATCH_HELP = (
    "Cases of the same length per batched-kernel task (default 32, two kernel blocks; the same rows). "
    "1: each case on its own through the scalar kernel (the per-case path)."
)


def study_options(
    out_default: str, out_help: str = "Output folder (resumable).", *, batch: bool = False
) -> Any:
    """Decorator: add the shared flags to a study command, which receives them as ``study``
    (``batch``: also ``--batch-size``)."""
    kw = inspect.Parameter.KEYWORD_ONLY
    flags = {
        "config": (None, Path | None, ("--config",), "TOML file with the study's fields (flags override)."),
        "out": (Path(out_default), Path, ("--out",), out_help),
        "workers": (None, int | None, ("--workers",), "Local worker processes (default: all cores)."),
        "scheduler": (None, str | None, ("--scheduler",), "Dask scheduler address, tcp://host:port."),
        "dask_local": (None, int | None, ("--dask-local",), "Start a Dask LocalCluster with N workers."),
        "plots": (True, bool, ("--plots/--no-plots",), "Write the PNG figures."),
        "progress": (True, bool, ("--progress/--no-progress",), "Progress bar (plain lines without a TTY)."),
    }
    if batch:
        flags["batch_size"] = (None, int | None, ("--batch-size",), BATCH_HELP)
    params = [
        inspect.Parameter(name, kw, default=d, annotation=Annotated[t, typer.Option(*decl, help=h)])
        for name, (d, t, decl, h) in flags.items()
    ]
    return add_parameters(params, lambda taken: Study(**taken), "study")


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


@add_run_options(passthrough_fields())
@study_options("out/sweep", "Output folder (resumes what is already there).", batch=True)
def sweep(
    study: Study,
    run_options: dict,
    speeds_kmh: Annotated[
        str | None, typer.Option(help="Speeds [km/h]: 60,80,100 or 60:300:20 (default: the paper's).")
    ] = None,
    angles_deg: Annotated[
        str | None, typer.Option(help="Wind angles [deg], 0 = no wind (default 0,30,60,90).")
    ] = None,
    wind_speed_ms: Annotated[
        str | None, typer.Option(help="Mean wind speed(s) U [m/s] (default 17.2).")
    ] = None,
    irregularities: Annotated[str | None, typer.Option(help="none,low,high (default none,low).")] = None,
    creep: Annotated[
        str | None, typer.Option(help="linear,nonlinear,paper (default linear,nonlinear).")
    ] = None,
    seeds: Annotated[str | None, typer.Option(help="Seeds: 0,1,2 or 0:9 (default 0).")] = None,
    wind_to: Annotated[
        str | None, typer.Option(help="Wind direction(s): 1 (towards the outer rail), -1, or 1,-1.")
    ] = None,
    limit_set: Annotated[
        str | None, typer.Option(help=f"Verdict of the summary: {_LIMIT_SET_NAMES}.")
    ] = None,
    rrd_dir: Annotated[
        Path | None, typer.Option(help="Record each computed case to a rerun .rrd file here.")
    ] = None,
    rrd_unsafe_only: Annotated[bool, typer.Option(help="Record only the unsafe cases.")] = False,
) -> None:
    """Run the classic derailment sweep (the paper's Figures 10-14) in parallel, resumably."""

    def work():
        from railwind.analysis.grid import SweepGrid
        from railwind.analysis.sweep import check_recording_available, run_sweep
        from railwind.analysis.tables import SUMMARY_HEADERS, print_frame

        if rrd_dir is not None:
            check_recording_available()
        axes = dict(
            speeds_kmh=_floats("speeds_kmh", speeds_kmh),
            angles_deg=_floats("angles_deg", angles_deg),
            wind_speed_ms=_floats("wind_speed_ms", wind_speed_ms),
            irregularities=_strs(irregularities),
            creep=_strs(creep),
            seeds=_ints("seeds", seeds),
            wind_to=_ints("wind_to", wind_to),
        )
        grid, res, engine_name = study.run(
            SweepGrid,
            {**axes, "limit_set": limit_set, **run_options},
            run_sweep,
            rrd_dir=rrd_dir,
            rrd_unsafe_only=rrd_unsafe_only,
        )
        out = study.out
        print_frame(
            res.summary,
            f"railwind sweep: verdict of limit set {grid.limit_set!r}, maxima over speed per curve",
            headers=SUMMARY_HEADERS,
        )
        typer.echo(
            f"{res.n_cases} cases ({res.n_computed} computed, {res.n_skipped} from the store) in "
            f"{res.wall_s:.1f} s ({res.cases_per_s:.2f} cases/s) on {engine_name}"
        )
        typer.echo(
            f"table: {out / 'sweep.parquet'} and .csv"
            + (f"; figures: {out / 'figures'}" if study.plots else "")
        )
        errors = res.table[res.table["outcome"] == "error"]
        if len(errors):
            typer.echo(
                f"warning: {len(errors)} case(s) could not be simulated (outcome 'error', "
                f"not stored; recomputed next run), e.g. {errors['error'].iloc[0]}",
                err=True,
            )

    _guard(work)


# ---------------------------------------------------------------------------------------------
# cwc
# ---------------------------------------------------------------------------------------------


@add_run_options(passthrough_fields(), exclude=("turbulence",), help_overrides=CWC_HELP)
@study_options("out/cwc")
def cwc(
    study: Study,
    run_options: dict,
    speeds_kmh: Annotated[str | None, typer.Option(help="Vehicle speeds [km/h] (default 60:300:40).")] = None,
    angles_deg: Annotated[str | None, typer.Option(help="Wind angles [deg] (default 90,60,30).")] = None,
    scenario: Annotated[
        str | None, typer.Option(help="steady (5 s ramp) | step (1.5 s ramp) | turbulent | gust.")
    ] = None,
    criterion: Annotated[
        str | None, typer.Option(help=f"Limit set (default en14067): {_LIMIT_SET_NAMES}.")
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
) -> None:
    """Characteristic wind curves: critical mean wind speed per vehicle speed and angle."""

    def work():
        from railwind.analysis.cwc import CWCConfig, run_cwc
        from railwind.analysis.tables import print_frame

        cfg, res, _ = study.run(
            CWCConfig,
            dict(
                speeds_kmh=_floats("speeds_kmh", speeds_kmh),
                angles_deg=_floats("angles_deg", angles_deg),
                scenario=scenario,
                criterion=criterion,
                wind_to=_ints("wind_to", wind_to),
                irregularities=irregularities,
                creep=creep,
                seeds=_ints("seeds", seeds),
                u_max_ms=u_max_ms,
                tol_ms=tol_ms,
                ramp_s=ramp_s,
                gust_peak_factor=gust_peak_factor,
                gust_time_constant_s=gust_time_constant_s,
                **run_options,
            ),
            run_cwc,
        )
        out = study.out
        cols = ["speed_kmh", "wind_angle_deg", "u_crit_ms", "worse_wind_to", "status"]
        print_frame(
            res.summary[cols],
            f"railwind cwc: {cfg.scenario} wind, criterion {cfg.criterion}",
            float_fmt="{:.2f}",
        )
        typer.echo(
            f"{res.n_evaluations} evaluations ({res.n_computed} computed) in {res.wall_s:.1f} s; "
            f"balance speed {res.balance_speed_kmh:.1f} km/h"
        )
        typer.echo(f"curves: {out / 'cwc_summary.csv'}; per direction: {out / 'cwc.csv'}")

    _guard(work)


# ---------------------------------------------------------------------------------------------
# risk
# ---------------------------------------------------------------------------------------------


@add_run_options(passthrough_fields())
@study_options("out/risk", batch=True)
def risk(
    study: Study,
    run_options: dict,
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
) -> None:
    """Monte Carlo exceedance probabilities at an operating point (Wilson 95 % intervals)."""

    def work():
        from railwind.analysis.risk import RiskConfig, run_risk
        from railwind.analysis.tables import print_frame

        cfg, res, _ = study.run(
            RiskConfig,
            dict(
                speed_kmh=speed_kmh,
                wind_speed_ms=wind_speed_ms,
                wind_angle_deg=wind_angle_deg,
                irregularities=irregularities,
                creep=creep,
                wind_to=_ints("wind_to", wind_to),
                n_samples=n_samples,
                base_seed=base_seed,
                **run_options,
            ),
            run_risk,
        )
        e = res.estimates
        shown = e[e["wind_to"] == "worse"][["quantity", "k", "n", "p", "lo", "hi", "worse_wind_to", "errors"]]
        print_frame(shown, f"railwind risk: P(exceedance), worse of wind_to {list(cfg.wind_to)}")
        typer.echo(
            f"{len(res.samples)} runs ({res.n_computed} computed) in {res.wall_s:.1f} s; "
            f"estimates: {study.out / 'risk.csv'}"
        )

    _guard(work)


def register(app: typer.Typer) -> None:
    """Add ``sweep``, ``cwc`` and ``risk`` to the ``railwind`` command line."""
    app.command()(sweep)
    app.command()(cwc)
    app.command()(risk)
    __import__("railwind.analysis.stress_cli", fromlist=["register"]).register(app)
