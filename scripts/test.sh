#!/usr/bin/env bash
# Set up, then run the whole test suite (tests marked slow are left out; run them with -m slow; none at present).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m pytest "$@"
