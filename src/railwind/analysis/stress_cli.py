"""``railwind stress``: option parsing only; the work is :func:`railwind.analysis.stress.run_stress`.

The run options ("simulate options") are not written out here: they are derived from the
signature and docstring of :func:`railwind.simulate` (every scalar keyword becomes a flag of the
same name, ``--preset`` for ``preset_name``, as in ``railwind simulate``), each defaulting to
"not given" so that the default stress scenario and then simulate's own defaults apply.
"""

from __future__ import annotations

import inspect
import json
import re
from pathlib import Path
from typing import Annotated, Any

import typer

from railwind.analysis.cli import DaskLocal, Plots, Scheduler, ShowProgress, Workers, _fail, _guard

#: simulate keywords that are not run options of a stress study (set by it, or not scalars)
_NOT_OPTIONS = (
    "seed",
    "wind_series",
    "on_divergence",
    "record_state",
    "params",
    "record_every",
    "check_dt",
    "window_delay_s",
)
_FLAG_NAMES = {"preset_name": "preset"}
_TYPES = {"float": float, "int": int, "bool": bool, "str": str}


def _doc_help(doc: str) -> dict[str, str]:
    """First sentence of each parameter's description in a (dedented) numpydoc docstring."""
    out = {}
    for m in re.finditer(r"^(\w+) : [^\n]*\n((?:    [^\n]*\n?)+)", doc, flags=re.M):
        text = " ".join(line.strip() for line in m.group(2).splitlines())
        out[m.group(1)] = text.split(". ")[0].rstrip(".") + "."
    return out


def _simulate_signature() -> tuple[list[tuple[str, str, Any]], str]:
    """(name, annotation text, default) of simulate's parameters and its docstring, read from the
    source with ``ast``: importing railwind.simulation (numba) would slow ``railwind --help``."""
    import ast
    import importlib.util

    src = Path(importlib.util.find_spec("railwind.simulation").origin).read_text(encoding="utf-8")
    fn = next(n for n in ast.parse(src).body if isinstance(n, ast.FunctionDef) and n.name == "simulate")
    a = fn.args
    pos = list(zip(a.args, [None] * (len(a.args) - len(a.defaults)) + list(a.defaults), strict=True))
    out = []
    for arg, default in [*pos, *zip(a.kwonlyargs, a.kw_defaults, strict=True)]:
        value = None if default is None else ast.literal_eval(default)
        out.append((arg.arg, ast.unparse(arg.annotation) if arg.annotation else "", value))
    return out, ast.get_docstring(fn) or ""


def simulate_option_parameters() -> list[inspect.Parameter]:
    """Keyword-only parameters (typer options, default None) for simulate's scalar run options."""
    from railwind.analysis.stress.objective import DEFAULT_OPTIONS

    sig, doc = _simulate_signature()
    helps = _doc_help(doc)
    params = []
    for name, ann, default in sig:
        if name in _NOT_OPTIONS:
            continue
        typ = _TYPES.get(ann.split("|")[0].strip())
        if typ is None:
            continue
        flag = "--" + _FLAG_NAMES.get(name, name).replace("_", "-")
        decls = (f"{flag}/--no-{flag[2:]}",) if typ is bool else (flag,)
        opt = typer.Option(
            *decls,
            help=f"{helps.get(name, '')} (default: {DEFAULT_OPTIONS.get(name, default)!r})",
            rich_help_panel="Run options (railwind simulate)",
        )
        params.append(
            inspect.Parameter(
                name, inspect.Parameter.KEYWORD_ONLY, default=None, annotation=Annotated[typ | None, opt]
            )
        )
    return params


def _stress_parameters() -> list[inspect.Parameter]:
    from railwind.analysis.stress.gusts import GustBudget

    b = GustBudget()
    spec: list[tuple[str, Any, Any]] = [
        ("optimizer", Annotated[str, typer.Option(help="cma | random | grid, or a comma list.")], "cma"),
        ("evaluations", Annotated[int, typer.Option(help="Simulations per seed and optimiser.")], 64),
        ("seeds", Annotated[str, typer.Option(help="Seeds: 0,1,2 or 0:19.")], "0"),
        ("out", Annotated[Path, typer.Option(help="Output folder (resumable).")], Path("out/stress")),
        ("n_gusts", Annotated[int, typer.Option(help="Gusts per run: 1 or 2.")], 1),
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
            1,
        ),
        (
            "limit_set",
            Annotated[str, typer.Option(help="Limit set whose worst index is maximised.")],
            "paper",
        ),
        ("workers", Workers, None),
        ("scheduler", Scheduler, None),
        ("dask_local", DaskLocal, None),
        ("plots", Plots, True),
        (
            "record",
            Annotated[
                bool,
                typer.Option("--record/--no-record", help="Rerun recording of the worst case (worst.rrd)."),
            ],
            True,
        ),
        ("progress", ShowProgress, True),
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


def stress(**kwargs: Any) -> None:
    """Search the worst Chinese-hat gusts within a budget (CMA-ES, random search, grid)."""
    _run(**kwargs)


stress.__signature__ = inspect.Signature(_stress_parameters() + simulate_option_parameters())


def register(app: typer.Typer) -> None:
    """Add ``stress`` to the ``railwind`` command line."""
    app.command()(stress)
