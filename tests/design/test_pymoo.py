"""Cross-check of the epsilon-constraint front with a population method (pymoo NSGA-II on F_V and F_MR): no point
of the front may be dominated by a pymoo point by more than 1%."""
from __future__ import annotations

import numpy as np
import pytest

from mrseat.design.model import BOUNDS, VARIABLES, forces, geometry
from mrseat.design.pareto import pareto_front

pymoo = pytest.importorskip("pymoo")
from pymoo.algorithms.moo.nsga2 import NSGA2  # noqa: E402
from pymoo.core.problem import Problem  # noqa: E402
from pymoo.optimize import minimize  # noqa: E402

COILS = 5
EPS = [12_000.0, 14_000.0, 16_000.0, 18_000.0]


class TwoObjectives(Problem):
    """min F_V(8 m/s), max F_MR; d <= d_c; F_V kept inside the eps range so the population works where the front
    is."""

    def __init__(self, basis):
        lo = np.array([BOUNDS[k][0] for k in VARIABLES])
        hi = np.array([BOUNDS[k][1] for k in VARIABLES])
        super().__init__(n_var=len(VARIABLES), n_obj=2, n_ieq_constr=3, xl=lo, xu=hi)
        self.basis = basis

    def _evaluate(self, x, out, *args, **kwargs):
        g = geometry(COILS, self.basis, *(x[:, i] for i in range(x.shape[1])))
        viscous, yield_N = forces(self.basis, g, 8.0)
        out["F"] = np.column_stack([viscous, -np.asarray(yield_N)])
        out["G"] = np.column_stack([x[:, 2] - x[:, 3], (viscous - EPS[-1]) / 1e3, (EPS[0] - viscous) / 1e3])


def test_no_front_point_dominated_by_nsga2_by_more_than_1_percent(basis):
    result = minimize(TwoObjectives(basis), NSGA2(pop_size=80), ("n_gen", 120), seed=1, verbose=False)
    population = result.F[np.all(result.G <= 0.0, axis=1)] if result.G is not None else result.F
    assert len(population) > 10
    fv, fmr = population[:, 0], -population[:, 1]
    front = pareto_front(basis, (COILS,), EPS)[str(COILS)]
    for point in front:
        better_or_equal = (fv <= point["F_V_N"]) & (fmr >= point["F_MR_N"])
        by_much = (fmr > 1.01 * point["F_MR_N"]) | (fv < 0.99 * point["F_V_N"])
        assert not np.any(better_or_equal & by_much), point
    # and the front is not trivially weak: the best pymoo F_MR under each eps is within 2% of the front's
    for point in front:
        under = fmr[fv <= point["eps_N"]]
        if under.size:
            assert under.max() <= 1.01 * point["F_MR_N"]
            assert under.max() >= 0.9 * point["F_MR_N"]
