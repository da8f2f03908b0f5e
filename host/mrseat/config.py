"""Configuration: TOML files under config/ read with tomllib into frozen dataclasses.

Every accessor names the file and the dotted key in its error, with the allowed range, so a
wrong value in a config file is found without a debugger.
"""
from __future__ import annotations

import math
import os
import threading
import tomllib
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from .units import parse_quantity

REPO_ROOT = Path(__file__).resolve().parents[2]


def config_dir() -> Path:
    """The config/ directory: $MRSEAT_CONFIG if set, else config/ at the repository root."""
    return Path(os.environ.get("MRSEAT_CONFIG", REPO_ROOT / "config"))


class ConfigError(ValueError):
    """A configuration value is missing, malformed or out of range."""

    def __init__(self, file: str | Path, key: str, reason: str):
        self.file, self.key, self.reason = str(file), key, reason
        super().__init__(f"{file}: {key}: {reason}")


@dataclass(frozen=True)
class Section:
    """A table of a TOML file, remembering the file and its key path for error messages."""

    data: dict[str, Any]
    file: str
    prefix: str = ""

    def _key(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def error(self, key: str, reason: str) -> ConfigError:
        return ConfigError(self.file, self._key(key), reason)

    def has(self, key: str) -> bool:
        return key in self.data

    def keys(self) -> Iterable[str]:
        return self.data.keys()

    def raw(self, key: str, default: Any = ...) -> Any:
        if key not in self.data:
            if default is ...:
                raise self.error(key, "missing")
            return default
        return self.data[key]

    def sub(self, key: str) -> "Section":
        value = self.raw(key)
        if not isinstance(value, dict):
            raise self.error(key, f"expected a table, got {type(value).__name__}")
        return Section(value, self.file, self._key(key))

    def subs(self, key: str) -> list["Section"]:
        value = self.raw(key)
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.error(key, "expected an array of tables")
        return [Section(v, self.file, f"{self._key(key)}[{i}]") for i, v in enumerate(value)]

    def quantity(self, key: str, dimension: str, lo: float = -math.inf, hi: float = math.inf,
                 default: Any = ..., lo_open: bool = False) -> float:
        """A number in SI, or a 'number unit' string converted to SI, checked against [lo, hi]."""
        value = self.raw(key, default)
        try:
            si = parse_quantity(value, dimension)
        except ValueError as exc:
            raise self.error(key, str(exc)) from None
        below = si <= lo if lo_open else si < lo
        if not math.isfinite(si) or below or si > hi:
            bracket = "(" if lo_open else "["
            raise self.error(key, f"{value!r} is outside the allowed range {bracket}{lo:g}, {hi:g}] (SI, {dimension})")
        return si

    def number(self, key: str, lo: float = -math.inf, hi: float = math.inf, default: Any = ...,
               lo_open: bool = False) -> float:
        return self.quantity(key, "dimensionless", lo, hi, default, lo_open)

    def integer(self, key: str, lo: int, hi: int, default: Any = ...) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise self.error(key, f"{value!r} is not an integer in [{lo}, {hi}]")
        return value

    def string(self, key: str, choices: Iterable[str] | None = None, default: Any = ...) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"expected a string, got {type(value).__name__}")
        if choices is not None and value not in (allowed := list(choices)):
            raise self.error(key, f"{value!r} is not one of {allowed}")
        return value

    def boolean(self, key: str, default: Any = ...) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {value!r}")
        return value

    def numbers(self, key: str, length: int | None = None) -> list[float]:
        value = self.raw(key)
        if not isinstance(value, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise self.error(key, "expected an array of numbers")
        if length is not None and len(value) != length:
            raise self.error(key, f"expected {length} numbers, got {len(value)}")
        if not all(math.isfinite(v) for v in value):
            raise self.error(key, "every number must be finite")
        return [float(v) for v in value]

    def check_keys(self, allowed: Iterable[str]) -> None:
        """Reject unknown keys: a typo in a config file must not be silently ignored."""
        allowed = set(allowed)
        for key in self.data:
            if key not in allowed:
                raise self.error(key, f"unknown key; allowed keys: {sorted(allowed)}")


# Parsed TOML by file content: a run reads the same files many times (the occupant, the device, firmware_mode.toml
# four times a drop), an envelope thousands of times. Keyed on the bytes, re-read every call, never on the mtime
# (two quick writes of the same size can share one): an edited file is parsed again. Bounded: an envelope writes
# new per-drop files every drop.
_PARSED: "OrderedDict[bytes, dict[str, Any]]" = OrderedDict()
_PARSED_MAX = 256
_PARSED_LOCK = threading.Lock()


def _fresh(value: Any) -> Any:
    """A copy of a parsed TOML value whose tables and arrays are new (a caller may change what it is given; the
    scalars, datetimes included, are immutable)."""
    if type(value) is dict:
        return {k: _fresh(v) for k, v in value.items()}
    if type(value) is list:
        return [_fresh(v) for v in value]
    return value


def parse_toml(raw: bytes) -> dict[str, Any]:
    """tomllib's parse of a file's bytes (UTF-8), done once per content; each call gets its own copy.
    Raises what tomllib raises (UnicodeDecodeError, tomllib.TOMLDecodeError): nothing is cached then."""
    with _PARSED_LOCK:
        data = _PARSED.get(raw)
        if data is not None:
            _PARSED.move_to_end(raw)
    if data is None:
        data = tomllib.loads(raw.decode())  # what tomllib.load does with the bytes of a binary handle
        with _PARSED_LOCK:
            _PARSED[raw] = data
            while len(_PARSED) > _PARSED_MAX:
                _PARSED.popitem(last=False)
    return _fresh(data)


def load(path: str | Path) -> Section:
    """Read one TOML file into a Section. A missing file or a syntax error names the file."""
    path = Path(path)
    try:
        return Section(parse_toml(path.read_bytes()), str(path))
    except FileNotFoundError:
        raise ConfigError(path, "<file>", "not found") from None
    except IsADirectoryError:
        raise ConfigError(path, "<file>", "is a directory, not a TOML file") from None
    except PermissionError:
        raise ConfigError(path, "<file>", "not readable (permission denied)") from None
    except UnicodeDecodeError as exc:  # tomllib decodes UTF-8 itself: a binary or Latin-1 file ends here
        raise ConfigError(path, "<file>", f"not a UTF-8 text file (byte {exc.start}: {exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "<syntax>", str(exc)) from None


def load_named(relative: str, config: Path | None = None) -> Section:
    """Load config/<relative> (relative to config_dir() unless a directory is given)."""
    return load((config or config_dir()) / relative)
