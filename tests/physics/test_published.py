"""Published results of SPEC.md §6 reproduced by the model, each within its stated tolerance.

The published figures appear here as the expected values of tests; the code never contains them.
"""
from __future__ import annotations

import functools

import pytest

from mrseat.analysis.controllers import plan
from mrseat.analysis.run import result_record, simulate
from mrseat.physics.absorber import load_device
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import build
from mrseat.tuning.honeycomb import calibrate
from mrseat.units import INCH, KN_TO_N


@functools.lru_cache(maxsize=None)
def _sim(scenario, overrides, controller):
    settings = load_step_settings()
    case = build(scenario, dict(overrides))
    controller_plan = plan(controller, case, settings)
    trace = simulate(case, controller_plan, settings)
    return result_record(case, controller_plan, trace, settings)


def sim(settings, scenario, overrides, controller):
    """Each distinct case is simulated once per session (several tests read the same run)."""
    return _sim(scenario, tuple(sorted(overrides.items())), controller)


def test_empirical_yield_force_at_5_5_A():
    assert load_device("built").law.max_yield_force_N == pytest.approx(11.8 * KN_TO_N, rel=0.01)


@pytest.mark.parametrize("scenario, published_kN", [("drop-tower", 9.44), ("sled", 14.81), ("sink-rate", 10.0)])
def test_limit_loads(scenario, published_kN):
    """F_DL = 14.5 g (0.8 M + M_seat): 9.44 kN (120 lb, 50 lb seat), 14.81 kN (180 lb, 85 lb), 10 kN (70.4 kg)."""
    assert build(scenario).limit_load_N == pytest.approx(published_kN * KN_TO_N, rel=0.005)


def test_rigid_constant_10kN_sink_rate(settings):
    """Rigid 70.4 kg at 10 m/s under a constant 10 kN: 14.87 in of stroke, 3.78 kJ absorbed."""
    r = sim(settings, "sink-rate", {"v0": 10.0, "occupant": "50th-male-rigid", "limit_load": 10 * KN_TO_N}, "cslc")
    assert r["inputs"]["total_mass_kg"] == pytest.approx(70.4)
    assert r["stroke_m"] / INCH == pytest.approx(14.87, rel=0.005)
    assert r["energy_absorbed_J"] == pytest.approx(3.78e3, rel=0.005)


def test_ttc_over_16_in_absorbs_3_80_kJ(settings):
    """TTC over 16 in absorbs the kinetic energy plus the work of gravity: 3.80 kJ."""
    r = sim(settings, "sink-rate", {"v0": 10.0, "occupant": "50th-male-rigid"}, "ttc-rc")
    assert r["stroke_m"] / INCH == pytest.approx(16.0, rel=0.005)
    assert r["energy_absorbed_J"] == pytest.approx(3.80e3, rel=0.005)
    assert not r["end_stop_impact"]


def test_high_sled_pulse_constant_load(settings):
    """40 g / 12.72 m/s half-sine, constant 14.81 kN, rigid 120 kg: 14.25 in and 6.91 m/s within 15%."""
    r = sim(settings, "sled", {"pulse_g": 40.0, "pulse_dv": 12.72, "limit_load": 14.81 * KN_TO_N}, "cslc")
    assert r["inputs"]["total_mass_kg"] == pytest.approx(120.0, rel=0.01)
    assert r["stroke_m"] / INCH == pytest.approx(14.25, rel=0.15)
    assert r["peak_rel_velocity_m_s"] == pytest.approx(6.91, rel=0.15)


@pytest.mark.parametrize("mass_lb, height_in, published_in", [(240, 35, 1.3), (340, 60, 7.4)])
def test_drop_tower_constant_load_strokes(settings, mass_lb, height_in, published_in):
    """Constant 9.44 kN with the calibrated honeycomb: about 1.3 in and 7.4 in, within 25%."""
    r = sim(settings, "drop-tower", {"payload_mass": mass_lb * 0.45359237, "drop_height": height_in * INCH}, "cslc")
    assert r["stroke_m"] / INCH == pytest.approx(published_in, rel=0.25)


def test_honeycomb_config_is_the_least_squares_calibration():
    """config/scenarios/base/honeycomb.toml holds what `mrseat tune honeycomb` computes (not stale)."""
    result = calibrate()
    from mrseat.physics.scenarios import honeycomb_energy_J

    assert honeycomb_energy_J() == pytest.approx(result["energy_J"], abs=0.01)
    assert 400.0 <= result["energy_J"] <= 450.0  # SPEC §3: a single value near 400-450 J fits both
    implied = sorted(c["implied_energy_J"] for c in result["cases"])
    assert implied[0] == pytest.approx(380.0, rel=0.05) and implied[1] == pytest.approx(500.0, rel=0.05)


@pytest.mark.parametrize("v0", [5.0, 10.0])
def test_compliant_cslc_pelvis_exceeds_18g(settings, v0):
    """Compliant occupant with CSLC: the pelvis exceeds 18 g at every sink rate 5-10 m/s."""
    r = sim(settings, "sink-rate", {"v0": v0}, "cslc")
    assert r["pelvis_peak_g"] > 18.0


@pytest.mark.parametrize("controller", ["cslc", pytest.param("ttc-cc", marks=pytest.mark.slow), "oc"])
def test_compliant_chest_lumbar_head_below_severe(settings, controller):
    """Chest, lumbar and head stay below their severe thresholds for every scheme (10 m/s)."""
    r = sim(settings, "sink-rate", {"v0": 10.0}, controller)
    assert r["ais"]["chest"] < 4 and r["ais"]["lumbar"] < 4 and r["ais"]["head"] < 4


def test_ttc_lumbar_at_10_m_s(settings):
    """TTC at 10 m/s: lumbar peak about 4.25 kN, above 3.8 kN for about 7.6 ms."""
    r = sim(settings, "sink-rate", {"v0": 10.0}, "ttc-cc")
    assert r["lumbar_peak_N"] == pytest.approx(4.25 * KN_TO_N, rel=0.1)
    assert r["lumbar_time_above_3800N_s"] == pytest.approx(7.6e-3, rel=0.5)
