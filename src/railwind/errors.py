"""Exceptions raised by railwind.

Every error that comes from user input names the parameter, its value and what is allowed.
"""

from __future__ import annotations

import difflib
import functools
import inspect
from collections.abc import Callable, Iterable, Mapping
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


class ParameterError(ValueError):
    """A parameter is outside its allowed range or of the wrong kind."""


def closest_key(name: object, valid: Iterable[str], cutoff: float = 0.5) -> str | None:
    """The valid key closest to a misspelt ``name`` (difflib), or None when none is close."""
    close = difflib.get_close_matches(str(name), sorted(valid), n=1, cutoff=cutoff)
    return close[0] if close else None


def unexpected_keyword_error(name: object, valid: Iterable[str], where: str) -> TypeError:
    """The ``TypeError`` Python raises for an unknown keyword argument, plus the closest valid key.

    Clients rely on the exact wording: torchrl's ``GymEnv``, for example, retries without
    ``frameskip`` only when the constructor raises ``TypeError: ... got an unexpected keyword
    argument 'frameskip'``.
    """
    valid = sorted(valid)
    close = closest_key(name, valid)
    hint = f"; did you mean {close!r}?" if close else f"; valid keywords are {', '.join(valid)}"
    return TypeError(f"{where}() got an unexpected keyword argument {str(name)!r}{hint}")


def check_keywords(kwargs: Mapping[str, Any], valid: Iterable[str], where: str) -> None:
    """Raise :func:`unexpected_keyword_error` for the first key of ``kwargs`` not in ``valid``."""
    valid = set(valid)
    for name in kwargs:
        if name not in valid:
            raise unexpected_keyword_error(name, valid, where)


def strict_keywords(fn: F) -> F:
    """Make an unknown keyword argument of ``fn`` a ``TypeError`` that names the closest valid one.

    Python raises the ``TypeError`` itself but suggests nothing (before 3.12); the wrapper checks
    the keywords against ``fn``'s signature first and leaves everything else to the call.
    """
    sig = inspect.signature(fn)
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values()):
        raise TypeError(f"strict_keywords: {fn.__qualname__} takes **kwargs; check them itself")
    names = [n for n, p in sig.parameters.items() if p.kind is not inspect.Parameter.POSITIONAL_ONLY]

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        check_keywords(kwargs, names, fn.__name__)
        return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def check_range(
    name: str,
    value: float,
    low: float | None = None,
    high: float | None = None,
    *,
    low_inclusive: bool = False,
    high_inclusive: bool = True,
    unit: str = "",
) -> float:
    """Return ``float(value)`` or raise :class:`ParameterError` naming ``name`` and the range.

    NaN and infinities are always rejected. ``low``/``high`` of ``None`` mean unbounded.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    lo_br = "[" if low_inclusive else "("
    hi_br = "]" if high_inclusive else ")"
    lo_s = "-inf" if low is None else f"{low:g}"
    hi_s = "inf" if high is None else f"{high:g}"
    allowed = f"{lo_br}{lo_s}, {hi_s}{hi_br}" + (f" {unit}" if unit else "")
    bad = v != v or v in (float("inf"), float("-inf"))
    if low is not None:
        bad = bad or (v < low if low_inclusive else v <= low)
    if high is not None:
        bad = bad or (v > high if high_inclusive else v >= high)
    if bad:
        raise ParameterError(f"{name}={value!r} is outside the allowed range {allowed}")
    return v


def check_choice(name: str, value: object, allowed: tuple | list) -> object:
    """Return ``value`` if it is one of ``allowed``, else raise naming the choices."""
    if value not in allowed:
        choices = ", ".join(repr(a) for a in allowed)
        raise ParameterError(f"{name}={value!r} is not allowed; choose one of {choices}")
    return value


class SimulationDiverged(RuntimeError):
    """The integration produced non-finite or physically meaningless numbers.

    Attributes
    ----------
    t_s : float
        Simulated time [s] at which divergence was detected.
    """

    def __init__(self, message: str, t_s: float = float("nan")) -> None:
        super().__init__(message)
        self.t_s = t_s
