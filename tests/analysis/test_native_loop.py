"""`--impl native` (analysis/native_loop: plant, CAN codec, node and core in one C call) equals `--impl c`
(analysis/firmware.run_loop with the C core over ctypes) exactly: every plant sample, every tick row and the
record, on the drop-tower, sled and sink-rate matrices and the sensor faults of the fault campaign; what it
cannot represent is refused (exit 2), never run differently."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mrseat.analysis import native_loop
from mrseat.analysis.firmware import impact_tick, prepare, simulate_firmware
from mrseat.analysis.native_loop import NativeLoopError, TickFaults
from mrseat.cli import main
from mrseat.config import REPO_ROOT
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import InputError, build
from mrseat.units import INCH, LB

SETTINGS = load_step_settings()
FAULT_MAX_AFTER_S = 0.2  # the campaign's faults act within the first 30 ms of the stroke


def without_impl(record: dict) -> str:
    rec = dict(record, impl=None)
    rec["inputs"] = dict(rec["inputs"], impl=None)
    return json.dumps(rec, sort_keys=True, default=repr)


def assert_same(scenario, controller, inject_c=None, inject_native=None, max_after_s=None, vehicle=None):
    _, c_trace, c_rec = simulate_firmware(scenario, controller, "c", SETTINGS, inject=inject_c,
                                          max_after_impact_s=max_after_s, vehicle=vehicle)
    _, n_trace, n_rec = simulate_firmware(scenario, controller, "native", SETTINGS, inject=inject_native,
                                          max_after_impact_s=max_after_s, vehicle=vehicle)
    assert n_trace.impact_tick == c_trace.impact_tick
    assert np.array_equal(n_trace.t_s, c_trace.t_s)
    assert np.array_equal(n_trace.tick_t_s, c_trace.tick_t_s)
    assert n_trace.signals.keys() == c_trace.signals.keys()
    for key, values in c_trace.signals.items():
        assert np.array_equal(n_trace.signals[key], values), key
    assert list(n_trace.ticks) == list(c_trace.ticks)
    for key, values in c_trace.ticks.items():
        assert np.array_equal(n_trace.ticks[key], values, equal_nan=True), key
        assert n_trace.ticks[key].dtype == values.dtype, key
    assert n_rec["impl"] == "native" and c_rec["impl"] == "c"
    assert without_impl(n_rec) == without_impl(c_rec)
    return c_trace, c_rec


@pytest.mark.parametrize("payload_lb", [240, 340])
@pytest.mark.parametrize("height_in", [35, 60])
@pytest.mark.parametrize("controller", ["cslc", "ttc", "oc"])
def test_drop_tower_matrix(payload_lb, height_in, controller):
    scenario = build("drop-tower", {"payload_mass": payload_lb * LB, "drop_height": height_in * INCH})
    trace, rec = assert_same(scenario, controller)
    assert rec["final_mode"] == "SETTLED" and rec["fault_codes"] == 0  # a real stroke, not an idle run
    assert rec["stroke_m"] > 0.02


@pytest.mark.parametrize("pulse_g, pulse_dv", [(30.0, 9.56), (40.0, 12.72)])
@pytest.mark.parametrize("controller", ["cslc", "ttc"])
def test_sled_pulses(pulse_g, pulse_dv, controller):
    assert_same(build("sled", {"pulse_g": pulse_g, "pulse_dv": pulse_dv}), controller)


@pytest.mark.parametrize("v0, occupant, controller", [
    (5.0, "50th-male", "ttc"),       # 4-DOF occupant, study device (BPM), VEHICLE messages
    (10.0, "95th-male", "cslc"),
    (7.5, "5th-female", "oc"),
    (9.0, "50th-male-rigid", "ttc"),
])
def test_sink_rate(v0, occupant, controller):
    _, rec = assert_same(build("sink-rate", {"v0": v0, "occupant": occupant}), controller)
    assert rec["v0_source"] == "vehicle"


# ---- the fault campaign (config/scenarios/faults.toml) ---------------------------------------------------------

hil_campaign = pytest.importorskip("mrseat_hil.campaign")
hil_faults = pytest.importorskip("mrseat_hil.faults")
CAMPAIGN = hil_campaign.load_campaign(REPO_ROOT / "config" / "scenarios" / "faults.toml")
RUNS = {spec.name: spec for spec in CAMPAIGN.runs}
SENSOR_FAULTS = [name for name, spec in RUNS.items() if spec.fault is not None
                 and spec.fault.kind in hil_faults.SENSOR_KINDS]
FRAME_FAULTS = [name for name, spec in RUNS.items() if spec.fault is not None
                and spec.fault.kind in ("lost-frames", "corrupt-crc")]
REFUSED = [name for name, spec in RUNS.items() if spec.fault is not None
           and spec.fault.kind in ("delayed-frames", "lost-command-link")]


def campaign_setup(spec):
    scenario = build(spec.scenario, spec.inputs)
    vehicle = (scenario.v0_m_s, None) if spec.vehicle else None
    fw, params, _ = prepare(scenario, spec.controller, SETTINGS, spec.current_A, spec.overrides, vehicle=vehicle)
    tick_s = 1.0 / float(params.ctl_rate_hz)
    impact = impact_tick(fw, tick_s)
    window = hil_faults.window_of(spec.fault, impact, tick_s)
    n_ticks = native_loop.max_ticks(impact, tick_s, FAULT_MAX_AFTER_S)
    faults = TickFaults.from_campaign(spec.fault, window.first_tick, window.end_tick, n_ticks,
                                      fw.schedule.due)
    return scenario, vehicle, window, faults


def test_the_campaign_has_the_faults_under_test():
    assert {RUNS[n].fault.kind for n in SENSOR_FAULTS} == set(hil_faults.SENSOR_KINDS)
    assert {RUNS[n].fault.kind for n in FRAME_FAULTS} == {"lost-frames", "corrupt-crc"}


@pytest.mark.parametrize("name", SENSOR_FAULTS)
def test_campaign_sensor_faults(name):
    """The bench's own injector (mrseat_hil.faults.sensor_injector) in run_loop against the native masks."""
    spec = RUNS[name]
    scenario, vehicle, window, faults = campaign_setup(spec)
    inject = hil_faults.sensor_injector(spec.fault, window)
    trace, rec = assert_same(scenario, spec.controller, inject, faults, FAULT_MAX_AFTER_S, vehicle)
    _, outcome = hil_faults.judge(spec.expect, rec, trace.ticks["faults"], window, 1.0 / 2000.0)
    assert rec["fault_codes"] != 0, outcome  # the fault did reach the firmware


@pytest.mark.parametrize("name", FRAME_FAULTS)
def test_campaign_frame_faults(name):
    """Lost and corrupt frames as fresh bits in run_loop (TickFaults.injector) against frames not sent or
    dropped by the node's CRC check."""
    spec = RUNS[name]
    scenario, vehicle, _, faults = campaign_setup(spec)
    _, rec = assert_same(scenario, spec.controller, faults, faults, FAULT_MAX_AFTER_S, vehicle)
    expected = {hil_faults.FAULT_BITS[f] for f in spec.expect.faults}
    assert all(rec["fault_codes"] & bit for bit in expected)


def test_combined_masks_and_stuck_current():
    """Masks the campaign does not combine: a stuck coil current (sent every 2nd tick), a NaN stroke, lost
    VEHICLE frames and an in-range VEHICLE sink rate override at once."""
    scenario = build("drop-tower", {"payload_mass": 240 * LB, "drop_height": 60 * INCH})
    fw, params, _ = prepare(scenario, "ttc", SETTINGS, vehicle=(scenario.v0_m_s, None))
    tick_s = 1.0 / float(params.ctl_rate_hz)
    impact = impact_tick(fw, tick_s)
    faults = TickFaults(native_loop.max_ticks(impact, tick_s, FAULT_MAX_AFTER_S))
    faults.add_stuck("coil_current_A", impact - 101, impact + 40)
    faults.add_nan("stroke_m", impact + 60, impact + 61)
    faults.add_lost("VEHICLE", 0, impact - 200)
    faults.add_vehicle_sink(4.5, impact - 200, impact)
    faults.add_lost("SENSORS", impact + 20, math.inf, rate=0.3, seed=3, due=lambda k: True)
    assert_same(scenario, "ttc", faults, faults, FAULT_MAX_AFTER_S, (scenario.v0_m_s, None))


@pytest.mark.parametrize("name", REFUSED)
def test_unrepresentable_campaign_faults_are_refused(name):
    spec = RUNS[name]
    with pytest.raises(NativeLoopError, match="cannot represent"):
        TickFaults.from_campaign(spec.fault, 0, math.inf, 10, lambda message, k: True)


def test_a_python_injector_is_refused():
    scenario = build("drop-tower", {"payload_mass": 240 * LB, "drop_height": 60 * INCH})
    with pytest.raises(InputError, match="--impl native"):
        simulate_firmware(scenario, "ttc", "native", SETTINGS, inject=lambda k, inputs: inputs)


def test_a_sink_rate_the_signal_cannot_carry_is_refused():
    """-70 m/s saturates at the raw field's -65.534 m/s and 5.0011 m/s lies between two codes: the in-process loop
    would hand the core a value no VEHICLE frame carries."""
    scenario = build("sink-rate", {"v0": 5.0})
    for sink in (-70.0, 5.0011):
        faults = TickFaults(10_000)
        faults.add_vehicle_sink(sink, 0, 10)
        with pytest.raises(NativeLoopError, match="not a value of the CAN signal VEHICLE.sink_rate_m_s"):
            simulate_firmware(scenario, "ttc", "native", SETTINGS, inject=faults)


def test_faults_shorter_than_the_run_are_refused():
    scenario = build("sink-rate", {"v0": 5.0})
    with pytest.raises(NativeLoopError, match="cover 10 ticks"):
        simulate_firmware(scenario, "ttc", "native", SETTINGS, inject=TickFaults(10))


# ---- the CLI --------------------------------------------------------------------------------------------------

def test_cli_native_json_equals_c(capsys):
    outputs = {}
    for impl in ("c", "native"):
        code = main(["sim", "--scenario", "sink-rate", "--mode", "firmware", "--controller", "ttc", "--impl", impl,
                     "--json"])
        outputs[impl] = (code, json.loads(capsys.readouterr().out))
    (c_code, c_json), (n_code, n_json) = outputs["c"], outputs["native"]
    assert c_code == n_code == 0
    assert n_json["impl"] == "native" and n_json["inputs"]["impl"] == "native"
    assert without_impl(n_json) == without_impl(c_json)


def test_cli_ideal_mode_refuses_impl_native(capsys):
    assert main(["sim", "--scenario", "sink-rate", "--impl", "native"]) == 2
    assert "--impl" in capsys.readouterr().err


# ---- the set-up's shortcuts change no bit ------------------------------------------------------------------------

def _equilibrium_by_the_whole_kernel(system):
    """static_equilibrium as it was: fsolve on Kernel.rates' segment accelerations (absorber, floor and all)."""
    from scipy.optimize import fsolve

    nb = system.n_bodies
    kernel = system.kernel()

    def residual(z_segments):
        y = system.initial_state(0.0, 1)
        y[1:nb, 0] = z_segments
        return kernel.rates(0.0, y, 0.0)[0][nb + 1:2 * nb, 0]

    guess = -np.cumsum(np.ones(nb - 1)) * 0.005
    return np.concatenate([[0.0], fsolve(residual, guess, full_output=True, xtol=1e-12)[0]])  # (no warning)


@pytest.mark.parametrize("occupant, body_mass_kg", [(name, None) for name in ("50th-male", "liu-50th", "patil-50th",
                                                                                "5th-female", "95th-male")]
                         + [("50th-male", m) for m in (54.4, 58.4, 77.3, 101.2)])  # as the sink-rate envelope scales
def test_static_equilibrium_is_the_whole_kernels_solution_to_rounding(occupant, body_mass_kg, monkeypatch):
    """The compiled Newton solve (native.equilibrium) finds fsolve's answer on numpy's whole kernel to rounding, at
    rest by numpy's accelerations; the fsolve fallback (a system plant.c cannot take) gives it too."""
    from dataclasses import replace

    from mrseat.analysis import firmware
    from mrseat.analysis.firmware import EQUILIBRIUM_TOL_MS2, static_equilibrium
    from mrseat.physics import native
    from mrseat.physics.occupant import scaled

    system = build("sink-rate", {"v0": 7.5, "occupant": occupant}).system
    if body_mass_kg is not None:
        system = replace(system, occupant=scaled(system.occupant, body_mass_kg))
    reference = _equilibrium_by_the_whole_kernel(system)
    nb = system.n_bodies

    def at_rest(z):
        y = system.initial_state(0.0, 1)
        y[:nb, 0] = z
        return float(np.max(np.abs(system.kernel().rates(0.0, y, 0.0)[0][nb + 1:2 * nb, 0])))

    z = static_equilibrium(system)
    assert z[0] == 0.0
    assert np.max(np.abs(z - reference)) <= 1e-12 * np.max(np.abs(reference))  # 1e-14 m: rounding
    assert at_rest(z) <= EQUILIBRIUM_TOL_MS2

    def unsupported(*args, **kwargs):
        raise native.Unsupported("test: plant.c cannot take it")

    monkeypatch.setattr(firmware.native, "equilibrium", unsupported)
    fallback = static_equilibrium(system)
    assert np.max(np.abs(fallback - reference)) <= 1e-12 * np.max(np.abs(reference))
    assert at_rest(fallback) <= EQUILIBRIUM_TOL_MS2


def test_native_equilibrium_reports_what_is_left():
    """native.equilibrium from a far guess still converges (the halved Newton steps), and its residual is what the
    compiled plant's accelerations are there."""
    from mrseat.physics import native

    system = build("sink-rate", {"v0": 7.5, "occupant": "95th-male"}).system
    nb = system.n_bodies
    z, left = native.equilibrium(native.pack(system), -np.cumsum(np.ones(nb - 1)) * 0.2)
    y = np.concatenate([system.initial_state(0.0, 1).ravel(), [0.0, 0.0]])
    y[:nb] = z
    dy = native.outputs(native.pack(system), 0.0, native.ActuatedState(y, system.n_state))
    assert left <= 1e-10
    assert np.max(np.abs(dy[len(native.RECORD_COLUMNS) + 1:])) <= 1e-10  # the segments' accelerations
    assert np.allclose(z, _equilibrium_by_the_whole_kernel(system), rtol=1e-12, atol=0.0)


def test_sensor_reader_reads_as_the_codecs_quantise():
    from mrseat.analysis.sensors import SENSOR_KEYS, load_sensor_model

    model = load_sensor_model()
    reader, rng = model.reader(), model.generator()
    codecs = reader.codecs
    scale = (model.load_noise_N, model.stroke_noise_m, model.accel_noise_ms2, model.current_noise_A)
    values = np.random.default_rng(3).normal([4000.0, 0.1, -50.0, 2.0], [3000.0, 0.1, 200.0, 3.0], (2100, 4))
    noise = rng.standard_normal((3 * reader.BLOCK, 4))  # the reader draws whole blocks from the same stream
    for k, row in enumerate(values):
        expected = {key: codec.quantised(float(v) + s * float(n))
                    for key, codec, v, s, n in zip(SENSOR_KEYS, codecs, row, scale, noise[k], strict=True)}
        assert reader.read(*(float(v) for v in row)) == expected

