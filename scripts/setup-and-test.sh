#!/usr/bin/env bash
# Install railwind with every optional part and the test tools, then run the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pip install --quiet --upgrade pip
python -m pip install --quiet -e ".[dev]"
python -m ruff check .
python -m ruff format --check .
lint-imports  # the layering contracts in pyproject.toml ([tool.importlinter])
python -m pytest -n 2 --durations=15 "$@"
