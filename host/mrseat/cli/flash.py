"""`mrseat flash [--method serial|dfu|swd] IMAGE`: check the image, then flash it (mrseat.link.flashing).

serial (default, `--port DEV`): stm32loader over the UART bootloader; dfu: a DfuSe file downloaded by dfu-util over
USB; swd: OpenOCD over an ST-Link. docs/FLASHING.md says how each keeps the parameter store (sector 11).

Exit status: 0 flashed (and verified, but for dfu); 1 the program failed, timed out or found another chip (its
stderr tail is printed); 2 the image was refused, the program is not installed, a flag is wrong or the port does not
exist (no program run).
"""
from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

from ..link import flashing
from ..link.image import FLASH_BASE, check_image
from .common import emit_json, input_file, number, output_file
from .errors import UsageError

DEFAULT_BAUD = 115200


def register(verbs) -> None:
    p = verbs.add("flash", cmd_flash,
                  help="check an STM32F405 image and flash it (UART bootloader, USB DFU or SWD)",
                  description="Check IMAGE (`mrseat fw check`), then erase the flash sectors it needs and write it "
                              "at 0x08000000: --method serial (default) with stm32loader over the UART bootloader "
                              "(AN3155, verified), dfu with dfu-util over the USB DFU bootloader (a DfuSe file), "
                              "swd with OpenOCD over an ST-Link (verified). The parameter store (sector 11) is "
                              "kept.")
    p.add_argument("image", type=Path, metavar="IMAGE", help="build/stm32f405/mrseat.bin or mrseat.elf")
    p.add_argument("--method", choices=flashing.METHODS, default="serial",
                   help="serial: stm32loader, UART (default); dfu: dfu-util, USB DFU (BOOT0 high, 0483:df11); "
                        "swd: openocd, ST-Link")
    p.add_argument("--port", metavar="DEV", help="the board's UART, e.g. /dev/ttyUSB0 (required with serial)")
    low, high = flashing.BAUD_RANGE
    p.add_argument("--baud", type=number(low, high, integer=True), default=None,
                   help=f"bootloader baud rate, [{low}, {high}] (the bootloader's autobaud range; default 115200)")
    p.add_argument("--no-go", action="store_true", help="leave the board in its bootloader (no GO at 0x08000000)")
    p.add_argument("--dfu-out", type=Path, metavar="FILE.dfu",
                   help="with --method dfu: keep the DfuSe file written for dfu-util here")
    p.add_argument("--dry-run", action="store_true",
                   help="check the image and print the commands (with dfu and --dfu-out: write the DfuSe file)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def cmd_flash(args: argparse.Namespace) -> int:
    if args.method == "serial":
        if args.port is None:
            raise UsageError("--port DEV is required with --method serial (the board's UART, e.g. /dev/ttyUSB0)")
        if args.dfu_out is not None:
            raise UsageError("--dfu-out is only for --method dfu")
        args.baud = DEFAULT_BAUD if args.baud is None else args.baud
    else:
        for flag, value in (("--port", args.port), ("--baud", args.baud), ("--no-go", args.no_go or None)):
            if value is not None:
                raise UsageError(f"{flag} is only for --method serial (dfu and swd always start the image)")
        if args.dfu_out is not None and args.method != "dfu":
            raise UsageError("--dfu-out is only for --method dfu")
    dfu_out = output_file("--dfu-out", args.dfu_out, (".dfu",))
    info = check_image(input_file("IMAGE", args.image))  # a refused image: exit 2, no program run
    if args.method != "serial":
        return _flash_usb_or_swd(args, info, dfu_out)
    loader = flashing.find_stm32loader()
    if loader is None:
        if not args.dry_run:
            raise UsageError("stm32loader is not installed: pip install -e '.[flash]' (or pip install "
                             "'stm32loader>=0.7')")
        loader = [sys.executable, "-m", "stm32loader"]
    if args.dry_run:
        image_bin = str(args.image) if info.format == "bin" else f"TMPDIR/{args.image.stem}.bin"
        steps = flashing.loader_steps(loader, args.port, args.baud, image_bin, info.size_bytes, not args.no_go)
        if args.json:
            emit_json({"dry_run": True, "image": info.to_dict(), "port": args.port, "baud": args.baud,
                       "commands": [s.argv for s in steps], "timeouts_s": [s.timeout_s for s in steps]})
        else:
            for step in steps:
                print(shlex.join(step.argv))
            if info.format == "elf":
                print(f"# {args.image} is an ELF: its loadable segments are written to "
                      f"TMPDIR/{args.image.stem}.bin first")
        return 0
    if os.sep in args.port and not os.path.exists(args.port):
        raise UsageError(f"--port {args.port}: does not exist")
    result = flashing.flash(info, loader, args.port, args.baud, not args.no_go)  # FlashError: exit 1
    if args.json:
        emit_json(result)
    else:
        print(f"flashed {info.path} to {args.port}: {info.size_bytes} bytes at 0x{FLASH_BASE:08x}, CRC "
              f"0x{info.crc32:08x}, build id {info.build_id}; sectors 0-{result['sectors_erased'][-1]} erased "
              f"(store sector {flashing.STORE_SECTOR} kept), written, verified"
              + (", started (GO 0x08000000)" if result["started"] else ", left in the bootloader"))
    return 0


def _flash_usb_or_swd(args: argparse.Namespace, info, dfu_out: Path | None) -> int:
    tool = flashing.find_tool(args.method)
    if tool is None:
        if not args.dry_run:
            raise UsageError(flashing.tool_missing_message(args.method))
        tool = flashing.TOOLS[args.method][0]
    if args.dry_run:
        record: dict = {"dry_run": True, "method": args.method, "image": info.to_dict()}
        if args.method == "dfu":
            dfu_file = str(dfu_out) if dfu_out else f"TMPDIR/{args.image.stem}.dfu"
            if dfu_out:
                flashing.write_dfu(info, dfu_out)
            steps = flashing.dfu_steps(tool, dfu_file, info.size_bytes)
            record["dfu_file"] = str(dfu_out) if dfu_out else None
        else:
            steps = flashing.swd_steps(tool, "TMPDIR/mrseat-stm32f405.cfg", f"TMPDIR/{args.image.stem}.bin",
                                       info.size_bytes)
            record["config"] = flashing.openocd_config(info)
        record.update(commands=[s.argv for s in steps], timeouts_s=[s.timeout_s for s in steps])
        if args.json:
            emit_json(record)
        else:
            for step in steps:
                print(shlex.join(step.argv))
            if args.method == "swd":
                print("# TMPDIR/mrseat-stm32f405.cfg:")
                print("".join(f"#   {line}\n" for line in record["config"].splitlines()), end="")
                print(f"# TMPDIR/{args.image.stem}.bin: the checked image bytes")
            elif dfu_out:
                print(f"# {dfu_out}: DfuSe file written ({dfu_out.stat().st_size} bytes)")
        return 0
    if args.method == "dfu":
        result = flashing.flash_dfu(info, tool, dfu_out)  # FlashError: exit 1
    else:
        result = flashing.flash_swd(info, tool)
    if args.json:
        emit_json(result)
    else:
        how = ("over USB DFU (dfu-util), not read back" if args.method == "dfu"
               else "over SWD (openocd), verified")
        print(f"flashed {info.path}: {info.size_bytes} bytes at 0x{FLASH_BASE:08x}, CRC 0x{info.crc32:08x}, build "
              f"id {info.build_id}; sectors 0-{result['sectors_erased'][-1]} erased (store sector "
              f"{flashing.STORE_SECTOR} kept), written {how}, started")
    return 0
