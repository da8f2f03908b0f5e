"""The fixed-step RK4 plant against closed forms and scipy's adaptive reference; determinism."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mrseat.physics.absorber import Device, LinearBingham, load_device
from mrseat.physics.integrate import run, substep_for
from mrseat.physics.occupant import rigid_payload
from mrseat.physics.plant import SeatSystem
from mrseat.physics.scenarios import build
from mrseat.tuning import bingham
from mrseat.units import G


def linear_device(damping: float, yield_force: float) -> Device:
    base = load_device("built")
    return replace(base, name="linear", model="linear", law=LinearBingham(damping, yield_force), seal_friction_N=0.0,
                   rod_area_m2=0.0, accumulator_stiffness_N_per_m=0.0)


@pytest.mark.parametrize("mass, damping, yield_force, v0", [(80.0, 500.0, 3000.0, 7.0), (70.4, 1200.0, 9000.0, 10.0),
                                                           (150.0, 50.0, 2500.0, 4.0)])
def test_bingham_drop_matches_closed_form(settings, mass, damping, yield_force, v0):
    """A rigid mass on f = c v + f_y with gravity: the trajectory equals the closed form to 1e-6 relative.

    Compared while |v| > 0.3 m/s, where tanh(psi v) equals sgn(v) to machine precision (psi = 100 s/m)."""
    system = SeatSystem(rigid_payload(mass), linear_device(damping, yield_force), 0.0, G, 10.0)
    trace = run(system, lambda t, s, v: np.full_like(s, yield_force), v0, 1, settings)
    t = trace.t_s
    v_rel = trace.signals["rel_velocity_m_s"][0]
    fast = -v_rel > 0.3
    z_exact, v_exact = bingham.drop_trajectory(t[fast], mass, damping, yield_force, v0)
    stroke = trace.signals["stroke_m"][0][fast]
    scale = bingham.drop_stroke(mass, damping, yield_force, v0)
    assert np.max(np.abs(stroke - (-z_exact))) <= 1e-6 * scale
    assert np.max(np.abs(v_rel[fast] - v_exact)) <= 1e-6 * v0
    # and the whole stroke, including the tanh-smoothed stop, within 0.1%
    assert trace.signals["stroke_m"][0].max() == pytest.approx(scale, rel=1e-3)


def reference_max_stroke(system: SeatSystem, yield_N: float, v0: float, t_end: float) -> float:
    """scipy's implicit Radau integrator on the same derivative (B = 1)."""
    kernel = system.kernel()
    shape = (system.n_state, 1)

    def f(t, y):
        return kernel.rates(t, y.reshape(shape), yield_N)[0].ravel()

    y0 = system.initial_state(v0, 1).ravel()
    sol = solve_ivp(f, (0.0, t_end), y0, method="Radau", rtol=1e-8, atol=1e-10, dense_output=True)
    t = np.linspace(0.0, t_end, 20001)
    y = sol.sol(t)
    nb = system.n_bodies
    return float(np.max(y[2 * nb] - y[0]))


@pytest.mark.parametrize("occupant", ["50th-male", "50th-male-rigid"])
def test_rk4_agrees_with_radau_reference(settings, occupant):
    """The fixed substep is accurate: the 4-DOF drop's stroke agrees with Radau to 1e-4 relative."""
    scenario = build("sink-rate", {"occupant": occupant, "v0": 8.0})
    yield_N = 7000.0
    trace = run(scenario.system, lambda t, s, v: np.full_like(s, yield_N), 8.0, 1, settings)
    reference = reference_max_stroke(scenario.system, yield_N, 8.0, float(trace.t_s[-1]))
    assert trace.signals["stroke_m"].max() == pytest.approx(reference, rel=1e-4)


def reference_peaks(system: SeatSystem, yield_N: float, v0: float, t_end: float) -> dict[str, float]:
    """Radau (rtol 1e-9) on the same derivative: the largest stroke and pelvis, chest and lumbar peaks on a
    10 kHz grid of its dense output."""
    kernel = system.kernel()
    shape = (system.n_state, 1)

    def f(t, y):
        return kernel.rates(t, y.reshape(shape), yield_N)[0].ravel()

    sol = solve_ivp(f, (0.0, t_end), system.initial_state(v0, 1).ravel(), method="Radau", rtol=1e-9, atol=1e-11,
                    dense_output=True)
    t = np.linspace(0.0, t_end, int(round(t_end / 1e-4)) + 1)
    out = kernel.rates(0.0, sol.sol(t), yield_N)[1]  # the grid as a batch (no floor pulse: t does not matter)
    occupant = system.occupant
    return {"stroke": float(out.stroke_m.max()), "pelvis": float(out.accel_ms2[occupant.pelvis].max()),
            "chest": float(out.accel_ms2[occupant.chest].max()), "lumbar": float(out.lumbar_N.max())}


@pytest.mark.parametrize("occupant", ["50th-male", "5th-female", "95th-male", "liu-50th", "patil-50th"])
def test_configured_substep_resolves_every_compliant_occupant(settings, occupant):
    """At the configured 4-DOF substep (a yield low enough that the tanh cap does not shorten it), the stroke
    and the body peaks agree with Radau: the occupant's modes, not only the absorber's, are resolved."""
    v0 = 5.5
    scenario = build("sink-rate", {"occupant": occupant, "v0": v0})
    system = scenario.system
    total = float(np.sum(system.masses_kg))
    yield_N = 0.5 * total * v0 ** 2 / (0.8 * scenario.stroke_m) + total * G  # no passive force: strokes < 80%
    assert substep_for(system, settings, yield_N) == settings.substep_s
    trace = run(system, lambda t, s, v: np.full_like(s, yield_N), v0, 1, settings, max_yield_N=yield_N)
    assert trace.signals["stroke_m"].max() < system.stroke_limit_m  # no end-stop impact
    reference = reference_peaks(system, yield_N, v0, float(trace.t_s[-1]))
    sig = trace.signals
    # measured: 1e-8 or better on every occupant (2026-12-15)
    assert sig["stroke_m"].max() == pytest.approx(reference["stroke"], rel=1e-6)
    assert sig["pelvis_accel_ms2"].max() == pytest.approx(reference["pelvis"], rel=1e-6)
    assert sig["chest_accel_ms2"].max() == pytest.approx(reference["chest"], rel=1e-6)
    assert sig["lumbar_N"].max() == pytest.approx(reference["lumbar"], rel=1e-6)


def test_a_yield_above_max_yield_is_refused(settings):
    """run() chose its substep for max_yield_N: a law that commands more would risk the explicit scheme."""
    scenario = build("sink-rate", {})
    with pytest.raises(ValueError, match="above max_yield_N"):
        run(scenario.system, lambda t, s, v: np.full_like(s, 5000.0), 8.0, 1, settings, max_yield_N=3000.0)
    with pytest.raises(ValueError, match="max_yield_N must be"):
        substep_for(scenario.system, settings, float("nan"))


def test_runs_are_bit_identical(settings):
    scenario = build("sink-rate", {"v0": 9.0})
    law = lambda t, s, v: np.full_like(s, 6000.0)  # noqa: E731
    first = run(scenario.system, law, 9.0, 1, settings)
    second = run(scenario.system, law, 9.0, 1, settings)
    assert np.array_equal(first.y_final, second.y_final)
    for key in first.signals:
        assert np.array_equal(first.signals[key], second.signals[key]), key


@pytest.mark.slow
def test_batch_equals_single_runs(settings):
    """One batched call gives the same drops as separate calls."""
    scenario = build("sink-rate", {})
    v0 = np.array([6.0, 8.0, 10.0])
    yields = np.array([5000.0, 6000.0, 7000.0])
    batch = run(scenario.system, lambda t, s, v: yields, v0, 3, settings)
    for i in range(3):
        single = run(scenario.system, lambda t, s, v, y=yields[i]: np.full_like(s, y), v0[i], 1, settings)
        n = single.t_s.size
        np.testing.assert_allclose(batch.signals["stroke_m"][i, :n], single.signals["stroke_m"][0], rtol=0, atol=1e-12)


def test_substep_follows_the_largest_yield(settings):
    """The tanh cap uses the largest yield the run commands: a smaller yield gets a longer step (up to the
    configured one), F_MR,max or more gets the device's bound, and every step divides the record interval."""
    system = build("sink-rate", {}).system
    device = system.device
    steps = [substep_for(system, settings, f) for f in (0.0, 2000.0, 6000.0, 9000.0, device.law.max_yield_force_N,
                                                       1e7)]
    assert steps[0] == steps[1] == settings.substep_s
    assert steps == sorted(steps, reverse=True) and steps[2] < settings.substep_s
    assert steps[-1] == steps[-2] == substep_for(system, settings)
    seat = float(np.min(system.masses_kg[0]))
    for f, dt in zip((6000.0, 9000.0), steps[2:4], strict=True):
        assert dt <= 2.0 / (device.tanh_sharpness_s_per_m * (f + device.seal_friction_N) / seat)
    for dt in steps:
        every = settings.record_interval_s / dt
        assert every == pytest.approx(round(every), abs=1e-9)


def test_substep_respects_stability_bound(settings):
    """A light seat under a sharp tanh gets a smaller step, not a blow-up."""
    light = SeatSystem(rigid_payload(2.0), load_device("built"), 0.0, G, 0.4)
    dt = substep_for(light, settings)
    device = light.device
    assert dt <= 2.0 / (device.tanh_sharpness_s_per_m * device.law.max_yield_force_N / 2.0) + 1e-15
    trace = run(light, lambda t, s, v: np.full_like(s, 2000.0), 5.0, 1, settings)
    assert np.all(np.isfinite(trace.signals["stroke_m"]))
