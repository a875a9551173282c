"""Registration: ids exist after `import railwind` in fresh processes, whatever a client probed or
imported first, idempotently; railwind works without gymnasium; unknown keyword arguments raise
Python's own TypeError (clients such as torchrl rely on its wording)."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import pytest


def _run(code: str) -> str:
    out = subprocess.run(
        [sys.executable, "-W", "error::UserWarning", "-c", code], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


@pytest.mark.parametrize("first", ["railwind", "gymnasium"])
def test_import_railwind_registers_before_or_after_gymnasium(first):
    second = "gymnasium" if first == "railwind" else "railwind"
    _run(
        f"import {first}, {second}\n"
        "import gymnasium as gym\n"
        "for env_id in ('railwind/SpeedAdvisory-v0', 'railwind/AdversarialWind-v0',\n"
        "               'railwind:SpeedAdvisory-v0', 'railwind:railwind/AdversarialWind-v0'):\n"
        "    gym.make(env_id)\n"
    )


def test_registration_survives_a_probe_for_gymnasium():
    # torchrl and many libraries call find_spec("gymnasium") before importing it; the earlier
    # import hook was removed by that probe without registering (NamespaceNotFound).
    _run(
        "import railwind, importlib.util\n"
        "assert importlib.util.find_spec('gymnasium') is not None\n"
        "import gymnasium as gym\n"
        "gym.make('railwind/SpeedAdvisory-v0')\n"
    )


def test_railwind_works_without_gymnasium():
    # sys.modules[name] = None makes `import gymnasium` raise ImportError, as if not installed
    _run(
        "import sys; sys.modules['gymnasium'] = None\n"
        "import railwind, railwind.envs\n"
        "from railwind.envs.registration import register_if_available\n"
        "assert register_if_available() is False\n"
        "r = railwind.simulate(speed_kmh=60, duration_s=0.2, irregularities='none')\n"
    )


def test_envs_package_registers_and_is_idempotent():
    _run(
        "import warnings; warnings.simplefilter('error')\n"
        "import railwind.envs\n"
        "import gymnasium as gym\n"
        "assert 'railwind/SpeedAdvisory-v0' in gym.registry\n"
        "n = len(gym.registry)\n"
        "railwind.envs.register_envs()\n"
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


@pytest.mark.parametrize(
    ("env_id", "typo", "hint"),
    [
        ("railwind/SpeedAdvisory-v0", "time_limit", "time_limit_s"),
        ("railwind/AdversarialWind-v0", "train_speed", "train_speed_kmh"),
    ],
)
def test_unknown_keyword_argument_is_a_type_error(env_id, typo, hint):
    # torchrl's GymEnv passes frameskip and retries without it only on exactly this TypeError
    with pytest.raises(TypeError, match=r"got an unexpected keyword argument 'frameskip'"):
        gym.make(env_id, frameskip=1)
    with pytest.raises(TypeError, match=rf"did you mean '{hint}'"):
        gym.make(env_id, **{typo: 5.0})
