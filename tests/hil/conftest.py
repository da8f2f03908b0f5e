"""Fixtures of the SIL bench's tests."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def pil_drop(settings):
    """The drop of `mrseat verify pil` (340 lb from 35 in, TTC) set up for the firmware: (fw, params, lut, tick_s)."""
    from mrseat.analysis.firmware import prepare
    from mrseat.physics.scenarios import build
    from mrseat.units import INCH, LB

    scenario = build("drop-tower", {"payload_mass": 340 * LB, "drop_height": 35 * INCH})
    fw, params, lut = prepare(scenario, "ttc", settings)
    return fw, params, lut, 1.0 / float(params.ctl_rate_hz)


@pytest.fixture
def skip_without_guest_ram():
    """skip_without_guest_ram(bus): a kernel that keeps this process out of QEMU's memory (Yama ptrace_scope 2-3, a
    container) is the environment's choice, not a fault of the link: it falls back to the gdbstub's packets
    (tested apart), and a test of the direct way skips, saying why."""
    from mrseat_hil import qemu_gdb

    def check(bus) -> None:
        if bus.ram is None and bus.ram_why.endswith(qemu_gdb.KERNEL_REFUSALS):
            pytest.skip(f"the kernel refuses {bus.ram_why}: the gdbstub's packets are used instead")

    return check
