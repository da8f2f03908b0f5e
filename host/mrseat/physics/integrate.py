"""Fixed-step RK4 over a batch of drops, and the run loop that records traces (ARCHITECTURE.md).

Fixed steps make every run bit-repeatable; a batch is one set of numpy calls per step (the compiled plant,
physics/native, integrates the same scheme one drop at a time for the sweep and the actuated plant).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..config import load_named
from .plant import Outputs, SeatSystem


@dataclass(frozen=True)
class StepSettings:
    substep_s: float  # compliant occupants
    substep_rigid_s: float  # rigid occupants and payloads
    record_interval_s: float
    settle_s: float
    max_duration_s: float
    stopped_speed_m_s: float



def load_step_settings(config: Path | None = None) -> StepSettings:
    top = load_named("plant.toml", config)
    top.check_keys(["substep", "substep_rigid", "record_interval", "settle", "max_duration", "stopped_speed"])
    settings = StepSettings(
        substep_s=top.quantity("substep", "time", 1e-7, 1e-3),
        substep_rigid_s=top.quantity("substep_rigid", "time", 1e-7, 1e-3),
        record_interval_s=top.quantity("record_interval", "time", 1e-6, 1e-2),
        settle_s=top.quantity("settle", "time", 0.0, 1.0),
        max_duration_s=top.quantity("max_duration", "time", 1e-3, 10.0),
        stopped_speed_m_s=top.quantity("stopped_speed", "velocity", 0.0, 1.0, lo_open=True),
    )
    if settings.record_interval_s < max(settings.substep_s, settings.substep_rigid_s):
        raise top.error("record_interval", "must be at least one substep")
    return settings


def substep_for(system: SeatSystem, settings: StepSettings, max_yield_N: float | None = None) -> float:
    """The configured substep for this kind of occupant, capped by the RK4 stability bound of the
    absorber's tanh term near zero velocity (its rate is psi (F_MR + F_FR) / M_seat).

    max_yield_N: the largest yield force the run will command (a constant law's own value, as the sweep
    gives); None takes the device's largest, F_MR,max, which bounds any law. A small yield gets a longer step,
    up to the configured one, which is set by the occupant's accuracy (config/plant.toml). The firmware-driven plant
    (ActuatedPlant) takes the same rule per control tick, in C, with F_MR bounded over the tick from its state and
    held duty (physics/native/plant.c mrs_plant_substeps)."""
    configured = settings.substep_rigid_s if system.occupant.rigid else settings.substep_s
    device = system.device
    seat_mass = float(np.min(system.masses_kg[0]))
    largest = device.law.max_yield_force_N
    if max_yield_N is not None:
        if not (np.isfinite(max_yield_N) and max_yield_N >= 0.0):
            raise ValueError(f"max_yield_N must be a finite force >= 0 N, got {max_yield_N!r}")
        largest = min(largest, float(max_yield_N))  # the plant clips a command to F_MR,max
    rate = device.tanh_sharpness_s_per_m * (largest + device.seal_friction_N) / seat_mass
    bound = 2.0 / rate if rate > 0.0 else np.inf
    # keep the record grid an integer number of substeps
    dt = min(configured, bound)
    every = int(np.ceil(settings.record_interval_s / dt - 1e-9))
    return settings.record_interval_s / every


# A controller in analysis mode: yield force (B,) from time, stroke (B,) and relative velocity (B,).
YieldLaw = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


def rk4_step(f, t: float, y: np.ndarray, dt: float):
    """One classical RK4 step; returns the new state and f's outputs at the start of the step."""
    k1, out = f(t, y)
    k2, _ = f(t + 0.5 * dt, y + 0.5 * dt * k1)
    k3, _ = f(t + 0.5 * dt, y + 0.5 * dt * k2)
    k4, _ = f(t + dt, y + dt * k3)
    return y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), out


@dataclass
class Trace:
    """Recorded signals, each (B, N) on the time grid t (N,); y0, y_final (n_state, B)."""

    t_s: np.ndarray
    signals: dict[str, np.ndarray]
    y0: np.ndarray
    y_final: np.ndarray
    stopped: np.ndarray  # (B,) bool: stroking ended and settled before max_duration


def _record(out: Outputs, system: SeatSystem) -> dict[str, np.ndarray]:
    occupant = system.occupant
    return {
        "stroke_m": out.stroke_m,
        "rel_velocity_m_s": out.rel_velocity_m_s,
        "damper_N": out.damper_N,
        "accumulator_N": out.accumulator_N,
        "end_stop_N": out.end_stop_N,
        "yield_N": out.yield_N,
        "seat_accel_ms2": out.accel_ms2[0],
        "pelvis_accel_ms2": out.accel_ms2[occupant.pelvis],
        "chest_accel_ms2": out.accel_ms2[occupant.chest],
        "head_accel_ms2": out.accel_ms2[occupant.head],
        "lumbar_N": out.lumbar_N,
        "floor_accel_ms2": out.floor_accel_ms2,
    }


def run(system: SeatSystem, law: YieldLaw, v0_m_s, batch: int, settings: StepSettings,
        give_up_past_m: float | None = None, max_yield_N: float | None = None) -> Trace:
    """Integrate from impact until every drop has stopped stroking and settled (or max_duration).

    give_up_past_m: a search (TTC, optimisation) only needs to know that a candidate over-strokes;
    a drop whose stroke passes this is treated as finished.
    max_yield_N: the largest yield the law commands, if known (substep_for); the law must stay at or below it."""
    nb = system.n_bodies
    kernel = system.kernel()
    dt = substep_for(system, settings, max_yield_N)
    record_every = int(round(settings.record_interval_s / dt))

    def f(t, y):
        stroke = y[2 * nb] - y[0]
        v_rel = y[nb] - y[2 * nb + 1]
        yield_N = law(t, stroke, v_rel)
        if max_yield_N is not None and np.any(yield_N > max_yield_N):
            # the substep was chosen for max_yield_N: a larger yield could make the step unstable
            raise ValueError(f"the law commanded {float(np.max(yield_N)):.6g} N, "
                             f"above max_yield_N = {max_yield_N:.6g} N")
        return kernel.rates(t, y, yield_N)

    y = system.initial_state(v0_m_s, batch)
    y0 = y.copy()
    pulse_end = system.pulse.duration_s if system.pulse is not None else 0.0
    quiet_since = np.full(batch, np.inf)  # time each drop last became quiet
    records: list[dict[str, np.ndarray]] = []
    times: list[float] = []
    n_max = int(np.ceil(settings.max_duration_s / dt))
    stopped = np.zeros(batch, dtype=bool)
    gave_up = np.zeros(batch, dtype=bool)
    for k in range(n_max + 1):
        t = k * dt
        y_next, out = rk4_step(f, t, y, dt)  # out: the signals at (t, y)
        if k % record_every == 0:
            records.append(_record(out, system))
            times.append(t)
            quiet = (np.abs(out.rel_velocity_m_s) < settings.stopped_speed_m_s) & (t >= pulse_end) & (k > 0)
            quiet_since = np.where(quiet, np.minimum(quiet_since, t), np.inf)
            stopped = t - quiet_since >= settings.settle_s
            if give_up_past_m is not None:
                gave_up |= out.stroke_m > give_up_past_m
                if (stopped | gave_up).all():
                    break
            if stopped.all():
                break
        y = y_next
    signals = {key: np.stack([r[key] for r in records], axis=1) for key in records[0]}
    return Trace(np.array(times), signals, y0, y, stopped)
