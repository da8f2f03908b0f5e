"""The seat system compiled: plant.c and metrics.c (beside this file) built with the host gcc, loaded with ctypes.

Why: numpy's cost is per call, and the plant's RK4 at the stiffness-bound substep makes four derivative calls
every 25-50 us of simulated time; for one drop (the SIL bench) or a sweep of drops that is ~100 us of Python
per call. plant.c mirrors physics/plant.py Kernel.rates term by term (and the coil of physics/actuated.py),
so this module only packs a SeatSystem into the C struct and calls these functions:

  tick     RK4 steps of the actuated plant (duty held, coil and field lag), record rows inside them
  control_tick  one control tick, its substep chosen from a bound of the yield force over the tick (substeps)
  outputs  the record row at a state
  drop     one drop at a constant yield force until it has stopped and settled (integrate.run's rule)

and two metrics of a drop's records that the sweep would otherwise spend a third of its time on in numpy
(metrics.c; physics/injury.py is their reference):

  hic      injury.hic's value (the exact window search)
  dri      injury.dri's value (the exact one-pole recursions of injury.dri_modes)

The numpy kernel stays the reference (tests/physics/test_native.py holds the two to 1e-12 relative) and the
only implementation of what is not here: analysis-mode yield laws of time and state (integrate.run).
A record row is RECORD_COLUMNS then one acceleration per body.
"""
from __future__ import annotations

import ctypes
import fcntl
import math
import os
import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ...config import REPO_ROOT
from ...memo import Recent
from ...units import G
from .. import injury
from ..absorber import VISCOUS_TABLE_MAX_M_S, EmpiricalFit, LinearBingham, TabulatedViscous
from ..occupant import LAWS
from ..plant import N_ENERGY, SeatSystem
from ..pulse import BaseMotion, Constant, HalfSine, Shifted, Triangle

SOURCES = tuple(Path(__file__).resolve().parent / name for name in ("plant.c", "metrics.c"))
BUILD_DIR = REPO_ROOT / "build" / "native"
LIB_NAME = "libmrseat_plant.so"
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "-Wconversion", "-Wshadow",
          "-pedantic", "-ffp-contract=off"]  # no fused multiply-add: round as numpy does

MAX_BODIES, MAX_LINKS, LINK_PARAMS, MAX_FLUID_POINTS = 8, 16, 7, 32
LAW_IDS = {"proposed": 0, "linear": 1, "cubic": 2, "linear-zeta": 3, "liu-seat": 4, "liu-spine": 5}
VISCOUS_QUADRATIC, VISCOUS_LINEAR, VISCOUS_TABLE = 0, 1, 2
YIELD_QUADRATIC, YIELD_LINEAR, YIELD_FLUID_TABLE = 0, 1, 2
PULSE_NONE, PULSE_CONSTANT, PULSE_HALF_SINE, PULSE_TRIANGLE, PULSE_BASE_TABLE = 0, 1, 2, 3, 4
OK, BEYOND_TABLE, BAD_ARGUMENT, NOT_CONVERGED = 0, 1, 2, 3
RECORD_COLUMNS = ("t_s", "stroke_m", "rel_velocity_m_s", "damper_N", "accumulator_N", "end_stop_N", "yield_N",
                  "lumbar_N", "floor_accel_ms2", "coil_current_A")
COLUMN = {name: i for i, name in enumerate(RECORD_COLUMNS)}
COIL_STATES = 2


class NativeError(RuntimeError):
    """The compiled plant cannot be built, or refuses its arguments."""


class Unsupported(NativeError):
    """A SeatSystem with a part plant.c does not model."""


_D = ctypes.c_double
_I = ctypes.c_int32
_PD = ctypes.POINTER(ctypes.c_double)


class CPlant(ctypes.Structure):
    _fields_ = [
        ("n_bodies", _I), ("n_links", _I),
        ("link_upper", _I * MAX_LINKS), ("link_lower", _I * MAX_LINKS), ("link_law", _I * MAX_LINKS),
        ("link_param", (_D * LINK_PARAMS) * MAX_LINKS), ("mass_kg", _D * MAX_BODIES), ("gravity_ms2", _D),
        ("lumbar_link", _I), ("lumbar_mass", _I),
        ("viscous_kind", _I), ("viscous_quadratic", _D), ("viscous_linear", _D), ("viscous_speed", _PD),
        ("viscous_force", _PD), ("viscous_n", _I), ("viscous_step", _D),
        ("yield_kind", _I), ("yield_quadratic", _D), ("yield_linear", _D), ("max_current_A", _D),
        ("max_yield_N", _D), ("fluid_turns", _D), ("fluid_length_m", _D), ("yield_per_stress_m2", _D),
        ("fluid_field", _D * MAX_FLUID_POINTS), ("fluid_stress", _D * MAX_FLUID_POINTS), ("fluid_n", _I),
        ("tanh_sharpness_s_per_m", _D), ("seal_friction_N", _D), ("end_stiffness_N_per_m", _D),
        ("end_damping_N_s_per_m", _D), ("stroke_limit_m", _D), ("accumulator_preload_N", _D),
        ("accumulator_stiffness_N_per_m", _D),
        ("pulse_kind", _I), ("pulse_peak_ms2", _D), ("pulse_duration_s", _D), ("pulse_rise_s", _D),
        ("pulse_fall_s", _D), ("pulse_start_s", _D),
        ("coil_resistance_ohm", _D), ("coil_inductance_H", _D), ("coil_bus_voltage_V", _D), ("field_lag_s", _D),
        ("base_accel_ms2", _PD), ("base_n", _I), ("base_step_s", _D),
    ]


class CDropResult(ctypes.Structure):
    _fields_ = [("n_records", _I), ("stop_record", _I), ("settled", _I), ("status", _I),
                ("peak_stroke_m", _D), ("peak_load_N", _D), ("peak_pelvis_ms2", _D), ("peak_chest_ms2", _D),
                ("peak_lumbar_N", _D)]


# ---- build and load ---------------------------------------------------------------------------------------------

def _fresh(lib: Path) -> bool:
    return lib.is_file() and lib.stat().st_mtime >= max(source.stat().st_mtime for source in SOURCES)


def built_library(lib: Path, fresh: Callable[[Path], bool], build: Callable[[Path], None]) -> Path:
    """lib, built by build(partial_path) when fresh(lib) is false: one builder at a time (a file lock beside it, the
    check repeated under the lock), the result moved into place atomically, so a concurrent loader never sees half
    a library. Shared by the compiled plant and the native firmware loop (analysis/native_loop.py)."""
    if fresh(lib):
        return lib
    lib.parent.mkdir(parents=True, exist_ok=True)
    with open(lib.parent / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if fresh(lib):
            return lib  # another process built it meanwhile
        partial = lib.parent / f".{lib.name}.{os.getpid()}"
        build(partial)
        partial.replace(lib)
    return lib


def library_path(build_dir: Path | None = None) -> Path:
    """The compiled plant, built with gcc when missing or older than a source (one builder at a time)."""
    build_dir = Path(build_dir) if build_dir is not None else BUILD_DIR
    compiler = os.environ.get("CC", "gcc")

    def build(partial: Path) -> None:
        if shutil.which(compiler) is None:
            raise NativeError(f"the compiled plant needs a C compiler ({compiler!r} not found): apt-get install gcc")
        proc = subprocess.run([compiler, *CFLAGS, *map(str, SOURCES), "-o", str(partial), "-lm"], capture_output=True,
                              text=True)
        if proc.returncode != 0:
            raise NativeError(f"building {build_dir / LIB_NAME} failed:\n{proc.stdout}{proc.stderr}")

    return built_library(build_dir / LIB_NAME, _fresh, build)


_LIB: ctypes.CDLL | None = None


def library() -> ctypes.CDLL:
    global _LIB
    if _LIB is None:
        lib = ctypes.CDLL(str(library_path()))
        for name in ("mrs_plant_sizeof", "mrs_drop_result_sizeof", "mrs_plant_max_bodies", "mrs_plant_max_links"):
            getattr(lib, name).restype = _I
        sizes = {"mrs_plant": (lib.mrs_plant_sizeof(), ctypes.sizeof(CPlant)),
                 "mrs_drop_result": (lib.mrs_drop_result_sizeof(), ctypes.sizeof(CDropResult))}
        wrong = [f"{name}: C {c} bytes, ctypes {py}" for name, (c, py) in sizes.items() if c != py]
        if wrong or (lib.mrs_plant_max_bodies(), lib.mrs_plant_max_links()) != (MAX_BODIES, MAX_LINKS):
            raise NativeError(f"plant.c and {__name__} disagree on the struct layout: {'; '.join(wrong)}")
        # arrays go as addresses (c_void_p from ndarray.ctypes.data): a ctypes cast per call costs microseconds
        arr = ctypes.c_void_p
        lib.mrs_plant_outputs.argtypes = [ctypes.POINTER(CPlant), _D, arr, arr]
        lib.mrs_plant_outputs.restype = _I
        lib.mrs_plant_tick.argtypes = [ctypes.POINTER(CPlant), ctypes.POINTER(_D), arr, _I, _D, _D, _I, arr, _I,
                                       ctypes.POINTER(_I), arr]
        lib.mrs_plant_tick.restype = _I
        lib.mrs_plant_substeps.argtypes = [ctypes.POINTER(CPlant), arr, _D, _D, _D, _D, ctypes.POINTER(_I),
                                           ctypes.POINTER(_D), ctypes.POINTER(_I), ctypes.POINTER(_D)]
        lib.mrs_plant_substeps.restype = _I
        lib.mrs_plant_control_tick.argtypes = [ctypes.POINTER(CPlant), ctypes.POINTER(_D), arr, _D, _D, _D, _D, arr,
                                               _I, ctypes.POINTER(_I), arr, ctypes.POINTER(_I), ctypes.POINTER(_D)]
        lib.mrs_plant_control_tick.restype = _I
        lib.mrs_plant_equilibrium.argtypes = [ctypes.POINTER(CPlant), arr, _I, ctypes.POINTER(_D)]
        lib.mrs_plant_equilibrium.restype = _I
        lib.mrs_plant_drop.argtypes = [ctypes.POINTER(CPlant), arr, _D, _D, _I, _I, _D, _D, _D, _I, _I, _I, arr,
                                       arr, _I, ctypes.POINTER(CDropResult)]
        lib.mrs_plant_drop.restype = _I
        lib.mrs_hic.argtypes = [arr, _I, _D, _I, arr, ctypes.POINTER(_D)]
        lib.mrs_hic.restype = _I
        lib.mrs_dri_peak.argtypes = [arr, _I, arr, ctypes.POINTER(_D)]
        lib.mrs_dri_peak.restype = _I
        _LIB = lib
    return _LIB


def _pointer(array: np.ndarray):
    """A double* for a struct field (set once per pack)."""
    return array.ctypes.data_as(_PD)


# ---- packing a SeatSystem ---------------------------------------------------------------------------------------

def _column(value, drop: int | None) -> float:
    """One drop's value of a parameter that is a scalar, (B,) or (1,)."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        return float(array)
    return float(array[0] if array.size == 1 else array[drop or 0])


def _pulse(c: CPlant, pulse, keep: list) -> None:
    start = 0.0
    if isinstance(pulse, Shifted):
        pulse, start = pulse.pulse, float(pulse.start_s)
    c.pulse_start_s = start
    if pulse is None:
        c.pulse_kind = PULSE_NONE
    elif isinstance(pulse, Constant):
        c.pulse_kind, c.pulse_peak_ms2 = PULSE_CONSTANT, float(pulse.accel)
    elif isinstance(pulse, HalfSine):
        c.pulse_kind, c.pulse_peak_ms2, c.pulse_duration_s = PULSE_HALF_SINE, pulse.peak_ms2, pulse.duration_s
    elif isinstance(pulse, Triangle):
        c.pulse_kind, c.pulse_peak_ms2 = PULSE_TRIANGLE, pulse.peak_ms2
        c.pulse_duration_s, c.pulse_rise_s, c.pulse_fall_s = pulse.duration_s, pulse.rise_s, pulse.fall_s
    elif isinstance(pulse, BaseMotion):
        table = np.ascontiguousarray(pulse.accel_table_ms2, dtype=float)
        keep.append(table)
        c.pulse_kind, c.base_accel_ms2, c.base_n, c.base_step_s = (PULSE_BASE_TABLE, _pointer(table), table.size,
                                                                   pulse.step_s)
    else:
        raise Unsupported(f"floor pulse {type(pulse).__name__} is not modelled by plant.c")


# The force law's fields by the law's identity (frozen dataclasses, the law held so its id is not reused): a BPM law's
# constants (its largest yield, through the fluid's table) cost ~0.1 ms to derive, and a run packs its law 2-3 times.
# A law not seen by identity is looked up by value next (frozen dataclasses compare and hash by their fields, and
# everything packed is derived from them: an envelope's drops build equal laws, each a new object).
_LAWS = Recent(8)  # id(law) -> (law, its fields as bytes, the arrays they point to)
_LAWS_BY_VALUE = Recent(8)  # (type, law) -> the same
_LAW_FIELDS = tuple(name for name in (f[0] for f in CPlant._fields_)
                    if name.startswith(("viscous_", "yield_", "fluid_")) or name in ("max_current_A", "max_yield_N"))


_BY_VALUE_TYPES: dict[type, bool] = {}  # a dataclass type -> frozen and compared on all its fields


def _compared_fully(value: Any) -> bool:
    """value's == sees everything in it: a frozen dataclass compared on all its fields, the same for every
    dataclass inside it (its fields' values and tuples of them); anything else compares as it does (by identity
    without an __eq__ of its own)."""
    if isinstance(value, tuple):
        return all(_compared_fully(v) for v in value)
    kind = type(value)
    params = getattr(kind, "__dataclass_params__", None)
    if params is None:
        return True
    allowed = _BY_VALUE_TYPES.get(kind)
    if allowed is None:
        allowed = bool(params.frozen and params.eq
                       and all(f.compare for f in getattr(kind, "__dataclass_fields__", {}).values()))
        _BY_VALUE_TYPES[kind] = allowed
    return allowed and all(_compared_fully(getattr(value, name)) for name in getattr(kind, "__dataclass_fields__", {}))


def _law_value_key(law) -> Any:
    """The law itself as a key when it is a hashable frozen dataclass compared on all its fields, and so is every
    dataclass inside it (None: by identity only: another kind of law, or a field left out of a comparison that the
    pack might read)."""
    if getattr(type(law), "__dataclass_params__", None) is None or not _compared_fully(law):
        return None
    try:
        hash(law)
    except TypeError:
        return None
    return (type(law), law)


def _force_law(c: CPlant, law, keep: list) -> None:
    """The absorber's force law into c (cached by the law's identity, then its value; the values as _pack_force_law
    writes them)."""
    entry = _LAWS.get(id(law))
    if entry is None or entry[0] is not law:
        value_key = _law_value_key(law)
        entry = _LAWS_BY_VALUE.get(value_key) if value_key is not None else None
        if entry is None:
            fresh = CPlant()
            arrays: list = []
            _pack_force_law(fresh, law, arrays)
            entry = (law, bytes(fresh), arrays)
            if value_key is not None:
                _LAWS_BY_VALUE.put(value_key, entry)
        _LAWS.put(id(law), (law, entry[1], entry[2]))
    template = CPlant.from_buffer_copy(entry[1])
    for name in _LAW_FIELDS:
        setattr(c, name, getattr(template, name))
    keep += entry[2]


def _pack_force_law(c: CPlant, law, keep: list) -> None:
    if isinstance(law, TabulatedViscous):
        speeds = np.ascontiguousarray(law._speeds, dtype=float)
        forces = np.ascontiguousarray(law._forces, dtype=float)
        keep += [speeds, forces]
        c.viscous_kind, c.viscous_speed, c.viscous_force = VISCOUS_TABLE, _pointer(speeds), _pointer(forces)
        c.viscous_n, c.viscous_step = speeds.size, law.speed_step_m_s
        inner: Any = law.law  # any law with the BPM's attributes (checked next), not only BpmForceLaw
        if not all(hasattr(inner, a) for a in ("geometry", "fluid", "circuit", "yield_force_per_stress_m2")):
            raise Unsupported(f"yield law {type(inner).__name__} is not modelled by plant.c")
        fluid = inner.fluid
        if len(fluid.field_A_per_m) > MAX_FLUID_POINTS:
            raise Unsupported(f"fluid {fluid.name}: more than {MAX_FLUID_POINTS} points in its tau(H) table")
        c.yield_kind, c.fluid_n = YIELD_FLUID_TABLE, len(fluid.field_A_per_m)
        c.fluid_turns = float(inner.circuit.turns_per_coil)
        c.fluid_length_m = inner.circuit.ampere_turns_per_fluid_field_m(inner.geometry)
        c.yield_per_stress_m2 = inner.yield_force_per_stress_m2()
        for i, (h, tau) in enumerate(zip(fluid.field_A_per_m, fluid.yield_stress_Pa, strict=True)):
            c.fluid_field[i], c.fluid_stress[i] = h, tau
    elif isinstance(law, EmpiricalFit):
        c.viscous_kind, c.viscous_quadratic, c.viscous_linear = (VISCOUS_QUADRATIC, law.viscous_quadratic,
                                                                 law.viscous_linear)
        c.yield_kind, c.yield_quadratic, c.yield_linear = YIELD_QUADRATIC, law.yield_quadratic, law.yield_linear
    elif isinstance(law, LinearBingham):
        c.viscous_kind, c.viscous_linear = VISCOUS_LINEAR, law.damping_N_s_per_m
        c.yield_kind = YIELD_LINEAR
    else:
        raise Unsupported(f"force law {type(law).__name__} is not modelled by plant.c")
    c.max_current_A = law.max_current_A
    c.max_yield_N = law.max_yield_force_N


@dataclass
class Packed:
    """A SeatSystem (one drop of it) as the C struct, with the arrays its pointers refer to kept alive."""

    struct: CPlant
    n_bodies: int
    n_state: int
    keep: list

    def __post_init__(self):
        # made once: ctypes objects built per call cost microseconds at 2 kHz
        self.ref = ctypes.pointer(self.struct)
        self.t, self.n_rows = _D(0.0), _I(0)
        self.t_ref, self.n_ref = ctypes.pointer(self.t), ctypes.pointer(self.n_rows)
        self.substeps, self.dt = _I(0), _D(0.0)  # what the last control_tick took
        self.substeps_ref, self.dt_ref = ctypes.pointer(self.substeps), ctypes.pointer(self.dt)
        self.width = record_width(self.n_bodies)


# The last few packs without their pulse, by the identity of what they were made from (frozen dataclasses: an
# occupant, a device, the seat mass object, and the system's scalars) with those objects held, so an id cannot be
# reused: a firmware run packs one occupant and device two or three times (its static equilibrium, the phases of the
# plant), ~0.2 ms each in Python; a copy of the struct is ~2 us. The pulse is packed every time (systems differ in it).
_PACKS = Recent(4)  # key -> (what it was made from, the struct as bytes, the arrays it points to)


def pack(system: SeatSystem, drop: int | None = None) -> Packed:
    """The C form of a SeatSystem; `drop` picks one drop of a batched occupant (masses and link parameters (B, .))."""
    held = (system.occupant, system.device, system.seat_mass_kg)
    key = (*map(id, held), float(system.gravity_ms2), float(system.stroke_limit_m), float(system.precharge_Pa), drop)
    entry = _PACKS.get(key)
    if entry is None:
        c = _pack_without_pulse(system, drop)
        entry = (held, bytes(c), c._keep)
        _PACKS.put(key, entry)
    c = CPlant.from_buffer_copy(entry[1])
    keep = list(entry[2])
    _pulse(c, system.pulse, keep)
    return Packed(c, system.n_bodies, system.n_state, keep)


def _masses(system: SeatSystem, drop: int | None) -> list[float]:
    """One drop's body masses, the values of system.masses_kg's column (without its broadcasting for one drop)."""
    occupant = system.occupant
    seat, rigid = np.asarray(system.seat_mass_kg, dtype=float), np.asarray(occupant.rigid_mass_kg, dtype=float)
    segments = np.asarray(occupant.masses_kg, dtype=float)
    if seat.ndim == 0 and rigid.ndim == 0 and segments.ndim == 1:
        return [float(seat + rigid), *segments.tolist()]
    masses = np.asarray(system.masses_kg, dtype=float)
    return (masses[:, 0] if masses.shape[1] == 1 else masses[:, drop or 0]).tolist()


def _pack_without_pulse(system: SeatSystem, drop: int | None) -> CPlant:
    c = CPlant()
    keep: list = []
    nb = system.n_bodies
    if nb > MAX_BODIES:
        raise Unsupported(f"{nb} bodies: plant.c models at most {MAX_BODIES}")
    c.n_bodies = nb
    c.mass_kg[:nb] = _masses(system, drop)
    c.gravity_ms2 = system.gravity_ms2
    occupant = system.occupant
    link = 0
    c.lumbar_link, c.lumbar_mass = -1, -1
    for g, group in enumerate(occupant.groups):
        if group.law not in LAW_IDS:
            raise Unsupported(f"link law {group.law!r} is not modelled by plant.c")
        # this drop's parameters, one row per link (a column per parameter of occupant.LAWS[law].params)
        columns = []
        for name in LAWS[group.law].params:
            value = np.asarray(group.params[name], dtype=float)
            columns.append((value if value.ndim == 1 else value[drop or 0]).tolist())
        rows = [list(row) for row in zip(*columns, strict=True)] if columns else [[] for _ in group.upper]
        for row, (upper, lower) in enumerate(zip(map(int, group.upper), map(int, group.lower), strict=True)):
            if link >= MAX_LINKS:
                raise Unsupported(f"more than {MAX_LINKS} links")
            c.link_upper[link], c.link_lower[link], c.link_law[link] = upper, lower, LAW_IDS[group.law]
            c.link_param[link][:len(rows[row])] = rows[row]
            if occupant.lumbar_link == (g, row):
                c.lumbar_link = link
            link += 1
    c.n_links = link
    if occupant.lumbar_mass is not None:
        c.lumbar_mass = int(occupant.lumbar_mass)
    device = system.device
    _force_law(c, device.law, keep)
    c.tanh_sharpness_s_per_m = device.tanh_sharpness_s_per_m
    c.seal_friction_N = device.seal_friction_N
    c.end_stiffness_N_per_m = device.end_stop.stiffness_N_per_m
    c.end_damping_N_s_per_m = device.end_stop.damping_N_s_per_m
    c.stroke_limit_m = system.stroke_limit_m
    c.accumulator_preload_N = system.precharge_Pa * device.rod_area_m2
    c.accumulator_stiffness_N_per_m = device.accumulator_stiffness_N_per_m
    coil = device.coil
    c.coil_resistance_ohm, c.coil_inductance_H = coil.resistance_ohm, coil.inductance_H
    c.coil_bus_voltage_V, c.field_lag_s = coil.bus_voltage_V, coil.field_lag_s
    c._keep = keep  # the arrays its pointers refer to
    return c


def equilibrium(plant: Packed, guess_m: np.ndarray, max_iterations: int = 50) -> tuple[np.ndarray, float]:
    """The occupant's static equilibrium (seat at z = 0, at rest) by Newton's method in C from guess_m (the segments'
    positions): (the nb positions, the largest segment acceleration left, m/s^2). plant.c mrs_plant_equilibrium."""
    z = np.zeros(plant.n_bodies)
    z[1:] = guess_m
    residual = _D(math.inf)
    status = library().mrs_plant_equilibrium(plant.ref, z.ctypes.data, max_iterations, ctypes.byref(residual))
    if status not in (OK, NOT_CONVERGED):
        _check(status, "equilibrium")
    return z, residual.value


def _check(status: int, what: str) -> None:
    if status == BEYOND_TABLE:
        raise NativeError(f"{what}: a piston speed beyond the viscous table of the absorber "
                          f"({VISCOUS_TABLE_MAX_M_S:g} m/s)")
    if status != OK:
        raise NativeError(f"{what}: plant.c refused its arguments (status {status})")


# ---- the calls ----------------------------------------------------------------------------------------------------

def record_width(n_bodies: int) -> int:
    return len(RECORD_COLUMNS) + n_bodies


class ActuatedState:
    """The actuated plant's state vector (n_state + 2 float64: the seat system, coil current, field) and the
    buffers a tick writes, with their addresses taken once (numpy's .ctypes costs microseconds a call)."""

    def __init__(self, state: np.ndarray, n_state: int):
        if state.dtype != np.float64 or not state.flags.c_contiguous or state.size != n_state + COIL_STATES:
            raise NativeError(f"state must be {n_state + COIL_STATES} contiguous float64 values")
        self.array = state
        self.address = state.ctypes.data
        self._rows: np.ndarray = np.empty(0)
        self._rows_address = 0
        self.row = np.empty(0)  # outputs()'s row
        self.row_address = 0

    def rows(self, n: int, width: int) -> tuple[np.ndarray, int]:
        if self._rows.shape != (n, width):
            self._rows = np.empty((n, width))
            self._rows_address = self._rows.ctypes.data
        return self._rows, self._rows_address


def outputs(plant: Packed, t_s: float, state: ActuatedState) -> np.ndarray:
    """The record row of the actuated plant at (t, state)."""
    if state.row.size != plant.width:
        state.row = np.empty(plant.width)
        state.row_address = state.row.ctypes.data
    _check(library().mrs_plant_outputs(plant.ref, t_s, state.address, state.row_address), "outputs")
    return state.row.copy()


def tick(plant: Packed, t_s: float, state: ActuatedState, substeps: int, dt_s: float, duty: float,
         record_every: int) -> tuple[float, np.ndarray, np.ndarray]:
    """Advance the actuated plant `substeps` RK4 steps with the duty held (state updated in place); returns the
    new time, the record rows (outputs at the start of every record_every-th substep) and the record row at the
    new state (the same as outputs() there: computed in the same call)."""
    if state.array.size != plant.n_state + COIL_STATES:
        raise NativeError(f"state must be {plant.n_state + COIL_STATES} contiguous float64 values")
    n_rows = (substeps + record_every - 1) // record_every
    rows, address = state.rows(n_rows + 1, plant.width)  # the last row: the end state's
    t, n = plant.t, plant.n_rows
    t.value = t_s
    _check(library().mrs_plant_tick(plant.ref, plant.t_ref, state.address, substeps, dt_s, duty, record_every,
                                    address, n_rows, plant.n_ref, address + n_rows * plant.width * 8), "tick")
    return t.value, rows[:n.value].copy(), rows[n_rows].copy()


def records_per_tick(tick_s: float, record_interval_s: float) -> int:
    """The most record rows a control tick writes (control_tick): tick / record_interval when the tick is a whole
    number of record intervals (the substep divides the record interval, so every tick records on the grid);
    otherwise records restart at each tick's start, every round(record_interval / dt) substeps of dt <= the record
    interval, so at most 2 tick / record_interval + 1 of them."""
    whole = round(tick_s / record_interval_s)
    if whole >= 1 and abs(tick_s / record_interval_s - whole) <= 1e-12 * whole:  # (plant.c's ceil takes 1e-9 off)
        return int(whole)
    return int(math.floor(2.0 * tick_s / record_interval_s)) + 1


def substeps(plant: Packed, state: ActuatedState, duty: float, tick_s: float, record_interval_s: float,
             max_substep_s: float) -> tuple[int, float, int, float]:
    """The step control_tick takes from this state with this duty held: (substeps, dt, record_every, the bound of
    the yield force over the tick it was chosen for). plant.c mrs_plant_substeps says how."""
    steps, dt, every, bound = _I(0), _D(0.0), _I(0), _D(0.0)
    _check(library().mrs_plant_substeps(plant.ref, state.address, duty, tick_s, record_interval_s, max_substep_s,
                                        ctypes.byref(steps), ctypes.byref(dt), ctypes.byref(every),
                                        ctypes.byref(bound)), "substeps")
    return steps.value, dt.value, every.value, bound.value


def control_tick(plant: Packed, t_s: float, state: ActuatedState, tick_s: float, record_interval_s: float,
                 max_substep_s: float, duty: float) -> tuple[float, np.ndarray, np.ndarray]:
    """One control tick with the duty held, its substep chosen for the tick (substeps()): as tick() otherwise.
    plant.substeps / plant.dt: what it took."""
    if state.array.size != plant.n_state + COIL_STATES:
        raise NativeError(f"state must be {plant.n_state + COIL_STATES} contiguous float64 values")
    n_rows = records_per_tick(tick_s, record_interval_s)
    rows, address = state.rows(n_rows + 1, plant.width)  # the last row: the end state's
    t, n = plant.t, plant.n_rows
    t.value = t_s
    _check(library().mrs_plant_control_tick(plant.ref, plant.t_ref, state.address, tick_s, record_interval_s,
                                            max_substep_s, duty, address, n_rows, plant.n_ref,
                                            address + n_rows * plant.width * 8, plant.substeps_ref, plant.dt_ref),
           "tick")
    return t.value, rows[:n.value].copy(), rows[n_rows].copy()


@dataclass
class DropResult:
    y_final: np.ndarray
    n_records: int
    stop_record: int
    settled: bool
    peaks: dict[str, float]  # stroke, load, pelvis, chest, lumbar (sweep._PEAKS)
    head_ms2: np.ndarray
    seat_ms2: np.ndarray


def drop(plant: Packed, y0: np.ndarray, yield_N: float, dt_s: float, record_every: int, n_max: int,
         stopped_speed_m_s: float, settle_s: float, pulse_end_s: float, pelvis: int, chest: int, head: int,
         buffers: tuple[np.ndarray, np.ndarray] | None = None) -> DropResult:
    """One drop at a constant yield force, integrated and stopped as integrate.run does."""
    y = np.array(y0, dtype=float).ravel()
    if y.size != plant.n_state:
        raise NativeError(f"state must have {plant.n_state} values, got {y.size}")
    capacity = n_max // record_every + 1
    head_buf, seat_buf = buffers if buffers is not None else (np.empty(capacity), np.empty(capacity))
    if head_buf.size < capacity or seat_buf.size < capacity:
        raise NativeError(f"record buffers hold fewer than {capacity} records")
    result = CDropResult()
    _check(library().mrs_plant_drop(plant.ref, y.ctypes.data, yield_N, dt_s, record_every, n_max, stopped_speed_m_s,
                                    settle_s, pulse_end_s, pelvis, chest, head, head_buf.ctypes.data,
                                    seat_buf.ctypes.data, head_buf.size, ctypes.byref(result)), "drop")
    n = result.n_records
    return DropResult(y, n, result.stop_record, bool(result.settled),
                      {"stroke": result.peak_stroke_m, "load": result.peak_load_N, "pelvis": result.peak_pelvis_ms2,
                       "chest": result.peak_chest_ms2, "lumbar": result.peak_lumbar_N},
                      head_buf[:n].copy(), seat_buf[:n].copy())


# ---- metrics of a drop's records (metrics.c) ---------------------------------------------------------------------

def _samples(values, what: str) -> np.ndarray:
    array = np.ascontiguousarray(values, dtype=float)
    if array.ndim != 1 or array.size == 0 or not np.all(np.isfinite(array)):
        raise NativeError(f"{what}: expected a non-empty 1-D array of finite samples")
    return array


def hic(accel_g, dt_s: float, max_window_s: float) -> float:
    """injury.hic's value for one record: the largest (t2 - t1) mean^2.5 over windows up to max_window_s."""
    accel = _samples(accel_g, "hic accel_g")
    if not (math.isfinite(dt_s) and dt_s > 0.0 and math.isfinite(max_window_s) and max_window_s > 0.0):
        raise NativeError(f"hic needs dt_s > 0 and max_window_s > 0, got {dt_s!r}, {max_window_s!r}")
    max_lag = min(math.floor(max_window_s / dt_s + 1e-9), accel.size - 1)  # as injury.hic
    value, scratch = _D(), np.empty(accel.size + max_lag + 1)  # held here while C writes it
    status = library().mrs_hic(accel.ctypes.data, accel.size, dt_s, max_lag, scratch.ctypes.data,
                               ctypes.byref(value))
    if status != OK:
        raise NativeError(f"hic: metrics.c refused its arguments (status {status})")
    return value.value


@lru_cache(maxsize=16)
def _dri_mode(dt_s: float, omega_rad_s: float, zeta: float) -> np.ndarray:
    """The first pole's mode of injury.dri_modes as re, im pairs (the other pole is its conjugate)."""
    mode = np.array([part for c in injury.dri_modes(dt_s, omega_rad_s, zeta)[0] for part in (c.real, c.imag)])
    mode.setflags(write=False)
    return mode


def dri(accel_ms2, dt_s: float, omega_rad_s: float, zeta: float) -> float:
    """injury.dri's value for one record of seat acceleration (up positive)."""
    accel = _samples(accel_ms2, "DRI accel_ms2")
    mode = _dri_mode(float(dt_s), float(omega_rad_s), float(zeta))
    peak = _D()
    status = library().mrs_dri_peak(accel.ctypes.data, accel.size, mode.ctypes.data, ctypes.byref(peak))
    if status != OK:
        raise NativeError(f"dri: metrics.c refused its arguments (status {status})")
    return omega_rad_s * omega_rad_s * peak.value / G  # as injury.dri


__all__ = ["N_ENERGY", "NativeError", "Unsupported", "ActuatedState", "pack", "outputs", "tick", "control_tick",
           "substeps", "records_per_tick", "equilibrium", "drop",
           "RECORD_COLUMNS", "COLUMN", "record_width", "library_path", "hic", "dri"]
