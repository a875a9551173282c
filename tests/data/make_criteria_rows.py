"""Write ``criteria_rows.json``: the table rows (summary and every limit set's columns, without
the code-dependent ``case_key``) of ten short runs that stay safe, exceed limits, lift wheels
and overturn, computed with the numpy criteria of commit 7d841cc (before the compiled kernels
of ``railwind.criteria._kernels``). ``tests/criteria/test_kernels.py`` requires the current
code to give the same rows, bit for bit. Run from the repository root with that commit's
``src`` first on the path: ``PYTHONPATH=src:. python tests/data/make_criteria_rows.py``."""

import json
from pathlib import Path

from railwind.analysis.case import run_case
from tests.criteria.golden_cases import golden_cases


def main() -> None:
    rows = []
    for case in golden_cases():
        row = dict(run_case(case)["row"])
        row.pop("case_key")
        rows.append({"case": case.to_dict(), "row": row})
    path = Path(__file__).with_name("criteria_rows.json")
    path.write_text(json.dumps(rows, indent=1, allow_nan=False) + "\n")
    print(f"{len(rows)} rows -> {path}")


if __name__ == "__main__":
    main()
