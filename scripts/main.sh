#!/usr/bin/env bash
# The main job: set up, then the SIL drop-tower campaign (SPEC §3: 2 payloads x 2 heights x CSLC/TTC/OC)
# with the C firmware node and the plant exchanging real CAN frames over the virtual bus in lockstep.
# Writes results/<campaign>-<timestamp>/: results.json, report.md, and per run a record, CSV traces, a
# .blf CAN log and a plot. Extra arguments go to `mrseat campaign run` (e.g. --impl python, --workers 1).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
workers=$(( $(nproc) < 2 ? 1 : 2 ))
.venv/bin/mrseat campaign run config/scenarios/drop_tower.toml --impl c --bus virtual --workers "$workers" "$@"
