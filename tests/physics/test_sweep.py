"""The batched sink-rate sweep: equal to single runs, independent of workers and chunk, energy-consistent,
resolved at its substep even through an end-stop impact.

Small batches only (a 4-DOF drop is 2 000-8 000 RK4 steps); timings belong in bench/bench_physics.py.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from mrseat.analysis.run import energy_balance, stroking_metrics
from mrseat.physics import injury
from mrseat.physics.integrate import load_step_settings, run, substep_for
from mrseat.physics.scenarios import build
from mrseat.physics.sweep import METRICS, rigid_closed_form_yield_N, sink_rate_sweep, sweep_system, trace_metrics

# 5th female and 95th male at 5 and 10 m/s with the plausible yields, then a yield force too low for the
# stroke (into the end stop) and a command above F_MR,max (clipped by the plant).
MASS = np.array([54.0, 101.0, 75.0, 90.0])
V0 = np.array([5.0, 10.0, 9.0, 10.0])


@pytest.fixture(scope="module")
def step_settings():
    return load_step_settings()


@pytest.fixture(scope="module")
def yields():
    forces = rigid_closed_form_yield_N(MASS, V0, target_fraction=0.9)
    forces[2] = 2500.0
    forces[3] = 1e6
    return forces


@pytest.fixture(scope="module")
def reference(yields):
    """Four drops, metrics computed three at a time."""
    return sink_rate_sweep(MASS, V0, yields, workers=1, chunk=3)


def test_sweep_equals_single_runs(reference, yields, step_settings):
    """Each drop equals a single numpy `run` of it to rounding (the sweep integrates in the compiled plant),
    each at the substep its own yield allows (drops 0 and 2 at the configured step, drop 1 at the tanh cap)."""
    criteria = injury.load_criteria()
    scenario = build("sink-rate", {})
    steps = [substep_for(sweep_system(MASS[i:i + 1]), step_settings, yields[i]) for i in (0, 1, 2)]
    assert steps[0] == steps[2] == step_settings.substep_s > steps[1]
    for i in (0, 1, 2):
        system = sweep_system(MASS[i:i + 1])
        trace = run(system, lambda t, s, v, f=yields[i]: np.full_like(s, f), V0[i], 1, step_settings,
                    max_yield_N=yields[i])
        assert trace.t_s[1] == pytest.approx(step_settings.record_interval_s, rel=1e-12)
        single = trace_metrics(system, trace, step_settings, criteria)
        for name in METRICS:
            assert reference[name][i] == pytest.approx(single[name][0], rel=1e-12, abs=1e-12), (i, name)

        signals = {key: value[0] for key, value in trace.signals.items()}
        stroking = stroking_metrics(trace.t_s, signals, scenario.stroke_m, system.stroke_limit_m,
                                    step_settings.stopped_speed_m_s, 1.0)
        metrics = injury.assess(trace.t_s, signals["pelvis_accel_ms2"], signals["chest_accel_ms2"],
                                signals["head_accel_ms2"], signals["lumbar_N"], signals["seat_accel_ms2"], criteria)
        balance = energy_balance(replace(scenario, system=system), trace)
        expected = {"stroke_m": stroking["stroke_m"], "t_stop_s": stroking["t_stop_s"],
                    "peak_stroking_load_N": stroking["peak_stroking_load_N"],
                    "pelvis_peak_g": metrics["pelvis_peak_g"], "chest_peak_g": metrics["chest_peak_g"],
                    "lumbar_peak_N": metrics["lumbar_peak_N"], "hic15": metrics["hic15"], "dri": metrics["dri"],
                    "energy_absorbed_J": balance["absorber_dissipated_J"], "duration_s": float(trace.t_s[-1])}
        for name, value in expected.items():
            assert reference[name][i] == pytest.approx(value, rel=1e-12, abs=1e-12), (i, name)
        assert reference["energy_balance_error"][i] == pytest.approx(balance["relative_error"], rel=1e-9, abs=1e-15)
        assert bool(reference["settled"][i]) == bool(trace.stopped[0])


def test_end_stop_impacts_are_resolved_at_the_sweeps_substep(tmp_path):
    """Drops with too little yield for the stroke strike the end stop, a one-sided contact where RK4 is only
    first-order accurate: at the configured substep (50 us for these yields) their metrics stay within the
    figures config/plant.toml states of the same drops at 2.5 us (measured 2026-12-15: body peaks 1e-3, HIC 7e-4,
    DRI 6.3e-3, stroke 7e-5, t_stop one record)."""
    import shutil

    from mrseat.config import config_dir

    fine = tmp_path / "config"
    shutil.copytree(config_dir(), fine)
    plant = fine / "plant.toml"
    text = plant.read_text()
    assert 'substep = "50 us"' in text
    plant.write_text(text.replace('substep = "50 us"', 'substep = "2.5 us"'))
    mass, v0, force = np.array([75.0, 60.0, 101.0]), np.array([9.0, 10.0, 10.0]), np.array([2500.0, 3000.0, 3000.0])
    coarse, reference = sink_rate_sweep(mass, v0, force), sink_rate_sweep(mass, v0, force, config=fine)
    assert np.all(reference["stroke_m"] > 16 * 0.0254)  # every drop reaches the end stop
    tolerance = {"stroke_m": 2e-4, "pelvis_peak_g": 3e-3, "chest_peak_g": 3e-3, "lumbar_peak_N": 3e-3,
                 "hic15": 3e-3, "dri": 1.5e-2, "energy_absorbed_J": 2e-4, "peak_stroking_load_N": 1e-6}
    for name, rel in tolerance.items():
        np.testing.assert_allclose(coarse[name], reference[name], rtol=rel, err_msg=name)
    assert np.all(np.abs(coarse["t_stop_s"] - reference["t_stop_s"]) <= 1.5e-4)  # one record of 100 us
    assert np.all(np.abs(coarse["energy_balance_error"]) < 1e-5)


def test_workers_and_chunk_do_not_change_the_result(reference, yields):
    two = sink_rate_sweep(MASS, V0, yields, workers=2, chunk=2)
    for name in reference:
        assert np.array_equal(reference[name], two[name]), name


def test_energy_balance_of_every_drop(reference):
    assert np.all(np.abs(reference["energy_balance_error"]) < 0.005)
    assert np.all(reference["settled"])
    assert np.all(reference["energy_absorbed_J"] > 0.0)


def test_plausible_yields_stay_inside_the_stroke(reference):
    """The rigid closed form on 90% of the stroke lands the compliant occupant inside the 16 in stroke."""
    assert np.all(reference["stroke_m"][:2] < 16 * 0.0254)
    assert reference["stroke_m"][2] > 16 * 0.0254  # too little yield force: the end stop is reached


@hsettings(max_examples=3, deadline=None, derandomize=True)
@given(mass=st.floats(54.0, 101.0), v0=st.floats(4.0, 7.0), dv=st.floats(0.5, 2.0),
       yield_N=st.floats(5000.0, 10000.0))
def test_stroke_grows_with_impact_speed(mass, v0, dv, yield_N):
    result = sink_rate_sweep([mass, mass], [v0, v0 + dv], [yield_N, yield_N], chunk=2)
    assert result["stroke_m"][1] > result["stroke_m"][0]


@pytest.mark.parametrize("inputs, message", [
    (([-70.0], [8.0], [5000.0]), "must be > 0"),
    (([70.0], [np.nan], [5000.0]), "NaN"),
    (([70.0, 80.0], [8.0, 9.0, 7.0], [5000.0]), "broadcast"),
])
def test_bad_inputs_are_refused(inputs, message):
    with pytest.raises(ValueError, match=message):
        sink_rate_sweep(*inputs)


def test_rigid_occupant_is_refused():
    with pytest.raises(ValueError, match="rigid"):
        sink_rate_sweep([70.0], [8.0], [5000.0], occupant="50th-male-rigid")
