"""`mrseat verify b2b`: the C core against the Python mirror (the SIL bench adds `verify pil`)."""
from __future__ import annotations

import argparse

from .common import config_dir, emit_json, number


def register(verbs) -> None:
    verbs.group("verify", help="back-to-back checks of the controller implementations")
    b = verbs.add_to("verify", "b2b", cmd_b2b,
                     help="C core against the Python mirror: generated sequences and closed-loop drops")
    b.add_argument("--ticks", type=number(1, 10_000_000, integer=True), default=20000,
                   help="generated ticks to compare, [1, 10000000] (default 20000)")
    b.add_argument("--seed", type=number(0, 2**32 - 1, integer=True), default=1)
    b.add_argument("--no-closed-loop", action="store_true", help="skip the closed-loop drops")
    b.add_argument("--json", action="store_true")
    b.add_argument("--config", metavar="DIR", type=config_dir)


def cmd_b2b(args: argparse.Namespace) -> int:
    from ..verify import CLOSED_LOOP_CASES, b2b

    report = b2b(args.ticks, args.seed, () if args.no_closed_loop else CLOSED_LOOP_CASES, args.config)
    if args.json:
        emit_json(report)
    else:
        print(f"{report['ticks']} ticks in {report['sequences']} sequences ({report['closed_loop_drops']} "
              f"closed-loop): max |dI| {report['max_abs_current_diff_A']:.3g} A, max |d duty| "
              f"{report['max_abs_duty_diff']:.3g}, mode mismatches {report['mode_mismatches']}, fault mismatches "
              f"{report['fault_mismatches']}: {'PASS' if report['pass'] else 'FAIL'}")
    return 0 if report["pass"] else 1
