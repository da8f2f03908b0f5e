"""The SIL bench's verbs, added to `mrseat` through the entry point `mrseat.cli` -> `mrseat_hil.cli:register`
(mrseat never imports mrseat_hil): `campaign run|replay`, `verify pil`, `fw run`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mrseat.cli.common import config_dir, emit_json, input_file, number, output_dir
from mrseat.cli.errors import UNAVAILABLE, USER_ERROR, register as register_error

from .nodes import IMPLS

IN_PROCESS_IMPLS = ("python", "c")


def register(verbs) -> None:
    from .bus import BusUnavailable, BusUrlError
    from .qemu import QemuUnavailable
    from .qemu_gdb import LINKS as QEMU_LINKS
    from .replay import ReplayError

    register_error(BusUrlError, USER_ERROR)
    register_error(ReplayError, USER_ERROR, "refused")
    register_error(BusUnavailable, UNAVAILABLE, "bus unavailable")
    register_error(QemuUnavailable, UNAVAILABLE, "unavailable")

    verbs.group("campaign", help="SIL campaigns over CAN: the plant node and the firmware in lockstep")
    r = verbs.add_to("campaign", "run", cmd_run,
                     help="run a campaign file (config/scenarios/*.toml); writes results.json, a report, and per "
                          "run a record, CSV traces, a .blf CAN log and a plot")
    r.add_argument("file", type=Path, metavar="FILE.toml")
    r.add_argument("--impl", default="c", choices=IMPLS,
                   help="controller node: Python mirror or C in this process, the C host executable in its own "
                   "process, or the Cortex-M4 image under QEMU over SLCAN (default c)")
    r.add_argument("--bus", default="virtual", metavar="URL",
                   help="virtual (default), udp://127.0.0.1:PORT[?peer=PORT] (PORT 0: free ports per run), "
                   "socketcan://vcan0")
    r.add_argument("--out", type=Path, metavar="DIR", help="default results/<campaign>-<timestamp>")
    r.add_argument("--qemu-link", choices=QEMU_LINKS, default=None,
                   help="with --impl qemu: how the plant reaches the image: gdb (default: frames in and out of the "
                   "USART1 rings through QEMU's gdbstub, several times faster) or slcan (SLCAN over the emulated "
                   "USART, as a slcand-style adapter would); docs/QEMU_LINK.md")
    r.add_argument("--qemu-cpu", default=None, metavar="auto|none|N",
                   help="with --impl qemu: the one CPU of each run's plant and QEMU (they work in turn; across two "
                   "CPUs each hand-off is a cross-CPU wake-up): auto (default: a CPU no other lockstep run holds, "
                   "the caller's own when its mask has one), none (the scheduler's choice) or a CPU number; "
                   "docs/QEMU_LINK.md")
    r.add_argument("--workers", type=number(1, 64, integer=True), default=1,
                   help="runs in parallel (processes), [1, 64] (default 1)")
    r.add_argument("--json", action="store_true", help="print results.json to stdout")
    r.add_argument("--config", metavar="DIR", type=config_dir)
    y = verbs.add_to("campaign", "replay", cmd_replay,
                     help="feed a run's logged plant frames to a controller; compare its commands")
    y.add_argument("log", type=Path, metavar="LOG.blf")
    y.add_argument("--impl", default="c", choices=IN_PROCESS_IMPLS)
    y.add_argument("--setup", type=Path, help="the run's can.setup.json (default: beside the log)")
    y.add_argument("--json", action="store_true")

    pil = verbs.add_to("verify", "pil", cmd_pil,
                       help="processor in the loop: the Cortex-M4 image under QEMU against the host C build, "
                            "MAVLink parameter round trip, instructions per step")
    pil.add_argument("--json", action="store_true")
    pil.add_argument("--out", type=Path, metavar="DIR", help="keep QEMU's files here (default: a temporary directory)")

    fw_run = verbs.add_to("fw", "run", cmd_fw_run,
                          help="boot the image in QEMU (netduinoplus2) and check its build id over MAVLink")
    fw_run.add_argument("--target", required=True, choices=("stm32f405",))
    fw_run.add_argument("--json", action="store_true")


def cmd_run(args: argparse.Namespace) -> int:
    from .campaign import campaign_ok, run_campaign

    results = run_campaign(input_file("FILE.toml", args.file), args.impl, args.bus, output_dir("--out", args.out),
                           args.workers, args.config, qemu_link=args.qemu_link, qemu_cpu=args.qemu_cpu)
    head = results["campaign"]
    if args.json:
        emit_json(results)
    print(f"campaign {head['name']}: {head['runs']} runs, {head['errors']} errors, checks "
          f"{'passed' if head['checks_passed'] else 'FAILED'}"
          + (f", expected outcomes met {head['expected_outcomes_met']}/{head['expected_outcomes']}"
             if head["expected_outcomes"] else "") + f", {head['wall_s']:.1f} s", file=sys.stderr)
    print(f"report: {head['report']}", file=sys.stderr)
    return 0 if campaign_ok(results) else 1


def cmd_replay(args: argparse.Namespace) -> int:
    from .replay import replay

    result = replay(input_file("LOG.blf", args.log), args.impl,
                    None if args.setup is None else input_file("--setup", args.setup))
    if args.json:
        emit_json(result)
    else:
        print(f"{result['frames']} plant frames fed, {result['commands_matched']}/{result['commands_logged']} "
              f"commands reproduced" + ("" if result["first_mismatch"] is None
                                        else f"; first mismatch {result['first_mismatch']}"))
    return 0 if result["reproduced"] else 1


def cmd_pil(args: argparse.Namespace) -> int:
    from .pil import verify_pil

    report = verify_pil(output_dir("--out", args.out))
    if args.json:
        emit_json(report)
    else:
        print(f"{report['ticks']} ticks: max |dI| {report['max_abs_current_diff_A']:.3g} A, mode mismatches "
              f"{report['mode_mismatches']}; parameter round trip {report['param_roundtrip']}, out-of-range "
              f"refused {report['out_of_range_rejected']}; instructions per step median "
              f"{report['instructions_per_step_median']:.0f}, max {report['instructions_per_step_max']:.0f} "
              f"({report['instructions_method']}): {'PASS' if report['pass'] else 'FAIL'}")
    return 0 if report["pass"] else 1


def cmd_fw_run(args: argparse.Namespace) -> int:
    from .qemu import boot_and_identify

    result = boot_and_identify()
    if args.json:
        emit_json(result)
    else:
        print(f"{result['image']}: booted under QEMU; build id {result['build_id_reported']} over MAVLink "
              f"{'matches' if result['build_id_matches'] else 'DOES NOT match'} the image's {result['build_id']}")
    return 0 if result["build_id_matches"] else 1
