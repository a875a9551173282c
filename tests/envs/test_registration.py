"""Registration: ids exist after `import railwind` / `import railwind.envs` in fresh processes,
before or after gymnasium is imported, idempotently (the layering: pyproject's import-linter
contracts and tests/test_layering.py)."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-W", "error::UserWarning", "-c", code],
                         capture_output=True, text=True)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


@pytest.mark.parametrize("first", ["railwind", "gymnasium"])
def test_import_railwind_registers_before_or_after_gymnasium(first):
    # needs the hook line in railwind/__init__.py (railwind.envs._hook.install())
    second = "gymnasium" if first == "railwind" else "railwind"
    _run(
        f"import {first}, {second}\n"
        "import gymnasium as gym\n"
        "for env_id in ('railwind/SpeedAdvisory-v0', 'railwind/AdversarialWind-v0',\n"
        "               'railwind:SpeedAdvisory-v0', 'railwind:railwind/AdversarialWind-v0'):\n"
        "    gym.make(env_id)\n"
    )


def test_envs_package_registers_and_is_idempotent():
    _run(
        "import warnings; warnings.simplefilter('error')\n"
        "import railwind.envs\n"
        "import gymnasium as gym\n"
        "assert 'railwind/SpeedAdvisory-v0' in gym.registry\n"
        "n = len(gym.registry)\n"
        "railwind.envs._hook.install(); railwind.envs.register_envs()\n"
        "import importlib; importlib.reload(railwind.envs)\n"
        "assert len(gym.registry) == n  # no re-registration, no 'Overriding' warning\n"
        "env = gym.make('railwind/SpeedAdvisory-v0')\n"
        "assert env.unwrapped.dt == 0.1\n"
    )


def test_module_prefixed_id_in_a_process_that_never_imported_railwind():
    _run(
        "import gymnasium as gym\n"
        "env = gym.make('railwind.envs:SpeedAdvisory-v0', config={'time_limit_s': 1.0})\n"
        "env.reset(seed=0)\n"
        "print(env.step([0.0])[4]['outcome'])\n"
    )
