"""The seat system (SPEC.md §1-§3): seat pan, occupant, absorber and floor on one stroke axis.

Bodies: 0 the seat pan (with a rigid occupant lumped in), 1..n the occupant's segments.
The stroke is s = z_floor - z_seat (downward seat travel relative to the floor); the absorber
opposes the relative velocity v_rel = z_seat' - z_floor'.

The state is laid out variable-major, (n_state, B), so that each variable of a batch is one
contiguous row: positions (nb), velocities (nb), floor position and velocity, then five energy
integrals kept by the integrator for the energy balance: E_damper (dissipated by the absorber),
E_links (dissipated by occupant dampers), W_end (work into the end stops), W_acc (work into the
accumulator), W_floor (work done by a moving floor).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .absorber import Device
from .occupant import Occupant
from .pulse import Pulse

N_ENERGY = 5


class Outputs(NamedTuple):
    """Signals of one evaluation, each (B,) unless noted."""

    stroke_m: np.ndarray
    rel_velocity_m_s: np.ndarray
    damper_N: np.ndarray  # dissipative absorber force, positive while compressing
    accumulator_N: np.ndarray
    end_stop_N: np.ndarray
    yield_N: np.ndarray
    accel_ms2: np.ndarray  # (nb, B)
    lumbar_N: np.ndarray  # compression positive
    floor_accel_ms2: np.ndarray


@dataclass(frozen=True)
class SeatSystem:
    occupant: Occupant
    device: Device
    seat_mass_kg: float | np.ndarray
    gravity_ms2: float  # component along the stroke axis (0 on the horizontal sled)
    stroke_limit_m: float  # the end stop engages past this stroke
    precharge_Pa: float = 0.0
    pulse: Pulse | None = None

    @property
    def n_bodies(self) -> int:
        return 1 + len(self.occupant.segments)

    @property
    def n_state(self) -> int:
        return 2 * self.n_bodies + 2 + N_ENERGY

    @property
    def masses_kg(self) -> np.ndarray:
        """(nb, 1) or (nb, B): seat pan (plus a rigid occupant), then the segments."""
        seat = np.atleast_1d(np.asarray(self.seat_mass_kg, dtype=float) +
                             np.asarray(self.occupant.rigid_mass_kg, dtype=float))
        segments = np.asarray(self.occupant.masses_kg, dtype=float)
        segments = segments[:, None] if segments.ndim == 1 else segments.T  # (n, 1) or (n, B)
        batch = np.broadcast_shapes(seat.shape, segments.shape[1:])
        return np.concatenate([np.broadcast_to(seat, batch)[None, :],
                               np.broadcast_to(segments, segments.shape[:1] + batch)], axis=0)

    @property
    def total_mass_kg(self):
        return np.sum(self.masses_kg, axis=0)

    def initial_state(self, v0_m_s, batch: int) -> np.ndarray:
        """Every body and the floor at z = 0 moving at -v0 (for a pulse the floor then decelerates;
        for a sink-rate impact the floor is at rest)."""
        nb = self.n_bodies
        y = np.zeros((self.n_state, batch))
        y[nb:2 * nb] = -np.broadcast_to(np.asarray(v0_m_s, dtype=float), (batch,))
        if self.pulse is not None:
            y[2 * nb + 1] = -self.pulse.dv_m_s
        return y

    def incidence(self) -> np.ndarray:
        """(nb, L) matrix: a link's force goes -1 to its upper body and +1 to its lower body."""
        columns = []
        for group in self.occupant.groups:
            for upper, lower in zip(group.upper, group.lower, strict=True):
                column = np.zeros(self.n_bodies)
                column[upper], column[lower] = -1.0, 1.0
                columns.append(column)
        return np.array(columns).reshape(-1, self.n_bodies).T

    def kernel(self) -> "Kernel":
        """The derivative function with everything that does not change during a run computed once."""
        return Kernel(self)

    # ---- energy bookkeeping -------------------------------------------------------------------------------------
    def energy_terms(self, y0: np.ndarray, y: np.ndarray) -> dict[str, np.ndarray]:
        """Each term of the energy balance between two states (J, each (B,))."""
        nb = self.n_bodies
        masses = self.masses_kg
        e = 2 * nb + 2

        def kinetic(state):
            return 0.5 * np.sum(masses * state[nb:2 * nb] ** 2, axis=0)

        stored_links = sum((np.sum(g.potential(y[:nb]), axis=0) for g in self.occupant.groups),
                           np.zeros(y.shape[1]))
        stroke = y[2 * nb] - y[0]
        stored_end = self.device.end_stop.stored_energy_J(stroke, self.stroke_limit_m)
        return {
            "kinetic_initial_J": kinetic(y0),
            "gravity_work_J": -np.sum(masses * self.gravity_ms2 * (y[:nb] - y0[:nb]), axis=0),
            "floor_work_J": y[e + 4] - y0[e + 4],
            "kinetic_final_J": kinetic(y),
            "absorber_dissipated_J": y[e] - y0[e],
            "occupant_dissipated_J": y[e + 1] - y0[e + 1],
            "end_stop_dissipated_J": (y[e + 2] - y0[e + 2]) - stored_end,
            "end_stop_stored_J": stored_end,
            "accumulator_work_J": y[e + 3] - y0[e + 3],
            "occupant_stored_J": stored_links,
        }


class Kernel:
    """dy/dt of a SeatSystem, prepared once per run (masses, incidence matrix, parameter columns)."""

    def __init__(self, system: SeatSystem):
        self.nb = system.n_bodies
        self.masses = system.masses_kg
        self.inverse_masses = 1.0 / self.masses
        self.weights = self.masses * system.gravity_ms2
        self.incidence = system.incidence()
        self.groups = [(group, group.columns()) for group in system.occupant.groups]
        self.lumbar_link = system.occupant.lumbar_link
        self.lumbar_mass = system.occupant.lumbar_mass
        self.max_yield = system.device.law.max_yield_force_N
        self.device = system.device
        self.stroke_limit = system.stroke_limit_m
        self.precharge = system.precharge_Pa
        self.pulse = system.pulse
        self.drives_seat = bool(getattr(system.pulse, "drives_seat", False))  # a BaseMotion: body 0 prescribed

    def segment_accelerations_ms2(self, z: np.ndarray, zdot: np.ndarray) -> np.ndarray:
        """The body accelerations (nb, B) under the weights and the occupant's links alone: rates' values bit for
        bit for bodies 1..n (the absorber and the floor act on body 0 only), at a fifth of its cost (an occupant's
        static equilibrium solves for them to vanish). Row 0 lacks the seat's forces."""
        body_force = -self.weights + np.zeros_like(z)
        if self.groups:
            forces = []
            for group, columns in self.groups:
                elastic, damping = group.forces(z, zdot, self.masses, columns)
                forces.append(elastic + damping)
            link_force = forces[0] if len(forces) == 1 else np.concatenate(forces, axis=0)
            body_force = body_force + self.incidence @ link_force
        return body_force * self.inverse_masses

    def rates(self, t: float, y: np.ndarray, yield_N):
        """dy/dt (n_state, B) and the Outputs at (t, y) for a commanded yield force (B,) or scalar."""
        nb = self.nb
        z, zdot = y[:nb], y[nb:2 * nb]
        v_floor = y[2 * nb + 1]
        stroke = y[2 * nb] - z[0]
        v_rel = zdot[0] - v_floor
        yield_N = np.minimum(np.maximum(yield_N, 0.0), self.max_yield)
        damper = self.device.damper_force_N(v_rel, yield_N)  # along v_rel: negative while compressing
        accumulator = self.device.accumulator_force_N(stroke, self.precharge)
        end_stop = self.device.end_stop.force_N(stroke, -v_rel, self.stroke_limit)
        seat_force = end_stop + accumulator - damper  # on the seat, up positive

        body_force = np.empty_like(z)
        body_force[:] = -self.weights
        body_force[0] += seat_force
        link_dissipation = 0.0
        lumbar = np.zeros_like(stroke)
        if self.groups:
            forces = []
            for group, columns in self.groups:
                elastic, damping = group.forces(z, zdot, self.masses, columns)
                forces.append(elastic + damping)
                link_dissipation = link_dissipation + np.sum(damping * (zdot[group.upper] - zdot[group.lower]), axis=0)
            link_force = forces[0] if len(forces) == 1 else np.concatenate(forces, axis=0)
            body_force += self.incidence @ link_force
            if self.lumbar_link is not None:
                lumbar_group, lumbar_row = self.lumbar_link
                lumbar = -forces[lumbar_group][lumbar_row]
        accel = body_force * self.inverse_masses
        floor_accel = np.full_like(stroke, self.pulse.accel_ms2(t) if self.pulse is not None else 0.0)
        if self.drives_seat:
            accel[0] = floor_accel  # the seat pan rides the measured base motion (stroke stays 0)
        if self.lumbar_mass is not None:
            index = self.lumbar_mass
            lumbar = self.masses[index] * accel[index]  # Patil: back mass x back deceleration

        dy = np.empty_like(y)
        dy[:nb] = zdot
        dy[nb:2 * nb] = accel
        dy[2 * nb] = v_floor
        dy[2 * nb + 1] = floor_accel
        e = 2 * nb + 2
        dy[e] = damper * v_rel
        dy[e + 1] = link_dissipation
        dy[e + 2] = -end_stop * v_rel
        dy[e + 3] = -accumulator * v_rel
        dy[e + 4] = seat_force * v_floor
        return dy, Outputs(stroke, v_rel, -damper, accumulator, end_stop, np.broadcast_to(yield_N, stroke.shape),
                           accel, lumbar, floor_accel)
