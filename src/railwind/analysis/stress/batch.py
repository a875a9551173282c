"""Many gusted runs of one seed in one batched kernel call, with the bits of :func:`evaluate_gusts`.

The gusted runs of a seed differ only in their wind: the rails, the vehicle, the start state
and the step are the seed's. So a CMA-ES generation or a batch of random points is one
:class:`railwind.physics.batched.BatchSimulator` call: the simulator is set up once (track,
equilibrium, step check) and copied per gust set, each copy gets its own wind
(:func:`railwind.analysis.stress.gust_wind_series`), and the lanes are integrated together.
The batched kernel gives every lane the bits of the scalar one, and the results are summarised
by the same code as :func:`railwind.simulate`'s (``railwind.simulation``'s own helpers), so
:func:`evaluate_gusts_many` returns exactly what :func:`evaluate_gusts` returns for each gust set
(a test compares them record by record, a derailing run included).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from railwind.analysis.stress.gusts import Gust, gust_wind_series
from railwind.analysis.stress.objective import resolve_options, result_record

__all__ = ["BATCH_LANES", "evaluate_gusts_many"]

#: Lanes per kernel call: two blocks of the kernel's 8 lanes. Each lane keeps its wheel records
#: (about 8 MB for the default 250 m window), so a call's memory stays near 130 MB.
BATCH_LANES = 16


def _setup(options: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """What :func:`railwind.simulate` computes before its wind: options, schedule, simulator."""
    # simulate's own steps, in its order (railwind.simulation.simulate): same rails, same start
    from railwind import simulation as sim_mod
    from railwind.options import build
    from railwind.physics.params import preset

    opts = build(None, {**resolve_options(options, defaults=False), "seed": int(seed)}, where="simulate")
    params = preset(opts.preset)
    sw = sim_mod._switches(opts)
    dt = sw.default_dt_s if opts.dt_s is None else opts.dt_s
    speed_ms = opts.speed_kmh / 3.6
    kappa = 0.0 if math.isinf(opts.radius_m) else 1.0 / opts.radius_m
    t_wind, t_window = sim_mod.schedule(opts.speed_kmh, params, wind_ramp_s=opts.wind_ramp_s)
    duration = opts.duration_s if opts.duration_s is not None else t_window + opts.eval_length_m / speed_ms
    n_steps = int(round(duration / dt))
    rng_irr, rng_wind = (np.random.default_rng(s) for s in np.random.SeedSequence(opts.seed).spawn(2))
    base = sim_mod._start(opts, params, sw, dt, duration, rng_irr, speed_ms, kappa, True)
    config = opts.to_dict()
    # as simulate records a run with a wind_series (no turbulence of its own, no window delay)
    config.update(turbulence=False, wind_mode=sw.wind_mode, wind_to=sw.wind_to, creep=sw.creep)
    config.update(contact=sw.contact, duration_s=n_steps * dt, dt_s=dt, preset=params.name)
    config.update(switches=sw.name, wind_series=True, window_delay_s=0.0)
    return dict(
        opts=opts,
        base=base,
        config=config,
        speed_ms=speed_ms,
        kappa=kappa,
        t_wind=t_wind,
        t_window=t_window,
        duration=duration,
        n_steps=n_steps,
        rng_wind=rng_wind,
    )


def _run_lanes(su: dict[str, Any], seed: int, gust_sets, turbulence_indices) -> list:
    """One BatchSimulator call for up to :data:`BATCH_LANES` gust sets; their results."""
    from railwind import simulation as sim_mod
    from railwind.physics.batched import BatchSimulator

    opts, base = su["opts"], su["base"]
    sims = []
    for gusts, k in zip(gust_sets, turbulence_indices, strict=True):
        s = copy.copy(base)  # shares rails and parameters; own state and events
        s.x, s.events = base.x.copy(), base.events.copy()
        wind = gust_wind_series(
            gusts,
            wind_speed_ms=opts.wind_speed_ms,
            wind_angle_deg=opts.wind_angle_deg,
            speed_kmh=opts.speed_kmh,
            seed=seed,
            turbulence=bool(opts.turbulence),
            turbulence_index=int(k),
        )
        times = (su["duration"], su["t_wind"], su["t_window"])
        s.wind, _ = sim_mod._wind_input(opts, *times, su["rng_wind"], wind)
        sims.append(s)
    chunks = BatchSimulator(sims, threads=1).advance(
        su["n_steps"], su["speed_ms"], su["kappa"], opts.cant_rad, record_state=False
    )
    return [
        sim_mod._make_result(s, c, su["config"], su["t_window"], su["n_steps"], "report")
        for s, c in zip(sims, chunks, strict=True)
    ]


def evaluate_gusts_many(
    options: Mapping[str, Any],
    seed: int,
    gust_sets: Sequence[Sequence[Gust]],
    *,
    turbulence_indices: Sequence[int] | None = None,
    limit_set: str = "paper",
) -> list[dict[str, Any]]:
    """:func:`~railwind.analysis.stress.evaluate_gusts` for many gust sets of one seed, batched.

    Parameters
    ----------
    options : mapping
        Run options (:class:`railwind.options.RunOptions` fields, ``seed`` excluded).
    seed : int
        The seed of rails and turbulence, common to every gust set.
    gust_sets : sequence of sequence of Gust
        One gust set per run (an empty one is the no-gust baseline).
    turbulence_indices : sequence of int, optional
        The turbulence realisation of each run (default 0: the seed's own).
    limit_set : str
        Limit set of the worst index.

    Returns
    -------
    list of dict
        Per gust set, in order, the record :func:`evaluate_gusts` returns (bit for bit).
    """
    gust_sets = [tuple(g) for g in gust_sets]
    ks = [0] * len(gust_sets) if turbulence_indices is None else [int(k) for k in turbulence_indices]
    if len(ks) != len(gust_sets):
        from railwind.errors import ParameterError

        raise ParameterError(f"turbulence_indices has {len(ks)} entries for {len(gust_sets)} gust sets")
    if not gust_sets:
        return []
    su = _setup(options, seed)
    out: list[dict[str, Any]] = []
    for i in range(0, len(gust_sets), BATCH_LANES):
        results = _run_lanes(su, seed, gust_sets[i : i + BATCH_LANES], ks[i : i + BATCH_LANES])
        out += [result_record(r, limit_set) for r in results]
    return out
