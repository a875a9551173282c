"""One case of a study: a frozen record, its content hash, and the pure function case -> row.

A :class:`Case` holds every input of one :func:`railwind.simulate` run (plus, for the
characteristic wind curves, a slowly ramped steady wind or a deterministic gust). :func:`run_case`
runs it and returns
a JSON-serialisable record whose ``row`` is one line of the tidy table: the grid fields, the
summary of ``railwind simulate --json`` (with the wheel and time of each maximum), and value,
margin and verdict of every criterion of every limit set in :data:`railwind.criteria.LIMIT_SETS`.

The row depends on nothing but the case (seeded randomness, strict-IEEE kernels), so a case run
in another process, on another Dask worker or after a resume gives a bit-identical row.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import railwind
from railwind.analysis.store import limit_set_key
from railwind.errors import strict_keywords
from railwind.options import RunOptions, default

#: Bump when the row layout or the meaning of a case changes: old store files then no longer
#: match any key and are recomputed instead of being mixed into a new table.
STORE_SCHEMA = 1

#: Outcomes that fail every limit set whatever the record's indices say (the small-angle model
#: is meaningless after them, spec §9.3 and §13).
FAILED_OUTCOMES = ("overturned", "derailed", "diverged", "error")

#: Wind inputs a case can have (see :class:`Case`).
WIND_PROFILES = ("standard", "slow_ramp", "gust")

#: Leading table columns, in this order (the grid fields of the issue).
GRID_COLUMNS = ("speed_kmh", "wind_angle_deg", "wind_speed_ms", "irregularities", "creep", "seed", "wind_to")
#: Then the verdict and the three headline indices: the maximum with its wheel and time, and
#: beside it the settled value (mean over the end of the window) with its wheel.
HEADLINE_COLUMNS = ("outcome", "safe") + tuple(
    col
    for k in ("derailment_quotient", "offload_factor", "overturn_factor")
    for col in (f"max_{k}", f"max_{k}_wheel", f"max_{k}_time_s", f"settled_{k}", f"settled_{k}_wheel")
)


@dataclass(frozen=True)
class Case(RunOptions):
    """Every input of one run: the :class:`~railwind.options.RunOptions` and the wind profile.

    The run options come first, in their order (``Case(60, 90, 17.2, "low", "linear", 0)`` is
    speed, wind angle, wind speed, irregularities, creep and seed), validated on creation.

    Attributes
    ----------
    wind_profile : {"standard", "slow_ramp", "gust"}
        ``standard``: :func:`railwind.simulate`'s wind (mean + optional turbulence, cosine ramp
        of ``wind_ramp_s``). ``slow_ramp``: steady mean wind ramped in over ``ramp_s`` and the
        statistics window after it (:func:`run_slow_ramp`). ``gust``: the Chinese-hat gust of
        :func:`railwind.physics.wind.chinese_hat_gust` on the mean wind (:func:`run_gust`).
        Both non-standard profiles have no turbulence.
    ramp_s : float or None
        Ramp of the ``slow_ramp`` profile [s]; None = :data:`SLOW_RAMP_S`.
    gust_peak_factor : float or None
        Peak factor g of the gust; None = Davenport's 10-min peak of the 1-s mean.
    gust_time_constant_s : float or None
        Time constant T of the gust [s]; None = the integral time scale of u.
    """

    wind_profile: str = "standard"
    ramp_s: float | None = None
    gust_peak_factor: float | None = None
    gust_time_constant_s: float | None = None

    def __post_init__(self) -> None:
        from railwind.errors import check_choice

        super().__post_init__()
        check_choice("wind_profile", self.wind_profile, WIND_PROFILES)
        # Normalise numeric types so that 60 and 60.0 give the same key.
        for name in ("ramp_s", "gust_peak_factor", "gust_time_constant_s"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, float(v))

    def canonical(self) -> Case:
        """The same physics with the inputs that cannot matter normalised away.

        In calm air (U = 0) :func:`railwind.simulate` ignores the angle and draws no turbulence,
        and any wind profile on U = 0 is calm, so every calm case of a study maps to one key and
        runs once; parameters of a profile not in use are dropped.
        """
        if self.wind_speed_ms == 0.0:
            return self.replace(
                wind_angle_deg=0.0,
                turbulence=False,
                wind_profile="standard",
                ramp_s=None,
                gust_peak_factor=None,
                gust_time_constant_s=None,
            )
        if self.wind_profile == "gust":
            return self.replace(turbulence=False, ramp_s=None)
        if self.wind_profile == "slow_ramp":
            return self.replace(turbulence=False, gust_peak_factor=None, gust_time_constant_s=None)
        return self.replace(ramp_s=None, gust_peak_factor=None, gust_time_constant_s=None)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Case:
        return cls(**d)

    def key(self) -> str:
        """Content hash of the case, the store schema and the model's code [16 hex].

        The code fingerprint (:func:`code_fingerprint`) makes the store a cache that cannot
        serve rows of an older model: after any change to the physics, the criteria or the row
        layout every case is computed again. :func:`~railwind.analysis.store.limit_set_key` adds
        the limit sets registered from outside the package (their rows differ).
        """
        return case_key(self.key_dict(), code_fingerprint())

    def label(self) -> str:
        """A short readable name (file names of recordings, error messages)."""
        creep = self.creep or "default"
        wt = "" if self.wind_to is None else f"_to{self.wind_to:+d}"
        g = "" if self.wind_profile == "standard" else f"_{self.wind_profile}"
        return (
            f"v{self.speed_kmh:g}_a{self.wind_angle_deg:g}_U{self.wind_speed_ms:g}{wt}{g}_"
            f"{self.irregularities}_{creep}_s{self.seed}_{self.key()[:8]}"
        )

    def simulate_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`railwind.simulate` (the run options)."""
        return self.run_options().to_dict()

    @property
    def estimated_steps(self) -> float:
        """Rough cost (RK4 steps) for scheduling the longest cases first."""
        dt = self.dt_s or 5e-4
        v = self.speed_kmh / 3.6
        dur = self.duration_s
        if dur is None:
            dur = (self.eval_length_m + 60.0) / v + self.wind_ramp_s
        return dur / dt


def case_key(case: dict[str, Any], code: str) -> str:
    """The store key [16 hex] of a case's :meth:`~railwind.options.RunOptions.key_dict` under
    the code fingerprint ``code``: a hash of the store schema, the package version, the code and
    the case, plus the limit sets registered from outside the package
    (:func:`~railwind.analysis.store.limit_set_key`, empty for the built-in sets), so a key
    changes exactly when one of them does."""
    payload = {
        "schema": STORE_SCHEMA,
        "railwind": railwind.__version__,
        "code": code,
        "case": case,
        **limit_set_key(),
    }
    text = json.dumps(payload, sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of the source that determines a row: physics, simulate, criteria, the run options,
    this module and the shipped coefficient tables [16 hex]."""
    root = Path(railwind.__file__).parent
    files = [*(root / "physics").glob("*.py"), root / "simulation.py", *(root / "criteria").glob("*.py")]
    files = sorted([*files, root / "options.py", Path(__file__), *(root / "data").glob("aero_*.csv")])
    h = hashlib.sha256()
    for f in files:
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


# ---------------------------------------------------------------------------------------------
# Running a case
# ---------------------------------------------------------------------------------------------


def simulate_wind_series(
    speed_kmh: float,
    wind_along: Callable[[np.ndarray, float, float], np.ndarray],
    *,
    duration: Callable[[float, float], float],
    wind_angle_deg: float = 90.0,
    window_delay_s: float = 0.0,
    **kwargs: Any,
):
    """:func:`railwind.simulate` with a given horizontal wind time series instead of U + u.

    Parameters
    ----------
    speed_kmh : float
        Vehicle speed [km/h].
    wind_along : callable
        ``wind_along(t_s, t_ramp_s, t_window_s)`` -> horizontal wind speed [m/s] at the sample
        times ``t_s`` (step :data:`railwind.simulation.WIND_DT_S`), before the ``wind_ramp_s``
        cosine ramp that starts at ``t_ramp_s``; ``t_window_s`` is the start of the statistics window.
    duration : callable
        ``duration(t_ramp_s, t_window_s)`` -> simulated time [s] (``t_window_s`` includes
        ``window_delay_s``).
    wind_angle_deg : float
        Wind angle [deg].
    window_delay_s : float
        Open the statistics window this much later than ``simulate`` would [s] (after a
        longer ramp of the series itself).
    **kwargs
        The other :func:`railwind.simulate` keywords (``turbulence`` is ignored: the series is
        the whole horizontal wind; the vertical component is zero).

    Returns
    -------
    railwind.simulation.SimulationResult
    """
    return prepare_wind_series(
        speed_kmh,
        wind_along,
        duration=duration,
        wind_angle_deg=wind_angle_deg,
        window_delay_s=window_delay_s,
        **kwargs,
    ).run()


def prepare_wind_series(
    speed_kmh: float,
    wind_along: Callable[[np.ndarray, float, float], np.ndarray],
    *,
    duration: Callable[[float, float], float],
    wind_angle_deg: float = 90.0,
    window_delay_s: float = 0.0,
    **kwargs: Any,
):
    """:func:`simulate_wind_series` up to the integration (a
    :class:`~railwind.simulation.PreparedRun`; same parameters)."""
    from railwind.simulation import prepare_simulation, schedule

    kwargs.pop("turbulence", None)
    name = kwargs.get("preset", kwargs.get("preset_name", "appendix2"))
    ramp = kwargs.get("wind_ramp_s", default("wind_ramp_s"))
    t_ramp, t_window = schedule(speed_kmh, kwargs.get("params"), preset_name=name, wind_ramp_s=ramp)
    t_window += float(window_delay_s)
    return prepare_simulation(
        speed_kmh,
        wind_angle_deg=wind_angle_deg,
        wind_series=wind_along,
        window_delay_s=window_delay_s,
        duration_s=float(duration(t_ramp, t_window)),
        on_divergence="report",
        **kwargs,
    )


def gust_timing(case: Case) -> tuple[float, float, float]:
    """(peak factor g, time constant T [s], lead time from the window start to the peak [s])."""
    from railwind.physics.wind import gust_peak_factor, integral_time_scale_u

    U = case.wind_speed_ms
    g = gust_peak_factor(U) if case.gust_peak_factor is None else case.gust_peak_factor
    T = integral_time_scale_u(U) if case.gust_time_constant_s is None else case.gust_time_constant_s
    # The peak comes 4 T after the window opens (the hat is then within 2 % of the mean at the
    # window start) but at least 2 s, so the vehicle has settled on the mean wind first.
    return float(g), float(T), max(4.0 * T, 2.0)


def run_gust(case: Case):
    """Simulate ``case`` under the Chinese-hat gust (:func:`prepare_gust`, then run)."""
    return prepare_gust(case).run()


def prepare_gust(case: Case):
    """The run (:class:`~railwind.simulation.PreparedRun`) of ``case`` under the Chinese-hat
    gust on its mean wind speed.

    The mean wind U ramps in with the cosine of ``wind_ramp_s``; the gust
    ``U + g I_u U exp(-|t - t_p| / T)`` (:func:`railwind.physics.wind.chinese_hat_gust`) peaks
    ``max(4 T, 2 s)`` after the statistics window opens, and the run ends ``5 T`` after the peak
    (0.7 % of the amplitude left). The statistics window therefore covers the approach, the gust
    and its decay; ``eval_length_m`` only fixes the track length of the irregularities.
    """
    from railwind.physics.wind import chinese_hat_gust

    U = case.wind_speed_ms
    g, T, lead = gust_timing(case)

    def along(tw: np.ndarray, t_ramp: float, t_window: float) -> np.ndarray:
        return chinese_hat_gust(tw, U, t_peak_s=t_window + lead, peak_factor=g, time_constant_s=T)

    kw = case.simulate_kwargs()
    kw.pop("turbulence")
    kw.pop("duration_s")
    return prepare_wind_series(
        kw.pop("speed_kmh"),
        along,
        duration=lambda t_ramp, t_window: t_window + lead + 5.0 * T,
        **kw,
    )


#: Default ramp of the ``slow_ramp`` (steady) wind [s]: several periods of the car-body roll and
#: sway modes, so the ramp excites no overshoot (a 1.5 s ramp overshoots the settled wheel
#: unloading by up to 0.3 at 60 km/h; 5 s leaves < 0.01, measured on the default preset).
SLOW_RAMP_S = 5.0


def run_slow_ramp(case: Case):
    """Simulate ``case`` under a steady mean wind brought in slowly (:func:`prepare_slow_ramp`)."""
    return prepare_slow_ramp(case).run()


def prepare_slow_ramp(case: Case):
    """The run (:class:`~railwind.simulation.PreparedRun`) of ``case`` under a steady mean
    wind brought in slowly.

    The mean wind U ramps in over ``ramp_s`` (cosine, times the standard 1.5 s cosine that
    starts at the same time); the statistics window opens when the ramp ends and covers
    ``eval_length_m`` of track. The maxima are then those of the settled response to the steady
    wind, including any self-excited oscillation it triggers, but not the overshoot of a
    sudden onset.
    """
    from railwind.physics.wind import cosine_ramp

    U = case.wind_speed_ms
    T = SLOW_RAMP_S if case.ramp_s is None else case.ramp_s
    kw = case.simulate_kwargs()
    kw.pop("turbulence")
    kw.pop("duration_s")
    v_ms = case.speed_kmh / 3.6
    delay = max(T - case.wind_ramp_s, 0.0)  # simulate's window opens wind_ramp_s after the ramp start
    return prepare_wind_series(
        kw.pop("speed_kmh"),
        lambda tw, t_ramp, t_window: U * cosine_ramp(tw, t_ramp, T),
        duration=lambda t_ramp, t_window: t_window + case.eval_length_m / v_ms,
        window_delay_s=delay,
        **kw,
    )


@strict_keywords
def simulate_case(case: Case, *, keep_states: bool = True):
    """The :class:`~railwind.simulation.SimulationResult` of ``case`` (divergence reported).

    ``keep_states=False`` lets :func:`railwind.simulate` skip recording the 62 states at every
    step (about 10 % of a run); the row needs only the loads.
    """
    return prepare_case(case, keep_states=keep_states).run()


@strict_keywords
def prepare_case(case: Case, *, keep_states: bool = True):
    """:func:`simulate_case` up to the integration: the
    :class:`~railwind.simulation.PreparedRun` of ``case`` (track, initial state, wind)."""
    if case.wind_speed_ms > 0.0 and case.wind_profile == "gust":
        return prepare_gust(case)
    if case.wind_speed_ms > 0.0 and case.wind_profile == "slow_ramp":
        return prepare_slow_ramp(case)
    from railwind.simulation import prepare_simulation

    return prepare_simulation(options=case.run_options(), on_divergence="report", record_state=keep_states)


def _flatten(summary: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in summary.items():
        if isinstance(v, (list, tuple)):
            if len(v) == 2 and k.endswith("_s"):
                out[f"{k[:-2]}_start_s"], out[f"{k[:-2]}_end_s"] = v
            else:
                out[k] = json.dumps(v)
        else:
            out[k] = v
    return out


def limit_columns(result, case: Case) -> dict[str, Any]:
    """Value, margin and verdict of each criterion of each limit set, as flat columns.

    ``<set>_<criterion>_value`` / ``_margin`` (limit - value, positive = safe) / ``_passed``,
    ``<set>_passed``
    (all criteria passed and no failed outcome, :data:`FAILED_OUTCOMES`), ``<set>_critical``
    (criterion of smallest relative margin) and ``<set>_min_relative_margin``.
    """
    from railwind import criteria

    s = result.summary
    cols: dict[str, Any] = {}
    failed = s["outcome"] in FAILED_OUTCOMES
    rec = None
    if s["outcome"] != "diverged" and result.t_s.size > 1:
        # One LoadRecord for all sets: validating and windowing the (n, 8) arrays once instead
        # of once per set saves ~30 % of the criteria time (~8 % of a case).
        rec = result.load_record()
    for name, ls in criteria.LIMIT_SETS.items():
        ev = None
        if rec is not None:
            try:
                ev = criteria.aggregate(ls.evaluate(rec))
            except railwind.ParameterError:
                ev = None  # e.g. a record too short for a 2 m sliding mean after an early overturn
        for crit in ls.criteria:
            c = None if ev is None else ev["criteria"].get(crit)
            cols[f"{name}_{crit}_value"] = None if c is None else c["value"]
            cols[f"{name}_{crit}_margin"] = None if c is None else c["margin"]
            cols[f"{name}_{crit}_passed"] = bool(c is not None and c["passed"] and not failed)
        cols[f"{name}_passed"] = bool(ev is not None and ev["passed"] and not failed)
        cols[f"{name}_critical"] = None if ev is None else ev["critical"]
        cols[f"{name}_min_relative_margin"] = None if ev is None else ev["min_relative_margin"]
    return cols


def case_row(case: Case, result) -> dict[str, Any]:
    """The table row of ``case`` from its simulation ``result`` (JSON-serialisable)."""
    s = _flatten(result.summary)
    row: dict[str, Any] = {k: s.pop(k, getattr(case, k, None)) for k in GRID_COLUMNS}
    row.update({k: s.pop(k, None) for k in HEADLINE_COLUMNS})
    row.update(s)
    row["wind_profile"] = case.wind_profile
    row["error"] = None
    row.update(limit_columns(result, case))
    row["case_key"] = case.key()
    return _jsonable(row)


def is_model_failure(exc: Exception) -> bool:
    """True for the ParameterError simulate() raises when a run ends (overturns) within one
    0.05 s averaging window of the statistics window start: a result of valid inputs, not bad
    input. Recognised by its message until simulate() reports it as an outcome."""
    return "statistics window" in str(exc) and "samples" in str(exc)


def error_row(case: Case, message: str) -> dict[str, Any]:
    """The row of a case that could not be simulated: outcome ``error``, unsafe, no indices."""
    from railwind import criteria

    row: dict[str, Any] = {k: getattr(case, k) for k in GRID_COLUMNS}
    row.update({k: None for k in HEADLINE_COLUMNS})
    row.update(outcome="error", safe=False, error=message, wind_profile=case.wind_profile)
    for name, ls in criteria.LIMIT_SETS.items():
        for crit in ls.criteria:
            row[f"{name}_{crit}_passed"] = False
        row[f"{name}_passed"] = False
    row["case_key"] = case.key()
    return row


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, float) and math.isnan(v):
            v = None  # JSON has no NaN; the table turns None back into NaN
        out[k] = v
    return out


@strict_keywords
def run_case(
    case: Case, *, rrd_path: str | os.PathLike | None = None, rrd_unsafe_only: bool = False
) -> dict[str, Any]:
    """Run one case: the pure function case -> record (``key``, ``case``, ``row``, ``meta``).

    Parameters
    ----------
    case : Case
        The inputs.
    rrd_path : path, optional
        Record the run with :func:`railwind.telemetry.record_result` to this ``.rrd`` file.
    rrd_unsafe_only : bool
        Record only if the case is unsafe (``safe`` false in the row).

    Returns
    -------
    dict
        ``row`` is a pure function of ``case``; ``meta`` (wall time, process, host, recording)
        is not, and stays out of the table.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    return case_record(
        case,
        lambda: simulate_case(case, keep_states=rrd_path is not None),
        started=(t0, c0),
        rrd_path=rrd_path,
        rrd_unsafe_only=rrd_unsafe_only,
    )


def case_record(
    case: Case,
    compute: Callable[[], Any],
    *,
    started: tuple[float, float],
    rrd_path: str | os.PathLike | None = None,
    rrd_unsafe_only: bool = False,
    meta: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The record of ``case`` from ``compute()`` -> its SimulationResult (what :func:`run_case`
    returns; the batched runner passes the ``finish`` of a lane).

    ``started`` is (``time.perf_counter()``, ``time.process_time()``) at the start of the case's
    work; ``meta`` adds entries to the record's meta. A model failure on valid inputs (the
    equilibrium did not converge, or an overturn right at the window start) gives an unstored
    ``error`` row; another :class:`~railwind.errors.ParameterError` (a real input error) is raised.
    """
    from railwind.errors import ParameterError, SimulationDiverged

    t0, c0 = started
    # The code fingerprint lets the driver refuse rows from a worker running other code.
    meta = {"pid": os.getpid(), "host": socket.gethostname(), "code": code_fingerprint(), **(meta or {})}
    try:
        result = compute()
    except (SimulationDiverged, ParameterError) as exc:
        if isinstance(exc, ParameterError) and not is_model_failure(exc):
            raise  # a real input error (e.g. dt too large at this speed): stop the study
        # The model failed on valid inputs (the quasi-static equilibrium did not converge, or the
        # vehicle overturned within 0.05 s of the window start and simulate() could not
        # summarise): report it as a row, but do not store it, so a fixed model computes it.
        row = error_row(case, f"{type(exc).__name__}: {exc}")
        meta["elapsed_s"] = time.perf_counter() - t0
        return {
            "key": case.key(),
            "case": case.to_dict(),
            "row": row,
            "columns": list(row),
            "meta": meta,
            "store": False,
        }
    row = case_row(case, result)
    # wall and CPU time: on a shared machine only the CPU time measures the case's own cost
    meta["elapsed_s"], meta["cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    if rrd_path is not None and (not rrd_unsafe_only or not row["safe"]):
        try:
            from railwind.telemetry import record_result

            meta["rrd"] = str(record_result(result, Path(rrd_path)))
        except Exception as exc:  # a broken recording must not lose the computed row
            meta["rrd_error"] = f"{type(exc).__name__}: {exc}"
    # The store writes JSON with sorted keys; "columns" keeps the row's column order.
    return {"key": case.key(), "case": case.to_dict(), "row": row, "columns": list(row), "meta": meta}
