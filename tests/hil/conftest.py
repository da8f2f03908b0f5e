"""Fixtures of the SIL bench's tests."""
from __future__ import annotations

import pytest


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
