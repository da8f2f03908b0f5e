"""Analysis-mode controllers (SPEC.md §4, continuous time, exact knowledge, no sensing or lag).

Each turns a scenario into a yield-force law F_MR(t, stroke, v_rel) for the plant:
  passive        0 A
  fixed-current  F_MR(I) for a given current
  cslc           F_MR = F_DL - F_V(v) - F_FR - F_acc(s), clamped: the stroking load held at F_DL
  oc             the same with the threshold F_D = E / S (E = kinetic energy + work of gravity over S)
  ttc-rc         constant yield force solved for a soft landing of the rigid lumped body
  ttc-cc         constant yield force solved with the compliant occupant itself
  oc-cubic       cubic yield profile in stroke minimising the peak load (solved on the rigid body)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..physics.integrate import StepSettings, YieldLaw
from ..physics.scenarios import InputError, Scenario, rigid_equivalent
from ..tuning.optimal import optimise_cubic
from ..tuning.ttc import solve_constant_yield

CONTROLLERS = ("passive", "fixed-current", "cslc", "ttc-rc", "ttc-cc", "oc", "oc-cubic")


@dataclass(frozen=True)
class Plan:
    controller: str
    law: YieldLaw
    yield_force_N: float | None  # the constant solved by TTC, else None
    target_load_N: float | None  # the stroking load a force-tracking scheme holds
    details: dict[str, Any] = field(default_factory=dict)


def _load_tracking(scenario: Scenario, target_N: float) -> YieldLaw:
    device = scenario.system.device
    precharge = scenario.system.precharge_Pa

    def law(t, stroke_m, rel_velocity_m_s):
        return (target_N - device.law.viscous_force_N(rel_velocity_m_s) - device.seal_friction_N
                - device.accumulator_force_N(stroke_m, precharge))

    return law


def _constant(value_N: float) -> YieldLaw:
    return lambda t, stroke_m, rel_velocity_m_s: np.full_like(stroke_m, value_N)


def plan(controller: str, scenario: Scenario, settings: StepSettings, current_A: float | None = None) -> Plan:
    if controller not in CONTROLLERS:
        raise InputError("--controller", f"{controller!r} is not one of {list(CONTROLLERS)}")
    if (current_A is not None) != (controller == "fixed-current"):
        raise InputError("--current", "is required by --controller fixed-current and applies to no other controller")
    law = scenario.system.device.law
    if controller == "passive":
        return Plan(controller, _constant(0.0), None, None)
    if controller == "fixed-current":
        if current_A is None or not np.isfinite(current_A) or not 0.0 <= current_A <= law.max_current_A:
            raise InputError("--current", f"{current_A!r} is outside the allowed range [0, {law.max_current_A:g}] A")
        force = float(law.yield_force_N(current_A))
        return Plan(controller, _constant(force), None, None, {"current_A": current_A, "yield_N": force})
    if controller == "cslc":
        return Plan(controller, _load_tracking(scenario, scenario.limit_load_N), None, scenario.limit_load_N)
    if controller == "oc":
        target = scenario.energy_to_absorb_J / scenario.stroke_m
        return Plan(controller, _load_tracking(scenario, target), None, target,
                    {"energy_to_absorb_J": scenario.energy_to_absorb_J})
    if controller in ("ttc-rc", "ttc-cc"):
        rigid = solve_constant_yield(rigid_equivalent(scenario.system), scenario.v0_m_s, scenario.stroke_m, settings)
        solution = rigid if controller == "ttc-rc" else solve_constant_yield(
            scenario.system, scenario.v0_m_s, scenario.stroke_m, settings, guess_N=rigid.yield_N)
        return Plan(controller, _constant(solution.yield_N), solution.yield_N, None,
                    {"design_model": "rigid" if controller == "ttc-rc" else "compliant",
                     "design_stroke_m": solution.stroke_m, "feasible": solution.feasible, "note": solution.note})
    rigid_system = rigid_equivalent(scenario.system)
    start = solve_constant_yield(rigid_system, scenario.v0_m_s, scenario.stroke_m, settings)
    cubic = optimise_cubic(rigid_system, scenario.v0_m_s, scenario.stroke_m, settings,
                           start_N=start.yield_N if start.feasible else None)
    shape = cubic.profile
    scale = 1.0
    if not scenario.system.occupant.rigid:
        # The shape is optimised on the rigid body; its scale is then solved on the compliant occupant
        # (as ttc-cc does for the constant) so that occupant also lands at the end of the stroke.
        scaled_family = lambda scales: (lambda t, s, v: scales * shape.yield_N(s))  # noqa: E731
        scale = solve_constant_yield(scenario.system, scenario.v0_m_s, scenario.stroke_m, settings, guess_N=1.0,
                                     tolerance_N=2e-4, law_of=scaled_family, upper=2.0).yield_N
    return Plan(controller, lambda t, s, v: scale * shape.yield_N(s), None, None,
                {"design_model": "rigid shape, scaled for the occupant", "cubic_coefficients_N":
                 [scale * c for c in shape.coefficients_N], "cubic_variable": "x = stroke / usable stroke",
                 "scale_for_occupant": scale, "design_peak_load_N": cubic.peak_load_N,
                 "design_stroke_m": cubic.stroke_m, "generations": cubic.generations})
