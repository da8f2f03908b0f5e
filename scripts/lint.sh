#!/usr/bin/env bash
# Lint and type gates, from the repository root with the venv's tools (config: ruff.toml, mypy.ini,
# .clang-format, .importlinter). Every gate runs; the exit status is non-zero if any found something,
# and the last lines name the gates that failed.
set -uo pipefail
cd "$(dirname "$0")/.."
VENV_BIN=${VENV_BIN:-.venv/bin}
CLANG_FORMAT=${CLANG_FORMAT:-clang-format}
failed=()

gate() {
  local name=$1
  shift
  echo "== lint: $name"
  if ! "$@"; then
    failed+=("$name")
  fi
}

need() {
  if ! command -v "$1" >/dev/null 2>&1; then
    echo "lint: $1 not found ($2)" >&2
    return 1
  fi
}

run_ruff() { need "$VENV_BIN/ruff" "pip install ruff" && "$VENV_BIN/ruff" check --no-cache .; }
run_mypy() { need "$VENV_BIN/mypy" "pip install mypy" && "$VENV_BIN/mypy" --config-file mypy.ini; }

# Hand-written C only (the firmware's, and the host's compiled plant and native loop): firmware/gen is written by
# `mrseat codegen`. .clang-format was chosen with
# clang-format 14 (Debian 12); another major version may lay some lines out differently.
run_clang_format() {
  need "$CLANG_FORMAT" "apt-get install clang-format" || return 1
  local version
  version=$("$CLANG_FORMAT" --version | sed -n 's/.*version \([0-9][0-9]*\)\..*/\1/p')
  if [ "$version" != "14" ]; then
    echo "lint: note: $CLANG_FORMAT is version ${version:-unknown}, .clang-format was chosen with 14" >&2
  fi
  local files
  mapfile -t files < <(find firmware/core firmware/port firmware/tests firmware/tools host/mrseat \
    -type f \( -name '*.c' -o -name '*.h' \) 2>/dev/null | sort)
  if [ "${#files[@]}" -eq 0 ]; then
    echo "lint: no firmware C found" >&2
    return 1
  fi
  "$CLANG_FORMAT" --style=file --dry-run -Werror "${files[@]}"
}

run_import_linter() {
  need "$VENV_BIN/lint-imports" "pip install import-linter" &&
    "$VENV_BIN/lint-imports" --no-logo --cache-dir build/import-linter-cache
}

gate ruff run_ruff
gate mypy run_mypy
gate clang-format run_clang_format
if [ -f .importlinter ]; then
  gate import-linter run_import_linter
fi

if [ "${#failed[@]}" -ne 0 ]; then
  echo "lint: FAILED: ${failed[*]}" >&2
  exit 1
fi
echo "lint: all gates passed"
