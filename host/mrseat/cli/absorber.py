"""`mrseat absorber curves`: force against piston speed for each absorber model."""
from __future__ import annotations

import argparse

from .common import PLOT_SUFFIXES, config_dir, emit_json, output_file


def register(verbs) -> None:
    verbs.group("absorber", help="absorber models")
    c = verbs.add_to("absorber", "curves", cmd_curves,
                     help="force against velocity, 0-5.5 A, for each absorber model")
    c.add_argument("--device", default="built", metavar="NAME",
                   help="a device file of config/absorbers/ (default built)")
    c.add_argument("--out", required=True, metavar="FILE", help=f"the plot ({', '.join(PLOT_SUFFIXES)})")
    c.add_argument("--config", metavar="DIR", type=config_dir)


def cmd_curves(args: argparse.Namespace) -> int:
    from ..absorber_curves import plot_curves

    emit_json(plot_curves(args.device, output_file("--out", args.out, PLOT_SUFFIXES), args.config))
    return 0
