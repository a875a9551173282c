"""Validated configuration dictionaries for the environments (HighwayEnv-style ``config``).

An environment declares its keys once as :class:`Field` objects; :func:`resolve_config` merges
the defaults, a user ``config`` dict and keyword arguments, rejects unknown keys with the closest
valid key (``difflib``), and checks every value, naming the key, the value and what is allowed.
mujoco_playground locks its config the same way: a typo must be an error, not a silently ignored
setting that makes an experiment run with the default.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from railwind.errors import ParameterError, check_keywords, closest_key

__all__ = [
    "Field",
    "resolve_config",
    "unknown_key_error",
    "number",
    "positive",
    "integer",
    "boolean",
    "choice",
    "optional",
    "number_or_range",
    "number_list",
    "string",
]

Check = Callable[[str, Any], Any]


@dataclass(frozen=True)
class Field:
    """One config key: its default, a check that returns the normalised value, and a doc line."""

    default: Any
    check: Check
    doc: str = ""


def unknown_key_error(key: object, valid: Iterable[str], where: str = "config") -> ParameterError:
    """A :class:`ParameterError` for an unknown key that suggests the closest valid key."""
    valid = sorted(valid)
    close = closest_key(key, valid)
    if close:
        return ParameterError(f"unknown {where} key {key!r}; did you mean {close!r}?")
    return ParameterError(f"unknown {where} key {key!r}; valid keys are {', '.join(valid)}")


def resolve_config(
    fields: Mapping[str, Field],
    config: Mapping[str, Any] | None = None,
    overrides: Mapping[str, Any] | None = None,
    *,
    where: str = "config",
    caller: str = "__init__",
) -> dict[str, Any]:
    """Merge defaults, ``config`` and ``overrides`` (later wins) and validate every value.

    Parameters
    ----------
    fields : mapping of str to Field
        The valid keys.
    config, overrides : mapping, optional
        User settings; keyword arguments of an environment arrive as ``overrides``.
    where : str
        Name used in error messages.
    caller : str
        The function whose keyword arguments ``overrides`` are, for the ``TypeError``.

    Returns
    -------
    dict
        A new dict with every key of ``fields``, values normalised by their checks.

    Raises
    ------
    ParameterError
        Unknown key of ``config`` (with the closest valid key) or a value outside what the key
        allows.
    TypeError
        ``config`` is not a mapping, or an unknown keyword argument (a key of ``overrides``),
        worded as Python words it: ``got an unexpected keyword argument 'name'``.
    """
    merged: dict[str, Any] = {k: f.default for k, f in fields.items()}
    if overrides is not None:
        check_keywords(overrides, fields, caller)
    for source in (config, overrides):
        if source is None:
            continue
        if not isinstance(source, Mapping):
            raise TypeError(f"{where} must be a dict, got {type(source).__name__}")
        for key, value in source.items():
            if key not in fields:
                raise unknown_key_error(key, fields, where)
            merged[key] = value
    return {k: fields[k].check(k, v) for k, v in merged.items()}


# ------------------------------------------------------------------------------------ checks


def _float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name}={value!r} must be finite")
    return v


def number(
    low: float | None = None,
    high: float | None = None,
    *,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
    unit: str = "",
) -> Check:
    """A finite float in [low, high] (open ends by flag; ``None`` = unbounded)."""

    def check(name: str, value: Any) -> float:
        v = _float(name, value)
        too_low = low is not None and (v < low if low_inclusive else v <= low)
        too_high = high is not None and (v > high if high_inclusive else v >= high)
        if too_low or too_high:
            lo = "-inf" if low is None else f"{low:g}"
            hi = "inf" if high is None else f"{high:g}"
            br = ("[" if low_inclusive else "(", "]" if high_inclusive else ")")
            u = f" {unit}" if unit else ""
            raise ParameterError(f"{name}={value!r} is outside the allowed range {br[0]}{lo}, {hi}{br[1]}{u}")
        return v

    return check


def positive(high: float | None = None, *, unit: str = "") -> Check:
    """A finite float in (0, high]: :func:`number` with an open low end at 0."""
    return number(0.0, high, low_inclusive=False, unit=unit)


def integer(low: int | None = None, high: int | None = None) -> Check:
    """An int in [low, high]; bools and non-integral floats are rejected."""

    def check(name: str, value: Any) -> int:
        if (
            isinstance(value, bool)
            or not isinstance(value, int)
            and not (isinstance(value, float) and value.is_integer())
        ):
            raise ParameterError(f"{name} must be an integer, got {value!r}")
        v = int(value)
        if (low is not None and v < low) or (high is not None and v > high):
            raise ParameterError(f"{name}={value!r} is outside the allowed range [{low}, {high}]")
        return v

    return check


def boolean() -> Check:
    def check(name: str, value: Any) -> bool:
        if not isinstance(value, bool):
            raise ParameterError(f"{name} must be True or False, got {value!r}")
        return value

    return check


def string() -> Check:
    def check(name: str, value: Any) -> str:
        if not isinstance(value, str):
            raise ParameterError(f"{name} must be a string, got {value!r}")
        return value

    return check


def choice(*allowed: Any) -> Check:
    def check(name: str, value: Any) -> Any:
        if isinstance(value, bool) or value not in allowed:
            opts = ", ".join(repr(a) for a in allowed)
            close = difflib.get_close_matches(str(value), [str(a) for a in allowed], n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ParameterError(f"{name}={value!r} is not allowed{hint}; choose one of {opts}")
        return value

    return check


def optional(inner: Check) -> Check:
    """``None`` or a value accepted by ``inner``."""

    def check(name: str, value: Any) -> Any:
        return None if value is None else inner(name, value)

    return check


def number_or_range(low: float, high: float, *, unit: str = "") -> Check:
    """A number in [low, high], or a ``[lo, hi]`` pair (a uniform draw per episode), lo <= hi."""
    scalar = number(low, high, unit=unit)

    def check(name: str, value: Any) -> float | tuple[float, float]:
        if isinstance(value, (list, tuple)):
            if len(value) != 2:
                raise ParameterError(f"{name} must be a number or a [low, high] pair, got {value!r}")
            lo, hi = scalar(f"{name}[0]", value[0]), scalar(f"{name}[1]", value[1])
            if lo > hi:
                raise ParameterError(f"{name}={value!r}: the low end exceeds the high end")
            return (lo, hi)
        return scalar(name, value)

    return check


def number_list(
    low: float, high: float, *, min_len: int = 0, max_len: int = 16, increasing: bool = False
) -> Check:
    """A list of numbers in [low, high] (returned as a tuple)."""
    scalar = number(low, high)

    def check(name: str, value: Any) -> tuple[float, ...]:
        if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
            raise ParameterError(f"{name} must be a list of numbers, got {value!r}")
        items = tuple(scalar(f"{name}[{i}]", v) for i, v in enumerate(value))
        if not min_len <= len(items) <= max_len:
            raise ParameterError(f"{name} must have {min_len} to {max_len} entries, got {len(items)}")
        if increasing and any(b <= a for a, b in zip(items, items[1:], strict=False)):
            raise ParameterError(f"{name}={value!r} must be strictly increasing")
        return items

    return check
