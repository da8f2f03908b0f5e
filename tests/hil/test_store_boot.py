"""A corrupted parameter store at boot (issue 18): the host node (`mrseat-node --store BAD`) and the image under
QEMU refuse the whole store, run on the compiled-in defaults and generated table, flag STORE in STATUS (not
critical: the mode is not FAULT), and say why (stderr and the JSON line; on the image a STATUSTEXT over MAVLink to
the first ground station, MRSEAT_STATUS.faults, and the defaults in the parameter protocol)."""
from __future__ import annotations

import json
import select
import socket
import struct
import subprocess
import time
from pathlib import Path

import pytest

from mrseat import canmsg
from mrseat.control import core
from mrseat.control.lut import Lut
from mrseat.control.params import load_defaults, load_metadata, params_crc
from mrseat.link import store

WIRE = struct.Struct("<IB3x8s")  # struct can_frame, little-endian (mrs_node_main.c)
TIMEOUT_S = 5.0
METADATA = load_metadata()
INDEX = {row.name: k for k, row in enumerate(METADATA)}
STORED = load_defaults().replace(ff_g1=0.5, ctl_scheme=3)  # unlike the defaults: what is in force shows


def _image() -> bytes:
    return store.store_image(STORED, Lut.from_toml())


def _resealed(image: bytes, offset: int, fmt: str, value) -> bytes:
    data = bytearray(image)
    struct.pack_into("<" + fmt, data, offset, value)
    return store.seal(bytes(data[:-4]))


def _lut_with_first_current(current_A: float) -> Lut:
    """The generated table with its first current replaced, and the CRC of the new table (Lut.build): a table
    that fails mrs_lut_valid only by its range (0..6 A) when current_A is out of it."""
    good = Lut.from_toml()
    grid = good.grid().copy()
    grid[0, 0] = current_A
    return Lut.build(good.v0_min_m_s, good.v0_step_m_s, good.mass_min_kg, good.mass_step_kg, grid)


def corruptions() -> dict[str, tuple[bytes, str]]:
    """name -> (image, the reason the node must give)."""
    image = _image()
    n = len(METADATA)
    off_params_crc = store.HEADER_SIZE + 4 * n
    return {
        "bad-crc": (image[:20] + bytes([image[20] ^ 1]) + image[21:], "BAD_CRC"),
        "bad-magic": (b"MRS0" + image[4:], "BAD_MAGIC"),
        "wrong-version": (_resealed(image, 4, "H", store.VERSION + 1), "BAD_VERSION"),
        "table-crc": (_resealed(image, 8, "I", store.table_crc() ^ 1), "BAD_TABLE"),
        "out-of-range": (_resealed(image, store.HEADER_SIZE + 4 * INDEX["FF_G1"], "f", 90.0), "BAD_RANGE FF_G1"),
        "params-crc": (_resealed(image, off_params_crc, "I", params_crc(STORED) ^ 1), "BAD_PARAMS_CRC"),
        "bad-lut": (store.store_image(STORED, _lut_with_first_current(7.0)), "BAD_LUT"),  # 7 A > 6 A, CRC right
    }


def test_bad_lut_case_fails_only_by_its_range():
    """The bad-lut image carries a table whose CRC is right: BAD_LUT comes from the 7 A current alone (the same
    table at 6 A, its CRC recomputed, is accepted)."""
    from mrseat.control.lut import lut_crc, lut_valid

    bad = _lut_with_first_current(7.0)
    assert bad.crc == lut_crc(bad) and not lut_valid(bad)
    loaded = store.load_store_image(corruptions()["bad-lut"][0])
    assert loaded.status == "BAD_LUT"
    edge = _lut_with_first_current(6.0)
    assert lut_valid(edge) and store.load_store_image(store.store_image(STORED, edge)).status == "OK"


@pytest.fixture(scope="module")
def node_exe(host_build) -> Path:
    return host_build.node


def first_step(exe: Path, path: Path) -> tuple[dict, dict, str]:
    """(STATUS of the first step, the node's JSON line, stderr) of mrseat-node on the store file at path."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(TIMEOUT_S)
    proc = subprocess.Popen([str(exe), "--bus", f"udp:0:{sock.getsockname()[1]}", "--store", str(path),
                             "--max-ticks", "1", "--idle-timeout", "5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        err = b""
        deadline = time.monotonic() + TIMEOUT_S
        while b"mrseat-node: ready\n" not in err:
            assert proc.poll() is None and time.monotonic() < deadline, err
            if select.select([proc.stderr], [], [], 0.1)[0]:
                err += proc.stderr.read1(4096)  # type: ignore[union-attr]
        port = int(next(line for line in err.decode().splitlines() if "bound udp" in line).rsplit(":", 1)[1])
        sync = canmsg.message_set()["SYNC"].pack({"tick": 0}, 0)
        sock.sendto(WIRE.pack(canmsg.SYNC, 8, sync), ("127.0.0.1", port))
        frames = {}
        while canmsg.COMMAND not in frames:
            frame_id, length, data = WIRE.unpack(sock.recv(64))
            frames[frame_id] = data[:length]
        out, rest = proc.communicate(timeout=TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        sock.close()
    assert proc.returncode == 0, (err + rest).decode()
    status = canmsg.message_set()["STATUS"].unpack(frames[canmsg.STATUS])
    return status, json.loads(out.decode().splitlines()[-1]), (err + rest).decode()


DEFAULTS_CRC = params_crc(load_defaults())


def test_valid_store_is_in_force(node_exe, tmp_path):
    path = tmp_path / "store.bin"
    path.write_bytes(_image())
    status, result, _ = first_step(node_exe, path)
    assert status["faults"] & core.FAULT_STORE == 0
    assert result["store"] == "OK" and result["params_crc"] == params_crc(STORED) != DEFAULTS_CRC


@pytest.mark.parametrize("what", list(corruptions()))
def test_corrupt_store_is_refused_whole(node_exe, tmp_path, what):
    image, reason = corruptions()[what]
    assert store.load_store_image(image).refused  # the reader mirror agrees
    path = tmp_path / f"{what}.bin"
    path.write_bytes(image)
    status, result, err = first_step(node_exe, path)
    assert status["faults"] == core.FAULT_STORE, core.fault_names(status["faults"])
    assert status["mode"] != core.MODE_FAULT
    assert status["scheme"] == load_defaults().ctl_scheme != STORED.ctl_scheme  # the defaults, not the stored 3
    assert result["store"] == reason.split()[0] and result["store_reason"] == reason
    assert result["params_crc"] == DEFAULTS_CRC and result["lut_crc"] == Lut.from_toml().crc
    assert f"{path}: store image refused by mrs_store_load: {reason}" in err


def test_erased_store_is_a_fresh_board(node_exe, tmp_path):
    path = tmp_path / "erased.bin"
    path.write_bytes(b"\xff" * 256)
    status, result, _ = first_step(node_exe, path)
    assert status["faults"] == 0 and result["store"] == "EMPTY" and result["params_crc"] == DEFAULTS_CRC


# ---- the image under QEMU ----------------------------------------------------------------------------------------

def _qemu_ok() -> tuple[bool, str]:
    from mrseat_hil.qemu import qemu_available

    return qemu_available()


@pytest.mark.skipif(not _qemu_ok()[0], reason=_qemu_ok()[1])
@pytest.mark.parametrize("what", ["bad-crc", "out-of-range"])
def test_image_refuses_a_corrupt_store(tmp_path, what):
    """The image boots on the defaults with STORE (STATUS on CAN, MRSEAT_STATUS), says why in a STATUSTEXT to the
    first ground station, and the parameter protocol shows the defaults."""
    import can

    from mrseat.link.mavlink import ParamLink
    from mrseat_hil.qemu import QemuNode

    image, reason = corruptions()[what]
    node = QemuNode(STORED, Lut.from_toml(), tmp_path, store=image)
    ms = canmsg.message_set()
    try:
        bus = node.open_plant_bus()
        bus.send(can.Message(arbitration_id=canmsg.SYNC, data=ms["SYNC"].pack({"tick": 0}, 0), is_extended_id=False))
        frames: dict[int, bytes] = {}
        while canmsg.COMMAND not in frames:
            msg = bus.recv(timeout=TIMEOUT_S)
            assert msg is not None, "no answer from the image"
            frames[msg.arbitration_id] = bytes(msg.data)
        bus.shutdown()
        with ParamLink(f"tcp:127.0.0.1:{node.mavlink_port}", timeout_s=TIMEOUT_S) as link:
            ff_g1 = link.get("FF_G1")
            scheme = link.get("CTL_SCHEME")
            mav_status = link.status()
            texts = link.statustexts()
    finally:
        node.stop()
    status = ms["STATUS"].unpack(frames[canmsg.STATUS])
    assert status["faults"] == core.FAULT_STORE and status["mode"] != core.MODE_FAULT
    assert mav_status["faults"] & core.FAULT_STORE
    defaults = load_defaults()
    assert abs(ff_g1 - defaults.ff_g1) < 1e-6 and scheme == defaults.ctl_scheme
    assert any(t.startswith(f"store refused: {reason}") for t in texts), texts  # sent once the link was up


@pytest.mark.skipif(not _qemu_ok()[0], reason=_qemu_ok()[1])
def test_image_keeps_store_flagged_when_a_save_only_reaches_ram(tmp_path):
    """QEMU cannot program the flash: a save on a refused store is kept in RAM (COMMAND_ACK FAILED), the sector is
    still the one refused at boot, so STORE stays through the next re-init of the node (a PARAM_SET)."""
    from mrseat.link.mavlink import ParamLink
    from mrseat_hil.qemu import QemuNode

    image, _ = corruptions()["bad-crc"]
    node = QemuNode(STORED, Lut.from_toml(), tmp_path, store=image)
    try:
        with ParamLink(f"tcp:127.0.0.1:{node.mavlink_port}", timeout_s=TIMEOUT_S) as link:
            assert link.status()["faults"] & core.FAULT_STORE
            saved = link.save()
            assert (saved.result, saved.persisted) == ("FAILED", False)
            assert link.set("FF_G1", 1.25).accepted  # the port re-initialises the node with the new set
            assert link.get("FF_G1") == 1.25
            assert link.status()["faults"] & core.FAULT_STORE
    finally:
        node.stop()
