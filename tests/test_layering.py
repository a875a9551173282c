"""Dependencies run one way (style.md): physics <- criteria <- analysis <- envs <- agents.

Importing the physics, the simulator face, the criteria or the analyzer in a fresh interpreter
must not load rerun, stable_baselines3 or torch. gymnasium is not in the list: ``import railwind``
imports it, when installed, to register the environments (railwind/envs/registration.py).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

HEAVY = ("rerun", "stable_baselines3", "torch")


@pytest.mark.parametrize(
    "module",
    ["railwind", "railwind.physics.simulator", "railwind.simulation", "railwind.criteria",
     "railwind.cli"],
)  # fmt: skip
def test_light_imports(module):
    code = f"import sys, {module}; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{module} loaded {out.stdout.strip()}"
