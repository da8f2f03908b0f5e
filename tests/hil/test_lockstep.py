"""The loop over CAN reproduces the in-process firmware-mode loop tick for tick (issue 4), for every
controller node and transport that can run here; the C node and its Python mirror agree byte for byte."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from mrseat import canmsg
from mrseat.analysis.firmware import prepare, run_loop
from mrseat.control.impl import make_controller
from mrseat.control.node import Node
from mrseat.physics.scenarios import build
from mrseat.units import INCH, LB
from mrseat_hil.bus import open_bus, vcan_available, with_free_ports
from mrseat_hil.faults import Fault, Wire, window_of
from mrseat_hil.link import PlantLink
from mrseat_hil.nodes import InProcessNode, ProcessNode, bus_arg_for_process, make_node

MAX_AFTER_S = 0.04  # the stroke's first 40 ms: enough to detect, estimate and stroke


@pytest.fixture(scope="module")
def drop(settings):
    scenario = build("drop-tower", {"payload_mass": 340 * LB, "drop_height": 35 * INCH})
    fw, params, lut = prepare(scenario, "ttc", settings)
    return fw, params, lut, 1.0 / float(params.ctl_rate_hz)


@pytest.fixture(scope="module")
def in_process(drop, settings):
    fw, params, lut, tick_s = drop
    return run_loop(fw, make_controller("c", params, lut), settings, tick_s, MAX_AFTER_S)


def assert_same(a, b):
    assert len(a.tick_t_s) == len(b.tick_t_s)
    for key in a.ticks:
        np.testing.assert_array_equal(a.ticks[key], b.ticks[key], err_msg=key)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)


def over_bus(drop, settings, impl, url):
    fw, params, lut, tick_s = drop
    plant = open_bus(url, role="plant")
    node = InProcessNode(make_node(impl, params, lut), open_bus(url, role="firmware"),
                         wait_s=0.0 if url.startswith("virtual") else 0.5)
    try:
        link = PlantLink(plant, tick_s, 0.5, node.service)
        trace = run_loop(fw, link, settings, tick_s, MAX_AFTER_S)
    finally:
        node.close()
        plant.shutdown()
    return trace, link, node


@pytest.mark.parametrize("impl", ["python", "c"])
def test_virtual_bus_reproduces_in_process_run(drop, settings, in_process, impl):
    trace, link, node = over_bus(drop, settings, impl, f"virtual:lockstep-{impl}")
    assert_same(in_process, trace)
    assert link.stats.frames_lost == 0 and link.stats.frames_corrupt == 0
    stats = node.stats()
    assert stats["steps"] == len(trace.tick_t_s) and stats["rx_crc_errors"] == 0 and stats["rx_lost"] == 0
    assert int(trace.ticks["mode"][-1]) == 2  # STROKING 40 ms after the impact


def test_udp_loopback_in_process_reproduces(drop, settings, in_process):
    trace, _, _ = over_bus(drop, settings, "c", with_free_ports("udp://127.0.0.1:0"))
    assert_same(in_process, trace)


def test_firmware_as_separate_process_over_udp_reproduces(drop, settings, in_process, tmp_path):
    """The must-show of issue 4: mrseat-node (the C firmware, host build) in its own process."""
    fw, params, lut, tick_s = drop
    plant_url, node_arg = bus_arg_for_process("udp://127.0.0.1:0")
    plant = open_bus(plant_url, role="plant")
    process = ProcessNode(node_arg, params, lut, tmp_path, ready_timeout_s=10.0)
    try:
        link = PlantLink(plant, tick_s, 1.0, None)
        trace = run_loop(fw, link, settings, tick_s, MAX_AFTER_S)
    finally:
        stats = process.stop()
        plant.shutdown()
    assert_same(in_process, trace)
    assert stats["steps"] == len(trace.tick_t_s) and stats["rx_crc_errors"] == 0
    assert link.stats.frames_lost == 0


def test_socketcan_vcan0(drop, settings, in_process):
    ok, reason = vcan_available("vcan0")
    if not ok:
        pytest.skip(f"socketcan://vcan0 cannot run here: {reason}")
    trace, _, _ = over_bus(drop, settings, "c", "socketcan://vcan0")
    assert_same(in_process, trace)


def test_corrupt_sensors_are_dropped_and_counted(drop, settings):
    """A SENSORS frame with a bad CRC never reaches the core: the node counts it, the ticks go stale."""
    fw, params, lut, tick_s = drop
    fault = Fault(kind="corrupt-crc", message="SENSORS", start_s=-0.1, duration_s=0.004)
    window = window_of(fault, 0, tick_s)
    window.first_tick, window.end_tick = 100, 108
    plant, node_bus = open_bus("virtual:corrupt", role="plant"), open_bus("virtual:corrupt", role="firmware")
    node = InProcessNode(make_node("c", params, lut), node_bus)
    try:
        link = PlantLink(plant, tick_s, 0.1, node.service, Wire(fault, window, tick_s))
        run_loop(fw, link, settings, tick_s, 0.0)
    finally:
        node.close()
        plant.shutdown()
    assert node.stats()["rx_crc_errors"] == 8
    assert link.wire.counts["corrupted"] == 8


# ---------------------------------------------------------------- C node against its Python mirror

FRAME_IDS = st.sampled_from([canmsg.SYNC, canmsg.SENSORS, canmsg.SENSORS_AUX, canmsg.VEHICLE, canmsg.COMMAND, 0x7FF,
                             0x123])


@st.composite
def frames(draw):
    ms = canmsg.message_set()
    frame_id = draw(FRAME_IDS)
    codec = ms.by_id(frame_id)
    kind = draw(st.sampled_from(["good", "good", "good", "bad_crc", "short", "garbage"]))
    if kind == "short":
        return frame_id, draw(st.binary(min_size=0, max_size=7))
    if codec is None or kind == "garbage":
        return frame_id, draw(st.binary(min_size=8, max_size=8))
    raw = {}
    for name, sig in codec.signals.items():
        if name in ("counter", "crc"):
            continue
        raw[name] = draw(st.one_of(st.integers(sig.raw_min, sig.raw_max),
                                   st.sampled_from([sig.raw_min, sig.raw_max, 0])))
    data = bytearray(codec.pack(raw, draw(st.integers(0, 15))))
    if kind == "bad_crc":
        data[7] ^= 0x01
    return frame_id, bytes(data)


@pytest.fixture(scope="module")
def node_pair(drop):
    _, params, lut, _ = drop
    return params, lut


@hsettings(max_examples=60, deadline=None)
@given(sequence=st.lists(frames(), min_size=1, max_size=60))
def test_c_node_matches_python_node_byte_for_byte(node_pair, sequence):
    params, lut = node_pair
    py, c = Node(params, lut), make_node("c", params, lut)
    for frame_id, data in sequence:
        due_py, due_c = py.receive(frame_id, data), c.receive(frame_id, data)
        assert due_py == due_c
        if due_py:
            assert py.step() == c.step()
    assert py.stats() == c.stats()


def test_not_available_codes_decode_to_nan_and_fault(node_pair):
    params, lut = node_pair
    ms = canmsg.message_set()
    for impl in ("python", "c"):
        node = make_node(impl, params, lut)
        load = ms.signal("SENSORS", "load_N")
        node.receive(canmsg.SENSORS, ms["SENSORS"].pack({"load_N": load.raw_of(math.nan), "stroke_m": 0,
                                                          "seat_accel_ms2": 196}, 0))
        assert node.receive(canmsg.SYNC, ms["SYNC"].pack({"tick": 0}, 0))
        status = dict(node.step())[canmsg.STATUS]
        assert ms["STATUS"].unpack(status)["faults"] & 0x0004, impl  # MRS_FAULT_LOAD
