"""`mrseat codegen [--config DIR] [--out DIR] [--check]`: config/ -> firmware/gen.

Without --check, writes the generated files into --out and lists them. With --check, regenerates
into a temporary directory and compares byte for byte with --out: exit 1 listing every file that
differs, is missing, or carries the banner but is no longer generated; exit 0 when all are current.
Configuration errors propagate as mrseat.config.ConfigError (cli.errors answers them, exit 2).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from ..config import REPO_ROOT
from .common import config_dir, output_dir

DEFAULT_OUT = REPO_ROOT / "firmware" / "gen"


def register(verbs) -> None:
    p = verbs.add("codegen", run, help="generate firmware/gen from config/ (parameters, TTC table, CAN codec, "
                                              "MAVLink dialect)")
    p.add_argument("--config", metavar="DIR", type=config_dir, help="config directory (default: config/)")
    p.add_argument("--out", metavar="DIR", type=Path, default=DEFAULT_OUT,
                   help="output directory (default: firmware/gen)")
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 listing the files in --out that are stale")


def stale_files(config_dir: Path | None, out_dir: Path) -> list[str]:
    """Names of the files in out_dir that differ from a fresh generation (with the reason)."""
    from ..codegen.generate import generate, is_generated

    problems = []
    with tempfile.TemporaryDirectory(prefix="mrseat-codegen-") as tmp:
        fresh = {p.relative_to(tmp).as_posix(): p for p in generate(config_dir, tmp)}
        for name, path in fresh.items():
            target = out_dir / name
            if not target.is_file():
                problems.append(f"{target}: missing")
            elif target.read_bytes() != path.read_bytes():
                problems.append(f"{target}: differs from a fresh generation")
    # with the repository's firmware/gen: the mirror's host/mrseat/control/params_gen.py too
    from ..codegen.generate import python_module, python_problems

    module = python_module(out_dir)
    if module is not None:
        problems += python_problems(config_dir, module)
    if out_dir.is_dir():
        # the top level, and the subdirectories written by codegen (mavlink/): a file there with the banner
        # that is no longer produced is stale
        subdirs = sorted({name.split("/", 1)[0] for name in fresh if "/" in name})
        candidates = [p for p in sorted(out_dir.iterdir()) if p.is_file()]
        for sub in subdirs:
            candidates += sorted(p for p in (out_dir / sub).rglob("*") if p.is_file())
        for target in candidates:
            if target.relative_to(out_dir).as_posix() not in fresh and is_generated(target):
                problems.append(f"{target}: generated file no longer produced")
    return problems


def run(args: argparse.Namespace) -> int:
    from ..codegen.generate import generate

    output_dir("--out", args.out)

    if args.check:
        problems = stale_files(args.config, args.out)
        for line in problems:
            print(line)
        if problems:
            print(f"mrseat codegen: {len(problems)} stale file(s); run `mrseat codegen --out {args.out}`",
                  file=sys.stderr)
            return 1
        print(f"mrseat codegen: {args.out} is up to date")
        return 0
    counts: dict[Path, int] = {}
    for path in generate(args.config, args.out):
        relative = path.relative_to(args.out)
        if len(relative.parts) == 1:
            print(path)
        else:  # a subdirectory of many files (mavlink/): one line for it
            counts[args.out / relative.parts[0]] = counts.get(args.out / relative.parts[0], 0) + 1
    for directory, count in counts.items():
        print(f"{directory}/ ({count} files)")
    from ..codegen.generate import generate_python, python_module

    module = python_module(args.out)
    if module is not None:  # the repository's firmware/gen: the mirror's table goes with it
        print(generate_python(args.config, module))
    return 0
