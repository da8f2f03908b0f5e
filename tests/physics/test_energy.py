"""Energy balance: absorber + occupant dissipation + end stop + storage = kinetic energy + work of gravity (+ floor)."""
from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from mrseat.analysis.controllers import plan
from mrseat.analysis.run import energy_balance, simulate
from mrseat.physics.integrate import load_step_settings, run
from mrseat.physics.scenarios import build


@functools.lru_cache(maxsize=None)
def balance_of(scenario: str, overrides: tuple, controller: str) -> tuple[dict, float]:
    """(energy balance, peak end-stop force N) of a drop, simulated once per process: the passive 95th-male drop
    (10-17 s) serves both tests below. Only these small results are kept, not the traces."""
    settings = load_step_settings()
    case = build(scenario, dict(overrides))
    trace = simulate(case, plan(controller, case, settings), settings)
    return energy_balance(case, trace), float(trace.signals["end_stop_N"].max())


@pytest.mark.parametrize("scenario, overrides, controller", [
    ("sink-rate", {"v0": 10.0}, "cslc"),
    ("sink-rate", {"v0": 7.0, "occupant": "5th-female"}, "oc"),
    pytest.param("sink-rate", {"v0": 9.0, "occupant": "95th-male"}, "passive", marks=pytest.mark.slow),  # end stop
    ("sink-rate", {"v0": 8.0, "occupant": "liu-50th"}, "cslc"),
    ("sink-rate", {"v0": 8.0, "occupant": "patil-50th"}, "cslc"),
    ("drop-tower", {"payload_mass": 154.2, "drop_height": 1.524}, "cslc"),
    ("sled", {"pulse_g": 40.0, "pulse_dv": 12.72}, "cslc"),
    ("far-27-562", {}, "cslc"),
])
def test_energy_balance_within_half_percent(scenario, overrides, controller):
    balance, _ = balance_of(scenario, tuple(sorted(overrides.items())), controller)
    assert abs(balance["relative_error"]) < 0.005, balance
    # dissipation terms never negative: energy is never created
    for key in ("absorber_dissipated_J", "occupant_dissipated_J", "end_stop_dissipated_J"):
        assert balance[key] >= -1e-6 * balance["supplied_J"], (key, balance[key])


@pytest.mark.slow  # the drop above: cached when both run in one process
def test_end_stop_case_really_hits_the_end_stop():
    balance, peak_end_stop_N = balance_of("sink-rate", tuple(sorted({"v0": 9.0, "occupant": "95th-male"}.items())),
                                          "passive")
    assert peak_end_stop_N > 1e4
    assert balance["end_stop_dissipated_J"] > 10.0


@hsettings(max_examples=6, deadline=None)
@given(v0=st.floats(3.0, 10.0), yield_N=st.floats(0.0, 10000.0))
def test_energy_never_created_rigid(settings, v0, yield_N):
    """Whatever the constant yield force, absorbed + dissipated + stored never exceeds what was supplied."""
    case = build("sink-rate", {"v0": v0, "occupant": "50th-male-rigid"})
    trace = run(case.system, lambda t, s, v: np.full_like(s, yield_N), v0, 1, settings)
    terms = case.system.energy_terms(trace.y0, trace.y_final)
    supplied = terms["kinetic_initial_J"] + terms["gravity_work_J"]
    assert terms["absorber_dissipated_J"][0] <= supplied[0] * (1 + 1e-6)
    assert terms["absorber_dissipated_J"][0] >= 0.0
