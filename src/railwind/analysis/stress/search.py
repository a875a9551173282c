"""Optimisers over the unit cube at a fixed number of evaluations, maximising ``f(x)``.

* ``cma``: CMA-ES (Hansen's ``cma`` package, ask/tell) from the centre of the cube with
  step size 0.3 and bound handling by ``cma``'s BoundTransform; the last generation is cut
  to the budget (its partial population is evaluated but not told).
* ``random``: independent uniform points (``numpy.random.default_rng``).
* ``grid``: evenly spaced gust positions (cell midpoints), the other coordinates at the
  space's default point (full amplitude, mid-range duration, rise and direction); with two
  gusts a square grid over both positions (``floor(sqrt(N))^2`` evaluations).

Every optimiser is deterministic given its seed (``cma`` seeds NumPy's legacy global generator
with its ``seed`` option; nothing else in railwind draws from it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from railwind.errors import ParameterError, check_choice

__all__ = ["OPTIMIZERS", "maximize", "grid_points"]

OPTIMIZERS: tuple[str, ...] = ("cma", "random", "grid")
CMA_SIGMA0 = 0.3  # a third of the cube: the first generations explore all of it


def _check_budget(evaluations: int) -> int:
    if isinstance(evaluations, bool) or not isinstance(evaluations, (int, np.integer)) or evaluations < 1:
        raise ParameterError(f"evaluations={evaluations!r} must be an integer >= 1")
    return int(evaluations)


def grid_points(evaluations: int, default: Sequence[float], position_axes: Sequence[int]) -> np.ndarray:
    """The grid's points: midpoints over the position axes, the rest at ``default``."""
    n_axes = len(position_axes)
    m = evaluations if n_axes == 1 else int(math.isqrt(evaluations))
    u = (np.arange(m) + 0.5) / m
    mesh = np.meshgrid(*([u] * n_axes), indexing="ij")
    pts = np.tile(np.asarray(default, dtype=np.float64), (m**n_axes, 1))
    for ax, coord in zip(position_axes, mesh, strict=True):
        pts[:, ax] = coord.ravel()
    return pts


def maximize(
    f: Callable[[np.ndarray], float],
    dim: int,
    optimizer: str,
    evaluations: int,
    seed: int,
    *,
    default: Sequence[float] | None = None,
    position_axes: Sequence[int] = (0,),
    popsize: int | None = None,
    batched: bool = False,
) -> list[tuple[np.ndarray, float]]:
    """Evaluate ``f`` at most ``evaluations`` times, as ``optimizer`` chooses.

    Parameters
    ----------
    f : callable
        ``f(x) -> float`` for ``x`` in [0, 1]^dim, to be maximised.
    dim : int
        Dimension of the cube.
    optimizer : {"cma", "random", "grid"}
    evaluations : int
        Budget N (>= 1).
    seed : int
        Seed of the optimiser's own randomness (>= 0).
    default : sequence of float, optional
        The grid's values of the non-position coordinates (default 0.5).
    position_axes : sequence of int
        Coordinates the grid spans.
    popsize : int, optional
        CMA-ES population (default ``4 + floor(3 ln dim)``).
    batched : bool
        ``f`` takes an array of points ``(k, dim)`` and returns their k values: it is called
        once per CMA-ES generation and once for all the points of random search or the grid.
        The points, their order and so the history are the same as with ``batched=False``.

    Returns
    -------
    list of (x, f(x))
        In evaluation order.
    """
    check_choice("optimizer", optimizer, OPTIMIZERS)
    n = _check_budget(evaluations)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed={seed!r} must be a non-negative integer")
    history: list[tuple[np.ndarray, float]] = []

    def ev(points) -> None:
        # a batch of points: f sees them all at once (batched) or one by one, in order
        xs = [np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0) for x in points]
        if not xs:
            return
        values = list(f(np.stack(xs))) if batched else [f(x) for x in xs]
        if len(values) != len(xs):
            raise ParameterError(f"f returned {len(values)} values for {len(xs)} points")
        history.extend((x, float(v)) for x, v in zip(xs, values, strict=True))

    if optimizer == "random":
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5EED]))
        ev(rng.uniform(0.0, 1.0, size=(n, dim)))
    elif optimizer == "grid":
        d = np.full(dim, 0.5) if default is None else np.asarray(default, dtype=np.float64)
        ev(grid_points(n, d, position_axes))
    else:
        _cma(ev, history, dim, n, seed, popsize)
    return history


def _cma(ev, history, dim: int, n: int, seed: int, popsize: int | None) -> None:
    import cma

    opts = {
        "bounds": [0.0, 1.0],
        "seed": int(seed) + 1,
        "verbose": -9,
        "verb_log": 0,
        "verb_disp": 0,
        "tolfun": 0.0,
        "tolx": 0.0,
        "tolflatfitness": 10**9,
    }
    if popsize is not None:
        opts["popsize"] = int(popsize)
    es = cma.CMAEvolutionStrategy(np.full(dim, 0.5), CMA_SIGMA0, opts)
    while len(history) < n:
        xs = es.ask()
        take = xs[: n - len(history)]
        start = len(history)
        ev(take)
        if len(take) == len(xs):
            es.tell(xs, [-fx for _, fx in history[start:]])  # cma minimises
