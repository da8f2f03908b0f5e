"""One MREA geometry evaluated on the Bingham-plastic model (SPEC.md §1.2), and the bounds of the design study.

Nothing here re-derives a formula: every pressure drop, friction factor and loss coefficient is physics/bpm.py's.
A `Geometry` whose length fields are numpy arrays evaluates many designs in one call (bpm.py's functions are
numpy throughout), which is what makes the multi-start search of pareto.py cheap.

What the design study fixes (SPEC §1.2): the yield stress at its operating value tau_MR = 45 kPa, so
F_MR = n (2 L_a tau / d) A_p; the fluid field H_f that gives that stress (the fluid's table: 200 kA/m) and the
steel field H_s = 1.4 kA/m; the coil current is then the magnetic circuit's
    N I = H_f 2d + H_s (2 L_a + 2 L_c + D_p).
The fluid, the steel field, the modified-BPM losses and the rod are those of a base device (default: built).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import ConfigError, load_named
from ..physics.absorber import device_names
from ..physics.bpm import (
    BpmForceLaw,
    Fluid,
    Geometry,
    MagneticCircuit,
    ModifiedLosses,
    bpm_from,
    losses_from,
    piston_area_m2,
)
from ..units import INCH

OPERATING_YIELD_STRESS_PA = 45e3  # SPEC §1.2: tau_MR at H ~ 200 kA/m
DEFAULT_ROD_M = 1.0 * INCH
DEFAULT_ROUGHNESS_M = 0.01e-3
DESIGN_SPEED_M_S = 8.0
COIL_COUNTS = (3, 4, 5)

# SPEC §1.2 design bounds, SI: name -> (lo, hi, unit of the flag's message, the unit's size in SI)
BOUNDS: dict[str, tuple[float, float, str, float]] = {
    "active_length_m": (0.4 * INCH, 1.2 * INCH, "in", INCH),
    "coil_length_m": (0.4 * INCH, 1.2 * INCH, "in", INCH),
    "gap_m": (0.1e-3, 5e-3, "mm", 1e-3),
    "coil_gap_m": (0.1e-3, 5e-3, "mm", 1e-3),
    "bore_m": (2.0 * INCH, 5.0 * INCH, "in", INCH),
}
TURNS_BOUNDS = (200, 400)
VARIABLES = tuple(BOUNDS)  # the continuous design vector, in this order

# The housing's inner length is not published. Default: the built device's piston, 5 x (1.2 + 0.4) in = 8 in,
# plus its 10 in of stroke (SPEC §3 drop tower: "usable stroke 7 in of 10"), so the built device leaves 10 in.
DEFAULT_HOUSING_LENGTH_M = 18.0 * INCH


class DesignInputError(ValueError):
    """A design input outside what the study allows: names the flag and its allowed range."""

    def __init__(self, flag: str, reason: str):
        self.flag, self.reason = flag, reason
        super().__init__(f"{flag}: {reason}")


def bound_text(name: str) -> str:
    lo, hi, unit, size = BOUNDS[name]
    return f"[{lo / size:g}, {hi / size:g}] {unit} ([{lo:.6g}, {hi:.6g}] m)"


@dataclass(frozen=True)
class Basis:
    """What the study holds fixed, from the base device's files (picklable: sent to every batch worker)."""

    base_device: str
    fluid: Fluid
    losses: ModifiedLosses
    operating_steel_field_A_per_m: float  # H_s at the operating point
    operating_fluid_field_A_per_m: float  # of the base device's circuit (fixes H_s/H_f)
    yield_stress_Pa: float  # tau_MR the study designs for
    rod_m: float
    roughness_m: float

    @property
    def fluid_field_A_per_m(self) -> float:
        """H_f that gives the design yield stress (the fluid's tau(H) table, inverted)."""
        return float(self.fluid.field_for_yield_stress_A_per_m(self.yield_stress_Pa))

    @property
    def steel_field_A_per_m(self) -> float:
        """H_s at that fluid field (H_s proportional to H_f, as physics/bpm.MagneticCircuit takes it)."""
        return self.operating_steel_field_A_per_m * self.fluid_field_A_per_m / self.operating_fluid_field_A_per_m

    def circuit(self, turns: int) -> MagneticCircuit:
        return MagneticCircuit(int(turns), self.operating_steel_field_A_per_m, self.operating_fluid_field_A_per_m)

    def law(self, geometry: Geometry, modified: bool = False, turns: int = TURNS_BOUNDS[1],
            max_current_A: float = 1.0) -> BpmForceLaw:
        return BpmForceLaw(geometry, self.fluid, self.circuit(turns), max_current_A,
                           self.losses if modified else None)


def load_basis(base_device: str = "built", config: Path | None = None, yield_stress_Pa: float =
               OPERATING_YIELD_STRESS_PA, rod_m: float = DEFAULT_ROD_M,
               roughness_m: float = DEFAULT_ROUGHNESS_M) -> Basis:
    """The fluid, steel field and modified losses of a device file that has a [bpm] table."""
    known = device_names(config)
    if base_device not in known:
        raise DesignInputError("--base-device", f"{base_device!r} is not a device file of config/absorbers/; "
                                                f"devices: {list(known)}")
    top = load_named(f"absorbers/{base_device}.toml", config)
    if not top.has("bpm"):
        raise DesignInputError("--base-device", f"{base_device!r} has no [bpm] table (fluid, magnetic circuit)")
    law = bpm_from(top.sub("bpm"), modified=False, config=config)
    fluid = law.fluid
    if not 0.0 < yield_stress_Pa < fluid.yield_stress_Pa[-1]:
        raise DesignInputError("--yield-stress", f"{yield_stress_Pa:g} Pa is outside the fluid {fluid.name}'s "
                                                 f"table (0, {fluid.yield_stress_Pa[-1]:g}) Pa")
    return Basis(base_device=base_device, fluid=fluid,
                 losses=losses_from(load_named("absorbers/bpm_losses.toml", config).sub("modified")),
                 operating_steel_field_A_per_m=law.circuit.operating_steel_field_A_per_m,
                 operating_fluid_field_A_per_m=law.circuit.operating_fluid_field_A_per_m,
                 yield_stress_Pa=float(yield_stress_Pa), rod_m=float(rod_m), roughness_m=float(roughness_m))


def geometry(coils: int, basis: Basis, active_length_m: Any, coil_length_m: Any, gap_m: Any, coil_gap_m: Any,
             bore_m: Any) -> Geometry:
    """A bpm.Geometry; the lengths may be arrays of equal shape (one design per element)."""
    return Geometry(int(coils), active_length_m, coil_length_m, gap_m, coil_gap_m, bore_m, basis.rod_m,
                    basis.roughness_m)


def check_geometry(coils: int, turns: int, values: dict[str, float], rod_m: float, in_bounds: bool = True) -> None:
    """Refuse a geometry outside the study: the flag, its value and the allowed range."""
    flags = {"active_length_m": "--active-length", "coil_length_m": "--coil-length", "gap_m": "--gap",
             "coil_gap_m": "--coil-gap", "bore_m": "--bore"}
    if coils not in COIL_COUNTS:
        raise DesignInputError("--coils", f"{coils} is not one of the study's coil counts {list(COIL_COUNTS)}")
    if not TURNS_BOUNDS[0] <= turns <= TURNS_BOUNDS[1]:
        raise DesignInputError("--turns", f"{turns} is outside [{TURNS_BOUNDS[0]}, {TURNS_BOUNDS[1]}] turns per coil")
    for name, value in values.items():
        lo, hi = BOUNDS[name][:2]
        if not math.isfinite(value) or (in_bounds and not lo * (1 - 1e-12) <= value <= hi * (1 + 1e-12)):
            raise DesignInputError(flags[name], f"{value:g} m is outside the SPEC §1.2 bounds {bound_text(name)}")
    if values["gap_m"] > values["coil_gap_m"]:
        raise DesignInputError("--gap", f"d = {values['gap_m']:g} m exceeds the coil gap d_c = "
                                        f"{values['coil_gap_m']:g} m: the study requires d <= d_c")
    piston = values["bore_m"] - 2.0 * values["gap_m"]
    if not 0.0 < rod_m < piston:
        raise DesignInputError("--rod", f"{rod_m:g} m: the rod must lie in (0, D_p) = (0, {piston:.6g}) m "
                                        "(D_p = D_in - 2d, the piston)")


def ampere_turns_A(basis: Basis, g: Geometry) -> Any:
    """N I = H_f 2d + H_s (2 L_a + 2 L_c + D_p) at the design field (arrays for an array geometry)."""
    return basis.fluid_field_A_per_m * basis.circuit(TURNS_BOUNDS[1]).ampere_turns_per_fluid_field_m(g)


def forces(basis: Basis, g: Geometry, speed_m_s: float, modified: bool = False) -> tuple[Any, Any]:
    """(F_V at speed, F_MR at the design yield stress), arrays for an array geometry."""
    law = basis.law(g, modified)
    return law.viscous_force_N(speed_m_s), law.yield_force_at_stress_N(basis.yield_stress_Pa)


def piston_length_m(g: Geometry) -> float:
    """n stages of an active length and a coil section in series: n (L_a + L_c).

    L_a is a stage's active length as F_MR = n 2 L_a tau/d A_p counts it (the factor 2 is the Bingham plug-flow
    factor of a parallel-plate valve); the circuit's 2 L_a + 2 L_c is the flux going out along the core and back
    along the housing over one stage."""
    return float(g.coils * (g.active_length_m + g.coil_length_m))


def evaluate(basis: Basis, g: Geometry, turns: int, speed_m_s: float, current_A: float | None = None,
             housing_length_m: float = DEFAULT_HOUSING_LENGTH_M) -> dict[str, Any]:
    """Every term of one design: the pressure drops of the plain and modified BPM at speed_m_s, F_V, F_MR at the
    basis' yield stress (or at current_A through the magnetic circuit), the current, dynamic range, lengths."""
    circuit = basis.circuit(turns)
    if current_A is None:
        stress = basis.yield_stress_Pa
        field = basis.fluid_field_A_per_m
        current = float(circuit.current_for_fluid_field_A(g, field))
    else:
        current = float(current_A)
        field = float(circuit.fluid_field_A_per_m(g, current))
        stress = float(basis.fluid.yield_stress_at_Pa(field))
    drops, viscous = {}, {}
    for label, modified in (("plain", False), ("modified", True)):
        law = basis.law(g, modified, turns)
        terms = {k: float(v) for k, v in law.pressure_drops_Pa(speed_m_s).items()}
        terms["total"] = sum(terms.values())
        drops[label] = terms
        viscous[label] = float(law.viscous_force_N(speed_m_s))
    yield_N = float(basis.law(g).yield_force_at_stress_N(stress))
    piston = piston_length_m(g)
    operating = float(circuit.current_for_fluid_field_A(g, basis.fluid_field_A_per_m))
    return {
        "F_V_N": viscous["plain"],
        "F_V_modified_N": viscous["modified"],
        "F_MR_N": yield_N,
        "dynamic_range": (viscous["plain"] + yield_N) / viscous["plain"],
        "dynamic_range_modified": (viscous["modified"] + yield_N) / viscous["modified"],
        "current_A": current,
        "operating_current_A": operating,
        "ampere_turns_A": operating * turns,
        "yield_stress_Pa": stress,
        "fluid_field_A_per_m": field,
        "piston_length_m": piston,
        "stroke_left_m": housing_length_m - piston,
        "housing_length_m": housing_length_m,
        "piston_area_m2": float(piston_area_m2(g)),
        "pressure_drops_Pa": drops,
        "inputs": {"coils": g.coils, "active_length_m": g.active_length_m, "coil_length_m": g.coil_length_m,
                   "gap_m": g.gap_m, "coil_gap_m": g.coil_gap_m, "bore_m": g.bore_m, "rod_m": g.rod_diameter_m,
                   "turns": int(turns), "roughness_m": g.roughness_m, "velocity_m_s": speed_m_s,
                   "fluid": basis.fluid.name, "base_device": basis.base_device,
                   "yield_stress_Pa": basis.yield_stress_Pa if current_A is None else None,
                   "current_A": current_A},
    }


__all__ = ["Basis", "BOUNDS", "COIL_COUNTS", "ConfigError", "DesignInputError", "TURNS_BOUNDS", "VARIABLES",
           "ampere_turns_A", "check_geometry", "evaluate", "forces", "geometry", "load_basis", "piston_length_m"]
