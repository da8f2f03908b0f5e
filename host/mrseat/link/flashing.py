"""Flashing an STM32F405 (`mrseat flash [--method serial|dfu|swd] IMAGE`: mrseat.cli.flash; docs/FLASHING.md).

Three backends, each a separate program run as a subprocess under a timeout, after the image's checks
(mrseat.link.image.check_image: a refused image exits 2 before any of them runs):

- serial (the default, `--port DEV`): stm32loader over the UART ROM bootloader (AN3155), below;
- dfu: a DfuSe file (mrseat.link.dfuse) downloaded by dfu-util to the USB DFU ROM bootloader (AN3156, 0483:df11);
- swd: OpenOCD with an ST-Link and the STM32F4 target config, `program IMAGE.bin 0x08000000 verify reset exit`.

The serial backend:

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

from . import dfuse
from .image import CODE_REGION_BYTES, FLASH_BASE, ImageInfo, check_bytes, read_image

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
    """The flashing program failed (exit 1)."""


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


METHODS = ("serial", "dfu", "swd")
# the program each USB/SWD backend runs, and the Debian package that has it
TOOLS = {"dfu": ("dfu-util", "dfu-util"), "swd": ("openocd", "openocd")}
DFU_DEVICE = f"{dfuse.ST_VENDOR_ID:04x}:{dfuse.ST_DFU_PRODUCT_ID:04x}"
# RM0090 table 40 (x32 parallelism): sector erase up to 1 s for 16 KB, 2 s for 128 KB; 4 s is the margin
SECTOR_ERASE_MAX_S = 4.0
USB_FS_WRITE_BYTES_PER_S = 8_000.0  # DfuSe: 2 KB blocks, each a DNLOAD + GETSTATUS polls (a slow host's figure)
SWD_WRITE_BYTES_PER_S = 8_000.0  # ST-Link V2 flash loader, at its slowest adapter speed
TOOL_START_S = 15.0  # the program starting, finding the device or probe, and the reset at the end
OPENOCD_INTERFACE = "interface/stlink.cfg"
OPENOCD_TARGET = "target/stm32f4x.cfg"


def find_tool(method: str) -> str | None:
    """The path of the program the dfu or swd backend runs, or None."""
    return shutil.which(TOOLS[method][0])


def tool_missing_message(method: str) -> str:
    exe, package = TOOLS[method]
    return f"--method {method} runs {exe}, which is not on PATH: apt-get install {package}"


def _transfer_timeout_s(size: int, bytes_per_s: float) -> float:
    # erase of every sector the image touches, the write and (swd) the read-back, then a factor 2 margin
    return TOOL_START_S + 2.0 * (sectors_for(size) * SECTOR_ERASE_MAX_S + 2 * size / bytes_per_s)


def dfu_steps(dfu_util: str, dfu_file: str, size: int) -> list[Step]:
    """The dfu-util run: download the DfuSe file (its element says 0x08000000), then leave DFU mode.

    No address after -s: dfu-util refuses an address with a DfuSe file (the file carries it) and takes the
    modifier alone. DfuSe erases each page (here: sector) just before writing into it, so only the image's
    sectors are erased; no ``mass-erase`` modifier, so sector 11, the store, is kept."""
    return [Step("download", [dfu_util, "-d", DFU_DEVICE, "-a", "0", "-s", ":leave", "-D", dfu_file],
                 _transfer_timeout_s(size, USB_FS_WRITE_BYTES_PER_S))]


def openocd_config(info: ImageInfo) -> str:
    """The board config `--method swd` writes next to the image and passes with -f (the ST-Link, the F4 target)."""
    sectors = sectors_for(info.size_bytes)
    end = FLASH_BASE + sum(SECTOR_SIZES[:sectors])
    return (f"# mrseat flash --method swd: {info.board} over an ST-Link (SWD)\n"
            f"# image {info.path.name}: {info.size_bytes} bytes at 0x{FLASH_BASE:08x}, CRC 0x{info.crc32:08x}, "
            f"build id {info.build_id}\n"
            f"# program erases only the sectors it writes: 0-{sectors - 1} (0x{FLASH_BASE:08x}..0x{end:08x}); "
            f"sector {STORE_SECTOR}, the parameter store, is kept\n"
            f"source [find {OPENOCD_INTERFACE}]\n"
            f"source [find {OPENOCD_TARGET}]\n")


def swd_steps(openocd: str, config: str, image_bin: str, size: int) -> list[Step]:
    """The OpenOCD run: `program` = init, reset halt, `flash write_image erase` (the sectors the image covers
    only), verify_image (read back and compared), reset run, shutdown."""
    return [Step("program", [openocd, "-f", config, "-c", f"program {image_bin} 0x{FLASH_BASE:08x} verify reset exit"],
                 _transfer_timeout_s(size, SWD_WRITE_BYTES_PER_S))]


def _tail(text: str) -> str:
    lines = [line for line in text.replace("\r", "\n").splitlines() if line.strip()]
    return "\n".join(lines[-TAIL_LINES:])


def _run_step(step: Step, env: dict[str, str], tool: str = "stm32loader") -> dict:
    started = time.monotonic()
    try:
        proc = subprocess.run(step.argv, capture_output=True, text=True, errors="replace", timeout=step.timeout_s,
                              env=env, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as exc:
        err = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else (exc.stderr or "")
        raise FlashError(f"{tool} ({step.name}) did not finish within {step.timeout_s:.0f} s and was stopped:\n"
                         f"{_tail(err)}") from None
    except OSError as exc:
        raise FlashError(f"cannot run {step.argv[0]}: {exc}") from None
    record = {"step": step.name, "command": step.argv, "returncode": proc.returncode,
              "seconds": round(time.monotonic() - started, 3), "output": proc.stdout + proc.stderr}
    if proc.returncode != 0:
        tail = _tail(proc.stderr) or _tail(proc.stdout)
        hint = ("\n(the port has no modem-control lines, e.g. a pseudo-terminal: stm32loader drives RTS/DTR for "
                "BOOT0/RESET and needs a serial device)" if "Inappropriate ioctl for device" in tail else "")
        raise FlashError(f"{tool} ({step.name}) failed with status {proc.returncode}:\n{tail}{hint}")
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


def _flash_bytes(info: ImageInfo) -> bytes:
    data = read_image(info.path)[0]
    check_bytes(data, info.path, info.format)  # the bytes written are the bytes checked, even if the file changed
    return data


def write_dfu(info: ImageInfo, path: Path) -> bytes:
    """Write the checked image as a DfuSe file (one element at 0x08000000, ST's bootloader VID:PID); its bytes."""
    data = dfuse.build(_flash_bytes(info), FLASH_BASE)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return data


def _image_record(info: ImageInfo, method: str, steps: list[Step], records: list[dict]) -> dict:
    for record in records:
        record["output"] = _tail(record["output"])
    return {"image": info.to_dict(), "method": method, "commands": [s.argv for s in steps],
            "sectors_erased": list(range(sectors_for(info.size_bytes))), "written_at": f"0x{FLASH_BASE:08x}",
            "steps": records}


def flash_dfu(info: ImageInfo, dfu_util: str, dfu_out: Path | None = None) -> dict:
    """Download a checked image with dfu-util as a DfuSe file (kept at dfu_out if given). Raises FlashError."""
    with tempfile.TemporaryDirectory(prefix="mrseat-flash-") as tmp:
        dfu_file = dfu_out or Path(tmp) / f"{info.path.stem}.dfu"
        write_dfu(info, dfu_file)
        steps = dfu_steps(dfu_util, str(dfu_file), info.size_bytes)
        records = [_run_step(steps[0], dict(os.environ), "dfu-util")]
    result = _image_record(info, "dfu", steps, records)
    # the DFU bootloader reports each block's write status; dfu-util reads nothing back
    result.update(dfu_file=str(dfu_file) if dfu_out else None, verified=False, started=True)
    return result


def flash_swd(info: ImageInfo, openocd: str) -> dict:
    """Program, verify and reset a checked image with OpenOCD over an ST-Link. Raises FlashError."""
    with tempfile.TemporaryDirectory(prefix="mrseat-flash-") as tmp:
        image_bin = Path(tmp) / f"{info.path.stem}.bin"  # the checked bytes (an ELF's loadable segments)
        image_bin.write_bytes(_flash_bytes(info))
        config = Path(tmp) / "mrseat-stm32f405.cfg"
        config.write_text(openocd_config(info))
        steps = swd_steps(openocd, str(config), str(image_bin), info.size_bytes)
        records = [_run_step(steps[0], dict(os.environ), "openocd")]
    if "Verified OK" not in records[0]["output"]:
        raise FlashError(f"openocd (program) did not report a verification:\n{_tail(records[0]['output'])}")
    result = _image_record(info, "swd", steps, records)
    result.update(verified=True, started=True)
    return result
