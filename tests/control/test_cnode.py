"""The firmware's CAN side (firmware/port/common/mrs_node.c): the ctypes binding CNode against the core
driven directly (CController), and the host firmware executable mrseat-node (its parameter set and table from a
store image, --store) over UDP on 127.0.0.1 against CNode in-process, tick for tick. Frames are built here with
cantools from config/can/mrseat.dbc and a CRC-8 written out below, independently of the C. Everything builds into
a temporary directory; skips only when make or gcc is missing.
"""
from __future__ import annotations

import json
import math
import os
import select
import signal
import socket
import struct
import subprocess
import time
from pathlib import Path

import cantools
import numpy as np
import pytest

from mrseat.config import REPO_ROOT
from mrseat.control import cimpl, core
from mrseat.control.cnode import CNode
from mrseat.control.lut import Lut
from mrseat.control.params import load_defaults, load_metadata
from mrseat.link import store

F32 = np.float32
DBC = cantools.database.load_file(str(REPO_ROOT / "config" / "can" / "mrseat.dbc"))
SYNC, SENSORS, SENSORS_AUX, VEHICLE, COMMAND, STATUS = 0x080, 0x100, 0x101, 0x110, 0x200, 0x300
WIRE = struct.Struct("<IB3x8s")  # struct can_frame, little-endian
CAN_EFF_FLAG = 0x80000000
STATUS_PERIOD = 20  # ticks at the default 2000 Hz
TIMEOUT_S = 5.0  # bound of every wait on the executable


@pytest.fixture(scope="module")
def build(host_build) -> Path:
    """The run's one host build (tests/conftest.py): library and node executable."""
    assert host_build.node.is_file()
    return host_build.build_dir


@pytest.fixture(scope="module")
def library(build) -> Path:
    return build / "host" / "libmrseat.so"


@pytest.fixture(scope="module")
def node_exe(build) -> Path:
    return build / "host" / "mrseat-node"


# ---------------------------------------------------------------------------------------- frames

def crc8_j1850(data: bytes) -> int:
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def crc_ok(data: bytes) -> bool:
    return len(data) == 8 and data[7] == crc8_j1850(data[:7])


def pack(name: str, raw: dict, counter: int) -> bytes:
    """A sealed frame of raw signal values (unlisted signals 0)."""
    message = DBC.get_message_by_name(name)
    values = {s.name: 0 for s in message.signals}
    values.update(raw, counter=counter & 0xF, crc=0)
    data = bytearray(message.encode(values, scaling=False, strict=False))
    data[7] = crc8_j1850(bytes(data[:7]))
    return bytes(data)


def unpack(name: str, data: bytes) -> dict:
    return DBC.get_message_by_name(name).decode(data, scaling=False, decode_choices=False)


def c_roundf(x: float) -> int:
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def fw_raw(value, lo: float, hi: float, scale: float) -> int:
    """What mrs_node_step sends: NaN -> 0, clamp (lower, then upper), roundf(float32(v) / float32(scale))."""
    v = F32(value)
    if np.isnan(v):
        v = F32(0.0)
    v = max(v, F32(lo))
    v = min(v, F32(hi))
    with np.errstate(all="ignore"):
        return c_roundf(float(F32(v) / F32(scale)))


def decode_f32(raw: int, scale: float) -> np.float32:
    """The generated C decode: (float)raw * scale_f."""
    return F32(raw) * F32(scale)


class Plant:
    """A synthetic drop, as raw SENSORS values: rest, free fall, a stroke at constant rate, rest again.
    The coil current sensor reads back the last commanded current (raw)."""

    def __init__(self):
        self.stroke_raw = 0

    def sensors(self, k: int) -> dict:
        noise = 1 if k % 2 else -1  # a live load cell never reads the same value twice
        if k < 40:
            return {"load_N": 1068 + noise, "stroke_m": 0, "seat_accel_ms2": 196}
        if k < 120:  # free fall: 40 ms
            return {"load_N": 40 + noise, "stroke_m": 0, "seat_accel_ms2": 2}
        if self.stroke_raw < 1600:  # 2 mm per tick = 4 m/s at 2 kHz, to 0.16 m
            self.stroke_raw += 20
            return {"load_N": 9000 + 10 * noise, "stroke_m": self.stroke_raw, "seat_accel_ms2": 1600}
        return {"load_N": 1068 + noise, "stroke_m": self.stroke_raw, "seat_accel_ms2": 196}


VBUS_RAW = 1400  # 70 V at 0.05 V per bit: the nominal supply


def inputs_from(raw: dict, current_raw: int, fresh: int, vbus_raw: int = VBUS_RAW) -> core.Inputs:
    return core.Inputs(load_N=decode_f32(raw["load_N"], 1.0), stroke_m=decode_f32(raw["stroke_m"], 0.0001),
                       seat_accel_ms2=decode_f32(raw["seat_accel_ms2"], 0.05),
                       coil_current_A=decode_f32(current_raw, 0.001), fresh=fresh,
                       bus_voltage_V=F32(np.nan) if vbus_raw == 4095 else decode_f32(vbus_raw, 0.05))


def command_expected(out: core.Outputs) -> dict:
    return {"duty": fw_raw(out.duty, -1.0, 1.0, 0.0001),
            "current_cmd_A": fw_raw(out.current_cmd_A, -10.0, 10.0, 0.001), "mode": int(out.mode),
            "yield_cmd_N": fw_raw(out.yield_cmd_N, 0.0, 131071.0, 1.0)}


def status_expected(out: core.Outputs) -> dict:
    return {"mode": int(out.mode), "scheme": int(out.scheme), "v0_source": int(out.v0_source),
            "faults": int(out.faults), "v0_est_m_s": fw_raw(out.v0_est_m_s, 0.0, 60.0, 0.002),
            "mass_est_kg": fw_raw(out.mass_est_kg, 0.0, 800.0, 0.1)}


def strip(fields: dict) -> dict:
    return {k: v for k, v in fields.items() if k not in ("counter", "crc")}


# ---------------------------------------------------------------------------------------- binding

def test_node_structs_match_the_compiled_layout(library):
    lib = cimpl.load_library(library)
    assert cimpl.layout_mismatches(lib) == []
    layout = cimpl.c_layout(lib)
    assert set(layout["mrs_frame_t"]) - {None} == {"id", "len", "data"}
    assert set(layout["mrs_node_stats_t"]) - {None} == set(cimpl.NODE_STATS)
    assert lib.mrs_node_size() > lib.mrs_state_size()


@pytest.mark.parametrize("scheme", [2, 4])
def test_round_trip_matches_the_core_driven_directly(library, scheme):
    """SENSORS (+ SENSORS_AUX every 2nd tick) + SYNC into CNode: each COMMAND (and STATUS) carries the
    outputs of CController fed the decoded values, through the firmware's encoding."""
    params = {"CTL_SCHEME": scheme, "IMP_HOLD": 2}
    node = CNode(params, library=library)
    ctl = cimpl.CController(params, library=library)
    plant = Plant()
    current_raw = aux_raw = 0
    modes = set()
    last_status, last_status_step = None, 0
    for k in range(400):
        raw = plant.sensors(k)
        fresh = core.FRESH_SENSORS
        if k % 2 == 0:  # the node keeps the last value between frames: so does aux_raw
            aux_raw = current_raw
            frame = pack("SENSORS_AUX", {"coil_current_A": aux_raw, "status": 0x3F, "bus_voltage_V": VBUS_RAW}, k // 2)
            assert node.receive(SENSORS_AUX, frame) is False
            fresh |= core.FRESH_AUX
        assert node.receive(SENSORS, pack("SENSORS", raw, k)) is False
        assert node.receive(SYNC, pack("SYNC", {"tick": k & 0xFFFF}, k)) is True
        frames = node.step()
        out = ctl.step(inputs_from(raw, aux_raw, fresh))
        modes.add(int(out.mode))
        assert frames[-1][0] == COMMAND, k  # COMMAND is the last frame of a step
        for fid, data in frames:
            assert len(data) == 8 and crc_ok(data), (k, fid, data.hex())
        cmd = unpack("COMMAND", frames[-1][1])
        assert cmd["counter"] == k & 0xF
        assert strip(cmd) == command_expected(out), k
        # STATUS on the first step, on any change of its fields, and at least every 10 ms
        status = status_expected(out)
        due = last_status is None or status != last_status or k - last_status_step >= STATUS_PERIOD
        assert len(frames) == (2 if due else 1), k
        if due:
            assert frames[0][0] == STATUS
            assert strip(unpack("STATUS", frames[0][1])) == status, k
            last_status, last_status_step = status, k
        current_raw = cmd["current_cmd_A"]
    assert {core.MODE_ARMED, core.MODE_STROKING} <= modes, modes
    stats = node.stats()
    assert stats["steps"] == stats["tx_command"] == 400
    assert stats["rx_frames"] == 400 * 2 + 200 and stats["rx_lost"] == 0
    assert 400 // STATUS_PERIOD <= stats["tx_status"] < 400


def test_binding_counts_bad_frames_and_faults_on_not_available(library):
    node = CNode(None, library=library)
    good = pack("SENSORS", {"load_N": 1068, "seat_accel_ms2": 196}, 0)
    assert node.receive(SENSORS, good[:7] + bytes([good[7] ^ 1])) is False  # CRC
    assert node.receive(SENSORS, good[:7]) is False  # len 7
    assert node.receive(SENSORS | CAN_EFF_FLAG, good) is False  # an extended id
    assert node.receive(0x7FF, good) is False  # not ours
    assert node.receive(SENSORS, pack("SENSORS", {"load_N": -65536, "seat_accel_ms2": 196}, 3)) is False
    assert node.receive(SENSORS, pack("SENSORS", {"load_N": -65536, "seat_accel_ms2": 196}, 7)) is False
    assert node.receive(SYNC, pack("SYNC", {}, 0)) is True
    frames = node.step(max_out=1)  # STATUS due but deferred
    assert [fid for fid, _ in frames] == [COMMAND]
    assert unpack("COMMAND", frames[0][1])["mode"] == core.MODE_FAULT
    frames = node.step()
    assert [fid for fid, _ in frames] == [STATUS, COMMAND]
    assert unpack("STATUS", frames[0][1])["faults"] & core.FAULT_LOAD
    assert node.stats() == {"rx_frames": 7, "rx_crc_errors": 1, "rx_bad_length": 2, "rx_ignored": 1, "rx_lost": 3,
                            "steps": 2, "tx_command": 2, "tx_status": 1, "sensors_missed": 1, "aux_missed": 0}
    node.reset()
    assert node.stats()["rx_frames"] == 0
    with pytest.raises(ValueError):
        node.receive(-1, good)


# ---------------------------------------------------------------------------------------- executable

def test_missed_steps_count_the_loss_exactly_where_the_counters_wrap(library):
    """A 40-tick outage of SENSORS and SENSORS_AUX: the 4-bit counters see 8 of each (40 mod 16), sensors_missed
    and aux_missed the 40 steps; the Python mirror (mrseat.control.node) counts the same."""
    from mrseat.control.node import Node

    c = CNode(None, library=library)
    py = Node(load_defaults(), Lut.from_toml())
    rest = {"load_N": 1068, "seat_accel_ms2": 196}
    lost = range(20, 60)
    for k in range(80):
        frames = [] if k in lost else [(SENSORS_AUX, pack("SENSORS_AUX", {"coil_current_A": 0, "bus_voltage_V": VBUS_RAW},
                                                          k & 0xF)),
                                       (SENSORS, pack("SENSORS", rest, k & 0xF))]
        for fid, data in frames + [(SYNC, pack("SYNC", {"tick": k}, k & 0xF))]:
            assert c.receive(fid, data) == py.receive(fid, data)
        assert c.step() == py.step(), k
    stats = c.stats()
    assert stats == py.stats()
    assert stats["sensors_missed"] == stats["aux_missed"] == len(lost)
    assert stats["rx_lost"] == 2 * (len(lost) % 16)  # what the counters alone say
    assert stats["steps"] == 80


def write_store(path: Path, values: dict, lut: Lut | None = None) -> Path:
    """The store image (mrseat.link.store) of the defaults with values (upper-case names) and lut (None = the
    generated table): what --store reads."""
    params = load_defaults().replace(**{name.lower(): value for name, value in values.items()})
    return store.write_store_file(path, params, lut if lut is not None else Lut.from_toml())


N_PARAMS = len(load_metadata())
OFF_PARAMS_CRC = store.HEADER_SIZE + 4 * N_PARAMS


def resealed(image: bytes, offset: int, fmt: str, value) -> bytes:
    """image with one little-endian field replaced and the image CRC recomputed: intact, but not as written."""
    data = bytearray(image)
    struct.pack_into("<" + fmt, data, offset, value)
    return store.seal(bytes(data[:-4]))


def scaled_lut(library) -> Lut:
    """A table scaled from the generated one (so a difference shows), CRC recomputed."""
    lib = cimpl.load_library(library)
    gen = lib.mrs_host_lut().contents
    grid = np.array(gen.current_A[: gen.n_v * gen.n_m], dtype=np.float32).reshape(gen.n_v, gen.n_m)
    lut = Lut.build(gen.v0_min_m_s, gen.v0_step_m_s, gen.mass_min_kg, gen.mass_step_kg, grid * F32(0.9))
    assert lut.crc != gen.crc
    return lut


class NodeProcess:
    """mrseat-node on 127.0.0.1: an ephemeral port of its own (reported on stderr), a socket here as its peer."""

    def __init__(self, exe: Path, *args: str):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(TIMEOUT_S)
        peer = self.sock.getsockname()[1]
        self.proc = subprocess.Popen([str(exe), "--bus", f"udp:0:{peer}", *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE)
        self.stderr = b""
        self.port = None
        deadline = time.monotonic() + TIMEOUT_S
        while b"mrseat-node: ready\n" not in self.stderr:
            left = deadline - time.monotonic()
            assert left > 0 and self.proc.poll() is None, f"no ready line: {self.stderr!r}"
            ready, _, _ = select.select([self.proc.stderr], [], [], left)
            if ready:
                chunk = os.read(self.proc.stderr.fileno(), 4096)
                assert chunk, f"stderr closed before ready: {self.stderr!r}"
                self.stderr += chunk
        for line in self.stderr.decode().splitlines():
            if line.startswith("mrseat-node: bound udp 127.0.0.1:"):
                self.port = int(line.rsplit(":", 1)[1])
        assert self.port, self.stderr

    def send(self, frame_id: int, data: bytes) -> None:
        self.sock.sendto(WIRE.pack(frame_id, len(data), data), ("127.0.0.1", self.port))

    def send_raw(self, datagram: bytes) -> None:
        self.sock.sendto(datagram, ("127.0.0.1", self.port))

    def recv(self) -> tuple[int, bytes]:
        datagram = self.sock.recv(2048)  # bounded by the socket timeout
        assert len(datagram) == WIRE.size, datagram
        frame_id, length, data = WIRE.unpack(datagram)
        assert datagram[5:8] == b"\0\0\0"
        return frame_id, data[:length]

    def finish(self) -> tuple[dict, str]:
        """Wait for the exit (bounded), return the JSON line and stderr."""
        out, err = self.proc.communicate(timeout=TIMEOUT_S + 10)
        assert self.proc.returncode == 0, (out, self.stderr + err)
        lines = out.decode().strip().splitlines()
        assert len(lines) == 1, out
        return json.loads(lines[0]), (self.stderr + err).decode()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate(timeout=TIMEOUT_S)
        self.sock.close()


def test_executable_over_udp_matches_cnode_tick_for_tick(node_exe, library, tmp_path):
    lib = cimpl.load_library(library)
    values = cimpl.c_defaults(library)  # every parameter goes through the file
    values.update(CTL_SCHEME=4, IMP_HOLD=2)
    lut = scaled_lut(library)
    store_file = write_store(tmp_path / "store.bin", values, lut)
    ref = CNode(values, lut, library=library)
    assert int(lib.mrs_lut_valid(ref._lut_ptr)) == 1
    node = NodeProcess(node_exe, "--store", str(store_file), "--idle-timeout", "1")
    try:
        plant = Plant()
        current_raw = 0
        extra = 0
        for k in range(200):
            frames_in = []
            if k % 2 == 0:
                frames_in.append((SENSORS_AUX, pack("SENSORS_AUX", {"coil_current_A": current_raw, "bus_voltage_V": VBUS_RAW},
                                                      k // 2)))
            frames_in.append((SENSORS, pack("SENSORS", plant.sensors(k), k)))
            if k in (50, 51):  # every rejection path, on both
                frames_in += [(SENSORS, b"\xff" * 8), (SENSORS, b"\0" * 7), (SENSORS | CAN_EFF_FLAG, frames_in[-1][1]),
                              (0x123, bytes(8))]
                extra += 4
            frames_in.append((SYNC, pack("SYNC", {"tick": k}, k)))
            if k == 60:
                node.send_raw(b"\0" * 10)  # not a struct can_frame: counted in main, never a frame
            for fid, data in frames_in:
                node.send(fid, data)
                ref.receive(fid, data)
            expected = ref.step()
            got = [node.recv() for _ in expected]
            assert got == expected, k
            current_raw = unpack("COMMAND", got[-1][1])["current_cmd_A"]
        assert unpack("COMMAND", got[-1][1])["mode"] in (core.MODE_STROKING, core.MODE_SETTLED)
        node.sock.settimeout(0.2)
        with pytest.raises(socket.timeout):
            node.sock.recv(2048)  # nothing more than CNode sent
        start = time.monotonic()
        stats, err = node.finish()  # idle timeout: 1 s without a frame
        assert 0.5 <= time.monotonic() - start < TIMEOUT_S
        # what the node runs on (issue 18: the store it accepted, the CRCs in force), then the counters
        store = {key: stats.pop(key) for key in ("store", "store_reason", "params_crc", "lut_crc") if key in stats}
        assert store.get("store", "OK") == "OK" and store.get("store_reason", "") == "", store
        assert store.get("params_crc", ref.params_crc) == ref.params_crc, store
        assert stats == {**ref.stats(), "bad_datagrams": 1, "exit": "idle"}, err
        assert stats["steps"] == 200 and stats["rx_crc_errors"] == 2 and stats["rx_bad_length"] == 4
        assert stats["rx_ignored"] == 2 and stats["rx_lost"] == 0
        assert stats["rx_frames"] == 200 * 3 + extra - 100
        assert "outside" not in err and "invalid" not in err  # a valid set and table: no warning
    finally:
        node.close()


def test_max_ticks_signal_and_free_run(node_exe, tmp_path):
    store_file = write_store(tmp_path / "store.bin", {"CTL_SCHEME": 1})
    node = NodeProcess(node_exe, "--store", str(store_file), "--max-ticks", "3")
    try:
        for k in range(3):
            node.send(SYNC, pack("SYNC", {"tick": k}, k))
            while node.recv()[0] != COMMAND:  # the STATUS of this step comes first
                pass
        stats, _ = node.finish()
        assert stats["exit"] == "max-ticks" and stats["steps"] == 3 and stats["tx_command"] == 3
    finally:
        node.close()

    node = NodeProcess(node_exe, "--store", str(store_file))
    try:
        node.proc.send_signal(signal.SIGTERM)
        stats, _ = node.finish()
        assert stats["exit"] == "signal" and stats["steps"] == 0
    finally:
        node.close()

    # free-running at CTL_RATE_HZ: steps without any SYNC (the core faults on stale sensors, as it must)
    node = NodeProcess(node_exe, "--store", str(store_file), "--free-run", "--max-ticks", "100")
    try:
        start = time.monotonic()
        got = []
        while len([f for f in got if f[0] == COMMAND]) < 100:
            got.append(node.recv())
        stats, _ = node.finish()
        assert time.monotonic() - start >= 0.04  # 100 ticks at 2 kHz: 50 ms
        assert stats["exit"] == "max-ticks" and stats["steps"] == 100 and stats["rx_frames"] == 0
        assert [crc_ok(data) for _, data in got] == [True] * len(got)
        assert unpack("COMMAND", got[-1][1])["mode"] == core.MODE_FAULT
    finally:
        node.close()


def run_node(exe: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(exe), "--bus", "udp:0:9", "--idle-timeout", "0.2", *args], capture_output=True,
                          text=True, timeout=TIMEOUT_S, check=False)


def test_bad_store_file_exits_2_naming_file_and_status(node_exe, tmp_path):
    """Whatever mrs_store_load refuses (the board's own decoder) is refused whole, naming the file and the status:
    the node runs on the defaults with STORE (issue 18; tests/hil/test_store_boot.py); a file that is not a store
    image at all (larger than the sector, missing) exits 2."""
    image = store.store_image(load_defaults(), Lut.from_toml())
    ctl_scheme = store.HEADER_SIZE + 4 * [row.name for row in load_metadata()].index("CTL_SCHEME")
    big_table = bytearray(image)
    struct.pack_into("<H", big_table, OFF_PARAMS_CRC + 4, 33)
    path = tmp_path / "bad.bin"
    for body, reason in ((b"", "BAD_SIZE"),
                         (b"MRS2" + image[4:], "BAD_MAGIC"),
                         (image[:-1], "BAD_SIZE"),
                         (image[:40] + bytes([image[40] ^ 1]) + image[41:], "BAD_CRC"),
                         (store.seal(bytes(big_table[:-4])), "BAD_SIZE"),  # n_v 33 > MRS_LUT_MAX_V
                         (resealed(image, 8, "I", store.table_crc() ^ 1), "BAD_TABLE"),
                         (resealed(image, ctl_scheme, "f", 1.5), "BAD_VALUE"),  # a u8 that is not an integer
                         (resealed(image, ctl_scheme + 4, "I", 0x7FC00000), "BAD_VALUE"),  # NaN
                         (image + b"\xff" * (store.SECTOR_SIZE + 1 - len(image)), "larger than the store sector")):
        path.write_bytes(body)
        proc = run_node(node_exe, "--store", str(path))
        assert f"{path}: " in proc.stderr and reason in proc.stderr, (reason, proc.stderr)
        if reason.startswith("larger"):
            assert proc.returncode == 2 and proc.stdout == "", (reason, proc.stderr)
        else:
            assert proc.returncode == 0, (reason, proc.stderr)
            assert json.loads(proc.stdout.splitlines()[-1])["store"] == reason
    proc = run_node(node_exe, "--store", str(tmp_path / "missing.bin"))
    assert proc.returncode == 2 and f"{tmp_path / 'missing.bin'}: cannot open" in proc.stderr
    # the text formats are gone: --params and --lut are unknown options now
    for flag in ("--params", "--lut", "--params-crc"):
        proc = run_node(node_exe, flag, "x")
        assert proc.returncode == 2 and f"unknown option {flag}" in proc.stderr, proc.stderr
    proc = run_node(node_exe)
    assert proc.returncode == 2 and "--bus and --store are required" in proc.stderr


def first_status(node_exe: Path, path: Path) -> tuple[dict, str]:
    """STATUS of the first step of mrseat-node on the store image at path, and its stderr."""
    node = NodeProcess(node_exe, "--store", str(path), "--max-ticks", "1")
    try:
        node.send(SYNC, pack("SYNC", {}, 0))
        frames = [node.recv(), node.recv()]
        stats, err = node.finish()
    finally:
        node.close()
    assert [fid for fid, _ in frames] == [STATUS, COMMAND]
    assert stats["exit"] == "max-ticks"
    return unpack("STATUS", frames[0][1]), err


def test_out_of_range_param_refuses_the_store(node_exe, tmp_path):
    path = write_store(tmp_path / "range.bin", {"CTL_SCHEME": 9})  # the writer does not check ranges
    status, err = first_status(node_exe, path)
    assert f"{path}: store image refused by mrs_store_load: BAD_RANGE CTL_SCHEME" in err
    assert status["faults"] == core.FAULT_STORE and status["mode"] != core.MODE_FAULT


def test_stored_crcs_and_an_erased_store(node_exe, library, tmp_path):
    lut = scaled_lut(library)
    image = write_store(tmp_path / "store.bin", {"CTL_SCHEME": 4}, lut).read_bytes()
    path = tmp_path / "case.bin"
    # the stored params_crc is what the set is checked against: a wrong one faults, as on the board
    stored_crc = struct.unpack_from("<I", image, OFF_PARAMS_CRC)[0]
    for body, faults in ((image, 0), (resealed(image, OFF_PARAMS_CRC, "I", stored_crc ^ 0xDEADBEEF), core.FAULT_STORE)):
        path.write_bytes(body)
        status, _ = first_status(node_exe, path)
        assert status["faults"] & (core.FAULT_PARAM | core.FAULT_LUT | core.FAULT_STORE) == faults
    # a wrong table CRC in an intact image refuses the store: the defaults and the generated table, STORE
    wrong = Lut.build(lut.v0_min_m_s, lut.v0_step_m_s, lut.mass_min_kg, lut.mass_step_kg, lut.grid(), crc=lut.crc ^ 1)
    path = write_store(tmp_path / "lut.bin", {"CTL_SCHEME": 4}, wrong)
    status, err = first_status(node_exe, path)
    assert status["faults"] == core.FAULT_STORE
    assert f"{path}: store image refused by mrs_store_load: BAD_LUT" in err
    # an erased sector: the generated defaults and table, as a fresh board
    path.write_bytes(b"\xff" * 64)
    status, err = first_status(node_exe, path)
    assert f"{path}: erased store image" in err
    assert status["faults"] & (core.FAULT_PARAM | core.FAULT_LUT) == 0
