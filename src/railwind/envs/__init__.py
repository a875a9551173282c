"""Gymnasium environments: ``railwind/SpeedAdvisory-v0`` and ``railwind/AdversarialWind-v0``.

``import railwind`` registers the environments with gymnasium when gymnasium is installed
(:mod:`railwind.envs.registration`). The classes load lazily::

    import gymnasium as gym
    import railwind.envs  # or just `import railwind`

    env = gym.make("railwind/SpeedAdvisory-v0", config={"wind_speed_ms": 12.0})
    obs, info = env.reset(seed=0)

Scenario files (route and config) live in the repository's top-level ``envs/`` directory.
"""

from __future__ import annotations

from railwind.envs import registration as _registration

__all__ = [
    "SpeedAdvisoryEnv",
    "SpeedAdvisoryV1Env",
    "hindsight_oracle",
    "AdversarialWindEnv",
    "AdversarialWindV1Env",
    "AdversarialWindWrapper",
    "ProtagonistWrapper",
    "Route",
    "Segment",
    "load_route",
    "load_scenario",
    "register_envs",
]

_LAZY = {
    "SpeedAdvisoryEnv": "railwind.envs.speed_advisory",
    "load_scenario": "railwind.envs.speed_advisory",
    "SpeedAdvisoryV1Env": "railwind.envs.speed_advisory_v1",
    "hindsight_oracle": "railwind.envs.oracle",
    "AdversarialWindEnv": "railwind.envs.adversarial_wind",
    "AdversarialWindWrapper": "railwind.envs.adversarial_wind",
    "ProtagonistWrapper": "railwind.envs.adversarial_wind",
    "AdversarialWindV1Env": "railwind.envs.adversarial_wind_v1",
    "Route": "railwind.envs.route",
    "Segment": "railwind.envs.route",
    "load_route": "railwind.envs.route",
}

register_envs = _registration.register_envs


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'railwind.envs' has no attribute {name!r}")
