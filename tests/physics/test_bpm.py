"""The Bingham-plastic absorber models (SPEC.md §1.2): pieces by hand, friction factors, the force law, the plot."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.optimize import brentq

from mrseat.absorber_curves import plot_curves
from mrseat.physics import bpm
from mrseat.physics.absorber import load_device

INCH = 0.0254
FAST = settings(max_examples=60, deadline=None)


@pytest.fixture(scope="module")
def built_plain():
    return load_device("built", "bpm").law


@pytest.fixture(scope="module")
def built_modified():
    return load_device("built", "bpm-modified").law


@pytest.fixture(scope="module")
def study_plain():
    return load_device("study", "bpm").law


# --- geometry, by hand for the built device (D_in 2.414 in, d = d_c = 2.6 mm, D_r 1 in) --------------------------

def test_built_areas_by_hand(built_plain):
    g = built_plain.geometry
    bore, gap, rod = 2.414 * INCH, 2.6e-3, 1.0 * INCH
    piston = bore - 2 * gap  # 56.12 mm
    assert bpm.piston_area_m2(g) == pytest.approx(math.pi / 4 * (piston**2 - rod**2), rel=1e-12)
    assert bpm.piston_area_m2(g) == pytest.approx(1966.5e-6, rel=1e-4)
    # D_b = D_in - d = 58.72 mm
    assert bpm.valve_area_m2(g) == pytest.approx(math.pi * (bore - gap) * gap, rel=1e-12)
    assert bpm.valve_area_m2(g) == pytest.approx(479.6e-6, rel=1e-4)
    r_o = bore / 2
    assert bpm.coil_gap_area_m2(g) == pytest.approx(math.pi * (r_o**2 - (r_o - gap) ** 2), rel=1e-12)
    # with d = d_c the coil annulus has the same area as the valve annulus: no sudden losses between stages
    assert bpm.coil_gap_area_m2(g) == pytest.approx(bpm.valve_area_m2(g), rel=1e-12)
    assert float(built_plain.stage_minor_loss_Pa(8.0)) == pytest.approx(0.0, abs=1e-6)


def test_built_hydraulic_diameters_by_hand(built_plain):
    g = built_plain.geometry
    assert bpm.valve_hydraulic_diameter_m(g) == pytest.approx(5.2e-3, rel=1e-12)
    r_o = 2.414 * INCH / 2
    r_i = r_o - 2.6e-3
    zeta = (r_o - r_i) ** 2 * (r_o**2 - r_i**2) / (r_o**4 - r_i**4 - (r_o**2 - r_i**2) ** 2 / math.log(r_o / r_i))
    assert bpm.annulus_zeta(r_o, r_i) == pytest.approx(zeta, rel=1e-12)
    assert zeta == pytest.approx(1.5, rel=1e-3)  # thin annulus -> parallel plates: 64/Re_eff = 96/Re
    assert bpm.coil_effective_diameter_m(g) == pytest.approx(2 * 2.6e-3 / zeta, rel=1e-12)


def test_built_velocities_and_reynolds_at_8_m_s(built_plain):
    g = built_plain.geometry
    v_d = bpm.valve_velocity_m_s(g, 8.0)
    assert v_d == pytest.approx(1966.5 / 479.6 * 8.0, rel=1e-3)  # ~32.8 m/s
    re = bpm.reynolds_number(3080.0, v_d, 5.2e-3, 0.112)
    assert re == pytest.approx(3080.0 * v_d * 5.2e-3 / 0.112)
    assert 4000 < re < 5000  # just turbulent at 8 m/s


def test_minor_loss_coefficients():
    assert bpm.sudden_contraction_K(0.25) == pytest.approx(0.42 * 0.75)
    assert bpm.sudden_expansion_K(0.25) == pytest.approx(0.75**2)
    assert bpm.gradual_contraction_K(0.3, 0.25) == pytest.approx(0.3 * 0.75)
    assert bpm.gradual_expansion_K(0.8, 0.25) == pytest.approx(0.8 * 0.75**2)
    assert bpm.bend_angle_factor(30.0) == pytest.approx(0.9 * 0.5)
    assert bpm.bend_angle_factor(90.0) == pytest.approx(1.0)
    assert bpm.bend_angle_factor(180.0) == pytest.approx(0.7 + 0.35 * 2)
    assert bpm.bend_radius_factor(0.5) == pytest.approx(0.21 / 0.5**2.5)
    assert bpm.bend_radius_factor(1.0) == pytest.approx(0.21)
    assert bpm.bend_radius_factor(4.0) == pytest.approx(0.21 / 2)
    assert bpm.flow_bend_K(90.0, 1.0) == pytest.approx(0.21)


# --- Darcy friction factor ------------------------------------------------------------------------------------

@pytest.mark.parametrize("laminar_constant", [96.0, 64.0])
@pytest.mark.parametrize("fully_rough", [False, True])
def test_darcy_continuous_at_the_regime_limits(laminar_constant, fully_rough):
    for re_limit in (2000.0, 4000.0):
        below, above = bpm.darcy_factor(np.array([re_limit * (1 - 1e-9), re_limit * (1 + 1e-9)]), 0.002,
                                        laminar_constant, fully_rough)
        assert below == pytest.approx(above, rel=1e-6)


def test_darcy_laminar_values():
    re = np.array([10.0, 500.0, 1999.0, 2000.0])
    assert bpm.darcy_factor(re, 0.002, 96.0) == pytest.approx(96.0 / re)
    assert bpm.darcy_factor(re, 0.002, 64.0) == pytest.approx(64.0 / re)


def test_darcy_blend_is_linear_between_the_limits():
    rr = 0.002
    f_turb = float(bpm.haaland_darcy(4000.0, rr))
    assert float(bpm.darcy_factor(3000.0, rr, 96.0)) == pytest.approx(0.5 * 96.0 / 3000.0 + 0.5 * f_turb)


def _colebrook(re: float, relative_roughness: float) -> float:
    """Colebrook-White, 1/sqrt f = -2 log10(eps/(3.7 D) + 2.51/(Re sqrt f)), solved for x = 1/sqrt f."""
    def residual(x):
        return x + 2.0 * math.log10(relative_roughness / 3.7 + 2.51 * x / re)
    return 1.0 / brentq(residual, 0.5, 50.0) ** 2


@pytest.mark.parametrize("re", [4e3, 1e4, 1e5, 1e6, 1e7])
@pytest.mark.parametrize("relative_roughness", [0.0, 1e-5, 1e-4, 1e-3, 2e-3, 1e-2, 5e-2])
def test_haaland_matches_colebrook_within_2_percent(re, relative_roughness):
    assert float(bpm.darcy_factor(re, relative_roughness)) == pytest.approx(_colebrook(re, relative_roughness),
                                                                          rel=0.02)


@pytest.mark.parametrize("relative_roughness", [1e-3, 0.0385, 0.0577])
def test_fully_rough_is_colebrook_at_infinite_reynolds(relative_roughness):
    assert bpm.fully_rough_darcy(relative_roughness) == pytest.approx(_colebrook(1e12, relative_roughness), rel=1e-6)


# --- the force law --------------------------------------------------------------------------------------------

def test_viscous_force_zero_at_rest(built_plain, built_modified):
    for law in (built_plain, built_modified):
        assert float(law.viscous_force_N(0.0)) == 0.0


def test_viscous_force_is_vectorised_and_even(built_modified):
    speeds = np.array([[0.5, 2.0, 4.0], [-0.5, -2.0, 8.0]])
    forces = built_modified.viscous_force_N(speeds)
    assert forces.shape == speeds.shape
    assert forces == pytest.approx(np.array([[float(built_modified.viscous_force_N(s)) for s in row]
                                             for row in speeds]))
    assert forces[0, :2] == pytest.approx(forces[1, :2])  # depends on |speed| only


@FAST
@given(st.floats(0.0, 10.0), st.floats(1e-4, 10.0))
def test_viscous_force_increases_with_speed(built_plain, built_modified, speed_m_s, step_m_s):
    for law in (built_plain, built_modified):
        assert float(law.viscous_force_N(speed_m_s + step_m_s)) > float(law.viscous_force_N(speed_m_s))


@FAST
@given(st.floats(0.0, 5.5), st.floats(1e-4, 5.5))
def test_yield_force_increases_with_current(built_plain, current_A, step_A):
    law = built_plain
    upper = min(current_A + step_A, law.max_current_A)
    if upper - current_A > 1e-6:  # steps below that are lost in float rounding near saturation
        assert float(law.yield_force_N(upper)) > float(law.yield_force_N(current_A))


@FAST
@given(st.floats(0.0, 5.5))
def test_current_for_yield_inverts_yield_force(built_plain, current_A):
    law = built_plain
    assert float(law.current_for_yield_A(law.yield_force_N(current_A))) == pytest.approx(current_A, abs=1e-9)


def test_current_for_yield_is_vectorised_and_clipped(built_plain):
    forces = np.array([-100.0, 0.0, 5000.0, built_plain.max_yield_force_N, 1e6])
    currents = built_plain.current_for_yield_A(forces)
    assert currents[0] == 0.0 and currents[1] == 0.0
    assert currents[-2] == pytest.approx(5.5) and currents[-1] == pytest.approx(5.5)
    assert built_plain.yield_force_N(currents[2]) == pytest.approx(5000.0)


def test_magnetic_circuit_at_the_operating_point(study_plain):
    """N I = H_f 2d + H_s (2 L_a + 2 L_c + D_p) with H_s = 1.4 kA/m at H_f = 200 kA/m (SPEC §1.2)."""
    g, circuit = study_plain.geometry, study_plain.circuit
    current = circuit.current_for_fluid_field_A(g, 200e3)
    steel_path = 2 * 1.5 * INCH + 2 * 0.5 * INCH + (2.36 * INCH - 2 * 3e-3)
    assert circuit.turns_per_coil * current == pytest.approx(200e3 * 2 * 3e-3 + 1.4e3 * steel_path)


# --- against the SPEC's numbers -------------------------------------------------------------------------------

def test_study_device_yield_force_at_45_kPa(study_plain):
    """SPEC: maximum yield force about 10.5 kN at 45 kPa (the model gives 10.17 kN with D_p = D_in - 2d)."""
    assert study_plain.yield_force_at_stress_N(45e3) == pytest.approx(10.5e3, rel=0.05)
    assert study_plain.max_yield_force_N == pytest.approx(10.5e3, rel=0.05)  # 5.5 A is calibrated to 45 kPa


def test_built_device_yield_force_at_5_5_A(built_plain):
    """11.3 kN at 5.5 A is reached by calibrating the turns per coil (built.toml), so this checks the calibration."""
    assert built_plain.max_yield_force_N == pytest.approx(11.3e3, rel=0.01)


def test_built_device_plain_bpm_under_predicts_viscous_force(built_plain):
    """SPEC: passive force about 15 kN at 8 m/s; the plain BPM under-predicted it "by about a third".

    This implementation gives 7.8 kN (52% of 15 kN), an under-prediction nearer a half than a third; the source's
    unpublished choices (D_b, the coil-gap scheme) cannot be checked, so the band is wide: 45-75% of 15 kN.
    """
    ratio = float(built_plain.viscous_force_N(8.0)) / 15e3
    assert 0.45 < ratio < 0.75


def test_built_device_modified_bpm_is_closer_to_15_kN(built_plain, built_modified):
    plain = float(built_plain.viscous_force_N(8.0))
    modified = float(built_modified.viscous_force_N(8.0))
    assert modified > plain
    assert abs(modified - 15e3) < abs(plain - 15e3)
    assert modified < 15e3 * 1.1  # the added losses do not overshoot


def test_modified_bpm_keeps_the_yield_force(built_plain, built_modified):
    assert built_modified.max_yield_force_N == pytest.approx(built_plain.max_yield_force_N)


# --- the plot -------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("device", ["built", "study"])
def test_plot_curves_writes_a_png(tmp_path, device):
    out = tmp_path / "plots" / f"{device}.png"
    summary = plot_curves(device, out)
    assert out.stat().st_size > 1000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(summary["models"]) == {"empirical", "bpm", "bpm-modified"}
    assert (summary["models"]["empirical"] is None) == (device == "study")
    assert summary["models"]["bpm"]["passive_force_at_8_m_s_N"] > 0
