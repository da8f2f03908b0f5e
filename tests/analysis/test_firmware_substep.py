"""The per-tick substep (physics/actuated.py, plant.c mrs_plant_substeps) against the old fixed step on 4-DOF
firmware drops: every tick now takes the configured 50 us unless the yield force it can reach makes RK4's tanh term
need less, where the old rule took 25 us throughout (the device's largest yield). The same drops run at the old
25 us and at 5 us (the reference, with the same parameters and table) and the results compared within what
config/plant.toml says 50 us gives: 1e-6 relative inside the stroke (the body modes at 50 us agree with Radau to
1e-8; tests/physics/test_integration.py holds 1e-6), and for a drop that reaches the end stop (a one-sided contact,
first order in RK4) 1e-3 in the body peaks, 7e-4 in HIC and 6e-3 in DRI and the end-stop contact speed.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mrseat.analysis import native_loop
from mrseat.analysis.firmware import prepare, record
from mrseat.physics.integrate import load_step_settings, substep_for
from mrseat.physics.scenarios import build

SETTINGS = load_step_settings()
INSIDE = 1e-6  # relative, every metric, inside the stroke
# with an end-stop impact: config/plant.toml's figures for the body peaks, HIC and DRI; the absorber's loads and
# energy (their mean runs to the stop the contact sets) and the contact itself take the body peaks' and DRI's
END_STOP = {"pelvis_peak_g": 1e-3, "chest_peak_g": 1e-3, "lumbar_peak_N": 1e-3, "peak_stroking_load_N": 1e-3,
            "mean_stroking_load_N": 1e-3, "energy_absorbed_J": 1e-3, "hic15": 7e-4, "dri": 6e-3, "stroke_m": 1e-5,
            "end_stop_contact_speed_m_s": 6e-3, "end_stop_peak_N": 6e-3}
METRICS = ("stroke_m", "peak_stroking_load_N", "mean_stroking_load_N", "pelvis_peak_g", "chest_peak_g",
           "lumbar_peak_N", "hic15", "dri", "energy_absorbed_J", "end_stop_contact_speed_m_s", "end_stop_peak_N")
DROPS = {  # occupant, v0 (m/s), reaches the end stop
    "50th male at 7.5 m/s (the bench case)": ("50th-male", 7.5, False),
    "95th male at 12 m/s (to the end stop)": ("95th-male", 12.0, True),
    "5th female at 4 m/s": ("5th-female", 4.0, False),
}


def runs(occupant: str, v0: float):
    scenario = build("sink-rate", {"v0": v0, "occupant": occupant})
    fw, params, lut = prepare(scenario, "ttc", SETTINGS)  # one table and parameter set for all three steps
    tick_s = 1.0 / float(params.ctl_rate_hz)
    old = replace(SETTINGS, substep_s=25e-6)
    assert substep_for(scenario.system, SETTINGS) == pytest.approx(25e-6, rel=0.15)  # what the old rule took
    out = {}
    for name, settings in (("per-tick", SETTINGS), ("old 25 us", old), ("5 us", replace(SETTINGS, substep_s=5e-6))):
        trace = native_loop.run(fw, params, lut, settings, tick_s)
        out[name] = record(fw, trace, SETTINGS, "native")
    return out


def relative(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-12)


@pytest.mark.parametrize("name", list(DROPS))
def test_per_tick_substep_is_as_accurate_as_the_fixed_one(name):
    occupant, v0, end_stop = DROPS[name]
    rec = runs(occupant, v0)
    assert (rec["5 us"]["end_stop_peak_N"] > 0.0) == end_stop
    for key in METRICS:
        reference = rec["5 us"][key]
        tolerance = END_STOP.get(key, INSIDE) if end_stop else INSIDE
        if not end_stop and key.startswith("end_stop"):
            assert rec["per-tick"][key] == reference == 0.0
            continue
        assert relative(rec["per-tick"][key], reference) <= tolerance, key
        assert relative(rec["old 25 us"][key], reference) <= tolerance, key
        # no worse than the old step by more than the tolerance (the firmware's decisions are the same)
        assert relative(rec["per-tick"][key], rec["old 25 us"][key]) <= tolerance, key
    for key in ("yield_force_N", "impact_detected_after_s", "final_mode", "fault_codes", "v0_estimate_m_s"):
        assert rec["per-tick"][key] == rec["old 25 us"][key] == rec["5 us"][key], key


@pytest.mark.parametrize("kind, options", [("coil-open", {}), ("coil-short", {"short_ohm": 0.5}),
                                           ("supply-sag", {"sag_to": 0.5, "sag_ramp_s": 0.005})])
def test_hardware_faults_stay_inside_the_bound(kind, options, monkeypatch):
    """A hardware fault changes the duty the coil sees (0 for an open or shorted coil, scaled by a sagging supply)
    and an open coil's current: the bound is computed from what the plant integrates, so every tick's yield
    stays at or below the bound its substep was chosen for."""
    from mrseat.analysis.firmware import impact_tick, simulate_firmware
    from mrseat.analysis.hardware import HardwareFault
    from mrseat.physics import native
    from mrseat.physics.actuated import ActuatedPlant

    checked = []
    tick = ActuatedPlant.tick

    def checking_tick(plant, duty):
        held = min(max(float(duty), -1.0), 1.0) if duty == duty else 0.0
        bound_N = native.substeps(plant.packed, plant._native_state, held, plant.tick_s, plant.record_interval_s,
                                  plant.max_substep_s)[3]
        rows = tick(plant, duty)
        largest = max(float(rows[:, native.COLUMN["yield_N"]].max()), float(plant.outputs()[native.COLUMN["yield_N"]]))
        assert largest <= bound_N
        checked.append(bound_N)
        return rows

    monkeypatch.setattr(ActuatedPlant, "tick", checking_tick)
    scenario = build("sink-rate", {"v0": 7.5, "occupant": "50th-male"})
    fw, params, _ = prepare(scenario, "ttc", SETTINGS)
    tick_s = 1.0 / float(params.ctl_rate_hz)
    first = impact_tick(fw, tick_s) + 20  # 10 ms into the stroke
    fault = HardwareFault(kind, first, tick_s=tick_s, **options)
    _, trace, _ = simulate_firmware(scenario, "ttc", "c", SETTINGS, hardware=fault, max_after_impact_s=0.1)
    assert len(checked) == len(trace.tick_t_s) and trace.hardware["onset_tick"] == first
    coil = trace.plant_ticks["coil_duty"]  # what the coil saw: the fault acted
    if kind == "supply-sag":
        assert np.all(np.abs(coil[first + 10:]) <= 0.5 + 1e-12)  # past the 5 ms ramp: half the supply
    else:
        assert np.all(coil[first:] == 0.0)
