"""The run options: one frozen record from which every interface to a run is built.

:class:`RunOptions` lists every serialisable input of one :func:`railwind.simulate` run, each
field with its unit, its allowed values and a one-line doc (:class:`OptionSpec`). Everything
else is derived from it:

* :func:`railwind.simulate` takes its keywords (unknown ones raise ``TypeError`` naming the
  closest valid key) and validates them here, once;
* the analyzer's :class:`~railwind.analysis.Case` is a ``RunOptions`` plus the wind profile;
* the pass-through options of a study (:class:`~railwind.analysis._config.SimOptions`) are
  the fields that are not study axes (:func:`passthrough_fields`), and the axes of sweep, cwc and
  risk validate their values with :func:`check_option`;
* the command lines (``railwind simulate``, ``sweep``, ``cwc``, ``risk``) get one flag per
  field from :func:`railwind.cli_options.add_run_options`.

A new option is therefore one new field below (and its use in :mod:`railwind.simulation`).

This module imports nothing heavier than the standard library: choices that live in the physics
modules are named as ``"module:NAME"`` and resolved when a value is checked.
"""

from __future__ import annotations

import functools
import importlib
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from railwind.errors import ParameterError, check_choice, check_range, unexpected_keyword_error

#: ORE B176 irregularity levels (spec §6); the same tuple as physics.irregularities.LEVELS.
IRREGULARITY_LEVELS = ("none", "low", "high")


@dataclass(frozen=True)
class OptionSpec:
    """What one run option allows.

    Attributes
    ----------
    doc : str
        One line for docstrings and ``--help``.
    kind : {"number", "integer", "bool", "choice", "radius", "table"}
        ``radius`` is a number that may be ``inf``; ``table`` a coefficient table name or a CSV
        path.
    unit : str
        Unit without brackets (``"km/h"``), empty for none.
    low, high : float or None
        Range of a number; ``low_inclusive`` says whether ``low`` itself is allowed (``high``
        always is).
    choices : tuple or str or None
        Allowed values, or ``"module:NAME"`` of the tuple that holds them.
    optional : bool
        None is allowed (it means "from the switch set" or "derived"; see ``doc``).
    axis : bool
        The field is an axis of the analyzer's studies (a list there), not a pass-through option.
    key_default_omitted : bool
        Added after the case store's first schema: left out of a case's key while at its default,
        so the keys of existing stores still match (see :meth:`RunOptions.key_dict`).
    """

    doc: str
    kind: str = "number"
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_inclusive: bool = True
    choices: tuple | str | None = None
    optional: bool = False
    axis: bool = False
    key_default_omitted: bool = False

    def allowed(self) -> tuple:
        """The allowed values of a choice (resolving ``"module:NAME"``)."""
        if isinstance(self.choices, str):
            module, name = self.choices.split(":")
            return tuple(getattr(importlib.import_module(module), name))
        return tuple(self.choices or ())

    def describe(self) -> str:
        """The allowed values as text (``[3.6, 1000] km/h``, ``none | low | high``)."""
        if self.kind in ("choice",):
            text = " | ".join(str(a) for a in self.allowed())
        elif self.kind == "bool":
            text = "true | false"
        elif self.kind == "table":
            text = "sin2 | bluff_box | low_yaw | CSV path"
        elif self.kind == "radius":
            text = f"[{self.low:g}, inf] {self.unit}"
        else:
            lo = "-inf" if self.low is None else f"{self.low:g}"
            hi = "inf" if self.high is None else f"{self.high:g}"
            text = f"{'[' if self.low_inclusive else '('}{lo}, {hi}] {self.unit}".rstrip()
        return text + (" or none" if self.optional else "")


def _opt(default: Any, doc: str, **spec: Any) -> Any:
    return field(default=default, metadata={"spec": OptionSpec(doc, **spec)})


def _number(default: Any, unit: str, low: float | None, high: float | None, doc: str, **spec: Any) -> Any:
    return _opt(default, doc, unit=unit, low=low, high=high, **spec)


def _choice(default: Any, choices: tuple | str, doc: str, **spec: Any) -> Any:
    return _opt(default, doc, kind="choice", choices=choices, **spec)


_PARAMS = "railwind.physics.params:"  # the physics modules hold the choices of the model
_OPEN = {"low_inclusive": False}  # the lower end of the range is excluded
_AXIS = {"axis": True}


@dataclass(frozen=True)
class RunOptions:
    """Every serialisable input of one :func:`railwind.simulate` run (validated on creation).

    The field order is the positional order of :class:`~railwind.analysis.Case`. Each field's
    unit, range and doc are in :func:`spec`; :func:`options_table` prints them all.
    """

    speed_kmh: float = _number(
        120.0, "km/h", 3.6, 1000.0, "Vehicle speed (V_min = 1 m/s, spec §14.13).", **_AXIS
    )
    wind_angle_deg: float = _number(
        90.0,
        "deg",
        0.0,
        180.0,
        "Angle between travel and where the wind blows to (90 = cross-wind).",
        **_AXIS,
    )
    wind_speed_ms: float = _number(17.2, "m/s", 0.0, 60.0, "Mean wind speed U; 0 = no wind.", **_AXIS)
    irregularities: str = _choice(
        "low", IRREGULARITY_LEVELS, "ORE B176 irregularity level (spec §6).", **_AXIS
    )
    creep: str | None = _choice(
        None, _PARAMS + "CREEP_MODELS", "Creep law (spec §5.5); none = from switches.", optional=True, **_AXIS
    )
    seed: int = _opt(0, "Seed of irregularities and turbulence.", kind="integer", low=0, **_AXIS)
    wind_to: int | None = _choice(
        None,
        (1, -1),
        "+1: wind towards the outer rail, -1 the other way (spec §14.7); none = from switches.",
        optional=True,
        **_AXIS,
    )
    radius_m: float = _opt(6250.0, "Curve radius; inf = tangent track.", kind="radius", unit="m", low=100.0)
    cant_rad: float = _number(0.0873, "rad", -0.2, 0.2, "Cant (superelevation) angle phi_se.")
    turbulence: bool = _opt(
        True, "Add Simiu-Scanlan turbulence u, w to the mean wind (spec §7.1).", kind="bool"
    )
    wind_mode: str | None = _choice(
        None,
        _PARAMS + "WIND_MODES",
        "Aerodynamic force form (spec §7.2); none = from switches.",
        optional=True,
    )
    duration_s: float | None = _number(
        None,
        "s",
        0.0,
        3600.0,
        "Simulated time; none = ramps + eval_length_m of track.",
        optional=True,
        **_OPEN,
    )
    dt_s: float | None = _number(
        None,
        "s",
        0.0,
        0.01,
        "RK4 step; none = the contact model's (5e-4 s, 1e-4 s paper).",
        optional=True,
        **_OPEN,
    )
    preset: str = _choice("appendix2", _PARAMS + "PRESETS", "Vehicle parameter preset.")
    switches: str = _choice("physical", _PARAMS + "SWITCH_PRESETS", "Model switch set (spec §0, §14.9).")
    aero_table: str = _opt("sin2", "Aerodynamic coefficient table name or CSV path.", kind="table")
    eval_length_m: float = _number(1000.0, "m", 0.0, 1e5, "Track length of the statistics window.", **_OPEN)
    kick_mm: float = _number(0.0, "mm", -9.0, 9.0, "Initial lateral offset of all wheelsets (spec §14.12).")
    wind_ramp_s: float = _number(
        1.5,
        "s",
        0.0,
        120.0,
        "Cosine ramp of mean wind and turbulence; the window opens when it ends.",
        key_default_omitted=True,
        **_OPEN,
    )

    def __post_init__(self) -> None:
        for f in fields(RunOptions):
            object.__setattr__(self, f.name, check_option(f.name, getattr(self, f.name)))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def run_options(self) -> RunOptions:
        """The :class:`RunOptions` part of this record (of a subclass such as ``Case``)."""
        return RunOptions(**{f.name: getattr(self, f.name) for f in fields(RunOptions)})

    def replace(self, **changes: Any) -> RunOptions:
        """A validated copy with ``changes``; an unknown name raises ``TypeError``."""
        names = {f.name for f in fields(self)}
        for k in changes:
            if k not in names:
                raise unexpected_keyword_error(k, names, f"{type(self).__name__}.replace")
        return type(self)(**{**self.to_dict(), **changes})

    def key_dict(self) -> dict[str, Any]:
        """The fields that identify the run in a results store: every field, except those added
        after the store's first schema while they keep their default (so old keys still match)."""
        d = self.to_dict()
        for f in fields(RunOptions):
            if spec(f.name).key_default_omitted and d[f.name] == f.default:
                del d[f.name]
        return d


def spec(name: str) -> OptionSpec:
    """The :class:`OptionSpec` of field ``name``."""
    try:
        return _SPECS[name]
    except KeyError:
        raise unexpected_keyword_error(name, _SPECS, "RunOptions") from None


def option_names() -> tuple[str, ...]:
    """All field names of :class:`RunOptions`, in order."""
    return tuple(_SPECS)


def axis_fields() -> tuple[str, ...]:
    """Fields that are axes of the analyzer's studies (lists there)."""
    return tuple(n for n, s in _SPECS.items() if s.axis)


def passthrough_fields() -> tuple[str, ...]:
    """Fields passed unchanged to every run of a study (the ``SimOptions`` fields)."""
    return tuple(n for n, s in _SPECS.items() if not s.axis)


def default(name: str) -> Any:
    """The default value of field ``name``."""
    spec(name)
    return _DEFAULTS[name]


def check_option(name: str, value: Any, *, label: str | None = None) -> Any:
    """``value`` of option ``name`` validated and normalised (``60`` -> ``60.0``).

    Parameters
    ----------
    name : str
        A :class:`RunOptions` field.
    value : object
        The value to check.
    label : str, optional
        Name used in the error message (``"speeds_kmh[2]"`` for an axis element).

    Raises
    ------
    ParameterError
        The value is outside what the field allows; the message names ``label``, the value and
        the allowed values.
    """
    s = spec(name)
    label = label or name
    if value is None and s.optional:
        return None
    kind = s.kind
    if kind == "bool":
        if not isinstance(value, bool) and type(value).__name__ != "bool_":
            raise ParameterError(f"{label}={value!r} must be true or false")
        return bool(value)
    if kind == "integer":
        ok = isinstance(value, int) or type(value).__module__ == "numpy" and float(value).is_integer()
        if isinstance(value, bool) or not ok or value < (s.low or 0):
            raise ParameterError(f"{label}={value!r} must be a non-negative integer")
        return int(value)
    if kind == "choice":
        allowed = s.allowed()
        if isinstance(value, float) and value.is_integer() and allowed and isinstance(allowed[0], int):
            value = int(value)  # wind_to 1.0 from a TOML float
        if type(value).__module__ == "numpy":
            value = value.item()
        check_choice(label, value, allowed)
        return value
    if kind == "table":
        return _check_table(label, value)
    if isinstance(value, bool) or not isinstance(value, (int, float)) and type(value).__module__ != "numpy":
        raise ParameterError(f"{label}={value!r} must be a number in {s.describe()}")
    if kind == "radius":
        v = float(value)
        if math.isnan(v) or v < s.low:
            raise ParameterError(f"{label}={value!r} is outside the allowed range {s.describe()}")
        return v
    return check_range(label, value, s.low, s.high, low_inclusive=s.low_inclusive, unit=s.unit)


def _check_table(label: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ParameterError(f"{label}={value!r} must be a table name or a CSV path")
    from railwind.physics.aero import TABLE_NAMES

    if value not in TABLE_NAMES:
        try:
            mtime = os.stat(value).st_mtime_ns
        except OSError:
            mtime = None  # let the loader say what is wrong with the path
        try:
            _load_table_once(value, mtime)
        except ParameterError as exc:
            raise ParameterError(f"{label}: {exc}") from None
    return value


@functools.lru_cache(maxsize=16)
def _load_table_once(path: str, mtime_ns: int | None) -> None:
    # A study builds every case (and its canonical copy) with the same CSV table: parse it once
    # per file version, not once per case.
    from railwind.physics.aero import load_aero_table

    load_aero_table(path)


def build(
    options: RunOptions | Mapping[str, Any] | None = None,
    overrides: Mapping[str, Any] | None = None,
    *,
    where: str = "RunOptions",
    also_valid: Iterable[str] = (),
) -> RunOptions:
    """A :class:`RunOptions` from a base (a record or a mapping) updated by ``overrides``.

    Raises
    ------
    TypeError
        A key that is no field (``got an unexpected keyword argument 'x'``, with the closest of
        the fields and ``also_valid``, the caller's other keywords).
    ParameterError
        A bad value.
    """
    base = options.to_dict() if isinstance(options, RunOptions) else dict(options or {})
    merged = {**base, **(overrides or {})}
    for k in merged:
        if k not in _SPECS:
            raise unexpected_keyword_error(k, [*_SPECS, *also_valid], where)
    return RunOptions(**merged)


def parse_assignments(items: Iterable[str]) -> dict[str, Any]:
    """``["speed_kmh=100", "turbulence=false", "creep=none"]`` -> validated values by name.

    For a generic ``--set key=value`` flag: the value is parsed by the field's kind (``none``
    for an optional field, ``inf`` for the radius), then checked with :func:`check_option`.
    """
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ParameterError(f"--set expects key=value, got {item!r}")
        key, text = (p.strip() for p in item.split("=", 1))
        s = spec(key)
        out[key] = check_option(key, _parse_text(key, s, text))
    return out


def _parse_text(key: str, s: OptionSpec, text: str) -> Any:
    low = text.lower()
    if s.optional and low in ("none", "null", ""):
        return None
    try:
        if s.kind == "bool":
            if low not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError
            return low in ("true", "1", "yes")
        if s.kind == "integer":
            return int(text)
        if s.kind in ("number", "radius"):
            return float(text)
    except ValueError:
        raise ParameterError(f"{key}={text!r} is not allowed; {s.describe()}") from None
    if s.kind == "choice" and all(isinstance(a, int) for a in s.allowed()):
        try:
            return int(text)
        except ValueError:
            raise ParameterError(f"{key}={text!r} is not allowed; {s.describe()}") from None
    return text


def numpydoc_section(names: Iterable[str] | None = None, *, indent: int = 4) -> str:
    """An ``Other Parameters`` numpydoc section for ``names`` (default all fields), generated
    from the specs so that docstrings never restate a range by hand."""
    pad = " " * indent
    lines = [f"{pad}Other Parameters", f"{pad}----------------"]
    for name in names or _SPECS:
        s = _SPECS[name]
        lines += [f"{pad}{name} : {s.kind}, default {_DEFAULTS[name]!r}", f"{pad}    {s.doc} {s.describe()}."]
    return "\n".join(lines) + "\n\n"


def with_option_keywords(fn: Any, names: Iterable[str] | None = None) -> Any:
    """Give ``fn`` (which takes the options as ``**kwargs``) a signature and docstring that list
    the option keywords, so ``help()`` and IDEs show them; the ``**kwargs`` stays for calls."""
    import inspect

    sig = inspect.signature(fn)
    params = [p for p in sig.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
    taken = {p.name for p in params}
    extra = [
        inspect.Parameter(n, inspect.Parameter.KEYWORD_ONLY, default=_DEFAULTS[n])
        for n in (names or _SPECS)
        if n not in taken
    ]
    fn.__signature__ = sig.replace(parameters=params + extra)
    if fn.__doc__ and "    Returns\n" in fn.__doc__:
        section = numpydoc_section([p.name for p in extra])  # the others have their own entry
        fn.__doc__ = fn.__doc__.replace("    Returns\n", section + "    Returns\n", 1)
    return fn


def options_table() -> str:
    """A Markdown table of every option: name, default, allowed values, doc (for the docs)."""
    lines = ["| option | default | allowed | meaning |", "|---|---|---|---|"]
    for name, s in _SPECS.items():
        allowed = s.describe().replace("|", "\\|")
        lines.append(f"| `{name}` | `{_DEFAULTS[name]!r}` | {allowed} | {s.doc} |")
    return "\n".join(lines)


_SPECS: dict[str, OptionSpec] = {f.name: f.metadata["spec"] for f in fields(RunOptions)}
_DEFAULTS: dict[str, Any] = {f.name: f.default for f in fields(RunOptions)}

__all__ = [
    "IRREGULARITY_LEVELS",
    "OptionSpec",
    "RunOptions",
    "axis_fields",
    "build",
    "check_option",
    "default",
    "numpydoc_section",
    "option_names",
    "options_table",
    "parse_assignments",
    "passthrough_fields",
    "spec",
    "with_option_keywords",
]
