"""`mrseat fw build --target {host,stm32f405}`, `mrseat fw size --target stm32f405 [--json]` and
`mrseat fw check IMAGE [--json]` (the checks `mrseat flash` runs first: mrseat.link.image). The SIL bench adds
`fw run` (QEMU)."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..fw import DEFAULT_BUILD, TARGETS, build, size
from .common import emit_json, input_file, output_dir


def register(verbs) -> None:
    verbs.group("fw", help="build the firmware (host library, STM32F405 image) and report its size")
    b = verbs.add_to("fw", "build", cmd_build, help="build the host shared library or the STM32F405 image")
    b.add_argument("--target", required=True, choices=TARGETS)
    b.add_argument("--build-dir", type=Path, default=DEFAULT_BUILD, metavar="DIR",
                   help="output directory (default: firmware/build)")
    s = verbs.add_to("fw", "size", cmd_size, help="flash and RAM of the core + generated units and of the whole image")
    s.add_argument("--target", required=True, choices=("stm32f405",))
    s.add_argument("--build-dir", type=Path, default=DEFAULT_BUILD, metavar="DIR",
                   help="output directory (default: firmware/build)")
    s.add_argument("--json", action="store_true", help="print the figures as JSON")
    c = verbs.add_to("fw", "check", cmd_check,
                     help="check an STM32F405 image: size, vector table, header, CRC, build id")
    c.add_argument("image", type=Path, metavar="IMAGE", help="build/stm32f405/mrseat.bin or mrseat.elf")
    c.add_argument("--json", action="store_true", help="print the image information as JSON")


def cmd_build(args: argparse.Namespace) -> int:
    for path in build(args.target, output_dir("--build-dir", args.build_dir) or DEFAULT_BUILD):
        print(path)
    return 0


def cmd_size(args: argparse.Namespace) -> int:
    record = size(output_dir("--build-dir", args.build_dir) or DEFAULT_BUILD)
    if args.json:
        emit_json(record)
    else:
        print_size(record)
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from ..link.image import check_image

    info = check_image(input_file("IMAGE", args.image))  # ImageError: `refused`, exit 2
    if args.json:
        emit_json(info.to_dict())
    else:
        print(info.summary())
    return 0


def print_size(record: dict) -> None:
    rows = [("core + generated", record["core_and_generated"]), ("whole image", record["image"])]
    print(f"{'':18s} {'text':>7s} {'data':>6s} {'bss':>6s} {'flash':>7s} {'RAM':>6s}")
    for name, fig in rows:
        print(f"{name:18s} {fig['text']:7d} {fig['data']:6d} {fig['bss']:6d} {fig['flash_bytes']:7d} "
              f"{fig['ram_bytes']:6d}")
    for name, fig in record["core_and_generated"]["objects"].items():
        print(f"  {name:16s} {fig['text']:7d} {fig['data']:6d} {fig['bss']:6d}")
    budget = record["budget"]
    core_gen = record["core_and_generated"]
    print(f"controller state (mrs_state_t, owned by the port): {record['controller_state_bytes']} B")
    print(f"budget (core + generated): flash {core_gen['flash_bytes']} / {budget['flash_bytes']} B, "
          f"RAM {core_gen['ram_bytes'] + record['controller_state_bytes']} / {budget['ram_bytes']} B "
          f"(static + one state): "
          f"{'within' if record['within_budget'] else 'OVER'}")
