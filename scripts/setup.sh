#!/usr/bin/env bash
# Create .venv at the repository root and install mrseat (editable) with its test and flash extras, with the code
# generators at the exact versions of constraints.txt (their output is committed: firmware/gen).
# As root on Debian, also install what is missing of the C toolchains: gcc and make build the compiled plant
# (host/mrseat/physics/native) and the host firmware library; the rest is the firmware's cross build and tests.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
DEBIAN_PACKAGES="gcc make gcc-arm-none-eabi libnewlib-arm-none-eabi cppcheck valgrind qemu-system-arm clang dfu-util openocd clang-format"
missing=""
command -v gcc >/dev/null 2>&1 || missing="yes"
command -v make >/dev/null 2>&1 || missing="yes"
command -v arm-none-eabi-gcc >/dev/null 2>&1 || missing="yes"
command -v cppcheck >/dev/null 2>&1 || missing="yes"
command -v valgrind >/dev/null 2>&1 || missing="yes"
command -v qemu-system-arm >/dev/null 2>&1 || missing="yes"
command -v clang >/dev/null 2>&1 || missing="yes"
command -v clang-format >/dev/null 2>&1 || missing="yes"
command -v dfu-util >/dev/null 2>&1 || missing="yes"
command -v openocd >/dev/null 2>&1 || missing="yes"
[ -e /usr/lib/arm-none-eabi/newlib/libc.a ] || [ -e /usr/lib/arm-none-eabi/lib/libc.a ] || missing="yes"
if [ -n "$missing" ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing $DEBIAN_PACKAGES"
    DEBIAN_FRONTEND=noninteractive apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $DEBIAN_PACKAGES >/dev/null
  else
    echo "setup: the plant and the firmware tests need: $DEBIAN_PACKAGES (not root or no apt-get: install them yourself)" >&2
  fi
fi
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -c constraints.txt -e '.[test,flash,lint]'
