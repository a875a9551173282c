"""Seed a level's outcome table with another level's rows where the two levels share dynamics.

    python agents/derive_table.py --env railwind/SpeedAdvisory-v1 --from-level 1 --level 2

Levels 1 and 2 of ``railwind/SpeedAdvisory-v1`` run the same episode for the same seed and
actions: both draw turbulent wind and per-episode rails from the same streams
(``SpeedAdvisoryV1Env.reset``: ``turbulence = level > 0``, fixed rails only at level 0), and the
forecast, the one thing level 1 adds, is an observation block with its own random stream
(``rng_fc``), read by no part of the dynamics. So a (seed, constant action) row of the level-1
outcome table (:mod:`agents.outcomes`) is the level-2 row. This is checked, not assumed: a
seeded, stratified sample of the rows to copy (violations, holds and runs alike) is replayed
with the target level's config and compared value by value (bitwise, as the table's own code
check does); only if every value is the same are the rows copied into the target table (the
target's rows win on a common key). First observations are never copied (they differ: level 1's
has the forecast block); the target computes its own on demand.

Level 0 (steady wind, fixed rails) has dynamics of its own and is refused. A ``.derived.json``
beside the target table records the source table, the sample, its replays and the copy.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

#: Pairs of levels with the same dynamics (module doc): their rows may be shared.
SAME_DYNAMICS: tuple[frozenset[int], ...] = (frozenset({1, 2}),)
#: Config keys that shape only the observation (the rest must match for rows to be shared).
OBSERVATION_KEYS = ("level", "observations")


def check_compatible(source: dict[str, Any], target: dict[str, Any]) -> None:
    """Raise ``ValueError`` unless ``source`` and ``target`` configs differ only in the
    observation and their levels are in :data:`SAME_DYNAMICS`."""
    rest_s = {k: v for k, v in source.items() if k not in OBSERVATION_KEYS}
    rest_t = {k: v for k, v in target.items() if k not in OBSERVATION_KEYS}
    if rest_s != rest_t:
        diff = sorted(k for k in rest_s.keys() | rest_t.keys() if rest_s.get(k) != rest_t.get(k))
        raise ValueError(f"the configs differ in {diff}, not only in the observation: rows cannot be shared")
    levels = frozenset({int(source.get("level", 1)), int(target.get("level", 1))})
    if len(levels) > 1 and levels not in SAME_DYNAMICS:
        raise ValueError(
            f"levels {sorted(levels)} have different dynamics (level 0: steady wind, fixed rails); "
            f"rows may be shared only within {[sorted(s) for s in SAME_DYNAMICS]}"
        )


def stratified_sample(rows: dict[tuple[int, float], dict[str, Any]], n: int, seed: int) -> list[tuple]:
    """``n`` keys of ``rows`` drawn with ``seed``: a third violations, a third holds, the rest
    from the others (fewer where a stratum is smaller)."""
    rng = np.random.default_rng(seed)
    keys = sorted(rows)
    strata = [
        [k for k in keys if rows[k]["violation"]],
        [k for k in keys if rows[k]["held"] and not rows[k]["violation"]],
    ]
    strata.append([k for k in keys if not rows[k]["violation"] and not rows[k]["held"]])
    out: list[tuple] = []
    for j, stratum in enumerate(strata):
        want = n - len(out) if j == len(strata) - 1 else min(n // 3, len(stratum))
        take = min(want, len(stratum))
        out += [stratum[i] for i in sorted(rng.choice(len(stratum), take, replace=False))]
    return out


def derive(
    env_id: str,
    source_cfg: dict[str, Any],
    target_cfg: dict[str, Any],
    cache_dir: str | Path | None,
    n_check: int = 48,
    seed: int = 0,
    lanes: int = 16,
    source_rows: dict | None = None,
) -> dict[str, Any]:
    """Copy the source table's rows into the target's after the replay check (module doc).

    ``source_rows`` replaces the source table on disk (tests). Returns the record written to
    ``<target>.derived.json`` (without writing it when ``cache_dir`` is None). Raises
    ``ValueError`` for incompatible configs and ``RuntimeError`` when a replayed value differs
    (then nothing is copied)."""
    from agents.outcomes import OutcomeTable, replay_differences, table_name

    check_compatible(source_cfg, target_cfg)
    if source_rows is None:
        src = OutcomeTable(env_id, source_cfg, cache_dir)
        source_rows = dict(src.rows)
        src.close()
    target = OutcomeTable(env_id, target_cfg, cache_dir, lanes=lanes, threads=1)
    new = {k: r for k, r in source_rows.items() if k not in target.rows}
    keys = stratified_sample(new, n_check, seed) if new else []
    diffs, replay_s, steps = (
        replay_differences(env_id, target.config, new, keys, lanes) if keys else ([], 0.0, 0)
    )
    record = {
        "env": env_id,
        "source": table_name(env_id, source_cfg),
        "target": table_name(env_id, target.config),
        "source_config": source_cfg,
        "target_config": target.config,
        "rows_in_source": len(source_rows),
        "rows_new": len(new),
        "checked": [[int(s), float(a)] for s, a in keys],
        "checked_violations": int(sum(bool(new[k]["violation"]) for k in keys)),
        "checked_holds": int(sum(bool(new[k]["held"]) for k in keys)),
        "differences": len(diffs),
        "replay_s": round(replay_s, 1),
        "replay_env_steps": int(steps),
    }
    if diffs:
        target.close()
        raise RuntimeError(f"{len(diffs)} replayed value(s) differ, e.g. {diffs[:3]}: nothing copied")
    target.rows.update(new)
    target._dirty = bool(new) or target._dirty
    target.close()  # saves
    if target.path is not None:
        record["copied_at"] = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
        dest = target.path.with_name(target.path.name.replace(".csv.gz", ".derived.json"))
        dest.write_text(json.dumps(record, indent=1) + "\n", "utf-8")
    record["target_rows"] = target.rows
    return record


def main(argv: list[str] | None = None) -> int:
    from agents import evaluate as ev
    from agents.outcomes import DEFAULT_CACHE_DIR

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="railwind/SpeedAdvisory-v1")
    p.add_argument("--from-level", type=int, default=1)
    p.add_argument("--level", type=int, default=2)
    p.add_argument("--check", type=int, default=48, help="rows replayed and compared before the copy")
    p.add_argument("--seed", type=int, default=0, help="of the sample")
    p.add_argument("--lanes", type=int, default=16)
    p.add_argument("--outcome-cache", default=str(DEFAULT_CACHE_DIR))
    a = p.parse_args(argv)

    def cfg(level: int) -> dict[str, Any]:
        return ev.eval_config(ev.build_parser().parse_args(["--env", a.env, "--level", str(level)]))[0]

    t0 = time.perf_counter()
    rec = derive(a.env, cfg(a.from_level), cfg(a.level), a.outcome_cache, a.check, a.seed, a.lanes)
    rec.pop("target_rows")
    rec["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps({k: v for k, v in rec.items() if k != "checked"}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
