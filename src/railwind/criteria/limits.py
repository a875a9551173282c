"""Limit sets: the criterion record, the registry, the one verdict aggregation and its fingerprint.

A limit set is a :class:`LimitSet` whose ``evaluate(record)`` returns one :class:`Criterion` dict
per criterion; :func:`aggregate` turns those into the verdict of the set (all passed, the critical
criterion). Each set lives in its own module (:mod:`~railwind.criteria.paper`,
:mod:`~railwind.criteria.en14363`, :mod:`~railwind.criteria.en14067`,
:mod:`~railwind.criteria.jnr`) and registers itself on import with :func:`register_limit_set`.
"""

from __future__ import annotations

import hashlib
import inspect
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from numpy.typing import ArrayLike

from railwind.criteria.record import LoadRecord, Maximum
from railwind.errors import ParameterError, check_choice

__all__ = [
    "LIMIT",
    "LIMIT_QP",
    "LIMIT_OFFLOAD",
    "LIMIT_OVERTURN",
    "Criterion",
    "LimitSet",
    "LIMIT_SETS",
    "register_limit_set",
    "aggregate",
    "evaluate_limits",
    "registry_fingerprint",
    "external_limit_sets",
    "adopt_limit_sets",
]

#: Limit of the paper's three indices Q/P, dP/P_s and |D| (paper eq. 32a-c), also the Japanese
#: Q/P limit for durations >= 0.05 s [-]. The one place the 0.8 is written.
LIMIT: float = 0.8
#: Derailment quotient Q/P limit (paper eq. 32a), :data:`LIMIT` [-].
LIMIT_QP: float = LIMIT
#: Offload factor dP/P_s limit (paper eq. 32b), :data:`LIMIT` [-].
LIMIT_OFFLOAD: float = LIMIT
#: Overturn factor D limit (paper eq. 32c; Kunieda), :data:`LIMIT` [-].
LIMIT_OVERTURN: float = LIMIT


@dataclass(frozen=True)
class Criterion:
    """One criterion of a limit set evaluated on one run.

    Attributes
    ----------
    value : float
        The assessed quantity [``unit``].
    limit : float
        Its limit [``unit``].
    strict : bool
        True: passes if ``value < limit``; False: if ``value <= limit``.
    location : str
        Wheel, wheelset or bogie side of the value.
    time_s : float
        Sample time of the value [s].
    description : str
        How the value is defined.
    unit : str, default "-"
        Unit of value and limit.
    """

    value: float
    limit: float
    strict: bool
    location: str
    time_s: float
    description: str
    unit: str = "-"

    @classmethod
    def at(
        cls, m: Maximum, limit: float, *, strict: bool, description: str, scale: float = 1.0, unit: str = "-"
    ) -> Criterion:
        """The criterion on the located maximum ``m`` (its value divided by ``scale``)."""
        value = m.value if scale == 1.0 else m.value / scale
        return cls(value, limit, strict, m.where, m.time_s, description, unit)

    @property
    def passed(self) -> bool:
        return bool(self.value < self.limit if self.strict else self.value <= self.limit)

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable: ``value``, ``limit``, ``margin`` = limit - value (positive = safe),
        ``relative_margin`` = margin / limit, ``passed``, ``comparison``, ``unit``, ``location``,
        ``time_s``, ``description``."""
        return {
            "value": float(self.value),
            "limit": float(self.limit),
            "margin": float(self.limit - self.value),
            "relative_margin": float((self.limit - self.value) / self.limit),
            "passed": self.passed,
            "comparison": "<" if self.strict else "<=",
            "unit": self.unit,
            "location": self.location,
            "time_s": float(self.time_s),
            "description": self.description,
        }


@dataclass(frozen=True)
class LimitSet:
    """A named set of running-safety criteria.

    Attributes
    ----------
    name : str
        Registry key.
    title : str
        One line description.
    references : tuple of str
        Sources of the definitions and limits.
    criteria : tuple of str
        Names of the criteria the evaluator returns.
    needs_speed : bool
        Whether the evaluator reads the running speed (``LoadRecord.speed_ms``);
        :func:`evaluate_limits` then requires ``speed_ms``.
    evaluate : callable
        ``evaluate(record) -> {criterion: Criterion.as_dict() (plus set-specific keys)}``.
    """

    name: str
    title: str
    references: tuple[str, ...]
    criteria: tuple[str, ...]
    needs_speed: bool
    evaluate: Callable[[LoadRecord], dict[str, dict[str, Any]]]


#: Registry of limit sets by name; extend with :func:`register_limit_set`.
LIMIT_SETS: dict[str, LimitSet] = {}
#: The sets railwind.criteria registers itself (their code is in the store's code fingerprint).
_BUILTIN: dict[str, LimitSet] = {}


def register_limit_set(limit_set: LimitSet) -> LimitSet:
    """Add ``limit_set`` to :data:`LIMIT_SETS`; a name may be registered only once.

    The analyzer evaluates every registered set in every case row, and its results store keys
    each case with :func:`registry_fingerprint`, so a set registered here gets its own rows.
    """
    if limit_set.name in LIMIT_SETS:
        raise ParameterError(f"limit set {limit_set.name!r} is already registered")
    LIMIT_SETS[limit_set.name] = limit_set
    return limit_set


def _set_builtins(sets: tuple[LimitSet, ...]) -> None:
    """Put the package's own (already registered) sets first, in the order given, and record them
    as built-in (called once by ``railwind.criteria.__init__``)."""
    others = {k: v for k, v in LIMIT_SETS.items() if all(v is not s for s in sets)}
    LIMIT_SETS.clear()
    LIMIT_SETS.update({s.name: s for s in sets} | others)
    _BUILTIN.clear()
    _BUILTIN.update({s.name: s for s in sets})


def _limit_set_fingerprint(ls: LimitSet) -> dict[str, Any]:
    """The definition of ``ls``: its fields and the source of the evaluator's module."""
    f = ls.evaluate
    try:
        path = inspect.getsourcefile(f)
        source = Path(path).read_bytes() if path else b""
    except (OSError, TypeError):
        source = b""
    if not source:
        code = getattr(f, "__code__", None)  # no file (exec, REPL): the compiled function
        source = b"" if code is None else code.co_code + repr(code.co_consts).encode()
    return {
        "name": ls.name,
        "title": ls.title,
        "references": list(ls.references),
        "criteria": list(ls.criteria),
        "needs_speed": ls.needs_speed,
        "evaluate": f"{getattr(f, '__module__', '')}:{getattr(f, '__qualname__', type(f).__qualname__)}",
        "source_sha256": hashlib.sha256(source).hexdigest(),
    }


def registry_fingerprint() -> str | None:
    """Hash of the limit-set registry [16 hex], or None while it holds just the built-in sets.

    The built-in sets are covered by the store's code fingerprint (their source files are hashed),
    so they add nothing and the default case key stays as it was. A set registered from outside,
    a removed or replaced built-in, or a change of order (the row's column order) gives a hash of
    every set's definition: name, title, references, criteria, ``needs_speed``, the evaluator's
    qualified name and the SHA-256 of its module's source file. It is the same in every process
    that registers the same sets from the same files.
    """
    if list(LIMIT_SETS.items()) == list(_BUILTIN.items()):
        return None
    defs = [
        "builtin:" + name if _BUILTIN.get(name) is ls else _limit_set_fingerprint(ls)
        for name, ls in LIMIT_SETS.items()
    ]
    return hashlib.sha256(json.dumps(defs, sort_keys=True).encode()).hexdigest()[:16]


def external_limit_sets() -> tuple[LimitSet, ...]:
    """The registered sets that are not the package's own, in registry order (what a sweep sends
    its worker processes, which start with the built-in sets only)."""
    return tuple(ls for name, ls in LIMIT_SETS.items() if _BUILTIN.get(name) is not ls)


def adopt_limit_sets(sets: tuple[LimitSet, ...]) -> None:
    """Register ``sets`` in this process unless registered already (idempotent).

    A sweep worker calls it with the driving process's :func:`external_limit_sets`, so that its
    rows have the same columns and its case keys the same :func:`registry_fingerprint`. A set
    arrives pickled: its ``evaluate`` by reference, so its module must be importable in the
    worker (a function defined in a script's ``__main__`` is not).

    Raises
    ------
    ParameterError
        A set of the same name but another definition is registered here already.
    """
    for ls in sets:
        have = LIMIT_SETS.get(ls.name)
        if have is None:
            register_limit_set(ls)
        elif have != ls:
            raise ParameterError(
                f"limit set {ls.name!r} is registered differently in this process than in the driving process"
            )


def aggregate(crit: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The verdict of one limit set from its criteria (the output of ``LimitSet.evaluate``).

    Returns
    -------
    dict
        ``criteria`` (as given), ``passed`` (all criteria passed), ``critical`` (the criterion of
        smallest relative margin: margins of different criteria may differ in unit) and
        ``min_relative_margin``.
    """
    critical = min(crit, key=lambda k: crit[k]["relative_margin"])
    return {
        "criteria": crit,
        "passed": bool(all(c["passed"] for c in crit.values())),
        "critical": critical,
        "min_relative_margin": float(crit[critical]["relative_margin"]),
    }


def evaluate_limits(
    name: str,
    t_s: ArrayLike,
    P_N: ArrayLike,
    Q_N: ArrayLike,
    P_s_N: float,
    *,
    speed_ms: ArrayLike | None = None,
    window_start_s: float,
    dt_s: float,
    window_end_s: float | None = None,
) -> dict[str, Any]:
    """Evaluate a named limit set on one run.

    Parameters
    ----------
    name : str
        Key of :data:`LIMIT_SETS`: ``"paper"``, ``"en14363"``, ``"en14067"``, ``"jnr"``.
    t_s : array_like, shape (n,)
        Sample times [s], increasing at ``dt_s``.
    P_N, Q_N : array_like, shape (n, 8)
        Wheel vertical loads and lateral forces (track frame, +y outer) [N].
    P_s_N : float
        Static wheel load Q0 [N].
    speed_ms : float or array_like, shape (n,), optional
        Running speed [m/s] (the sliding means over track length); required by the sets with
        ``needs_speed`` (``en14363``).
    window_start_s : float
        Start of the statistics window [s].
    dt_s : float
        Sample step [s].
    window_end_s : float, optional
        End of the window [s]; default the last sample.

    Returns
    -------
    dict
        JSON-serialisable: ``limit_set``, ``title``, ``references``, ``window_s``, ``criteria``
        (per criterion the fields of :meth:`Criterion.as_dict`), and the verdict of
        :func:`aggregate`: ``passed``, ``min_relative_margin``, ``critical``.

    Raises
    ------
    ParameterError
        Unknown ``name`` (the message lists the valid names), a set that needs the speed without
        ``speed_ms``, or invalid input.

    Notes
    -----
    The definitions and simplifications of each set are in its module's docstring:
    :mod:`railwind.criteria.paper`, :mod:`railwind.criteria.en14363`,
    :mod:`railwind.criteria.en14067`, :mod:`railwind.criteria.jnr`.
    """
    check_choice("name", name, tuple(LIMIT_SETS))
    ls = LIMIT_SETS[name]
    if ls.needs_speed and speed_ms is None:
        raise ParameterError(f"limit set {name!r} needs the running speed: pass speed_ms [m/s]")
    rec = LoadRecord.from_arrays(
        t_s,
        P_N,
        Q_N,
        P_s_N,
        speed_ms=speed_ms,
        window_start_s=window_start_s,
        dt_s=dt_s,
        window_end_s=window_end_s,
    )
    verdict = aggregate(ls.evaluate(rec))
    return {
        "limit_set": ls.name,
        "title": ls.title,
        "references": list(ls.references),
        "window_s": [rec.window_s[0], rec.window_s[1]],
        "criteria": verdict["criteria"],
        "passed": verdict["passed"],
        "min_relative_margin": verdict["min_relative_margin"],
        "critical": verdict["critical"],
    }
