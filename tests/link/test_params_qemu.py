"""Parameters over MAVLink with the real image under QEMU (issue 5, item 3).

One image boots for the module (QemuNode: the store sector holds a parameter set unlike the defaults) and is
reached on USART2 (QemuNode.mavlink_port) through mrseat.link.mavlink.ParamLink and the `mrseat params` CLI:
the list is every parameter of config/params.toml with the store's values; a valid set is echoed and reads
back; refused sets echo the old value and say why in a STATUSTEXT; a set re-initialises the node (seen on the
SLCAN side); the build id is the ELF's; save is honest about QEMU (no flash controller: the image is kept in
RAM, and a reload reads that copy); `params list --json` and `params diff` against run set-up data work.
Tests share the device and run in file order. Every wait is bounded (5 s at most).
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from inprocess_cli import cli

from mrseat import canmsg
from mrseat.control.lut import Lut
from mrseat.control.params import load_defaults, load_metadata
from mrseat.link.mavlink import ParamLink
from mrseat.link.store import store_image
from mrseat_hil.qemu import QemuNode, qemu_available

ok, reason = qemu_available()
pytestmark = pytest.mark.skipif(not ok, reason=reason)

TIMEOUT_S = 5.0
METADATA = load_metadata()
STORED = load_defaults().replace(ff_g1=0.5, ctl_scheme=3, veh_timeout=250, cur_kp=0.4, est_mass_kg=95.25)


def elf_build_id(path: Path) -> bytes:
    """The descriptor of the .note.gnu.build-id section of a 32-bit little-endian ELF, read with struct."""
    data = path.read_bytes()
    assert data[:4] == b"\x7fELF" and data[4] == 1 and data[5] == 1, f"{path}: not a 32-bit little-endian ELF"
    shoff, = struct.unpack_from("<I", data, 0x20)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", data, 0x2E)
    sections = [struct.unpack_from("<IIIIII", data, shoff + k * shentsize) for k in range(shnum)]
    names_offset = sections[shstrndx][4]

    def name(sh) -> str:
        end = data.index(b"\0", names_offset + sh[0])
        return data[names_offset + sh[0]:end].decode()

    note = next(sh for sh in sections if name(sh) == ".note.gnu.build-id")
    body = data[note[4]:note[4] + note[5]]
    namesz, descsz, kind = struct.unpack_from("<III", body, 0)
    assert kind == 3 and body[12:12 + namesz] == b"GNU\0", "not an NT_GNU_BUILD_ID note"
    start = 12 + ((namesz + 3) & ~3)
    return body[start:start + descsz]


@pytest.fixture(scope="module")
def device(tmp_path_factory):
    node = QemuNode(STORED, Lut.from_toml(), tmp_path_factory.mktemp("qemu-params"),
                    store=store_image(STORED, Lut.from_toml()))
    try:
        yield node
    finally:
        node.stop()


@pytest.fixture
def link(device):
    with ParamLink(f"tcp:127.0.0.1:{device.mavlink_port}", timeout_s=TIMEOUT_S) as opened:
        yield opened


def same(device_value, stored_value) -> bool:
    if isinstance(device_value, int):
        return device_value == stored_value
    return np.float32(device_value) == np.float32(stored_value)




def test_list_is_every_parameter_with_the_stored_values(link):
    values = link.list()
    assert list(values) == [row.name for row in METADATA]
    stored = STORED.as_dict()
    wrong = {k: (v, stored[k.lower()]) for k, v in values.items() if not same(v, stored[k.lower()])}
    assert not wrong
    assert isinstance(values["CTL_SCHEME"], int) and values["CTL_SCHEME"] == 3  # C cast of the u8
    assert isinstance(values["FF_G1"], float)


def test_set_is_echoed_and_reads_back(link):
    assert tuple(link.set("FF_G1", 1.25)) == (True, 1.25, None)
    assert link.get("FF_G1") == 1.25
    assert tuple(link.set("VEH_TIMEOUT", 300)) == (True, 300, None)
    assert link.get("VEH_TIMEOUT") == 300
    assert link.set("VEH_TIMEOUT", 250).accepted  # as stored again: the tests share the device


def test_refused_sets_echo_the_old_value_and_say_why(link):
    assert link.set("FF_G1", 1.25).accepted
    assert tuple(link.set("FF_G1", 90.0)) == (False, 1.25, "FF_G1=90 outside [0, 20]")
    assert tuple(link.set("FF_G1", float("nan"))) == (False, 1.25, "FF_G1=nan not finite")
    assert tuple(link.set("CTL_SCHEME", 2.5)) == (False, 3, "CTL_SCHEME=2.5 not an integer")
    assert tuple(link.set("NO_SUCH_PARAM", 1.0)) == (False, None, "unknown parameter NO_SUCH_PARAM")
    with pytest.raises(KeyError):
        link.get("NO_SUCH_PARAM")
    assert link.get("FF_G1") == 1.25


def test_a_set_reinitialises_the_node(device, link):
    """CTL_SCHEME set over MAVLink is the scheme the node reports on CAN at the next step."""
    import can

    assert link.set("CTL_SCHEME", 2).accepted
    ms = canmsg.message_set()
    bus = device.open_plant_bus()
    try:
        bus.send(can.Message(arbitration_id=canmsg.SYNC, data=ms["SYNC"].pack({"tick": 0}, 0), is_extended_id=False))
        frames = {}
        while canmsg.COMMAND not in frames:
            msg = bus.recv(timeout=TIMEOUT_S)
            assert msg is not None, "no answer from the image"
            frames[msg.arbitration_id] = bytes(msg.data)
    finally:
        bus.shutdown()
    assert ms["STATUS"].unpack(frames[canmsg.STATUS])["scheme"] == 2
    status = link.status()
    assert status["scheme"] == 2 and status["steps"] >= 1
    assert link.set("CTL_SCHEME", 3).accepted


def test_build_id_is_the_elfs(device, link):
    expected = elf_build_id(device.image)
    assert len(expected) == 20
    assert link.build_id() == expected[:8]


def test_save_is_kept_in_ram_under_qemu_and_a_reload_reads_it(link):
    assert link.set("FF_G1", 1.25).accepted
    saved = link.save()
    assert (saved.result, saved.persisted) == ("FAILED", False)
    assert "store kept in RAM: flash not programmable here" in saved.statustext
    assert link.set("FF_G1", 2.0).accepted
    reloaded = link.reload()
    assert reloaded.persisted, reloaded
    assert link.get("FF_G1") == 1.25  # the RAM copy of the save, not the sector QEMU loaded (0.5)


def ff_g1_at_1_25(url: str) -> None:
    """The state the CLI tests start from, set by each of them: pytest-xdist may run them on another worker (another
    QEMU instance) than the tests above, so none may lean on what an earlier test left."""
    proc = cli("set", "FF_G1", "1.25", "--link", url)
    assert proc.returncode == 0, proc.stderr


def test_cli_list_json(device):
    ff_g1_at_1_25(f"tcp:127.0.0.1:{device.mavlink_port}")
    proc = cli("list", "--link", f"tcp:127.0.0.1:{device.mavlink_port}", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert list(out["params"]) == [row.name for row in METADATA]
    assert out["params"]["FF_G1"] == 1.25 and out["params"]["CTL_SCHEME"] == 3
    assert out["params"]["CUR_KP"] == 0.4  # the shortest decimal of the float32


def test_cli_diff_against_run_setup_data(device, tmp_path):
    url = f"tcp:127.0.0.1:{device.mavlink_port}"
    ff_g1_at_1_25(url)
    setup = {"params": {k.upper(): (int(v) if isinstance(v, int) else float(v)) for k, v in STORED.as_dict().items()},
             "lut": {"n_v": 2}}
    path = tmp_path / "can.setup.json"
    path.write_text(json.dumps(setup))
    proc = cli("diff", str(path), "--link", url, "--json")
    assert proc.returncode == 1, proc.stderr
    out = json.loads(proc.stdout)
    assert out["changed"] == {"FF_G1": {"device": 1.25, "file": 0.5}}
    assert out["only_device"] == [] and out["only_file"] == [] and out["same"] is False
    setup["params"]["FF_G1"] = 1.25
    path.write_text(json.dumps(setup))
    proc = cli("diff", str(path), "--link", url)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "no differences" in proc.stdout


def test_cli_refusals_exit_2(device):
    url = f"tcp:127.0.0.1:{device.mavlink_port}"
    ff_g1_at_1_25(url)
    proc = cli("set", "FF_G1", "90", "--link", url)
    assert proc.returncode == 2 and "FF_G1=90 outside [0, 20]" in proc.stderr and "stays 1.25" in proc.stderr
    proc = cli("get", "NO_SUCH_PARAM", "--link", url)
    assert proc.returncode == 2 and "unknown parameter NO_SUCH_PARAM" in proc.stderr
    proc = cli("set", "FF_G1", "1.5", "--link", url, "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["accepted"] is True
