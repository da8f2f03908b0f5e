"""Parameter values from files, and their differences from a device's (`mrseat params diff`: mrseat.cli.params).

A file is config/params.toml (its defaults), a params file of "NAME VALUE" lines ('#' comments, "NAME=VALUE" also
taken), or a run's can.setup.json ({"params": {NAME: value}, ...}; a flat {NAME: value} JSON object too). Values are
compared as the device holds them: float32 for f32 parameters, integers exactly.
"""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np


class ParamsInputError(ValueError):
    """A parameter file or value that cannot be used (the CLI: exit 2)."""


# ---------------------------------------------------------------------------------------- files

def parse_number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ParamsInputError(f"{where}: {text!r} is not a number") from None
    return value


def _from_mapping(data: Any, where: str) -> dict[str, float]:
    if not isinstance(data, dict) or not data:
        raise ParamsInputError(f"{where}: no parameters")
    out: dict[str, float] = {}
    for key, value in data.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamsInputError(f"{where}: {key}: {value!r} is not a number")
        out[str(key).upper()] = float(value)
    return out


def read_values(path: Path) -> dict[str, float]:
    """NAME -> value from params.toml (the defaults), can.setup.json (its "params") or a NAME VALUE file."""
    if not path.is_file():
        raise ParamsInputError(f"{path}: not found")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamsInputError(f"{path}: cannot be read: {exc}") from None
    if path.suffix == ".toml":
        try:
            table = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ParamsInputError(f"{path}: not TOML: {exc}") from None
        # the one checked loader of params.toml (mrseat.paramschema): a bad row is refused naming its key
        from ..config import ConfigError
        from ..paramschema import parse_params

        try:
            rows = parse_params(table, str(path))
        except ConfigError as exc:
            raise ParamsInputError(str(exc)) from None
        return _from_mapping({row.name: row.default for row in rows}, str(path))
    if path.suffix == ".json" or text.lstrip().startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ParamsInputError(f"{path}: not JSON: {exc}") from None
        if isinstance(data, dict) and isinstance(data.get("params"), dict):
            data = data["params"]
        return _from_mapping(data, str(path))
    values: dict[str, float] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace("=", " ").split()
        if len(parts) != 2:
            raise ParamsInputError(f"{path}:{number}: expected NAME VALUE, got {raw.strip()!r}")
        name = parts[0].upper()
        if name in values:
            raise ParamsInputError(f"{path}:{number}: {name} given twice")
        values[name] = parse_number(parts[1], f"{path}:{number}")
    if not values:
        raise ParamsInputError(f"{path}: no parameters")
    return values


def short(value: float) -> float | int:
    """A float32 value as its shortest decimal (0.1778, not 0.1777999997138977); ints as they are."""
    if isinstance(value, int) or not math.isfinite(value):
        return value
    return float(str(np.float32(value)))


def _same(device: float, wanted: float) -> bool:
    if isinstance(device, int):
        return float(device) == wanted
    with np.errstate(all="ignore"):
        return bool(np.float32(device) == np.float32(wanted))


def diff_values(device: dict[str, float | int], wanted: dict[str, float]) -> dict[str, Any]:
    """The differences: changed {name: {device, file}}, only_device [names], only_file [names]."""
    def as_file(name: str, value: float) -> float | int:
        return int(value) if isinstance(device.get(name), int) and float(value).is_integer() else short(value)

    changed = {name: {"device": short(device[name]), "file": as_file(name, value)}
               for name, value in wanted.items() if name in device and not _same(device[name], value)}
    return {"changed": changed, "only_device": [n for n in device if n not in wanted],
            "only_file": [n for n in wanted if n not in device]}
