"""Write the seed corpus of fuzz_mavlink (firmware/tests/fuzz/corpus/mavlink/) from real MAVLink frames.

    .venv/bin/python firmware/tests/fuzz/make_mavlink_corpus.py

Each file is one configuration byte (fuzz_mavlink.c: bit 0 STROKING, bits 1-3 the output size class, bits 4-7
bytes between polls), a mode byte, and either (mode 0) a byte stream of frames packed by pymavlink with the mrseat
dialect of config/mavlink/mrseat.xml (MAVLink 2, and a few MAVLink 1 frames), or (mode 1, files *_sealed) the
same MAVLink 2 frames as records [selector][length][payload] that the fuzzer seals again: the parameter protocol
(list, reads, sets accepted and refused), the commands the endpoint answers, and damaged frames. Deterministic:
running it again writes the same files. `make -C firmware fuzz`
copies the corpus into its build directory and never writes here.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from mrseat.link.dialect import python_dialect  # noqa: E402 -- after MAVLINK20

mav = python_dialect()

HERE = Path(__file__).resolve().parent
OUT = HERE / "corpus" / "mavlink"
SYS, COMP = 1, 1  # the endpoint


class _Buffer:
    def __init__(self):
        self.data = bytearray()

    def write(self, data: bytes) -> None:
        self.data += data


def link(mavlink1: bool = False) -> tuple[mav.MAVLink, _Buffer]:
    buf = _Buffer()
    m = mav.MAVLink(buf, srcSystem=255, srcComponent=190)
    if mavlink1:
        m.WIRE_PROTOCOL_VERSION = "1.0"  # pymavlink packs MAVLink 1 then
    return m, buf


SEALED_IDS = (20, 21, 23, 76, 0, 75, 22, 42100)  # fuzz_mavlink.c SEALED_IDS, in order


def config(stroking: bool = False, size_class: int = 7, every: int = 4, sealed: bool = False) -> bytes:
    return bytes([(1 if stroking else 0) | (size_class << 1) | ((every - 1) << 4), 1 if sealed else 0])


def records(stream: bytes) -> bytes:
    """MAVLink 2 frames as fuzz_mavlink's sealed records: [selector][length][payload] (other ids skipped)."""
    out = bytearray()
    k = 0
    while k + 12 <= len(stream):
        assert stream[k] == 0xFD, "records() takes unsigned MAVLink 2 frames only"
        length = stream[k + 1]
        msgid = stream[k + 7] | (stream[k + 8] << 8) | (stream[k + 9] << 16)
        if msgid in SEALED_IDS:
            out += bytes([SEALED_IDS.index(msgid), length]) + stream[k + 10:k + 10 + length]
        k += 12 + length
    return bytes(out)


def name(text: str) -> bytes:
    return text.encode()


def frames(build) -> bytes:
    m, buf = link()
    build(m)
    return bytes(buf.data)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    seeds: dict[str, bytes] = {}
    seeds["list"] = config() + frames(lambda m: m.param_request_list_send(SYS, COMP))
    seeds["list_small_output"] = config(size_class=4, every=1) + frames(lambda m: m.param_request_list_send(SYS, 0))

    def reads(m):
        for index in (0, 6, 45, 46, 999, -2):
            m.param_request_read_send(SYS, COMP, b"", index)
        for text in ("FF_G1", "CTL_SEAT_MASS_KG", "VEH_TIMEOUT", "NOPE", "ABCDEFGHIJKLMNOP"):
            m.param_request_read_send(SYS, COMP, name(text), -1)
    seeds["reads"] = config() + frames(reads)

    def sets(m):
        for text, value in (("FF_G1", 1.5), ("FF_G1", 90.0), ("FF_G1", math.nan), ("FF_G1", math.inf),
                            ("CTL_SCHEME", 2.0), ("CTL_SCHEME", 2.5), ("CTL_SCHEME", 6.0), ("VEH_TIMEOUT", 60000.0),
                            ("MR_FMR_QUAD", -2000.0), ("NO_SUCH_PARAM", 1.0), ("FF_G1", 20.0)):
            m.param_set_send(SYS, COMP, name(text), value, mav.MAV_PARAM_TYPE_REAL32)
    seeds["sets"] = config() + frames(sets)
    seeds["sets_stroking"] = config(stroking=True) + frames(sets)
    seeds["sets_tiny_output"] = config(size_class=1, every=16) + frames(sets)

    def commands(m):
        for command, p1 in ((mav.MAV_CMD_REQUEST_MESSAGE, 148), (mav.MAV_CMD_REQUEST_MESSAGE, 0),
                            (mav.MAV_CMD_REQUEST_MESSAGE, 42100), (mav.MAV_CMD_REQUEST_MESSAGE, 33),
                            (mav.MAV_CMD_REQUEST_MESSAGE, -1), (mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1),
                            (mav.MAV_CMD_PREFLIGHT_STORAGE, 1), (mav.MAV_CMD_PREFLIGHT_STORAGE, 1),
                            (mav.MAV_CMD_PREFLIGHT_STORAGE, 0), (mav.MAV_CMD_PREFLIGHT_STORAGE, 2),
                            (mav.MAV_CMD_PREFLIGHT_STORAGE, 3), (mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)):
            m.command_long_send(SYS, COMP, command, 0, p1, 0, 0, 0, 0, 0, 0)
    seeds["commands"] = config() + frames(commands)
    seeds["commands_stroking"] = config(stroking=True, every=2) + frames(commands)

    def other_targets(m):
        m.param_set_send(2, COMP, name("FF_G1"), 2.0, mav.MAV_PARAM_TYPE_REAL32)
        m.param_set_send(SYS, 100, name("FF_G1"), 2.0, mav.MAV_PARAM_TYPE_REAL32)
        m.command_long_send(7, 0, mav.MAV_CMD_PREFLIGHT_STORAGE, 0, 1, 0, 0, 0, 0, 0, 0)
        m.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    seeds["other_targets"] = config() + frames(other_targets)

    m1, buf1 = link(mavlink1=True)
    m1.param_request_read_send(SYS, COMP, name("FF_G1"), -1)
    m1.param_set_send(SYS, COMP, name("FF_G2"), 3.0, mav.MAV_PARAM_TYPE_REAL32)
    m1.param_request_list_send(SYS, COMP)
    seeds["mavlink1"] = config() + bytes(buf1.data)

    good = frames(lambda m: m.param_set_send(SYS, COMP, name("FF_G1"), 2.0, mav.MAV_PARAM_TYPE_REAL32))
    bad = bytearray(good)
    bad[12] ^= 0x40
    signed = bytearray(good)
    signed[2] |= 0x01  # MAVLINK_IFLAG_SIGNED: 13 signature bytes follow (the checksum no longer matches)
    seeds["damaged"] = config(every=1) + bytes(bad) + good + bytes(signed) + bytes(13) + good[:7] + good
    seeds["garbage"] = config(size_class=5, every=3) + bytes((i * 37 + 11) & 0xFF for i in range(400)) + good
    seeds["unknown_id"] = config() + bytes([0xFD, 1, 0, 0, 0, 255, 190, 0x34, 0x12, 0x00, 7, 0xAA, 0xBB]) + good
    for key in ("reads", "sets", "commands", "other_targets"):
        seeds[f"{key}_sealed"] = config(sealed=True, every=2) + records(seeds[key][2:])
    seeds["sets_stroking_sealed"] = config(stroking=True, sealed=True) + records(seeds["sets"][2:])
    for old in OUT.iterdir():
        if old.is_file():
            old.unlink()
    for key, data in sorted(seeds.items()):
        (OUT / key).write_bytes(data)
        print(f"{OUT / key}: {len(data)} bytes")


if __name__ == "__main__":
    main()
