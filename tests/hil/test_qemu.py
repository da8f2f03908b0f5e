"""The real Cortex-M4 image under QEMU (netduinoplus2) in the loop over SLCAN: it reproduces the host C
tick for tick, and a corrupt store sector is refused: the defaults with STORE (issue 5, first part; issue 18)."""
from __future__ import annotations

import numpy as np
import pytest

from mrseat import canmsg
from mrseat.analysis.firmware import run_loop
from mrseat.control import core
from mrseat.control.impl import make_controller
from mrseat.link.store import store_image
from mrseat_hil.link import PlantLink
from mrseat_hil.qemu import QemuNode, qemu_available

ok, reason = qemu_available()
pytestmark = pytest.mark.skipif(not ok, reason=reason)


def test_image_under_qemu_reproduces_the_host_c_tick_for_tick(pil_drop, settings, tmp_path):
    fw, params, lut, tick_s = pil_drop
    host = run_loop(fw, make_controller("c", params, lut), settings, tick_s, 0.03)
    node = QemuNode(params, lut, tmp_path)
    try:
        bus = node.open_plant_bus()
        link = PlantLink(bus, tick_s, 2.0, None)
        image = run_loop(fw, link, settings, tick_s, 0.03)
        bus.shutdown()
    finally:
        node.stop()
    assert len(image.tick_t_s) == len(host.tick_t_s) > 200
    for key in host.ticks:
        np.testing.assert_array_equal(image.ticks[key], host.ticks[key], err_msg=key)
    assert link.stats.frames_lost == 0 and link.stats.frames_late == 0
    assert int(image.ticks["mode"][-1]) == core.MODE_STROKING


def test_corrupt_store_sector_is_refused_on_defaults(pil_drop, tmp_path):
    """Issue 18: a corrupt sector is refused whole: the defaults, STORE (not critical), never FAULT on PARAM."""
    _, params, lut, _ = pil_drop
    store = bytearray(store_image(params, lut))
    store[20] ^= 0x01  # a parameter value: the image CRC no longer matches
    node = QemuNode(params, lut, tmp_path, store=bytes(store))
    ms = canmsg.message_set()
    try:
        bus = node.open_plant_bus()
        import can

        bus.send(can.Message(arbitration_id=canmsg.SYNC, data=ms["SYNC"].pack({"tick": 0}, 0), is_extended_id=False))
        frames = {}
        while canmsg.COMMAND not in frames:
            msg = bus.recv(timeout=5.0)
            assert msg is not None, "no answer from the image"
            frames[msg.arbitration_id] = bytes(msg.data)
        bus.shutdown()
    finally:
        node.stop()
    status = ms["STATUS"].unpack(frames[canmsg.STATUS])
    assert status["faults"] == core.FAULT_STORE and status["mode"] != core.MODE_FAULT


def test_verify_pil_contract(capsys):
    """`mrseat verify pil --json`: issue 5's contract keys; >= 200 ticks equal to the host C build, a parameter
    round trip and an out-of-range refusal over MAVLink, and at most 3000 instructions a step on the M4."""
    import json

    from mrseat.cli import main

    code = main(["verify", "pil", "--json"])
    report = json.loads(capsys.readouterr().out)
    for key in ("ticks", "max_abs_current_diff_A", "param_roundtrip", "out_of_range_rejected",
                "instructions_per_step_max", "instructions_per_step_median"):
        assert key in report, key
    assert code == 0 and report["pass"]
    assert report["ticks"] >= 200 and report["max_abs_current_diff_A"] == 0.0
    assert report["param_roundtrip"] and report["out_of_range_rejected"]
    assert 0 < report["instructions_per_step_median"] <= report["instructions_per_step_max"] <= 3000


def test_fw_run_checks_the_build_id_over_mavlink(capsys):
    import json

    from mrseat.cli import main

    assert main(["fw", "run", "--target", "stm32f405", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["build_id_matches"] and len(result["build_id"]) == 40
    assert result["status"]["faults"] == 0  # the default set and table from the store sector: no fault


def test_campaign_with_the_image_under_qemu(tmp_path, capsys):
    """`mrseat campaign run FILE --impl qemu`: the record says where the bus went; the log replays on the C node."""
    import json

    from mrseat.cli import main

    campaign = tmp_path / "one.toml"
    campaign.write_text('[campaign]\nname = "one"\ndescription = "one short drop"\nscenario = "drop-tower"\n'
                        '[[runs]]\nname = "ttc"\npayload_mass = "340 lb"\ndrop_height = "35 in"\ncontroller = "ttc"\n'
                        'max_after_impact = "20 ms"\n')
    assert main(["campaign", "run", str(campaign), "--impl", "qemu", "--out", str(tmp_path / "out")]) == 0
    record = json.loads((tmp_path / "out" / "results.json").read_text())["runs"][0]
    assert record["impl"] == "qemu" and record["bus"].startswith("slcan+tcp://127.0.0.1:")
    assert record["frames_lost"] == 0 and record["final_mode"] == "STROKING"
    capsys.readouterr()
    assert main(["campaign", "replay", str(tmp_path / "out" / "ttc" / "can.blf"), "--impl", "c", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["first_mismatch"] is None


# ---- the board's own peripherals under QEMU: PWM, tick timer, ADC, bxCAN -----------------------------------------

TIM3_ARR, TIM3_CCR1 = 0x4000042C, 0x40000434
QEMU_TIMER_HZ, PWM_HZ = 48_000_000, 20_000  # QEMU's stm32f2xx_timer clock; port/stm32f405/mrs_timers.h
STEP_ON_SYNC, STEP_ON_TICK = 1, 2  # main.c step_source_t
BXCAN_NO_INIT_ACK = 2  # mrs_bxcan_status_t


def test_lockstep_drives_the_pwm_and_latches_sync(pil_drop, settings, tmp_path):
    """After a lockstep drop the H-bridge timer holds the last COMMAND's duty (TIM3 read back through the QEMU
    monitor), the image says SYNC drives its steps, and bxCAN reported no controller (QEMU has none)."""
    from mrseat_hil.qemu import image_path, symbol_address

    fw, params, lut, tick_s = pil_drop
    node = QemuNode(params, lut, tmp_path, icount_shift=0)
    try:
        bus = node.open_plant_bus()
        trace = run_loop(fw, PlantLink(bus, tick_s, 2.0, None), settings, tick_s, 0.02)
        bus.shutdown()
        arr, _, ccr1, ccr2 = node.read_memory(TIM3_ARR, 4)
        image = image_path()
        source = node.read_memory(symbol_address(image, "mrs_step_source"), 1)[0]
        bxcan = node.read_memory(symbol_address(image, "mrs_bxcan_status"), 1)[0]
    finally:
        node.stop()
    assert arr == QEMU_TIMER_HZ // PWM_HZ - 1
    duty = float(trace.ticks["duty"][-1])  # as COMMAND carried it (resolution below one count)
    expected = round(abs(duty) * (arr + 1))
    assert duty != 0.0
    assert abs((ccr1 if duty > 0 else ccr2) - expected) <= 1 and (ccr2 if duty > 0 else ccr1) == 0
    assert source == STEP_ON_SYNC
    assert bxcan == BXCAN_NO_INIT_ACK


def test_without_sync_the_tick_timer_steps_the_image(pil_drop, tmp_path):
    """A seat's bus has SENSORS but no SYNC: after 200 SENSORS frames the image steps on its own TIM2 tick,
    reads its coil current and bus voltage from its ADC (which never converts under QEMU: NaN) and so reports
    FAULT_CURRENT in FAULT mode, holding the fallback current open loop: a defined safe state; SUPPLY says the bus
    voltage is not measured (CUR_VBUS_V is assumed in the feedforward)."""
    import can

    _, params, lut, _ = pil_drop
    ms = canmsg.message_set()
    sensors = ms["SENSORS"]
    raw = {"load_N": sensors.signals["load_N"].raw_of(500.0), "stroke_m": sensors.signals["stroke_m"].raw_of(0.0),
           "seat_accel_ms2": sensors.signals["seat_accel_ms2"].raw_of(9.81)}
    node = QemuNode(params, lut, tmp_path)
    commands, statuses = [], []
    try:
        bus = node.open_plant_bus()
        for k in range(220):
            bus.send(can.Message(arbitration_id=canmsg.SENSORS, data=sensors.pack(raw, k & 0xF),
                                 is_extended_id=False))
        deadline = 20.0
        import time

        end = time.monotonic() + deadline
        while len(commands) < 20 and time.monotonic() < end:
            msg = bus.recv(timeout=1.0)
            if msg is None:
                continue
            if msg.arbitration_id == canmsg.COMMAND:
                commands.append(ms["COMMAND"].unpack(bytes(msg.data)))
            elif msg.arbitration_id == canmsg.STATUS:
                statuses.append(ms["STATUS"].unpack(bytes(msg.data)))
        bus.shutdown()
    finally:
        node.stop()
    assert len(commands) >= 20, "the image did not step without SYNC"
    assert statuses and statuses[-1]["faults"] & core.FAULT_CURRENT and statuses[-1]["faults"] & core.FAULT_SUPPLY
    assert not statuses[-1]["faults"] & (core.FAULT_COIL_OPEN | core.FAULT_OVERCURRENT)  # no reading: no verdict
    assert statuses[-1]["mode"] == core.MODE_FAULT
    # the fault fallback: FS_FALLBACK_A held open loop (duty = R I / V_bus) since the current cannot be measured
    signals = ms["COMMAND"].signals
    fallback = float(params.fs_fallback_a)
    duty = float(params.cur_r_ohm) * fallback / float(params.cur_vbus_v)
    for command in commands[-5:]:
        assert command["current_cmd_A"] == signals["current_cmd_A"].fw_raw(fallback)
        assert abs(command["duty"] - signals["duty"].fw_raw(duty)) <= 1
