"""Occupant identification (SPEC §2.1): the proposed 4-DOF model's 5 x 6 link parameters and 4 segment masses
fitted to a test's dummy channels.

The test: the seat pan (body 0) follows the measured seat-pan acceleration (pulse.BaseMotion: the base
excitation integrated from rest in the compiled plant), bodies 1-4 start at rest at z = 0 with gravity acting.
The fit minimises the source's objective sum_j er[f_j], er[f] = sqrt(sum_i ((f_i - f^_i) / f_bar)^2), f_bar the
measured channel's peak |f|, over the pelvis and chest accelerations, the lumbar load and the head
acceleration, with scipy's differential_evolution (seeded; its population evaluated through the project's
batch executor; updating='deferred', so the result does not depend on the worker count), then polished by
L-BFGS-B. Stiffness and damping coefficients (alpha, beta, phi, chi) are searched in log10, one decade either
side of the start model; the exponents (gamma, psi) within +-50% of the start's, inside [0.2, 6]; the masses
within +-10% of the start's (the Hybrid II segments for 50th-male), the viscera in [1, 6] kg. Every evaluation
is one call of the compiled plant (physics/native, the kernel `mrseat sim` uses): one tick of all the
substeps, recording at the data's samples.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
from scipy import optimize

from .. import batch
from ..physics import native
from ..physics.absorber import load_device
from ..physics.occupant import Occupant, load_occupant
from ..physics.plant import SeatSystem
from ..physics.pulse import BaseMotion
from ..units import G
from .data import Record, uniform

CHANNELS = {"pelvis": "pelvis_accel_m_s2", "lumbar": "lumbar_N", "chest": "chest_accel_m_s2",
            "head": "head_accel_m_s2"}
STOCK = ("50th-male", "liu-50th", "patil-50th")
PARAMS = ("alpha", "beta", "gamma", "phi", "chi", "psi")
LOG_PARAMS = ("alpha", "beta", "phi", "chi")
LOG_SPAN = 1.0  # decades either side of the start
EXPONENT_SPAN, EXPONENT_RANGE = 0.5, (0.2, 6.0)
MASS_SPAN, VISCERA_RANGE_KG = 0.10, (1.0, 6.0)
SEAT_MASS_KG = 1.0  # the seat pan is driven, its mass plays no part (it must only be > 0)
MAX_SUBSTEP_S = 50e-6  # config/plant.toml's compliant substep: the occupant's modes
PENALTY = 1e6  # an unstable or diverging candidate
OBJECTIVE = ("sum over pelvis, lumbar, chest, head of er[f] = sqrt(sum_i ((f_i - f^_i) / f_bar)^2), "
             "f_bar = the measured channel's peak |f|")


class StartError(ValueError):
    """The start model is not the proposed 4-DOF model."""


@dataclass
class Problem:
    """One identification: the base motion, the measured channels, the start model; picklable (a task of the
    batch executor carries it), the packed C struct made once per process."""

    system: SeatSystem  # the start occupant on the measured base motion
    step_s: float  # the data's sample interval
    substeps: int  # RK4 substeps per sample
    measured: np.ndarray  # (4, N) in CHANNELS order
    peaks: np.ndarray  # (4,)
    bounds: list[tuple[float, float]]
    _packed: Any = field(default=None, repr=False, compare=False)

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_packed"] = None
        return state

    @property
    def n(self) -> int:
        return int(self.measured.shape[1])

    @property
    def occupant(self) -> Occupant:
        return self.system.occupant

    # ---- the vector of unknowns -----------------------------------------------------------------------------------
    def vector(self, occupant: Occupant) -> np.ndarray:
        group = occupant.groups[0]
        x = []
        for row in range(len(group.upper)):
            for name in PARAMS:
                value = float(np.asarray(group.params[name])[row])
                x.append(math.log10(value) if name in LOG_PARAMS else value)
        return np.array(x + [float(m) for m in occupant.masses_kg])

    def links_and_masses(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n_links = len(self.occupant.groups[0].upper)
        links = np.array(x[:6 * n_links], dtype=float).reshape(n_links, 6)
        for j, name in enumerate(PARAMS):
            if name in LOG_PARAMS:
                links[:, j] = 10.0 ** links[:, j]
        return links, np.array(x[6 * n_links:], dtype=float)

    def occupant_of(self, x: np.ndarray, name: str, provenance: str = "") -> Occupant:
        links, masses = self.links_and_masses(x)
        group = self.occupant.groups[0]
        params = {p: links[:, j].copy() for j, p in enumerate(PARAMS)}
        return replace(self.occupant, name=name, masses_kg=masses, groups=(replace(group, params=params),),
                       provenance=provenance)

    # ---- simulation -----------------------------------------------------------------------------------------------
    def simulate_packed(self, packed: native.Packed) -> np.ndarray:
        """(4, N) responses of a packed system: one tick through every substep, a record at every sample."""
        state = np.zeros(packed.n_state + native.COIL_STATES)
        dt = self.step_s / self.substeps
        _, rows, end = native.tick(packed, 0.0, native.ActuatedState(state, packed.n_state),
                                   (self.n - 1) * self.substeps, dt, 0.0, self.substeps)
        rows = np.vstack([rows, end[None, :]])
        occupant, base = self.occupant, len(native.RECORD_COLUMNS)
        return np.array([rows[:, base + occupant.pelvis], rows[:, native.COLUMN["lumbar_N"]],
                         rows[:, base + occupant.chest], rows[:, base + occupant.head]])

    def simulate(self, occupant: Occupant) -> np.ndarray:
        """(4, N) responses of any occupant model (a stock one, the fitted one) on this test's base motion."""
        return self.simulate_packed(native.pack(replace(self.system, occupant=occupant)))

    def errors(self, responses: np.ndarray) -> np.ndarray:
        """er[f_j] of each channel (inf if a response is not finite)."""
        if not np.all(np.isfinite(responses)):
            return np.full(4, np.inf)
        return np.sqrt(np.sum(((responses - self.measured) / self.peaks[:, None]) ** 2, axis=1))

    def __call__(self, x: np.ndarray) -> float:
        """The objective at x, evaluated by setting the packed struct's link parameters and masses."""
        if self._packed is None:
            self._packed = native.pack(self.system)
        c = self._packed.struct
        links, masses = self.links_and_masses(x)
        for row in range(links.shape[0]):
            for j in range(6):
                c.link_param[row][j] = float(links[row, j])
        for i, mass in enumerate(masses, start=1):
            c.mass_kg[i] = float(mass)
        try:
            responses = self.simulate_packed(self._packed)
        except native.NativeError:
            return PENALTY
        total = float(np.sum(self.errors(responses)))
        return total if math.isfinite(total) else PENALTY


def _chunk(problem: Problem, xs: list[np.ndarray]) -> list[float]:
    return [problem(x) for x in xs]


class ExecutorMap:
    """differential_evolution's `workers`: a map over the population, through batch.map in a few chunks a
    worker (one task per candidate would cost more in scheduling than the candidate's simulation)."""

    def __init__(self, executor: batch.Batch):
        self.executor = executor

    def __call__(self, fn, population) -> list[float]:
        problem = fn.f if hasattr(fn, "f") else fn  # scipy wraps the objective in a _FunctionWrapper
        items = [np.asarray(x) for x in population]
        size = batch.default_chunk(len(items), self.executor.workers, per_worker=2)
        pieces = batch.chunks(items, size)
        results = self.executor.map(_chunk, [problem] * len(pieces), pieces)
        return [value for piece in results for value in piece]


def bounds_of(start: Occupant, x0: np.ndarray) -> list[tuple[float, float]]:
    bounds = []
    n_links = len(start.groups[0].upper)
    for row in range(n_links):
        for j, name in enumerate(PARAMS):
            v = x0[6 * row + j]
            if name in LOG_PARAMS:
                bounds.append((v - LOG_SPAN, v + LOG_SPAN))
            else:
                bounds.append((max(EXPONENT_RANGE[0], v * (1 - EXPONENT_SPAN)),
                               min(EXPONENT_RANGE[1], v * (1 + EXPONENT_SPAN))))
    for segment, mass in zip(start.segments, start.masses_kg, strict=True):
        bounds.append(VISCERA_RANGE_KG if segment == "viscera" else (mass * (1 - MASS_SPAN), mass * (1 + MASS_SPAN)))
    return bounds


def check_start(start: Occupant) -> None:
    if start.rigid or len(start.groups) != 1 or start.groups[0].law != "proposed" or len(start.segments) != 4 \
            or len(start.groups[0].upper) != 5 or start.lumbar_link is None:
        laws = sorted({g.law for g in start.groups}) or ["rigid"]
        raise StartError(f"--start {start.name}: the fit is of the proposed 4-DOF model (4 segments, 5 links of the "
                         f"'proposed' law, a lumbar link); {start.name} has {len(start.segments)} segments and "
                         f"law(s) {laws}: start from 50th-male or an occupant written by `mrseat identify occupant`")


def problem_for(record: Record, start: Occupant, config: Path | None = None) -> Problem:
    check_start(start)
    step, channels = uniform(record, ("seat_accel_m_s2", *CHANNELS.values()))
    substeps = max(1, math.ceil(step / MAX_SUBSTEP_S - 1e-9))
    device = load_device("built", config=config)  # the absorber plays no part: the seat pan is driven
    system = SeatSystem(start, device, SEAT_MASS_KG, G, 1.0, 0.0, BaseMotion(channels["seat_accel_m_s2"], step))
    measured = np.array([channels[name] for name in CHANNELS.values()])
    peaks = np.max(np.abs(measured), axis=1)
    x0 = Problem(system, step, substeps, measured, peaks, []).vector(start)
    return Problem(system, step, substeps, measured, peaks, bounds_of(start, x0))


@dataclass
class Fit:
    x: np.ndarray
    objective: float
    occupant: Occupant
    responses: np.ndarray
    evaluations: int
    generations: int


def fit(problem: Problem, seed: int = 0, workers: int = 1, scheduler: str | None = None, maxiter: int = 60,
        popsize: int = 8, polish_evaluations: int = 2000, name: str = "identified") -> Fit:
    x0 = np.clip(problem.vector(problem.occupant), [b[0] for b in problem.bounds], [b[1] for b in problem.bounds])
    with batch.executor(workers=workers, scheduler=scheduler) as executor:
        result = optimize.differential_evolution(
            problem, problem.bounds, seed=seed, maxiter=maxiter, popsize=popsize, tol=1e-8, mutation=(0.5, 1.0),
            recombination=0.9, init="latinhypercube", x0=x0, updating="deferred", polish=False,
            workers=ExecutorMap(executor))
    polished = optimize.minimize(problem, result.x, method="L-BFGS-B", bounds=problem.bounds,
                                 options={"maxfun": polish_evaluations})
    best = polished if polished.fun < result.fun else result
    occupant = problem.occupant_of(best.x, name)
    return Fit(np.asarray(best.x), float(best.fun), occupant, problem.simulate(occupant),
               int(result.nfev + polished.nfev), int(result.nit))


def table(problem: Problem, responses: np.ndarray) -> dict[str, float]:
    """er per channel normalised by sqrt(N) (the source's Table 3.4)."""
    return {key: float(e / math.sqrt(problem.n)) for key, e in zip(CHANNELS, problem.errors(responses), strict=True)}


def stock_tables(problem: Problem, config: Path | None = None) -> dict[str, dict[str, float]]:
    return {name: table(problem, problem.simulate(load_occupant(name, config))) for name in STOCK}


# ---- the occupant file ---------------------------------------------------------------------------------------------

def _float(value: float) -> str:
    return repr(float(f"{value:.6g}"))


def to_toml(occupant: Occupant, start: Occupant, header: dict[str, str]) -> str:
    """config/occupants/<name>.toml in the format of 50th-male.toml, a provenance header first."""
    bodies = ("seat",) + occupant.segments
    assert occupant.lumbar_link is not None
    group = occupant.groups[0]
    lumbar = group.names[occupant.lumbar_link[1]].split("-")
    lines = ["# Proposed nonlinear 4-DOF occupant identified from test data by `mrseat identify occupant`."]
    lines += [f"# {key}: {value}" for key, value in header.items()]
    lines += ["#", "# Link (i, j): F_ij = K_ij (z_i - z_j) + C_ij (z_i' - z_j'),",
              "#   K_ij = alpha + beta |z_i - z_j|^gamma   [N/m],  C_ij = phi + chi |z_i' - z_j'|^psi   [N s/m].",
              f'name = "{occupant.name}"',
              f'description = "Proposed 4-DOF occupant identified from test data (start model {start.name})"',
              f'body_mass = "{float(np.mean(start.body_mass_kg)):.6g} kg"',
              "segments = [" + ", ".join(f'"{s}"' for s in occupant.segments) + "]",
              "masses_kg = [" + ", ".join(_float(m) for m in occupant.masses_kg) + "]",
              f'pelvis = "{bodies[occupant.pelvis]}"', f'chest = "{bodies[occupant.chest]}"',
              f'head = "{bodies[occupant.head]}"', f'lumbar_link = ["{lumbar[0]}", "{lumbar[1]}"]']
    for row, (upper, lower) in enumerate(zip(group.upper, group.lower, strict=True)):
        lines += ["", "[[links]]", f'upper = "{bodies[upper]}"', f'lower = "{bodies[lower]}"', 'law = "proposed"']
        lines += [f"{p} = {_float(float(np.asarray(group.params[p])[row]))}" for p in PARAMS]
    return "\n".join(lines) + "\n"


def provenance(record: Record, seed: int, objective: float, extra: dict[str, str] | None = None) -> dict[str, str]:
    return {"data file": record.file, "data SHA-256": record.sha256, "date": date.today().isoformat(),
            "objective": f"{OBJECTIVE}; value {objective:.6g}", "seed": str(seed), **(extra or {})}


def plot(path: Path, problem: Problem, fitted: np.ndarray, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_ms = np.arange(problem.n) * problem.step_s * 1e3
    fig, axes = plt.subplots(4, 1, figsize=(7, 9), sharex=True)
    units = {"pelvis": "m/s²", "lumbar": "N", "chest": "m/s²", "head": "m/s²"}
    for ax, key, measured, model in zip(axes, CHANNELS, problem.measured, fitted, strict=True):
        ax.plot(t_ms, measured, color="0.4", lw=1.0, label="measured")
        ax.plot(t_ms, model, color="C1", lw=1.2, label="fitted")
        ax.set_ylabel(f"{key} [{units[key]}]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best")
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [ms]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
