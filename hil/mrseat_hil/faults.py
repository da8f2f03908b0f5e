"""Fault injection (config/scenarios/faults.toml): what goes wrong, when, and what must follow.

Two places a fault can be put in:
  the wire (Wire)       between the plant node and the bus: lost frames (a rate or a burst), corrupt CRC,
                        delayed frames, a lost command link
  the sensors (inject)  in the plant's readings before they are framed: a stuck load cell or stroke sensor,
                        a burst of not-available readings (NaN), an out-of-range VEHICLE message
Every window is [start, start + duration) from the impact (start may be negative: before it).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import can
import numpy as np

from mrseat.canmsg import COMMAND, SENSORS, SENSORS_AUX, SYNC, VEHICLE
from mrseat.config import Section
from mrseat.control import core

WIRE_KINDS = ("lost-frames", "corrupt-crc", "delayed-frames", "lost-command-link")
SENSOR_KINDS = ("stuck-sensor", "nan-burst", "vehicle-out-of-range")
KINDS = WIRE_KINDS + SENSOR_KINDS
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

    @staticmethod
    def from_section(section: Section) -> "Fault":
        section.check_keys(["kind", "start", "duration", "message", "signal", "rate", "seed", "delay", "sink_rate"])
        kind = section.string("kind", KINDS)
        fault = Fault(kind=kind,
                      start_s=section.quantity("start", "time", -10.0, 10.0, default=0.0),
                      duration_s=(section.quantity("duration", "time", 0.0, 10.0) if section.has("duration")
                                  else math.inf),
                      message=section.string("message", list(MESSAGES), default="SENSORS"),
                      signal=section.string("signal", SIGNALS, default="load_N"),
                      rate=section.number("rate", 0.0, 1.0, default=0.0),
                      seed=section.integer("seed", 0, 2 ** 31 - 1, default=0),
                      delay_s=section.quantity("delay", "time", 0.0, 1.0, default=0.0),
                      value=section.quantity("sink_rate", "velocity", -100.0, 100.0, default=0.0))
        if kind == "delayed-frames" and fault.delay_s <= 0.0:
            raise section.error("delay", "delayed-frames needs a delay > 0")
        if kind == "vehicle-out-of-range" and not section.has("sink_rate"):
            raise section.error("sink_rate", "vehicle-out-of-range needs the sink_rate it sends")
        return fault

    def describe(self) -> str:
        window = f"from {1e3 * self.start_s:+.0f} ms" + ("" if math.isinf(self.duration_s)
                                                          else f" for {1e3 * self.duration_s:.0f} ms")
        what = {"lost-frames": f"{self.message} frames lost" + (f" at a rate of {self.rate:.0%}" if self.rate else ""),
                "corrupt-crc": f"{self.message} frames with a corrupt CRC",
                "delayed-frames": f"{self.message} frames delayed by {1e3 * self.delay_s:.1f} ms",
                "lost-command-link": "COMMAND frames lost",
                "stuck-sensor": f"{self.signal} stuck at its last reading",
                "nan-burst": f"{self.signal} not available (NaN)",
                "vehicle-out-of-range": f"VEHICLE sink rate {self.value:g} m/s"}[self.kind]
        return f"{what} {window} after the impact"


@dataclass
class Window:
    first_tick: int
    end_tick: float  # exclusive (inf: to the end)

    def __contains__(self, tick: int) -> bool:
        return self.first_tick <= tick < self.end_tick


def window_of(fault: Fault, impact_tick: int, tick_s: float) -> Window:
    first = impact_tick + int(round(fault.start_s / tick_s))
    end = math.inf if math.isinf(fault.duration_s) else first + int(round(fault.duration_s / tick_s))
    return Window(max(first, 0), end)


@dataclass
class Wire:
    """The wire between the plant node and the bus; without a fault it passes everything."""

    fault: Fault | None = None
    window: Window | None = None
    tick_s: float = 5e-4
    counts: dict[str, int] = field(default_factory=lambda: {"dropped": 0, "corrupted": 0, "delayed": 0,
                                                             "commands_dropped": 0})

    def __post_init__(self):
        self.rng = np.random.default_rng(self.fault.seed if self.fault else 0)
        self.queue: list[tuple[int, can.Message]] = []

    def _active(self, tick: int, kind: str) -> bool:
        if self.fault is None or self.fault.kind != kind:
            return False
        if self.window is None:
            raise ValueError(f"a {kind} fault needs its window (window_of)")
        return tick in self.window

    def outgoing(self, tick: int, frames: list[can.Message]) -> list[can.Message]:
        f = self.fault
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
        return due + [m for m in out if m.arbitration_id != SYNC] + sync  # SYNC stays last

    def incoming(self, tick: int, msg: can.Message) -> list[can.Message]:
        if msg.arbitration_id == COMMAND and self._active(tick, "lost-command-link"):
            self.counts["commands_dropped"] += 1
            return []
        return [msg]

    def release(self, tick: int) -> list[can.Message]:
        return []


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
    fault's start; no other critical bit; the final mode; whether an end-stop impact is acceptable."""

    faults: tuple[str, ...] = ()
    within_s: float = math.inf
    final_mode: str | None = None
    end_stop_acceptable: bool = False
    v0_source: str | None = None
    fallback: str = ""

    @staticmethod
    def from_section(section: Section) -> "Expectation":
        section.check_keys(["faults", "within", "final_mode", "end_stop_acceptable", "v0_source", "fallback"])
        names = section.raw("faults", [])
        if not isinstance(names, list) or any(n not in FAULT_BITS for n in names):
            raise section.error("faults", f"a list of fault names out of {list(FAULT_BITS)}")
        return Expectation(tuple(names),
                           section.quantity("within", "time", 0.0, 10.0) if section.has("within") else math.inf,
                           section.string("final_mode", MODES) if section.has("final_mode") else None,
                           section.boolean("end_stop_acceptable", default=False),
                           (section.string("v0_source", ("none", "vehicle", "free-fall", "onset"))
                            if section.has("v0_source") else None),
                           section.string("fallback", default=""))

    def describe(self) -> str:
        parts = [("faults " + "+".join(self.faults)) if self.faults else "no fault"]
        if self.faults and math.isfinite(self.within_s):
            parts.append(f"within {1e3 * self.within_s:.1f} ms")
        if self.final_mode:
            parts.append(f"ends {self.final_mode}")
        if self.fallback:
            parts.append(self.fallback)
        parts.append("end-stop impact acceptable" if self.end_stop_acceptable else "no end-stop impact")
        return ", ".join(parts)


def judge(expect: Expectation, record: dict[str, Any], tick_faults: np.ndarray, window: Window | None,
          tick_s: float) -> tuple[bool, dict[str, Any]]:
    """(met, outcome): the outcome of a run against its expectation."""
    bits = int(record["fault_codes"])
    wanted = 0
    for name in expect.faults:
        wanted |= FAULT_BITS[name]
    first_after_s = None
    if wanted and window is not None:
        hits = np.nonzero((tick_faults.astype(np.int64) & wanted) != 0)[0]
        if hits.size:
            first_after_s = float((hits[0] - window.first_tick) * tick_s)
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
    outcome = {"faults": fault_names(bits), "first_fault_after_start_s": first_after_s,
               "final_mode": record["final_mode"], "end_stop_impact": record["end_stop_impact"],
               "stroke_m": record["stroke_m"], "v0_source": record["v0_source"],
               "summary": "as expected" if not reasons else "; ".join(reasons)}
    return not reasons, outcome
