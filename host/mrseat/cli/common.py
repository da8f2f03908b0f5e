"""What every verb shares: flag values checked against their range, output paths checked before a run, one JSON
writer (results.to_json: plain Python, never NaN or inf)."""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Any, Callable

from ..results import to_json
from .errors import UsageError

PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def number(lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False,
           integer: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number (an integer if asked) in [lo, hi] ((lo, hi] with lo_open)."""
    def parse(text: str) -> Any:
        try:
            value: float = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if integer else 'a number'}") from None
        below = value <= lo if lo_open else value < lo
        if not math.isfinite(value) or below or value > hi:
            raise argparse.ArgumentTypeError(f"{text} is outside {'(' if lo_open else '['}{lo:g}, {hi:g}]")
        return value
    return parse


def config_dir(text: str) -> Path:
    """An argparse type for --config DIR: a directory laid out like config/ (it holds params.toml)."""
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is not a directory (a config tree like config/)")
    if not (path / "params.toml").is_file():
        raise argparse.ArgumentTypeError(f"{text!r} is not a config tree: it has no params.toml (copy config/)")
    return path


def emit_json(record: Any, indent: int | None = 2) -> None:
    """The one JSON writer of the CLI: refuses NaN/inf (results.plain) before anything is printed."""
    print(to_json(record, indent=indent))


def json_text(record: Any, indent: int | None = 2) -> str:
    return to_json(record, indent=indent)


def output_file(flag: str, path: Path | str | None, suffixes: tuple[str, ...] | None = None) -> Path | None:
    """Check a file the run will write before the run starts: its directory exists (or can be made) and is
    writable, the path is not a directory, the suffix is one the writer supports."""
    if path is None:
        return None
    path = Path(path)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise UsageError(f"{flag} {path}: unsupported file type {path.suffix or '(none)'!r}; "
                         f"use one of {', '.join(suffixes)}")
    if path.is_dir():
        raise UsageError(f"{flag} {path}: is a directory; give a file name")
    _check_parent(flag, path)
    return path


def output_dir(flag: str, path: Path | str | None) -> Path | None:
    """Check a directory the run will fill: not an existing file, and its nearest existing ancestor a writable
    directory."""
    if path is None:
        return None
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{flag} {path}: exists and is not a directory")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise UsageError(f"{flag} {path}: directory is not writable")
        return path
    _check_parent(flag, path)
    return path


def _check_parent(flag: str, path: Path) -> None:
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise UsageError(f"{flag} {path}: {parent} is a file, not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {path}: {parent} is not writable")


def input_file(flag: str, path: Path | str) -> Path:
    """A file the run will read: exists, is a regular file, is readable."""
    path = Path(path)
    if not path.exists():
        raise UsageError(f"{flag} {path}: no such file")
    if path.is_dir():
        raise UsageError(f"{flag} {path}: is a directory, not a file")
    if not os.access(path, os.R_OK):
        raise UsageError(f"{flag} {path}: not readable")
    return path
