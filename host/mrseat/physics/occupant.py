"""Lumped occupant models (SPEC.md §2): masses on one axis joined by nonlinear spring-damper links.

Body 0 is the seat pan; bodies 1..n are the occupant's segments. A link (upper i, lower j) carries
F = F_elastic(delta) + F_damping(delta, delta') with delta = z_i - z_j; it acts -F on i and +F on j.
Links of one law are evaluated together, so a model of any size costs a few numpy calls per step,
and every parameter may carry a leading batch axis (one occupant size per drop).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..config import ConfigError, Section, config_dir, load_named
from ..units import LB

OCCUPANTS = ("50th-male", "50th-male-rigid", "liu-50th", "patil-50th", "5th-female", "95th-male")


# ---- link laws: elastic force, damping force, elastic potential -------------------------------------------------
# Each takes delta = z_i - z_j (m), rate = z_i' - z_j' (m/s), the upper mass (kg) and the law's parameters.

def _proposed(delta, rate, upper_mass, p):
    """SPEC §2.1: K = alpha + beta |delta|^gamma, C = phi + chi |rate|^psi."""
    elastic = (p["alpha"] + p["beta"] * np.abs(delta) ** p["gamma"]) * delta
    damping = (p["phi"] + p["chi"] * np.abs(rate) ** p["psi"]) * rate
    return elastic, damping


def _proposed_potential(delta, p):
    g = p["gamma"]
    return 0.5 * p["alpha"] * delta ** 2 + p["beta"] * np.abs(delta) ** (g + 2.0) / (g + 2.0)


def _linear(delta, rate, upper_mass, p):
    return p["k"] * delta, p["c"] * rate


def _linear_potential(delta, p):
    return 0.5 * p["k"] * delta ** 2


def _cubic(delta, rate, upper_mass, p):
    """Patil's cubic links: F = k (delta + delta^3) + c (rate + rate^3)."""
    return p["k"] * (delta + delta ** 3), p["c"] * (rate + rate ** 3)


def _cubic_potential(delta, p):
    return p["k"] * (0.5 * delta ** 2 + 0.25 * delta ** 4)


def _linear_zeta(delta, rate, upper_mass, p):
    """Linear spring with damping C = 2 zeta sqrt(M K) (Liu)."""
    return p["k"] * delta, 2.0 * p["zeta"] * np.sqrt(upper_mass * p["k"]) * rate


def _liu_seat(delta, rate, upper_mass, p):
    """Liu's pelvis-seat link: K = a delta^2 in compression (delta < 0), else 0; C = 2 zeta sqrt(M K)."""
    stiffness = np.where(delta < 0.0, p["coefficient"] * delta ** 2, 0.0)
    return stiffness * delta, 2.0 * p["zeta"] * np.sqrt(upper_mass * stiffness) * rate


def _liu_seat_potential(delta, p):
    return np.where(delta < 0.0, 0.25 * p["coefficient"] * delta ** 4, 0.0)


def _liu_spine_stiffness(compression, p):
    quadratic = p["k0"] + p["k1"] * compression + p["k2"] * compression ** 2
    return np.where(compression < 0.0, p["k_extension"],
                    np.where(compression <= p["delta_break"], quadratic, p["k_beyond"]))


def _liu_spine(delta, rate, upper_mass, p):
    """Liu's torso-pelvis link, piecewise stiffness in compression = -(z_upper - z_lower), as printed."""
    stiffness = _liu_spine_stiffness(-delta, p)
    return stiffness * delta, 2.0 * p["zeta"] * np.sqrt(upper_mass * stiffness) * rate


def _liu_spine_potential(delta, p):
    x = -delta
    b = p["delta_break"]
    cubic = 0.5 * p["k0"] * x ** 2 + p["k1"] * x ** 3 / 3.0 + 0.25 * p["k2"] * x ** 4
    at_break = 0.5 * p["k0"] * b ** 2 + p["k1"] * b ** 3 / 3.0 + 0.25 * p["k2"] * b ** 4
    return np.where(x < 0.0, 0.5 * p["k_extension"] * x ** 2,
                    np.where(x <= b, cubic, at_break + 0.5 * p["k_beyond"] * (x ** 2 - b ** 2)))


@dataclass(frozen=True)
class LinkLaw:
    forces: Callable[..., Any]  # (delta, rate, upper_mass, params) -> (elastic, damping)
    potential: Callable[..., Any]  # (delta, params) -> elastic energy
    params: tuple[str, ...]
    ranges: dict[str, tuple[float, float]]  # each parameter's allowed [lo, hi], checked when a file is read


# Allowed parameter ranges. Stiffness and damping coefficients are non-negative (a negative one feeds energy in);
# exponents lie in [0.1, 10] (|delta|^gamma with gamma <= 0 is infinite at delta = 0: the run would grind into NaN;
# the published table spans 0.489 .. 5.592); damping ratios in [0, 10]. Liu's spine polynomial coefficients k1, k2
# may be negative (k2 = -2.69e7 is published).
_STIFF, _DAMP, _EXP, _ZETA = (0.0, 1e12), (0.0, 1e9), (0.1, 10.0), (0.0, 10.0)
LAWS = {
    "proposed": LinkLaw(_proposed, _proposed_potential, ("alpha", "beta", "gamma", "phi", "chi", "psi"),
                        {"alpha": _STIFF, "beta": _STIFF, "gamma": _EXP, "phi": _DAMP, "chi": _DAMP, "psi": _EXP}),
    "linear": LinkLaw(_linear, _linear_potential, ("k", "c"), {"k": _STIFF, "c": _DAMP}),
    "cubic": LinkLaw(_cubic, _cubic_potential, ("k", "c"), {"k": _STIFF, "c": _DAMP}),
    "linear-zeta": LinkLaw(_linear_zeta, _linear_potential, ("k", "zeta"), {"k": _STIFF, "zeta": _ZETA}),
    "liu-seat": LinkLaw(_liu_seat, _liu_seat_potential, ("coefficient", "zeta"),
                        {"coefficient": (0.0, 1e15), "zeta": _ZETA}),
    "liu-spine": LinkLaw(_liu_spine, _liu_spine_potential,
                         ("k_extension", "k0", "k1", "k2", "delta_break", "k_beyond", "zeta"),
                         {"k_extension": _STIFF, "k0": _STIFF, "k1": (-1e12, 1e12), "k2": (-1e12, 1e12),
                          "delta_break": (1e-6, 1.0), "k_beyond": _STIFF, "zeta": _ZETA}),
}


@dataclass(frozen=True)
class LinkGroup:
    """All links of one law: body indices (0 = seat) and parameter arrays of shape (L,) or (B, L)."""

    law: str
    upper: np.ndarray
    lower: np.ndarray
    params: dict[str, np.ndarray]
    names: tuple[str, ...]

    def columns(self) -> dict[str, np.ndarray]:
        """Parameters laid out (L, 1) or (L, B), to broadcast against link-major signals (L, B)."""
        return {key: np.atleast_2d(np.asarray(value)).T if np.ndim(value) == 2 else np.asarray(value)[:, None]
                for key, value in self.params.items()}

    def forces(self, z, zdot, masses, columns=None):
        """Elastic and damping forces, each (L, B), for body-major positions and velocities (nb, B)."""
        delta = z[self.upper] - z[self.lower]
        rate = zdot[self.upper] - zdot[self.lower]
        return LAWS[self.law].forces(delta, rate, masses[self.upper], columns or self.columns())

    def potential(self, z):
        """Elastic energy (L, B) for body-major positions (nb, B)."""
        delta = z[self.upper] - z[self.lower]
        return LAWS[self.law].potential(delta, self.columns())


@dataclass(frozen=True)
class Occupant:
    """An occupant model. Rigid occupants have no segments: their mass rides with the seat pan."""

    name: str
    description: str
    segments: tuple[str, ...]
    masses_kg: np.ndarray  # (n,) or (B, n): segment masses, seat excluded
    groups: tuple[LinkGroup, ...]
    pelvis: int  # body index (seat = 0)
    chest: int
    head: int
    lumbar_link: tuple[int, int] | None  # (group, column) of the lumbar link, or None
    lumbar_mass: int | None  # body whose mass x deceleration is the lumbar load (Patil), or None
    body_mass_kg: np.ndarray | float  # whole-body mass (for limit loads and scaling)
    rigid_mass_kg: np.ndarray | float = 0.0  # lumped mass of a rigid occupant, 0 for a compliant one
    scaling: str = "none"
    provenance: str = field(default="", compare=False)

    @property
    def rigid(self) -> bool:
        return len(self.segments) == 0

    @property
    def carried_mass_kg(self):
        """Mass the seat carries: the segments (compliant) or the lumped body (rigid)."""
        return self.rigid_mass_kg if self.rigid else np.sum(self.masses_kg, axis=-1)


def occupant_names(config: Path | None = None) -> tuple[str, ...]:
    """Every occupant of config/occupants/ (the shipped OCCUPANTS and any written there, e.g. by `mrseat identify
    occupant --out`)."""
    return tuple(sorted(p.stem for p in ((config or config_dir()) / "occupants").glob("*.toml")))


def _occupant_path(name: str, config: Path | None = None) -> str:
    known = occupant_names(config)
    if name not in known:
        raise ConfigError(f"{(config or config_dir()) / 'occupants'}", "occupant",
                          f"{name!r} is not an occupant file there; occupants: {list(known)}")
    return f"occupants/{name}.toml"


def _compliant_from(top: Section) -> Occupant:
    top.check_keys(["name", "description", "body_mass", "segments", "masses_kg", "pelvis", "chest", "head",
                    "lumbar_link", "lumbar_mass", "links"])
    segments = tuple(top.raw("segments"))
    if not segments or not all(isinstance(s, str) for s in segments) or len(set(segments)) != len(segments):
        raise top.error("segments", "expected a list of distinct segment names")
    bodies = ("seat",) + segments
    masses = np.array(top.numbers("masses_kg", len(segments)))
    if np.any(masses <= 0.0) or np.any(masses > 1000.0):
        raise top.error("masses_kg", "every mass must lie in (0, 1000] kg")

    def body(key: str, value: object) -> int:
        if value not in bodies:
            raise top.error(key, f"{value!r} is not one of {list(bodies)}")
        return bodies.index(value)

    by_law: dict[str, list[tuple[int, int, dict[str, float], str]]] = {}
    for link in top.subs("links"):
        law = link.string("law", LAWS)
        link.check_keys(("upper", "lower", "law") + LAWS[law].params)
        upper, lower = body(link._key("upper"), link.raw("upper")), body(link._key("lower"), link.raw("lower"))
        if upper == lower:
            raise link.error("lower", "a link joins two different bodies")
        params = {name: link.number(name, *LAWS[law].ranges[name]) for name in LAWS[law].params}
        if law == "liu-spine":  # its compression stiffness k0 + k1 x + k2 x^2 must not turn negative before the break
            b = params["delta_break"]
            vertex = -params["k1"] / (2.0 * params["k2"]) if params["k2"] != 0.0 else 0.0
            checked = [0.0, b] + ([vertex] if 0.0 < vertex < b else [])
            lowest = min(params["k0"] + params["k1"] * x + params["k2"] * x * x for x in checked)
            if lowest < 0.0:
                raise link.error("k1", f"k0 + k1 x + k2 x^2 falls to {lowest:.4g} N/m inside [0, delta_break]: a "
                                 "compression stiffness must stay >= 0")
        by_law.setdefault(law, []).append((upper, lower, params, f"{bodies[upper]}-{bodies[lower]}"))
    groups = tuple(
        LinkGroup(law, np.array([u for u, _, _, _ in rows]), np.array([lo for _, lo, _, _ in rows]),
                  {name: np.array([p[name] for _, _, p, _ in rows]) for name in LAWS[law].params},
                  tuple(n for _, _, _, n in rows))
        for law, rows in by_law.items())
    lumbar_link = lumbar_mass = None
    if top.has("lumbar_link"):
        pair = top.raw("lumbar_link")
        wanted = f"{pair[0]}-{pair[1]}" if isinstance(pair, list) and len(pair) == 2 else None
        found = [(g, names.index(wanted)) for g, names in enumerate(grp.names for grp in groups) if wanted in names]
        if not found:
            raise top.error("lumbar_link", f"{pair!r} is not one of the links [upper, lower]")
        lumbar_link = found[0]
    elif top.has("lumbar_mass"):
        lumbar_mass = body("lumbar_mass", top.raw("lumbar_mass"))
    else:
        raise top.error("lumbar_link", "give lumbar_link = [upper, lower] or lumbar_mass = segment")
    return Occupant(
        name=top.string("name"), description=top.string("description"), segments=segments, masses_kg=masses,
        groups=groups, pelvis=body("pelvis", top.raw("pelvis")), chest=body("chest", top.raw("chest")),
        head=body("head", top.raw("head")), lumbar_link=lumbar_link, lumbar_mass=lumbar_mass,
        body_mass_kg=top.quantity("body_mass", "mass", 1.0, 300.0), provenance=top.file)


# How each parameter scales with the length ratio lambda_L (SPEC §2.4): a power of lambda_L,
# or, for beta, lambda_L^(1 - gamma) so that beta |delta|^gamma scales as a stiffness.
_SCALING_POWER = {"alpha": 1.0, "phi": 2.0, "chi": 2.0, "k": 1.0, "c": 2.0}


def scaled(base: Occupant, body_mass_kg, name: str | None = None) -> Occupant:
    """Scale a compliant occupant to another body mass (scalar, or an array for a batch of sizes)."""
    ratio = np.asarray(body_mass_kg, dtype=float) / base.body_mass_kg  # lambda_m
    if np.any(~np.isfinite(ratio)) or np.any(ratio <= 0.0):
        raise ValueError("body mass must be finite and > 0 kg")
    length = ratio ** (1.0 / 3.0)  # lambda_L
    column = length[..., None] if length.ndim else length  # broadcast against (L,)
    groups = []
    for group in base.groups:
        if group.law not in ("proposed", "linear"):
            raise ValueError(f"scaling is defined for the proposed and linear laws, not {group.law!r}")
        params = {}
        for key, value in group.params.items():
            if key == "beta":
                params[key] = value * column ** (1.0 - group.params["gamma"])
            elif key in _SCALING_POWER:
                params[key] = value * column ** _SCALING_POWER[key]
            else:  # exponents
                params[key] = value * np.ones_like(column)
        groups.append(replace(group, params=params))
    masses = base.masses_kg * (ratio[..., None] if ratio.ndim else ratio)
    note = (f"scaled from {base.name} by dimensional analysis: lambda_m = body mass / {base.body_mass_kg:.2f} kg, "
            "lambda_L = lambda_m^(1/3), stiffness ~ lambda_L, damping ~ lambda_L^2, time ~ lambda_L")
    return replace(base, name=name or base.name, masses_kg=masses, groups=tuple(groups),
                   body_mass_kg=ratio * base.body_mass_kg, scaling=note)


def rigid(base: Occupant, name: str | None = None) -> Occupant:
    """Lump a compliant occupant into one rigid body (SPEC §2.2)."""
    return replace(base, name=name or f"{base.name}-rigid", segments=(), masses_kg=np.zeros(0), groups=(),
                   pelvis=0, chest=0, head=0, lumbar_link=None, lumbar_mass=None,
                   rigid_mass_kg=np.sum(base.masses_kg, axis=-1),
                   scaling=f"rigid: the {base.name} segment masses lumped with the seat pan")


def rigid_payload(mass_kg, name: str = "rigid-payload") -> Occupant:
    """A rigid payload of a given mass (drop tower, sled): the seat mass is included in it."""
    return Occupant(name=name, description="rigid payload", segments=(), masses_kg=np.zeros(0), groups=(),
                    pelvis=0, chest=0, head=0, lumbar_link=None, lumbar_mass=None, body_mass_kg=mass_kg,
                    rigid_mass_kg=mass_kg, scaling="rigid payload")


def load_occupant(name: str, config: Path | None = None) -> Occupant:
    """Load config/occupants/<name>.toml (compliant, rigid_from or scale_from)."""
    top = load_named(_occupant_path(name, config), config)
    if top.has("rigid_from"):
        top.check_keys(["name", "description", "rigid_from"])
        base = load_occupant(top.string("rigid_from", occupant_names(config)), config)
        return replace(rigid(base, top.string("name")),
                       description=top.string("description"), provenance=top.file)
    if top.has("scale_from"):
        top.check_keys(["name", "description", "scale_from", "body_mass"])
        base = load_occupant(top.string("scale_from", occupant_names(config)), config)
        result = scaled(base, top.quantity("body_mass", "mass", 10.0, 300.0), top.string("name"))
        return replace(result, description=top.string("description"), provenance=top.file,
                       body_mass_kg=float(result.body_mass_kg))
    return _compliant_from(top)


def body_mass_lb(occupant: Occupant) -> float:
    return float(np.mean(occupant.body_mass_kg)) / LB
