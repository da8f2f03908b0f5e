"""mrseat.control.node.Node.restart against the C node's mrs_node_restart (firmware/port/common/mrs_node.c), back
to back: a re-init for a new parameter set or table keeps COIL_OPEN / OVERCURRENT (the driver's latch) and flags
the port's STORE / RESET on top, clears everything else (a stale link, the counters, the STATUS schedule), and the
two nodes send the same bytes before and after. CNode has no binding of mrs_node_restart: it is called here through
ctypes on CNode's own buffer."""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest

from mrseat import canmsg
from mrseat.control import cimpl, core
from mrseat.control.cnode import CNode
from mrseat.control.lut import Lut
from mrseat.control.node import DRIVER_LATCH, Node
from mrseat.control.params import load_defaults

MS = canmsg.message_set()
VBUS_RAW = 1400  # 70 V at 0.05 V per bit


@pytest.fixture(scope="module")
def library(host_build) -> Path:
    return host_build.build_dir / "host" / "libmrseat.so"


def c_restart(node: CNode, values: dict[str, float], lut: Lut | None, bits: int) -> None:
    """mrs_node_restart(&node, &params, mrs_params_crc(&params), lut, bits) on CNode's node; the new set and table
    are kept on the CNode (the core holds a pointer to the table)."""
    lib = node._lib
    params, table, lut_ptr, crc = cimpl.configured(lib, values, lut, None)
    fn = lib.mrs_node_restart
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint32, ctypes.c_void_p, ctypes.c_uint16]
    fn.restype = None
    fn(node._node, ctypes.byref(params), crc, lut_ptr, bits & 0xFFFF)
    node.params, node.lut, node._lut_ptr, node.params_crc = params, table, lut_ptr, crc


def py_restart(node: Node, values: dict[str, float], lut: Lut | None, bits: int) -> None:
    params = load_defaults().replace(**{k.lower(): v for k, v in values.items()})
    node.restart(params, lut if lut is not None else Lut.from_toml(), bits=bits)


def scaled_table() -> Lut:
    """The generated table at 90 %: a restart with another table (its CRC differs)."""
    gen = Lut.from_toml()
    return Lut.build(gen.v0_min_m_s, gen.v0_step_m_s, gen.mass_min_kg, gen.mass_step_kg,
                     gen.current_A.reshape(gen.n_v, gen.n_m) * np.float32(0.9))


class Pair:
    """The Python node and the C node fed the same frames; every step's frames and the counters compared."""

    def __init__(self, library: Path):
        self.py = Node(load_defaults(), Lut.from_toml())
        self.c = CNode(None, library=library)
        self.counter = dict.fromkeys((canmsg.SYNC, canmsg.SENSORS, canmsg.SENSORS_AUX), 0)

    def send(self, frame_id: int, raw: dict) -> bool:
        name = MS.by_id(frame_id).name
        data = MS[name].pack(raw, self.counter[frame_id])
        self.counter[frame_id] = (self.counter[frame_id] + 1) & 0xF
        due_py, due_c = self.py.receive(frame_id, data), self.c.receive(frame_id, data)
        assert due_py == due_c
        return due_py

    def tick(self, current_raw: int | None = 0, sensors: bool = True, load_raw: int = 1068) -> dict[str, int]:
        """One tick: SENSORS_AUX (current_raw; None: none), SENSORS (load_raw, at rest; sensors False: none),
        SYNC, the step, both nodes' frames and counters compared; the STATUS fields sent ({} when none was due)."""
        if current_raw is not None:
            self.send(canmsg.SENSORS_AUX, {"coil_current_A": current_raw, "status": 0x3F, "bus_voltage_V": VBUS_RAW})
        if sensors:
            self.send(canmsg.SENSORS, {"load_N": load_raw, "stroke_m": 0, "seat_accel_ms2": 196})
        assert self.send(canmsg.SYNC, {"tick": 0})
        frames_py, frames_c = self.py.step(), self.c.step()
        assert frames_py == frames_c
        assert self.py.stats() == self.c.stats()
        status = dict(frames_py).get(canmsg.STATUS)
        return MS["STATUS"].unpack(status) if status is not None else {}

    def restart(self, values: dict[str, float], lut: Lut | None, bits: int) -> None:
        py_restart(self.py, values, lut, bits)
        c_restart(self.c, values, lut, bits)


OC_RAW = 7000  # 7 A at 1 mA per bit: above FS_OC_A (6.5 A), inside the sensor's 8 A


def test_a_restart_keeps_the_driver_latch_and_flags_the_port_bits(library):
    pair = Pair(library)
    for _ in range(5):
        pair.tick()
    assert pair.tick(OC_RAW)["faults"] & core.FAULT_OVERCURRENT  # a short reads high
    for _ in range(12):  # no SENSORS, no SENSORS_AUX: a stale link, latched
        pair.tick(None, sensors=False)
    assert pair.py.core.faults & core.FAULT_STALE and pair.py.core.faults & core.FAULT_OVERCURRENT
    g1 = float(load_defaults().ff_g1) * 0.5
    pair.restart({"FF_G1": g1}, None, core.FAULT_STORE)  # the ground station changed a parameter in FAULT
    assert pair.py.core.faults == core.FAULT_OVERCURRENT | core.FAULT_STORE  # the stale link is the node's: gone
    assert pair.py.stats()["steps"] == pair.c.stats()["steps"] == 0  # otherwise a fresh node
    assert float(pair.py.core.p.ff_g1) == pytest.approx(g1)
    first = pair.tick()
    assert first["faults"] == core.FAULT_OVERCURRENT | core.FAULT_STORE and first["counter"] == 0
    for _ in range(20):  # good readings again: the bridge stays off, the mode FAULT
        pair.tick()
        assert pair.py.duty == np.float32(0.0)
    assert int(pair.py.core.mode) == core.MODE_FAULT
    # an open coil too, then a reload with another table and no port bit: both latches stay
    pair.py.flag_faults(core.FAULT_COIL_OPEN)
    pair.c.flag_faults(core.FAULT_COIL_OPEN)
    table = scaled_table()
    pair.restart({"FF_G1": g1}, table, 0)
    assert pair.py.core.faults == DRIVER_LATCH
    assert pair.tick()["faults"] == DRIVER_LATCH
    # the power-cycle: a plain mrs_node_init (CNode.reset) is a new Python node, and clears them
    pair.c.reset()
    pair.py = Node(load_defaults().replace(ff_g1=g1), table)
    pair.counter = dict.fromkeys(pair.counter, 0)
    assert pair.tick()["faults"] == 0


def test_a_restart_without_a_latch_is_a_fresh_node_with_the_port_bits(library):
    pair = Pair(library)
    for _ in range(30):
        pair.tick()
    pair.restart({}, None, core.FAULT_RESET)
    assert pair.py.core.faults == core.FAULT_RESET
    pair.counter = dict.fromkeys(pair.counter, 0)  # a fresh node has seen no counter yet: no loss either way
    status = pair.tick()
    assert status["faults"] == core.FAULT_RESET and pair.py.stats()["rx_lost"] == 0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_restarts_at_random_ticks_agree_byte_for_byte(library, seed):
    """Random readings (a high current now and then, lost frames, loads past the cell's range), restarts at random
    ticks with random port bits, parameter sets and tables, a latch flagged now and then: the same bytes."""
    rng = np.random.default_rng(seed)
    pair = Pair(library)
    tables = [None, scaled_table()]
    defaults = load_defaults()
    seen = 0
    for k in range(600):
        roll = rng.random()
        current = None if roll < 0.1 else OC_RAW + int(rng.integers(0, 2000)) if roll < 0.13 else \
            int(rng.integers(-200, 2000))
        load = int(rng.integers(-65000, 65000)) if rng.random() < 0.02 else 1068 + int(rng.integers(-5, 5))
        pair.tick(current, sensors=rng.random() > 0.1, load_raw=load)
        if rng.random() < 0.01:
            pair.py.flag_faults(core.FAULT_COIL_OPEN)
            pair.c.flag_faults(core.FAULT_COIL_OPEN)
        if k % 97 == 96 or rng.random() < 0.01:
            before = int(pair.py.core.faults)
            bits = int(rng.choice([0, core.FAULT_STORE, core.FAULT_RESET, core.FAULT_STORE | core.FAULT_RESET]))
            values = {"FF_G1": float(defaults.ff_g1) * float(rng.uniform(0.5, 1.5)), "IMP_HOLD": int(rng.integers(1, 5))}
            pair.restart(values, tables[int(rng.integers(0, 2))], bits)
            assert int(pair.py.core.faults) & ~int(core.FAULT_PARAM | core.FAULT_LUT) == (before & DRIVER_LATCH) | bits
            seen |= before & DRIVER_LATCH
    assert seen & core.FAULT_OVERCURRENT  # the latch was carried through at least one restart
