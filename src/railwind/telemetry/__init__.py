"""rerun recordings of railwind runs and env episodes (optional extra ``railwind[viz]``).

Nothing here is imported by ``import railwind``; the CLI and users import it on demand. rerun is
imported inside the functions that write, gymnasium only by :class:`RecordRerun`.

>>> import railwind
>>> from railwind.telemetry import record_result
>>> record_result(railwind.simulate(300, wind_angle_deg=90), "worst.rrd")  # doctest: +SKIP

See ``docs/telemetry.md`` for what opens in the viewer.
"""

from __future__ import annotations

from typing import Any

_FROM_RECORDING = {
    "record_result",
    "sweep_case_name",
    "write_trajectory",
    "trajectory_from_result",
    "default_blueprint",
    "Trajectory",
    "DEFAULT_DISPLAY_RATE_HZ",
    "DEFAULT_EXAGGERATION",
    "DEFAULT_WIND_ARROW_M_PER_MS",
}
_FROM_WRAPPER = {"RecordRerun", "FRAME_KEYS"}
__all__ = sorted(_FROM_RECORDING | _FROM_WRAPPER)


def _require_rerun() -> None:
    import importlib.util

    if importlib.util.find_spec("rerun") is None:
        raise ImportError(
            "railwind.telemetry needs rerun-sdk 0.41: pip install 'railwind[viz]' "
            "(or pip install 'rerun-sdk==0.41.*')"
        )


def __getattr__(name: str) -> Any:
    if name in _FROM_RECORDING:
        _require_rerun()
        from railwind.telemetry import recording

        return getattr(recording, name)
    if name in _FROM_WRAPPER:
        _require_rerun()
        from railwind.telemetry import wrapper

        return getattr(wrapper, name)
    raise AttributeError(f"module 'railwind.telemetry' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
