"""Batched sink-rate sweeps (SPEC.md §3): thousands of 4-DOF drops in one call.

`sink_rate_sweep` simulates B drops of the compliant occupant scaled to each body mass (SPEC §2.4),
each at its own impact speed with its own constant yield force (a TTC-style constant command), on the
sink-rate scenario's seat, gravity, end stop and device.

How a batch is integrated. Each drop is integrated alone by the compiled plant (physics/native: plant.c,
a term-by-term mirror of plant.py's Kernel.rates) with the RK4 substep `run` takes for its own yield
(substep_for with max_yield_N: a small yield allows a longer step), `run`'s record grid and stopping rule
(stroking has ended and settled, or max_duration); numpy's cost is per call, and a 4-DOF drop is 2 000-8 000
RK4 steps of a 15-state system, far too small to vectorise well. Its HIC and DRI come from its records
by metrics.c (physics/native; injury.py is the reference), and the energy terms from the final states of
`chunk` drops at a time. The drops are shared out over `workers` processes of the batch executor (mrseat.batch:
Dask; round robin, so sorted inputs still balance).

Why the result does not depend on workers or chunk: a drop's integration and metrics use nothing of the
other drops, so the outputs are bit-identical for any workers and chunk. They equal single `run` calls of
the numpy kernel with max_yield_N = the drop's yield to rounding (tests/physics/test_sweep.py: 1e-12
relative). A `run` without it (as `mrseat sim` integrates) takes the shorter step of F_MR,max: the same to
1e-8 inside the stroke, to the end-stop figures of config/plant.toml on a drop that strikes the end stop.
"""
from __future__ import annotations

from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..batch import executor
from ..units import G, INCH
from . import injury, native
from .integrate import StepSettings, Trace, load_step_settings, substep_for
from .occupant import Occupant, load_occupant, scaled
from .plant import SeatSystem
from .scenarios import Scenario, build

METRICS = ("stroke_m", "t_stop_s", "peak_stroking_load_N", "pelvis_peak_g", "chest_peak_g", "lumbar_peak_N", "hic15",
           "dri", "energy_absorbed_J", "energy_balance_error", "settled", "duration_s")
T_STOP_DEFINITION = ("t_stop_s: the first record time, after the seat has started stroking (relative velocity below "
                     "-stopped_speed), at which it no longer strokes (as in mrseat.analysis.run.stroking_metrics); the "
                     "last record time if it never stops. duration_s: the time of the drop's last record (end of "
                     "stroking + settle, as in integrate.run, or max_duration).")
_PEAKS = ("stroke", "load", "pelvis", "chest", "lumbar")


# ---- set-up --------------------------------------------------------------------------------------------------------

@lru_cache(maxsize=8)
def _setup(occupant: str, seat_mass_kg: float, stroke_m: float, device: str, model: str | None,
           config: str | None) -> tuple[Scenario, Occupant, StepSettings, injury.InjuryCriteria]:
    """The sink-rate scenario, the base occupant, the step settings and the criteria (cached per process)."""
    path = Path(config) if config is not None else None
    scenario = build("sink-rate", {"occupant": occupant, "seat_mass": seat_mass_kg, "stroke": stroke_m,
                                   "device": device, "absorber_model": model}, path)
    base = load_occupant(occupant, path)
    if base.rigid:
        raise ValueError(f"occupant {occupant!r} is rigid: the sweep scales a compliant occupant")
    if scenario.system.pulse is not None:
        raise ValueError("the sink-rate scenario has a floor pulse: the streamed batch assumes none")
    return scenario, base, load_step_settings(path), injury.load_criteria(path)


def _key(config: Path | None) -> str | None:
    return None if config is None else str(config)


def sweep_system(body_mass_kg, occupant: str = "50th-male", seat_mass_kg: float = 13.5, stroke_m: float = 16 * INCH,
                 device: str = "study", model: str | None = None, config: Path | None = None) -> SeatSystem:
    """The sink-rate SeatSystem with its occupant scaled to each body mass (B,): what the sweep integrates."""
    scenario, base, _, _ = _setup(occupant, float(seat_mass_kg), float(stroke_m), device, model, _key(config))
    return replace(scenario.system, occupant=scaled(base, np.asarray(body_mass_kg, dtype=float)))


def rigid_closed_form_yield_N(body_mass_kg, v0_m_s, occupant: str = "50th-male", seat_mass_kg: float = 13.5,
                              stroke_m: float = 16 * INCH, device: str = "study", model: str | None = None,
                              config: Path | None = None, target_fraction: float = 1.0) -> np.ndarray:
    """A plausible constant yield force per drop: the rigid closed form F_D = E / S minus the mean passive force.

    S = target_fraction x the usable stroke (below 1 leaves a margin for the compliant occupant, which strokes
    further than the rigid body it is designed on); E = 1/2 M v0^2 + M g S is the energy to absorb over S
    (M = carried occupant mass + seat). Under a constant deceleration the speed over the stroke is
    v(s) = v0 sqrt(1 - s/S), so the stroke-averaged viscous force is int_0^1 F_V(v0 w) 2 w dw (8-point
    Gauss-Legendre). The seal friction and the mean accumulator force are subtracted too; the result is
    clipped to [0, F_MR,max].
    """
    if not 0.0 < target_fraction <= 1.0:
        raise ValueError(f"target_fraction must be in (0, 1], got {target_fraction!r}")
    mass = np.asarray(body_mass_kg, dtype=float)
    v0 = np.asarray(v0_m_s, dtype=float)
    scenario = _setup(occupant, float(seat_mass_kg), float(stroke_m), device, model, _key(config))[0]
    system = sweep_system(np.atleast_1d(mass), occupant, seat_mass_kg, stroke_m, device, model, config)
    total = np.asarray(system.total_mass_kg).reshape(mass.shape)
    S = target_fraction * scenario.stroke_m
    energy = 0.5 * total * v0 ** 2 + total * system.gravity_ms2 * S
    nodes, weights = np.polynomial.legendre.leggauss(8)
    law = system.device.law
    viscous = sum(0.5 * wt * law.viscous_force_N(v0 * wi) * 2.0 * wi
                  for wi, wt in zip(0.5 * (nodes + 1.0), weights, strict=True))
    accumulator = (system.precharge_Pa * system.device.rod_area_m2 +
                   0.5 * system.device.accumulator_stiffness_N_per_m * S)
    yield_N = energy / S - viscous - system.device.seal_friction_N - accumulator
    return np.clip(yield_N, 0.0, law.max_yield_force_N)


# ---- metrics of finished drops ----------------------------------------------------------------------------------

def _metrics(system: SeatSystem, y0: np.ndarray, y_final: np.ndarray, settled: np.ndarray, n_records: np.ndarray,
             stop_record: np.ndarray, peaks: dict[str, np.ndarray], hic: np.ndarray, dri: np.ndarray,
             record_dt: np.ndarray) -> dict[str, np.ndarray]:
    """Per-drop metrics (B,) from each drop's peaks, HIC, DRI, record count and final state, recorded every
    record_dt (B,) seconds (the record interval as a whole number of each drop's substeps)."""
    terms = system.energy_terms(y0, y_final)  # as mrseat.analysis.run.energy_balance
    supplied = terms["kinetic_initial_J"] + terms["gravity_work_J"] + terms["floor_work_J"]
    accounted = sum(terms[k] for k in ("kinetic_final_J", "absorber_dissipated_J", "occupant_dissipated_J",
                                       "end_stop_dissipated_J", "end_stop_stored_J", "accumulator_work_J",
                                       "occupant_stored_J"))
    error = np.where(supplied != 0.0, (accounted - supplied) / np.where(supplied != 0.0, supplied, 1.0), 0.0)
    return {
        "stroke_m": peaks["stroke"],
        "t_stop_s": np.where(stop_record >= 0, stop_record, n_records - 1) * record_dt,
        "peak_stroking_load_N": peaks["load"],
        "pelvis_peak_g": peaks["pelvis"] / G,
        "chest_peak_g": peaks["chest"] / G,
        "lumbar_peak_N": peaks["lumbar"],
        "hic15": hic,
        "dri": dri,
        "energy_absorbed_J": terms["absorber_dissipated_J"],
        "energy_balance_error": error,
        "settled": settled,
        "duration_s": (n_records - 1) * record_dt,
    }


def trace_metrics(system: SeatSystem, trace: Trace, settings: StepSettings,
                  criteria: injury.InjuryCriteria | None = None) -> dict[str, np.ndarray]:
    """The sweep's metrics computed from a `run` trace of B = 1 drop (or a batch whose drops stopped together)."""
    criteria = criteria or injury.load_criteria()
    sig = trace.signals
    batch, n = sig["stroke_m"].shape
    moving = sig["rel_velocity_m_s"] < -settings.stopped_speed_m_s
    stop_record = np.full(batch, -1)
    for i in range(batch):
        if moving[i].any():
            first = int(np.argmax(moving[i]))
            after = np.nonzero(~moving[i, first:])[0]
            if after.size:
                stop_record[i] = first + after[0]
    peaks = {"stroke": sig["stroke_m"].max(axis=1), "load": (sig["damper_N"] + sig["accumulator_N"]).max(axis=1),
             "pelvis": sig["pelvis_accel_ms2"].max(axis=1), "chest": sig["chest_accel_ms2"].max(axis=1),
             "lumbar": sig["lumbar_N"].max(axis=1)}
    record_dt = float(trace.t_s[1]) if n > 1 else settings.record_interval_s  # run records at k * dt
    hic = np.atleast_1d(injury.hic(sig["head_accel_ms2"] / G, record_dt, criteria.hic_window_s)[0])
    dri = np.atleast_1d(injury.dri(sig["seat_accel_ms2"], record_dt, criteria.dri_omega_rad_s, criteria.dri_zeta))
    return _metrics(system, trace.y0, trace.y_final, trace.stopped.copy(), np.full(batch, n), stop_record, peaks,
                    hic, dri, np.full(batch, record_dt))


# ---- the streamed batch ---------------------------------------------------------------------------------------------

def _batch(scenario: Scenario, base: Occupant, mass: np.ndarray, v0: np.ndarray, force: np.ndarray, width: int,
           settings: StepSettings, criteria: injury.InjuryCriteria) -> dict[str, np.ndarray]:
    """Integrate each drop alone in the compiled plant (run()'s substep for its yield, record grid and stopping
    rule) with its HIC and DRI from its records (compiled too), then the energy terms `width` drops at a time."""
    n = mass.size
    probe = replace(scenario.system, occupant=scaled(base, mass[:1]))
    occupant = probe.occupant
    # each drop's own substep: the stability cap of substep_for follows its (constant) yield force
    dt = np.array([substep_for(probe, settings, f) for f in force])
    record_every = np.rint(settings.record_interval_s / dt).astype(int)
    record_dt = record_every * dt
    n_max = np.ceil(settings.max_duration_s / dt).astype(int)
    capacity = int(np.max(n_max // record_every)) + 1
    buffers = (np.empty(capacity), np.empty(capacity))
    omega, zeta, window = criteria.dri_omega_rad_s, criteria.dri_zeta, criteria.hic_window_s
    results = {name: np.empty(n, dtype=bool if name == "settled" else float) for name in METRICS}
    for start in range(0, n, width):
        ids = np.arange(start, min(n, start + width))
        system = replace(scenario.system, occupant=scaled(base, mass[ids]))
        y0 = system.initial_state(v0[ids], ids.size)
        hic, dri = np.empty(ids.size), np.empty(ids.size)
        drops = []
        for j, i in enumerate(ids):
            d = native.drop(native.pack(system, j), y0[:, j], float(force[i]), float(dt[i]), int(record_every[i]),
                            int(n_max[i]), settings.stopped_speed_m_s, settings.settle_s, 0.0, occupant.pelvis,
                            occupant.chest, occupant.head, buffers)
            hic[j] = native.hic(d.head_ms2 / G, float(record_dt[i]), window)
            dri[j] = native.dri(d.seat_ms2, float(record_dt[i]), omega, zeta)
            drops.append(d)
        values = _metrics(system, y0, np.stack([d.y_final for d in drops], axis=1),
                          np.array([d.settled for d in drops]), np.array([d.n_records for d in drops]),
                          np.array([d.stop_record for d in drops]),
                          {key: np.array([d.peaks[key] for d in drops]) for key in _PEAKS}, hic, dri, record_dt[ids])
        for name in METRICS:
            results[name][ids] = values[name]
    return results


def _job(body_mass_kg: np.ndarray, v0_m_s: np.ndarray, yield_N: np.ndarray, occupant: str, seat_mass_kg: float,
         stroke_m: float, device: str, model: str | None, config: str | None, width: int) -> dict[str, np.ndarray]:
    """One worker's share, from plain arrays and names (safe to run in a spawned process)."""
    scenario, base, settings, criteria = _setup(occupant, seat_mass_kg, stroke_m, device, model, config)
    return _batch(scenario, base, body_mass_kg, v0_m_s, yield_N, width, settings, criteria)


# ---- the public call ----------------------------------------------------------------------------------------------

def sink_rate_sweep(body_mass_kg, v0_m_s, yield_N, occupant: str = "50th-male", seat_mass_kg: float = 13.5,
                    stroke_m: float = 16 * INCH, device: str = "study", model: str | None = None, workers: int = 1,
                    chunk: int = 1000, config: Path | None = None) -> dict[str, np.ndarray]:
    """Simulate B sink-rate drops in one call and return per-drop metric arrays, each (B,).

    body_mass_kg, v0_m_s, yield_N: (B,) arrays (scalars broadcast): the whole-body mass the occupant model
    is scaled to (SPEC §2.4 dimensional analysis), the impact speed, and the constant commanded yield force
    F_MR (clipped to [0, F_MR,max] by the plant). The seat, gravity, end stop and device are those of the
    sink-rate scenario (config/scenarios/base/sink-rate.toml) with the given seat mass, usable stroke,
    device and absorber model. Each drop is integrated alone (the compiled plant) with its HIC and DRI; the
    energy terms are computed `chunk` drops at a time; the drops are shared over `workers` processes.

    Returns: stroke_m (largest stroke), t_stop_s and duration_s (see T_STOP_DEFINITION),
    peak_stroking_load_N (damper + accumulator, what a series load cell reads), pelvis_peak_g, chest_peak_g
    (largest upward accelerations), lumbar_peak_N (compression), hic15, dri (seat-pan acceleration),
    energy_absorbed_J (dissipated by the absorber), energy_balance_error ((accounted - supplied) / supplied,
    from SeatSystem.energy_terms), settled (stroking ended and settled before max_duration), and the inputs
    body_mass_kg, v0_m_s, yield_N. The same inputs give bit-identical outputs for any workers and chunk.
    """
    mass, v0, force = (np.array(a, dtype=float) for a in np.broadcast_arrays(body_mass_kg, v0_m_s, yield_N))
    if mass.ndim > 1:
        raise ValueError(f"expected 1-D arrays of drops, got shape {mass.shape}")
    mass, v0, force = np.atleast_1d(mass), np.atleast_1d(v0), np.atleast_1d(force)
    if mass.size == 0:
        raise ValueError("no drops")
    for name, values in (("body_mass_kg", mass), ("v0_m_s", v0), ("yield_N", force)):
        if not np.all(np.isfinite(values)):
            raise ValueError(f"{name}: contains NaN or infinite values")
    if np.any(mass <= 0.0) or np.any(v0 <= 0.0) or np.any(force < 0.0):
        raise ValueError("body masses and impact speeds must be > 0 and yield forces >= 0")
    if int(workers) < 1 or int(chunk) < 1:
        raise ValueError(f"workers and chunk must be >= 1, got {workers!r}, {chunk!r}")
    workers, chunk = int(workers), int(chunk)
    names = (occupant, float(seat_mass_kg), float(stroke_m), device, model, _key(config))
    _setup(*names)  # validates the names in this process, before any worker starts
    workers = min(workers, mass.size)
    shares = [np.arange(w, mass.size, workers) for w in range(workers)]  # round robin
    jobs = [(mass[p], v0[p], force[p]) + names + (min(chunk, p.size),) for p in shares]
    with executor(workers=workers) as batch:  # the project's one batch executor (Dask for workers > 1)
        results = batch.map(_job, *zip(*jobs, strict=True))
    out: dict[str, Any] = {}
    for name in METRICS:
        values = np.empty(mass.size, dtype=bool if name == "settled" else float)
        for p, result in zip(shares, results, strict=True):
            values[p] = result[name]
        out[name] = values
    out.update(body_mass_kg=mass, v0_m_s=v0, yield_N=force)
    return out
