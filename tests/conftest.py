"""Shared fixtures. Kernels compile once per test session (numba caches them on disk too)."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import settings

from railwind.physics.params import preset, switch_preset
from railwind.physics.simulator import Simulator, WindInput, flat_profile

# CI draws the same fuzz examples every run (a landing must not depend on luck); locally the
# examples stay random, and `--hypothesis-seed N` reproduces a failure.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

CURVE_KAPPA = 1.0 / 6250.0  # [1/m] the paper's curve, R = 6250 m
CURVE_CANT = 0.0873  # [rad]


def make_sim(dt_s: float = 5e-4, profile=None, **switch_overrides) -> Simulator:
    """A simulator of the default preset on a perfect track with the given switch overrides."""
    sw = switch_preset("physical", **switch_overrides)
    return Simulator(preset(), sw, dt_s, profile if profile is not None else flat_profile())


def wheel_loads(
    sim: Simulator,
    x: np.ndarray,
    speed_ms: float,
    kappa: float,
    cant: float,
    *,
    calm: bool = True,
    smooth: bool = True,
):
    """(dx, wheel forces) at state x."""
    dx = sim.derivative(sim.t_s, x, speed_ms, kappa, cant, calm=calm, smooth=smooth)
    return dx, sim.wheel_forces()


@pytest.fixture(scope="session")
def default_sim() -> Simulator:
    return make_sim()


__all__ = ["make_sim", "wheel_loads", "CURVE_KAPPA", "CURVE_CANT", "WindInput", "math"]
