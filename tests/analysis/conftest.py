"""Shared helpers of the analyzer tests: tiny grids with short statistics windows."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = str(Path(__file__).resolve().parents[2] / "src")

#: A small grid of real runs: 12 cases of ~0.1-0.3 s each (long enough to be killed midway).
SMALL = dict(
    speeds_kmh=(60.0, 120.0, 160.0, 200.0, 240.0, 280.0),
    angles_deg=(0.0, 60.0),
    irregularities=("low",),
    creep=("nonlinear",),
    eval_length_m=300.0,
)


def cli(*args: str, **kw) -> subprocess.Popen:
    """Start ``railwind <args>`` in a fresh process group (so a test can SIGKILL all of it)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen(
        [sys.executable, "-c", "from railwind.cli import app; app()", *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        **kw,
    )


def run_cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    p = cli(*args)
    out, err = p.communicate(timeout=timeout)
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


@pytest.fixture(scope="session")
def compiled() -> None:
    """Load the numba kernels once per session (they are cached on disk)."""
    import railwind

    railwind.simulate(120.0, eval_length_m=5.0, duration_s=0.2)
