"""Synthetic test data from known parameters (the recovery tests, the bench and docs/IDENTIFY.md): what the
identification must give back."""
from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..physics.occupant import Occupant
from ..units import G
from .data import KINDS, Record
from .occupant import CHANNELS, PARAMS, problem_for

# the truth of the occupant recovery: 50th-male with every link parameter moved (factors per PARAMS) and the
# masses inside their bounds
TRUTH_FACTORS = (1.5, 0.7, 1.1, 1.4, 0.8, 0.95)
TRUTH_MASSES_KG = (17.5, 2.2, 32.0, 5.3)


def perturbed(start: Occupant, factors=TRUTH_FACTORS, masses=TRUTH_MASSES_KG, name: str = "truth") -> Occupant:
    group = start.groups[0]
    params = {p: np.asarray(group.params[p], dtype=float) * f for p, f in zip(PARAMS, factors, strict=True)}
    return replace(start, name=name, masses_kg=np.array(masses, dtype=float), groups=(replace(group, params=params),))


def seat_pulse(t_s: np.ndarray, peak_g: float = 15.0, start_s: float = 0.01, duration_s: float = 0.05) -> np.ndarray:
    """A half-sine upward seat-pan pulse after a short rest (a vertical crash pulse through a stiff seat)."""
    phase = (t_s - start_s) / duration_s
    return np.where((phase >= 0.0) & (phase <= 1.0), peak_g * G * np.sin(np.pi * np.clip(phase, 0.0, 1.0)), 0.0)


def occupant_record(truth: Occupant, duration_s: float = 0.15, step_s: float = 1e-4, noise: float = 0.0,
                    seed: int = 0, config: Path | None = None) -> tuple[Record, Record]:
    """(noisy, clean) records of the truth occupant on seat_pulse; noise: the standard deviation as a fraction of
    each channel's peak (the seat channel too)."""
    t = np.arange(int(round(duration_s / step_s)) + 1) * step_s
    base = seat_pulse(t)
    dummy = {name: np.ones_like(t) for name in KINDS["occupant"]}
    dummy["seat_accel_m_s2"] = base
    problem = problem_for(Record("synthetic", "", t, dummy, "csv"), truth, config)
    clean = dict(zip(CHANNELS.values(), problem.simulate(truth), strict=True))
    clean["seat_accel_m_s2"] = base
    rng = np.random.default_rng(seed)
    noisy = {name: values + noise * np.max(np.abs(values)) * rng.standard_normal(values.size)
             for name, values in clean.items()}
    return Record("synthetic", "", t, noisy, "csv"), Record("synthetic", "", t, clean, "csv")


def write_csv(path: Path, record: Record, kind: str) -> Path:
    names = KINDS[kind]
    with Path(path).open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["t_s", *names])
        for i in range(record.n):
            writer.writerow([repr(float(record.t_s[i])), *(repr(float(record[n][i])) for n in names)])
    return Path(path)


# ---- absorber -----------------------------------------------------------------------------------------------------
TRUTH_EMPIRICAL = {"viscous_quadratic_N_s2_per_m2": 150.0, "viscous_linear_N_s_per_m": 500.0,
                   "yield_quadratic_N_per_A2": -110.0, "yield_linear_N_per_A": 2600.0}


def empirical_record(coef: dict[str, float] | None = None, noise: float = 0.0, seed: int = 0, psi_s_per_m: float = 100.0) -> Record:
    """Drops at several speeds and currents: each a deceleration from v0 sampled at 10 kHz (with the slow end,
    where tanh(psi V) < 1, that the fit must leave out)."""
    coef = coef or TRUTH_EMPIRICAL
    a, b, c, d = (coef[k] for k in ("viscous_quadratic_N_s2_per_m2", "viscous_linear_N_s_per_m",
                                    "yield_quadratic_N_per_A2", "yield_linear_N_per_A"))
    rng = np.random.default_rng(seed)
    v_all, i_all = [], []
    for amps in (0.0, 1.0, 2.5, 4.0, 5.5):
        for v0 in (2.0, 4.0, 6.0, 8.0):
            v_all.append(np.linspace(v0, 0.0, 200))
            i_all.append(np.full(200, amps))
    v: np.ndarray = np.concatenate(v_all)
    current: np.ndarray = np.concatenate(i_all)
    force = (a * v * v + b * v + c * current ** 2 + d * current) * np.tanh(psi_s_per_m * v)
    force = force + noise * np.max(np.abs(force)) * rng.standard_normal(force.size)
    t = np.arange(v.size) * 1e-4
    return Record("synthetic", "", t, {"velocity_m_s": v, "current_A": current, "force_N": force}, "csv")


def cyclic_record(levels=((0.0, 40.0), (1.0, 2600.0), (2.0, 5000.0)), k_acc: float = 2.0e4, c_eq: float = 3.0e3,
                  noise: float = 0.0, seed: int = 0) -> Record:
    """Sinusoidal cycles (2 cm, 1 Hz, three cycles a level): F = K z + C z' + F0 sgn(z')."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 3.0, 1e-3)
    zs, vs, cs, fs = [], [], [], []
    for current, f0 in levels:
        z = 0.02 * np.sin(2 * np.pi * t)
        zdot = 0.02 * 2 * np.pi * np.cos(2 * np.pi * t)
        force = k_acc * z + c_eq * zdot + f0 * np.sign(zdot)
        zs.append(z)
        vs.append(zdot)
        cs.append(np.full(t.size, current))
        fs.append(force)
    total: np.ndarray = np.concatenate(fs)
    force = total + noise * np.max(np.abs(total)) * rng.standard_normal(total.size)
    return Record("synthetic", "", np.arange(force.size) * 1e-3,
                  {"displacement_m": np.concatenate(zs), "velocity_m_s": np.concatenate(vs),
                   "current_A": np.concatenate(cs), "force_N": force}, "csv")
