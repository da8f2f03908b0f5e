"""STORE after a reload (firmware/port/stm32f405/main.c load_store), on the image under QEMU, whose flash cannot be
programmed: a save on a refused store is kept in RAM and a reload reads that RAM copy back. The sector is still the
one refused at boot (the next boot refuses it again), so STORE stays, as it does after the save itself; a reload
of an image the sector holds (a good store) is accepted without STORE."""
from __future__ import annotations

import pytest

from mrseat.control import core
from mrseat.control.lut import Lut
from mrseat.control.params import load_defaults
from mrseat.link import store

TIMEOUT_S = 20.0  # a bound on each wait for the image, not a speed assertion
STORED = load_defaults().replace(ff_g1=0.5, ctl_scheme=3)  # unlike the defaults: what is in force shows


def _qemu_ok() -> tuple[bool, str]:
    from mrseat_hil.qemu import qemu_available

    return qemu_available()


def bad_crc_image() -> bytes:
    """The store image of STORED with its image CRC broken: refused whole at boot (BAD_CRC)."""
    image = bytearray(store.store_image(STORED, Lut.from_toml()))
    image[-1] ^= 0xFF
    assert store.load_store_image(bytes(image)).refused
    return bytes(image)


pytestmark = pytest.mark.skipif(not _qemu_ok()[0], reason=_qemu_ok()[1])


def test_a_reload_of_the_ram_copy_keeps_store(tmp_path):
    from mrseat.link.mavlink import ParamLink
    from mrseat_hil.qemu import QemuNode

    defaults = load_defaults()
    node = QemuNode(STORED, Lut.from_toml(), tmp_path, store=bad_crc_image())
    try:
        with ParamLink(f"tcp:127.0.0.1:{node.mavlink_port}", timeout_s=TIMEOUT_S) as link:
            assert link.status()["faults"] & core.FAULT_STORE
            assert abs(link.get("FF_G1") - defaults.ff_g1) < 1e-6  # the defaults run
            assert link.set("FF_G1", 1.25).accepted
            saved = link.save()
            assert (saved.result, saved.persisted) == ("FAILED", False)  # kept in RAM: QEMU has no flash to program
            assert link.set("FF_G1", 2.0).accepted
            reloaded = link.reload()
            assert reloaded.persisted, reloaded  # accepted
            assert link.get("FF_G1") == 1.25  # the RAM copy of the save is in force
            assert link.status()["faults"] & core.FAULT_STORE  # the sector is still the refused one
            assert link.set("FF_G1", 1.5).accepted  # and through the next re-init of the node
            assert link.status()["faults"] & core.FAULT_STORE
    finally:
        node.stop()


def test_a_reload_of_a_good_sector_has_no_store(tmp_path):
    from mrseat.link.mavlink import ParamLink
    from mrseat_hil.qemu import QemuNode

    node = QemuNode(STORED, Lut.from_toml(), tmp_path)
    try:
        with ParamLink(f"tcp:127.0.0.1:{node.mavlink_port}", timeout_s=TIMEOUT_S) as link:
            assert link.set("FF_G1", 2.0).accepted
            reloaded = link.reload()
            assert reloaded.persisted, reloaded
            assert link.get("FF_G1") == 0.5  # the sector's set again
            assert link.status()["faults"] & core.FAULT_STORE == 0
    finally:
        node.stop()
