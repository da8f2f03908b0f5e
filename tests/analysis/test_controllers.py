"""Analysis-mode controllers: what each promises, checked on the plant."""
from __future__ import annotations

import functools

import pytest

from mrseat.analysis import controllers
from mrseat.analysis.controllers import plan
from mrseat.analysis.run import result_record, simulate
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import build
from mrseat.tuning.optimal import optimise_cubic


@functools.lru_cache(maxsize=None)
def sim(scenario, controller, overrides=()):
    settings = load_step_settings()
    case = build(scenario, dict(overrides))
    controller_plan = plan(controller, case, settings)
    return case, result_record(case, controller_plan, simulate(case, controller_plan, settings), settings)


RIGID6 = (("occupant", "50th-male-rigid"), ("v0", 6.0))


@pytest.mark.slow
def test_oc_cubic_beats_ttc_and_respects_the_physical_bound(monkeypatch):
    """The cubic profile keeps the stroke within S, never peaks above constant-yield TTC (it is seeded
    with it), and cannot beat the constant-load bound E/S of a rigid body."""
    # 20 generations of the search instead of the 60 of `mrseat sim` (75-130 s): each assertion holds after any
    # number of them (the population starts with the TTC solution and differential evolution keeps its best), and
    # at 20 the peak is already 18 % under TTC's (4.14 kN against 5.03 kN; 3.84 kN after 60, E/S = 3.81 kN).
    monkeypatch.setattr(controllers, "optimise_cubic", functools.partial(optimise_cubic, max_generations=20))
    case, cubic = sim("sink-rate", "oc-cubic", RIGID6)
    _, ttc = sim("sink-rate", "ttc-rc", RIGID6)
    assert cubic["stroke_m"] <= case.stroke_m * 1.001 and not cubic["end_stop_impact"]
    assert cubic["peak_stroking_load_N"] <= ttc["peak_stroking_load_N"] * 1.001
    assert cubic["peak_stroking_load_N"] >= 0.98 * case.energy_to_absorb_J / case.stroke_m


def test_cslc_holds_the_limit_load():
    case, r = sim("sink-rate", "cslc", RIGID6)
    assert r["peak_stroking_load_N"] == pytest.approx(case.limit_load_N, rel=1e-3)
    assert r["load_uniformity"] > 0.98


def test_oc_uses_the_stroke_with_a_flat_load():
    case, r = sim("sink-rate", "oc", RIGID6)
    assert r["stroke_m"] == pytest.approx(case.stroke_m, rel=0.01)
    assert r["peak_stroking_load_N"] == pytest.approx(case.energy_to_absorb_J / case.stroke_m, rel=1e-3)


def test_ttc_soft_landing_rigid():
    case, r = sim("sink-rate", "ttc-rc", RIGID6)
    assert r["stroke_m"] == pytest.approx(case.stroke_m, rel=2e-3)
    assert not r["end_stop_impact"] and r["yield_force_N"] > 0


def test_passive_and_fixed_current_order():
    """More current, less stroke."""
    _, passive = sim("drop-tower", "passive")
    settings = load_step_settings()
    case = build("drop-tower")
    strokes = []
    for current in (1.0, 3.0):
        p = plan("fixed-current", case, settings, current)
        strokes.append(result_record(case, p, simulate(case, p, settings), settings)["stroke_m"])
    assert passive["stroke_m"] > strokes[0] > strokes[1]
