"""The results store: one atomically written JSON file per finished case.

Layout inside the output folder::

    cases/<key>.json   {"key", "case", "row", "meta"} of one finished case
    store.log          one JSON line per stored case (key, wall time, process) - an audit trail

Only the driving process writes (workers return records), and each file is written with
:func:`railwind._io.atomic_write_json` (temporary file + ``os.replace``), so a run killed at any
moment, SIGKILL included, leaves only complete case files: a resumed run trusts every file it
finds and computes only the missing keys. The log line is appended after the file is in place,
so it never names a case whose file is missing.

A case's key (:meth:`railwind.analysis.Case.key`) hashes the case, the store schema, the code
fingerprint (the source of physics, simulate, criteria and the row layout) and
:func:`limit_set_key`: a limit set registered from outside the package
(:func:`railwind.criteria.register_limit_set`) adds columns to every row, so it changes every key
and the rows stored without it are not served. With only the built-in sets the key has no limit-set
part and is what it was before the registry was part of it.

Why keys change: the code fingerprint changes with any edit of those files (so every key after an
upgrade of the model: a resumed sweep computes again, and the runner's message says the
fingerprints differ); the limit-set part changes when the registered sets do.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from railwind._io import atomic_write_json


def limit_set_key() -> dict[str, str]:
    """The limit-set part of a case key.

    Returns
    -------
    dict
        ``{}`` while :data:`railwind.criteria.LIMIT_SETS` holds just the built-in sets (their code
        is in the code fingerprint), else ``{"limit_sets": <registry fingerprint, 16 hex>}`` of
        :func:`railwind.criteria.registry_fingerprint`.
    """
    from railwind import criteria

    fp = criteria.registry_fingerprint()
    return {} if fp is None else {"limit_sets": fp}


class ResultStore:
    """Case records under ``<root>/cases``.

    Parameters
    ----------
    root : path
        The output folder (created on the first write).
    """

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        self.cases_dir = self.root / "cases"
        self.log_path = self.root / "store.log"

    def path(self, key: str) -> Path:
        return self.cases_dir / f"{key}.json"

    def keys(self) -> set[str]:
        """Keys of the finished cases."""
        if not self.cases_dir.is_dir():
            return set()
        # Temporary files of an interrupted write start with "." and end in ".tmp": skipped.
        return {p.stem for p in self.cases_dir.glob("*.json") if not p.name.startswith(".")}

    def has(self, key: str) -> bool:
        return self.path(key).is_file()

    def get(self, key: str) -> dict[str, Any]:
        with open(self.path(key), encoding="utf-8") as f:
            return json.load(f)

    def put(self, record: dict[str, Any]) -> None:
        """Store a record from :func:`railwind.analysis.run_case` (atomically), then log it."""
        key = record["key"]
        atomic_write_json(self.path(key), record)
        line = {
            "key": key,
            "stored_at": time.time(),
            "writer_pid": os.getpid(),
            "elapsed_s": record.get("meta", {}).get("elapsed_s"),
        }
        with open(self.log_path, "a", encoding="utf-8") as f:
            f.write(json.dumps(line) + "\n")

    def explain_misses(self, cases: list, *, max_files: int = 2000) -> str | None:
        """Why ``cases`` that are not in the store are not, if the store holds the same cases
        under other keys: the model code, the schema, the package version or the registered limit
        sets changed since they were computed (the key hashes them all, see
        :func:`railwind.analysis.case.case_key`).

        Returns None when nothing stored matches a missing case (new cases, or an empty store).
        At most ``max_files`` stored records are read.
        """
        from railwind.analysis.case import STORE_SCHEMA, Case, code_fingerprint

        have = self.keys()
        missing = {_case_text(c): c for c in cases if c.key() not in have}
        if not missing or not have:
            return None
        stale: dict[str, int] = {}
        for key in sorted(have)[:max_files]:
            try:
                record = self.get(key)
                text = _case_text(Case.from_dict(record["case"]))
            except (OSError, ValueError, TypeError, KeyError):
                continue  # an unreadable or foreign file explains nothing
            if text in missing:
                code = record.get("meta", {}).get("code")
                reason = f"another store schema, version or limit-set registry (now schema {STORE_SCHEMA})"
                if code != code_fingerprint():
                    reason = f"model code {code} (now {code_fingerprint()})"
                stale[reason] = stale.get(reason, 0) + 1
        if not stale:
            return None
        parts = "; ".join(f"{n} computed with {reason}" for reason, n in stale.items())
        n = sum(stale.values())
        where = f"{n} of the {len(missing)} cases to compute are in {self.root} under other keys"
        return f"{where} ({parts}): they are computed again"

    def log_entries(self) -> list[dict[str, Any]]:
        """Parsed ``store.log`` lines (a line cut by a kill is skipped)."""
        if not self.log_path.is_file():
            return []
        out = []
        for line in self.log_path.read_text(encoding="utf-8").splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return out


def _case_text(case) -> str:
    # the identity of a case without the code: its key fields as canonical JSON
    return json.dumps(case.key_dict(), sort_keys=True, allow_nan=True)
