"""The real Cortex-M4 image under QEMU (netduinoplus2) in the loop over SLCAN: it reproduces the host C
tick for tick, and a corrupt store sector puts it in the FAULT state (issue 5, first part)."""
from __future__ import annotations

import numpy as np
import pytest

from mrseat import canmsg
from mrseat.analysis.firmware import prepare, run_loop
from mrseat.control import core
from mrseat.control.impl import make_controller
from mrseat.link.store import store_image
from mrseat.physics.scenarios import build
from mrseat.units import INCH, LB
from mrseat_hil.link import PlantLink
from mrseat_hil.qemu import QemuNode, qemu_available

ok, reason = qemu_available()
pytestmark = pytest.mark.skipif(not ok, reason=reason)


@pytest.fixture(scope="module")
def drop(settings):
    scenario = build("drop-tower", {"payload_mass": 340 * LB, "drop_height": 35 * INCH})
    fw, params, lut = prepare(scenario, "ttc", settings)
    return fw, params, lut, 1.0 / float(params.ctl_rate_hz)


def test_image_under_qemu_reproduces_the_host_c_tick_for_tick(drop, settings, tmp_path):
    fw, params, lut, tick_s = drop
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


def test_corrupt_store_sector_is_a_param_fault(drop, tmp_path):
    _, params, lut, _ = drop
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
    assert status["faults"] & core.FAULT_PARAM and status["mode"] == core.MODE_FAULT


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
