"""Scenarios (SPEC.md §3): the seat system, impact speed, stroke and limit load of one test.

A scenario is read from config/scenarios/base/<name>.toml and overridden by the caller's inputs
(the CLI flags). Inputs that do not apply to a scenario are refused, naming the flag.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Section, load_named
from ..units import G
from .absorber import ABSORBER_MODELS, device_names, load_device
from .occupant import Occupant, load_occupant, occupant_names, rigid_payload
from .plant import SeatSystem
from .pulse import HalfSine, Triangle

SCENARIOS = ("sink-rate", "drop-tower", "sled", "far-27-562")


class InputError(ValueError):
    """A caller's input is out of range or conflicts with another; names the flag."""

    def __init__(self, flag: str, reason: str):
        self.flag = flag
        super().__init__(f"{flag}: {reason}")


# Which overrides each scenario accepts (the CLI flag names without dashes).
ACCEPTS = {
    "sink-rate": {"v0", "stroke", "seat_mass", "payload_mass", "occupant"},
    "drop-tower": {"stroke", "payload_mass", "drop_height"},
    "sled": {"stroke", "seat_mass", "payload_mass", "occupant", "pulse_g", "pulse_dv"},
    "far-27-562": {"stroke", "seat_mass", "payload_mass", "occupant", "pulse_g", "pulse_dv"},
}
COMMON = {"limit_load", "device", "absorber_model"}
LIMITS = {  # allowed ranges of the inputs, SI
    "v0": (0.0, 30.0), "stroke": (0.0, 2.0), "seat_mass": (0.0, 500.0), "payload_mass": (0.0, 2000.0),
    "drop_height": (0.0, 20.0), "pulse_g": (0.0, 200.0), "pulse_dv": (0.0, 50.0), "limit_load": (0.0, 1e5),
}
UNITS = {"v0": "m/s", "stroke": "m", "seat_mass": "kg", "payload_mass": "kg", "drop_height": "m", "pulse_g": "g",
         "pulse_dv": "m/s", "limit_load": "N"}


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


@dataclass(frozen=True)
class Scenario:
    name: str
    system: SeatSystem
    v0_m_s: float  # speed of every body at the start (impact speed, or the pulse's dv)
    stroke_m: float  # usable stroke: the target of TTC and OC
    limit_load_N: float
    energy_to_absorb_J: float  # kinetic energy plus work of gravity over the usable stroke
    inputs: dict[str, Any]
    notes: tuple[str, ...] = field(default=())


def check_inputs(name: str, overrides: dict[str, Any]) -> None:
    """Refuse unknown scenarios, inputs that do not apply, and values outside their range."""
    if name not in SCENARIOS:
        raise InputError("--scenario", f"{name!r} is not one of {list(SCENARIOS)}")
    for key, value in overrides.items():
        if value is None:
            continue
        if key not in ACCEPTS[name] | COMMON:
            raise InputError(flag(key), f"does not apply to the {name} scenario (it accepts "
                             f"{', '.join(sorted(flag(k) for k in ACCEPTS[name] | COMMON))})")
        if key in LIMITS:
            lo, hi = LIMITS[key]
            if not isinstance(value, (int, float)) or not math.isfinite(value) or not lo < value <= hi:
                raise InputError(flag(key), f"{value!r} is outside the allowed range ({lo:g}, {hi:g}] {UNITS[key]}")
    if overrides.get("payload_mass") is not None and overrides.get("occupant") is not None:
        raise InputError("--payload-mass",
                         "conflicts with --occupant: a payload is a rigid body that includes the seat")
    if overrides.get("payload_mass") is not None and overrides.get("seat_mass") is not None:
        raise InputError("--seat-mass", "conflicts with --payload-mass: a rigid payload includes the seat")
    if overrides.get("absorber_model") is not None and overrides["absorber_model"] not in ABSORBER_MODELS:
        raise InputError("--absorber-model", f"{overrides['absorber_model']!r} is not one of {list(ABSORBER_MODELS)}")


def _mass_or_keyword(section: Section, key: str, keywords: dict[str, float]) -> float:
    value = section.raw(key)
    if isinstance(value, str) and value in keywords:
        return keywords[value]
    return section.quantity(key, "mass", 0.0, 1000.0)


def limit_load_N(section: Section, carried_kg: float, seat_kg: float) -> float:
    """F_DL = g_factor g (f M_occupant + M_seat) (SPEC §3)."""
    section.check_keys(["g_factor", "carried_fraction", "occupant_mass", "seat_mass"])
    occupant = _mass_or_keyword(section, "occupant_mass", {"carried": carried_kg})
    seat = _mass_or_keyword(section, "seat_mass", {"seat": seat_kg})
    return (section.number("g_factor", 0.0, 100.0, lo_open=True) * G *
            (section.number("carried_fraction", 0.0, 1.0) * occupant + seat))


def honeycomb_energy_J(config: Path | None = None) -> float:
    top = load_named("scenarios/base/honeycomb.toml", config)
    return top.quantity("energy_J", "energy", 0.0, 1e5)


def drop_tower_impact_speed(mass_kg: float, height_m: float, entry_factor: float, honeycomb_J: float) -> float:
    """v_i = factor sqrt(2 g H); the honeycomb takes E_HC; v0 = sqrt(2 (m v_i^2 / 2 - E_HC) / m) (SPEC §3)."""
    entry = entry_factor * math.sqrt(2.0 * G * height_m)
    kinetic = 0.5 * mass_kg * entry ** 2
    if kinetic <= honeycomb_J:
        raise InputError("--drop-height", f"{height_m:.3f} m gives {kinetic:.0f} J at entry, no more than the "
                         f"honeycomb's {honeycomb_J:.0f} J: the absorber would not stroke")
    return math.sqrt(2.0 * (kinetic - honeycomb_J) / mass_kg)


def build(name: str, overrides: dict[str, Any] | None = None, config: Path | None = None) -> Scenario:
    """The scenario with its defaults from config, overridden by the caller's inputs."""
    overrides = {k: v for k, v in (overrides or {}).items() if v is not None}
    check_inputs(name, overrides)
    for key, known in (("occupant", occupant_names(config)), ("device", device_names(config))):
        if overrides.get(key) is not None and overrides[key] not in known:
            raise InputError(f"--{key}", f"{overrides[key]!r} is not one of {list(known)}")
    top = load_named(f"scenarios/base/{name}.toml", config)
    top.check_keys(["name", "description", "axis", "gravity_factor", "v0", "stroke", "end_stop_at", "seat_mass",
                    "occupant", "payload_mass", "device", "accumulator_precharge", "limit_load", "drop_height",
                    "entry_speed_factor", "honeycomb", "pulse_shape", "pulse_g", "pulse_dv", "pulse_rise",
                    "axis_factor"])
    notes: list[str] = []
    device_name = overrides.get("device", top.string("device", device_names(config)))
    model = overrides.get("absorber_model")
    device = load_device(device_name, model, config)

    # The body: a rigid payload (which includes the seat) or an occupant on a seat pan.
    payload = overrides.get("payload_mass")
    if payload is None and "occupant" not in overrides and top.has("payload_mass"):
        payload = top.quantity("payload_mass", "mass", 0.0, 2000.0, lo_open=True)
    if payload is not None:
        occupant: Occupant = rigid_payload(payload)
        seat_kg = 0.0
        occupant_name = "rigid-payload"
    else:
        occupant_name = overrides.get("occupant", top.string("occupant", occupant_names(config), default="50th-male"))
        occupant = load_occupant(occupant_name, config)
        seat_kg = overrides.get("seat_mass", top.quantity("seat_mass", "mass", 0.0, 500.0, lo_open=True))
        if occupant.scaling not in ("none", ""):
            notes.append(f"occupant {occupant_name}: {occupant.scaling}")
    carried = float(occupant.carried_mass_kg)
    total = carried + seat_kg

    stroke = overrides.get("stroke", top.quantity("stroke", "length", 0.0, 2.0, lo_open=True))
    end_stop = max(stroke, top.quantity("end_stop_at", "length", 0.0, 2.0, lo_open=True))
    gravity = G * top.number("gravity_factor", 0.0, 1.0)
    precharge = top.quantity("accumulator_precharge", "pressure", 0.0, 1e8)

    pulse: HalfSine | Triangle | None = None
    drop_height = None
    honeycomb = None
    if name == "drop-tower":
        drop_height = overrides.get("drop_height", top.quantity("drop_height", "length", 0.0, 20.0, lo_open=True))
        honeycomb = honeycomb_energy_J(config)
        v0 = drop_tower_impact_speed(total, drop_height, top.number("entry_speed_factor", 0.0, 1.0, lo_open=True),
                                     honeycomb)
    elif top.has("pulse_shape"):
        axis = top.number("axis_factor", 0.0, 1.0, default=1.0)
        peak_g = overrides.get("pulse_g", top.number("pulse_g", 0.0, 200.0, lo_open=True))
        dv = overrides.get("pulse_dv", top.quantity("pulse_dv", "velocity", 0.0, 50.0, lo_open=True))
        shape = top.string("pulse_shape", ["half-sine", "triangle"])
        try:
            if shape == "half-sine":
                pulse = HalfSine(axis * peak_g * G, axis * dv)
            else:
                pulse = Triangle(axis * peak_g * G, axis * dv,
                                 top.quantity("pulse_rise", "time", 0.0, 1.0, lo_open=True))
        except ValueError as exc:
            raise InputError("--pulse-dv", str(exc)) from None
        if axis != 1.0:
            notes.append(f"pulse and gravity along the spinal axis: x{axis:.4f} (cos 30 deg) of the floor pulse")
        v0 = axis * dv
    else:
        v0 = overrides.get("v0", top.quantity("v0", "velocity", 0.0, 30.0, lo_open=True))

    limit = overrides.get("limit_load", limit_load_N(top.sub("limit_load"), carried, seat_kg))
    system = SeatSystem(occupant, device, seat_kg, gravity, end_stop, precharge, pulse)
    energy = 0.5 * total * v0 ** 2 + total * gravity * stroke
    inputs = {
        "scenario": name, "v0_m_s": v0, "stroke_m": stroke, "end_stop_at_m": end_stop, "seat_mass_kg": seat_kg,
        "payload_mass_kg": payload, "occupant": occupant_name, "carried_mass_kg": carried, "total_mass_kg": total,
        "device": device_name, "absorber_model": device.model, "gravity_ms2": gravity,
        "accumulator_precharge_Pa": precharge, "limit_load_N": limit,
        "drop_height_m": drop_height, "honeycomb_energy_J": honeycomb,
        "pulse": pulse.describe() if pulse is not None else None,
    }
    return Scenario(name, system, float(v0), float(stroke), float(limit), float(energy), inputs, tuple(notes))


def rigid_equivalent(system: SeatSystem) -> SeatSystem:
    """The same system with its occupant lumped into one rigid body (the TTC-rc design model)."""
    total = np.sum(system.masses_kg, axis=0)
    mass = float(total[0]) if total.size == 1 else total
    return replace(system, occupant=rigid_payload(mass), seat_mass_kg=0.0)
