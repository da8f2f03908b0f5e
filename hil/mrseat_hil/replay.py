"""`mrseat campaign replay LOG.blf`: feed a run's logged plant frames to a controller node and check that it
answers with the logged commands, byte for byte (counter and CRC included).

The run's parameter set and lookup table are read from can.setup.json beside the log (written by the
campaign with every run), so the replayed controller is the one that ran.
"""
from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path
from typing import Any

import can
import numpy as np
from can.io.blf import FILE_HEADER_STRUCT, BLFParseError

from mrseat.canmsg import COMMAND, SENSORS, SENSORS_AUX, SYNC, VEHICLE
from mrseat.control.lut import Lut
from mrseat.control.params import Params

from .nodes import make_node

PLANT_IDS = (SYNC, SENSORS, SENSORS_AUX, VEHICLE)


class ReplayError(ValueError):
    pass


def load_setup(path: Path) -> tuple[Params, Lut]:
    if not path.is_file():
        raise ReplayError(f"{path}: not found (the campaign writes it beside each run's can.blf; "
                          "give it with --setup)")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReplayError(f"{path}: not a JSON run set-up ({exc})") from None
    try:
        params = Params.from_dict(data["params"])
        t = data["lut"]
        lut = Lut(t["n_v"], t["n_m"], np.float32(t["v0_min_m_s"]), np.float32(t["v0_step_m_s"]),
                  np.float32(t["mass_min_kg"]), np.float32(t["mass_step_kg"]),
                  np.asarray(t["current_A"], dtype=np.float32), t["crc"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ReplayError(f"{path}: not a run set-up ({type(exc).__name__}: {exc})") from None
    return params, lut


def read_log(log: Path) -> list[can.Message]:
    """Every object of a whole BLF log, or ReplayError with the byte offset and the reason: a log whose size is not
    the one its header records (cut short, or grown), or that holds fewer objects than its header counts, is
    refused, so a truncated log is never replayed as if it were complete."""
    size = log.stat().st_size
    if size < FILE_HEADER_STRUCT.size:
        raise ReplayError(f"{log}: {size} bytes, shorter than a BLF file header ({FILE_HEADER_STRUCT.size} bytes)")
    messages: list[can.Message] = []
    reader = None
    try:
        reader = can.BLFReader(str(log))
        if reader.file_size != size:
            raise ReplayError(f"{log}: truncated or damaged at byte {min(size, reader.file_size)}: its header "
                              f"records {reader.file_size} bytes, the file has {size}")
        messages.extend(reader)
    except (BLFParseError, struct.error, zlib.error, ValueError, OSError) as exc:
        where = reader.file.tell() if reader is not None and not reader.file.closed else 0
        if isinstance(exc, ReplayError):
            raise
        raise ReplayError(f"{log}: not a readable BLF log at byte {where} ({type(exc).__name__}: "
                          f"{exc or 'bad object header'})") from None
    finally:
        if reader is not None:
            reader.stop()
    if len(messages) != reader.object_count:
        raise ReplayError(f"{log}: its header counts {reader.object_count} objects, {len(messages)} could be read "
                          "(truncated or damaged)")
    return messages


def replay(log: str | Path, impl: str = "c", setup: str | Path | None = None,
           config: Path | None = None) -> dict[str, Any]:
    log = Path(log)
    if not log.is_file():
        raise ReplayError(f"{log}: not found")
    params, lut = load_setup(Path(setup) if setup else log.with_name("can.setup.json"))
    node = make_node(impl, params, lut, config)
    fed = 0
    logged: list[bytes] = []
    replayed: list[bytes] = []
    for msg in read_log(log):
        if msg.is_error_frame or msg.is_remote_frame:
            continue
        if msg.arbitration_id in PLANT_IDS:
            fed += 1
            if node.receive(msg.arbitration_id, bytes(msg.data)):
                replayed += [data for frame_id, data in node.step() if frame_id == COMMAND]
        elif msg.arbitration_id == COMMAND:
            logged.append(bytes(msg.data))
    matched = 0
    first = None
    for i, (a, b) in enumerate(zip(logged, replayed, strict=False)):  # lengths compared below
        if a == b:
            matched += 1
        elif first is None:
            first = {"index": i, "logged": a.hex(), "replayed": b.hex()}
    if first is None and len(logged) != len(replayed):
        first = {"index": min(len(logged), len(replayed)),
                 "logged": None if len(logged) <= len(replayed) else logged[len(replayed)].hex(),
                 "replayed": None if len(replayed) <= len(logged) else replayed[len(logged)].hex()}
    return {"log": str(log), "impl": impl, "frames": fed, "commands_logged": len(logged),
            "commands_replayed": len(replayed), "commands_matched": matched, "first_mismatch": first,
            "reproduced": first is None and matched > 0}
