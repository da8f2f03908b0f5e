"""Python mirror of firmware/port/common/mrs_node.c: the CAN side of the firmware.

It takes frames (SYNC, SENSORS, SENSORS_AUX, VEHICLE), checks length, CRC and rolling counter, decodes
them as the generated C codec does (float32; "not available" raw codes -> NaN) into the core's inputs,
and on each step runs the core and writes STATUS (when due: first step, any change, or every 10 ms) and
then COMMAND, the last frame of a step. Same behaviour, bit for bit, as the C (tests/hil). restart() is
mrs_node_restart: the re-init a port makes for a new parameter set or a reload, keeping the driver's latch.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import canmsg
from ..canmsg import COMMAND, SENSORS, SENSORS_AUX, STATUS, SYNC, VEHICLE
from . import core
from .lut import Lut
from .params import Params, load_metadata, params_crc

STATUS_FIELDS = ("mode", "scheme", "v0_source", "faults", "v0_est_m_s", "mass_est_kg")
RX_IDS = (SYNC, SENSORS, SENSORS_AUX, VEHICLE)
STATS = ("rx_frames", "rx_crc_errors", "rx_bad_length", "rx_ignored", "rx_lost", "steps", "tx_command", "tx_status",
         "sensors_missed", "aux_missed")
# MRS_NODE_DRIVER_LATCH: the faults of the hardware (the coil, the H-bridge), not of the parameter set, which a
# re-init must not clear (a new set does not mend a shorted coil; a driver keeps its latch until power-cycle)
DRIVER_LATCH = core.FAULT_COIL_OPEN | core.FAULT_OVERCURRENT


class Node:
    """receive(frame_id, data) -> True when a step is due (a valid SYNC); step() -> [(frame_id, data)]."""

    def __init__(self, params: Params, lut: Lut, config: Path | None = None, crc: int | None = None):
        self.config = config
        self._init(params, lut, crc)

    def _init(self, params: Params, lut: Lut, crc: int | None) -> None:
        """mrs_node_init: the core from the set and table, a fresh node (inputs, counters, STATUS schedule)."""
        config = self.config
        metadata = load_metadata(config)
        self.core = core.init(params, params_crc(params, metadata) if crc is None else crc, lut, metadata)
        self.messages = canmsg.message_set(config)
        self.inputs = core.Inputs(bus_voltage_V=0.0)  # the C node's memset: 0 until the first SENSORS_AUX
        self.fresh = 0
        self.duty = np.float32(0.0)
        self.last_counter: dict[int, int] = {}
        self.counts = dict.fromkeys(STATS, 0)
        self.tx_counter = {COMMAND: 0, STATUS: 0}
        self.last_status: tuple[int, ...] | None = None
        self.last_status_step = 0
        rate = np.float32(params.ctl_rate_hz)
        self.status_period = max(1, int(rate * np.float32(0.01) + np.float32(0.5)))

    def _decode(self, name: str, data: bytes) -> dict[str, np.float32]:
        codec = self.messages[name]
        raw = codec.unpack(data)
        return {key: codec.signals[key].value_f32(value) for key, value in raw.items()}

    def receive(self, frame_id: int, data: bytes) -> bool:
        self.counts["rx_frames"] += 1
        if frame_id > 0x7FF or len(data) != canmsg.FRAME_LENGTH:
            self.counts["rx_bad_length"] += 1
            return False
        if frame_id not in RX_IDS:
            self.counts["rx_ignored"] += 1
            return False
        if not canmsg.crc_ok(data):
            self.counts["rx_crc_errors"] += 1
            return False
        count = canmsg.counter(data)
        if frame_id in self.last_counter:
            self.counts["rx_lost"] += (count - self.last_counter[frame_id] - 1) & 0xF
        self.last_counter[frame_id] = count
        inp = self.inputs
        if frame_id == SENSORS:
            v = self._decode("SENSORS", data)
            inp.load_N, inp.stroke_m, inp.seat_accel_ms2 = v["load_N"], v["stroke_m"], v["seat_accel_ms2"]
            self.fresh |= core.FRESH_SENSORS
        elif frame_id == SENSORS_AUX:
            v = self._decode("SENSORS_AUX", data)
            inp.coil_current_A, inp.bus_voltage_V = v["coil_current_A"], v["bus_voltage_V"]
            self.fresh |= core.FRESH_AUX
        elif frame_id == VEHICLE:
            v = self._decode("VEHICLE", data)
            inp.sink_rate_m_s, inp.vehicle_mass_kg = v["sink_rate_m_s"], v["occupant_mass_kg"]
            inp.vehicle_flags = ((core.VEH_SINK_VALID if v["sink_valid"] else 0)
                                 | (core.VEH_MASS_VALID if v["mass_valid"] else 0))
            self.fresh |= core.FRESH_VEHICLE
        return frame_id == SYNC

    def step(self) -> list[tuple[int, bytes]]:
        self.inputs.fresh = self.fresh
        out = core.step(self.core, self.inputs)
        self.duty = out.duty  # mrs_node_t.duty: what a board's PWM applies
        # the exact loss (the 4-bit counters wrap at 16): a step without the message, once a valid one has come
        if SENSORS in self.last_counter and not self.fresh & core.FRESH_SENSORS:
            self.counts["sensors_missed"] += 1
        if SENSORS_AUX in self.last_counter and not self.fresh & core.FRESH_AUX:
            self.counts["aux_missed"] += 1
        self.fresh = 0
        self.counts["steps"] += 1
        frames = []
        status_sig = self.messages["STATUS"].signals
        status = (int(out.mode), int(out.scheme), int(out.v0_source), int(out.faults),
                  status_sig["v0_est_m_s"].fw_raw(out.v0_est_m_s), status_sig["mass_est_kg"].fw_raw(out.mass_est_kg))
        if (self.last_status is None or status != self.last_status
                or self.counts["steps"] - self.last_status_step >= self.status_period):
            frames.append((STATUS, self.messages["STATUS"].pack(dict(zip(STATUS_FIELDS, status, strict=True)),
                                                                 self._next(STATUS))))
            self.counts["tx_status"] += 1
            self.last_status = status
            self.last_status_step = self.counts["steps"]
        cmd = self.messages["COMMAND"].signals
        raw = {"duty": cmd["duty"].fw_raw(out.duty), "current_cmd_A": cmd["current_cmd_A"].fw_raw(out.current_cmd_A),
               "mode": int(out.mode), "yield_cmd_N": cmd["yield_cmd_N"].fw_raw(out.yield_cmd_N)}
        frames.append((COMMAND, self.messages["COMMAND"].pack(raw, self._next(COMMAND))))
        self.counts["tx_command"] += 1
        return frames

    def flag_faults(self, bits: int) -> None:
        """mrs_flag_faults(&node.core, bits): the port's STORE / RESET bits after init."""
        core.flag_faults(self.core, bits)

    def restart(self, params: Params, lut: Lut, crc: int | None = None, bits: int = 0) -> None:
        """mrs_node_restart: mrs_node_init again with this set and table (crc: the one it is stored with; None:
        its params_crc), keeping the DRIVER_LATCH bits of the node's faults, then mrs_flag_faults of those and
        bits (the port's STORE / RESET) on top. A new node (Node(...)) is the power-cycle that clears them."""
        latched = int(self.core.faults) & DRIVER_LATCH
        self._init(params, lut, crc)
        if latched | int(bits):
            self.flag_faults(latched | int(bits))

    def stats(self) -> dict[str, int]:
        return dict(self.counts)

    def _next(self, frame_id: int) -> int:
        count = self.tx_counter[frame_id]
        self.tx_counter[frame_id] = (count + 1) & 0xF
        return count
