"""The `mrseat` command line: one module per verb group (cantools' subparsers style), each with
`register(verbs)`; plugins (the SIL bench of hil/) add theirs through the entry-point group `mrseat.cli`, so
this package never imports them. Each leaf parser sets `handler`; errors are answered by cli.errors."""
from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
from importlib.metadata import entry_points
from typing import Any, Callable

from .errors import UsageError, debug_requested, report

__all__ = ["main", "build_parser", "Verbs", "UsageError"]

VERB_MODULES = ("sim", "sweep", "tune", "absorber", "codegen", "verify", "fw", "flash", "params", "can",
                "identify", "design", "envelope")
PLUGIN_GROUP = "mrseat.cli"


class Verbs:
    """Where verb modules add their parsers: top-level verbs, and groups of sub-verbs a plugin may extend."""

    def __init__(self, top: Any):
        self._top = top
        self._groups: dict[str, Any] = {}

    def add(self, name: str, handler: Callable[[argparse.Namespace], int], **kwargs: Any) -> argparse.ArgumentParser:
        parser = self._top.add_parser(name, **kwargs)
        parser.set_defaults(handler=handler)
        return parser

    def group(self, name: str, **kwargs: Any) -> Any:
        """The sub-verbs of `mrseat NAME` (created on first use, with kwargs as its help)."""
        if name not in self._groups:
            parser = self._top.add_parser(name, **kwargs)
            self._groups[name] = parser.add_subparsers(dest="tool", required=True, metavar="VERB")
        return self._groups[name]

    def add_to(self, group: str, name: str, handler: Callable[[argparse.Namespace], int],
               **kwargs: Any) -> argparse.ArgumentParser:
        parser = self.group(group).add_parser(name, **kwargs)
        parser.set_defaults(handler=handler)
        return parser


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mrseat", description="Adaptive crashworthy seat: physics, firmware, SIL")
    parser.add_argument("--debug", action="store_true", help="print the traceback of an error (or MRSEAT_DEBUG=1)")
    verbs = Verbs(parser.add_subparsers(dest="command", required=True, metavar="COMMAND"))
    for name in VERB_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(verbs)
    for entry in sorted(entry_points(group=PLUGIN_GROUP), key=lambda e: e.name):
        entry.load()(verbs)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args))
    except BrokenPipeError:  # the reader went away (`mrseat ... | head`): nothing left to say to it
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except KeyboardInterrupt:
        print(f"mrseat {verb_of(args)}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # answered by the one error model; a traceback only when asked for
        if debug_requested(args.debug):
            raise
        return report(verb_of(args), exc)


def verb_of(args: argparse.Namespace) -> str:
    """`sim`, `campaign run`, ...: how messages name the verb."""
    tool = getattr(args, "tool", None)
    return f"{args.command} {tool}" if isinstance(tool, str) else args.command
