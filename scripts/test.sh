#!/usr/bin/env bash
# Set up, then run the whole test suite, slow tests included, on one pytest-xdist worker per core (pyproject.toml
# addopts). Arguments go to pytest: -m "not slow" is the quick loop, -n 0 runs in one process.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/lint.sh  # ruff, mypy, clang-format (check only), import-linter: a finding fails the run
exec .venv/bin/python -m pytest "$@"
