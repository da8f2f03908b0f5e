"""Bingham-plastic model with minor losses (BPM) of the MR energy absorber, plain and modified (SPEC.md §1.2).

The valve is a double-ended piston with n coil stages. Per stage the fluid passes an active (MR) annulus of
length L_a and gap d, and a coil annulus of length L_c and gap d_c. The stroking load splits into

    F_MR = n * (2 L_a tau_MR / d) * A_p                                    (yield part, set by the coil current)
    F_V  = A_p * [n (dP_eta + dP_ml + dP_coil) + dP_E]                     (viscous part, no field)

Geometry the spec leaves open, and what is taken here:
  * piston diameter D_p = D_in - 2d: the piston sits in the bore with the annular gap d all round;
  * mean valve diameter D_b = D_in - d: the mid-line diameter of that annulus (between D_p and D_in), so the
    valve flow area is A_d = pi D_b d, exactly the area of an annulus of width d inside the bore;
  * the coil annulus lies against the bore wall (SPEC: r_o = D_in/2, r_i = r_o - d_c). With d = d_c (both
    devices of the SPEC table) A_d equals A_c, so the sudden contraction/expansion between stages vanishes.

Friction factors: Darcy, laminar C/Re up to Re = 2000, linear blend to the turbulent value at Re = 4000, Haaland
above (1/sqrt f, not the source's 1/f^2 typo). The valve annulus uses C = 96 with D_h = 2d (parallel plates);
the coil annulus uses C = 64 with the laminar-equivalent diameter D_h,eff = 2(r_o - r_i)/zeta, and the same
D_h,eff in Re_eff and in the relative roughness of its turbulent branch.

The modified BPM adds, once per device at the piston ends (area ratio A_d/A_p), a gradual contraction, a
gradual expansion and flow bends, and uses the fully rough Darcy factor as the turbulent branch for walls coated
with epoxy. Which walls, the Idelchik factors, the bend angle and R_c/D_h are configuration
(config/absorbers/bpm_losses.toml), because the spec does not publish them.

Yield stress: tau_MR(H) is interpolated in the fluid's table (config/absorbers/fluid_<name>.toml); the fluid
field H_f comes from the magnetic circuit N I = H_f 2d + H_s (2 L_a + 2 L_c + D_p), see MagneticCircuit.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import Section, load_named

LAMINAR_LIMIT_RE = 2000.0
TURBULENT_LIMIT_RE = 4000.0
VALVE_LAMINAR_CONSTANT = 96.0  # f Re of flow between parallel plates (thin annulus), D_h = 2d
ANNULUS_LAMINAR_CONSTANT = 64.0  # f Re_eff of a circular pipe, used with the annulus' laminar-equivalent diameter
_TINY_RE = 1e-300  # keeps C/Re finite at rest; f * V^2 then goes to zero with V


# --- geometry --------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Geometry:
    """One row of the SPEC §1.2 table, in SI."""

    coils: int
    active_length_m: float  # L_a
    coil_length_m: float  # L_c
    gap_m: float  # d
    coil_gap_m: float  # d_c
    bore_m: float  # D_in
    rod_diameter_m: float  # D_r
    roughness_m: float  # epsilon of the (steel) walls

    @property
    def piston_diameter_m(self) -> float:
        """D_p = D_in - 2d."""
        return self.bore_m - 2.0 * self.gap_m

    @property
    def valve_diameter_m(self) -> float:
        """D_b = D_in - d, the mid-line of the annular gap (not given by the spec; see the module docstring)."""
        return self.bore_m - self.gap_m

    @property
    def coil_outer_radius_m(self) -> float:
        return self.bore_m / 2.0

    @property
    def coil_inner_radius_m(self) -> float:
        return self.coil_outer_radius_m - self.coil_gap_m

    @property
    def steel_path_m(self) -> float:
        """Length of the flux path in steel per coil: 2 L_a + 2 L_c + D_p."""
        return 2.0 * self.active_length_m + 2.0 * self.coil_length_m + self.piston_diameter_m


def piston_area_m2(g: Geometry) -> float:
    """A_p = pi/4 (D_p^2 - D_r^2): the annular piston face of the double-ended rod."""
    return np.pi / 4.0 * (g.piston_diameter_m ** 2 - g.rod_diameter_m ** 2)


def valve_area_m2(g: Geometry) -> float:
    """A_d = pi D_b d: flow area of the active (MR) gap."""
    return np.pi * g.valve_diameter_m * g.gap_m


def coil_gap_area_m2(g: Geometry) -> float:
    """A_c = pi (r_o^2 - r_i^2): flow area of the coil gap."""
    return np.pi * (g.coil_outer_radius_m ** 2 - g.coil_inner_radius_m ** 2)


def valve_hydraulic_diameter_m(g: Geometry) -> float:
    """D_h = 2d (parallel-plate limit of the thin annulus)."""
    return 2.0 * g.gap_m


def annulus_zeta(outer_radius_m: float, inner_radius_m: float) -> float:
    """zeta of SPEC §1.2; tends to 1.5 for a thin annulus, so D_h,eff -> 2/3 D_h and 64/Re_eff -> 96/Re."""
    r_o, r_i = outer_radius_m, inner_radius_m
    area_term = r_o ** 2 - r_i ** 2
    poiseuille_term = r_o ** 4 - r_i ** 4 - area_term ** 2 / np.log(r_o / r_i)
    return (r_o - r_i) ** 2 * area_term / poiseuille_term


def coil_effective_diameter_m(g: Geometry) -> float:
    """D_h,eff = 2 (r_o - r_i) / zeta of the coil annulus."""
    r_o, r_i = g.coil_outer_radius_m, g.coil_inner_radius_m
    return 2.0 * (r_o - r_i) / annulus_zeta(r_o, r_i)


def valve_velocity_m_s(g: Geometry, piston_speed_m_s):
    """V_d = A_p V_p / A_d (continuity)."""
    return piston_area_m2(g) * piston_speed_m_s / valve_area_m2(g)


def coil_gap_velocity_m_s(g: Geometry, piston_speed_m_s):
    """V_c = A_p V_p / A_c."""
    return piston_area_m2(g) * piston_speed_m_s / coil_gap_area_m2(g)


def reynolds_number(density_kg_m3: float, velocity_m_s, diameter_m: float, viscosity_Pa_s: float):
    """Re = rho V D / eta."""
    return density_kg_m3 * np.abs(velocity_m_s) * diameter_m / viscosity_Pa_s


# --- friction factors ------------------------------------------------------------------------------------------

def haaland_darcy(re, relative_roughness: float):
    """Haaland: 1/sqrt(f) = -1.8 log10[((eps/D_h)/3.7)^1.11 + 6.9/Re] (the source's '1/f^2' is a typo)."""
    re = np.maximum(re, _TINY_RE)
    inverse_sqrt_f = -1.8 * np.log10((relative_roughness / 3.7) ** 1.11 + 6.9 / re)
    return 1.0 / inverse_sqrt_f ** 2


def fully_rough_darcy(relative_roughness: float) -> float:
    """Fully rough (von Karman) limit: 1/sqrt(f) = 2 log10(3.7 / (eps/D_h)); independent of Re."""
    return 1.0 / (2.0 * np.log10(3.7 / relative_roughness)) ** 2


def darcy_factor(re, relative_roughness: float, laminar_constant: float = VALVE_LAMINAR_CONSTANT,
                 fully_rough: bool = False):
    """Piecewise Darcy factor: C/Re to Re 2000, linear blend to f_turb(4000) at Re 4000, turbulent above.

    The turbulent branch is Haaland's, or the fully rough factor for rough (epoxy) walls (modified BPM).
    The blend ends on f_turb(4000), so f is continuous at both limits.
    """
    re = np.maximum(np.asarray(re, dtype=float), _TINY_RE)

    def turbulent(r):
        if fully_rough:
            # broadcast, not full_like: the roughness is an array when the geometry is (design/ evaluates many)
            return np.zeros_like(r) + fully_rough_darcy(relative_roughness)
        return haaland_darcy(r, relative_roughness)

    laminar = laminar_constant / re
    blend_weight = (re - LAMINAR_LIMIT_RE) / (TURBULENT_LIMIT_RE - LAMINAR_LIMIT_RE)
    blend = (1.0 - blend_weight) * laminar + blend_weight * turbulent(np.array(TURBULENT_LIMIT_RE))
    return np.where(re <= LAMINAR_LIMIT_RE, laminar, np.where(re < TURBULENT_LIMIT_RE, blend, turbulent(re)))


# --- minor loss coefficients (referred to the velocity in the small area) --------------------------------------

def sudden_contraction_K(small_to_large_area: float) -> float:
    """K_SC or K_entry = 0.42 (1 - A_small/A_large)."""
    return 0.42 * (1.0 - small_to_large_area)


def sudden_expansion_K(small_to_large_area: float) -> float:
    """K_SE or K_exit = (1 - A_small/A_large)^2 (Borda-Carnot)."""
    return (1.0 - small_to_large_area) ** 2


def gradual_contraction_K(idelchik_factor: float, small_to_large_area: float) -> float:
    """K_GC = K'_GC (1 - A0/A1)."""
    return idelchik_factor * (1.0 - small_to_large_area)


def gradual_expansion_K(idelchik_factor: float, small_to_large_area: float) -> float:
    """K_GE = K'_GE (1 - A0/A1)^2."""
    return idelchik_factor * (1.0 - small_to_large_area) ** 2


def bend_angle_factor(angle_deg: float) -> float:
    """A_FB: 0.9 sin(alpha) to 70 deg, 1 at 90 deg, 0.7 + 0.35 alpha/90 from 100 deg (Idelchik).

    The spec leaves 70-90 and 90-100 deg open; linear interpolation between the neighbouring values is used there.
    """
    if angle_deg <= 70.0:
        return 0.9 * np.sin(np.radians(angle_deg))
    if angle_deg >= 100.0:
        return 0.7 + 0.35 * angle_deg / 90.0
    knots = [70.0, 90.0, 100.0]
    values = [0.9 * np.sin(np.radians(70.0)), 1.0, 0.7 + 0.35 * 100.0 / 90.0]
    return float(np.interp(angle_deg, knots, values))


def bend_radius_factor(radius_to_diameter: float) -> float:
    """B_FB: 0.21/(R_c/D_h)^2.5 for 0.5 <= R_c/D_h <= 1, 0.21/sqrt(R_c/D_h) above (both 0.21 at 1)."""
    if radius_to_diameter < 0.5:
        raise ValueError(f"R_c/D_h = {radius_to_diameter} is below the range 0.5.. of the bend correlation")
    if radius_to_diameter <= 1.0:
        return 0.21 / radius_to_diameter ** 2.5
    return 0.21 / np.sqrt(radius_to_diameter)


def flow_bend_K(angle_deg: float, radius_to_diameter: float) -> float:
    """K_FB = A_FB B_FB."""
    return bend_angle_factor(angle_deg) * bend_radius_factor(radius_to_diameter)


# --- fluid and magnetic circuit --------------------------------------------------------------------------------

@dataclass(frozen=True)
class Fluid:
    """An MR fluid: density, off-state viscosity and the tau_MR(H) curve (piecewise linear, held past its end)."""

    name: str
    density_kg_m3: float
    viscosity_Pa_s: float
    field_A_per_m: tuple[float, ...]  # strictly increasing, from 0
    yield_stress_Pa: tuple[float, ...]  # strictly increasing, from 0

    def yield_stress_at_Pa(self, field_A_per_m):
        return np.interp(field_A_per_m, self.field_A_per_m, self.yield_stress_Pa)

    def field_for_yield_stress_A_per_m(self, yield_stress_Pa):
        """Inverse of the table (exact for piecewise-linear interpolation of a strictly increasing curve)."""
        return np.interp(yield_stress_Pa, self.yield_stress_Pa, self.field_A_per_m)


@dataclass(frozen=True)
class MagneticCircuit:
    """N I = H_f 2d + H_s (2 L_a + 2 L_c + D_p) per coil (SPEC §1.2).

    The steel field H_s is taken proportional to the fluid field (steel of constant permeability), fixed by the
    operating point H_s = 1.4 kA/m at H_f = 200 kA/m. A constant H_s = 1.4 kA/m would leave no field at all below
    about 0.7 A in the built device, which the tests of that device (F_MR nearly linear from 0 A) contradict.
    """

    turns_per_coil: int
    operating_steel_field_A_per_m: float
    operating_fluid_field_A_per_m: float

    def ampere_turns_per_fluid_field_m(self, g: Geometry) -> float:
        """N I / H_f = 2d + (H_s/H_f) (2 L_a + 2 L_c + D_p): the circuit's effective length."""
        steel_ratio = self.operating_steel_field_A_per_m / self.operating_fluid_field_A_per_m
        return 2.0 * g.gap_m + steel_ratio * g.steel_path_m

    def fluid_field_A_per_m(self, g: Geometry, current_A):
        return self.turns_per_coil * np.asarray(current_A, dtype=float) / self.ampere_turns_per_fluid_field_m(g)

    def current_for_fluid_field_A(self, g: Geometry, field_A_per_m):
        return np.asarray(field_A_per_m, dtype=float) * self.ampere_turns_per_fluid_field_m(g) / self.turns_per_coil


# --- modified-BPM losses ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ModifiedLosses:
    """The additions of the modified BPM (SPEC §1.2), values from config/absorbers/bpm_losses.toml."""

    contraction_factor: float  # K'_GC
    expansion_factor: float  # K'_GE
    bend_angle_deg: float  # alpha
    bend_radius_ratio: float  # R_c / D_h
    bends_per_device: int
    rough_wall_roughness_m: float  # epsilon of the epoxy coating
    rough_valve_gap: bool
    rough_coil_gap: bool

    def device_K(self, small_to_large_area: float) -> float:
        """K_GC + K_GE + bends * K_FB, applied once per device at the piston ends."""
        return (gradual_contraction_K(self.contraction_factor, small_to_large_area)
                + gradual_expansion_K(self.expansion_factor, small_to_large_area)
                + self.bends_per_device * flow_bend_K(self.bend_angle_deg, self.bend_radius_ratio))


# --- the force law ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BpmForceLaw:
    """SPEC §1.2 as a ForceLaw: F_V(speed) from the pressure drops, F_MR(current) through the magnetic circuit."""

    geometry: Geometry
    fluid: Fluid
    circuit: MagneticCircuit
    max_current_A: float
    losses: ModifiedLosses | None = None  # None: plain BPM

    @property
    def modified(self) -> bool:
        return self.losses is not None

    # pressure drops, each a function of the piston speed (arrays of any shape)

    def _dynamic_pressure_Pa(self, velocity_m_s):
        return 0.5 * self.fluid.density_kg_m3 * velocity_m_s ** 2

    def valve_friction_Pa(self, speed_m_s):
        """dP_eta = rho/2 V_d^2 f L_a/(2d), per stage."""
        g, fl = self.geometry, self.fluid
        v_d = valve_velocity_m_s(g, np.abs(speed_m_s))
        d_h = valve_hydraulic_diameter_m(g)
        losses = self.losses
        rough = losses is not None and losses.rough_valve_gap
        roughness = losses.rough_wall_roughness_m if losses is not None and rough else g.roughness_m
        f = darcy_factor(reynolds_number(fl.density_kg_m3, v_d, d_h, fl.viscosity_Pa_s), roughness / d_h,
                         VALVE_LAMINAR_CONSTANT, fully_rough=rough)
        return self._dynamic_pressure_Pa(v_d) * f * g.active_length_m / d_h

    def coil_friction_Pa(self, speed_m_s):
        """dP_coil = rho/2 V_c^2 f_c L_c/(2 d_c), per stage; f_c from Re_eff on D_h,eff with 64/Re_eff."""
        g, fl = self.geometry, self.fluid
        v_c = coil_gap_velocity_m_s(g, np.abs(speed_m_s))
        d_eff = coil_effective_diameter_m(g)
        losses = self.losses
        rough = losses is not None and losses.rough_coil_gap
        roughness = losses.rough_wall_roughness_m if losses is not None and rough else g.roughness_m
        f_c = darcy_factor(reynolds_number(fl.density_kg_m3, v_c, d_eff, fl.viscosity_Pa_s), roughness / d_eff,
                           ANNULUS_LAMINAR_CONSTANT, fully_rough=rough)
        return self._dynamic_pressure_Pa(v_c) * f_c * g.coil_length_m / (2.0 * g.coil_gap_m)

    def stage_minor_loss_Pa(self, speed_m_s):
        """dP_ml = rho/2 V_d^2 (K_SC + K_SE), per stage, between the valve gap and the coil gap."""
        g = self.geometry
        ratio = valve_area_m2(g) / coil_gap_area_m2(g)  # <= 1 because d <= d_c (checked on loading)
        k = sudden_contraction_K(ratio) + sudden_expansion_K(ratio)
        return self._dynamic_pressure_Pa(valve_velocity_m_s(g, np.abs(speed_m_s))) * k

    def device_end_loss_Pa(self, speed_m_s):
        """dP_E = rho/2 V_d^2 (K_entry + K_exit), once per device; plus K_GC + K_GE + K_FB in the modified BPM."""
        g = self.geometry
        ratio = valve_area_m2(g) / piston_area_m2(g)
        k = sudden_contraction_K(ratio) + sudden_expansion_K(ratio)
        if self.losses is not None:  # the modified BPM
            k += self.losses.device_K(ratio)
        return self._dynamic_pressure_Pa(valve_velocity_m_s(g, np.abs(speed_m_s))) * k

    def pressure_drops_Pa(self, speed_m_s) -> dict:
        """Each term of F_V / A_p, for a reader to check (per-stage terms already multiplied by n)."""
        n = self.geometry.coils
        return {
            "valve_friction": n * self.valve_friction_Pa(speed_m_s),
            "stage_minor_losses": n * self.stage_minor_loss_Pa(speed_m_s),
            "coil_friction": n * self.coil_friction_Pa(speed_m_s),
            "device_ends": self.device_end_loss_Pa(speed_m_s),
        }

    def viscous_force_N(self, speed_m_s):
        """F_V = A_p [n (dP_eta + dP_ml + dP_coil) + dP_E] at |speed|."""
        return piston_area_m2(self.geometry) * sum(self.pressure_drops_Pa(speed_m_s).values())

    # yield force

    def yield_force_per_stress_m2(self) -> float:
        """F_MR / tau_MR = n (2 L_a/d) A_p."""
        g = self.geometry
        return g.coils * 2.0 * g.active_length_m / g.gap_m * piston_area_m2(g)

    def yield_force_at_stress_N(self, yield_stress_Pa):
        """F_MR = n 2 L_a tau_MR / d A_p."""
        return self.yield_force_per_stress_m2() * yield_stress_Pa

    def yield_force_N(self, current_A):
        current = np.clip(current_A, 0.0, self.max_current_A)
        field = self.circuit.fluid_field_A_per_m(self.geometry, current)
        return self.yield_force_at_stress_N(self.fluid.yield_stress_at_Pa(field))

    @property
    def max_yield_force_N(self) -> float:
        return float(self.yield_force_N(self.max_current_A))

    def current_for_yield_A(self, yield_N):
        """Inverse of F_MR(I) on [0, I_max]: force -> yield stress -> fluid field -> current."""
        force = np.clip(yield_N, 0.0, self.max_yield_force_N)
        field = self.fluid.field_for_yield_stress_A_per_m(force / self.yield_force_per_stress_m2())
        return np.clip(self.circuit.current_for_fluid_field_A(self.geometry, field), 0.0, self.max_current_A)


# --- configuration ---------------------------------------------------------------------------------------------

def geometry_from(section: Section) -> Geometry:
    g = Geometry(
        coils=section.integer("coils", 1, 20),
        active_length_m=section.quantity("active_length", "length", 0.0, 1.0, lo_open=True),
        coil_length_m=section.quantity("coil_length", "length", 0.0, 1.0, lo_open=True),
        gap_m=section.quantity("gap", "length", 0.0, 0.05, lo_open=True),
        coil_gap_m=section.quantity("coil_gap", "length", 0.0, 0.05, lo_open=True),
        bore_m=section.quantity("bore", "length", 0.0, 1.0, lo_open=True),
        rod_diameter_m=section.quantity("rod_diameter", "length", 0.0, 1.0, lo_open=True),
        roughness_m=section.quantity("roughness", "length", 0.0, 1e-3),
    )
    if g.rod_diameter_m >= g.piston_diameter_m:
        raise section.error("rod_diameter", "the rod must be thinner than the piston D_p = D_in - 2d")
    if not g.gap_m <= g.coil_gap_m < g.bore_m / 2.0:
        # SPEC's losses (and its design study, d <= d_c) take the valve gap as the narrowest section
        raise section.error("coil_gap", "must be at least the valve gap d and less than the bore radius")
    return g


def fluid_from(section: Section) -> Fluid:
    section.check_keys(["name", "description", "density_kg_per_m3", "viscosity_Pa_s", "field_kA_per_m",
                        "yield_stress_kPa"])
    fields = section.numbers("field_kA_per_m")
    stresses = section.numbers("yield_stress_kPa", length=len(fields))
    if fields[0] != 0.0 or stresses[0] != 0.0:
        raise section.error("field_kA_per_m", "the tau(H) table must start at (0, 0)")
    for key, values in (("field_kA_per_m", fields), ("yield_stress_kPa", stresses)):
        if any(b <= a for a, b in zip(values, values[1:], strict=False)):
            raise section.error(key, "must be strictly increasing (the curve is inverted for the controller)")
    return Fluid(
        name=section.string("name"),
        density_kg_m3=section.number("density_kg_per_m3", 500.0, 10000.0),
        viscosity_Pa_s=section.number("viscosity_Pa_s", 0.0, 100.0, lo_open=True),
        field_A_per_m=tuple(1e3 * h for h in fields),
        yield_stress_Pa=tuple(1e3 * t for t in stresses),
    )


def losses_from(section: Section) -> ModifiedLosses:
    section.check_keys(["contraction_factor", "expansion_factor", "bend_angle", "bend_radius_ratio",
                        "bends_per_device", "rough_wall_roughness", "rough_valve_gap", "rough_coil_gap"])
    return ModifiedLosses(
        contraction_factor=section.number("contraction_factor", 0.0, 2.0),
        expansion_factor=section.number("expansion_factor", 0.0, 2.0),
        bend_angle_deg=np.degrees(section.quantity("bend_angle", "angle", 0.0, np.pi)),
        bend_radius_ratio=section.number("bend_radius_ratio", 0.5, 100.0),
        bends_per_device=section.integer("bends_per_device", 0, 20),
        rough_wall_roughness_m=section.quantity("rough_wall_roughness", "length", 0.0, 5e-3, lo_open=True),
        rough_valve_gap=section.boolean("rough_valve_gap"),
        rough_coil_gap=section.boolean("rough_coil_gap"),
    )


def bpm_from(section: Section, modified: bool, config: Path | None = None) -> BpmForceLaw:
    """Build the plain or modified BPM from a device's [bpm] table (and the fluid and loss files it needs)."""
    section.check_keys(["coils", "active_length", "coil_length", "gap", "coil_gap", "bore", "rod_diameter",
                        "roughness", "fluid", "turns_per_coil", "current_max", "operating_steel_field",
                        "operating_fluid_field"])
    geometry = geometry_from(section)
    fluid = fluid_from(load_named(f"absorbers/fluid_{section.string('fluid')}.toml", config))
    circuit = MagneticCircuit(
        turns_per_coil=section.integer("turns_per_coil", 1, 10000),
        operating_steel_field_A_per_m=section.quantity("operating_steel_field", "field", 0.0, 1e6),
        operating_fluid_field_A_per_m=section.quantity("operating_fluid_field", "field", 0.0, 1e7, lo_open=True),
    )
    losses = losses_from(load_named("absorbers/bpm_losses.toml", config).sub("modified")) if modified else None
    return BpmForceLaw(
        geometry=geometry,
        fluid=fluid,
        circuit=circuit,
        max_current_A=section.quantity("current_max", "current", 0.0, 50.0, lo_open=True),
        losses=losses,
    )
