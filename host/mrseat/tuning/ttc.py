"""Terminal trajectory control (SPEC.md §4): the constant yield force that stops the seat exactly at
the end of the stroke (z0(t_s) = -S, z0'(t_s) = 0: a soft landing, no end-stop impact).

The stroke used falls monotonically as the yield force rises, so the solution is bracketed. Each
round simulates a batch of candidate forces in one call and keeps the pair that straddles S, so a
compliant-occupant solve costs a few batched runs rather than dozens of single ones. A guess (the
rigid solution) narrows the first bracket; if it does not straddle S the full range is searched.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..physics.integrate import StepSettings, YieldLaw, run
from ..physics.plant import SeatSystem


@dataclass(frozen=True)
class TtcSolution:
    yield_N: float
    stroke_m: float  # stroke reached with yield_N
    feasible: bool  # a soft landing exists within [0, F_MR,max]
    note: str


def constant(values_N: np.ndarray) -> YieldLaw:
    """The TTC law family: one constant yield force per batch member."""
    return lambda t, stroke_m, rel_velocity_m_s: values_N


def strokes_for(system: SeatSystem, values: np.ndarray, v0_m_s: float, settings: StepSettings,
                give_up_past_m: float | None = None, law_of=constant) -> np.ndarray:
    """Largest stroke reached for each member of a law family (one batched run); a candidate past
    give_up_past_m is only known to over-stroke."""
    values = np.asarray(values, dtype=float)
    trace = run(system, law_of(values), v0_m_s, values.size, settings, give_up_past_m=give_up_past_m)
    return trace.signals["stroke_m"].max(axis=1)


def solve_constant_yield(system: SeatSystem, v0_m_s: float, target_stroke_m: float, settings: StepSettings,
                         guess_N: float | None = None, tolerance_N: float = 2.0, candidates: int = 16,
                         law_of=constant, upper: float | None = None) -> TtcSolution:
    """Bracket the constant yield force whose largest stroke equals target_stroke_m.

    The bracket is narrowed until it is tolerance_N wide, then the stroke is interpolated linearly
    inside it: stroke(F) is smooth, so the interpolated force is good to far better than 1 N.
    law_of and upper generalise the search to any family of laws whose stroke falls as its one
    parameter rises in [0, upper] (oc-cubic scales its profile this way)."""
    fast = replace(settings, settle_s=min(settings.settle_s, 0.005))
    max_yield = system.device.law.max_yield_force_N if upper is None else upper
    give_up = 1.05 * target_stroke_m

    def evaluate(values, give_up_past_m=give_up):
        return strokes_for(system, values, v0_m_s, fast, give_up_past_m, law_of)

    if guess_N is not None:
        half = 0.06 * max_yield
        grid = np.linspace(max(guess_N - half, 0.0), min(guess_N + half, max_yield), candidates)
        strokes = evaluate(grid)
        if not (strokes[0] > target_stroke_m >= strokes[-1]):
            guess_N = None  # the guess missed: search everything
    if guess_N is None:
        grid = np.linspace(0.0, max_yield, candidates)
        strokes = evaluate(grid)
        if strokes[-1] > target_stroke_m:
            return TtcSolution(max_yield, float(strokes[-1]), False,
                               f"even F_MR,max = {max_yield:.0f} N strokes {strokes[-1]:.4f} m "
                               f"> {target_stroke_m:.4f} m:"
                               " end-stop impact; TTC saturates at the maximum yield force")
        if strokes[0] <= target_stroke_m:
            return TtcSolution(0.0, float(strokes[0]), True,
                               "the passive (0 A) absorber already stops within the stroke; TTC commands 0 N")
    while True:
        above = np.nonzero(strokes > target_stroke_m)[0][-1]  # last candidate that over-strokes
        lo, hi = grid[above], grid[above + 1]
        s_lo, s_hi = strokes[above], strokes[above + 1]
        if hi - lo <= tolerance_N:
            force = lo + (hi - lo) * (s_lo - target_stroke_m) / (s_lo - s_hi)
            reached = float(evaluate(np.array([force]), None)[0])
            if reached > target_stroke_m:
                # stroke(F) flattens where the end stop engages, so interpolation can land past S:
                # take the bracket's safe end, which stops short of S by at most tolerance_N's worth
                force, reached = hi, float(s_hi)
            return TtcSolution(float(force), reached, True, "soft landing at the end of the stroke")
        grid = np.linspace(lo, hi, max(candidates // 2, 3))
        strokes = np.concatenate([[s_lo], evaluate(grid[1:-1]), [s_hi]])

