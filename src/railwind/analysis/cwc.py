"""Characteristic wind curves (CWC): the mean wind speed at which a criterion is just reached.

Method
------
For every vehicle speed V, wind angle theta, wind direction (``wind_to`` = +1 and -1, spec
§14.7) and seed, the critical mean wind speed U_crit is bracketed in ``[0, u_max_ms]`` and found
by bisection on the verdict of the chosen limit set (default ``en14067``: the mean wheel
unloading of one side of one bogie, 1 - (P_front + P_rear) / (2 P_s), reaches 0.9):

1. run U = 0 and U = ``u_max_ms``; a chain unsafe in calm air has U_crit = 0
   (``unsafe_without_wind``), one still safe at ``u_max_ms`` has U_crit >= ``u_max_ms``
   (``safe_at_u_max``, NaN in the table);
2. halve ``[U_safe, U_unsafe]`` until it is narrower than ``tol_ms``; U_crit is its midpoint and
   the table carries both ends (``u_safe_ms`` ran safe, ``u_unsafe_ms`` ran unsafe).

All chains advance together, one round of midpoints at a time, so each round runs in parallel
on the local pool or the Dask cluster, and every evaluation is a stored case: an interrupted
``railwind cwc`` resumes without recomputing. The reported curve is, per (V, theta), the worse of
the two wind directions (and of the seeds).

Wind scenarios
--------------
``steady`` (default)
    Steady mean wind, ramped in over ``ramp_s`` (5 s) so the onset excites no overshoot; the
    statistics window (``eval_length_m``) starts after the ramp. The maximum is that of the
    settled response, including a self-excited oscillation (flange contact, hunting) that the
    steady wind may trigger.
``step``
    Mean wind switched on with :func:`railwind.simulate`'s 1.5 s cosine, no turbulence:
    exactly ``railwind simulate --no-turbulence``. The onset overshoot of the car-body roll is
    included (up to +0.3 of wheel unloading at 60 km/h), which makes these curves lower.
``turbulent``
    Mean wind plus Simiu-Scanlan turbulence of the given seed(s); the same seed at every U, so
    the bisection follows one realisation (a noisy verdict otherwise breaks bisection).
``gust``
    The Chinese-hat gust of :func:`railwind.physics.wind.chinese_hat_gust` on the mean wind
    (peak g I_u U above U, time constant T_u; see :func:`railwind.analysis.case.run_gust`).

Differences from EN 14067-6
---------------------------
* The gust is an approximation of the standard's Chinese-hat scenario (its constants could not
  be retrieved): amplitude from Davenport's peak factor of the 1-s mean, exponential shape with
  the integral time scale, seen at a fixed point (no spatial gust the train runs through).
* The criterion is the maximum of the unfiltered record over the window; the standard prescribes
  a low-pass filter and its own averaging of the unloading signal. Unfiltered maxima are
  conservative (lower U_crit).
* The standard evaluates the windward wheels; here both sides of both bogies are evaluated
  (the windward side is the critical one whenever the wind dominates).
* The curves are per wind angle theta between track and wind (the default) at the given curve
  radius and cant; the standard also gives curves over the apparent-wind yaw angle. With the
  default sin^2 coefficient tables the loads do not depend on the vehicle speed through the yaw
  (spec §14.8), so such curves need measured coefficients C(beta); not provided here.
* The wind is the mean wind at 4 m (the turbulence model's reference height), not a 10 m wind.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from railwind.analysis._config import SimOptions, option_tuple
from railwind.analysis.case import Case
from railwind.analysis.engine import Engine
from railwind.analysis.progress import Progress
from railwind.analysis.runner import execute, open_study
from railwind.analysis.tables import tidy_frame, write_table
from railwind.errors import ParameterError, check_choice, check_range, strict_keywords
from railwind.options import check_option, spec

SCENARIOS = ("steady", "step", "turbulent", "gust")


@dataclass(frozen=True)
class CWCConfig(SimOptions):
    """A characteristic-wind-curve study.

    Attributes
    ----------
    speeds_kmh : tuple of float
        Vehicle speeds [km/h].
    angles_deg : tuple of float
        Wind angles [deg] in (0, 180].
    scenario : {"steady", "step", "turbulent", "gust"}
        Wind model (see the module docstring).
    criterion : str
        Limit set whose verdict defines "reached": ``en14067`` (default), ``paper``,
        ``en14363``, ``jnr``.
    wind_to : tuple of {1, -1}
        Directions evaluated; the curve is the worse (spec §14.7: both by default).
    irregularities : {"none", "low", "high"}
        Irregularity level (default none: the standard's curves are for the vehicle alone).
    creep : {"nonlinear", "linear", "paper"}
        Creep law.
    seeds : tuple of int
        Seeds (irregularities, turbulence); the curve is the worst over them.
    u_max_ms : float
        Upper end of the bracket [m/s] (at most 60, the simulator's range).
    tol_ms : float
        Width of the final bracket [m/s].
    ramp_s : float or None
        Ramp of the ``steady`` wind [s] (None: 5 s).
    gust_peak_factor, gust_time_constant_s : float or None
        Gust constants (None: from the turbulence spectrum).
    eval_length_m : float
        Statistics window [m] for steady and turbulent wind (default 500 m: the quasi-static
        response has settled and a wind-triggered hunting cycle, if any, has developed).

    The inherited ``turbulence`` field is not used: ``scenario`` decides.
    """

    speeds_kmh: tuple[float, ...] = (60.0, 100.0, 140.0, 180.0, 220.0, 260.0, 300.0)
    angles_deg: tuple[float, ...] = (90.0, 60.0, 30.0)
    scenario: str = "steady"
    criterion: str = "en14067"
    wind_to: tuple[int, ...] = (1, -1)
    irregularities: str = "none"
    creep: str = "nonlinear"
    seeds: tuple[int, ...] = (0,)
    u_max_ms: float = 60.0
    tol_ms: float = 0.25
    ramp_s: float | None = None
    gust_peak_factor: float | None = None
    gust_time_constant_s: float | None = None
    eval_length_m: float = 500.0

    LIST_FIELDS: ClassVar[tuple[str, ...]] = ("speeds_kmh", "angles_deg", "wind_to", "seeds")

    def __post_init__(self) -> None:
        from railwind import criteria

        axes = {"speeds_kmh": "speed_kmh", "angles_deg": "wind_angle_deg", "wind_to": "wind_to"}
        for name, option in {**axes, "seeds": "seed"}.items():
            self._set(name, option_tuple(name, getattr(self, name), option))
        for name in ("irregularities", "creep"):
            self._set(name, check_option(name, getattr(self, name)))
        if self.creep is None:
            raise ParameterError(f"creep=None is not allowed; {spec('creep').describe()}")
        if 0.0 in self.angles_deg:
            raise ParameterError(
                "angles_deg must not contain 0: a wind along the track has no "
                "critical speed; allowed range (0, 180] deg"
            )
        check_choice("scenario", self.scenario, SCENARIOS)
        check_choice("criterion", self.criterion, tuple(criteria.LIMIT_SETS))
        u_max = check_range("u_max_ms", self.u_max_ms, 0.0, spec("wind_speed_ms").high, unit="m/s")
        self._set("u_max_ms", u_max)
        self._set("tol_ms", check_range("tol_ms", self.tol_ms, 0.0, self.u_max_ms, unit="m/s"))
        if self.ramp_s is not None:
            self._set("ramp_s", check_range("ramp_s", self.ramp_s, 0.0, 120.0, unit="s"))
        if self.gust_peak_factor is not None:
            self._set(
                "gust_peak_factor",
                check_range("gust_peak_factor", self.gust_peak_factor, 0.0, 10.0, low_inclusive=True),
            )
        if self.gust_time_constant_s is not None:
            self._set(
                "gust_time_constant_s",
                check_range("gust_time_constant_s", self.gust_time_constant_s, 0.0, 60.0, unit="s"),
            )
        self._validate_sim_options()

    def case(self, speed_kmh: float, angle_deg: float, wind_to: int, seed: int, U: float) -> Case:
        opts = self.sim_options()
        opts["turbulence"] = self.scenario == "turbulent"
        profile = {"steady": "slow_ramp", "gust": "gust"}.get(self.scenario, "standard")
        return Case(
            speed_kmh=speed_kmh,
            wind_angle_deg=angle_deg,
            wind_speed_ms=U,
            irregularities=self.irregularities,
            creep=self.creep,
            seed=seed,
            wind_to=wind_to,
            wind_profile=profile,
            ramp_s=self.ramp_s,
            gust_peak_factor=self.gust_peak_factor,
            gust_time_constant_s=self.gust_time_constant_s,
            **opts,
        ).canonical()


@dataclass
class _Chain:
    speed_kmh: float
    angle_deg: float
    wind_to: int
    seed: int
    lo: float = 0.0  # a wind speed that ran safe
    hi: float = math.nan  # a wind speed that ran unsafe
    status: str = "start"
    evals: int = 0
    value_lo: float | None = None
    value_hi: float | None = None


@dataclass
class CWCResult:
    """What :func:`run_cwc` produced.

    Attributes
    ----------
    summary : pandas.DataFrame
        One row per (speed, angle): ``u_crit_ms`` of the worse direction and seed,
        ``worse_wind_to``, ``status``.
    by_direction : pandas.DataFrame
        One row per (speed, angle, wind_to, seed): ``u_crit_ms``, ``u_safe_ms``,
        ``u_unsafe_ms``, ``status``, ``evaluations``, the criterion value at both ends.
    config : CWCConfig
    balance_speed_kmh : float
        Speed of zero cant deficiency [km/h].
    out : Path or None
    n_evaluations, n_computed : int
    wall_s : float
    files : list of Path
    """

    summary: Any
    by_direction: Any
    config: CWCConfig
    balance_speed_kmh: float
    out: Path | None
    n_evaluations: int
    n_computed: int
    wall_s: float
    files: list[Path] = field(default_factory=list)


def _verdict(record: dict[str, Any], criterion: str) -> tuple[bool | None, float | None]:
    """(exceeded, criterion value) of a stored case; ``(None, None)`` if the case could not be
    simulated (an ``error`` row is no verdict: reading it as unsafe put U_crit at 0)."""
    row = record["row"]
    if row.get("outcome") == "error":
        return None, None
    from railwind import criteria

    ls = criteria.LIMIT_SETS[criterion]
    crit = row.get(f"{criterion}_critical") or ls.criteria[0]
    return (not row[f"{criterion}_passed"]), row.get(f"{criterion}_{crit}_value")


@strict_keywords
def run_cwc(
    config: CWCConfig,
    out: str | os.PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    engine: Engine | None = None,
    progress: bool = True,
    plots: bool = True,
) -> CWCResult:
    """Compute characteristic wind curves (see the module docstring for the method).

    Parameters
    ----------
    config : CWCConfig
        The study.
    out : path
        Output folder: ``cases/`` (every evaluation, resumable), ``cwc.parquet|csv`` (per
        direction), ``cwc_summary.parquet|csv`` (the curve), ``figures/cwc.png``.
    workers, scheduler, dask_local, engine, progress, plots
        As in :func:`railwind.analysis.run_sweep`.

    Returns
    -------
    CWCResult
    """
    t0 = time.perf_counter()
    grid = itertools.product(config.speeds_kmh, config.angles_deg, config.wind_to, config.seeds)
    chains = [_Chain(v, a, wt, s) for v, a, wt, s in grid]
    where = dict(engine=engine, workers=workers, scheduler=scheduler, dask_local=dask_local)
    with open_study(out, config, "cwc.toml", "railwind cwc configuration", **where) as (eng, store, out_p):
        n_rounds = 2 + max(0, math.ceil(math.log2(config.u_max_ms / config.tol_ms)))
        bar = Progress(len(chains) * n_rounds, 0, desc="cwc", enabled=progress)
        before, computed, n_eval = store.keys(), set(), 0
        try:
            while asks := _next_asks(chains, config):
                cases = [config.case(c.speed_kmh, c.angle_deg, c.wind_to, c.seed, U) for c, U in asks]
                uniq = list({k.key(): k for k in cases}.values())
                computed |= {k.key() for k in uniq} - before
                records = dict(zip([k.key() for k in uniq], execute(uniq, store, eng), strict=True))
                n_eval += len(asks)
                bar.update(len(asks))
                results: dict[int, list[tuple[float, bool | None, float | None]]] = {}
                for (c, U), case in zip(asks, cases, strict=True):
                    verdict = _verdict(records[case.key()], config.criterion)
                    results.setdefault(id(c), []).append((U, *verdict))
                    c.evals += 1
                for c in chains:
                    if id(c) in results:
                        _advance(c, results[id(c)], config)
                bar.set_total(bar.done + _rounds_left(chains, config))
        finally:
            bar.close()
    return _cwc_result(config, chains, out_p, n_eval, len(computed), time.perf_counter() - t0, plots)


def _next_asks(chains: list[_Chain], config: CWCConfig) -> list[tuple[_Chain, float]]:
    """The next wind speeds of every unfinished chain: both bracket ends, then midpoints."""
    asks: list[tuple[_Chain, float]] = []
    for c in chains:
        if c.status == "start":
            asks += [(c, 0.0), (c, config.u_max_ms)]
        elif c.status == "bisect":
            asks.append((c, 0.5 * (c.lo + c.hi)))
    return asks


def _advance(c: _Chain, res: list[tuple[float, bool | None, float | None]], config: CWCConfig) -> None:
    """Update chain ``c`` with the verdicts ``(U, exceeded, value)`` of its last round."""
    if any(bad is None for _, bad, _ in res):
        c.status = "error"  # the model failed at this point: the chain stops here
        return
    if c.status == "start":
        (_, calm_bad, calm_v), (_, max_bad, max_v) = res
        if calm_bad:
            c.status, c.lo, c.hi, c.value_hi = "unsafe_without_wind", 0.0, 0.0, calm_v
        elif not max_bad:
            c.status, c.lo, c.value_lo = "safe_at_u_max", config.u_max_ms, max_v
        else:
            c.lo, c.hi, c.value_lo, c.value_hi = 0.0, config.u_max_ms, calm_v, max_v
            c.status = "bisect"
    else:
        U, bad, v = res[0]
        if bad:
            c.hi, c.value_hi = U, v
        else:
            c.lo, c.value_lo = U, v
    if c.status == "bisect" and c.hi - c.lo <= config.tol_ms:
        c.status = "converged"


def _rounds_left(chains: list[_Chain], config: CWCConfig) -> int:
    """Evaluations still to come (for the progress bar): rounds left of the widest bracket."""
    active = [c for c in chains if c.status == "bisect"]
    if not active:
        return 0
    left = max(math.ceil(math.log2((c.hi - c.lo) / config.tol_ms)) for c in active)
    return len(active) * max(left, 1)


def _cwc_result(
    config: CWCConfig,
    chains: list[_Chain],
    out_p: Path,
    n_eval: int,
    n_computed: int,
    wall_s: float,
    plots: bool,
) -> CWCResult:
    """The curves' tables (and figure) from the finished chains."""
    from railwind.physics.params import preset

    by_dir = tidy_frame([_chain_row(c, config) for c in chains])
    summary = _summarize(by_dir)
    vb = (
        preset(config.preset).balance_speed_ms(config.radius_m, config.cant_rad) * 3.6
        if math.isfinite(config.radius_m) and config.cant_rad > 0
        else math.nan
    )
    files = write_table(by_dir, out_p, "cwc") + write_table(summary, out_p, "cwc_summary")
    result = CWCResult(
        summary=summary,
        by_direction=by_dir,
        config=config,
        balance_speed_kmh=vb,
        out=out_p,
        n_evaluations=n_eval,
        n_computed=n_computed,
        wall_s=wall_s,
        files=files,
    )
    if plots:
        from railwind.analysis.plots import cwc_figure

        title = (
            f"characteristic wind curves: {config.scenario} wind, criterion {config.criterion}\n"
            f"irregularities {config.irregularities}, {config.creep} creep, "
            f"R = {config.radius_m:g} m, cant {config.cant_rad:g} rad, "
            f"preset {config.preset}"
        )
        files.append(cwc_figure(result, out_p / "figures" / "cwc.png", title=title))
    return result


def _chain_row(c: _Chain, cfg: CWCConfig) -> dict[str, Any]:
    if c.status == "converged":
        u = 0.5 * (c.lo + c.hi)
    elif c.status == "unsafe_without_wind":
        u = 0.0
    else:
        u = None  # >= u_max, or no verdict ("error")
    return {
        "speed_kmh": c.speed_kmh,
        "wind_angle_deg": c.angle_deg,
        "wind_to": c.wind_to,
        "seed": c.seed,
        "u_crit_ms": u,
        "u_safe_ms": None if c.status in ("unsafe_without_wind", "error") else c.lo,
        "u_unsafe_ms": None if c.status in ("safe_at_u_max", "error") else c.hi,
        "status": c.status,
        "evaluations": c.evals,
        "value_at_u_safe": c.value_lo,
        "value_at_u_unsafe": c.value_hi,
        "criterion": cfg.criterion,
        "scenario": cfg.scenario,
        "irregularities": cfg.irregularities,
        "creep": cfg.creep,
    }


def _summarize(by_dir):
    """Per (speed, angle): the worst (lowest U_crit) over directions and seeds."""
    import numpy as np

    rows = []
    for (v, a), g_all in by_dir.groupby(["speed_kmh", "wind_angle_deg"], sort=False):
        g = g_all[g_all["status"] != "error"]  # chains without a verdict do not vote
        if g.empty:
            rows.append(
                {
                    "speed_kmh": v,
                    "wind_angle_deg": a,
                    "u_crit_ms": float("nan"),
                    "worse_wind_to": 0,
                    "worse_seed": -1,
                    "status": "error",
                    "u_crit_mean_over_seeds_ms": float("nan"),
                }
            )
            continue
        u = g["u_crit_ms"].to_numpy(float)
        # NaN means "safe at u_max": worse than nothing only if every chain is NaN
        i = int(np.nanargmin(u)) if np.isfinite(u).any() else 0
        worst = g.iloc[i]
        rows.append(
            {
                "speed_kmh": v,
                "wind_angle_deg": a,
                "u_crit_ms": worst["u_crit_ms"],
                "worse_wind_to": int(worst["wind_to"]),
                "worse_seed": int(worst["seed"]),
                "status": worst["status"],
                "u_crit_mean_over_seeds_ms": float(
                    np.nanmean(g.groupby("seed")["u_crit_ms"].min().to_numpy(float))
                )
                if np.isfinite(u).any()
                else float("nan"),
            }
        )
    return tidy_frame(rows)
