"""What the import-linter contracts cannot see: the modules a fresh interpreter actually loads.

The layering itself (physics <- criteria <- simulate <- analysis <- envs, no RL/viz/deep-learning
stack below the envs, telemetry imported only by its recorders) is a set of import-linter
contracts in pyproject.toml, checked by ``lint-imports`` in scripts/setup-and-test.sh. They read
import statements; they cannot see imports made by name at run time (``importlib.import_module``,
the lazy-export tables of ``railwind.telemetry``, the analyzer's optional dask engine). This test
imports the light layers in a fresh interpreter and checks that they load no heavy stack beyond
what ``import railwind`` itself loads for its gymnasium registration.
"""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("gymnasium", "rerun", "stable_baselines3", "sb3_contrib", "torch", "distributed")
LIGHT = (
    "railwind.physics.simulator",
    "railwind.criteria",
    "railwind.criteria.streaming",
    "railwind.simulation",
    "railwind.analysis",
    "railwind.analysis.cli",
    "railwind.cli",
    "railwind.telemetry",
)


def test_light_layers_load_no_heavy_stack():
    code = (
        "import importlib, json, sys\n"
        f"heavy = {HEAVY!r}\n"
        "import railwind\n"
        "root = [m for m in heavy if m in sys.modules]\n"
        f"for name in {LIGHT!r}:\n"
        "    importlib.import_module(name)\n"
        "print(json.dumps({'root': root, 'all': [m for m in heavy if m in sys.modules]}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = json.loads(out.stdout)
    # the root package may import gymnasium to register the environments, nothing heavier
    assert set(loaded["root"]) <= {"gymnasium"}, loaded
    assert loaded["all"] == loaded["root"], (
        f"the light layers loaded {set(loaded['all']) - set(loaded['root'])}"
    )
