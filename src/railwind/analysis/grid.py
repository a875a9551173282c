"""The declarative sweep grid: the paper's study by default, from flags or a TOML file.

A TOML grid uses the field names of :class:`SweepGrid` at top level, lists for the axes::

    speeds_kmh = [60, 100, 140]
    angles_deg = [0, 90]            # 0 = no wind (the paper's reference line)
    wind_speed_ms = 17.2
    irregularities = ["none", "low"]
    creep = ["nonlinear"]
    seeds = [0, 1, 2]
    eval_length_m = 500.0

Any other key is an error that names it and lists the allowed keys.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from railwind.analysis._config import SimOptions, option_tuple
from railwind.analysis.case import Case
from railwind.errors import ParameterError, check_choice

#: The paper's speeds, 60-300 km/h in steps of 20 (Figures 10-14).
PAPER_SPEEDS_KMH: tuple[float, ...] = tuple(float(v) for v in range(60, 301, 20))
#: The paper's angles of attack; 0 is the no-wind reference.
PAPER_ANGLES_DEG: tuple[float, ...] = (0.0, 30.0, 60.0, 90.0)
#: The paper's mean wind speed [m/s].
PAPER_WIND_MS = 17.2


@dataclass(frozen=True)
class SweepGrid(SimOptions):
    """A full-factorial grid of :func:`railwind.simulate` runs.

    The axes (lists) are ``speeds_kmh``, ``angles_deg``, ``wind_speed_ms``, ``irregularities``,
    ``creep``, ``seeds`` and ``wind_to``; the other fields (see
    :class:`~railwind.analysis._config.SimOptions`) are passed to every run. The defaults are the
    paper's grid: 13 speeds x 4 angles x 2 irregularity settings x 2 creep models = 208 cases.

    Attributes
    ----------
    speeds_kmh : tuple of float
        Vehicle speeds [km/h], each in [3.6, 1000].
    angles_deg : tuple of float
        Wind angles of attack [deg], each in [0, 180]; with ``calm_at_zero_angle`` 0 means no
        wind (the paper's reference line).
    wind_speed_ms : tuple of float
        Mean wind speeds U [m/s], each in [0, 60].
    irregularities : tuple of {"none", "low", "high"}
    creep : tuple of {"linear", "nonlinear", "paper"}
    seeds : tuple of int
        Seeds of irregularities and turbulence (>= 0).
    wind_to : tuple of {1, -1}
        Wind directions: +1 blows towards the outer rail (the switch sets' default), -1 the
        other way (spec §14.7).
    limit_set : str
        The limit set whose verdict the terminal summary reports (every set is evaluated and
        stored in the table): ``paper``, ``en14363``, ``en14067`` or ``jnr``.
    calm_at_zero_angle : bool
        Angle 0 runs without wind (U = 0), as the paper's "no wind load" line.
    """

    speeds_kmh: tuple[float, ...] = PAPER_SPEEDS_KMH
    angles_deg: tuple[float, ...] = PAPER_ANGLES_DEG
    wind_speed_ms: tuple[float, ...] = (PAPER_WIND_MS,)
    irregularities: tuple[str, ...] = ("none", "low")
    creep: tuple[str, ...] = ("linear", "nonlinear")
    seeds: tuple[int, ...] = (0,)
    wind_to: tuple[int, ...] = (1,)
    limit_set: str = "paper"
    calm_at_zero_angle: bool = True

    #: The axes and the run option each one lists, in table order (the first varies slowest).
    #: A new axis is a field above and an entry here (or both in a subclass).
    AXES: ClassVar[dict[str, str]] = {
        "irregularities": "irregularities",
        "creep": "creep",
        "angles_deg": "wind_angle_deg",
        "wind_speed_ms": "wind_speed_ms",
        "wind_to": "wind_to",
        "seeds": "seed",
        "speeds_kmh": "speed_kmh",
    }
    #: Axes a curve of the summary and the figures runs along (the others tell curves apart).
    ALONG_CURVE: ClassVar[tuple[str, ...]] = ("seeds", "speeds_kmh")
    LIST_FIELDS: ClassVar[tuple[str, ...]] = tuple(AXES)

    def __post_init__(self) -> None:
        from railwind import criteria

        for name, option in self.AXES.items():
            self._set(name, option_tuple(name, getattr(self, name), option))
        check_choice("limit_set", self.limit_set, tuple(criteria.LIMIT_SETS))
        if not isinstance(self.calm_at_zero_angle, bool):
            raise ParameterError(f"calm_at_zero_angle={self.calm_at_zero_angle!r} must be true or false")
        self._validate_sim_options()

    def cases(self) -> list[Case]:
        """The cases in table order (the order of :attr:`AXES`: irregularities, creep, angle,
        wind speed, direction, seed, speed), calm duplicates removed; each is
        :meth:`Case.canonical`."""
        out: list[Case] = []
        seen: set[str] = set()
        opts = self.sim_options()
        for values in itertools.product(*(getattr(self, axis) for axis in self.AXES)):
            run = dict(zip(self.AXES.values(), values, strict=True))
            if run["wind_angle_deg"] == 0.0 and self.calm_at_zero_angle:
                run["wind_speed_ms"] = 0.0
            case = Case(**{**opts, **run}).canonical()  # an axis overrides the pass-through value
            k = case.key()
            if k not in seen:
                seen.add(k)
                out.append(case)
        return out

    @classmethod
    def curve_columns(cls) -> list[str]:
        """Table columns that tell the curves of the summary apart: every axis but speed and seed,
        the wind angle last (the summary lists the angles of one setting together)."""
        cols = [cls.AXES[a] for a in cls.AXES if a not in cls.ALONG_CURVE and a != "angles_deg"]
        return [*cols, "wind_angle_deg"]


def load_grid(config: str | Path | None = None, **overrides: Any) -> SweepGrid:
    """The default grid, updated from a TOML file and then from ``overrides`` (flags).

    ``None`` overrides are ignored (a flag that was not given). Raises
    :class:`~railwind.errors.ParameterError` for an unknown key or a bad value.
    """
    grid = SweepGrid() if config is None else SweepGrid.from_toml(config)
    return grid.replace(**overrides)
