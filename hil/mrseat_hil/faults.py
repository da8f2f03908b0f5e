"""Fault injection (config/scenarios/faults.toml): what goes wrong, when, and what must follow.

Three places a fault can be put in:
  the wire (Wire)       between the plant node and the bus: lost frames (a rate or a burst), corrupt CRC,
                        delayed frames, a lost command link, a babbling node, the plant's transmitter bus-off
  the sensors (inject)  in the plant's readings before they are framed: a stuck load cell or stroke sensor,
                        a burst of not-available readings (NaN), an out-of-range VEHICLE message
  the hardware          the plant itself (mrseat.analysis.hardware, in run_loop): an open or shorted coil, a
                        supply sag, a drifting load cell or stroke sensor
Every window is [start, start + duration) from the impact (start may be negative: before it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import can
import numpy as np

from mrseat.analysis.hardware import DRIFT_SIGNALS, HARDWARE_KINDS, HardwareFault
from mrseat.canmsg import COMMAND, SENSORS, SENSORS_AUX, STATUS, SYNC, VEHICLE, frame_bits
from mrseat.config import Section
from mrseat.control import core

WIRE_KINDS = ("lost-frames", "corrupt-crc", "delayed-frames", "lost-command-link", "babbling-node", "bus-off")
SENSOR_KINDS = ("stuck-sensor", "nan-burst", "vehicle-out-of-range")
CONTROLLER_KINDS = ("controller-reset",)  # the controller node itself (nodes.ResettingNode)
KINDS = WIRE_KINDS + SENSOR_KINDS + HARDWARE_KINDS + CONTROLLER_KINDS
BUS_OFF_RECOVERY_BITS = 128 * 11  # ISO 11898-1: 128 occurrences of 11 consecutive recessive bits
BABBLE_ID_RANGE = (SYNC + 1, SENSORS - 1)  # above SENSORS in priority, below the bench's SYNC
MESSAGES = {"SENSORS": SENSORS, "SENSORS_AUX": SENSORS_AUX, "VEHICLE": VEHICLE, "SYNC": SYNC}
SIGNALS = ("load_N", "stroke_m", "seat_accel_ms2", "coil_current_A")
FAULT_BITS = core.FAULT_BITS
MODES = ("BOOT", "ARMED", "STROKING", "SETTLED", "FAULT")


fault_names = core.fault_names


@dataclass(frozen=True)
class Fault:
    kind: str
    start_s: float = 0.0
    duration_s: float = math.inf
    message: str = "SENSORS"
    signal: str = "load_N"
    rate: float = 0.0  # lost-frames: probability per frame (0: the whole window)
    seed: int = 0
    delay_s: float = 0.0
    value: float = 0.0  # vehicle-out-of-range: the sink rate sent
    r_short_ohm: float = 0.5  # coil-short: the short across the bridge
    to: float = 1.0  # supply-sag: the share of the nominal bus voltage it falls to
    ramp_s: float = 0.0  # supply-sag: over this time
    offset: float = 0.0  # sensor-drift of load_N: the zero offset as a share of `reference_N`
    reference_N: float = 0.0
    scale: float = 0.0  # sensor-drift: the reading's relative scale error
    share: float = 1.0  # babbling-node: its share of each tick's bus time (1: back-to-back frames)
    frame_id: int = 0x0F0  # babbling-node: its identifier

    @staticmethod
    def from_section(section: Section) -> "Fault":
        section.check_keys(["kind", "start", "duration", "message", "signal", "rate", "seed", "delay", "sink_rate",
                            "r_short", "to", "ramp", "offset", "reference", "scale", "share", "frame_id",
                            "dead_time"])
        kind = section.string("kind", KINDS)
        hardware = Fault._hardware_keys(section, kind)
        fault = Fault(kind=kind,
                      start_s=section.quantity("start", "time", -10.0, 10.0, default=0.0),
                      duration_s=(section.quantity("duration", "time", 0.0, 10.0) if section.has("duration")
                                  else math.inf),
                      message=section.string("message", list(MESSAGES), default="SENSORS"),
                      signal=section.string("signal", SIGNALS, default="load_N"),
                      rate=section.number("rate", 0.0, 1.0, default=0.0),
                      seed=section.integer("seed", 0, 2 ** 31 - 1, default=0),
                      delay_s=section.quantity("delay", "time", 0.0, 1.0, default=0.0),
                      value=section.quantity("sink_rate", "velocity", -100.0, 100.0, default=0.0), **hardware)
        if kind == "delayed-frames" and fault.delay_s <= 0.0:
            raise section.error("delay", "delayed-frames needs a delay > 0")
        if kind == "vehicle-out-of-range" and not section.has("sink_rate"):
            raise section.error("sink_rate", "vehicle-out-of-range needs the sink_rate it sends")
        if kind == "controller-reset":
            # the window is [start, start + dead time): silent from the reset to its first COMMAND
            if not section.has("dead_time") or section.has("duration"):
                raise section.error("dead_time", "controller-reset needs its dead_time (reset to the first COMMAND, "
                                    "e.g. \"1.5 ms\"), and no duration")
            fault = replace(fault, duration_s=section.quantity("dead_time", "time", 0.0, 1.0, lo_open=True))
        elif section.has("dead_time"):
            raise section.error("dead_time", f"belongs to a controller-reset fault, not {kind}")
        return fault

    @staticmethod
    def _hardware_keys(section: Section, kind: str) -> dict[str, Any]:
        """The keys of the hardware and bus faults, each refused on a kind it does not belong to."""
        owners = {"r_short": ("coil-short",), "to": ("supply-sag",), "ramp": ("supply-sag",),
                  "offset": ("sensor-drift",), "reference": ("sensor-drift",), "scale": ("sensor-drift",),
                  "share": ("babbling-node",), "frame_id": ("babbling-node",)}
        for key, kinds in owners.items():
            if section.has(key) and kind not in kinds:
                raise section.error(key, f"belongs to a {' or '.join(kinds)} fault, not {kind}")
        out: dict[str, Any] = {
            "r_short_ohm": section.quantity("r_short", "resistance", 0.0, 1e3, lo_open=True, default=0.5),
            "to": section.number("to", 0.0, 1.0, default=1.0),
            "ramp_s": section.quantity("ramp", "time", 0.0, 10.0, default=0.0),
            "offset": section.number("offset", -1.0, 1.0, default=0.0),
            "reference_N": section.quantity("reference", "force", 0.0, 1e6, lo_open=True, default=1.0),
            "scale": section.number("scale", -0.5, 0.5, default=0.0),
            "share": section.number("share", 0.0, 1.0, lo_open=True, default=1.0),
            "frame_id": section.integer("frame_id", *BABBLE_ID_RANGE, default=0x0F0)}
        if kind == "supply-sag" and not section.has("to"):
            raise section.error("to", "supply-sag needs the share of the nominal bus voltage it falls to (0..1)")
        if kind == "sensor-drift":
            signal = section.string("signal", DRIFT_SIGNALS, default="load_N")
            if out["offset"] and (signal != "load_N" or not section.has("reference")):
                raise section.error("offset", "a zero offset is a load-cell drift: signal = \"load_N\" with the "
                                    "reference load it is a share of (e.g. reference = \"60 kN\")")
            if not out["offset"] and not out["scale"]:
                raise section.error("scale", "sensor-drift needs a scale error (share) or, for load_N, an offset")
        return out

    def describe(self) -> str:
        window = f"from {1e3 * self.start_s:+.0f} ms" + ("" if math.isinf(self.duration_s)
                                                          else f" for {1e3 * self.duration_s:.0f} ms")
        what = {"lost-frames": f"{self.message} frames lost" + (f" at a rate of {self.rate:.0%}" if self.rate else ""),
                "corrupt-crc": f"{self.message} frames with a corrupt CRC",
                "delayed-frames": f"{self.message} frames delayed by {1e3 * self.delay_s:.1f} ms",
                "lost-command-link": "COMMAND frames lost",
                "stuck-sensor": f"{self.signal} stuck at its last reading",
                "nan-burst": f"{self.signal} not available (NaN)",
                "vehicle-out-of-range": f"VEHICLE sink rate {self.value:g} m/s",
                "babbling-node": f"a node babbling at id 0x{self.frame_id:03X} ({self.share:.0%} of the bus)",
                "bus-off": "the plant's transmitter bus-off (then 128 x 11 recessive bits to recover)",
                "controller-reset": "controller reset (watchdog), silent until it has booted",
                "coil-open": "coil open circuit",
                "coil-short": f"coil shorted ({self.r_short_ohm:g} ohm across the bridge)",
                "supply-sag": f"bus voltage sagging to {self.to:.0%} over {1e3 * self.ramp_s:g} ms",
                "sensor-drift": (f"load-cell zero offset {self.offset:+.1%} of {self.reference_N / 1e3:g} kN"
                                 if self.offset else "")
                + (", " if self.offset and self.scale else "")
                + (f"{self.signal} scale error {self.scale:+.1%}" if self.scale else "")}[self.kind]
        return f"{what} {window} after the impact"


@dataclass
class Window:
    first_tick: int
    end_tick: float  # exclusive (inf: to the end)

    def __contains__(self, tick: int) -> bool:
        return self.first_tick <= tick < self.end_tick


def window_of(fault: Fault, impact_tick: int, tick_s: float) -> Window:
    first = impact_tick + int(round(fault.start_s / tick_s))
    # a duration shorter than half a tick still acts on one tick (it is accepted as > 0)
    end = math.inf if math.isinf(fault.duration_s) else first + max(1, int(round(fault.duration_s / tick_s)))
    return Window(max(first, 0), end)


@dataclass
class Wire:
    """The wire between the plant node and the bus; without a fault it passes everything.

    babbling-node: another node sends frames of an identifier between SYNC and SENSORS (it wins arbitration
    over every vehicle frame) for `share` of each tick's bus time (bitrate_bps x tick_s bits); the frames are
    really put on the bus. The plant's frames, then the controller's answers (COMMAND, STATUS), take the time
    left in identifier order, and a frame that does not fit in it is lost. SYNC is the bench's clock, not a
    vehicle frame: it always goes, so the firmware keeps stepping every tick.
    bus-off: the plant's transmitter is off the bus for the window, then for the recovery of 128 x 11
    recessive bits: every frame it sends but SYNC is lost (its receiver, the H-bridge's COMMAND, is not)."""

    fault: Fault | None = None
    window: Window | None = None
    tick_s: float = 5e-4
    counts: dict[str, int] = field(default_factory=lambda: {"dropped": 0, "corrupted": 0, "delayed": 0,
                                                             "commands_dropped": 0, "babbled": 0,
                                                             "lost_arbitration": 0, "answers_lost_arbitration": 0,
                                                             "bus_off_dropped": 0})
    bitrate_bps: float = 1e6  # config/can/bus.toml [bus] bitrate

    def __post_init__(self):
        self.rng = np.random.default_rng(self.fault.seed if self.fault else 0)
        self.queue: list[tuple[int, can.Message]] = []
        self.tick_bits = self.bitrate_bps * self.tick_s  # bus time of one tick, in bit times
        self.bits_left = math.inf  # of this tick's bus time, after the frames that won arbitration
        self.babble_count = 0
        recovery = int(math.ceil(BUS_OFF_RECOVERY_BITS / self.tick_bits - 1e-9))
        self.recovery_ticks = recovery  # ticks the bus-off recovery adds to its window

    def _bus_off(self, tick: int) -> bool:
        if self.fault is None or self.fault.kind != "bus-off":
            return False
        if self.window is None:
            raise ValueError("a bus-off fault needs its window (window_of)")
        return self.window.first_tick <= tick < self.window.end_tick + self.recovery_ticks

    def is_babble(self, msg: can.Message) -> bool:
        """A frame of the babbling node (not the plant's)."""
        return self.fault is not None and self.fault.kind == "babbling-node" and \
            msg.arbitration_id == self.fault.frame_id

    def _babble(self, frames: list[can.Message]) -> list[can.Message]:
        """The babbler's frames of this tick, then the plant's frames that still win arbitration in the time left."""
        assert self.fault is not None
        bits = frame_bits()
        n = int(math.floor(self.fault.share * self.tick_bits / bits + 1e-9))
        babble = []
        for _ in range(n):
            data = self.babble_count.to_bytes(4, "little") + b"\xba\xbb\x1e\x00"
            babble.append(can.Message(arbitration_id=self.fault.frame_id, data=data, is_extended_id=False))
            self.babble_count = (self.babble_count + 1) & 0xFFFFFFFF
        self.counts["babbled"] += n
        left = self.tick_bits - n * bits
        kept = []
        for msg in sorted((m for m in frames if m.arbitration_id != SYNC), key=lambda m: m.arbitration_id):
            if bits <= left:
                left -= bits
                kept.append(msg)
            else:
                self.counts["lost_arbitration"] += 1
        self.bits_left = left
        return babble + kept + [m for m in frames if m.arbitration_id == SYNC]

    def _active(self, tick: int, kind: str) -> bool:
        if self.fault is None or self.fault.kind != kind:
            return False
        if self.window is None:
            raise ValueError(f"a {kind} fault needs its window (window_of)")
        return tick in self.window

    def outgoing(self, tick: int, frames: list[can.Message]) -> list[can.Message]:
        f = self.fault
        if f is None and not self.queue:  # no fault (most runs, every tick): all pass, SYNC last, as below
            self.bits_left = math.inf
            return [m for m in frames if m.arbitration_id != SYNC] + [m for m in frames if m.arbitration_id == SYNC]
        rate = f.rate if f is not None else 0.0
        delay_s = f.delay_s if f is not None else 0.0
        out = []
        for msg in frames:
            targeted = f is not None and msg.arbitration_id == MESSAGES.get(f.message)
            if targeted and self._active(tick, "lost-frames") and (rate == 0.0 or self.rng.random() < rate):
                self.counts["dropped"] += 1
                continue
            if targeted and self._active(tick, "corrupt-crc"):
                data = bytearray(msg.data)
                data[7] ^= 0x5A  # the CRC no longer matches
                msg = can.Message(arbitration_id=msg.arbitration_id, data=bytes(data), is_extended_id=False)
                self.counts["corrupted"] += 1
            if targeted and self._active(tick, "delayed-frames"):
                self.queue.append((tick + max(1, int(round(delay_s / self.tick_s))), msg))
                self.counts["delayed"] += 1
                continue
            out.append(msg)
        due = [m for t, m in self.queue if t <= tick]
        self.queue = [(t, m) for t, m in self.queue if t > tick]
        sync = [m for m in out if m.arbitration_id == SYNC]
        out = due + [m for m in out if m.arbitration_id != SYNC] + sync  # SYNC stays last
        self.bits_left = math.inf
        if self._bus_off(tick):
            self.counts["bus_off_dropped"] += sum(1 for m in out if m.arbitration_id != SYNC)
            return [m for m in out if m.arbitration_id == SYNC]
        if self._active(tick, "babbling-node"):
            return self._babble(out)
        return out

    def incoming(self, tick: int, msg: can.Message) -> list[can.Message]:
        if msg.arbitration_id == COMMAND and self._active(tick, "lost-command-link"):
            self.counts["commands_dropped"] += 1
            return []
        if msg.arbitration_id in (COMMAND, STATUS) and self._active(tick, "babbling-node"):
            bits = frame_bits()
            # COMMAND (0x200) wins over STATUS (0x300), which the node sends first: STATUS goes only when the
            # time left holds both
            needed = bits * (2 if msg.arbitration_id == STATUS else 1)
            if needed > self.bits_left:  # the babbler holds the bus: the answer cannot win arbitration
                self.counts["answers_lost_arbitration"] += 1
                return []
            self.bits_left -= bits
        return [msg]

    def release(self, tick: int) -> list[can.Message]:
        return []


def hardware_fault(fault: Fault | None, window: Window | None, tick_s: float) -> HardwareFault | None:
    """The plant-side model (mrseat.analysis.hardware) of a coil, supply or sensor fault (None: no such fault)."""
    if fault is None or fault.kind not in HARDWARE_KINDS:
        return None
    if window is None:
        raise ValueError(f"a {fault.kind} fault needs its window (window_of)")
    return HardwareFault(fault.kind, window.first_tick, window.end_tick, tick_s, short_ohm=fault.r_short_ohm,
                         sag_to=fault.to, sag_ramp_s=fault.ramp_s, drift_signal=fault.signal,
                         drift_offset=fault.offset * fault.reference_N, drift_scale=fault.scale)


def sensor_injector(fault: Fault | None, window: Window | None):
    """inject(k, inputs) for run_loop: stuck sensors, NaN bursts, an out-of-range VEHICLE (None: no fault)."""
    if fault is None or fault.kind not in SENSOR_KINDS:
        return None
    if window is None:
        raise ValueError(f"a {fault.kind} fault needs its window (window_of)")
    held: dict[str, Any] = {}

    def inject(k: int, inputs: core.Inputs) -> core.Inputs:
        if k not in window:
            held[fault.signal] = getattr(inputs, fault.signal)
            return inputs
        if fault.kind == "stuck-sensor":
            return replace(inputs, **{fault.signal: held.get(fault.signal, getattr(inputs, fault.signal))})
        # Inputs converts Python floats to float32 itself (the dicts are Any: its fields are typed float32)
        if fault.kind == "nan-burst":
            nan: dict[str, Any] = {fault.signal: math.nan}
            return replace(inputs, **nan)
        if inputs.fresh & core.FRESH_VEHICLE:  # vehicle-out-of-range
            out_of_range: dict[str, Any] = {"sink_rate_m_s": fault.value}
            return replace(inputs, **out_of_range)
        return inputs

    return inject


@dataclass(frozen=True)
class Expectation:
    """What a fault run must show: these fault bits (all of them), the first within `within_s` of the
    fault's start; no other critical bit; the final mode; whether an end-stop impact is acceptable; with
    driver_off, the H-bridge off (duty 0) from the tick the first expected bit is set to the end. occupant:
    what the occupant gets (shown in the report, beside the measured consequence)."""

    faults: tuple[str, ...] = ()
    within_s: float = math.inf
    final_mode: str | None = None
    end_stop_acceptable: bool = False
    v0_source: str | None = None
    fallback: str = ""
    driver_off: bool = False
    occupant: str = ""

    @staticmethod
    def from_section(section: Section) -> "Expectation":
        section.check_keys(["faults", "within", "final_mode", "end_stop_acceptable", "v0_source", "fallback",
                            "driver_off", "occupant"])
        names = section.raw("faults", [])
        if not isinstance(names, list) or any(n not in FAULT_BITS for n in names):
            raise section.error("faults", f"a list of fault names out of {list(FAULT_BITS)}")
        expect = Expectation(tuple(names),
                           section.quantity("within", "time", 0.0, 10.0) if section.has("within") else math.inf,
                           section.string("final_mode", MODES) if section.has("final_mode") else None,
                           section.boolean("end_stop_acceptable", default=False),
                           (section.string("v0_source", ("none", "vehicle", "free-fall", "onset"))
                            if section.has("v0_source") else None),
                           section.string("fallback", default=""),
                           section.boolean("driver_off", default=False),
                           section.string("occupant", default=""))
        if expect.driver_off and not expect.faults:
            raise section.error("driver_off", "the H-bridge is off from the first expected fault bit: name the faults")
        return expect

    def describe(self) -> str:
        parts = [("faults " + "+".join(self.faults)) if self.faults else "no fault"]
        if self.faults and math.isfinite(self.within_s):
            parts.append(f"within {1e3 * self.within_s:.1f} ms")
        if self.final_mode:
            parts.append(f"ends {self.final_mode}")
        if self.driver_off:
            parts.append("H-bridge off (duty 0) from detection")
        if self.fallback:
            parts.append(self.fallback)
        parts.append("end-stop impact acceptable" if self.end_stop_acceptable else "no end-stop impact")
        return ", ".join(parts)


def first_fault_after_start_s(tick_faults: np.ndarray, bits: int, window: Window | None,
                              tick_s: float) -> float | None:
    """The time from the fault's start to the first tick with any of `bits` set (None: never)."""
    if not bits or window is None:
        return None
    hits = np.nonzero((tick_faults.astype(np.int64) & bits) != 0)[0]
    return float((hits[0] - window.first_tick) * tick_s) if hits.size else None


def judge(expect: Expectation, record: dict[str, Any], tick_faults: np.ndarray, window: Window | None,
          tick_s: float, tick_duty: np.ndarray | None = None) -> tuple[bool, dict[str, Any]]:
    """(met, outcome): the outcome of a run against its expectation. tick_duty: the commanded duty per tick
    (for driver_off, and the outcome's duty after detection)."""
    bits = int(record["fault_codes"])
    wanted = 0
    for name in expect.faults:
        wanted |= FAULT_BITS[name]
    first_after_s = first_fault_after_start_s(tick_faults, wanted, window, tick_s)
    reasons = []
    if (bits & wanted) != wanted:
        reasons.append(f"expected faults {list(expect.faults)}, got {fault_names(bits)}")
    unexpected = bits & ~wanted
    if unexpected:
        reasons.append(f"unexpected faults {fault_names(unexpected)}")
    if wanted and math.isfinite(expect.within_s) and (first_after_s is None or first_after_s > expect.within_s + 1e-12):
        reasons.append(f"first expected fault {first_after_s} s after the start, allowed {expect.within_s} s")
    if expect.final_mode and record["final_mode"] != expect.final_mode:
        reasons.append(f"final mode {record['final_mode']}, expected {expect.final_mode}")
    if record["end_stop_impact"] and not expect.end_stop_acceptable:
        reasons.append("end-stop impact")
    if expect.v0_source and record["v0_source"] != expect.v0_source:
        reasons.append(f"v0 source {record['v0_source']}, expected {expect.v0_source}")
    duty_after = None  # the largest |duty| commanded from the first expected bit on
    if wanted and tick_duty is not None:
        hits = np.nonzero((tick_faults.astype(np.int64) & wanted) != 0)[0]
        if hits.size:
            duty_after = float(np.max(np.abs(np.nan_to_num(tick_duty[hits[0]:], nan=1.0))))
    if expect.driver_off:
        if tick_duty is None:
            raise ValueError("driver_off is judged on the duty per tick (tick_duty)")
        if duty_after is None or duty_after != 0.0:
            reasons.append(f"H-bridge not off after detection (largest |duty| {duty_after})")
    outcome = {"faults": fault_names(bits), "first_fault_after_start_s": first_after_s,
               "final_mode": record["final_mode"], "end_stop_impact": record["end_stop_impact"],
               "stroke_m": record["stroke_m"], "v0_source": record["v0_source"],
               "duty_after_detection_max": duty_after,
               "summary": "as expected" if not reasons else "; ".join(reasons)}
    return not reasons, outcome
