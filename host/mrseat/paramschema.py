"""config/params.toml: the one loader of the firmware parameter table, and the host's one CRC-32.

Every reader of params.toml goes through load_params: codegen (the C table and the generated Python module
mrseat.control.params_gen), the Python mirror (mrseat.control.params.load_metadata), the store image
(mrseat.link.store) and the CLI. Every row is checked when the file is read, so a bad file is refused with
mrseat.config.ConfigError naming the file, the key (``[CTL_RATE_HZ] default``) and what is allowed, before
anything runs on it. This module is the bottom layer: it imports neither mrseat.control nor mrseat.codegen.

One table per parameter, in firmware order (the order of mrs_params_t)::

    [CTL_RATE_HZ]          # name: <= 16 characters, upper snake, a group prefix: PREFIX_REST
    type = "f32"           # f32 | u16 | u8 (enumerations are u8 with their values in doc)
    default = 2000.0       # min <= default <= max; finite float32, or an integer within the type
    min = 500.0
    max = 10000.0
    unit = "Hz"            # may be ""
    doc = "..."            # one line, not empty

The firmware holds every value in its C type: numpy.float32 for f32, int for u8/u16 (Param.value).
"""
from __future__ import annotations

import math
import re
import tomllib
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from . import config as _config
from .config import ConfigError

PARAMS_FILE = "params.toml"
NAME_MAX = 16
# Upper snake with a group prefix of 2..4 characters (CTL, FF, MR, EST, ...), then at least one word.
NAME_PATTERN = re.compile(r"^[A-Z][A-Z0-9]{1,3}(?:_[A-Z0-9]+)+$")
KEYS = ("type", "default", "min", "max", "unit", "doc")
TYPES = ("f32", "u16", "u8")
INT_RANGE = {"u8": (0, 0xFF), "u16": (0, 0xFFFF)}
F32_MAX = float(np.finfo(np.float32).max)
MAX_PARAMS = 0xFFFF  # n_params is a u16 in the store image and MRS_PARAM_COUNT
# Lower-case names that would shadow a method of mrseat.control.params.Params.
RESERVED_FIELDS = ("as_dict", "from_dict", "value_f32")


def crc32(data: bytes, crc: int = 0) -> int:
    """mrs_crc32(crc, data, len(data)) of firmware/core/mrs_params.c: CRC-32 IEEE 802.3 (reflected, init and
    xorout 0xFFFFFFFF) in zlib's convention, so crc32(b, crc32(a)) is the CRC of a + b. The one CRC-32 of the
    host: params_crc, the TTC table CRC, the store's table and image CRCs and MRS_PARAM_META_CRC all use it."""
    return zlib.crc32(data, crc) & 0xFFFFFFFF


@dataclass(frozen=True)
class Param:
    """One checked row of params.toml. default/min/max are float for f32 and int for u8/u16, as written."""

    name: str
    type: str
    default: float | int
    min: float | int
    max: float | int
    unit: str
    doc: str

    @property
    def field(self) -> str:
        """The mrs_params_t field: the name in lower case."""
        return self.name.lower()

    def value(self, x: float | int) -> np.float32 | int:
        """x in the firmware's type: numpy.float32 for f32, int for u8/u16."""
        return np.float32(x) if self.type == "f32" else int(x)


def _key(name: str, key: str | None = None) -> str:
    return f"[{name}]" if key is None else f"[{name}] {key}"


def _allowed(ptype: str) -> str:
    if ptype in INT_RANGE:
        lo, hi = INT_RANGE[ptype]
        return f"an integer in the {ptype} range [{lo}, {hi}]"
    return f"a finite float32 (|x| <= {F32_MAX:.6g})"


def _number(file: str, name: str, row: Mapping[str, Any], key: str, ptype: str) -> float | int:
    if key not in row:
        raise ConfigError(file, _key(name, key), f"missing; expected {_allowed(ptype)}")
    value = row[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(file, _key(name, key), f"expected a number, got {value!r}; allowed: {_allowed(ptype)}")
    if ptype in INT_RANGE:
        lo, hi = INT_RANGE[ptype]
        if not isinstance(value, int):
            raise ConfigError(file, _key(name, key), f"{value!r} is not an integer ({ptype} parameter: "
                              f"{_allowed(ptype)})")
        if not lo <= value <= hi:
            raise ConfigError(file, _key(name, key), f"{value} is outside the {ptype} range [{lo}, {hi}]")
        return value
    value = float(value)
    if not math.isfinite(value) or abs(value) > F32_MAX:
        raise ConfigError(file, _key(name, key), f"{value!r} is not {_allowed(ptype)}")
    return value


def _text(file: str, name: str, row: Mapping[str, Any], key: str, allow_empty: bool) -> str:
    if key not in row:
        raise ConfigError(file, _key(name, key), "missing; expected a string")
    value = row[key]
    if not isinstance(value, str):
        raise ConfigError(file, _key(name, key), f"expected a string, got {type(value).__name__}")
    if not allow_empty and not value.strip():
        raise ConfigError(file, _key(name, key), "empty; say what the parameter does")
    # it goes into a C comment and a Python literal of the generated files: one line, no comment end
    if "*/" in value or any(ch in value for ch in "\n\r\t\0"):
        raise ConfigError(file, _key(name, key), "must be one line without '*/' or control characters")
    return value


def check_name(file: str, name: str) -> None:
    """Raise ConfigError unless name is <= 16 characters, upper snake, with a group prefix."""
    if len(name) > NAME_MAX:
        raise ConfigError(file, _key(name), f"name has {len(name)} characters; at most {NAME_MAX} allowed")
    if not NAME_PATTERN.match(name):
        raise ConfigError(file, _key(name), "name must be upper snake with a group prefix, PREFIX_REST "
                          "(prefix of 2..4 of A-Z0-9 starting with a letter, then _WORD...)")
    if name.lower() in RESERVED_FIELDS:
        raise ConfigError(file, _key(name), f"reserved name (the field would shadow Params.{name.lower()})")


def parse_row(file: str, name: str, row: Any) -> Param:
    """One table of params.toml, checked."""
    check_name(file, name)
    if not isinstance(row, dict):
        raise ConfigError(file, _key(name), f"expected a table, got {type(row).__name__}")
    for key in row:
        if key not in KEYS:
            raise ConfigError(file, _key(name, key), f"unknown key; allowed keys: {', '.join(KEYS)}")
    ptype = row.get("type")
    if ptype not in TYPES:
        got = "missing" if "type" not in row else f"{ptype!r} is not one of {', '.join(TYPES)}"
        raise ConfigError(file, _key(name, "type"), f"{got} (allowed: {', '.join(TYPES)})")
    lo = _number(file, name, row, "min", ptype)
    hi = _number(file, name, row, "max", ptype)
    default = _number(file, name, row, "default", ptype)
    if lo > hi:
        raise ConfigError(file, _key(name, "min"), f"min {lo!r} is greater than max {hi!r}")
    if not lo <= default <= hi:
        raise ConfigError(file, _key(name, "default"), f"{default!r} is outside the allowed range [{lo!r}, {hi!r}]")
    unit = _text(file, name, row, "unit", allow_empty=True)
    doc = _text(file, name, row, "doc", allow_empty=False)
    return Param(name, ptype, default, lo, hi, unit, doc)


def parse_params(data: Mapping[str, Any], file: str) -> tuple[Param, ...]:
    """Check a parsed params.toml (a table of tables) and return its parameters in file order."""
    if not data:
        raise ConfigError(file, "<file>", "no parameters")
    if len(data) > MAX_PARAMS:
        raise ConfigError(file, "<file>", f"{len(data)} parameters; at most {MAX_PARAMS} allowed")
    return tuple(parse_row(file, name, row) for name, row in data.items())


def params_path(config_dir: str | Path | None = None) -> Path:
    """<config>/params.toml (config/ by default, or $MRSEAT_CONFIG)."""
    return Path(config_dir if config_dir is not None else _config.config_dir()) / PARAMS_FILE


# (path, file bytes) -> rows: the mirror asks for the table at every init; parsing and checking is done once per
# content (keyed on the bytes, not the mtime, which may not change between two quick writes).
_CACHE: dict[tuple[str, bytes], tuple[Param, ...]] = {}


def load_params(config_dir: str | Path | None = None) -> tuple[Param, ...]:
    """Read and check <config>/params.toml. Errors (ConfigError) name the file, the key and the allowed range."""
    path = params_path(config_dir)
    try:
        raw = path.read_bytes()
    except OSError:
        raise ConfigError(path, "<file>", "not found") from None
    key = (str(path), raw)
    rows = _CACHE.get(key)
    if rows is None:
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(path, "<syntax>", str(exc)) from None
        rows = parse_params(data, str(path))
        if len(_CACHE) > 8:
            _CACHE.clear()
        _CACHE[key] = rows
    return rows


def defaults(params: Sequence[Param]) -> dict[str, np.float32 | int]:
    """The default parameter set, name -> value as the firmware holds it (numpy.float32 or int)."""
    return {p.name: p.value(p.default) for p in params}
