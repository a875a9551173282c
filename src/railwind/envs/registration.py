"""Gymnasium registration of the railwind environments.

``import railwind`` calls :func:`register_if_available`: when gymnasium is installed it is
imported (about 0.13 s) and every id below is registered at once. There is no import hook, so
nothing a client probes or imports first (``importlib.util.find_spec("gymnasium")`` in torchrl,
``--gym-packages railwind`` in rl-baselines3-zoo, a spawned ``SubprocVecEnv`` worker) can undo
it. Without gymnasium, ``import railwind`` works and registers nothing.

Registration is idempotent. Entry points are strings, so registering imports none of the
environment modules. Besides the namespaced ids, the bare names (``SpeedAdvisory-v0``, ...) are
registered, so ``gymnasium.make("railwind:SpeedAdvisory-v0")`` and
``gymnasium.make("railwind.envs:SpeedAdvisory-v0")`` (gymnasium imports the module before the
colon, then looks the name up without a namespace) work too.
"""

from __future__ import annotations

import threading

__all__ = ["ENV_IDS", "ENV_KWARGS", "VECTOR_ENTRY_POINTS", "register_envs", "register_if_available"]

#: id -> entry point of the single env
ENV_IDS: dict[str, str] = {
    "railwind/SpeedAdvisory-v0": "railwind.envs.speed_advisory:SpeedAdvisoryEnv",
    "railwind/AdversarialWind-v0": "railwind.envs.adversarial_wind:AdversarialWindEnv",
    "railwind/AdversarialWind-v1": "railwind.envs.adversarial_wind_v1:AdversarialWindV1Env",
    "railwind/SpeedAdvisory-v1": "railwind.envs.speed_advisory_v1:SpeedAdvisoryV1Env",
    # SpeedAdvisory-v1 at a fixed level (Safety-Gymnasium names its levels the same way)
    "railwind/SpeedAdvisoryL0-v1": "railwind.envs.speed_advisory_v1:SpeedAdvisoryV1Env",
    "railwind/SpeedAdvisoryL1-v1": "railwind.envs.speed_advisory_v1:SpeedAdvisoryV1Env",
    "railwind/SpeedAdvisoryL2-v1": "railwind.envs.speed_advisory_v1:SpeedAdvisoryV1Env",
}

#: id -> keyword arguments the id fixes (``gymnasium.register(kwargs=...)``)
ENV_KWARGS: dict[str, dict] = {f"railwind/SpeedAdvisoryL{n}-v1": {"level": n} for n in range(3)}

#: id -> entry point of a native vector env (``gymnasium.make_vec(..., "vector_entry_point")``)
VECTOR_ENTRY_POINTS: dict[str, str] = {
    name: "railwind.envs.vector:SpeedAdvisoryV1VectorEnv"
    for name in ("railwind/SpeedAdvisory-v1", *(f"railwind/SpeedAdvisoryL{n}-v1" for n in range(3)))
}

_lock = threading.Lock()


def register_envs() -> None:
    """Register every railwind environment with gymnasium (imports gymnasium); idempotent."""
    import gymnasium

    with _lock:
        for env_id, entry_point in ENV_IDS.items():
            for name in (env_id, env_id.split("/", 1)[1]):
                if name not in gymnasium.registry:
                    # the env enforces its own time and route limits: no TimeLimit wrapper
                    gymnasium.register(
                        id=name,
                        entry_point=entry_point,
                        vector_entry_point=VECTOR_ENTRY_POINTS.get(env_id),
                        kwargs=dict(ENV_KWARGS.get(env_id, {})),
                    )


def register_if_available() -> bool:
    """Register the environments if gymnasium is installed; return whether it is."""
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        return False
    register_envs()
    return True
