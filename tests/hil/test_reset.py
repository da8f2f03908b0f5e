"""Controller reset mid-drop (issue 18): the host build restarts its in-process C node from its store after the
dead time measured on the Cortex-M4 under QEMU, and the image itself reboots from QEMU's monitor (system_reset)
and answers again; its boot (reset vector to main loop) is timed in instructions under -icount."""
from __future__ import annotations

import time

import pytest

from mrseat import canmsg
from mrseat.control import core
from mrseat.control.lut import Lut
from mrseat.control.params import load_defaults
from mrseat.physics.scenarios import InputError
from mrseat_hil.campaign import load_campaign, run_one

CPU_HZ = 168e6
TICK_S = 5e-4


@pytest.fixture(scope="module")
def reset_spec():
    campaign = load_campaign("config/scenarios/faults.toml")
    return next(spec for spec in campaign.runs if spec.name == "controller-reset")


def test_controller_reset_in_the_host_build(reset_spec):
    rec = run_one(reset_spec, "c", "virtual", None, write_files=False)
    node = rec["controller_node"]
    dead_ticks = round(reset_spec.fault.duration_s / TICK_S)
    assert node["restarted_at_tick"] - node["reset_at_tick"] == dead_ticks  # silent exactly the dead time
    assert rec["commands_held"] == dead_ticks  # the plant held, then coasted, for every silent tick
    assert rec["fault_codes"] == core.FAULT_RESET
    assert rec["v0_source"] == "onset"  # the impact detected again on the stroking seat
    assert rec["expected_outcome_met"], rec["outcome"]


@pytest.mark.parametrize("impl", ["c", "python"])
def test_restart_from_a_refused_store_flags_store_and_runs_the_defaults(impl):
    """The reader mirror refuses the image (a parameter out of range): the restarted node runs the defaults with
    FAULT_STORE in its first STATUS, as the board does; a good image restarts without it."""
    from mrseat_hil.nodes import restart_from_store

    defaults, lut = load_defaults(), Lut.from_toml()
    ms = canmsg.message_set()

    def first_status(node) -> dict:
        sig = ms["SENSORS"].signals
        sensors = ms["SENSORS"].pack({"load_N": sig["load_N"].fw_raw(1068.0),
                                      "seat_accel_ms2": sig["seat_accel_ms2"].fw_raw(9.81)}, 0)
        node.receive(canmsg.SENSORS, sensors)
        node.receive(canmsg.SYNC, ms["SYNC"].pack({"tick": 0}, 0))
        frames = dict(node.step())
        return ms["STATUS"].unpack(frames[canmsg.STATUS])

    assert first_status(restart_from_store(impl, defaults, lut)())["faults"] & core.FAULT_STORE == 0
    bad = defaults.replace(ff_g1=1e6)  # outside [min, max]: BAD_RANGE FF_G1
    node = restart_from_store(impl, bad, lut)()
    status = first_status(node)
    assert status["faults"] & core.FAULT_STORE and status["mode"] != core.MODE_FAULT  # not critical
    if impl == "python":
        assert node.core.p.ff_g1 == pytest.approx(defaults.ff_g1)  # the defaults, never a part of the image


def test_controller_reset_needs_an_in_process_node(reset_spec):
    with pytest.raises(InputError):
        run_one(reset_spec, "c-process", "udp://127.0.0.1:0", None, write_files=False)


def test_controller_reset_keys_are_checked(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[campaign]\nname = "x"\nscenario = "drop-tower"\n[[runs]]\nname = "r"\ncontroller = "ttc"\n'
                   'fault = { kind = "controller-reset", start = "10 ms" }\n')
    with pytest.raises(Exception, match="dead_time"):
        load_campaign(bad)


# ---- the image under QEMU ----------------------------------------------------------------------------------------

def _qemu_ok() -> tuple[bool, str]:
    from mrseat_hil.qemu import qemu_available

    return qemu_available()


def _first_command(bus, tick: int, wait_s: float) -> dict[int, bytes]:
    import can

    ms = canmsg.message_set()
    bus.send(can.Message(arbitration_id=canmsg.SYNC, data=ms["SYNC"].pack({"tick": tick}, tick & 0xF),
                         is_extended_id=False))
    frames: dict[int, bytes] = {}
    end = time.monotonic() + wait_s
    while canmsg.COMMAND not in frames and time.monotonic() < end:
        msg = bus.recv(timeout=0.2)
        if msg is not None:
            frames[msg.arbitration_id] = bytes(msg.data)
    return frames


@pytest.mark.skipif(not _qemu_ok()[0], reason=_qemu_ok()[1])
def test_image_reboots_from_system_reset_within_the_dead_time(reset_spec, tmp_path):
    """system_reset mid-run: the image boots again from the store sector (the loader's ROM is restored at reset),
    answers a SYNC with STATUS (mode BOOT: a fresh mrs_init) and COMMAND, and its boot from the reset vector to
    the main loop fits the campaign's dead time less one tick (the wait for the next SYNC). QEMU has no RCC
    model: RCC_CSR reads 0, so its reset looks like a power-on and RESET is not set (a watchdog or brown-out reset
    on the board sets it: mrs_board_reset_cause)."""
    from mrseat_hil.qemu import QemuNode

    node = QemuNode(load_defaults(), Lut.from_toml(), tmp_path, icount_shift=0, reboot=True)
    ms = canmsg.message_set()
    try:
        bus = node.open_plant_bus()
        assert canmsg.COMMAND in _first_command(bus, 0, 5.0)
        first = node.read_boot()
        node.monitor("system_reset")
        frames: dict[int, bytes] = {}
        for attempt in range(25):  # the SLCAN channel is closed again after the reset: reopen it as an adapter would
            bus._write(b"C\rS8\rO\r")
            frames = _first_command(bus, 1 + attempt, 0.4)
            if canmsg.COMMAND in frames:
                break
        assert canmsg.COMMAND in frames and canmsg.STATUS in frames, "no COMMAND after the reset"
        again = node.read_boot()
        bus.shutdown()
    finally:
        node.stop()
    status = ms["STATUS"].unpack(frames[canmsg.STATUS])
    assert status["mode"] == core.MODE_BOOT and status["counter"] == 0  # a fresh node: its first STATUS
    assert again["reset_csr"] == 0 and again["boot_faults"] == 0 and again["store_status"] == 0
    # deterministic under -icount: the same boot both times, phase by phase
    for phase in ("clocks", "store", "bxcan", "loop"):
        assert again["counts"][phase] == first["counts"][phase], phase
    counts = again["instructions"]
    assert 0 < counts["clocks"] < counts["store"] < counts["bxcan"] < counts["loop"]
    boot_s = counts["loop"] / CPU_HZ  # one instruction a cycle: the lower bound on the board
    assert boot_s + TICK_S <= reset_spec.fault.duration_s, (boot_s, reset_spec.fault.duration_s)
