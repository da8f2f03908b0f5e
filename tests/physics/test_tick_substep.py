"""The actuated plant's per-tick substep (plant.c mrs_plant_substeps, used by ActuatedPlant.tick and native_loop.c).

Each control tick holds its duty; the field-equivalent current over the tick is bounded from the tick's start state
(the coil and the field are first order), and the RK4 stability cap of substep_for is taken with the largest yield
at or below that bound instead of the device's largest. Here: the bound holds (the yields a tick integrates, at its
own step and at a step 100 times finer, never exceed it, whatever the state and duty, a hardware fault's included),
the step is the configured one capped by 2 / rate on the record grid, the old rule comes back when the bound cannot
be used, and a tick that is not a whole number of record intervals records as it did before.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from mrseat.physics import native
from mrseat.physics.actuated import ActuatedPlant
from mrseat.physics.integrate import substep_for
from mrseat.physics.scenarios import build

TICK_S = 5e-4  # 2 kHz, CTL_RATE_HZ's default
SYSTEMS = {
    "sink-rate 4-DOF, study device (BPM tables)": lambda: build("sink-rate", {"v0": 8.0}).system,
    "sink-rate 95th, built device (empirical fit)": lambda: build("sink-rate", {"occupant": "95th-male",
                                                                               "device": "built"}).system,
    "drop tower, rigid payload": lambda: build("drop-tower", {}).system,
}
YIELD = native.COLUMN["yield_N"]


def state_of(system, current_A: float, field_A: float, v_rel: float = -0.001) -> np.ndarray:
    """A stroking state (the seat near sticking, where the tanh term is stiffest) with the coil's two states."""
    nb = system.n_bodies
    y = replace(system, pulse=None).initial_state(0.0, 1)
    y[:nb, 0] = -0.1
    y[nb:2 * nb, 0] = v_rel
    return np.ascontiguousarray(np.vstack([y, [[current_A], [field_A]]]))


def largest_yield_N(system, state: np.ndarray, duty: float, substeps: int, dt: float) -> float:
    """The largest yield force at the substep starts of a tick of `substeps` steps of dt (and at its end)."""
    y = state.copy()
    _, rows, end = native.tick(native.pack(system), 0.0, native.ActuatedState(y, system.n_state), substeps, dt,
                               duty, 1)
    return float(max(np.max(rows[:, YIELD]), end[YIELD]))


@pytest.mark.parametrize("name", list(SYSTEMS))
@hsettings(max_examples=25, deadline=None)
@given(duty=st.floats(-1.0, 1.0), current=st.floats(-6.0, 6.0), field=st.floats(0.0, 6.0),
       sag=st.sampled_from([1.0, 0.8, 0.5, 0.0]))
def test_the_yield_over_the_tick_stays_below_the_bound(name, duty, current, field, sag, settings):
    """Any start state and duty (sag: a supply sag or an open or shorted coil changes the duty the coil sees, which
    is what the bound is computed from): the tick at its own step and at 1/100 of it stays at or below the bound."""
    system = SYSTEMS[name]()
    plant_duty = duty * sag
    state = state_of(system, current, field)
    configured = settings.substep_rigid_s if system.occupant.rigid else settings.substep_s
    packed = native.pack(system)
    steps, dt, every, bound_N = native.substeps(packed, native.ActuatedState(state.copy(), system.n_state),
                                                plant_duty, TICK_S, settings.record_interval_s, configured)
    assert steps * dt == pytest.approx(TICK_S, rel=1e-12) and every * dt == pytest.approx(settings.record_interval_s,
                                                                                          rel=1e-12)
    assert bound_N <= system.device.law.max_yield_force_N
    assert largest_yield_N(system, state, plant_duty, steps, dt) <= bound_N
    assert largest_yield_N(system, state, plant_duty, 100 * steps, dt / 100.0) <= bound_N
    # the step: the configured one capped by RK4's bound on the tanh term at that yield, on the record grid
    device = system.device
    rate = device.tanh_sharpness_s_per_m * (bound_N + device.seal_friction_N) / float(system.masses_kg[0, 0])
    assert dt <= min(configured, 2.0 / rate) * (1.0 + 1e-12)
    assert every == int(np.ceil(settings.record_interval_s / min(configured, 2.0 / rate) - 1e-9))  # the longest


def test_a_held_duty_within_reach_gives_the_configured_step(settings):
    """The bench case's regime (a 50th male stroking at ~4 kN): 50 us, where F_MR,max would have forced 25 us."""
    system = build("sink-rate", {"v0": 7.5, "occupant": "50th-male"}).system
    assert substep_for(system, settings) == pytest.approx(25e-6)  # the old rule's step, from F_MR,max
    state = state_of(system, 1.5, 1.5)
    steps, dt, every, bound_N = native.substeps(native.pack(system), native.ActuatedState(state, system.n_state),
                                                0.26, TICK_S, settings.record_interval_s, settings.substep_s)
    assert (steps, every) == (10, 2) and dt == pytest.approx(50e-6)
    assert 0.0 < bound_N < 0.5 * system.device.law.max_yield_force_N
    # full duty from a magnetised coil: the bound reaches far enough that the step comes back to 25 us
    hot = state_of(system, 5.0, 5.0)
    steps, dt, _, _ = native.substeps(native.pack(system), native.ActuatedState(hot, system.n_state), 1.0, TICK_S,
                                      settings.record_interval_s, settings.substep_s)
    assert dt == pytest.approx(25e-6)


def test_without_a_usable_bound_the_step_is_the_old_rules(settings):
    """A field lag or coil time constant within 10 substeps: the stage argument does not hold, F_MR,max is taken,
    and the step is ActuatedPlant's old one (substep_for's, a whole number of them a tick), bit for bit."""
    base = build("sink-rate", {"v0": 7.5, "occupant": "50th-male"}).system
    for coil in (replace(base.device.coil, field_lag_s=2e-4), replace(base.device.coil, inductance_H=2.4e-3)):
        system = replace(base, device=replace(base.device, coil=coil))
        state = state_of(system, 0.0, 0.0)
        steps, dt, every, bound_N = native.substeps(native.pack(system), native.ActuatedState(state, system.n_state),
                                                    0.0, TICK_S, settings.record_interval_s, settings.substep_s)
        old_steps = int(np.ceil(TICK_S / substep_for(system, settings) - 1e-9))
        assert bound_N == system.device.law.max_yield_force_N
        assert (steps, dt, every) == (old_steps, TICK_S / old_steps, max(1, int(round(settings.record_interval_s /
                                                                                      (TICK_S / old_steps)))))


@pytest.mark.parametrize("rate_hz", [3000.0, 1500.0, 700.0])
def test_a_tick_of_no_whole_number_of_record_intervals_records_as_before(rate_hz, settings):
    """A tick that is not a whole number of record intervals (3 kHz: 333 us over a 100 us grid): records restart at
    each tick's start, every round(record_interval / dt) substeps, so their spacing is within half a substep of the
    record interval; no tick writes more than native.records_per_tick rows."""
    system = build("sink-rate", {"v0": 7.5, "occupant": "50th-male"}).system
    tick_s = 1.0 / rate_hz
    y0 = state_of(system, 1.0, 1.0, v_rel=-6.0)
    plant = ActuatedPlant(system, y0[:system.n_state], tick_s, settings, system.gravity_ms2, 1.0)
    plant.state[plant.n + 1, 0] = 1.0
    capacity = native.records_per_tick(tick_s, settings.record_interval_s)
    for k in range(20):
        t0 = plant.t_s
        rows = plant.tick(0.4 if k % 2 else 1.0)
        assert 1 <= len(rows) <= capacity
        spacing = np.diff(np.concatenate([rows[:, 0], [plant.t_s]]))[:-1]
        assert np.all(np.abs(spacing - settings.record_interval_s) <= 0.5 * plant.dt + 1e-12)
        assert rows[0, 0] == t0 and plant.substeps * plant.dt == pytest.approx(tick_s, rel=1e-12)


def test_records_per_tick():
    assert native.records_per_tick(5e-4, 1e-4) == 5
    assert native.records_per_tick(1e-3, 1e-4) == 10
    assert native.records_per_tick(1.0 / 3000.0, 1e-4) == 7  # 2 x 3.33 + 1: the bound of the general case


def test_actuated_plant_ticks_as_control_tick(settings):
    """ActuatedPlant.tick is native.control_tick (the one call every --impl makes), and reports its step."""
    system = build("sink-rate", {"v0": 7.5, "occupant": "50th-male"}).system
    y0 = state_of(system, 1.5, 1.5, v_rel=-5.0)
    plant = ActuatedPlant(system, y0[:system.n_state], TICK_S, settings, system.gravity_ms2, 1.5)
    plant.state[plant.n + 1, 0] = 1.5
    mine = plant.state.copy()
    packed = native.pack(system)
    t_s = 0.0
    for duty in (0.3, float("nan"), 1.0, -2.0):
        held = min(max(duty, -1.0), 1.0) if duty == duty else 0.0
        expected = native.substeps(packed, native.ActuatedState(mine.copy(), system.n_state), held, TICK_S,
                                   settings.record_interval_s, settings.substep_s)
        rows = plant.tick(duty)
        t_s, reference, _ = native.control_tick(packed, t_s, native.ActuatedState(mine, system.n_state), TICK_S,
                                                settings.record_interval_s, settings.substep_s, held)
        assert (plant.substeps, plant.dt) == expected[:2] and plant.t_s == t_s
        np.testing.assert_array_equal(plant.state, mine)
        np.testing.assert_array_equal(rows, reference)
