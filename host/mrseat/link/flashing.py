"""Flashing an STM32F405 over its UART ROM bootloader (`mrseat flash --port DEV IMAGE`: mrseat.cli.flash).

flash checks the image (mrseat.link.image.check_image: a refused image exits 2 before the port is opened), then
runs stm32loader (ST's AN3155 UART bootloader protocol; GPL, so always as a separate program: `python -m
stm32loader` of this interpreter, else the `stm32loader` executable; install it with `pip install -e '.[flash]'`)
twice, each run bounded by a timeout:

1. erase: ``--erase --address 0x0 --length K*1024``. stm32loader turns the range into the page list 0..K-1 (its
   page size is 1 KB) and sends it with EXTENDED ERASE (0x44); the STM32F4 system bootloader reads those codes as
   flash sector numbers, so this erases sectors 0..K-1, the K sectors the image occupies (16, 16, 16, 16, 64,
   128... KB). Sector 11, the parameter store at 0x080E0000, is never erased: a bare ``--erase`` would be a mass
   erase, and ``--erase --address 0x08000000 --length ...`` gives page numbers above 65535 that stm32loader 0.7
   cannot encode. The run also prints the chip id (GET ID), checked against the STM32F405's 0x413 before anything
   is written.
2. write and verify: ``--write --verify --address 0x08000000 --go-address 0x08000000 IMAGE.bin``: written in
   256-byte blocks, read back and compared by stm32loader, then started with GO (no reset line needed; --no-go
   leaves the board in its bootloader). The bootloader is still synchronised from the first run, so stm32loader's
   first 0x7F gets no answer; it retries after its 5 s read timeout and goes on at the NACK (its
   "Bootloader activation timeout -- retrying" line is expected).

stm32loader also drives RTS (BOOT0) and DTR (RESET) at connect and at exit: harmless on a USB-UART whose lines
are not wired, but a pseudo-terminal (socat, ser2net bridges) has no modem lines and stm32loader 0.7 stops with
"Inappropriate ioctl for device". An ELF image is flashed as its loadable segments, written to a temporary .bin.

Exit status: 0 flashed and verified; 1 stm32loader failed, timed out or found another chip (its stderr tail is
printed); 2 the image was refused, stm32loader is not installed, or the port does not exist (nothing opened).
"""
from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from .image import CODE_REGION_BYTES, FLASH_BASE, ImageInfo, read_image

# RM0090 table 5: sectors 0-3 16 KB, 4 64 KB, 5-11 128 KB; sector 11 is the store.
SECTOR_SIZES = (0x4000,) * 4 + (0x10000,) + (0x20000,) * 7
STORE_SECTOR = 11
CHIP_ID_STM32F405 = 0x413  # AN2606: STM32F40x/41x
LOADER_PAGE_BYTES = 1024  # stm32loader's page size, for turning --length into page (here: sector) numbers
BAUD_RANGE = (1200, 115200)  # AN3155: the bootloader detects 1200..115200 baud
SYNC_S = 2 * 5.0 + 5.0  # two 5 s synchronisation attempts, then GET / GET ID
ERASE_ACK_S = 30.0  # stm32loader's wait for the EXTENDED ERASE acknowledgement
RESET_S = 2 * 0.6  # stm32loader's reset pulses (enter and leave)
TAIL_LINES = 15
_CHIP_ID = re.compile(r"Chip id: 0x([0-9A-Fa-f]+)")


@dataclass(frozen=True)
class Step:
    name: str
    argv: list[str]
    timeout_s: float


class FlashError(Exception):
    """stm32loader failed (exit 1)."""


def find_stm32loader() -> list[str] | None:
    """How to run stm32loader: this interpreter's module (located, not imported), else the executable on PATH."""
    if importlib.util.find_spec("stm32loader") is not None:
        return [sys.executable, "-m", "stm32loader"]
    exe = shutil.which("stm32loader")
    return [exe] if exe else None


def sectors_for(size: int) -> int:
    """The number of flash sectors, from sector 0, that hold an image of `size` bytes."""
    end = 0
    for count, sector in enumerate(SECTOR_SIZES, start=1):
        end += sector
        if size <= end:
            if count > STORE_SECTOR:
                break
            return count
    raise ValueError(f"{size} bytes do not fit the {CODE_REGION_BYTES}-byte code region")


def loader_steps(loader: list[str], port: str, baud: int, image_bin: str, size: int, go: bool = True) -> list[Step]:
    """The two stm32loader runs (module docstring), with their timeouts."""
    common = [*loader, "--port", port, "--baud", str(baud), "--no-progress"]
    sectors = sectors_for(size)
    erase = Step("erase", [*common, "--erase", "--address", "0x0", "--length", f"0x{sectors * LOADER_PAGE_BYTES:x}"],
                 SYNC_S + ERASE_ACK_S + RESET_S + 15.0)
    # write + read back: the bytes twice at 11 bits each (8E1), with a factor 3 for the block overheads
    transfer_s = 3.0 * 2 * size * 11 / baud
    write = Step("write+verify", [*common, "--write", "--verify", "--address", f"0x{FLASH_BASE:08x}",
                                  *(["--go-address", f"0x{FLASH_BASE:08x}"] if go else []), image_bin],
                 SYNC_S + RESET_S + transfer_s + 30.0)
    return [erase, write]


def _tail(text: str) -> str:
    lines = [line for line in text.replace("\r", "\n").splitlines() if line.strip()]
    return "\n".join(lines[-TAIL_LINES:])


def _run_step(step: Step, env: dict[str, str]) -> dict:
    started = time.monotonic()
    try:
        proc = subprocess.run(step.argv, capture_output=True, text=True, errors="replace", timeout=step.timeout_s,
                              env=env, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        err = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else (exc.stderr or "")
        raise FlashError(f"stm32loader ({step.name}) did not finish within {step.timeout_s:.0f} s and was stopped:\n"
                         f"{_tail(err)}") from None
    except OSError as exc:
        raise FlashError(f"cannot run {step.argv[0]}: {exc}") from None
    record = {"step": step.name, "command": step.argv, "returncode": proc.returncode,
              "seconds": round(time.monotonic() - started, 3), "output": proc.stdout + proc.stderr}
    if proc.returncode != 0:
        tail = _tail(proc.stderr) or _tail(proc.stdout)
        hint = ("\n(the port has no modem-control lines, e.g. a pseudo-terminal: stm32loader drives RTS/DTR for "
                "BOOT0/RESET and needs a serial device)" if "Inappropriate ioctl for device" in tail else "")
        raise FlashError(f"stm32loader ({step.name}) failed with status {proc.returncode}:\n{tail}{hint}")
    return record


def _child_env() -> dict[str, str]:
    # STM32LOADER_FAMILY would make stm32loader read the UID block, STM32LOADER_SERIAL_PORT is given by --port
    return {k: v for k, v in os.environ.items() if not k.startswith("STM32LOADER_")}


def flash(info: ImageInfo, loader: list[str], port: str, baud: int, go: bool = True) -> dict:
    """Erase, write and verify a checked image; the record of the runs. Raises FlashError."""
    env = _child_env()
    with tempfile.TemporaryDirectory(prefix="mrseat-flash-") as tmp:
        image_bin = info.path
        if info.format != "bin":
            image_bin = Path(tmp) / f"{info.path.stem}.bin"
            image_bin.write_bytes(read_image(info.path)[0])
        steps = loader_steps(loader, port, baud, str(image_bin), info.size_bytes, go)
        records = [_run_step(steps[0], env)]
        match = _CHIP_ID.search(records[0]["output"])
        if match is None:
            raise FlashError(f"stm32loader ({steps[0].name}) printed no chip id:\n{_tail(records[0]['output'])}")
        chip_id = int(match.group(1), 16)
        if chip_id != CHIP_ID_STM32F405:
            raise FlashError(f"the device on {port} reports chip id 0x{chip_id:03x}, not STM32F405 "
                             f"(0x{CHIP_ID_STM32F405:03x}): nothing written (sectors 0-{sectors_for(info.size_bytes) - 1} "
                             "were erased)")
        records.append(_run_step(steps[1], env))
    if "Verification OK" not in records[1]["output"]:
        raise FlashError(f"stm32loader ({steps[1].name}) did not report a verification:\n"
                         f"{_tail(records[1]['output'])}")
    for record in records:
        record["output"] = _tail(record["output"])
    return {"image": info.to_dict(), "port": port, "baud": baud, "chip_id": f"0x{chip_id:03x}",
            "sectors_erased": list(range(sectors_for(info.size_bytes))), "written_at": f"0x{FLASH_BASE:08x}",
            "verified": True, "started": go, "steps": records}
