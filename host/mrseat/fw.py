"""Building the firmware and measuring it (`mrseat fw build`, `mrseat fw size`: mrseat.cli.fw).

Both drive firmware/Makefile. build: host = build/host/libmrseat.so (the ctypes library of
`--impl c`), stm32f405 = build/stm32f405/mrseat.elf + .bin. size: arm-none-eabi-size of the core +
generated objects (the figures the 16 KB flash / 2 KB RAM budget is about, and the top-level keys of
the JSON) and of the whole image. flash_bytes = text + data (the initial values of .data live in flash),
ram_bytes = data + bss (static RAM; the stack is not a section and is not counted). Core and gen hold
no RAM of their own (0): the port owns one mrs_state_t, reported as controller_state_bytes (its sizeof on
the target) and counted with ram_bytes against the 2 KB budget.

A missing toolchain raises ToolchainMissing naming the apt package (the CLI: exit 2); a failing build BuildFailed
with make's output (exit 1).
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from .config import REPO_ROOT

FIRMWARE_DIR = REPO_ROOT / "firmware"
DEFAULT_BUILD = FIRMWARE_DIR / "build"
TARGETS = ("host", "stm32f405")
FLASH_BUDGET_BYTES = 16 * 1024  # core + generated units
RAM_BUDGET_BYTES = 2 * 1024

# tool -> apt package that provides it
_HOST_TOOLS = {"make": "make", "gcc": "gcc"}
_ARM_TOOLS = {"make": "make", "arm-none-eabi-gcc": "gcc-arm-none-eabi",
              "arm-none-eabi-objcopy": "binutils-arm-none-eabi", "arm-none-eabi-size": "binutils-arm-none-eabi"}


class ToolchainMissing(Exception):
    """A compiler or tool is not installed: the message names the apt package."""


class BuildFailed(RuntimeError):
    """make failed, or its output could not be read: the message carries make's output."""


def check_toolchain(target: str) -> None:
    """Raise ToolchainMissing naming the apt packages for what the target needs and lacks."""
    tools = _HOST_TOOLS if target == "host" else _ARM_TOOLS
    missing = {tool: package for tool, package in tools.items() if shutil.which(tool) is None}
    if not missing and target == "stm32f405" and not _newlib_present():
        missing = {"newlib (libc_nano.a)": "libnewlib-arm-none-eabi"}
    if missing:
        packages = " ".join(sorted(set(missing.values())))
        raise ToolchainMissing(f"{', '.join(missing)} not found: apt-get install {packages}")


def _newlib_present() -> bool:
    proc = subprocess.run(["arm-none-eabi-gcc", "-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16",
                           "-mfloat-abi=hard", "-print-file-name=libc_nano.a"], capture_output=True, text=True)
    found = proc.stdout.strip()
    return proc.returncode == 0 and Path(found).is_absolute() and Path(found).is_file()


# One make at a time in a build directory: the lock file that mrseat.control.cimpl and mrseat_hil.nodes take too, so
# concurrent builders (pytest-xdist workers, a campaign's pool, two shells) wait for each other instead of writing
# the same objects at once; the second make then finds everything up to date.
BUILD_LOCK = ".host-build.lock"


def make(target: str, build_dir: Path, *extra: str) -> subprocess.CompletedProcess:
    build_dir = Path(build_dir).resolve()
    args = ["make", "-C", str(FIRMWARE_DIR), f"BUILD={build_dir}", target, *extra]
    try:
        build_dir.mkdir(parents=True, exist_ok=True)
        lock = open(build_dir / BUILD_LOCK, "w")
    except OSError as exc:  # reported as make's own failure to create the directory would be (BuildFailed)
        return subprocess.CompletedProcess(args, 2, "", f"cannot use build directory {build_dir}: {exc}\n")
    with lock:
        try:
            import fcntl

            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        except ImportError:  # pragma: no cover - not POSIX: no lock
            pass
        return subprocess.run(args, capture_output=True, text=True)


def build(target: str, build_dir: Path = DEFAULT_BUILD) -> list[Path]:
    """Build a target; the artefacts. Raises ToolchainMissing, or BuildFailed with make's output."""
    check_toolchain(target)
    proc = make(target, build_dir)
    if proc.returncode != 0:
        raise BuildFailed(f"make {target} failed:\n{proc.stdout}{proc.stderr}")
    build_dir = Path(build_dir).resolve()
    if target == "host":
        return [build_dir / "host" / "libmrseat.so"]
    return [build_dir / "stm32f405" / "mrseat.elf", build_dir / "stm32f405" / "mrseat.bin"]


def _figures(text: int, data: int, bss: int) -> dict:
    return {"text": text, "data": data, "bss": bss, "flash_bytes": text + data, "ram_bytes": data + bss}


def parse_size_output(output: str) -> dict:
    """The two tables of `make size` (Berkeley format): per-object rows and totals of the core + generated
    objects, and the image row."""
    section = None
    objects: dict[str, dict] = {}
    totals = image = None
    state_bytes = None
    for line in output.splitlines():
        stripped = line.strip()
        if stripped.startswith("core + generated objects"):
            section = "objects"
            continue
        if stripped.startswith("image"):
            section = "image"
            continue
        if stripped.startswith("controller state"):
            section = "state"
            continue
        cols = stripped.split()
        if len(cols) < 6 or not all(c.isdigit() for c in cols[:4]):
            continue
        text, data, bss = (int(c) for c in cols[:3])
        name = " ".join(cols[5:])
        if section == "objects":
            if name == "(TOTALS)":
                totals = _figures(text, data, bss)
            else:
                objects[Path(name).name] = _figures(text, data, bss)
        elif section == "image":
            image = _figures(text, data, bss)
        elif section == "state":
            state_bytes = bss
    if totals is None or image is None or state_bytes is None:
        raise BuildFailed(f"could not read the output of make size:\n{output}")
    return {"core_and_generated": dict(totals, objects=objects), "image": image, "state_bytes": state_bytes}


def size(build_dir: Path = DEFAULT_BUILD) -> dict:
    """Build the STM32F405 image and return its figures (the contract keys are those of core + generated)."""
    build("stm32f405", build_dir)
    proc = make("size", build_dir, "-s")
    if proc.returncode != 0:
        raise BuildFailed(f"make size failed:\n{proc.stdout}{proc.stderr}")
    parts = parse_size_output(proc.stdout)
    core_gen = parts["core_and_generated"]
    record = {key: core_gen[key] for key in ("text", "data", "bss", "flash_bytes", "ram_bytes")}
    record.update({
        "target": "stm32f405",
        "figures": "top-level text/data/bss/flash_bytes/ram_bytes are those of core_and_generated",
        "core_and_generated": core_gen,
        "image": dict(parts["image"], note="whole linked image (start-up, board port, MAVLink, libc/libm/libgcc parts); "
                                           "ram_bytes excludes the stack"),
        # core and gen keep no RAM of their own; the caller owns one mrs_state_t (sizeof on the target)
        "controller_state_bytes": parts["state_bytes"],
        "budget": {"flash_bytes": FLASH_BUDGET_BYTES, "ram_bytes": RAM_BUDGET_BYTES,
                   "ram_counted": "ram_bytes + controller_state_bytes"},
        "within_budget": (core_gen["flash_bytes"] <= FLASH_BUDGET_BYTES
                          and core_gen["ram_bytes"] + parts["state_bytes"] <= RAM_BUDGET_BYTES),
    })
    return record
