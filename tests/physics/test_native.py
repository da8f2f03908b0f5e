"""The compiled plant (physics/native, plant.c) against the numpy kernel it mirrors (physics/plant.py).

Every occupant law, every force law, every floor pulse and the coil: one control tick of the actuated plant
from a perturbed state, compared with the same RK4 written in numpy over Kernel.rates (the reference), to
1e-12 relative. Then the refusals: a layout check, unsupported parts, wrong state sizes. Last, metrics.c's
HIC and DRI against physics/injury.py.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from mrseat.physics import injury, native
from mrseat.physics.absorber import VISCOUS_TABLE_MAX_M_S
from mrseat.physics.integrate import rk4_step, substep_for
from mrseat.physics.occupant import load_occupant
from mrseat.physics.plant import SeatSystem
from mrseat.physics.pulse import Constant, Shifted
from mrseat.physics.scenarios import build


def numpy_tick(system: SeatSystem, t: float, state: np.ndarray, substeps: int, dt: float, duty: float):
    """ActuatedPlant.tick as it was in numpy: the reference for native.tick."""
    kernel = system.kernel()
    law, coil, n = system.device.law, system.device.coil, system.n_state

    def f(time, Y):
        dy, out = kernel.rates(time, Y[:n], law.yield_force_N(Y[n + 1]))
        dY = np.empty_like(Y)
        dY[:n] = dy
        dY[n] = coil.current_rate_A_per_s(Y[n], duty)
        dY[n + 1] = coil.field_rate_A_per_s(Y[n + 1], Y[n])
        return dY, out

    rows = []
    for _ in range(substeps):
        nxt, out = rk4_step(f, t, state, dt)
        rows.append([t, out.stroke_m[0], out.rel_velocity_m_s[0], out.damper_N[0], out.accumulator_N[0],
                     out.end_stop_N[0], out.yield_N[0], out.lumbar_N[0], out.floor_accel_ms2[0], state[n, 0],
                     *out.accel_ms2[:, 0]])
        state, t = nxt, t + dt
    return t, state, np.array(rows)


def perturbed_state(system: SeatSystem, rng: np.random.Generator, stroke_m: float, v_rel: float) -> np.ndarray:
    """A state inside the stroke (or past an end) with the occupant's links stretched and moving."""
    nb = system.n_bodies
    y = replace(system, pulse=None).initial_state(0.0, 1)
    y[:nb, 0] = -stroke_m + 0.01 * rng.standard_normal(nb) * (np.arange(nb) > 0)
    y[nb:2 * nb, 0] = v_rel + 0.5 * rng.standard_normal(nb) * (np.arange(nb) > 0)
    y[2 * nb + 1, 0] = -0.3
    return np.ascontiguousarray(np.vstack([y, [[2.5], [1.7]]]))


SYSTEMS = {
    "sink-rate 4-DOF, study device (BPM tables)": lambda: build("sink-rate", {"v0": 8.0}).system,
    "sink-rate 4-DOF, modified BPM": lambda: build("sink-rate", {"absorber_model": "bpm-modified"}).system,
    "drop tower, rigid, built device (empirical)": lambda: build("drop-tower", {}).system,
    "sled, half-sine pulse shifted": lambda: (lambda s: replace(s, pulse=Shifted(s.pulse, 0.004)))(
        build("sled", {}).system),
    "far 27.562, triangle pulse, 4-DOF": lambda: build("far-27-562", {}).system,
    "falling carriage, constant floor acceleration": lambda: replace(build("drop-tower", {}).system,
                                                                     pulse=Constant(-8.5)),
    "liu occupant (liu-seat, liu-spine, linear-zeta)": lambda: build("sink-rate", {"occupant": "liu-50th"}).system,
    "patil occupant (cubic links, lumbar from a mass)": lambda: build("sink-rate", {"occupant": "patil-50th"}).system,
    "95th male scaled": lambda: build("sink-rate", {"occupant": "95th-male"}).system,
}


@pytest.mark.parametrize("name", list(SYSTEMS))
@pytest.mark.parametrize("stroke_m, v_rel", [(0.05, -6.0), (0.2, -0.002), (-0.001, 0.4), (0.45, -2.0)])
def test_tick_equals_the_numpy_kernel(name, stroke_m, v_rel, settings):
    system = SYSTEMS[name]()
    rng = np.random.default_rng(1)
    state = perturbed_state(system, rng, stroke_m, v_rel)
    dt = substep_for(system, settings) / 4.0  # small enough for any state we start from
    t0 = 0.002
    t_ref, y_ref, rows_ref = numpy_tick(system, t0, state.copy(), 5, dt, 0.6)
    packed = native.pack(system)
    y = state.copy()
    t, rows, end_row = native.tick(packed, t0, native.ActuatedState(y, system.n_state), 5, dt, 0.6, 1)
    assert t == t_ref
    np.testing.assert_allclose(y, y_ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(y_ref)))
    scale = np.max(np.abs(rows_ref), axis=0)
    np.testing.assert_allclose(rows, rows_ref, rtol=1e-12, atol=1e-12 * np.max(scale))
    row = native.outputs(packed, t, native.ActuatedState(y, system.n_state))
    assert row[native.COLUMN["coil_current_A"]] == y[system.n_state, 0]
    np.testing.assert_array_equal(end_row, row)  # the tick's end row is outputs() at its end state


def test_record_every_picks_the_substeps(settings):
    system = build("drop-tower", {}).system
    state = perturbed_state(system, np.random.default_rng(0), 0.05, -5.0)
    n = system.n_state
    all_rows = native.tick(native.pack(system), 0.0, native.ActuatedState(state.copy(), n), 6, 1e-5, 0.0, 1)[1]
    every_third = native.tick(native.pack(system), 0.0, native.ActuatedState(state.copy(), n), 6, 1e-5, 0.0, 3)[1]
    np.testing.assert_array_equal(every_third, all_rows[[0, 3]])


@hsettings(max_examples=30, deadline=None)
@given(duty=st.floats(-3.0, 3.0), current=st.floats(-10.0, 10.0), field=st.floats(-1.0, 10.0))
def test_coil_and_field_follow_the_numpy_laws(duty, current, field):
    """The coil rate with any duty (clipped to [-1, 1]) and the field lag, through the yield law's clip."""
    system = build("drop-tower", {}).system
    state = perturbed_state(system, np.random.default_rng(2), 0.1, -3.0)
    n = system.n_state
    state[n, 0], state[n + 1, 0] = current, field
    _, y_ref, rows_ref = numpy_tick(system, 0.0, state.copy(), 2, 2e-6, float(np.clip(duty, -1.0, 1.0)))
    y = state.copy()
    _, rows, _ = native.tick(native.pack(system), 0.0, native.ActuatedState(y, n), 2, 2e-6, duty, 1)
    np.testing.assert_allclose(y[n:], y_ref[n:], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rows, rows_ref, rtol=1e-12, atol=1e-9)


def test_a_batched_occupant_is_packed_per_drop(settings):
    """pack(system, j) takes drop j's masses and link parameters of a batch of scaled occupants."""
    from mrseat.physics.sweep import sweep_system

    batch = sweep_system(np.array([54.0, 101.0]))
    single = sweep_system(np.array([101.0]))
    a, b = native.pack(batch, 1).struct, native.pack(single).struct
    assert list(a.mass_kg) == list(b.mass_kg)
    assert [list(r) for r in a.link_param] == [list(r) for r in b.link_param]


def test_unsupported_parts_are_refused():
    system = build("drop-tower", {}).system

    class Odd:
        def accel_ms2(self, t):
            return 0.0

    with pytest.raises(native.Unsupported, match="floor pulse Odd"):
        native.pack(replace(system, pulse=Odd()))
    with pytest.raises(native.Unsupported, match="force law"):
        native.pack(replace(system, device=replace(system.device, law=object())))


def test_wrong_state_size_is_refused():
    system = build("drop-tower", {}).system
    packed = native.pack(system)
    with pytest.raises(native.NativeError, match="contiguous float64"):
        native.ActuatedState(np.zeros(3), system.n_state)
    with pytest.raises(native.NativeError, match="contiguous float64"):
        native.ActuatedState(np.zeros(system.n_state + 2, dtype=np.float32), system.n_state)
    with pytest.raises(native.NativeError, match="refused"):
        native.tick(packed, 0.0, native.ActuatedState(np.zeros(system.n_state + 2), system.n_state), 0, 1e-5, 0.0, 1)


def test_a_speed_beyond_the_viscous_table_is_an_error_not_a_clamp():
    system = build("sink-rate", {}).system  # study device: tabulated to VISCOUS_TABLE_MAX_M_S (60 m/s)
    state = perturbed_state(system, np.random.default_rng(0), 0.05, -1.5 * VISCOUS_TABLE_MAX_M_S)
    with pytest.raises(native.NativeError, match="beyond the viscous table"):
        native.tick(native.pack(system), 0.0, native.ActuatedState(state, system.n_state), 1, 1e-6, 0.0, 1)


def test_rigid_occupant_from_config_packs_no_links():
    occupant = load_occupant("50th-male-rigid")
    system = replace(build("sink-rate", {}).system, occupant=occupant)
    packed = native.pack(system).struct
    assert packed.n_bodies == 1 and packed.n_links == 0 and packed.lumbar_link == -1


def test_sources_are_cppcheck_clean():
    """plant.c and metrics.c keep the firmware's static-analysis bar (they are built with -Werror at load)."""
    import shutil
    import subprocess

    if shutil.which("cppcheck") is None:
        pytest.skip("cppcheck is not installed (apt-get install cppcheck)")
    proc = subprocess.run(["cppcheck", "--std=c99", "--enable=warning,style,performance,portability",
                           "--error-exitcode=1", "--quiet", *map(str, native.SOURCES)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


# ---- metrics.c against physics/injury.py ---------------------------------------------------------------------

def _pulse_g(n: int, peak_g: float, width: int, start: int, noise_g: float, seed: int) -> np.ndarray:
    """A half-sine head or seat pulse with noise and a rebound, as a drop's record looks."""
    k = np.arange(n)
    inside = (k >= start) & (k < start + width)
    signal = np.where(inside, peak_g * np.sin(np.pi * (k - start) / max(width, 1)), 0.0)
    signal -= 0.3 * peak_g * np.exp(-((k - start - 1.3 * width) / max(width / 4, 1)) ** 2)
    return signal + np.random.default_rng(seed).normal(0.0, noise_g, n)


@hsettings(max_examples=60)
@given(n=st.integers(1, 2500), peak=st.floats(0.0, 300.0), width=st.integers(1, 800), start=st.integers(0, 1500),
       noise=st.floats(0.0, 20.0), seed=st.integers(0, 2**16), dt=st.sampled_from([1e-4, 1e-4 / 3, 5e-5, 1e-3]))
def test_hic_and_dri_equal_injury(n, peak, width, start, noise, seed, dt):
    """The compiled HIC and DRI equal injury.hic and injury.dri (the references) on any record."""
    accel_g = _pulse_g(n, peak, width, start, noise, seed)
    hic = native.hic(accel_g, dt, 0.015)
    assert hic == pytest.approx(injury.hic(accel_g, dt, 0.015)[0], rel=1e-12, abs=1e-12)
    seat_ms2 = accel_g * 9.80665
    assert native.dri(seat_ms2, dt, 52.9, 0.224) == pytest.approx(injury.dri(seat_ms2, dt, 52.9, 0.224),
                                                                   rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("call", [
    lambda: native.hic(np.array([]), 1e-4, 0.015),
    lambda: native.hic(np.array([1.0, np.nan]), 1e-4, 0.015),
    lambda: native.hic(np.ones((2, 3)), 1e-4, 0.015),
    lambda: native.hic(np.ones(3), 0.0, 0.015),
    lambda: native.hic(np.ones(3), 1e-4, -1.0),
    lambda: native.dri(np.array([np.inf]), 1e-4, 52.9, 0.224),
])
def test_metric_refusals(call):
    with pytest.raises(native.NativeError):
        call()


def test_metrics_c_refuses_bad_arguments():
    """metrics.c's own checks, below the Python wrappers: sizes, window and step, null pointers."""
    import ctypes

    lib = native.library()
    accel, scratch, out = np.ones(8), np.empty(32), ctypes.c_double()
    mode = np.zeros(8)
    a, w, m = accel.ctypes.data, scratch.ctypes.data, mode.ctypes.data
    for n, dt, lag, ptr in ((0, 1e-4, 0, a), (8, 1e-4, 8, a), (8, 1e-4, -1, a), (8, 0.0, 3, a), (8, np.nan, 3, a),
                            (8, 1e-4, 3, None)):
        assert lib.mrs_hic(ptr, n, dt, lag, w, ctypes.byref(out)) == native.BAD_ARGUMENT, (n, dt, lag)
    assert lib.mrs_hic(a, 8, 1e-4, 7, None, ctypes.byref(out)) == native.BAD_ARGUMENT
    assert lib.mrs_hic(a, 8, 1e-4, 7, w, None) == native.BAD_ARGUMENT
    assert lib.mrs_hic(a, 8, 1e-4, 7, w, ctypes.byref(out)) == native.OK
    assert lib.mrs_dri_peak(a, 0, m, ctypes.byref(out)) == native.BAD_ARGUMENT
    assert lib.mrs_dri_peak(None, 8, m, ctypes.byref(out)) == native.BAD_ARGUMENT
    assert lib.mrs_dri_peak(a, 8, None, ctypes.byref(out)) == native.BAD_ARGUMENT
    assert lib.mrs_dri_peak(a, 8, m, ctypes.byref(out)) == native.OK


def test_dri_refuses_a_bad_model():
    with pytest.raises(ValueError, match="DRI model"):
        native.dri(np.ones(5), 1e-4, 52.9, 1.5)
