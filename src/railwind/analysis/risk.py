"""Monte Carlo exceedance probabilities at an operating point, with Wilson 95 % intervals.

At a fixed vehicle speed, mean wind (speed, angle) and irregularity class, N independent seeds
draw N rail-irregularity and wind-turbulence realisations (``numpy.random.SeedSequence(base_seed)
.spawn(N)``; sample i has the same seed in both wind directions: common random numbers). Each
sample is a stored case, run on the same local/Dask machinery as the sweep, so a larger N reuses
the first N samples (the spawned seeds of a smaller N are a prefix of those of a larger N).

For each limit set (and each of its criteria) the estimate is p = k / N with k the number of
samples that fail it (a sample that overturns, derails or diverges fails every limit), and the
Wilson score interval (Wilson 1927), which unlike the normal approximation stays inside [0, 1]
and is informative at k = 0 and k = N:

    centre = (p + z^2 / 2N) / (1 + z^2 / N),
    half   = z / (1 + z^2 / N) * sqrt(p (1 - p) / N + z^2 / 4N^2),   z = 1.95996 (95 %).

Safety statements evaluate both wind directions and report the worse (spec §14.7).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from railwind.analysis._config import SimOptions, option_tuple
from railwind.analysis.batch import DEFAULT_BATCH_SIZE, check_batch_size
from railwind.analysis.case import FAILED_OUTCOMES, Case
from railwind.analysis.engine import Engine
from railwind.analysis.runner import execute_with_progress, open_study
from railwind.analysis.tables import tidy_frame, write_table
from railwind.errors import ParameterError, strict_keywords
from railwind.options import check_option

Z95 = 1.959963984540054  # two-sided 95 % normal quantile


@strict_keywords
def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion.

    Parameters
    ----------
    k : int
        Successes (exceedances), ``0 <= k <= n``.
    n : int
        Trials, >= 1.
    z : float
        Normal quantile (1.95996 for 95 %).

    Returns
    -------
    (lo, hi) : tuple of float
        Interval in [0, 1]; for k = 0 it is [0, z^2 / (n + z^2)], for k = n [n / (n + z^2), 1].

    References
    ----------
    E. B. Wilson, "Probable inference, the law of succession, and statistical inference",
    J. Am. Stat. Assoc. 22 (1927) 209-212. Brown, Cai & DasGupta, "Interval estimation for a
    binomial proportion", Statist. Sci. 16 (2001) 101-133 (why not the Wald interval).
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ParameterError(f"n={n!r} must be an integer >= 1")
    if isinstance(k, bool) or int(k) != k or not 0 <= k <= n:
        raise ParameterError(f"k={k!r} must be an integer in [0, n={n}]")
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n))
    lo, hi = max(0.0, centre - half), min(1.0, centre + half)
    # exact ends at k = 0 and k = n (round-off would leave 1e-17 instead of 0)
    if k == 0:
        lo = 0.0
    if k == n:
        hi = 1.0
    return lo, hi


def sample_seeds(base_seed: int, n: int) -> list[int]:
    """Seeds of ``n`` independent samples: ``SeedSequence(base_seed).spawn(n)``, one uint32 each.

    The seeds of a smaller ``n`` are a prefix of those of a larger ``n``.
    """
    children = np.random.SeedSequence(base_seed).spawn(n)
    return [int(c.generate_state(1, dtype=np.uint32)[0]) for c in children]


#: The fields of a :class:`RiskConfig` that fix the operating point of its cases.
_POINT = ("speed_kmh", "wind_angle_deg", "wind_speed_ms", "irregularities", "creep")


@dataclass(frozen=True)
class RiskConfig(SimOptions):
    """An operating point and the Monte Carlo budget.

    Attributes
    ----------
    speed_kmh : float
        Vehicle speed [km/h].
    wind_speed_ms : float
        Mean wind speed U [m/s].
    wind_angle_deg : float
        Wind angle [deg].
    irregularities : {"none", "low", "high"}
        Irregularity class.
    creep : {"nonlinear", "linear", "paper"}
    wind_to : tuple of {1, -1}
        Directions evaluated (both by default; the headline is the worse).
    n_samples : int
        Number of seeds N.
    base_seed : int
        Root of the seed sequence.
    """

    speed_kmh: float = 120.0
    wind_speed_ms: float = 10.0
    wind_angle_deg: float = 90.0
    irregularities: str = "low"
    creep: str = "nonlinear"
    wind_to: tuple[int, ...] = (1, -1)
    n_samples: int = 100
    base_seed: int = 0

    LIST_FIELDS: ClassVar[tuple[str, ...]] = ("wind_to",)

    def __post_init__(self) -> None:
        for name in ("speed_kmh", "wind_speed_ms", "wind_angle_deg", "irregularities", "creep"):
            self._set(name, check_option(name, getattr(self, name)))
        self._set("wind_to", option_tuple("wind_to", self.wind_to, "wind_to"))
        for name in ("n_samples", "base_seed"):
            v = getattr(self, name)
            low = 1 if name == "n_samples" else 0
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ParameterError(f"{name}={v!r} must be an integer >= {low}")
        self._validate_sim_options()

    def cases(self) -> list[tuple[int, Case]]:
        """(sample index, case) for every sample and direction."""
        point = {k: getattr(self, k) for k in _POINT}  # the operating point every sample shares
        opts = self.sim_options()
        out = []
        for i, seed in enumerate(sample_seeds(self.base_seed, self.n_samples)):
            for wt in self.wind_to:
                out.append((i, Case(**point, seed=seed, wind_to=wt, **opts).canonical()))
        return out


@dataclass
class RiskResult:
    """What :func:`run_risk` produced.

    Attributes
    ----------
    samples : pandas.DataFrame
        One row per (sample, direction): the case row plus ``sample``.
    estimates : pandas.DataFrame
        Per ``quantity`` (a limit set, ``<set>.<criterion>``, or ``unsafe`` = the paper
        headline ``safe`` flag false) and ``wind_to`` (``worse`` for the headline): ``k``, ``n``,
        ``p``, ``lo``, ``hi``, ``worse_wind_to`` (the direction of the row), ``errors`` (samples
        the model could not run, counted as exceedances).
    convergence : pandas.DataFrame
        ``quantity``, ``n``, ``p``, ``lo``, ``hi`` for n = 1..N (worse direction at the end).
    """

    samples: Any
    estimates: Any
    convergence: Any
    config: RiskConfig
    out: Path | None
    n_computed: int
    wall_s: float
    files: list[Path] = field(default_factory=list)

    def p(self, quantity: str, wind_to: str | int = "worse") -> float:
        e = self.estimates
        r = e[(e["quantity"] == quantity) & (e["wind_to"] == str(wind_to))]
        if not len(r):
            raise KeyError(f"no estimate for {quantity!r}, wind_to={wind_to!r}")
        return float(r["p"].iloc[0])

    def interval(self, quantity: str, wind_to: str | int = "worse") -> tuple[float, float]:
        e = self.estimates
        r = e[(e["quantity"] == quantity) & (e["wind_to"] == str(wind_to))].iloc[0]
        return float(r["lo"]), float(r["hi"])


def _exceedances(row: dict[str, Any]) -> dict[str, bool]:
    """Exceedance of each quantity in one case row."""
    from railwind import criteria

    failed = row["outcome"] in FAILED_OUTCOMES
    out = {"unsafe": not row["safe"]}
    for name, ls in criteria.LIMIT_SETS.items():
        out[name] = not row[f"{name}_passed"]
        for crit in ls.criteria:
            out[f"{name}.{crit}"] = failed or not row.get(f"{name}_{crit}_passed", False)
    return out


@strict_keywords
def run_risk(
    config: RiskConfig,
    out: str | os.PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    engine: Engine | None = None,
    progress: bool = True,
    plots: bool = True,
    batch_size: int = DEFAULT_BATCH_SIZE,
) -> RiskResult:
    """Estimate exceedance probabilities by Monte Carlo (see the module docstring).

    Parameters
    ----------
    config : RiskConfig
        Operating point and N.
    out : path
        Output folder: ``cases/``, ``risk_samples.parquet|csv``, ``risk.parquet|csv``
        (estimates), ``risk_convergence.csv``, ``figures/risk_convergence.png``.
    workers, scheduler, dask_local, engine, progress, plots, batch_size
        As in :func:`railwind.analysis.run_sweep`.

    Returns
    -------
    RiskResult
    """
    t0 = time.perf_counter()
    check_batch_size(batch_size)
    pairs = config.cases()
    uniq = list({c.key(): c for _, c in pairs}.values())
    where = dict(engine=engine, workers=workers, scheduler=scheduler, dask_local=dask_local)
    with open_study(out, config, "risk.toml", "railwind risk configuration", **where) as (eng, store, out_p):
        found, n_skip = execute_with_progress(uniq, store, eng, "risk", progress, batch_size=batch_size)
    records = {r["key"]: r for r in found}
    rows, columns = [], None
    for i, c in pairs:
        rec = records[c.key()]
        if columns is None and rec["row"]["outcome"] != "error":
            columns = ["sample", *rec["columns"]]
        rows.append({"sample": i, **rec["row"]})
    samples = tidy_frame(rows, columns)
    estimates, convergence = _estimates(config, [i for i, _ in pairs], rows)
    files = write_table(samples, out_p, "risk_samples") + write_table(estimates, out_p, "risk")
    from railwind._io import atomic_write_frame

    atomic_write_frame(convergence, out_p / "risk_convergence.csv")
    files.append(out_p / "risk_convergence.csv")
    result = RiskResult(
        samples=samples,
        estimates=estimates,
        convergence=convergence,
        config=config,
        out=out_p,
        n_computed=len(uniq) - n_skip,
        wall_s=time.perf_counter() - t0,
        files=files,
    )
    if plots:
        files.append(_risk_figure(config, convergence, out_p))
    return result


def _estimates(config: RiskConfig, sample: list[int], rows: list[dict[str, Any]]):
    """(estimates, convergence) frames from the case rows of (sample, direction)."""
    import pandas as pd

    # exceedance indicators: (sample, direction) -> {quantity: bool}
    ind = {(i, int(r["wind_to"])): _exceedances(r) for i, r in zip(sample, rows, strict=True)}
    n = config.n_samples
    # samples the model could not run count as exceedances (conservative) and are reported
    failed = [w for (_, w), r in zip(ind, rows, strict=True) if r["outcome"] == "error"]
    errors = {wt: failed.count(wt) for wt in config.wind_to}
    est, conv = [], []
    for q in next(iter(ind.values())):
        per_dir = {wt: np.array([ind[(i, wt)][q] for i in range(n)], dtype=bool) for wt in config.wind_to}
        for wt in config.wind_to:
            est.append(_estimate(q, str(wt), per_dir[wt], wt, errors[wt]))
        worse = max(config.wind_to, key=lambda w: (per_dir[w].sum(), -config.wind_to.index(w)))
        est.append(_estimate(q, "worse", per_dir[worse], worse, errors[worse]))
        cum = np.cumsum(per_dir[worse])
        for m in range(1, n + 1):
            lo_m, hi_m = wilson_interval(int(cum[m - 1]), m)
            row = {"quantity": q, "wind_to": worse, "n": m, "p": cum[m - 1] / m, "lo": lo_m, "hi": hi_m}
            conv.append(row)
    return tidy_frame(est), pd.DataFrame(conv)


def _estimate(quantity: str, label: str, hits: np.ndarray, wind_to: int, errors: int) -> dict[str, Any]:
    """One estimate row: k of n exceedances, p and its Wilson interval."""
    k, n = int(hits.sum()), hits.size
    lo, hi = wilson_interval(k, n)
    return {
        "quantity": quantity,
        "wind_to": label,
        "k": k,
        "n": n,
        "p": k / n,
        "lo": lo,
        "hi": hi,
        "worse_wind_to": wind_to,
        "errors": errors,
    }


def _risk_figure(config: RiskConfig, convergence, out_p: Path) -> Path:
    from railwind import criteria
    from railwind.analysis.plots import risk_figure

    # "unsafe" (the summary's safe flag) is the paper set's verdict: drawn once, as "paper"
    shown = convergence[convergence["quantity"].isin(list(criteria.LIMIT_SETS))]
    title = (
        f"exceedance probability at {config.speed_kmh:g} km/h, U = {config.wind_speed_ms:g} m/s "
        f"at {config.wind_angle_deg:g}°\nirregularities {config.irregularities}, "
        f"{config.creep} creep, turbulence {'on' if config.turbulence else 'off'}, "
        f"N = {config.n_samples} seeds (worse wind direction)"
    )
    return risk_figure(shown, out_p / "figures" / "risk_convergence.png", title=title)
