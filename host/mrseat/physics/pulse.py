"""Floor deceleration pulses (SPEC.md §3): the floor starts at -dv and is brought to rest.

The acceleration is upward (positive) and its integral over the pulse equals dv.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..units import G


@dataclass(frozen=True)
class HalfSine:
    """a(t) = A sin(pi t / T) on [0, T], with dv = 2 A T / pi (sled pulses)."""

    peak_ms2: float
    dv_m_s: float

    @property
    def duration_s(self) -> float:
        return float(np.pi * self.dv_m_s / (2.0 * self.peak_ms2))

    def accel_ms2(self, t):
        T = self.duration_s
        return np.where((t >= 0.0) & (t <= T), self.peak_ms2 * np.sin(np.pi * np.clip(t, 0.0, T) / T), 0.0)

    def describe(self) -> dict:
        return {"shape": "half-sine", "peak_g": self.peak_ms2 / G, "dv_m_s": self.dv_m_s,
                "duration_s": self.duration_s}


@dataclass(frozen=True)
class Triangle:
    """Rise linearly to A at t_rise, fall linearly to 0 so that the area is dv (FAR 27.562 test 1)."""

    peak_ms2: float
    dv_m_s: float
    rise_s: float

    def __post_init__(self):
        if self.fall_s <= 0.0:
            raise ValueError(f"a triangle reaching {self.peak_ms2 / G:.1f} g in {self.rise_s * 1e3:.1f} ms "
                             f"already exceeds dv = {self.dv_m_s:.2f} m/s; raise dv or lower the rise time")

    @property
    def fall_s(self) -> float:
        return 2.0 * self.dv_m_s / self.peak_ms2 - self.rise_s

    @property
    def duration_s(self) -> float:
        return self.rise_s + self.fall_s

    def accel_ms2(self, t):
        rising = self.peak_ms2 * t / self.rise_s
        falling = self.peak_ms2 * (self.duration_s - t) / self.fall_s
        return np.where((t >= 0.0) & (t <= self.rise_s), rising,
                        np.where((t > self.rise_s) & (t <= self.duration_s), falling, 0.0))

    def describe(self) -> dict:
        return {"shape": "triangle", "peak_g": self.peak_ms2 / G, "dv_m_s": self.dv_m_s,
                "rise_s": self.rise_s, "duration_s": self.duration_s}


@dataclass(frozen=True)
class Constant:
    """A constant floor acceleration (the drop tower's carriage falling with the payload)."""

    accel: float
    dv_m_s = 0.0  # no velocity change of its own to start from
    duration_s = 0.0  # no pulse for a stop rule to wait out

    def accel_ms2(self, t):
        return self.accel


@dataclass(frozen=True)
class Shifted:
    """A pulse that starts at start_s instead of 0 (a scenario that runs before its impact)."""

    pulse: HalfSine | Triangle | BaseMotion
    start_s: float

    @property
    def dv_m_s(self) -> float:
        return self.pulse.dv_m_s

    @property
    def duration_s(self) -> float:
        return self.start_s + self.pulse.duration_s

    def accel_ms2(self, t):
        return self.pulse.accel_ms2(t - self.start_s)


@dataclass(frozen=True, eq=False)
class BaseMotion:
    """A measured seat-pan acceleration driving the seat (occupant identification, mrseat.identify): the floor
    follows the table from rest and the seat pan (body 0) is held to it, so the occupant sits on a prescribed base.

    The table is sampled every step_s from t = 0, interpolated linearly and held at its ends (the same formula in
    plant.py and plant.c).
    """

    accel_table_ms2: np.ndarray
    step_s: float
    drives_seat = True  # plant.py and plant.c set the seat pan's acceleration to the floor's
    dv_m_s = 0.0  # the base starts at rest

    def __post_init__(self):
        table = np.ascontiguousarray(self.accel_table_ms2, dtype=float)
        if table.ndim != 1 or table.size < 2 or not np.all(np.isfinite(table)):
            raise ValueError("a base motion needs at least 2 finite acceleration samples")
        if not (np.isfinite(self.step_s) and self.step_s > 0.0):
            raise ValueError(f"base motion step {self.step_s!r}: expected a finite time > 0 s")
        table.setflags(write=False)
        object.__setattr__(self, "accel_table_ms2", table)

    @property
    def duration_s(self) -> float:
        return float((self.accel_table_ms2.size - 1) * self.step_s)

    def accel_ms2(self, t):
        table = self.accel_table_ms2
        x = t / self.step_s
        if not x > 0.0:
            return float(table[0])
        if not x < table.size - 1:
            return float(table[-1])
        j = min(int(x), table.size - 2)
        return float(table[j] + (x - j) * (table[j + 1] - table[j]))

    def describe(self) -> dict:
        return {"shape": "base-motion", "samples": int(self.accel_table_ms2.size), "step_s": self.step_s,
                "duration_s": self.duration_s}


# Anything a seat system's floor may follow (SeatSystem.pulse)
Pulse = HalfSine | Triangle | BaseMotion | Constant | Shifted
