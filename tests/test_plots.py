"""railwind.plots: the envelope over wheels and the main job's figure."""

from __future__ import annotations

import numpy as np

import railwind
from railwind.plots import envelope, plot_indices


def test_envelope_is_the_max_over_wheels_skipping_nan():
    y = np.array([[0.1, 0.5, np.nan], [0.7, 0.2, 0.3], [np.nan, np.nan, np.nan]])
    env, idx = envelope(y)
    np.testing.assert_array_equal(env[:2], [0.5, 0.7])
    assert np.isnan(env[2]) and list(idx) == [1, 0, -1]


def test_plot_writes_png_with_wheel_lines(tmp_path):
    # the envelope-only figure is docs/figures/worst_case.png (scripts/setup-and-run.sh)
    r = railwind.simulate(120.0, wind_speed_ms=15.0, irregularities="low", duration_s=2.5, eval_length_m=20.0)
    p = plot_indices(r, tmp_path / "indices.png", per_wheel=True)
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 20_000
