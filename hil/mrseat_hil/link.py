"""The plant node's end of the bus, in lockstep (ARCHITECTURE.md).

Each tick the plant sends SENSORS_AUX and VEHICLE when due, SENSORS, then SYNC; the controller node
steps on SYNC and answers STATUS (when due) and COMMAND. The plant waits for COMMAND (wall-clock
timeout), then integrates the tick with it. A missing or corrupt COMMAND is counted and the last good
one held; after `hold_ticks` without one the H-bridge driver coasts (duty 0): its own fail-safe.

PlantLink.step(inputs) has the shape of a controller (analysis.firmware.run_loop calls it), so the loop
over CAN is the same loop as `mrseat sim --mode firmware` and reproduces it tick for tick.

The usual tick of the image under QEMU over the gdb link (no wire fault, no log or the log deferred to the end
of the run) takes a lean path (PlantLink._step_lean): the tick's SLCAN lines made straight from the packed bytes
and handed to the bus in one call (GdbMailboxBus.exchange), not as python-can Messages through the wire and one
send each. The same bytes reach the image and the same frames are taken back (tests/hil/test_qemu_lean.py).
"""
from __future__ import annotations

import binascii
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import can

from mrseat import canmsg
from mrseat.canmsg import COMMAND, SENSORS, SENSORS_AUX, STATUS, SYNC, VEHICLE
from mrseat.control import core

from .faults import Wire


@dataclass
class LinkStats:
    frames_sent: int = 0  # by the plant, as put on the bus
    frames_received: int = 0
    frames_lost: int = 0  # COMMANDs that did not come (timeout) or were dropped by the wire
    frames_corrupt: int = 0  # received with a bad CRC or length
    frames_ignored: int = 0  # other ids
    frames_late: int = 0  # COMMANDs of an earlier tick, arriving after the plant stopped waiting for them
    commands_held: int = 0  # ticks run on a held command
    wall_s: float = 0.0

    def as_dict(self) -> dict[str, float | int]:
        return dict(self.__dict__)


def lean_packer(codec: canmsg.MessageCodec) -> Callable[[dict[str, int], int], bytes]:
    """codec.pack for the lean tick: its shifts and masks and CRC in straight code, without the copy of every
    signal's value (tests/hil/test_qemu_lean.py: equal to codec.pack over every signal's raw range and beyond).
    A value the shifts do not cover (not an int, out of its field) goes to codec.pack, as does a message
    codec.pack itself does not pack with shifts (no bit layout)."""
    layout = codec._layout  # noqa: SLF001 (the codec's own bit layout, made once in canmsg)
    if layout is None:
        return codec.pack
    fields = tuple((name, start, mask, lo, hi) for name, start, mask, lo, hi, _ in layout
                   if name not in ("counter", "crc"))
    starts = {name: start for name, start, *_ in layout}
    if set(starts) - {name for name, *_ in fields} != {"counter", "crc"} or starts["crc"] != 56:
        return codec.pack
    counter_at = starts["counter"]
    table = canmsg.crc_table()
    slow = codec.pack

    def pack(raw: dict[str, int], count: int) -> bytes:
        word = (count & 0xF) << counter_at
        for name, start, mask, lo, hi in fields:
            v = raw.get(name, 0)  # a signal not given is 0, as codec.pack has it
            if type(v) is not int or not lo <= v <= hi:
                return slow(raw, count)
            word |= (v & mask) << start
        c = table[0xFF ^ (word & 0xFF)]  # crc8_j1850 of bytes 0..6, unrolled
        c = table[c ^ ((word >> 8) & 0xFF)]
        c = table[c ^ ((word >> 16) & 0xFF)]
        c = table[c ^ ((word >> 24) & 0xFF)]
        c = table[c ^ ((word >> 32) & 0xFF)]
        c = table[c ^ ((word >> 40) & 0xFF)]
        c = table[c ^ ((word >> 48) & 0xFF)]
        return (word | ((c ^ 0xFF) << 56)).to_bytes(canmsg.FRAME_LENGTH, "little")

    return pack


@dataclass
class _Status:
    mode: int = 0
    faults: int = 0
    v0_est_m_s: float = 0.0
    v0_source: int = 0
    mass_est_kg: float = 0.0
    scheme: int = 0


@dataclass
class PlantLink:
    """bus: the plant's python-can bus. pump: called after the tick's frames are sent (an in-process
    controller node services its bus there); None for a controller in another process."""

    bus: can.BusABC
    tick_s: float
    timeout_s: float
    pump: Callable[[], None] | None = None
    wire: Wire = field(default_factory=Wire)
    log: can.Listener | None = None
    hold_ticks: int = 10
    config: Path | None = None
    stats: LinkStats = field(default_factory=LinkStats)
    defer_log: bool = False
    lean: bool = True

    def __post_init__(self):
        self.messages = canmsg.message_set(self.config)
        self.tick = 0
        self.tx_counter = {SYNC: 0, SENSORS: 0, SENSORS_AUX: 0, VEHICLE: 0}
        self.status = _Status()
        self.command = {"duty": 0.0, "current_cmd_A": 0.0, "yield_cmd_N": 0.0, "mode": 0}
        self.ticks_without_command = 0
        self.floor_accel_ms2 = 0.0
        self.steps_asked = 0  # intact SYNCs sent: the node's COMMAND counter is (steps_asked - 1) mod 16
        # the codecs of every tick's frames, looked up once (frames_for runs each tick)
        ms = self.messages
        self._aux, self._vehicle, self._sensors, self._sync = (ms["SENSORS_AUX"], ms["VEHICLE"], ms["SENSORS"],
                                                               ms["SYNC"])
        aux, veh, sen = self._aux.signals, self._vehicle.signals, self._sensors.signals
        self._aux_sig = (aux["coil_current_A"], aux["floor_accel_ms2"], aux["bus_voltage_V"])
        self._vehicle_sig = (veh["sink_rate_m_s"], veh["occupant_mass_kg"])
        self._sensors_sig = (sen["load_N"], sen["stroke_m"], sen["seat_accel_ms2"])
        self._deferred: list[tuple[can.Message, int, bool]] = []  # (frame, tick, received) for flush_log
        self._exchange = getattr(self.bus, "exchange", None)  # the bus's one-call tick (qemu_gdb), if it has one
        self._lean_pack = {SENSORS_AUX: lean_packer(self._aux), VEHICLE: lean_packer(self._vehicle),
                           SENSORS: lean_packer(self._sensors), SYNC: lean_packer(self._sync)}

    # -- frames out
    def _message(self, frame_id: int, codec: canmsg.MessageCodec, raw: dict[str, int]) -> can.Message:
        count = self.tx_counter[frame_id]
        self.tx_counter[frame_id] = (count + 1) & 0xF
        return can.Message(arbitration_id=frame_id, data=codec.pack(raw, count), is_extended_id=False)

    def frames_for(self, inputs: core.Inputs) -> list[can.Message]:
        """The tick's frames (SENSORS_AUX and VEHICLE when fresh, SENSORS when fresh, then SYNC): each reading through
        its signal's raw_of, packed with the frame's counter and CRC (the codecs looked up once, in __post_init__)."""
        return [self._message(frame_id, codec, raw) for frame_id, codec, raw in self._raw_frames(inputs)]

    def _raw_frames(self, inputs: core.Inputs) -> list[tuple[int, canmsg.MessageCodec, dict[str, int]]]:
        """(id, codec, raw values) of the tick's frames in frames_for's order, SYNC last: what both paths pack."""
        frames = []
        fresh = inputs.fresh
        if fresh & core.FRESH_AUX:
            current, floor, volts = self._aux_sig
            frames.append((SENSORS_AUX, self._aux, {
                "coil_current_A": current.raw_of(float(inputs.coil_current_A)),
                "floor_accel_ms2": floor.raw_of(self.floor_accel_ms2),
                "bus_voltage_V": volts.raw_of(float(inputs.bus_voltage_V)), "status": 0x3F}))
        if fresh & core.FRESH_VEHICLE:
            flags = inputs.vehicle_flags
            sink, mass = self._vehicle_sig
            frames.append((VEHICLE, self._vehicle, {
                "sink_rate_m_s": sink.raw_of(float(inputs.sink_rate_m_s)),
                "occupant_mass_kg": mass.raw_of(float(inputs.vehicle_mass_kg)), "arm_request": 1,
                "sink_valid": int(bool(flags & core.VEH_SINK_VALID)),
                "mass_valid": int(bool(flags & core.VEH_MASS_VALID))}))
        if fresh & core.FRESH_SENSORS:
            load, stroke, accel = self._sensors_sig
            frames.append((SENSORS, self._sensors, {
                "load_N": load.raw_of(float(inputs.load_N)), "stroke_m": stroke.raw_of(float(inputs.stroke_m)),
                "seat_accel_ms2": accel.raw_of(float(inputs.seat_accel_ms2))}))
        frames.append((SYNC, self._sync, {"tick": self.tick & 0xFFFF}))
        return frames

    def observe(self, floor_accel_ms2: float) -> None:
        """The floor accelerometer's reading for SENSORS_AUX (not used by the controller)."""
        self.floor_accel_ms2 = floor_accel_ms2

    def _stamp(self, msg: can.Message, rx: bool) -> None:
        if self.log is not None:
            if self.defer_log:
                self._deferred.append((msg, self.tick, rx))
                return
            self._log(msg, self.tick, rx)

    def _log(self, msg: can.Message, tick: int, rx: bool) -> None:
        assert self.log is not None
        msg.timestamp = tick * self.tick_s
        msg.is_rx = rx
        msg.channel = 0
        self.log.on_message_received(msg)

    def flush_log(self) -> None:
        """The deferred frames to the log, in the order they came, stamped as at their tick (defer_log)."""
        deferred, self._deferred = self._deferred, []
        if self.log is not None:
            for msg, tick, rx in deferred:
                self._log(msg, tick, rx)

    # -- one tick
    def step(self, inputs: core.Inputs) -> dict[str, float | int]:
        if (self._exchange is not None and self.lean and self.pump is None and self.wire.fault is None
                and not self.wire.queue and (self.log is None or self.defer_log)):
            return self._step_lean(inputs)
        started = time.perf_counter()
        asked = 0
        for sent in self.wire.outgoing(self.tick, self.frames_for(inputs)):
            self.bus.send(sent)
            if not self.wire.is_babble(sent):  # a babbling node's frames are on the bus, not the plant's
                self.stats.frames_sent += 1
            self._stamp(sent, rx=False)
            if sent.arbitration_id == SYNC and canmsg.crc_ok(bytes(sent.data)):
                asked += 1  # a delayed SYNC may go out with this tick's: the node steps for each
        self.steps_asked += asked
        self.expected_counter = (self.steps_asked - 1) & 0xF
        if self.pump is not None:
            self.pump()
        got_command = False
        deadline = time.perf_counter() + (self.timeout_s if asked else 0.0)  # no SYNC, no answer to wait for
        while True:
            remaining = 0.0 if self.pump is not None else max(0.0, deadline - time.perf_counter())
            msg = self.bus.recv(timeout=remaining)
            if msg is None:
                break
            self.stats.frames_received += 1
            self._stamp(msg, rx=True)
            passed = self.wire.incoming(self.tick, msg)
            for kept in passed:
                got_command |= self._take(kept)
            if got_command:
                break
            if not passed and msg.arbitration_id == COMMAND and canmsg.counter(bytes(msg.data)) == self.expected_counter:
                break  # this tick's answer came and the wire lost it: nothing more to wait for
        for kept in self.wire.release(self.tick):
            got_command |= self._take(kept)
        return self._end_tick(got_command, asked, started)

    def _step_lean(self, inputs: core.Inputs) -> dict[str, float | int]:
        """step() for a bus with `exchange`, no wire fault and no log or a deferred one: what the general path does
        then, with less work. Without a fault the wire passes every frame (SYNC last, where _raw_frames has it)
        and takes none back; each frame's SLCAN line is slcan_line's form for a standard 8-byte data frame; the
        SYNC, packed here with its CRC, is intact (one step asked); the answers are taken as the general path
        takes them, up to this tick's COMMAND, the rest left on the bus for the next tick."""
        started = time.perf_counter()
        self.wire.bits_left = math.inf  # as Wire.outgoing leaves it without a fault
        tick = self.tick
        logged = self._deferred if self.log is not None else None
        counters = self.tx_counter
        packers = self._lean_pack
        lines = []
        for frame_id, _, raw in self._raw_frames(inputs):
            count = counters[frame_id]
            counters[frame_id] = (count + 1) & 0xF
            data = packers[frame_id](raw, count)
            lines.append(b"t%03X%d%s\r" % (frame_id, len(data), binascii.hexlify(data).upper()))
            if logged is not None:
                logged.append((can.Message(arbitration_id=frame_id, data=data, is_extended_id=False), tick, False))
        self.stats.frames_sent += len(lines)
        self.steps_asked += 1
        self.expected_counter = (self.steps_asked - 1) & 0xF
        assert self._exchange is not None
        frames = self._exchange(b"".join(lines))  # the round; its frames, in the order the image sent them
        got_command = False
        while frames:
            msg = frames.popleft()
            self.stats.frames_received += 1
            if logged is not None:
                logged.append((msg, tick, True))
            if self._take(msg):
                got_command = True
                break
        return self._end_tick(got_command, 1, started)

    def _end_tick(self, got_command: bool, asked: int, started: float) -> dict[str, float | int]:
        if got_command:
            self.ticks_without_command = 0
        else:
            if asked:  # a COMMAND was due and did not come (a SYNC the wire lost is counted by the wire)
                self.stats.frames_lost += 1
            self.stats.commands_held += 1
            self.ticks_without_command += 1
            if self.ticks_without_command > self.hold_ticks:
                self.command = dict(self.command, duty=0.0)  # the H-bridge's own fail-safe: coast
        self.tick += 1
        self.stats.wall_s += time.perf_counter() - started
        s = self.status
        return {"duty": self.command["duty"], "current_cmd_A": self.command["current_cmd_A"],
                "yield_cmd_N": self.command["yield_cmd_N"], "mode": self.command["mode"], "faults": s.faults,
                "v0_est_m_s": s.v0_est_m_s, "v0_source": s.v0_source, "mass_est_kg": s.mass_est_kg}

    def _take(self, msg: can.Message) -> bool:
        """Use one received frame; True when it is a good COMMAND."""
        data = bytes(msg.data)
        if msg.arbitration_id not in (COMMAND, STATUS):
            self.stats.frames_ignored += 1
            return False
        if msg.dlc != canmsg.FRAME_LENGTH or not canmsg.crc_ok(data):
            self.stats.frames_corrupt += 1
            return False
        if msg.arbitration_id == STATUS:
            codec = self.messages["STATUS"]
            raw = codec.unpack(data)
            before = self.status
            if ((raw["faults"] & core.FAULT_RESET and not before.faults & core.FAULT_RESET)
                    or (raw["mode"] == core.MODE_BOOT and before.mode != core.MODE_BOOT)):
                # the controller restarted (a reset: its first STATUS comes before its first COMMAND): its
                # counters start again, this tick's COMMAND is its first
                self.steps_asked = 1
                self.expected_counter = 0
            self.status = _Status(raw["mode"], raw["faults"], codec.signals["v0_est_m_s"].value_of(raw["v0_est_m_s"]),
                                  raw["v0_source"], codec.signals["mass_est_kg"].value_of(raw["mass_est_kg"]),
                                  raw["scheme"])
            return False
        if canmsg.counter(data) != self.expected_counter:
            self.stats.frames_late += 1  # the answer to an earlier tick: never applied out of turn
            return False
        codec = self.messages["COMMAND"]
        raw = codec.unpack(data)
        sig = codec.signals
        self.command = {"duty": sig["duty"].value_of(raw["duty"]),
                        "current_cmd_A": sig["current_cmd_A"].value_of(raw["current_cmd_A"]),
                        "yield_cmd_N": sig["yield_cmd_N"].value_of(raw["yield_cmd_N"]), "mode": raw["mode"]}
        return True


class StatusTap:
    """The controller's end of the bus (a proxy of its python-can bus): the fault bits of every STATUS the
    controller sends, read before the wire, where a babbling node can keep them off the bus for its whole
    window. faults_per_step: the bits the controller had reported at each of its steps (COMMAND ends a step)."""

    def __init__(self, bus: can.BusABC, config: Path | None = None):
        self.bus = bus
        self.codec = canmsg.message_set(config)["STATUS"]
        self.faults = 0
        self.faults_per_step: list[int] = []

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self.bus.recv(timeout=timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        data = bytes(msg.data)
        if msg.arbitration_id == STATUS and canmsg.crc_ok(data):
            self.faults = int(self.codec.unpack(data)["faults"])
        elif msg.arbitration_id == COMMAND:
            self.faults_per_step.append(self.faults)
        self.bus.send(msg, timeout=timeout)

    def shutdown(self) -> None:
        self.bus.shutdown()


def hold_ticks_for(hold_s: float, tick_s: float) -> int:
    return max(0, int(math.floor(hold_s / tick_s + 1e-9)))
