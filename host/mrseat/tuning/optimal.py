"""Optimal control with a cubic yield profile (SPEC.md §4, "oc-cubic"): the yield force as a cubic
in the stroke, F_MR(s) = p1 x^3 + p2 x^2 + p3 x + p4 with x = s / S, clamped to [0, F_MR,max],
chosen to minimise the peak stroking load subject to the stroke staying within S.

The search is global (scipy's differential evolution, seeded so a run is repeatable) and each
generation is one batched simulation of the whole population.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..physics.integrate import StepSettings, run
from ..physics.plant import SeatSystem


@dataclass(frozen=True)
class CubicProfile:
    coefficients_N: tuple[float, float, float, float]  # p1..p4 on x = s / S
    stroke_scale_m: float  # S
    max_yield_N: float

    def yield_N(self, stroke_m):
        x = np.asarray(stroke_m) / self.stroke_scale_m
        p1, p2, p3, p4 = self.coefficients_N
        return np.clip(((p1 * x + p2) * x + p3) * x + p4, 0.0, self.max_yield_N)


@dataclass(frozen=True)
class CubicSolution:
    profile: CubicProfile
    peak_load_N: float
    stroke_m: float
    generations: int


def _population_law(coefficients: np.ndarray, stroke_scale_m: float, max_yield_N: float):
    """A yield law evaluating one cubic per batch member; coefficients (4, B)."""
    p1, p2, p3, p4 = coefficients

    def law(t, stroke_m, rel_velocity_m_s):
        x = stroke_m / stroke_scale_m
        return np.clip(((p1 * x + p2) * x + p3) * x + p4, 0.0, max_yield_N)

    return law


def optimise_cubic(system: SeatSystem, v0_m_s: float, stroke_m: float, settings: StepSettings,
                   start_N: float | None = None, seed: int = 1, max_generations: int = 60,
                   population: int = 8) -> CubicSolution:
    """Minimise the peak stroking load with the largest stroke <= stroke_m.

    start_N: a constant yield force known to be feasible (the TTC solution) seeds the population,
    so the optimum is never worse than constant-yield TTC."""
    fast = replace(settings, settle_s=min(settings.settle_s, 0.01))
    max_yield = system.device.law.max_yield_force_N

    def objective(coefficients: np.ndarray) -> np.ndarray:  # (4, B) -> (B,)
        coefficients = np.atleast_2d(coefficients)
        trace = run(system, _population_law(coefficients, stroke_m, max_yield), v0_m_s, coefficients.shape[1], fast,
                    give_up_past_m=1.02 * stroke_m)
        load = trace.signals["damper_N"] + trace.signals["accumulator_N"] + trace.signals["end_stop_N"]
        peak = load.max(axis=1)
        over = np.maximum(trace.signals["stroke_m"].max(axis=1) - stroke_m, 0.0) / stroke_m
        return peak + 50.0 * max_yield * over  # an over-stroke costs far more than any load it saves

    span = 2.0 * max_yield
    bounds = [(-span, span), (-span, span), (-span, span), (0.0, max_yield)]
    x0 = None if start_N is None else [0.0, 0.0, 0.0, float(np.clip(start_N, 0.0, max_yield))]
    from scipy.optimize import differential_evolution  # here: importing the module must not load scipy

    result = differential_evolution(objective, bounds, seed=seed, maxiter=max_generations, popsize=population,
                                    vectorized=True, polish=False, tol=1e-4, updating="deferred", x0=x0)
    p1, p2, p3, p4 = (float(c) for c in result.x)  # the four of bounds
    profile = CubicProfile((p1, p2, p3, p4), stroke_m, max_yield)
    trace = run(system, lambda t, s, v: profile.yield_N(s), v0_m_s, 1, fast)
    load = trace.signals["damper_N"] + trace.signals["accumulator_N"] + trace.signals["end_stop_N"]
    return CubicSolution(profile, float(load.max()), float(trace.signals["stroke_m"].max()), int(result.nit))
