"""The plant's frames (PlantLink.frames_for) and the wire without a fault (faults.Wire.outgoing), against the
general forms they shortcut: the same frames, byte for byte, in the same order."""
from __future__ import annotations

import math

import can
from hypothesis import given, settings, strategies as st

from mrseat import canmsg
from mrseat.canmsg import SENSORS, SENSORS_AUX, SYNC, VEHICLE
from mrseat.control import core
from mrseat_hil.faults import Fault, Wire, window_of
from mrseat_hil.link import PlantLink

MS = canmsg.message_set()


class _NoBus(can.BusABC):
    """frames_for never touches the bus."""

    def __init__(self):
        super().__init__(channel="none")

    def send(self, msg, timeout=None):
        raise AssertionError("not sent in this test")

    def _recv_internal(self, timeout):
        return None, False


def _cantools_frame(name, values, extra, count):
    """A frame as PlantLink built it before its fast path: raw_of's general path, cantools' encode, the CRC."""
    codec = MS[name]
    raw = {key: _general_raw_of(codec.signals[key], value) for key, value in values.items()}
    raw.update(extra)
    full = {n: 0 for n in codec.signals}
    full.update(raw)
    full["counter"], full["crc"] = count & 0xF, 0
    return canmsg.seal(codec.message.encode(full, scaling=False, strict=False))


def _general_raw_of(sig, value):
    lo, hi = sig._finite_range  # noqa: SLF001
    if not math.isfinite(value):
        return sig.not_available if sig.not_available is not None else (
            0 if math.isnan(value) else (hi if value > 0 else lo))
    scaled = float((value - sig.offset) / sig.scale)
    if not math.isfinite(scaled):
        return hi if scaled > 0 else lo
    return min(max(round(scaled), lo), hi)


READING = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32), st.floats(-1e5, 1e5, width=32))


@settings(max_examples=200, deadline=None)
@given(load=READING, stroke=READING, accel=READING, current=READING, volts=READING, sink=READING, mass=READING,
       floor=st.floats(allow_nan=True, allow_infinity=True), fresh=st.integers(0, 7), flags=st.integers(0, 3),
       ticks=st.integers(0, 40))
def test_frames_for_is_the_general_encoding(load, stroke, accel, current, volts, sink, mass, floor, fresh, flags,
                                            ticks):
    link = PlantLink(_NoBus(), 5e-4, 1.0, None)
    counts = {SYNC: 0, SENSORS: 0, SENSORS_AUX: 0, VEHICLE: 0}
    inputs = core.Inputs(load_N=load, stroke_m=stroke, seat_accel_ms2=accel, coil_current_A=current,
                         sink_rate_m_s=sink, vehicle_mass_kg=mass, fresh=fresh, vehicle_flags=flags,
                         bus_voltage_V=volts)
    link.observe(floor)
    for tick in range(ticks + 1):  # the counters roll over
        link.tick = tick * 997  # SYNC's tick field wraps at 16 bits
        got = link.frames_for(inputs)
        want = []
        if fresh & core.FRESH_AUX:
            want.append((SENSORS_AUX, _cantools_frame("SENSORS_AUX", {
                "coil_current_A": float(inputs.coil_current_A), "floor_accel_ms2": floor,
                "bus_voltage_V": float(inputs.bus_voltage_V)}, {"status": 0x3F}, counts[SENSORS_AUX])))
        if fresh & core.FRESH_VEHICLE:
            want.append((VEHICLE, _cantools_frame("VEHICLE", {
                "sink_rate_m_s": float(inputs.sink_rate_m_s), "occupant_mass_kg": float(inputs.vehicle_mass_kg)},
                {"arm_request": 1, "sink_valid": int(bool(flags & core.VEH_SINK_VALID)),
                 "mass_valid": int(bool(flags & core.VEH_MASS_VALID))}, counts[VEHICLE])))
        if fresh & core.FRESH_SENSORS:
            want.append((SENSORS, _cantools_frame("SENSORS", {
                "load_N": float(inputs.load_N), "stroke_m": float(inputs.stroke_m),
                "seat_accel_ms2": float(inputs.seat_accel_ms2)}, {}, counts[SENSORS])))
        want.append((SYNC, _cantools_frame("SYNC", {}, {"tick": link.tick & 0xFFFF}, counts[SYNC])))
        for frame_id, _ in want:
            counts[frame_id] += 1
        assert [(m.arbitration_id, bytes(m.data), m.is_extended_id, m.dlc) for m in got] == \
            [(i, d, False, 8) for i, d in want]


def _general_outgoing(frames):
    """Wire.outgoing's general path with no fault: every frame passes, SYNC moved last, order kept otherwise."""
    return [m for m in frames if m.arbitration_id != SYNC] + [m for m in frames if m.arbitration_id == SYNC]


@given(ids=st.lists(st.sampled_from([SYNC, SENSORS, SENSORS_AUX, VEHICLE, 0x0F0]), max_size=6))
def test_wire_without_a_fault_passes_everything_sync_last(ids):
    frames = [can.Message(arbitration_id=i, data=bytes([k] * 8), is_extended_id=False) for k, i in enumerate(ids)]
    wire = Wire()
    out = wire.outgoing(3, list(frames))
    assert [id(m) for m in out] == [id(m) for m in _general_outgoing(frames)]
    assert wire.bits_left == math.inf and not any(wire.counts.values())


def test_wire_with_a_fault_outside_its_window_takes_the_general_path():
    """A fault not yet active passes everything too, through the general path: the same frames as no fault."""
    fault = Fault(kind="lost-frames", start_s=1.0, duration_s=0.01)
    wire = Wire(fault, window_of(fault, 0, 5e-4))
    frames = [can.Message(arbitration_id=i, data=bytes(8), is_extended_id=False) for i in (SYNC, SENSORS, VEHICLE)]
    assert [m.arbitration_id for m in wire.outgoing(0, frames)] == [SENSORS, VEHICLE, SYNC]
    assert [m.arbitration_id for m in wire.outgoing(2000, frames)] == [VEHICLE, SYNC]  # in it: SENSORS lost
