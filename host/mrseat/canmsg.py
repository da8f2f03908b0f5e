"""The CAN message set (config/can/mrseat.dbc) and its schedule (config/can/bus.toml), as both ends use it.

Bits are packed and unpacked as cantools does (raw values, scaling=False): for this message set (plain
little-endian integer signals, no multiplexing) with precomputed shifts and masks, byte for byte what cantools
gives (tests/hil/test_canmsg.py checks it over every signal's raw range), and through cantools itself for
anything else (a raw value out of its field or not an int, a frame not 8 bytes long, a message of another
form). The scaling is done here, in two forms, because the two ends of the bus do different arithmetic:
  plant side   raw_of(value): round(value / scale) in float64, saturated at the raw field (a sensor
               saturates); non-finite values become the signal's "not available" raw code
  firmware     value_f32(raw): float32(raw) * float32(scale), as the cantools-generated C decodes
               (firmware/gen/mrs_can_gen.c); the "not available" code decodes to NaN
               fw_raw(value): roundf(float32(value) / float32(scale)) after a NaN-safe clamp to the
               DBC range, as firmware/port/common/mrs_node.c encodes
`mrseat sim --mode firmware` passes its sensor readings and the commands through these same functions,
so a run over CAN reproduces it tick for tick.

Frame integrity (every frame): a 4-bit rolling counter in the high nibble of byte 6 and a CRC-8 SAE J1850
(polynomial 0x1D, init 0xFF, xorout 0xFF, not reflected; check value of b"123456789" is 0x4B) over bytes
0..6 in byte 7 (firmware/gen/mrs_can_crc_gen.c).
"""
from __future__ import annotations

import ctypes
import math
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .config import ConfigError, config_dir, load, load_named

DBC_FILE = "can/mrseat.dbc"
BUS_FILE = "can/bus.toml"
FRAME_LENGTH = 8
CRC_BYTE = 7
COUNTER_BYTE, COUNTER_SHIFT = 6, 4
CHECK_VALUE = 0x4B  # crc8_j1850(b"123456789")

SYNC, SENSORS, SENSORS_AUX, VEHICLE, COMMAND, STATUS = 0x080, 0x100, 0x101, 0x110, 0x200, 0x300

# signals whose lowest (signed) or highest (unsigned) raw value means "not available" (DBC comments)
NOT_AVAILABLE = {("SENSORS", "load_N"), ("SENSORS", "stroke_m"), ("SENSORS", "seat_accel_ms2"),
                 ("SENSORS_AUX", "coil_current_A"), ("SENSORS_AUX", "bus_voltage_V"), ("VEHICLE", "sink_rate_m_s"),
                 ("VEHICLE", "occupant_mass_kg")}


def crc_table() -> tuple[int, ...]:
    """CRC-8 J1850 of each byte value (polynomial 0x1D, no init or xorout): the table both ends use."""
    return _CRC_TABLE


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _crc_table()
_INF = math.inf


def crc8_j1850(data: bytes | bytearray) -> int:
    """CRC-8 SAE J1850 (table form of the bitwise loop in mrs_crc8)."""
    crc = 0xFF
    for byte in data:
        crc = _CRC_TABLE[crc ^ byte]
    return crc ^ 0xFF


def seal(frame: bytes | bytearray) -> bytes:
    """The 8-byte frame with byte 7 set to the CRC of bytes 0..6."""
    if len(frame) != FRAME_LENGTH:
        raise ValueError(f"expected an 8-byte frame, got {len(frame)} bytes")
    return bytes(frame[:CRC_BYTE]) + bytes([crc8_j1850(frame[:CRC_BYTE])])


def crc_ok(frame: bytes | bytearray) -> bool:
    """True when an 8-byte frame carries the right CRC in byte 7."""
    return len(frame) == FRAME_LENGTH and frame[CRC_BYTE] == crc8_j1850(frame[:CRC_BYTE])


def counter(frame: bytes | bytearray) -> int:
    return (frame[COUNTER_BYTE] >> COUNTER_SHIFT) & 0xF


def _f32(x: float) -> float:
    """x rounded to the nearest float32, as a Python float (a C cast; + - * / done in float64 and rounded
    so are the correctly rounded float32 operations, since float64 holds more than 2 x 24 + 2 bits)."""
    return ctypes.c_float(x).value


def roundf(x: float) -> float:
    """C roundf: halves away from zero (x is a float32 value, exact in float64)."""
    return math.copysign(math.floor(abs(x) + 0.5), x)


@dataclass(frozen=True)
class SignalCodec:
    message: str
    name: str
    scale: float
    offset: float
    signed: bool
    length: int
    minimum: float  # DBC design range
    maximum: float
    not_available: int | None  # raw code, or None
    # made by __post_init__ (not arguments, not compared)
    _scale32: np.float32 = field(init=False, repr=False, compare=False)
    _offset32: np.float32 = field(init=False, repr=False, compare=False)
    _minimum32: np.float32 = field(init=False, repr=False, compare=False)
    _maximum32: np.float32 = field(init=False, repr=False, compare=False)
    _scale_f: float = field(init=False, repr=False, compare=False)
    _offset_f: float = field(init=False, repr=False, compare=False)
    _minimum_f: float = field(init=False, repr=False, compare=False)
    _maximum_f: float = field(init=False, repr=False, compare=False)
    _finite_range: tuple[int, int] = field(init=False, repr=False, compare=False)
    _fast_raw: bool = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        # float32 constants of the generated C, made once (numpy scalar construction costs per tick)
        for name in ("scale", "offset", "minimum", "maximum"):
            object.__setattr__(self, f"_{name}32", np.float32(getattr(self, name)))
            object.__setattr__(self, f"_{name}_f", _f32(getattr(self, name)))
        # the raw codes a finite value may take (the not-available code kept out), made once as well
        lo, hi = self.raw_min, self.raw_max
        if self.not_available is not None:
            lo, hi = (lo + 1, hi) if self.not_available == lo else (lo, hi - 1)
        object.__setattr__(self, "_finite_range", (lo, hi))
        object.__setattr__(self, "_fast_raw", self.scale != 0.0)  # a zero scale: the general path's errors

    @property
    def raw_min(self) -> int:
        return -(1 << (self.length - 1)) if self.signed else 0

    @property
    def raw_max(self) -> int:
        return (1 << (self.length - 1)) - 1 if self.signed else (1 << self.length) - 1

    def raw_of(self, value: float) -> int:
        """Plant side: the raw field carrying value (saturating; non-finite -> not available)."""
        lo, hi = self._finite_range
        if type(value) is float and self._fast_raw:  # the plant's case, each tick: the same arithmetic, fewer steps
            scaled = (value - self.offset) / self.scale  # NaN or inf when value is (or overflows): the general path
            if -_INF < scaled < _INF:
                raw = round(scaled)
                return lo if raw < lo else (hi if raw > hi else raw)
        if not math.isfinite(value):
            if self.not_available is not None:
                return self.not_available
            return 0 if math.isnan(value) else (hi if value > 0 else lo)
        scaled = float((value - self.offset) / self.scale)
        if not math.isfinite(scaled):  # a finite value beyond float64 once scaled: saturates
            return hi if scaled > 0 else lo
        return min(max(round(scaled), lo), hi)  # round: half to even, as np.round

    def value_of(self, raw: int) -> float:
        """Plant side: raw * scale + offset in float64."""
        if self.not_available is not None and raw == self.not_available:
            return math.nan
        return raw * self.scale + self.offset

    def value_f32(self, raw: int) -> np.float32:
        """Firmware side: the generated C decode, float32(raw) * float32(scale) (+ offset)."""
        if self.not_available is not None and raw == self.not_available:
            return np.float32(np.nan)
        value = np.float32(raw) * self._scale32
        return value + self._offset32 if self.offset != 0.0 else value

    def fw_raw(self, value: float | np.float32) -> int:
        """Firmware side: NaN-safe clamp to the DBC range, then the generated C encode (float32 arithmetic)."""
        v = float(value) if type(value) is np.float32 else _f32(float(value))  # a float32 is exact already
        if v != v:
            v = 0.0
        v = min(max(v, self._minimum_f), self._maximum_f)
        if self.offset != 0.0:
            v = _f32(v - self._offset_f)
        return int(roundf(_f32(v / self._scale_f)))

    def quantised(self, value: float) -> float:
        """What the firmware reads when the plant sends value: value_f32(raw_of(value)), as a Python float."""
        raw = self.raw_of(value)
        if self.not_available is not None and raw == self.not_available:
            return math.nan
        if self.length > 24:  # (float)raw rounds in the C: take the numpy float32 path
            return float(self.value_f32(raw))
        v = _f32(raw * self._scale_f)  # raw is exact in float32, as (float)raw in the C
        return _f32(v + self._offset_f) if self.offset != 0.0 else v

    def wire(self, value: float) -> float:
        """What the plant reads when the firmware sends value: value_of(fw_raw(value))."""
        return self.value_of(self.fw_raw(value))


class MessageCodec:
    """One message: pack raw values (with counter and CRC) and unpack them, bit for bit as cantools does.

    A message of plain little-endian integer signals that do not overlap (all of config/can/mrseat.dbc) is packed
    and unpacked with shifts and masks made once here (cantools costs ~15 us a frame; these ~2 us, each tick
    several times); any other message, and any value the fast form does not cover, goes through cantools."""

    def __init__(self, message: Any):
        self.message = message
        self.name = message.name
        self.frame_id = message.frame_id
        self.signals = {
            s.name: SignalCodec(message.name, s.name, float(s.scale), float(s.offset), bool(s.is_signed), s.length,
                                float(s.minimum), float(s.maximum),
                                (None if (message.name, s.name) not in NOT_AVAILABLE else
                                 (-(1 << (s.length - 1)) if s.is_signed else (1 << s.length) - 1)))
            for s in message.signals}
        self._zero = {name: 0 for name in self.signals}
        self._layout = _bit_layout(message)

    def pack(self, raw: dict[str, int], count: int) -> bytes:
        values = dict(self._zero)
        values.update(raw)
        values["counter"] = count & 0xF
        values["crc"] = 0
        layout = self._layout
        if layout is None:
            return self._pack_cantools(values)
        word = 0
        for name, start, mask, lo, hi, _ in layout:
            v = values[name]
            if type(v) is not int or not lo <= v <= hi:  # cantools rounds a float, refuses a value out of range
                return self._pack_cantools(values)
            word |= (v & mask) << start
        crc = 0xFF  # crc8_j1850 of bytes 0..6, byte 7 (the crc field, 0 here) then set to it
        table = _CRC_TABLE
        for shift in (0, 8, 16, 24, 32, 40, 48):
            crc = table[crc ^ ((word >> shift) & 0xFF)]
        return (word | ((crc ^ 0xFF) << 56)).to_bytes(FRAME_LENGTH, "little")

    def _pack_cantools(self, values: dict[str, Any]) -> bytes:
        return seal(self.message.encode(values, scaling=False, strict=False))

    def unpack(self, data: bytes) -> dict[str, int]:
        layout = self._layout
        if layout is None or len(data) != FRAME_LENGTH:  # cantools' answer (a DecodeError for a wrong length)
            return self.message.decode(bytes(data), scaling=False, decode_choices=False)
        word = int.from_bytes(data, "little")
        out = {}
        for name, start, mask, _, _, sign in layout:
            v = (word >> start) & mask
            out[name] = v - ((v & sign) << 1) if sign else v  # two's complement of a signed field
        return out


def _bit_layout(message: Any) -> tuple[tuple[str, int, int, int, int, int], ...] | None:
    """(name, start bit, mask, lowest raw, highest raw, sign bit or 0) of each signal in cantools' order, when the
    message is one the shifts and masks pack exactly as cantools (8 bytes, plain little-endian integers, no
    multiplexer, no container, no two signals on one bit); else None."""
    if (message.length != FRAME_LENGTH or getattr(message, "is_container", False) or message.is_multiplexed()
            or any(s.is_multiplexer or s.multiplexer_ids for s in message.signals)):
        return None
    layout = []
    used = 0
    for s in message.signals:
        if s.byte_order != "little_endian" or s.conversion.is_float or s.length < 1 or s.start + s.length > 64:
            return None
        mask = (1 << s.length) - 1
        if used & (mask << s.start):
            return None
        used |= mask << s.start
        lo, hi = (-(1 << (s.length - 1)), (1 << (s.length - 1)) - 1) if s.is_signed else (0, mask)
        layout.append((s.name, s.start, mask, lo, hi, (1 << (s.length - 1)) if s.is_signed else 0))
    return tuple(layout)


@dataclass(frozen=True)
class MessageSet:
    path: Path
    messages: dict[str, MessageCodec]

    def __getitem__(self, name: str) -> MessageCodec:
        return self.messages[name]

    def by_id(self, frame_id: int) -> MessageCodec | None:
        for codec in self.messages.values():
            if codec.frame_id == frame_id:
                return codec
        return None

    def signal(self, message: str, name: str) -> SignalCodec:
        return self.messages[message].signals[name]


@lru_cache(maxsize=4)
def _load(path: str) -> MessageSet:
    import cantools

    if not Path(path).is_file():
        raise ConfigError(path, "<file>", "not found")
    try:
        db = cantools.database.load_file(path, database_format="dbc", strict=True)
    except Exception as exc:  # cantools raises several types; all mean "this file is bad"
        raise ConfigError(path, "<dbc>", f"cantools cannot load it: {exc}") from None
    if not isinstance(db, cantools.database.can.Database):  # database_format="dbc" gives one; narrowed for mypy
        raise ConfigError(path, "<dbc>", f"not a CAN database ({type(db).__name__})")
    return MessageSet(Path(path), {m.name: MessageCodec(m) for m in db.messages})


def message_set(config: Path | None = None) -> MessageSet:
    """The message set of config/can/mrseat.dbc, read once per path (both loops call this every tick, so the
    path is resolved once per (config, $MRSEAT_CONFIG) too)."""
    return _load(_dbc_path(config, os.environ.get("MRSEAT_CONFIG")))


@lru_cache(maxsize=8)
def _dbc_path(config: Path | None, environment: str | None) -> str:
    return str((config or config_dir()) / DBC_FILE)


# ---------------------------------------------------------------- schedule and bus load

@dataclass(frozen=True)
class BusSchedule:
    """config/can/bus.toml: bit rate, the load limit, and how often each per-tick message is sent."""

    file: str
    bitrate_bps: float
    max_load: float
    every_ticks: dict[str, int]  # SENSORS, SENSORS_AUX, COMMAND, SYNC
    command_timeout_s: float
    process_command_timeout_s: float
    process_timeout_s: float

    def due(self, message: str, tick: int) -> bool:
        return tick % self.every_ticks[message] == 0


def load_schedule(config: Path | None = None, file: Path | None = None) -> BusSchedule:
    if file is not None:
        section = load(file)
    else:
        section = load_named(BUS_FILE, config)
    section.check_keys(["bus", "every_ticks", "lockstep"])
    bus = section.sub("bus")
    bus.check_keys(["bitrate", "max_load"])
    every = section.sub("every_ticks")
    every.check_keys(["SENSORS", "SENSORS_AUX", "COMMAND", "SYNC"])
    lock = section.sub("lockstep")
    lock.check_keys(["command_timeout", "process_command_timeout", "process_timeout"])
    ticks = {name: every.integer(name, 1, 1000) for name in ("SENSORS", "SENSORS_AUX", "COMMAND", "SYNC")}
    for name in ("COMMAND", "SYNC"):
        if ticks[name] != 1:
            raise ConfigError(section.file, f"every_ticks.{name}", "must be 1: lockstep steps and answers every tick")
    return BusSchedule(section.file, bus.number("bitrate", 10e3, 1e6), bus.number("max_load", 0.05, 1.0), ticks,
                       lock.quantity("command_timeout", "time", 1e-4, 10.0),
                       lock.quantity("process_command_timeout", "time", 1e-3, 10.0),
                       lock.quantity("process_timeout", "time", 0.1, 60.0))


def frame_bits(length: int = FRAME_LENGTH) -> int:
    """Worst-case bits on the wire of a classic standard-id data frame with `length` bytes, bit stuffing
    included, interframe space included (Davis et al., Real-Time Systems 35, 2007: 8n + 47 + (34 + 8n - 1) // 4)."""
    return 8 * length + 47 + (34 + 8 * length - 1) // 4


def bus_load(schedule: BusSchedule, control_rate_hz: float, config: Path | None = None) -> dict[str, Any]:
    """Frames per second and worst-case bus load of the message set at a control rate. SYNC (lockstep
    only, never on a vehicle bus) is reported apart."""
    messages = message_set(config)
    rows = {}
    for name, codec in messages.messages.items():
        if name in schedule.every_ticks:
            rate = control_rate_hz / schedule.every_ticks[name]
        else:
            cycle_ms = codec.message.cycle_time
            if not cycle_ms:
                raise ConfigError(str(messages.path), name, "needs a GenMsgCycleTime or an every_ticks entry in "
                                  f"{schedule.file}")
            rate = 1000.0 / cycle_ms
        bits = frame_bits(codec.message.length)
        rows[name] = {"frames_per_s": rate, "bits_per_frame": bits, "bus_load": rate * bits / schedule.bitrate_bps}
    vehicle = {k: v for k, v in rows.items() if k != "SYNC"}
    frames = sum(r["frames_per_s"] for r in vehicle.values())
    load = sum(r["bus_load"] for r in vehicle.values())
    return {"frames_per_s": frames, "bus_load": load, "bitrate_bps": schedule.bitrate_bps,
            "control_rate_hz": control_rate_hz, "max_load": schedule.max_load, "ok": load <= schedule.max_load,
            "messages": rows, "lockstep_sync_frames_per_s": rows["SYNC"]["frames_per_s"],
            "bus_load_with_lockstep_sync": load + rows["SYNC"]["bus_load"],
            "bits_per_frame": "worst case with bit stuffing (8n + 47 + (34 + 8n - 1) // 4)",
            "file": schedule.file}


def check_bus_load(schedule: BusSchedule, control_rate_hz: float, config: Path | None = None) -> dict[str, Any]:
    """bus_load, refusing a configuration above max_load with the figure."""
    load = bus_load(schedule, control_rate_hz, config)
    if not load["ok"]:
        raise ConfigError(schedule.file, "every_ticks",
                          f"bus load {100 * load['bus_load']:.1f}% at {control_rate_hz:g} Hz "
                          f"({load['frames_per_s']:.0f} frames/s at {schedule.bitrate_bps / 1e3:g} kbit/s) is above "
                          f"the {100 * schedule.max_load:.0f}% limit")
    return load


# ---------------------------------------------------------------- what each end reads

SENSOR_SIGNALS = {"load_N": ("SENSORS", "load_N"), "stroke_m": ("SENSORS", "stroke_m"),
                  "seat_accel_ms2": ("SENSORS", "seat_accel_ms2"), "coil_current_A": ("SENSORS_AUX", "coil_current_A")}


class CommandView:
    """What the plant reads of one controller step from COMMAND and STATUS (the firmware's encoding, the plant's
    decoding), with the signal codecs looked up once (a loop calls it every tick)."""

    def __init__(self, config: Path | None = None):
        ms = message_set(config)
        cmd, status = ms.messages["COMMAND"].signals, ms.messages["STATUS"].signals
        self._duty, self._current, self._yield = cmd["duty"], cmd["current_cmd_A"], cmd["yield_cmd_N"]
        self._v0, self._mass = status["v0_est_m_s"], status["mass_est_kg"]

    def __call__(self, duty: float, current_cmd_A: float, yield_cmd_N: float, mode: int, faults: int,
                 v0_est_m_s: float, v0_source: int, mass_est_kg: float) -> dict[str, float | int]:
        return {"duty": self._duty.wire(duty), "current_cmd_A": self._current.wire(current_cmd_A),
                "yield_cmd_N": self._yield.wire(yield_cmd_N), "mode": int(mode), "faults": int(faults),
                "v0_est_m_s": self._v0.wire(v0_est_m_s), "v0_source": int(v0_source),
                "mass_est_kg": self._mass.wire(mass_est_kg)}
