"""`mrseat flash --port DEV IMAGE`: check the image, then flash it with stm32loader (mrseat.link.flashing).

Exit status: 0 flashed and verified; 1 stm32loader failed, timed out or found another chip (its stderr tail is
printed); 2 the image was refused, stm32loader is not installed, or the port does not exist (nothing opened).
"""
from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

from ..link import flashing
from ..link.image import FLASH_BASE, check_image
from .common import emit_json, input_file, number
from .errors import UsageError


def register(verbs) -> None:
    p = verbs.add("flash", cmd_flash,
                  help="check an STM32F405 image and flash it over the UART bootloader (stm32loader)",
                  description="Check IMAGE (`mrseat fw check`), then erase the flash sectors it needs, write it at "
                              "0x08000000 and verify it with stm32loader (AN3155). The parameter store (sector 11) "
                              "is kept.")
    p.add_argument("image", type=Path, metavar="IMAGE", help="build/stm32f405/mrseat.bin or mrseat.elf")
    p.add_argument("--port", required=True, metavar="DEV", help="the board's UART, e.g. /dev/ttyUSB0")
    low, high = flashing.BAUD_RANGE
    p.add_argument("--baud", type=number(low, high, integer=True), default=115200,
                   help=f"bootloader baud rate, [{low}, {high}] (the bootloader's autobaud range; default 115200)")
    p.add_argument("--no-go", action="store_true", help="leave the board in its bootloader (no GO at 0x08000000)")
    p.add_argument("--dry-run", action="store_true", help="check the image and print the stm32loader commands")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def cmd_flash(args: argparse.Namespace) -> int:
    info = check_image(input_file("IMAGE", args.image))  # a refused image: exit 2, the port never opened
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
