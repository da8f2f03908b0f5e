"""The magnetorheological energy absorber (SPEC.md §1): force laws, coil, field lag, end stop, accumulator.

A force law gives the passive viscous force F_V(speed) and the controllable yield force F_MR(current).
The damper force on the seat opposes the relative piston velocity v:

    F_damper = (F_V(|v|) + F_MR + F_FR) * tanh(psi * v)        (force on the seat is -F_damper)

which is SPEC §1.1's (F_V + F_MR)|tanh(psi V)| with the sign of the motion folded into tanh.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from ..config import ConfigError, Section, config_dir, load, load_named

ABSORBER_MODELS = ("empirical", "bpm", "bpm-modified")
DEVICES = ("built", "study")  # the devices shipped in config/absorbers/; any device file there is accepted


def device_names(config: Path | None = None) -> tuple[str, ...]:
    """Every device of config/absorbers/: the files that describe a device (they name a default_model), so a device
    written by `mrseat design pareto --write-device` or `mrseat identify absorber --write-device` is one too."""
    folder = (config or config_dir()) / "absorbers"
    names = []
    for path in sorted(folder.glob("*.toml")):
        try:
            if load(path).has("default_model"):
                names.append(path.stem)
        except ConfigError:
            names.append(path.stem)  # a broken device file is still a device: loading it says what is wrong
    return tuple(names)


class ForceLaw(Protocol):
    """What the plant needs from an absorber model."""

    @property
    def max_current_A(self) -> float: ...  # read-only: the laws are frozen dataclasses

    def viscous_force_N(self, speed_m_s): ...

    def yield_force_N(self, current_A): ...

    @property
    def max_yield_force_N(self) -> float: ...

    def current_for_yield_A(self, yield_N): ...


@dataclass(frozen=True)
class EmpiricalFit:
    """SPEC §1.1: F_V = a V^2 + b V and F_MR = c I^2 + d I, fitted to tests of the built device."""

    viscous_quadratic: float  # N/(m/s)^2
    viscous_linear: float  # N/(m/s)
    yield_quadratic: float  # N/A^2 (negative)
    yield_linear: float  # N/A
    max_current_A: float

    def viscous_force_N(self, speed_m_s):
        speed = np.abs(speed_m_s)
        return (self.viscous_quadratic * speed + self.viscous_linear) * speed

    def yield_force_N(self, current_A):
        current = np.clip(current_A, 0.0, self.max_current_A)
        return (self.yield_quadratic * current + self.yield_linear) * current

    @property
    def max_yield_force_N(self) -> float:
        return float(self.yield_force_N(self.max_current_A))

    def current_for_yield_A(self, yield_N):
        """Inverse of F_MR(I) on [0, I_max] (the root of c I^2 + d I - F = 0 on the rising branch)."""
        force = np.clip(yield_N, 0.0, self.max_yield_force_N)
        c, d = -self.yield_quadratic, self.yield_linear
        return (d - np.sqrt(np.maximum(d * d - 4.0 * c * force, 0.0))) / (2.0 * c)


@dataclass(frozen=True)
class LinearBingham:
    """A linear viscous damper with a yield force, f_d = c v + f_y sgn(v) (SPEC §4, Bingham-number TTC)."""

    damping_N_s_per_m: float
    max_yield_N: float
    max_current_A: float = 1.0  # the yield force is commanded directly; the current maps linearly

    def viscous_force_N(self, speed_m_s):
        return self.damping_N_s_per_m * np.abs(speed_m_s)

    def yield_force_N(self, current_A):
        return np.clip(current_A, 0.0, self.max_current_A) * self.max_yield_N / self.max_current_A

    @property
    def max_yield_force_N(self) -> float:
        return self.max_yield_N

    def current_for_yield_A(self, yield_N):
        return np.clip(yield_N, 0.0, self.max_yield_N) * self.max_current_A / self.max_yield_N


# The viscous table's top speed: twice the largest impact speed any tool accepts (30 m/s), so a legal drop's piston
# (which can pass v0 while the seat falls onto the absorber or rebounds off the end stop) stays inside it.
VISCOUS_TABLE_MAX_M_S = 60.0


@dataclass(frozen=True)
class TabulatedViscous:
    """A force law whose viscous force is tabulated once on a fine speed grid and interpolated.

    The Bingham-plastic model costs ~90 us per call (friction factors, minor losses); the plant calls it
    four times per RK4 step. On a 1 cm/s grid the linear-interpolation error is below h^2/8 max|F_V''|,
    about 0.01 N for these devices; beyond the table the model is evaluated directly.
    """

    law: ForceLaw
    speed_step_m_s: float = 0.01
    speed_max_m_s: float = VISCOUS_TABLE_MAX_M_S

    def __post_init__(self):
        speeds = np.arange(0.0, self.speed_max_m_s + self.speed_step_m_s / 2, self.speed_step_m_s)
        object.__setattr__(self, "_speeds", speeds)
        object.__setattr__(self, "_forces", np.asarray(self.law.viscous_force_N(speeds), dtype=float))

    @property
    def max_current_A(self) -> float:
        return self.law.max_current_A

    def viscous_force_N(self, speed_m_s):
        speed = np.abs(speed_m_s)
        table = np.interp(speed, self._speeds, self._forces)
        if np.any(speed > self.speed_max_m_s):
            table = np.where(speed > self.speed_max_m_s, self.law.viscous_force_N(speed), table)
        return table

    def yield_force_N(self, current_A):
        return self.law.yield_force_N(current_A)

    @property
    def max_yield_force_N(self) -> float:
        return self.law.max_yield_force_N

    def current_for_yield_A(self, yield_N):
        return self.law.current_for_yield_A(yield_N)

    def __getattr__(self, name):
        """Everything else (geometry, pressure drops, ...) is the wrapped model's."""
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.law, name)


@dataclass(frozen=True)
class Coil:
    """SPEC §1.3: L di/dt = u V_bus - R i driven by an H-bridge duty u in [-1, 1], then a first-order field lag."""

    resistance_ohm: float
    inductance_H: float
    bus_voltage_V: float
    field_lag_s: float

    def current_rate_A_per_s(self, current_A, duty):
        return (np.clip(duty, -1.0, 1.0) * self.bus_voltage_V - self.resistance_ohm * current_A) / self.inductance_H

    def field_rate_A_per_s(self, field_current_A, current_A):
        """The yield stress follows the coil current through a first-order lag; the state is an equivalent current."""
        return (np.abs(current_A) - field_current_A) / self.field_lag_s

    @property
    def time_constant_s(self) -> float:
        return self.inductance_H / self.resistance_ohm


@dataclass(frozen=True)
class EndStop:
    """A stiff spring-damper engaging past either end of the stroke; it only pushes (never pulls)."""

    stiffness_N_per_m: float
    damping_N_s_per_m: float

    def force_N(self, stroke_m, stroke_rate_m_s, stroke_limit_m):
        """Force opposing further compression (positive) or extension (negative) past the ends [0, limit]."""
        damping = self.damping_N_s_per_m * stroke_rate_m_s
        bottom = stroke_m - stroke_limit_m
        bottom_force = np.maximum(self.stiffness_N_per_m * bottom + damping, 0.0) * (bottom > 0.0)
        top_force = np.minimum(self.stiffness_N_per_m * stroke_m + damping, 0.0) * (stroke_m < 0.0)
        return bottom_force + top_force

    def stored_energy_J(self, stroke_m, stroke_limit_m):
        over = np.maximum(stroke_m - stroke_limit_m, 0.0) + np.maximum(-stroke_m, 0.0)
        return 0.5 * self.stiffness_N_per_m * over * over


@dataclass(frozen=True)
class Device:
    """One absorber: a force law plus the parts around it (SPEC §1.3)."""

    name: str
    model: str
    law: ForceLaw
    tanh_sharpness_s_per_m: float
    coil: Coil
    end_stop: EndStop
    rod_area_m2: float
    accumulator_stiffness_N_per_m: float
    seal_friction_N: float

    def damper_force_N(self, rel_velocity_m_s, yield_N):
        """Dissipative force (viscous + yield + seal friction) with the sign of the relative velocity."""
        smooth_sign = np.tanh(self.tanh_sharpness_s_per_m * rel_velocity_m_s)
        return (self.law.viscous_force_N(rel_velocity_m_s) + yield_N + self.seal_friction_N) * smooth_sign

    def accumulator_force_N(self, stroke_m, precharge_Pa):
        """Gas spring: pre-charge on the rod area plus K_acc * stroke, only while the rod is in (stroke > 0)."""
        force = precharge_Pa * self.rod_area_m2 + self.accumulator_stiffness_N_per_m * stroke_m
        return force * (stroke_m > 0.0)

    def dynamic_range(self, speed_m_s, current_A):
        """DR = (F_V + F_MR) / F_V at a piston speed and current."""
        viscous = self.law.viscous_force_N(speed_m_s)
        return (viscous + self.law.yield_force_N(current_A)) / viscous


def _empirical_from(section: Section) -> EmpiricalFit:
    section.check_keys(["viscous_quadratic_N_s2_per_m2", "viscous_linear_N_s_per_m", "yield_quadratic_N_per_A2",
                        "yield_linear_N_per_A", "current_max"])
    fit = EmpiricalFit(
        viscous_quadratic=section.number("viscous_quadratic_N_s2_per_m2", 0.0, 1e6),
        viscous_linear=section.number("viscous_linear_N_s_per_m", 0.0, 1e6),
        yield_quadratic=section.number("yield_quadratic_N_per_A2", -1e5, 0.0),
        yield_linear=section.number("yield_linear_N_per_A", 0.0, 1e6, lo_open=True),
        max_current_A=section.quantity("current_max", "current", 0.0, 50.0, lo_open=True),
    )
    # F_MR must rise monotonically up to I_max so the controller can invert it (SPEC §1.1).
    if fit.yield_quadratic < 0 and fit.max_current_A > fit.yield_linear / (-2.0 * fit.yield_quadratic):
        raise section.error("current_max", "F_MR(I) is not monotone up to current_max; lower it")
    return fit


def load_device(name: str = "built", model: str | None = None, config: Path | None = None) -> Device:
    """Load config/absorbers/<name>.toml and build the requested force law (default: the file's default_model)."""
    known = device_names(config)
    if name not in known:
        raise ConfigError(f"{(config or config_dir()) / 'absorbers'}", "device",
                          f"{name!r} is not a device file there; devices: {list(known)}")
    top = load_named(f"absorbers/{name}.toml", config)
    top.check_keys(["name", "description", "default_model", "tanh_sharpness_s_per_m", "empirical", "bpm", "coil",
                    "end_stop", "accumulator", "seal_friction"])
    model = model or top.string("default_model", ABSORBER_MODELS)
    if model not in ABSORBER_MODELS:
        raise top.error("default_model", f"{model!r} is not one of {list(ABSORBER_MODELS)}")
    if model == "empirical":
        if not top.has("empirical"):
            raise top.error("empirical", f"device {name!r} has no empirical fit; use --absorber-model bpm")
        law: ForceLaw = _empirical_from(top.sub("empirical"))
    else:
        from .bpm import bpm_from  # BPM needs the fluid data as well; kept in its own module

        law = TabulatedViscous(bpm_from(top.sub("bpm"), modified=(model == "bpm-modified"), config=config))
    coil = top.sub("coil")
    end = top.sub("end_stop")
    acc = top.sub("accumulator")
    rod = acc.quantity("rod_diameter", "length", 0.0, 0.2, lo_open=True)
    return Device(
        name=name,
        model=model,
        law=law,
        tanh_sharpness_s_per_m=top.number("tanh_sharpness_s_per_m", 1.0, 1e5),
        coil=Coil(
            resistance_ohm=coil.quantity("resistance", "resistance", 0.0, 1e3, lo_open=True),
            inductance_H=coil.quantity("inductance", "inductance", 0.0, 10.0, lo_open=True),
            bus_voltage_V=coil.quantity("bus_voltage", "voltage", 0.0, 1e3, lo_open=True),
            field_lag_s=coil.quantity("field_lag", "time", 0.0, 1.0, lo_open=True),
        ),
        end_stop=EndStop(
            stiffness_N_per_m=end.quantity("stiffness", "stiffness", 0.0, 1e10, lo_open=True),
            damping_N_s_per_m=end.quantity("damping", "damping", 0.0, 1e8),
        ),
        rod_area_m2=float(np.pi / 4.0 * rod * rod),
        accumulator_stiffness_N_per_m=acc.quantity("stiffness", "stiffness", 0.0, 1e8),
        seal_friction_N=top.sub("seal_friction").quantity("force", "force", 0.0, 1e5),
    )
