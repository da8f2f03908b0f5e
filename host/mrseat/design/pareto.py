"""The epsilon-constraint Pareto front of the MREA (SPEC.md §1.2, "Design optimisation"; docs/DESIGN.md).

For a coil count n and a bound eps:   maximise F_MR(x)   subject to   F_V(x, v) <= eps,  d <= d_c,  D_r < D_p,
x = (L_a, L_c, d, d_c, D_in) in the SPEC §1.2 bounds, and, if a coil current limit I_lim is given, the current of
the magnetic circuit N I = H_f 2d + H_s (2 L_a + 2 L_c + D_p) at most I_lim.

The turns N. With tau_MR fixed, N enters neither F_MR nor F_V, only I = N I / N. For any geometry the feasible
turns are therefore an interval [N I / I_lim, N_max]: the continuous problem is exactly the one with N = N_max in
the current constraint, and N is made an integer at the end: the integer of [200, 400] that keeps I <= I_lim with
the least current (the least coil power too: I^2 R goes as 1/N for a given wire), which is N_max = 400.

Search: scipy SLSQP from `starts` points (the first at the upper bounds, as the source did; the rest uniform in the
bounds from a fixed seed, d <= d_c), variables scaled to inches / millimetres. F_V and F_MR of a point and of its
five forward-difference neighbours are one vectorised BPM call (model.forces on an array Geometry). The best
feasible end point wins; a point SLSQP leaves a hair outside F_V <= eps is pulled back by bisection on the bore
(F_V and the current rise with D_in), so every reported point meets F_V <= eps exactly.

Each (n, eps) is an independent task on the batch executor (mrseat.batch): results in item order, the same for any
worker count.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

from ..batch import executor
from .model import (
    BOUNDS,
    COIL_COUNTS,
    DESIGN_SPEED_M_S,
    TURNS_BOUNDS,
    VARIABLES,
    Basis,
    DesignInputError,
    ampere_turns_A,
    forces,
    geometry,
)

EPS_DEFAULT_N = (12_000.0, 18_000.0, 250.0)
DEFAULT_STARTS = 25
SEED = 20_140_1  # fixed: the same starts for every run
_SCALE = np.array([BOUNDS[k][3] for k in VARIABLES])  # x_scaled * _SCALE = SI
_LO = np.array([BOUNDS[k][0] for k in VARIABLES]) / _SCALE
_HI = np.array([BOUNDS[k][1] for k in VARIABLES]) / _SCALE
_FD_STEP = 1e-7  # forward-difference step in scaled units (inch / mm)
_FORCE_SCALE_N = 1e4
POINT_KEYS = ("eps_N", "F_MR_N", "F_V_N", "active_length_m", "coil_length_m", "gap_m", "coil_gap_m", "bore_m",
              "rod_m", "turns", "current_A")


@dataclass(frozen=True)
class Problem:
    """One epsilon-constraint subproblem (picklable: a batch task's input)."""

    basis: Basis
    coils: int
    eps_N: float
    speed_m_s: float = DESIGN_SPEED_M_S
    current_limit_A: float | None = None
    modified: bool = False
    starts: int = DEFAULT_STARTS


def eps_grid(eps_min_N: float, eps_max_N: float, eps_step_N: float) -> np.ndarray:
    """eps_min, eps_min + step, ... up to eps_max (inclusive to a millinewton)."""
    if not (math.isfinite(eps_min_N) and math.isfinite(eps_max_N) and math.isfinite(eps_step_N)):
        raise DesignInputError("--eps-min/--eps-max/--eps-step", "must be finite numbers")
    if eps_step_N <= 0.0:
        raise DesignInputError("--eps-step", f"{eps_step_N:g} N: must be > 0")
    if eps_max_N < eps_min_N:
        raise DesignInputError("--eps-min/--eps-max", f"empty range: eps-min {eps_min_N:g} N > eps-max "
                                                      f"{eps_max_N:g} N")
    count = int(math.floor((eps_max_N - eps_min_N) / eps_step_N + 1e-9)) + 1
    if count > 2000:
        raise DesignInputError("--eps-step", f"{count} values of eps: at most 2000")
    return eps_min_N + eps_step_N * np.arange(count)


def _si(x: np.ndarray) -> list[np.ndarray]:
    """Scaled design vectors (..., 5) -> the five SI arrays."""
    si = np.asarray(x) * _SCALE
    return [si[..., i] for i in range(len(VARIABLES))]


class _Evaluator:
    """F_MR, F_V and the current of x and its forward-difference neighbours, cached per x (SLSQP asks for the
    value and the gradient at the same point)."""

    def __init__(self, p: Problem):
        self.p = p
        self._x: bytes | None = None
        self.calls = 0

    def _at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        key = np.asarray(x, dtype=float).tobytes()
        if key != self._x:
            steps = np.where(x + _FD_STEP <= _HI, _FD_STEP, -_FD_STEP)
            points = np.vstack([x, x + np.diag(steps)])
            g = geometry(self.p.coils, self.p.basis, *_si(points))
            viscous, yield_N = forces(self.p.basis, g, self.p.speed_m_s, self.p.modified)
            amps = ampere_turns_A(self.p.basis, g) / TURNS_BOUNDS[1]
            piston = points[:, 4] * _SCALE[4] - 2.0 * points[:, 2] * _SCALE[2]
            values = np.stack([np.asarray(yield_N), np.asarray(viscous), np.asarray(amps), piston])
            self._values = values[:, 0]
            self._grad = (values[:, 1:] - values[:, :1]) / steps
            self._x = key
            self.calls += 1
        return self._values, self._grad[0], self._grad[1], self._grad[2]

    def objective(self, x):
        return -self._at(x)[0][0] / _FORCE_SCALE_N

    def objective_grad(self, x):
        return -self._at(x)[1] / _FORCE_SCALE_N

    def viscous(self, x):
        return (self.p.eps_N - self._at(x)[0][1]) / self.p.eps_N

    def viscous_grad(self, x):
        return -self._at(x)[2] / self.p.eps_N

    def current(self, x):
        limit = self.p.current_limit_A
        assert limit is not None
        return (limit - self._at(x)[0][2]) / limit

    def current_grad(self, x):
        limit = self.p.current_limit_A
        assert limit is not None
        return -self._at(x)[3] / limit


def start_points(n: int) -> np.ndarray:
    """The first at the upper bounds (as the source did), then uniform in the bounds with d <= d_c (seeded)."""
    rng = np.random.default_rng(SEED)
    points = _LO + (_HI - _LO) * rng.random((max(n, 1), len(VARIABLES)))
    gaps = np.sort(points[:, 2:4], axis=1)  # d <= d_c
    points[:, 2:4] = gaps
    points[0] = _HI
    return points[:n]


def _measure(p: Problem, x: np.ndarray) -> dict[str, float]:
    g = geometry(p.coils, p.basis, *_si(x))
    viscous, yield_N = forces(p.basis, g, p.speed_m_s, p.modified)
    return {"F_V_N": float(viscous), "F_MR_N": float(yield_N),
            "ampere_turns_A": float(ampere_turns_A(p.basis, g)), "piston_m": float(g.piston_diameter_m)}


def _feasible(p: Problem, x: np.ndarray) -> bool:
    m = _measure(p, x)
    ok = m["F_V_N"] <= p.eps_N and x[2] <= x[3] and m["piston_m"] > p.basis.rod_m
    if p.current_limit_A is not None:
        ok = ok and m["ampere_turns_A"] / TURNS_BOUNDS[1] <= p.current_limit_A
    return bool(ok and np.all(x >= _LO) and np.all(x <= _HI))


def _repair(p: Problem, x: np.ndarray) -> np.ndarray | None:
    """A point a hair outside the constraints (SLSQP's tolerance) moved inside: d capped at d_c, then the bore
    bisected down (F_V and the current rise with D_in); None if even the smallest bore is not feasible."""
    x = np.clip(np.asarray(x, dtype=float), _LO, _HI)
    x[2] = min(x[2], x[3])
    if _feasible(p, x):
        return x
    low = x.copy()
    low[4] = _LO[4]
    if not _feasible(p, low):
        return None
    lo, hi = _LO[4], x[4]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        trial = x.copy()
        trial[4] = mid
        lo, hi = (mid, hi) if _feasible(p, trial) else (lo, mid)
    x[4] = lo
    return x


def solve(p: Problem) -> dict[str, Any]:
    """The best design of one subproblem: a point of the front (POINT_KEYS plus the search's record)."""
    ev = _Evaluator(p)
    constraints = [
        {"type": "ineq", "fun": ev.viscous, "jac": ev.viscous_grad},
        {"type": "ineq", "fun": lambda x: x[3] - x[2], "jac": lambda x: np.array([0, 0, -1.0, 1.0, 0])},
        {"type": "ineq", "fun": lambda x: (x[4] * _SCALE[4] - 2 * x[2] * _SCALE[2] - p.basis.rod_m) / p.basis.rod_m,
         "jac": lambda x: np.array([0, 0, -2 * _SCALE[2], 0, _SCALE[4]]) / p.basis.rod_m},
    ]
    if p.current_limit_A is not None:
        constraints.append({"type": "ineq", "fun": ev.current, "jac": ev.current_grad})
    bounds = list(zip(_LO, _HI, strict=True))
    best: tuple[float, np.ndarray] | None = None
    converged = 0
    for x0 in start_points(p.starts):
        result = minimize(ev.objective, x0, jac=ev.objective_grad, method="SLSQP", bounds=bounds,
                          constraints=constraints, options={"maxiter": 300, "ftol": 1e-12})
        converged += bool(result.success)
        x = _repair(p, result.x)
        if x is None:
            continue
        value = _measure(p, x)["F_MR_N"]
        if best is None or value > best[0]:
            best = (value, x)
    if best is None:
        raise DesignInputError("--eps-min", f"no feasible design with F_V({p.speed_m_s:g} m/s) <= {p.eps_N:g} N "
                                            f"for {p.coils} coils within the bounds")
    x = best[1]
    m = _measure(p, x)
    turns = integer_turns(m["ampere_turns_A"], p.current_limit_A)
    si = dict(zip(VARIABLES, (float(v) for v in _si(x)), strict=True))
    return {
        "eps_N": float(p.eps_N), "F_MR_N": m["F_MR_N"], "F_V_N": m["F_V_N"], **si, "rod_m": p.basis.rod_m,
        "turns": turns, "current_A": m["ampere_turns_A"] / turns, "coils": p.coils,
        "dynamic_range": (m["F_V_N"] + m["F_MR_N"]) / m["F_V_N"], "ampere_turns_A": m["ampere_turns_A"],
        "starts": p.starts, "starts_converged": converged, "evaluations": ev.calls,
    }


def integer_turns(ampere_turns: float, current_limit_A: float | None) -> int:
    """The integer N of [200, 400] that keeps I = NI/N <= I_lim with the least current (so the largest)."""
    feasible = [n for n in range(TURNS_BOUNDS[0], TURNS_BOUNDS[1] + 1)
                if current_limit_A is None or ampere_turns / n <= current_limit_A * (1 + 1e-12)]
    if not feasible:
        raise DesignInputError("--current-limit", f"{current_limit_A} A: no integer turns in "
                                                  f"{list(TURNS_BOUNDS)} carries {ampere_turns:.1f} A-turns")
    return min(feasible, key=lambda n: ampere_turns / n)


def _task(p: Problem) -> dict[str, Any]:
    return solve(p)


def pareto_front(basis: Basis, coils: tuple[int, ...] = COIL_COUNTS, eps_N: np.ndarray | None = None,
                 speed_m_s: float = DESIGN_SPEED_M_S, current_limit_A: float | None = None, modified: bool = False,
                 starts: int = DEFAULT_STARTS, workers: int = 1, scheduler: str | None = None) -> dict[str, list]:
    """{"3": [point, ...], ...}: one point per eps (ascending) per coil count, each solved independently."""
    eps = eps_grid(*EPS_DEFAULT_N) if eps_N is None else np.asarray(eps_N, dtype=float)
    for n in coils:
        if n not in COIL_COUNTS:
            raise DesignInputError("--coils", f"{n} is not one of {list(COIL_COUNTS)}")
    if not 1 <= starts <= 1000:
        raise DesignInputError("--starts", f"{starts}: expected an integer in [1, 1000]")
    problems = [Problem(basis, n, float(e), speed_m_s, current_limit_A, modified, starts) for n in coils for e in eps]
    with executor(workers=workers, scheduler=scheduler) as batch:
        points = batch.map(_task, problems)
    fronts: dict[str, list] = {str(n): [] for n in coils}
    for p, point in zip(problems, points, strict=True):
        fronts[str(p.coils)].append(point)
    return fronts


def point_at(fronts: dict[str, list], coils: int, eps_N: float) -> dict[str, Any] | None:
    for point in fronts.get(str(coils), []):
        if abs(point["eps_N"] - eps_N) <= 1e-6 * max(1.0, abs(eps_N)):
            return point
    return None


def write_csv(path: Path, fronts: dict[str, list]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = ("coils", *POINT_KEYS, "dynamic_range")
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for points in fronts.values():
            for point in points:
                writer.writerow([point[c] if isinstance(point[c], int) else f"{point[c]:.9g}" for c in columns])
    return path


_NORMALISED = (("active_length_m", "L_a"), ("coil_length_m", "L_c"), ("gap_m", "d"), ("coil_gap_m", "d_c"),
               ("bore_m", "D_in"))


def plot_front(path: Path, fronts: dict[str, list], chosen: tuple[int, float] | None, title: str) -> Path:
    """Left: F_MR against F_V per coil count, the 15 kN line, the chosen point; right: each design variable as a
    fraction of its SPEC §1.2 range along the front (0 = lower bound, 1 = upper)."""
    from matplotlib.figure import Figure  # no pyplot: no global state, no display

    path.parent.mkdir(parents=True, exist_ok=True)
    figure = Figure(figsize=(12, 5), layout="constrained")
    left, right = figure.subplots(1, 2)
    styles = {"3": "-", "4": "--", "5": ":"}
    for n, points in fronts.items():
        fv = [p["F_V_N"] / 1e3 for p in points]
        fmr = [p["F_MR_N"] / 1e3 for p in points]
        left.plot(fv, fmr, "o-", ms=3, label=f"{n} coils")
        eps = [p["eps_N"] / 1e3 for p in points]
        for i, (key, label) in enumerate(_NORMALISED):
            lo, hi = BOUNDS[key][:2]
            right.plot(eps, [(p[key] - lo) / (hi - lo) for p in points], styles.get(n, "-"), color=f"C{i}",
                       label=label if n == next(iter(fronts)) else None)
        right.plot(eps, [(p["turns"] - TURNS_BOUNDS[0]) / (TURNS_BOUNDS[1] - TURNS_BOUNDS[0]) for p in points],
                   styles.get(n, "-"), color="C5", label="N" if n == next(iter(fronts)) else None)
    left.axvline(15.0, color="grey", lw=1, label="15 kN")
    if chosen is not None:
        point = point_at(fronts, *chosen)
        if point is not None:
            left.plot(point["F_V_N"] / 1e3, point["F_MR_N"] / 1e3, "*", ms=16, color="k",
                      label=f"chosen: {chosen[0]} coils, eps {chosen[1] / 1e3:g} kN")
    left.set(xlabel="F_V at the design speed (kN)", ylabel="F_MR at the design yield stress (kN)",
             title="epsilon-constraint front")
    left.legend()
    right.set(xlabel="eps (kN)", ylabel="fraction of the SPEC §1.2 range",
              title="design variables (line style: 3 solid, 4 dashed, 5 dotted coils)", ylim=(-0.05, 1.05))
    right.legend(ncol=3, fontsize=8)
    figure.suptitle(title)
    figure.savefig(path, dpi=110)
    return path


__all__ = ["EPS_DEFAULT_N", "POINT_KEYS", "Problem", "eps_grid", "integer_turns", "pareto_front", "plot_front",
           "point_at", "solve", "start_points", "write_csv"]
