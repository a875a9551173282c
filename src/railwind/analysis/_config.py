"""Validated configuration records shared by sweep, cwc and risk.

Every configuration is a frozen dataclass validated once in ``__post_init__``: a bad value raises
:class:`~railwind.errors.ParameterError` naming the field, the value and what is allowed, before
any simulation starts. TOML files and command-line flags go through :meth:`Config.from_mapping`,
so an unknown key is an error that lists the allowed keys (a silently ignored typo would run the
wrong study).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, make_dataclass
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from railwind.errors import ParameterError, check_choice
from railwind.options import RunOptions, check_option, passthrough_fields, spec

T = TypeVar("T", bound="Config")


def as_tuple(name: str, value: object) -> tuple:
    """A scalar or a sequence as a non-empty tuple (lists in TOML, single values from flags)."""
    if isinstance(value, (list, tuple)):
        out = tuple(value)
    else:
        out = (value,)
    if not out:
        raise ParameterError(f"{name} must not be empty")
    return out


def option_tuple(name: str, value: object, option: str) -> tuple:
    """An axis of a study: values of the run option ``option``, each validated by
    :func:`railwind.options.check_option` (the message names the element, ``speeds_kmh[1]``);
    repeats dropped, order kept."""
    values = as_tuple(name, value)
    return _dedupe([check_option(option, v, label=f"{name}[{i}]") for i, v in enumerate(values)])


def choice_tuple(name: str, value: object, allowed: tuple) -> tuple:
    vals = as_tuple(name, value)
    for i, v in enumerate(vals):
        check_choice(f"{name}[{i}]", v, allowed)
    return _dedupe(vals)


def _dedupe(vals) -> tuple:
    # Keep the user's order (it is the table's order) but drop repeats: a repeated value would
    # produce the same case twice.
    seen: list = []
    for v in vals:
        if v not in seen:
            seen.append(v)
    return tuple(seen)


def parse_number_list(name: str, text: str, *, integer: bool = False) -> list:
    """Parse ``"60,80,100"`` or ranges ``"60:300:20"`` (stop inclusive) or a mix, for flags.

    Parameters
    ----------
    name : str
        Field name for error messages.
    text : str
        Comma-separated numbers or ``start:stop:step`` ranges.
    integer : bool
        Parse integers (seeds); a range step defaults to 1.

    Returns
    -------
    list of float or int
    """
    out: list = []
    conv = int if integer else float
    for part in (p.strip() for p in str(text).split(",")):
        if not part:
            raise ParameterError(f"{name}={text!r}: empty entry; write e.g. 60,80,100 or 60:300:20")
        try:
            if ":" in part:
                bits = part.split(":")
                if len(bits) not in (2, 3):
                    raise ValueError
                start, stop = conv(bits[0]), conv(bits[1])
                step = conv(bits[2]) if len(bits) == 3 else conv(1)
                if not step > 0 or stop < start:
                    raise ValueError
                n = int(math.floor((stop - start) / step + 1e-9))
                out.extend(start + k * step if integer else round(start + k * step, 10) for k in range(n + 1))
            else:
                out.append(conv(part))
        except ValueError:
            kind = "integers" if integer else "numbers"
            raise ParameterError(
                f"{name}={text!r} is not a list of {kind}; write e.g. 60,80,100 or 60:300:20 "
                "(start:stop:step, stop inclusive)"
            ) from None
    return out


def parse_str_list(text: str) -> list[str]:
    return [p.strip() for p in str(text).split(",") if p.strip()]


@dataclass(frozen=True)
class Config:
    """Base of the analyzer's configurations: TOML/mapping loading with strict keys."""

    #: Fields that hold lists (axes of the study); flags give them comma-separated.
    LIST_FIELDS: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_mapping(cls: type[T], data: dict[str, Any], *, source: str = "config") -> T:
        """Build from a mapping (a parsed TOML file), rejecting unknown keys.

        Raises
        ------
        ParameterError
            For an unknown key (the message names it and lists the allowed keys) or a value
            outside its allowed range.
        """
        allowed = cls.field_names()
        for key, value in data.items():
            if key not in allowed:
                raise ParameterError(
                    f"unknown key {key!r} in {source}; allowed keys: {', '.join(sorted(allowed))}"
                )
            if isinstance(value, dict):
                raise ParameterError(f"{key} in {source} must be a value or a list, not a table")
        return cls(**data)

    @classmethod
    def from_toml(cls: type[T], path: str | Path) -> T:
        p = Path(path)
        if not p.is_file():
            raise ParameterError(f"config={str(path)!r}: file not found")
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise ParameterError(f"config={str(path)!r} is not valid TOML: {exc}") from None
        return cls.from_mapping(data, source=str(path))

    def replace(self: T, **changes: Any) -> T:
        """A copy with ``changes`` applied; ``None`` values are ignored (flag not given)."""
        data = self.to_dict()
        data.update({k: v for k, v in changes.items() if v is not None})
        return type(self).from_mapping(data, source="options")

    def to_dict(self) -> dict[str, Any]:
        return {
            f.name: list(getattr(self, f.name)) if f.name in self.LIST_FIELDS else getattr(self, f.name)
            for f in fields(self)
        }


def _validate_sim_options(self: Config) -> None:
    """Check and normalise the pass-through fields (the checks of :mod:`railwind.options`)."""
    for name in passthrough_fields():
        object.__setattr__(self, name, check_option(name, getattr(self, name)))


def _sim_options(self: Config) -> dict[str, Any]:
    """The pass-through fields as a dict (the :class:`~railwind.analysis.Case` fields)."""
    return {name: getattr(self, name) for name in passthrough_fields()}


def _set(self: Config, name: str, value: Any) -> None:
    object.__setattr__(self, name, value)  # normalise types of a frozen record


def _sim_options_doc() -> str:
    lines = [
        "Options passed through to every :func:`railwind.simulate` call of a study.",
        "",
        "The fields are the :class:`~railwind.options.RunOptions` that are not study axes",
        "(:func:`railwind.options.passthrough_fields`), with their defaults and checks.",
        "",
        "Attributes",
        "----------",
    ]
    for name in passthrough_fields():
        s = spec(name)
        lines += [f"{name} : {s.kind}", f"    {s.doc} {s.describe()}."]
    return "\n".join(lines) + "\n"


#: Generated from :class:`~railwind.options.RunOptions`, so a new run option needs no edit here.
SimOptions = make_dataclass(
    "SimOptions",
    [
        (f.name, f.type, field(default=f.default, metadata=f.metadata))
        for f in fields(RunOptions)
        if f.name in passthrough_fields()
    ],
    bases=(Config,),
    frozen=True,
    namespace={
        "__post_init__": _validate_sim_options,
        "_validate_sim_options": _validate_sim_options,
        "sim_options": _sim_options,
        "_set": _set,
        "__doc__": _sim_options_doc(),
        "__module__": __name__,
    },
)
