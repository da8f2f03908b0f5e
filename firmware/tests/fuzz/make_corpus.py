"""Write the seed corpora of the fuzzers (firmware/tests/fuzz/corpus/{slcan,node}/) from real frames.

    .venv/bin/python firmware/tests/fuzz/make_corpus.py

The frames are packed by the Python message set (mrseat.canmsg, the same DBC as the generated C codec):
a seat at rest and a crash pulse (SENSORS_AUX, SENSORS, SYNC each tick, VEHICLE now and then), as SLCAN
lines for fuzz_slcan and as 11-byte records (id u16 little endian, len u8, 8 data bytes) for fuzz_node.
Deterministic: running it again writes the same files. `make -C firmware fuzz` copies the corpora into
its build directory and never writes here.
"""
from __future__ import annotations

import random
import struct
from pathlib import Path

from mrseat import canmsg

HERE = Path(__file__).resolve().parent
SLCAN_DIR = HERE / "corpus" / "slcan"
NODE_DIR = HERE / "corpus" / "node"

REST_LOAD_N = 1068.0
G = 9.80665
STEP_RECORD_ID = 0xFFFF  # fuzz_node: a step with max_out = len % 3
SEAL_BIT = 0x80  # fuzz_node: seal the data before feeding


def _raw(ms: canmsg.MessageSet, message: str, values: dict[str, float]) -> dict[str, int]:
    return {name: ms.signal(message, name).raw_of(value) for name, value in values.items()}


def tick_frames(ms: canmsg.MessageSet, k: int, load_N: float, stroke_m: float, accel_ms2: float,
                current_A: float = 0.0, vehicle: bool = False) -> list[tuple[int, bytes]]:
    """The frames of one lockstep tick, SYNC last."""
    c = k & 0xF
    frames = [
        (canmsg.SENSORS_AUX, ms["SENSORS_AUX"].pack(
            _raw(ms, "SENSORS_AUX", {"coil_current_A": current_A, "floor_accel_ms2": accel_ms2}) | {"status": 0x3F},
            c)),
        (canmsg.SENSORS, ms["SENSORS"].pack(
            _raw(ms, "SENSORS", {"load_N": load_N, "stroke_m": stroke_m, "seat_accel_ms2": accel_ms2}), c)),
    ]
    if vehicle:
        frames.append((canmsg.VEHICLE, ms["VEHICLE"].pack(
            _raw(ms, "VEHICLE", {"sink_rate_m_s": 8.0, "occupant_mass_kg": 80.0})
            | {"sink_valid": 1, "mass_valid": 1, "arm_request": 1}, k // 10)))
    frames.append((canmsg.SYNC, ms["SYNC"].pack({"tick": k & 0xFFFF}, c)))
    return frames


def rest(ms: canmsg.MessageSet, ticks: int, start: int = 0) -> list[tuple[int, bytes]]:
    out: list[tuple[int, bytes]] = []
    for k in range(start, start + ticks):
        out += tick_frames(ms, k, REST_LOAD_N, 0.0, G, vehicle=(k % 10 == 0))  # VEHICLE at 1/10 the rate
    return out


def crash(ms: canmsg.MessageSet, start: int) -> list[tuple[int, bytes]]:
    """A pulse above the impact threshold, the seat stroking 0.15 m, then at rest at the end of its stroke
    (long enough to settle: SET_TICKS 40)."""
    out: list[tuple[int, bytes]] = []
    stroke = 0.0
    for i in range(80):
        k = start + i
        if i < 30:
            accel, load, stroke = 150.0, 9000.0, stroke + 0.005
        else:
            accel, load = G, REST_LOAD_N
        out += tick_frames(ms, k, load, stroke, accel, current_A=2.0, vehicle=(k % 10 == 0))
    return out


def slcan_line(frame_id: int, data: bytes, lower: bool = False) -> bytes:
    text = f"t{frame_id:03X}{len(data)}{data.hex().upper()}"
    return (text.lower() if lower else text).encode() + b"\r"


def slcan_stream(frames: list[tuple[int, bytes]]) -> bytes:
    return b"".join(slcan_line(i, d) for i, d in frames)


def records(frames: list[tuple[int, bytes]]) -> bytes:
    return b"".join(struct.pack("<HB", i, len(d)) + d for i, d in frames)


def step_record(max_out: int) -> bytes:
    return struct.pack("<HB", STEP_RECORD_ID, max_out) + bytes(8)


# python-can's slcan interface opening with bitrate=500000: close, S6, the empty data bitrate, open, open
PYTHON_CAN_OPEN = b"C\rS6\r\rO\rO\r"


def slcan_seeds(ms: canmsg.MessageSet) -> dict[str, bytes]:
    rng = random.Random(20240501)
    sensors = tick_frames(ms, 0, REST_LOAD_N, 0.0, G)
    seeds = {
        "open_python_can": PYTHON_CAN_OPEN,
        "sensors_sync": PYTHON_CAN_OPEN + slcan_stream(sensors) + b"C\r",
        "exchange_rest": PYTHON_CAN_OPEN + slcan_stream(rest(ms, 12)) + b"C\r",
        "exchange_crash": PYTHON_CAN_OPEN + slcan_stream(rest(ms, 5) + crash(ms, 5)),
        "commands": b"V\rN\rF\rZ0\rZ1\rs031C\rS0\rS8\rO\rC\r\r\n",
        "frames_misc": (b"O\r" + slcan_line(canmsg.SENSORS, sensors[1][1], lower=True)
                        + b"T000001008" + sensors[1][1].hex().encode() + b"\r"
                        + b"r1008\rR000000800\rt7FF0\rt0000\r"
                        + slcan_line(canmsg.COMMAND, bytes(8)) + slcan_line(canmsg.STATUS, bytes(8))),
        "malformed": (b"O\rt8000\rt1009001122334455667788\rt1002AA\rt1001AABB\rtG001AA\rt1001GG\r"
                      b"T200000000\rr1001AA\rS9\rX\rOO\rs03\r\a\r"),
        "closed": slcan_stream(sensors) + b"O\r" + slcan_stream(sensors),
        "overlong": (b"O\rT" + b"0123456789ABCDEF" * 4 + b"\r" + b"x" * 300 + b"\n\r"
                     + b"T1FFFFFFF80011223344556677\r" + b"T1FFFFFFF800112233445566778\r"
                     + slcan_stream(sensors)),
        "garbage": bytes(rng.randrange(256) for _ in range(512)),
        "garbage_lines": b"\r".join(bytes(rng.choice(b"tTrR0123456789abcdefABCDEFxOCSVNFZ\n")
                                          for _ in range(rng.randrange(1, 30))) for _ in range(40)) + b"\r",
    }
    return seeds


def node_seeds(ms: canmsg.MessageSet) -> dict[str, bytes]:
    rng = random.Random(20240502)
    sensors = tick_frames(ms, 0, REST_LOAD_N, 0.0, G)
    bad_crc = bytearray(sensors[1][1])
    bad_crc[7] ^= 0x5A
    return {
        "rest": records(rest(ms, 30)),
        "crash": records(rest(ms, 5) + crash(ms, 5)),
        "steps": records(sensors[:2]) + step_record(0) + step_record(1) + step_record(2) + records(sensors),
        "unsealed_and_odd": (records([(canmsg.SENSORS, bytes(bad_crc)), (0x7FF, bytes(8)), (0x800, bytes(8)),
                                      (canmsg.COMMAND, bytes(8)), (canmsg.STATUS, bytes(8))])
                             + struct.pack("<HB", canmsg.SENSORS, 7) + bytes(8)
                             + struct.pack("<HB", canmsg.SYNC, 8 | SEAL_BIT) + bytes(8)
                             + struct.pack("<HB", canmsg.SENSORS, 8 | SEAL_BIT) + bytes(7) + b"\x00"),
        "random": bytes(rng.randrange(256) for _ in range(11 * 40)),
    }


def write(directory: Path, seeds: dict[str, bytes]) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    for name, content in seeds.items():
        (directory / name).write_bytes(content)


def main() -> None:
    ms = canmsg.message_set()
    write(SLCAN_DIR, slcan_seeds(ms))
    write(NODE_DIR, node_seeds(ms))
    for directory in (SLCAN_DIR, NODE_DIR):
        files = sorted(directory.iterdir())
        print(f"{directory.relative_to(HERE.parents[2])}: {len(files)} seeds, "
              f"{sum(f.stat().st_size for f in files)} bytes")


if __name__ == "__main__":
    main()
