"""Read a ``.rrd`` back into plain numpy, with ``rerun.chunk.RrdReader`` (test helper)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr

CONTROL = "rerun.controls.RowId"


@dataclass
class Entity:
    """One entity's static components and its temporal rows, sorted by the given timeline."""

    static: dict[str, list] = field(default_factory=dict)
    times: dict[str, np.ndarray] = field(default_factory=dict)  # timeline -> int64 (ns or seq)
    columns: dict[str, list] = field(default_factory=dict)  # component -> one entry per row

    def values(self, component: str) -> np.ndarray:
        """A temporal component with one value (or one vector) per row, stacked."""
        return np.array([np.asarray(v[0]) for v in self.columns[component]])

    def seconds(self, timeline: str = "sim_time") -> np.ndarray:
        return self.times[timeline] * 1e-9


def _int64(col: pa.Array) -> np.ndarray:
    if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
        col = col.cast(pa.int64())
    return np.asarray(col.to_numpy(zero_copy_only=False), dtype=np.int64)


def load(path: str | Path) -> dict[str, Entity]:
    """Entities of the first recording store, keyed by path without the leading ``/``."""
    out: dict[str, Entity] = {}
    parts: dict[str, list[tuple[dict[str, np.ndarray], dict[str, list]]]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        name = chunk.entity_path.lstrip("/")
        ent = out.setdefault(name, Entity())
        rb = chunk.to_record_batch()
        timelines = set(chunk.timeline_names)
        comps = {n: rb.column(n).to_pylist() for n in rb.schema.names if n != CONTROL and n not in timelines}
        if chunk.is_static:
            ent.static.update({k: v[-1] for k, v in comps.items()})
        else:
            times = {t: _int64(rb.column(t)) for t in timelines}
            parts.setdefault(name, []).append((times, comps))
    for name, chunks in parts.items():
        ent = out[name]
        tl = "sim_time" if "sim_time" in chunks[0][0] else next(iter(chunks[0][0]))
        order = np.argsort(np.concatenate([c[0][tl] for c in chunks]), kind="stable")
        for t in chunks[0][0]:
            ent.times[t] = np.concatenate([c[0][t] for c in chunks])[order]
        for comp in chunks[0][1]:
            rows = [r for c in chunks for r in c[1][comp]]
            ent.columns[comp] = [rows[i] for i in order]
    return out
