"""The TTC lookup table (issue 3, `mrseat tune ttc-table`): coil current over (drop velocity, mass).

Each cell solves the terminal-trajectory condition (stop exactly at the end of the usable stroke) for a
body of that mass dropping at that speed onto the absorber, with gravity, the quadratic viscous force of
the empirical model and the field lag: the yield force the firmware commands at impact only arrives as

    F(t) = F_cmd (1 - exp(-(t - t_d) / tau)),  t > t_d

(t_d: impact detection; tau: coil rise plus field lag). Variants: a rigid body, or the 50th-male 4-DOF
occupant scaled to the cell's mass on the scenario's seat. All cells are solved together: one batched
run per iteration of a vectorised false-position (Illinois) search on the yield force.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..config import REPO_ROOT, load_named
from ..physics.integrate import StepSettings, run
from ..physics.occupant import load_occupant, rigid_payload, scaled
from ..physics.plant import SeatSystem

VARIANTS = ("rigid", "compliant")


@dataclass(frozen=True)
class Grid:
    v0_min_m_s: float = 1.0
    v0_step_m_s: float = 0.5
    n_v: int = 19
    mass_min_kg: float = 40.0
    mass_step_kg: float = 10.0
    n_m: int = 17

    @property
    def v0_m_s(self) -> np.ndarray:
        return self.v0_min_m_s + self.v0_step_m_s * np.arange(self.n_v)

    @property
    def mass_kg(self) -> np.ndarray:
        return self.mass_min_kg + self.mass_step_kg * np.arange(self.n_m)


def load_grid(config: Path | None = None) -> Grid:
    """The table grid of config/controller/firmware_mode.toml [ttc_grid]."""
    section = load_named("controller/firmware_mode.toml", config).sub("ttc_grid")
    section.check_keys(["v0_min", "v0_step", "n_v", "mass_min", "mass_step", "n_m"])
    return Grid(section.quantity("v0_min", "velocity", 0.0, 50.0), section.quantity("v0_step", "velocity", 0.0, 10.0,
                                                                                    lo_open=True),
                section.integer("n_v", 2, 32), section.quantity("mass_min", "mass", 1.0, 1000.0),
                section.quantity("mass_step", "mass", 0.0, 200.0, lo_open=True), section.integer("n_m", 2, 32))


@dataclass(frozen=True)
class Table:
    grid: Grid
    current_A: np.ndarray  # (n_v, n_m)
    yield_N: np.ndarray
    stroke_m: np.ndarray  # reached with the solved force
    feasible: np.ndarray  # False where even I_max over-strokes
    provenance: dict


def response_delays(system: SeatSystem, config: Path | None = None) -> tuple[float, float]:
    """(t_d, tau) of the yield force after impact, from config/controller/firmware_mode.toml and the coil."""
    section = load_named("controller/firmware_mode.toml", config)
    detect = section.sub("timing").quantity("impact_detect_hold_s", "time", 0.0, 0.1)
    rise = section.sub("coil").quantity("current_rise", "time", 0.0, 0.1)
    return detect, rise + system.device.coil.field_lag_s


def lagged_law(command_N: np.ndarray, delay_s: float, tau_s: float):
    def law(t, stroke_m, rel_velocity_m_s):
        return command_N * (1.0 - np.exp(-max(t - delay_s, 0.0) / tau_s))

    return law


def design_system(base: SeatSystem, mass_kg: np.ndarray, variant: str, seat_mass_kg: float) -> SeatSystem:
    if variant == "rigid":
        return replace(base, occupant=rigid_payload(mass_kg), seat_mass_kg=0.0)
    occupant = load_occupant("50th-male")
    carried = np.maximum(mass_kg - seat_mass_kg, 1.0)
    body = carried / float(occupant.carried_mass_kg) * occupant.body_mass_kg
    return replace(base, occupant=scaled(occupant, body), seat_mass_kg=seat_mass_kg)


def solve_table(base: SeatSystem, stroke_m: float, settings: StepSettings, grid: Grid = Grid(),
                variant: str = "rigid", seat_mass_kg: float = 0.0, iterations: int = 12,
                config: Path | None = None) -> Table:
    if variant not in VARIANTS:
        raise ValueError(f"variant {variant!r} is not one of {list(VARIANTS)}")
    v0, mass = np.meshgrid(grid.v0_m_s, grid.mass_kg, indexing="ij")
    v0, mass = v0.ravel(), mass.ravel()
    system = design_system(base, mass, variant, seat_mass_kg)
    delay, tau = response_delays(base, config)
    fast = replace(settings, settle_s=0.005)
    law = base.device.law
    max_yield = law.max_yield_force_N

    def strokes(force):
        trace = run(system, lagged_law(force, delay, tau), v0, v0.size, fast, give_up_past_m=1.2 * stroke_m)
        return trace.signals["stroke_m"].max(axis=1)

    lo, hi = np.zeros_like(v0), np.full_like(v0, max_yield)
    s_lo, s_hi = strokes(lo), strokes(hi)
    feasible = s_hi <= stroke_m
    passive = s_lo <= stroke_m
    side = np.zeros_like(v0)  # Illinois: which end was kept last time (-1 lo, +1 hi)
    f_lo, f_hi = s_lo - stroke_m, s_hi - stroke_m
    for _ in range(iterations):
        guess = np.where(f_lo != f_hi, hi - f_hi * (hi - lo) / np.where(f_lo != f_hi, f_hi - f_lo, 1.0), lo)
        guess = np.clip(guess, lo, hi)
        f_guess = strokes(guess) - stroke_m
        over = f_guess > 0.0  # still over-stroking: the answer is above the guess, it replaces lo
        lo, hi = np.where(over, guess, lo), np.where(over, hi, guess)
        f_lo, f_hi = np.where(over, f_guess, f_lo), np.where(over, f_hi, f_guess)
        # Illinois: when the same end is replaced twice running, halve the value kept at the other
        f_hi = np.where(over & (side == -1), f_hi / 2.0, f_hi)
        f_lo = np.where(~over & (side == 1), f_lo / 2.0, f_lo)
        side = np.where(over, -1, 1)
    force = np.where(feasible, np.where(passive, 0.0, hi), max_yield)  # hi never over-strokes
    current = np.asarray(law.current_for_yield_A(force), dtype=float)
    reached = strokes(force)
    shape = (grid.n_v, grid.n_m)
    provenance = {"variant": variant, "device": base.device.name, "model": base.device.model,
                  "stroke_m": stroke_m, "gravity_ms2": base.gravity_ms2, "precharge_Pa": base.precharge_Pa,
                  "end_stop_at_m": base.stroke_limit_m, "seat_mass_kg": seat_mass_kg,
                  "impact_delay_s": delay, "yield_rise_tau_s": tau, "iterations": iterations}
    return Table(grid, current.reshape(shape), force.reshape(shape), reached.reshape(shape),
                 feasible.reshape(shape), provenance)


def table_key(base: SeatSystem, stroke_m: float, settings: StepSettings, variant: str, seat_mass_kg: float,
              grid: Grid, config: Path | None = None) -> str:
    """A digest of everything that determines a table: a stored table is used only if its key matches."""
    delay, tau = response_delays(base, config)
    used = dict(settings.__dict__)
    del used["substep_s" if variant == "rigid" else "substep_rigid_s"]  # the other kind of occupant's step
    key = json.dumps({"device": base.device.name, "model": base.device.model, "stroke": stroke_m,
                      "g": base.gravity_ms2, "pre": base.precharge_Pa, "end": base.stroke_limit_m,
                      "variant": variant, "seat": seat_mass_kg, "grid": grid.__dict__, "delay": delay, "tau": tau,
                      "law": repr(base.device.law)[:2000], "settings": used}, sort_keys=True)
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def stored_table_path(name: str, config: Path | None = None) -> Path:
    from ..config import config_dir

    return (config or config_dir()) / "controller" / "ttc" / f"{name}.toml"


def read_table(path: Path) -> tuple[Table, str]:
    """A table written by to_toml, and the key it was made with."""
    from ..config import parse_toml

    data = parse_toml(path.read_bytes())  # parsed once per content (an envelope reads it every drop)
    g = data["grid"]
    grid = Grid(g["v0_min"], g["v0_step"], g["n_v"], g["mass_min"], g["mass_step"], g["n_m"])
    provenance = data.get("provenance", {})
    current = np.array(data["table"]["current_A"], dtype=float)
    return Table(grid, current, np.full(current.shape, np.nan), np.full(current.shape, np.nan),
                 np.ones(current.shape, dtype=bool), provenance), provenance.get("key", "")


def table_for(name: str, base: SeatSystem, stroke_m: float, settings: StepSettings, variant: str = "rigid",
              seat_mass_kg: float = 0.0, grid: Grid | None = None, config: Path | None = None) -> Table:
    """The stored table config/controller/ttc/<name>.toml if it was made for these inputs; else one
    solved now and cached on disk under .cache/ttc/ (a solve takes a minute or two)."""
    grid = grid or load_grid(config)
    key = table_key(base, stroke_m, settings, variant, seat_mass_kg, grid, config)
    stored = stored_table_path(name, config)
    if stored.exists():
        table, stored_key = read_table(stored)
        if stored_key == key:
            return table
    path = REPO_ROOT / ".cache" / "ttc" / f"{key}.npz"
    if path.exists():
        return _cached_table(path, grid)
    path.parent.mkdir(parents=True, exist_ok=True)
    # One solver per key: the processes of a campaign's pool (or of parallel test workers) that need the same
    # table wait for the first instead of each solving it.
    with open(path.with_suffix(".lock"), "w") as lock:
        import fcntl

        fcntl.flock(lock, fcntl.LOCK_EX)
        if path.exists():
            return _cached_table(path, grid)
        table = solve_table(base, stroke_m, settings, grid, variant, seat_mass_kg, config=config)
        table = replace(table, provenance=dict(table.provenance, key=key))
        partial = path.with_name(f".{key}.{os.getpid()}.npz")
        np.savez(partial, current_A=table.current_A, yield_N=table.yield_N, stroke_m=table.stroke_m,
                 feasible=table.feasible, provenance=json.dumps(table.provenance))
        partial.replace(path)  # atomic: a reader never sees half a file
    return table


def _cached_table(path: Path, grid: Grid) -> Table:
    data = np.load(path, allow_pickle=False)
    return Table(grid, data["current_A"], data["yield_N"], data["stroke_m"], data["feasible"],
                 json.loads(str(data["provenance"])))


def to_toml(table: Table) -> str:
    """config/controller/ttc_table.toml: the format `mrseat codegen` reads."""
    g = table.grid
    lines = ["# TTC lookup table: coil current (A) over drop velocity (rows) and total mass (columns).",
             "# generated by `mrseat tune ttc-table` (host/mrseat/tuning/ttc_table.py); regenerate, do not edit.",
             "", "[provenance]"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in sorted(table.provenance.items())]
    lines += ["", "[grid]",
             f"v0_min = {g.v0_min_m_s!r}", f"v0_step = {g.v0_step_m_s!r}", f"n_v = {g.n_v}",
             f"mass_min = {g.mass_min_kg!r}", f"mass_step = {g.mass_step_kg!r}", f"n_m = {g.n_m}", "",
             "[table]", "current_A = ["]
    for row in table.current_A:
        lines.append("  [" + ", ".join(f"{float(np.float32(c))!r}" for c in row) + "],")
    lines.append("]")
    return "\n".join(lines) + "\n"
