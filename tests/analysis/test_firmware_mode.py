"""`mrseat sim --mode firmware`: the sampled controller in the loop with the plant (issue 3)."""
from __future__ import annotations

import functools

import pytest

from mrseat.analysis.firmware import simulate_firmware
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import build
from mrseat.units import INCH, LB


@functools.lru_cache(maxsize=None)
def drop(controller, mass_lb=240, height_in=35, impl="c"):
    scenario = build("drop-tower", {"payload_mass": mass_lb * LB, "drop_height": height_in * INCH})
    _, trace, record = simulate_firmware(scenario, controller, impl, load_step_settings())
    return scenario, trace, record


@pytest.mark.parametrize("mass_lb, height_in", [(240, 35), (340, 60)])
def test_ttc_uses_6_to_7_3_in_without_end_stop_impact(mass_lb, height_in):
    _, _, r = drop("ttc", mass_lb, height_in)
    assert 6.0 <= r["stroke_m"] / INCH <= 7.3 and not r["end_stop_impact"]
    assert r["v0_source"] == "free-fall" and r["final_mode"] == "SETTLED" and r["fault_codes"] == 0


@pytest.mark.parametrize("mass_lb, height_in", [(240, 35), (340, 60)])
def test_oc_uses_6_to_8_in(mass_lb, height_in):
    _, _, r = drop("oc", mass_lb, height_in)
    assert 6.0 <= r["stroke_m"] / INCH <= 8.0 and not r["end_stop_impact"]


def test_cslc_holds_the_limit_load_within_15_percent():
    scenario, _, r = drop("cslc", 340, 60)
    assert r["load_after_5ms"]["mean_N"] == pytest.approx(scenario.limit_load_N, rel=0.15)


def test_free_fall_estimate_of_the_drop_velocity():
    scenario, _, r = drop("ttc", 340, 60)
    assert r["v0_estimate_m_s"] == pytest.approx(scenario.v0_m_s, rel=0.03)


def test_python_and_c_give_the_same_run():
    """The loop is deterministic and the two implementations agree bit for bit: same record."""
    _, trace_c, c = drop("ttc", impl="c")
    _, trace_py, py = drop("ttc", impl="python")
    assert (trace_c.ticks["duty"] == trace_py.ticks["duty"]).all()
    assert c["stroke_m"] == py["stroke_m"]


def test_sink_rate_uses_the_vehicle_sink_rate():
    settings = load_step_settings()
    scenario = build("sink-rate", {"v0": 8.0, "occupant": "50th-male-rigid"})
    _, _, r = simulate_firmware(scenario, "ttc", "c", settings)
    assert r["v0_source"] == "vehicle" and r["v0_estimate_m_s"] == pytest.approx(8.0, rel=1e-6)
    assert r["stroke_m"] <= scenario.stroke_m * 1.02


def test_record_has_the_ideal_mode_keys():
    from mrseat.results import SIM_JSON_KEYS

    _, _, r = drop("ttc")
    for key in SIM_JSON_KEYS + ("impl", "scheme", "fault_codes"):
        assert key in r, key


@pytest.mark.parametrize("body_mass_kg", [58.387969924812026, 67.30225563909775, 75.98195488721805, 70.0])
def test_static_equilibrium_of_scaled_occupants(body_mass_kg):
    """Scaled occupants where fsolve's step test gave up at a solution already at rounding level (18 of the
    10 000-drop envelope failed so): the equilibrium is judged by the segments' accelerations."""
    import dataclasses

    import numpy as np

    from mrseat.analysis.firmware import EQUILIBRIUM_TOL_MS2, static_equilibrium
    from mrseat.physics.occupant import load_occupant, scaled

    base = build("sink-rate", {"v0": 6.0, "occupant": "50th-male"}).system
    system = dataclasses.replace(base, occupant=scaled(load_occupant("50th-male"), body_mass_kg))
    z = static_equilibrium(system)
    nb = system.n_bodies
    y = system.initial_state(0.0, 1)
    y[:nb, 0] = z
    dy, _ = system.kernel().rates(0.0, y, 0.0)
    # the links compress under the weight above them: each segment sinks further than the one below it
    assert z[0] == 0.0 and np.all(np.diff(z) < 0.0)
    assert np.max(np.abs(dy[nb + 1:2 * nb, 0])) <= EQUILIBRIUM_TOL_MS2
