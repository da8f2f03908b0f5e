"""`mrseat can busload`: frames per second and worst-case bus load of a CAN schedule."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .common import emit_json, input_file, number


def register(verbs) -> None:
    verbs.group("can", help="the CAN message set")
    b = verbs.add_to("can", "busload", cmd_busload,
                     help="frames per second and worst-case bus load of a schedule; refuses > max_load")
    b.add_argument("--config", type=Path, metavar="FILE", help="a bus schedule (default config/can/bus.toml)")
    b.add_argument("--rate", type=number(1.0, 100e3), metavar="HZ",
                   help="control rate in Hz, [1, 100000] (default CTL_RATE_HZ of config/params.toml)")
    b.add_argument("--json", action="store_true")


def cmd_busload(args: argparse.Namespace) -> int:
    from ..canmsg import bus_load, load_schedule
    from ..control.impl import resolve_params

    schedule = load_schedule(file=input_file("--config", args.config)) if args.config else load_schedule()
    rate = args.rate if args.rate is not None else float(resolve_params({}).ctl_rate_hz)
    load = bus_load(schedule, rate)
    if args.json:
        emit_json(load)
    else:
        for name, row in load["messages"].items():
            print(f"{name:12s} {row['frames_per_s']:8.0f} frames/s  {100 * row['bus_load']:5.1f}%"
                  + ("  (lockstep only, not counted)" if name == "SYNC" else ""))
        print(f"total        {load['frames_per_s']:8.0f} frames/s  {100 * load['bus_load']:5.1f}% of "
              f"{load['bitrate_bps'] / 1e3:g} kbit/s (limit {100 * load['max_load']:.0f}%)")
    if not load["ok"]:
        print(f"mrseat can busload: refused: bus load {100 * load['bus_load']:.1f}% is above the "
              f"{100 * load['max_load']:.0f}% limit of {load['file']}", file=sys.stderr)
        return 2
    return 0
