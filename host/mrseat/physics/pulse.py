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

    def accel_ms2(self, t):
        return self.accel


@dataclass(frozen=True)
class Shifted:
    """A pulse that starts at start_s instead of 0 (a scenario that runs before its impact)."""

    pulse: HalfSine | Triangle
    start_s: float

    @property
    def dv_m_s(self) -> float:
        return self.pulse.dv_m_s

    def accel_ms2(self, t):
        return self.pulse.accel_ms2(t - self.start_s)
