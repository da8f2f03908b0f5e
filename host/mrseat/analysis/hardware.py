"""Hardware faults on the plant side of the firmware-mode loop (issue 18): the coil, its H-bridge, the supply
and the sensors as they fail in a seat, modelled around the compiled plant (physics/native/plant.c is not
changed: what the coil sees is the duty it is driven with, and the coil current is part of the plant's state).

  coil-open     the coil (or a lead) open: at the onset its current is zeroed (no current can flow) and it
                gets no voltage for the rest of the window; the current sense reads 0 (+ its noise)
  coil-short    the coil's terminals shorted: the coil gets 0 V (its current decays with L/R, the field with it)
                and the current sense reads the bridge current duty x V_bus / R_short, saturating at its CAN signal
  supply-sag    the H-bridge supply falls from its nominal voltage to `to` x nominal over `ramp`, then stays
                there to the end of the window; the coil sees duty x V(t) (the clipped duty scaled by
                V(t) / V_nominal, which is the same in the compiled plant), SENSORS_AUX carries V(t)
  sensor-drift  a load-cell zero offset (N) or a stroke-sensor scale error (share) on the truth the sensor sees,
                before its noise and the CAN signal's resolution

A fault acts on ticks [first_tick, end_tick). The bus voltage is sampled at the tick's start and held over the
tick, as the duty is (zero-order hold at the control rate).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..physics.scenarios import InputError

HARDWARE_KINDS = ("coil-open", "coil-short", "supply-sag", "sensor-drift")
DRIFT_SIGNALS = ("load_N", "stroke_m")


def _clip_duty(duty: float) -> float:
    """The duty the H-bridge applies (ActuatedPlant.tick's clip; NaN: the coast)."""
    return min(max(duty, -1.0), 1.0) if duty == duty else 0.0


@dataclass
class HardwareFault:
    """One hardware fault of a run. Made fresh for each run: it records its onset and the reading errors it
    caused (sensor_error_max: per signal, the reading minus the truth of the largest magnitude, before noise)."""

    kind: str
    first_tick: int
    end_tick: float = math.inf  # exclusive
    tick_s: float = 5e-4
    short_ohm: float = 0.5  # coil-short: the short's resistance across the bridge
    sag_to: float = 1.0  # supply-sag: the share of the nominal voltage at the end of the ramp
    sag_ramp_s: float = 0.0
    drift_signal: str = "load_N"
    drift_offset: float = 0.0  # sensor-drift: added to the truth (N for the load cell, m for the stroke sensor)
    drift_scale: float = 0.0  # sensor-drift: relative scale error (reading = truth x (1 + scale) + offset)
    onset_tick: int | None = field(default=None, init=False)
    sensor_error_max: dict[str, float] = field(default_factory=lambda: {k: 0.0 for k in DRIFT_SIGNALS}, init=False)

    def __post_init__(self):
        if self.kind not in HARDWARE_KINDS:
            raise InputError("fault.kind", f"{self.kind!r} is not a hardware fault; one of {list(HARDWARE_KINDS)}")
        if not self.short_ohm > 0.0:
            raise InputError("fault.r_short", f"{self.short_ohm!r} ohm: a short's resistance must be > 0")
        if not 0.0 <= self.sag_to <= 1.0:
            raise InputError("fault.to", f"{self.sag_to!r}: the sag's end voltage is a share of the nominal, 0..1")
        if not self.sag_ramp_s >= 0.0:
            raise InputError("fault.ramp", f"{self.sag_ramp_s!r} s: the ramp must be >= 0")
        if self.drift_signal not in DRIFT_SIGNALS:
            raise InputError("fault.signal", f"{self.drift_signal!r}: sensor drift acts on {list(DRIFT_SIGNALS)}")

    def active(self, k: int) -> bool:
        return self.first_tick <= k < self.end_tick

    def bus_voltage_V(self, k: int, nominal_V: float) -> float:
        """The H-bridge supply at the start of tick k."""
        if self.kind != "supply-sag" or not self.active(k):
            return nominal_V
        elapsed_s = (k - self.first_tick) * self.tick_s
        share = 1.0 if self.sag_ramp_s <= 0.0 else min(elapsed_s / self.sag_ramp_s, 1.0)
        return nominal_V * (1.0 - (1.0 - self.sag_to) * share)

    def begin_tick(self, k: int, plant) -> None:
        """What happens to the plant's state at the start of tick k: an open coil carries no current from its
        onset (the current is zeroed; with no voltage it then stays at 0)."""
        if self.active(k) and self.onset_tick is None:
            self.onset_tick = k
            if self.kind == "coil-open":
                plant.set_coil_current(0.0)

    def sensed(self, k: int, true: dict[str, float], duty: float, bus_V: float) -> dict[str, float]:
        """The values the sensors see at tick k (the plant's truth, changed by the fault). duty: the duty the
        H-bridge was commanded over the tick just ended (a short's bridge current follows it)."""
        if not self.active(k):
            return true
        if self.kind == "coil-short":
            return dict(true, coil_current_A=_clip_duty(duty) * bus_V / self.short_ohm)
        if self.kind == "sensor-drift":
            value = true[self.drift_signal]
            drifted = value * (1.0 + self.drift_scale) + self.drift_offset
            error = drifted - value
            if abs(error) > abs(self.sensor_error_max[self.drift_signal]):
                self.sensor_error_max[self.drift_signal] = error
            return dict(true, **{self.drift_signal: drifted})
        return true

    def coil_duty(self, k: int, duty: float, bus_V: float, nominal_V: float) -> float:
        """The duty the coil sees (as a share of the nominal bus voltage, the compiled plant's reference)."""
        if not self.active(k):
            return duty
        if self.kind in ("coil-open", "coil-short"):
            return 0.0  # open: no path for the current; short: the terminals at the same potential
        if self.kind == "supply-sag":
            return _clip_duty(duty) * bus_V / nominal_V
        return duty

    def summary(self) -> dict[str, object]:
        """For the run's record: the model and, for sensor drift, the largest reading error it caused."""
        out: dict[str, object] = {"kind": self.kind, "first_tick": self.first_tick,
                                  "end_tick": None if math.isinf(self.end_tick) else int(self.end_tick),
                                  "onset_tick": self.onset_tick}
        if self.kind == "coil-short":
            out["r_short_ohm"] = self.short_ohm
        if self.kind == "supply-sag":
            out.update(to=self.sag_to, ramp_s=self.sag_ramp_s)
        if self.kind == "sensor-drift":
            out.update(signal=self.drift_signal, offset=self.drift_offset, scale=self.drift_scale,
                       sensor_error=dict(self.sensor_error_max))
        return out
