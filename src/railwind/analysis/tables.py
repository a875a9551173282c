"""Tidy tables from case rows, their files, and the terminal summary."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from railwind._io import atomic_write_bytes, atomic_write_frame

#: Name endings of numeric columns: an all-None column with such a name is float NaN, not object,
#: so the schema of a table does not depend on whether some event (a wheel lift) happened.
NUMERIC_ENDINGS = (
    "_s",
    "_ms",
    "_kmh",
    "_m",
    "_mm",
    "_deg",
    "_rad",
    "_value",
    "_margin",
    "_fraction",
    "_factor",
    "_quotient",
    "_instant",
    "_bogie",
    "_vehicle",
    "_signed",
    "_kN",
)


def tidy_frame(rows: list[dict[str, Any]], columns: list[str] | None = None):
    """A DataFrame with one row per case and stable column types.

    Column types are decided from the values, not guessed per run: all-bool columns are
    ``bool``, all-int ``int64``, numbers ``float64`` (None -> NaN), everything else strings
    (pandas' default string dtype, None -> missing). Two runs with the same rows therefore give
    equal frames (and equal files), whatever order the cases finished in.

    Parameters
    ----------
    rows : list of dict
        One dict per row.
    columns : list of str, optional
        Column order; columns missing from it follow in order of first appearance.
    """
    import numpy as np
    import pandas as pd

    cols: list[str] = list(columns or [])
    seen: set[str] = set(cols)
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    data: dict[str, Any] = {}
    for c in cols:
        vals = [r.get(c) for r in rows]
        present = [v for v in vals if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            data[c] = (
                np.array(vals, dtype=bool) if len(present) == len(vals) else pd.array(vals, dtype="boolean")
            )
        elif (
            present
            and all(isinstance(v, int) and not isinstance(v, bool) for v in present)
            and len(present) == len(vals)
        ):
            data[c] = np.array(vals, dtype=np.int64)
        elif present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            data[c] = np.array([math.nan if v is None else float(v) for v in vals], dtype=np.float64)
        elif not present and c.endswith(NUMERIC_ENDINGS):
            data[c] = np.full(len(vals), math.nan)
        else:
            # pandas' own string inference (``str`` in pandas 3, object before): the same
            # dtype a Parquet file reads back as, so in-memory and on-disk tables compare equal
            data[c] = pd.Series([None if v is None else str(v) for v in vals])
    return pd.DataFrame(data, columns=cols)


def write_table(frame, out_dir: str | os.PathLike, stem: str) -> list[Path]:
    """Write ``<stem>.parquet`` and ``<stem>.csv`` atomically; return their paths."""
    out = Path(out_dir)
    paths = [out / f"{stem}.parquet", out / f"{stem}.csv"]
    for p in paths:
        atomic_write_frame(frame, p)
    return paths


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def write_toml(data: dict[str, Any], path: str | os.PathLike, header: str = "") -> None:
    """Write a flat mapping as TOML (None values are left out: they mean "the default")."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines += [f"{k} = {_toml_value(v)}" for k, v in data.items() if v is not None]
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())


def _max_of(group, column: str) -> float:
    # tables stored before the settled values existed have no such column
    return group[column].max() if column in group else math.nan


def sweep_summary(table, limit_set: str = "paper", keys: list[str] | None = None):
    """One line per curve of the figures: by ``keys`` (default irregularities, creep, U,
    direction, angle; :meth:`railwind.analysis.SweepGrid.curve_columns`).

    Columns: ``cases``, ``passed`` (cases passing ``limit_set``), ``errors`` (cases that could
    not be simulated, outcome ``error``), the maxima of Q/P, offload and |D| over the speeds, and
    ``first_unsafe_kmh`` (lowest simulated speed failing the limit set). Beside the maxima of
    offload and D, ``settled_offload`` and ``settled_D``: the largest settled value (the mean
    over the end of the window) over the speeds, which under steady wind leaves out the
    response to the wind ramp that the maxima include.
    """
    import pandas as pd

    keys = keys or ["irregularities", "creep", "wind_speed_ms", "wind_to", "wind_angle_deg"]
    keys = [k for k in keys if k in table.columns]
    passed = f"{limit_set}_passed"
    out = []
    for vals, g in table.groupby(keys, sort=False, dropna=False):
        err = (g["outcome"] == "error").to_numpy()
        fails = g.loc[~g[passed].astype(bool).to_numpy() & ~err, "speed_kmh"]
        out.append(
            {
                **dict(zip(keys, vals, strict=True)),
                "cases": len(g),
                "passed": int(g[passed].astype(bool).sum()),
                "errors": int(err.sum()),
                "max_qp": g["max_derailment_quotient"].max(),
                "max_offload": g["max_offload_factor"].max(),
                "settled_offload": _max_of(g, "settled_offload_factor"),
                "max_D": g["max_overturn_factor"].max(),
                "settled_D": _max_of(g, "settled_overturn_factor"),
                "first_unsafe_kmh": float(fails.min()) if len(fails) else math.nan,
            }
        )
    return pd.DataFrame(out)


SUMMARY_HEADERS = {
    "irregularities": "irregularities",
    "creep": "creep",
    "wind_speed_ms": "U [m/s]",
    "wind_to": "wind_to",
    "wind_angle_deg": "angle [deg]",
    "cases": "cases",
    "passed": "passed",
    "errors": "errors",
    "max_qp": "max Q/P",
    "max_offload": "max dP/Ps",
    "settled_offload": "settled dP/Ps",
    "max_D": "max D",
    "settled_D": "settled D",
    "first_unsafe_kmh": "first unsafe [km/h]",
}


def print_frame(
    frame, title: str, console=None, float_fmt: str = "{:.3f}", headers: dict[str, str] | None = None
) -> None:
    """Print a small DataFrame as a rich table (``headers`` renames columns)."""
    import sys

    from rich.console import Console
    from rich.table import Table

    # Without a terminal rich assumes 80 columns and truncates every cell; logs can be wider.
    console = console or (Console() if sys.stdout.isatty() else Console(width=160))
    t = Table(title=title, show_header=True, header_style="bold")
    for c in frame.columns:
        t.add_column((headers or {}).get(c, str(c)).replace("[", "\\["), justify="right")
    for row in frame.itertuples(index=False):
        cells = []
        for v in row:
            if isinstance(v, float):
                if math.isnan(v):
                    cells.append("-")
                elif v == round(v, 1):  # grid values (60, 17.2) as written
                    cells.append(f"{v:g}")
                else:
                    cells.append(float_fmt.format(v))
            else:
                cells.append(str(v))
        t.add_row(*cells)
    console.print(t)
