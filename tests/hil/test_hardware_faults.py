"""Hardware faults in the fault campaign (issue 18): the coil, the supply, the sensors and the bus, each run of
config/scenarios/faults.toml in this process with the C node on the virtual bus, against its expectation and
what the fault must show in the ticks; the Wire's arbitration model; the bounds' derivations; bad input."""
from __future__ import annotations

import functools
import math
from pathlib import Path

import can
import numpy as np
import pytest

from mrseat import canmsg
from mrseat.analysis.firmware import impact_tick, prepare, simulate_firmware
from mrseat.analysis.hardware import HardwareFault
from mrseat.analysis.native_loop import NativeLoopError
from mrseat.canmsg import COMMAND, SENSORS, SENSORS_AUX, STATUS, SYNC, frame_bits, load_schedule
from mrseat.config import ConfigError, Section
from mrseat.control import core
from mrseat.control.params import load_metadata
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import build
from mrseat_hil.campaign import compare_with_baseline, load_campaign, run_campaign, run_traced
from mrseat_hil.faults import HARDWARE_KINDS, Fault, Window, Wire, window_of

REPO = Path(__file__).resolve().parents[2]
FAULTS = REPO / "config" / "scenarios" / "faults.toml"
CAMPAIGN = load_campaign(FAULTS)
RUNS = {spec.name: spec for spec in CAMPAIGN.runs}
HARDWARE_RUNS = [name for name, spec in RUNS.items() if spec.fault is not None
                 and spec.fault.kind in HARDWARE_KINDS + ("babbling-node", "bus-off")]
SETTINGS = load_step_settings()
PARAMS = {m.name: float(m.default) for m in load_metadata()}


@functools.lru_cache(maxsize=None)
def run(name: str):
    """(record, trace, window, tick_s) of one run of the fault campaign, C node in this process, virtual bus. Each
    run is deterministic and is made once per process: several tests read the same run (no test changes it)."""
    spec = RUNS[name]
    rec, trace = run_traced(spec, "c", "virtual", None, write_files=False)
    tick_s = 1.0 / PARAMS["CTL_RATE_HZ"]
    window = window_of(spec.fault, trace.impact_tick, tick_s) if spec.fault else None
    return rec, trace, window, tick_s


@pytest.fixture(scope="module")
def baseline():
    return run("baseline")


def test_the_campaign_has_every_hardware_case():
    kinds = {RUNS[n].fault.kind for n in HARDWARE_RUNS}
    assert kinds == set(HARDWARE_KINDS) | {"babbling-node", "bus-off"}
    drifts = {RUNS[n].fault.signal for n in HARDWARE_RUNS if RUNS[n].fault.kind == "sensor-drift"}
    assert drifts == {"load_N", "stroke_m"}


@pytest.mark.parametrize("name", HARDWARE_RUNS)
def test_hardware_case_meets_its_expectation(name):
    rec, trace, _, _ = run(name)
    assert rec["expected_outcome_met"] is True, rec["outcome"]
    assert trace.hardware is not None or RUNS[name].fault.kind in ("babbling-node", "bus-off")


def _first(ticks_faults: np.ndarray, bits: int) -> int:
    hits = np.nonzero((ticks_faults.astype(np.int64) & bits) != 0)[0]
    assert hits.size, f"no tick with {core.fault_names(bits)}"
    return int(hits[0])


@pytest.mark.parametrize("name, bit", [("coil-open", core.FAULT_COIL_OPEN), ("coil-short", core.FAULT_OVERCURRENT)])
def test_open_and_short_coil_switch_the_h_bridge_off(name, bit):
    rec, trace, window, tick_s = run(name)
    ticks = trace.ticks
    first = _first(ticks["faults"], bit)
    assert first >= window.first_tick
    assert np.all(ticks["duty"][first:] == 0.0) and np.all(ticks["current_cmd_A"][first:] == 0.0)
    assert np.all(ticks["duty"][window.first_tick - 20:window.first_tick] != 0.0)  # it was driving before
    assert np.all(trace.plant_ticks["coil_duty"][window.first_tick:] == 0.0)  # the coil gets no voltage
    assert np.all(ticks["mode"][first:] == core.MODE_FAULT)
    current = trace.signals["coil_current_A"][trace.t_s >= trace.tick_t_s[window.first_tick] - 1e-9]
    if name == "coil-open":
        assert np.all(current == 0.0)  # zeroed at the onset, no voltage after it
    else:  # the shorted coil's own current decays with L/R from where it was
        assert current[0] > 0.5 and abs(current[-1]) < 0.01 * current[0]
        assert ticks["coil_current_A"][first] > PARAMS["FS_OC_A"]  # the sense read the bridge current


def test_coil_open_is_not_flagged_on_a_healthy_coil(baseline):
    rec, trace, _, _ = baseline
    assert rec["fault_codes"] == 0 and rec["expected_outcome_met"] is True
    assert np.all(trace.plant_ticks["bus_voltage_V"] == 70.0)  # the nominal supply, sent every tick
    assert np.array_equal(trace.plant_ticks["coil_duty"], trace.ticks["duty"])


def test_supply_sag_flags_supply_and_replans(baseline):
    rec, trace, window, _ = run("supply-sag")
    _, base, _, _ = baseline
    first = _first(trace.ticks["faults"], core.FAULT_SUPPLY)
    assert rec["final_mode"] == "SETTLED" and rec["fault_codes"] == core.FAULT_SUPPLY
    volts = trace.plant_ticks["bus_voltage_V"]
    assert volts[window.first_tick - 1] == 70.0 and volts[-1] == pytest.approx(0.4 * 70.0)
    assert volts[first] < PARAMS["FS_VBUS_LOW"] * 70.0  # flagged on a reading below 85 % of nominal
    # the coil sees the duty on the sagging supply (the clipped duty scaled by V / V_nominal)
    k = first + 5
    assert trace.plant_ticks["coil_duty"][k] == pytest.approx(trace.ticks["duty"][k] * volts[k] / 70.0)
    # 28 V reach 2.3 A, more than the table's 0.87 A: no re-plan, the table's yield command throughout
    yields, table = trace.ticks["yield_cmd_N"], base.ticks["yield_cmd_N"]
    after = slice(first + 1, first + 40)
    assert np.array_equal(yields[:first + 40], table[:first + 40])
    assert np.all(trace.ticks["mode"][after] == core.MODE_STROKING)


def test_deep_sag_replans_and_saturates_the_current_loop(baseline):
    rec, trace, window, _ = run("supply-sag-deep")
    _, base, _, _ = baseline
    first = _first(trace.ticks["faults"], core.FAULT_SUPPLY)
    assert rec["expected_outcome_met"] is True
    # 7 V reach 0.58 A, less than the table's 0.87 A: re-planned on the closed-loop law, a yield command of its own
    yields, table = trace.ticks["yield_cmd_N"], base.ticks["yield_cmd_N"]
    assert np.array_equal(yields[:window.first_tick], table[:window.first_tick])
    assert np.any(yields[first + 1:first + 40] != table[first + 1:first + 40])
    # 7 V over 12 ohm: 0.58 A at full duty; the loop asks for more and saturates at the duty limit
    assert np.max(trace.ticks["duty"][first:]) == pytest.approx(1.0)
    reach_A = 0.1 * 70.0 / 12.0
    assert np.all(trace.ticks["current_cmd_A"][first + 10:] <= reach_A + 1e-3)


@pytest.mark.parametrize("name, signal", [("stroke-sensor-drift-ttc-closed", "stroke_m"),
                                          ("load-cell-drift-oc", "load_N")])
def test_sensor_drift_sets_no_fault_bit_and_reports_its_error(name, signal):
    rec, trace, _, _ = run(name)
    assert rec["fault_codes"] == 0 and rec["final_mode"] == "SETTLED"
    error = rec["sensor_error"]
    other = "load_N" if signal == "stroke_m" else "stroke_m"
    assert error[other] == 0.0
    if signal == "stroke_m":  # a 5 % scale error: 5 % of the largest stroke
        assert error["stroke_m"] == pytest.approx(0.05 * np.max(trace.signals["stroke_m"]), rel=0.02)
    else:  # a zero offset of 3 % of 60 kN
        assert error["load_N"] == pytest.approx(1800.0)


def test_sensor_drift_changes_the_outcome_of_a_scheme_that_reads_it():
    # copies: compare_with_baseline adds "against_baseline" to each record, and the records are shared (run)
    runs = [dict(run(name)[0]) for name in ("baseline-oc", "load-cell-drift-oc", "load-cell-drift-oc-low")]
    compare_with_baseline(CAMPAIGN, runs)
    high, low = runs[1]["against_baseline"], runs[2]["against_baseline"]
    assert high["baseline"] == low["baseline"] == "baseline-oc"
    # reading high, force feedback holds the true load lower: a longer stroke; reading low, a shorter one
    assert high["difference"]["stroke_m"] > 0.01 and low["difference"]["stroke_m"] < -0.01


def aux_steps_between(ticks: int) -> int:
    """Steps after the first SENSORS_AUX (tick 0) that have none by the schedule (every_ticks): what aux_missed
    counts in a run without loss."""
    every = load_schedule().every_ticks["SENSORS_AUX"]
    return sum(1 for k in range(1, ticks) if k % every != 0)


def test_a_run_without_loss_misses_nothing(baseline):
    rec = baseline[0]
    node = rec["controller_node"]
    assert node["sensors_missed"] == 0 and node["rx_lost"] == 0
    assert node["aux_missed"] == aux_steps_between(rec["ticks"])


def test_babbling_node_floods_the_bus_and_the_firmware_keeps_stepping():
    rec, trace, window, tick_s = run("babbling-node")
    node, wire = rec["controller_node"], rec["wire"]
    n_window = int(window.end_tick - window.first_tick)
    bits_per_tick = load_schedule().bitrate_bps * tick_s
    per_tick = int(bits_per_tick // frame_bits())
    assert wire["babbled"] == per_tick * n_window > 0
    assert node["rx_ignored"] == wire["babbled"]  # really on the bus: the node received each one
    assert node["steps"] == rec["ticks"] == len(trace.tick_t_s)  # SYNC went on: a step every tick
    assert wire["lost_arbitration"] == n_window + n_window // 2  # SENSORS every tick, SENSORS_AUX every 2nd
    assert wire["answers_lost_arbitration"] >= n_window  # no COMMAND got through the flood
    # the exact loss: every SENSORS of the window, and the SENSORS_AUX of it on top of the steps between two
    # SENSORS_AUX (it comes every 2nd tick) -- where the 4-bit counters see 40 mod 16 + 20 mod 16 = 12
    assert node["sensors_missed"] == n_window
    assert node["aux_missed"] == aux_steps_between(rec["ticks"]) + n_window // 2
    assert node["rx_lost"] == n_window % 16 + (n_window // 2) % 16 < wire["lost_arbitration"]
    assert rec["frames_lost"] >= wire["lost_arbitration"]
    outcome = rec["outcome"]
    assert outcome["first_fault_after_start_s"] == pytest.approx(PARAMS["FS_STALE_TICKS"] * tick_s)
    assert outcome["bench_saw_first_fault_after_start_s"] >= n_window * tick_s  # STATUS waited for the bus


def test_bus_off_loses_the_plants_frames_through_its_recovery():
    rec, trace, window, tick_s = run("bus-off")
    wire, node = rec["wire"], rec["controller_node"]
    recovery = math.ceil(128 * 11 / (load_schedule().bitrate_bps * tick_s))
    off = int(window.end_tick - window.first_tick) + recovery
    aux = sum(1 for k in range(window.first_tick, window.first_tick + off) if k % 2 == 0)
    assert wire["bus_off_dropped"] == off + aux
    assert node["steps"] == rec["ticks"] and node["rx_lost"] > 0
    # the exact loss, from the wire's own count: SENSORS through the window and the recovery, SENSORS_AUX too
    assert node["sensors_missed"] == off
    assert node["aux_missed"] == aux_steps_between(rec["ticks"]) + wire["bus_off_dropped"] - off
    assert "STALE" in rec["outcome"]["faults"] and rec["final_mode"] == "FAULT"


# ---- the Wire's bus model -----------------------------------------------------------------------------------------

def _frames() -> list[can.Message]:
    return [can.Message(arbitration_id=i, data=canmsg.seal(bytes(8)), is_extended_id=False)
            for i in (SENSORS_AUX, SENSORS, SYNC)]


@pytest.mark.parametrize("share, kept_ids", [(1.0, []), (0.6, [SENSORS]), (0.25, [SENSORS, SENSORS_AUX])])
def test_babbler_takes_its_share_and_the_rest_goes_by_priority(share, kept_ids):
    fault = Fault("babbling-node", share=share, frame_id=0x0C0)
    wire = Wire(fault, Window(0, 10), 5e-4, bitrate_bps=1e6)
    out = wire.outgoing(3, _frames())
    babble = [m for m in out if wire.is_babble(m)]
    assert len(babble) == int(share * 500 // 135)
    assert [m.arbitration_id for m in out if not wire.is_babble(m) and m.arbitration_id != SYNC] == kept_ids
    assert out[-1].arbitration_id == SYNC  # the bench's clock goes last, always
    left = 500 - 135 * (len(babble) + len(kept_ids))
    command = can.Message(arbitration_id=COMMAND, data=bytes(8), is_extended_id=False)
    status = can.Message(arbitration_id=STATUS, data=bytes(8), is_extended_id=False)
    # the node sends STATUS first; it goes only when COMMAND (higher priority) fits after it
    assert bool(wire.incoming(3, status)) == (left >= 2 * 135)
    assert bool(wire.incoming(3, command)) == (left >= 135)
    assert len(wire.outgoing(10, _frames())) == 3  # after the window: nothing babbles, nothing is lost


def test_bus_off_recovery_is_128_by_11_bits():
    wire = Wire(Fault("bus-off"), Window(4, 8), 5e-4, bitrate_bps=1e6)
    assert wire.recovery_ticks == 3  # 1408 bit times at 1 Mbit/s = 2.8 ticks of 0.5 ms
    for tick in range(0, 14):
        out = wire.outgoing(tick, _frames())
        silent = 4 <= tick < 11
        assert [m.arbitration_id for m in out] == ([SYNC] if silent else [SENSORS_AUX, SENSORS, SYNC]), tick
    assert Wire(Fault("bus-off"), Window(0, 1), 5e-4, bitrate_bps=125e3).recovery_ticks == 23  # 11.3 ms at 125 k


# ---- the derivations of the bounds in faults.toml ------------------------------------------------------------------

def test_within_bounds_follow_their_derivations():
    scenario = build("drop-tower", RUNS["baseline"].inputs)
    coil = scenario.system.device.coil
    tau_s = coil.inductance_H / coil.resistance_ohm
    tick_s = 1.0 / PARAMS["CTL_RATE_HZ"]
    aux_s = load_schedule().every_ticks["SENSORS_AUX"] * tick_s
    # open coil: the first reading after the onset, FS_OPEN_READS readings in a row, the drive's rise
    open_s = aux_s + PARAMS["FS_OPEN_READS"] * aux_s + tau_s * math.log(4.0 / 3.0)
    assert RUNS["coil-open"].expect.within_s == pytest.approx(open_s, abs=5e-5)
    assert RUNS["coil-short"].expect.within_s == pytest.approx(aux_s + tick_s)
    for name in ("supply-sag", "supply-sag-deep"):
        fault = RUNS[name].fault
        cross_s = (1.0 - PARAMS["FS_VBUS_LOW"]) / (1.0 - fault.to) * fault.ramp_s
        within = RUNS[name].expect.within_s
        assert cross_s + aux_s + tick_s <= within + 1e-12 < cross_s + aux_s + tick_s + 5e-5, name


def test_coil_open_detection_fits_the_coil_time_constant():
    """A healthy coil passes FS_OPEN_A within tau ln(4/3) when driven at >= 4 FS_OPEN_A, far inside the count: the
    count is of current readings (one per SENSORS_AUX), so the shortest it can last is the count on the fastest
    reading path, one a tick (the board's own ADC when it runs free)."""
    scenario = build("drop-tower", RUNS["baseline"].inputs)
    coil = scenario.system.device.coil
    rise_s = coil.inductance_H / coil.resistance_ohm * math.log(4.0 / 3.0)
    assert rise_s == pytest.approx(2.4e-3, abs=0.05e-3)
    tick_s = 1.0 / PARAMS["CTL_RATE_HZ"]
    aux_s = load_schedule().every_ticks["SENSORS_AUX"] * tick_s
    assert 2.0 * rise_s < PARAMS["FS_OPEN_READS"] * tick_s < PARAMS["FS_OPEN_READS"] * aux_s


# ---- the native loop and bad input ----------------------------------------------------------------------------

def test_native_loop_refuses_a_hardware_fault():
    scenario = build("drop-tower", RUNS["baseline"].inputs)
    fw, params, _ = prepare(scenario, "ttc", SETTINGS)
    tick_s = 1.0 / float(params.ctl_rate_hz)
    fault = HardwareFault("coil-open", impact_tick(fw, tick_s), math.inf, tick_s)
    with pytest.raises(NativeLoopError, match="coil-open.*--impl c"):
        simulate_firmware(scenario, "ttc", "native", SETTINGS, hardware=fault)


@pytest.mark.parametrize("fault, key", [
    ({"kind": "coil-open", "r_short": "1 ohm"}, "r_short"),
    ({"kind": "supply-sag", "ramp": "5 ms"}, "to"),
    ({"kind": "supply-sag", "to": 1.5}, "to"),
    ({"kind": "sensor-drift", "signal": "stroke_m", "offset": 0.02, "reference": "60 kN"}, "offset"),
    ({"kind": "sensor-drift", "signal": "load_N", "offset": 0.02}, "offset"),
    ({"kind": "sensor-drift", "signal": "load_N"}, "scale"),
    ({"kind": "sensor-drift", "signal": "seat_accel_ms2", "scale": 0.1}, "signal"),
    ({"kind": "babbling-node", "frame_id": 0x100}, "frame_id"),
    ({"kind": "babbling-node", "share": 0.0}, "share"),
    ({"kind": "coil-short", "r_short": "0 ohm"}, "r_short"),
])
def test_bad_fault_keys_name_file_and_key(fault, key):
    with pytest.raises(ConfigError) as err:
        Fault.from_section(Section(fault, "faults.toml", "runs[0].fault"))
    assert "faults.toml" in str(err.value) and key in str(err.value)


def test_bad_driver_off_is_refused(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(FAULTS.read_text().replace(
        'expect = { faults = [], final_mode = "SETTLED" }', 'expect = { faults = [], driver_off = true }', 1))
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    assert "driver_off" in str(err.value)


# ---- the report ---------------------------------------------------------------------------------------------------

SMALL = """
[campaign]
name = "hardware"
description = "a baseline, a shorted coil and a drifting stroke sensor"
scenario = "drop-tower"

[defaults]
payload_mass = "240 lb"
drop_height = "60 in"
controller = "ttc"

[[runs]]
name = "baseline"
expect = { faults = [], final_mode = "SETTLED" }

[[runs]]
name = "coil-short"
fault = { kind = "coil-short", start = "10 ms" }
expect = { faults = ["OVERCURRENT", "CURRENT"], within = "1.5 ms", final_mode = "FAULT", driver_off = true, end_stop_acceptable = true, occupant = "the passive stroke" }

[[runs]]
name = "drift"
fault = { kind = "sensor-drift", signal = "stroke_m", scale = 0.05, start = "-2 s" }
expect = { faults = [], final_mode = "SETTLED" }
"""


@pytest.mark.slow
def test_report_shows_detection_safe_state_and_consequence(tmp_path):
    path = tmp_path / "hardware.toml"
    path.write_text(SMALL)
    results = run_campaign(path, "c", "virtual", tmp_path / "out", progress=False)
    head = results["campaign"]
    assert head["errors"] == 0 and head["expected_outcomes_met"] == 3
    by_name = {r["name"]: r for r in results["runs"]}
    short = by_name["coil-short"]["against_baseline"]
    assert short["baseline"] == "baseline" and short["difference"]["stroke_m"] > 0.05  # the passive stroke: longer
    report = (tmp_path / "out" / "report.md").read_text()
    assert "## Faults: detection, safe state, consequence" in report
    assert "H-bridge off (duty 0) from detection" in report and "the passive stroke" in report
    assert "## Sensor drift" in report and "| drift | ttc |" in report


@pytest.mark.slow
@pytest.mark.parametrize("name", ["coil-open", "coil-short", "supply-sag"])
def test_hardware_case_on_the_image_under_qemu(name):
    """The same run on the Cortex-M4 image under QEMU: its expectation met and the C node's outcome, tick for tick
    in what the plant received (duty, current command, mode) and so in the stroke."""
    from mrseat_hil.qemu import qemu_available

    ok, reason = qemu_available()
    if not ok:
        pytest.skip(reason)
    spec = RUNS[name]
    c_rec, c_trace, _, _ = run(name)  # the C node's run, as in test_hardware_case_meets_its_expectation
    q_rec, q_trace = run_traced(spec, "qemu", "virtual", None, write_files=False)
    assert q_rec["expected_outcome_met"] is True, q_rec["outcome"]
    for key in ("duty", "current_cmd_A", "mode"):
        assert np.array_equal(q_trace.ticks[key], c_trace.ticks[key]), key
    assert q_rec["stroke_m"] == c_rec["stroke_m"] and q_rec["fault_codes"] == c_rec["fault_codes"]
