"""The runs of ``tests/data/criteria_rows.json`` (see ``tests/data/make_criteria_rows.py``)."""

from railwind.analysis.case import Case

#: Mean wind speeds [m/s] at 120 km/h, high irregularities, seed 3, 150 m: calm, safe and unsafe
#: completed runs, a wheel lift and overturns after many lifted samples, in both directions.
GOLDEN_WIND_MS = (0.0, 10.0, 14.0, 16.0, 22.0)


def golden_cases() -> list[Case]:
    return [
        Case(
            speed_kmh=120.0,
            wind_angle_deg=90.0,
            wind_speed_ms=u,
            irregularities="high",
            creep="nonlinear",
            seed=3,
            wind_to=wt,
            eval_length_m=150.0,
        ).canonical()
        for u in GOLDEN_WIND_MS
        for wt in (1, -1)
    ]
