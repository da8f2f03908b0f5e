"""The plant as the firmware drives it (issue 3 `--mode firmware`, issue 4 SIL): the seat system driven
by an H-bridge duty through the coil circuit and the field lag, sampled once per control tick. What its sensors
read (noise, the CAN signals' resolution) is mrseat.analysis.sensors: the physics knows no message set.

Within a tick the duty is held (zero-order hold) and the seat, the coil current and the field are
integrated together with the same fixed-step RK4 as the analysis mode, in the compiled plant (physics/native,
a term-by-term mirror of plant.py's kernel: numpy's per-call cost would be ~100 us a derivative at B = 1).
The substep is chosen per tick, in C (plant.c mrs_plant_substeps, the one rule every --impl uses): the configured
one, capped by the RK4 stability bound of substep_for with the yield force bounded over this tick (the duty held,
the coil and the field first order) instead of the device's largest; a tick is a whole number of substeps, and
when it is a whole number of record intervals, so is each record interval (records on the record grid).
"""
from __future__ import annotations

import numpy as np

from . import native
from .integrate import StepSettings, substep_for
from .plant import SeatSystem

COIL_STATES = native.COIL_STATES  # coil current, field-equivalent current


class ActuatedPlant:
    """One drop, advanced a control tick at a time in the compiled plant (physics/native). The system may be
    swapped between ticks (a phase change: free fall to stroking) and velocities set (an impact), which is
    how scenarios start before the impact."""

    def __init__(self, system: SeatSystem, y0: np.ndarray, tick_s: float, settings: StepSettings,
                 true_gravity_ms2: float, coil_current_A: float = 0.0, record_interval_s: float | None = None):
        self.tick_s = tick_s
        self.settings = settings
        self.true_gravity_ms2 = true_gravity_ms2
        self.state = np.ascontiguousarray(np.vstack([y0, np.full((COIL_STATES, 1), coil_current_A)]), dtype=float)
        self._native_state = native.ActuatedState(self.state, system.n_state)
        self.t_s = 0.0
        self.record_interval_s = record_interval_s or settings.record_interval_s
        self.use(system)

    def use(self, system: SeatSystem) -> None:
        """Switch to another system of the same bodies (the state carries over)."""
        self.system = system
        self.packed = native.pack(system)
        self._end_row: np.ndarray | None = None
        self.n = system.n_state
        # the occupant's accuracy step (config/plant.toml); each tick caps it for stability (max_substep_s)
        self.max_substep_s = self.settings.substep_rigid_s if system.occupant.rigid else self.settings.substep_s

    @property
    def substeps(self) -> int:
        """Substeps of the last tick; before the first, the most a tick of this system takes (the rule with the
        device's largest yield, substep_for: what every tick took before the per-tick bound)."""
        return self.packed.substeps.value or self._fixed()[0]

    @property
    def dt(self) -> float:
        """The last tick's substep; before the first, the shortest (see substeps)."""
        return self.packed.dt.value or self._fixed()[1]

    @property
    def record_every(self) -> int:
        """Substeps between record rows in the last tick (before the first: see substeps)."""
        return max(1, int(round(self.record_interval_s / self.dt)))

    def _fixed(self) -> tuple[int, float]:
        substeps = int(np.ceil(self.tick_s / substep_for(self.system, self.settings) - 1e-9))
        return substeps, self.tick_s / substeps

    @property
    def nb(self) -> int:
        return self.system.n_bodies

    def set_velocity(self, body_velocity_m_s: float | None = None, floor_velocity_m_s: float | None = None) -> None:
        self._end_row = None
        nb = self.nb
        if body_velocity_m_s is not None:
            self.state[nb:2 * nb] = body_velocity_m_s
        if floor_velocity_m_s is not None:
            self.state[2 * nb + 1] = floor_velocity_m_s

    def set_coil_current(self, current_A: float) -> None:
        """Set the coil current (an open circuit: no current flows from its onset); the field keeps its lag."""
        self._end_row = None
        self.state[self.n, 0] = current_A

    def outputs(self) -> np.ndarray:
        """The record row (native.RECORD_COLUMNS, then the body accelerations) at the present state (the one the
        last tick computed at its end, unless the state or the system changed since)."""
        if self._end_row is None:
            self._end_row = native.outputs(self.packed, self.t_s, self._native_state)
        return self._end_row

    def tick(self, duty: float) -> np.ndarray:
        """Advance one control tick with the duty held; the record rows inside it (outputs at the start of
        every record interval's first substep, coil current included)."""
        held = min(max(float(duty), -1.0), 1.0) if duty == duty else 0.0  # NaN: clipped to 0 (the coast)
        self.t_s, rows, self._end_row = native.control_tick(self.packed, self.t_s, self._native_state, self.tick_s,
                                                            self.record_interval_s, self.max_substep_s, held)
        return rows

    @property
    def coil_current_A(self) -> float:
        return float(self.state[self.n, 0])

    @property
    def field_current_A(self) -> float:
        return float(self.state[self.n + 1, 0])

    def sensed(self, row: np.ndarray) -> dict[str, float]:
        """The true values the sensors see in a record row: total absorber load, stroke, seat specific force,
        coil current."""
        c = native.COLUMN
        load = float(row[c["damper_N"]] + row[c["accumulator_N"]] + row[c["end_stop_N"]])
        return {"load_N": load, "stroke_m": float(row[c["stroke_m"]]),
                "seat_accel_ms2": float(row[len(native.RECORD_COLUMNS)]) + self.true_gravity_ms2,
                "coil_current_A": float(row[c["coil_current_A"]])}
