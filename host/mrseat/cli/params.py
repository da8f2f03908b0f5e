"""`mrseat params list|get NAME|set NAME VALUE|save|diff FILE --link URL [--json] [--timeout S] [--baud N]`: the
firmware's parameters over MAVLink (mrseat.link.mavlink.ParamLink).

    list            every parameter and its value on the device
    get NAME        one parameter
    set NAME VALUE  PARAM_SET; the echoed PARAM_VALUE is the answer; a refusal prints the device's reason
    save            MAV_CMD_PREFLIGHT_STORAGE write: persist the device's live set in its store sector
    diff FILE       the device's values against FILE (mrseat.link.param_files.read_values)

--link is a pymavlink connection string: tcp:127.0.0.1:PORT (QEMU's USART2: QemuNode.mavlink_port), udpin:, a
serial device.

Exit status: 0 done (diff: no difference); 1 diff found differences, or save did not persist (e.g. "store kept
in RAM: flash not programmable here" under QEMU); 2 bad input: an unknown name, a value that is not a number or
that the device refused, an unreadable FILE, an unreachable or silent link (the message names the link).
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ..link.mavlink import DEFAULT_TIMEOUT_S, NAME_MAX, ParamLink
from ..link.param_files import ParamsInputError, diff_values, parse_number, read_values, short
from .common import emit_json, number

VERBS = {"list": "every parameter on the device", "get": "one parameter",
         "set": "set one parameter (refused outside [min, max], while stroking, ...)",
         "save": "persist the device's parameters in its store sector",
         "diff": "the device's values against params.toml, a NAME VALUE file or can.setup.json"}


def register(verbs) -> None:
    verbs.group("params", help="the firmware's parameters over MAVLink: list, get, set, save, diff")
    for verb, text in VERBS.items():
        sub = verbs.add_to("params", verb, cmd_params, help=text)
        if verb in ("get", "set"):
            sub.add_argument("name", metavar="NAME")
        if verb == "set":
            sub.add_argument("value", metavar="VALUE")
        if verb == "diff":
            sub.add_argument("file", type=Path, metavar="FILE")
        sub.add_argument("--link", required=True, metavar="URL",
                         help="MAVLink connection: tcp:HOST:PORT, udpin:HOST:PORT, or a serial device")
        sub.add_argument("--json", action="store_true", help="print the result as JSON")
        sub.add_argument("--timeout", type=number(1e-3, 3600.0), default=DEFAULT_TIMEOUT_S, metavar="S",
                         help=f"bound of every wait for the device, s, [0.001, 3600] (default {DEFAULT_TIMEOUT_S:g})")
        sub.add_argument("--baud", type=number(50, 4_000_000, integer=True), default=115200,
                         help="serial links only, [50, 4000000] (default 115200)")


def check_link(link: str) -> None:
    """A network link's port must be a port (pymavlink would raise OverflowError on 70000)."""
    scheme, sep, rest = link.partition(":")
    if sep and scheme in ("tcp", "tcpin", "udp", "udpin", "udpout", "udpbcast"):
        host, sep, port = rest.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise ParamsInputError(f"--link {link!r}: expected {scheme}:HOST:PORT with a port in 0..65535")


def _check_name(name: str) -> str:
    if not 1 <= len(name) <= NAME_MAX or not name.isascii():
        raise ParamsInputError(f"parameter name {name!r} is not 1..{NAME_MAX} ASCII characters")
    return name.upper()


def cmd_params(args: argparse.Namespace) -> int:
    verb = args.tool
    wanted: dict[str, float] | None = None
    value: float | None = None
    name = ""
    if verb == "diff":
        wanted = read_values(args.file)  # bad input is found before the link is opened
    if verb in ("get", "set"):
        name = _check_name(args.name)
    if verb == "set":
        value = parse_number(args.value, "VALUE")
    check_link(args.link)
    with ParamLink(args.link, timeout_s=args.timeout, baud=args.baud) as link:
        if verb == "list":
            values = link.list()
            if args.json:
                emit_json({"link": args.link, "params": {k: short(v) for k, v in values.items()}})
            else:
                for key, v in values.items():
                    print(f"{key:16s} {short(v)}")
            return 0
        if verb == "get":
            try:
                got = link.get(name)
            except KeyError:
                raise ParamsInputError(f"{args.link}: unknown parameter {name}") from None
            if args.json:
                emit_json({"link": args.link, "name": name, "value": short(got)})
            else:
                print(short(got))
            return 0
        if verb == "set":
            assert value is not None
            result = link.set(name, value)
            record = {"link": args.link, "name": name, "requested": value, "accepted": result.accepted,
                      "value": None if result.echoed is None else short(result.echoed),
                      "statustext": result.statustext}
            if args.json:
                emit_json(record)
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
                emit_json({"link": args.link, "result": saved.result, "persisted": saved.persisted,
                             "statustext": saved.statustext})
            else:
                print(f"{saved.result}: " + ("; ".join(saved.statustext) or
                                             ("saved" if saved.persisted else "not persisted")))
            return 0 if saved.persisted else 1
        assert wanted is not None
        found = diff_values(link.list(), wanted)
        same = not (found["changed"] or found["only_device"] or found["only_file"])
        if args.json:
            emit_json({"link": args.link, "file": str(args.file), "same": same, **found})
        else:
            for key, row in found["changed"].items():
                print(f"{key:16s} device {row['device']}  file {row['file']}")
            if found["only_device"]:
                print("only on the device: " + ", ".join(found["only_device"]))
            if found["only_file"]:
                print("only in the file: " + ", ".join(found["only_file"]))
            print("no differences" if same else f"{len(found['changed'])} value(s) differ")
        return 0 if same else 1
