"""Command-line flags generated from :class:`railwind.options.RunOptions`.

:func:`add_run_options` gives a typer command one flag per run option (``--speed-kmh``,
``--turbulence/--no-turbulence``, ...) with the option's unit, range and doc as help, and
:func:`set_option` adds a generic ``--set key=value`` for any option. The command receives the
flags that were given as one dict, validated later by :func:`railwind.options.build`, so a new
run option appears on every command line without an edit here::

    @app.command()
    @add_run_options(exclude=("seed",))
    def stress(run_options: dict, n: int = 10) -> None:
        opts = railwind.options.build(None, run_options)
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Iterable
from typing import Annotated, Any

import typer

from railwind.errors import ParameterError
from railwind.options import default, option_names, parse_assignments, spec

_TYPES = {"number": float, "radius": float, "integer": int, "bool": bool, "table": str}


def flag_name(name: str) -> str:
    """``speed_kmh`` -> ``--speed-kmh``."""
    return "--" + name.replace("_", "-")


def help_text(name: str, *, show_default: bool = True) -> str:
    """``--help`` text of option ``name``: its doc, allowed values and default."""
    s = spec(name)
    text = f"{s.doc} Allowed: {s.describe()}."
    if show_default and default(name) is not None:  # the doc says what None means
        text += f" Default: {default(name)}."
    return text


def _annotation(name: str, help: str) -> Any:
    s = spec(name)
    if s.kind == "choice":
        typ: type = int if all(isinstance(a, int) for a in s.allowed()) else str
    else:
        typ = _TYPES[s.kind]
    decl = f"{flag_name(name)}/--no-{name.replace('_', '-')}" if typ is bool else flag_name(name)
    return Annotated[typ | None, typer.Option(decl, help=help)]


def add_parameters(
    params: list[inspect.Parameter], collect: Callable[[dict[str, Any]], Any], dest: str
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: add keyword ``params`` (typer ``Annotated`` options) to a command, and pass
    ``collect({name: value})`` of them to its parameter ``dest`` instead.

    The command keeps its own parameters (first) and docstring; decorators stack.
    """
    names = [p.name for p in params]

    def decorate(fn: Callable[..., Any]) -> Callable[..., Any]:
        sig = inspect.signature(fn, eval_str=True)
        own = [p for p in sig.parameters.values() if p.name != dest]

        @functools.wraps(fn)
        def command(*args: Any, **kwargs: Any) -> Any:
            taken = {n: kwargs.pop(n, None) for n in names}
            return fn(*args, **kwargs, **{dest: collect(taken)})

        command.__signature__ = sig.replace(parameters=own + params)  # type: ignore[attr-defined]
        return command

    return decorate


def add_run_options(
    names: Iterable[str] | None = None,
    *,
    exclude: Iterable[str] = (),
    dest: str = "run_options",
    help_overrides: dict[str, str] | None = None,
    with_set: bool = True,
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: add a flag per run option to a typer command.

    Parameters
    ----------
    names : iterable of str, optional
        The options to add (default: every :class:`~railwind.options.RunOptions` field).
    exclude : iterable of str
        Options the command sets itself (e.g. the axes of a study).
    dest : str
        Parameter of the decorated function that receives ``{name: value}`` of the flags given
        (a flag not given is absent, so a config file or the defaults decide).
    help_overrides : dict, optional
        Help texts that replace the generated ones (e.g. the default of a study).
    with_set : bool
        Also add ``--set key=value`` (repeatable) for any option; a flag wins over ``--set``.

    Returns
    -------
    callable
        The decorator; the command keeps its own parameters and docstring.
    """
    chosen = [n for n in (names or option_names()) if n not in set(exclude)]
    for n in chosen:
        spec(n)  # an unknown name fails here, at import, not when the command runs
    helps = help_overrides or {}
    kw = inspect.Parameter.KEYWORD_ONLY
    params = [
        inspect.Parameter(n, kw, default=None, annotation=_annotation(n, helps.get(n) or help_text(n)))
        for n in chosen
    ]
    if with_set:
        params.append(set_option())

    def collect(taken: dict[str, Any]) -> dict[str, Any]:
        try:
            given = parse_assignments(taken.pop("set_", None) or [])
        except (ParameterError, TypeError) as exc:  # a bad value or an unknown key
            typer.echo(f"error: --set: {exc}", err=True)
            raise typer.Exit(code=2) from None
        given.update({n: v for n, v in taken.items() if v is not None})
        return given

    return add_parameters(params, collect, dest)


def set_option() -> inspect.Parameter:
    """The ``--set key=value`` parameter (repeatable), values parsed by the option's kind."""
    note = "Set any run option, e.g. --set wind_ramp_s=5 --set creep=none (repeatable)."
    annotation = Annotated[list[str] | None, typer.Option("--set", metavar="KEY=VALUE", help=note)]
    return inspect.Parameter("set_", inspect.Parameter.KEYWORD_ONLY, default=None, annotation=annotation)


__all__ = ["add_parameters", "add_run_options", "flag_name", "help_text", "set_option"]
