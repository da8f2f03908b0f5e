"""`mrseat params list|get NAME|set NAME VALUE|save|diff FILE --link URL [--json] [--timeout S] [--baud N]`: the
firmware's parameters over MAVLink (mrseat.link.mavlink.ParamLink).

    list            every parameter and its value on the device
    get NAME        one parameter
    set NAME VALUE  PARAM_SET; the echoed PARAM_VALUE is the answer; a refusal prints the device's reason
    save            MAV_CMD_PREFLIGHT_STORAGE write: persist the device's live set in its store sector
    diff FILE       the device's values against FILE: config/params.toml (its defaults), a params file of
                    "NAME VALUE" lines ('#' comments, "NAME=VALUE" also taken), or a run's can.setup.json
                    ({"params": {NAME: value}, ...}; a flat {NAME: value} JSON object too)

--link is a pymavlink connection string: tcp:127.0.0.1:PORT (QEMU's USART2: QemuNode.mavlink_port), udpin:, a
serial device. Values are compared as the device holds them: float32 for f32 parameters, integers exactly.

Exit status: 0 done (diff: no difference); 1 diff found differences, or save did not persist (e.g. "store kept
in RAM: flash not programmable here" under QEMU); 2 bad input: an unknown name, a value that is not a number or
that the device refused, an unreadable FILE, an unreachable or silent link (the message names the link).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .mavlink import DEFAULT_TIMEOUT_S, NAME_MAX, LinkError, ParamLink


class ParamsInputError(ValueError):
    """Bad input: printed as `mrseat params: error: ...`, exit 2."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("params", help="the firmware's parameters over MAVLink: list, get, set, save, diff")
    verbs = p.add_subparsers(dest="params_command", required=True)

    def common(sub: argparse.ArgumentParser) -> None:
        sub.add_argument("--link", required=True, metavar="URL",
                         help="MAVLink connection: tcp:HOST:PORT, udpin:HOST:PORT, or a serial device")
        sub.add_argument("--json", action="store_true", help="print the result as JSON")
        sub.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="S",
                         help=f"bound of every wait for the device (default {DEFAULT_TIMEOUT_S:g} s)")
        sub.add_argument("--baud", type=int, default=115200, help="serial links only (default 115200)")

    common(verbs.add_parser("list", help="every parameter on the device"))
    g = verbs.add_parser("get", help="one parameter")
    g.add_argument("name", metavar="NAME")
    common(g)
    s = verbs.add_parser("set", help="set one parameter (refused outside [min, max], while stroking, ...)")
    s.add_argument("name", metavar="NAME")
    s.add_argument("value", metavar="VALUE")
    common(s)
    common(verbs.add_parser("save", help="persist the device's parameters in its store sector"))
    d = verbs.add_parser("diff", help="the device's values against params.toml, a NAME VALUE file or can.setup.json")
    d.add_argument("file", type=Path, metavar="FILE")
    common(d)
    return p


# ---------------------------------------------------------------------------------------- files

def _number(text: str, where: str) -> float:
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
        values = {}
        for name, row in table.items():
            if not isinstance(row, dict) or "default" not in row:
                raise ParamsInputError(f"{path}: [{name}] has no default (a params.toml table is expected)")
            values[name] = row["default"]
        return _from_mapping(values, str(path))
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
        values[name] = _number(parts[1], f"{path}:{number}")
    if not values:
        raise ParamsInputError(f"{path}: no parameters")
    return values


def _short(value: float) -> float | int:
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
        return int(value) if isinstance(device.get(name), int) and float(value).is_integer() else _short(value)

    changed = {name: {"device": _short(device[name]), "file": as_file(name, value)}
               for name, value in wanted.items() if name in device and not _same(device[name], value)}
    return {"changed": changed, "only_device": [n for n in device if n not in wanted],
            "only_file": [n for n in wanted if n not in device]}


# ---------------------------------------------------------------------------------------- run

def _print_json(data: dict[str, Any]) -> None:
    print(json.dumps(data, indent=2))


def _check_name(name: str) -> str:
    if not 1 <= len(name) <= NAME_MAX or not name.isascii():
        raise ParamsInputError(f"parameter name {name!r} is not 1..{NAME_MAX} ASCII characters")
    return name.upper()


def _run(args) -> int:
    verb = args.params_command
    wanted: dict[str, float] | None = None
    value: float | None = None
    name = ""
    if verb == "diff":
        wanted = read_values(args.file)  # bad input is found before the link is opened
    if verb in ("get", "set"):
        name = _check_name(args.name)
    if verb == "set":
        value = _number(args.value, "VALUE")
    if not args.timeout > 0:
        raise ParamsInputError(f"--timeout {args.timeout:g} is not positive")
    with ParamLink(args.link, timeout_s=args.timeout, baud=args.baud) as link:
        if verb == "list":
            values = link.list()
            if args.json:
                _print_json({"link": args.link, "params": {k: _short(v) for k, v in values.items()}})
            else:
                for key, v in values.items():
                    print(f"{key:16s} {_short(v)}")
            return 0
        if verb == "get":
            try:
                got = link.get(name)
            except KeyError:
                raise ParamsInputError(f"{args.link}: unknown parameter {name}") from None
            if args.json:
                _print_json({"link": args.link, "name": name, "value": _short(got)})
            else:
                print(_short(got))
            return 0
        if verb == "set":
            assert value is not None
            result = link.set(name, value)
            record = {"link": args.link, "name": name, "requested": value, "accepted": result.accepted,
                      "value": None if result.echoed is None else _short(result.echoed),
                      "statustext": result.statustext}
            if args.json:
                _print_json(record)
            elif result.accepted:
                print(f"{name} = {record['value']}")
            if not result.accepted:
                reason = result.statustext or "refused"
                stays = "" if result.echoed is None else f" ({name} stays {record['value']})"
                raise ParamsInputError(f"{args.link}: {reason}{stays}")
            return 0
        if verb == "save":
            saved = link.save()
            if args.json:
                _print_json({"link": args.link, "result": saved.result, "persisted": saved.persisted,
                             "statustext": saved.statustext})
            else:
                print(f"{saved.result}: " + ("; ".join(saved.statustext) or
                                             ("saved" if saved.persisted else "not persisted")))
            return 0 if saved.persisted else 1
        assert wanted is not None
        found = diff_values(link.list(), wanted)
        same = not (found["changed"] or found["only_device"] or found["only_file"])
        if args.json:
            _print_json({"link": args.link, "file": str(args.file), "same": same, **found})
        else:
            for key, row in found["changed"].items():
                print(f"{key:16s} device {row['device']}  file {row['file']}")
            if found["only_device"]:
                print("only on the device: " + ", ".join(found["only_device"]))
            if found["only_file"]:
                print("only in the file: " + ", ".join(found["only_file"]))
            print("no differences" if same else f"{len(found['changed'])} value(s) differ")
        return 0 if same else 1


def run(args) -> int:
    try:
        return _run(args)
    except (ParamsInputError, LinkError, ValueError) as exc:
        print(f"mrseat params: error: {exc}", file=sys.stderr)
        return 2
