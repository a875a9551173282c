"""``railwind stress``: option parsing only; the work is :func:`railwind.analysis.stress.run_stress`.

The run options ("simulate options") are not written out here: every field of
:class:`railwind.options.RunOptions` but ``seed`` becomes a flag through
:func:`railwind.cli_options.add_run_options`, as on ``railwind simulate``; a flag not given
leaves the default stress scenario (:data:`railwind.analysis.stress.DEFAULT_OPTIONS`) and then
the RunOptions default in force.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path
from typing import Annotated, Any

import typer

from railwind.analysis.cli import _fail, _guard


def _stress_parameters() -> list[inspect.Parameter]:
    # the defaults are the default stress scenario's: GustSpace() and DEFAULT_EVALUATIONS
    from railwind.analysis.stress.gusts import GustSpace
    from railwind.analysis.stress.run import DEFAULT_EVALUATIONS

    space = GustSpace()
    b = space.budget
    spec: list[tuple[str, Any, Any]] = [
        ("optimizer", Annotated[str, typer.Option(help="cma | random | grid, or a comma list.")], "cma"),
        (
            "evaluations",
            Annotated[int, typer.Option(help="Simulations per seed and optimiser.")],
            DEFAULT_EVALUATIONS,
        ),
        ("seeds", Annotated[str, typer.Option(help="Seeds: 0,1,2 or 0:19.")], "0"),
        ("out", Annotated[Path, typer.Option(help="Output folder (resumable).")], Path("out/stress")),
        ("n_gusts", Annotated[int, typer.Option(help="Gusts per run: 1 or 2.")], space.n_gusts),
        ("peak_ms", Annotated[float, typer.Option(help="Budget: largest gust speed [m/s].")], b.peak_ms),
        (
            "integral_m",
            Annotated[float, typer.Option(help="Budget: largest gust integral [m].")],
            b.integral_m,
        ),
        (
            "turbulence_seeds",
            Annotated[
                int,
                typer.Option(
                    help="1: each seed's own turbulence; K > 1: search K turbulence realisations too."
                ),
            ],
            space.turbulence_seeds,
        ),
        (
            "limit_set",
            Annotated[str, typer.Option(help="Limit set whose worst index is maximised.")],
            "paper",
        ),
        (
            "workers",
            Annotated[int | None, typer.Option(help="Local worker processes (default: all cores).")],
            None,
        ),
        (
            "scheduler",
            Annotated[str | None, typer.Option(help="Dask scheduler address, tcp://host:port.")],
            None,
        ),
        (
            "dask_local",
            Annotated[int | None, typer.Option(help="Start a Dask LocalCluster with N workers.")],
            None,
        ),
        ("plots", Annotated[bool, typer.Option("--plots/--no-plots", help="Write the PNG figures.")], True),
        (
            "record",
            Annotated[bool, typer.Option("--record/--no-record", help="Rerun recording of the worst case.")],
            True,
        ),
        ("progress", Annotated[bool, typer.Option("--progress/--no-progress", help="Progress lines.")], True),
        ("as_json", Annotated[bool, typer.Option("--json", help="Print a JSON object last.")], False),
    ]
    return [inspect.Parameter(n, inspect.Parameter.KEYWORD_ONLY, default=d, annotation=a) for n, a, d in spec]


def _run(
    as_json: bool,
    optimizer: str,
    evaluations: int,
    seeds: str,
    out: Path,
    n_gusts: int,
    peak_ms: float,
    integral_m: float,
    turbulence_seeds: int,
    limit_set: str,
    workers,
    scheduler,
    dask_local,
    plots: bool,
    record: bool,
    progress: bool,
    **sim: Any,
) -> None:
    from railwind.analysis._config import parse_number_list, parse_str_list
    from railwind.analysis.cli import _write_command
    from railwind.analysis.stress import GustBudget, GustSpace, run_stress

    def work():
        space = GustSpace(
            n_gusts=n_gusts, budget=GustBudget(peak_ms, integral_m), turbulence_seeds=turbulence_seeds
        )
        options = {k: v for k, v in sim.items() if v is not None}
        out.mkdir(parents=True, exist_ok=True)
        _write_command(out)
        return run_stress(
            options,
            optimizers=tuple(parse_str_list(optimizer)),
            evaluations=evaluations,
            seeds=tuple(parse_number_list("seeds", seeds, integer=True)),
            space=space,
            limit_set=limit_set,
            out=out,
            workers=workers,
            scheduler=scheduler,
            dask_local=dask_local,
            plots=plots,
            record=record,
            progress=progress,
        )

    try:
        res = _guard(work)
    except TypeError as exc:
        _fail(str(exc))
    _print(res)
    if as_json:
        s = res.summary
        typer.echo(
            json.dumps(
                {
                    "best_index": s["best_index"],
                    "baseline_index": s["baseline_index"],
                    "mean_best_index": sum(s["best_index"].values()) / len(s["best_index"]),
                    "optimizers": s["optimizers"],
                    "worst": res.worst,
                },
                sort_keys=True,
            )
        )


def _print(res) -> None:
    w = res.worst
    typer.echo(res.table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    for o, d in res.summary["optimizers"].items():
        typer.echo(
            f"{o}: mean best index {d['mean_best_index']:.3f}, reached 0.8 on "
            f"{d['reached_limit']}/{d['seeds']} seeds, {d['evaluations']} evaluations"
        )
    typer.echo(
        f"worst: seed {w['seed']} ({w['optimizer']}), index {w['index']:.3f} "
        f"(no gust {w['baseline_index']:.3f}), outcome {w['outcome']}"
    )
    typer.echo(f"reproduce: {w['reproduce']}")
    typer.echo(f"{len(res.files)} files in {res.out} ({res.n_computed} tasks computed, {res.wall_s:.1f} s)")


def _stress(run_options: dict, **kwargs: Any) -> None:
    """Search the worst Chinese-hat gusts within a budget (CMA-ES, random search, grid)."""
    _run(**kwargs, **run_options)


def _help_overrides() -> dict[str, str]:
    from railwind.analysis.stress.objective import DEFAULT_OPTIONS
    from railwind.cli_options import help_text

    return {
        n: f"{help_text(n, show_default=False)} Default: {v} (the stress scenario)."
        for n, v in DEFAULT_OPTIONS.items()
    }


def _command():
    from railwind.cli_options import add_run_options

    run_opts = inspect.Parameter("run_options", inspect.Parameter.KEYWORD_ONLY, annotation=dict)
    _stress.__signature__ = inspect.Signature([run_opts, *_stress_parameters()])
    return add_run_options(exclude=("seed",), help_overrides=_help_overrides())(_stress)


stress = _command()


def register(app: typer.Typer) -> None:
    """Add ``stress`` to the ``railwind`` command line."""
    app.command(name="stress")(stress)
