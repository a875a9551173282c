"""railwind: railway running safety under cross-wind.

A 31-DOF freight-wagon model on a canted curve with rail irregularities and cross-wind, the
derailment criteria (Q/P, offload, overturn factor) and, as optional parts, sweeps, Gymnasium
environments and rerun recordings.

>>> import railwind
>>> result = railwind.simulate(speed_kmh=120, wind_angle_deg=90, irregularities="low")
>>> result.summary["max_offload_factor"]  # doctest: +SKIP
"""

from __future__ import annotations

from railwind.envs.registration import register_if_available as _register_envs
from railwind.errors import ParameterError, SimulationDiverged

# Plain registration, no import hook: a client that probes for gymnasium first (torchrl's
# find_spec) or imports it later cannot undo it. Costs the import of gymnasium when installed.
_register_envs()

__version__ = "0.1.0"
__all__ = ["simulate", "SimulationResult", "ParameterError", "SimulationDiverged", "__version__"]


def __getattr__(name: str):
    # Lazy: `import railwind.physics` must not pay for pandas/scipy.optimize until needed.
    if name in ("simulate", "SimulationResult"):
        from railwind import simulation

        return getattr(simulation, name)
    raise AttributeError(f"module 'railwind' has no attribute {name!r}")
