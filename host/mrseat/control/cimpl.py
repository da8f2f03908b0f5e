"""ctypes binding of the C controller core: firmware/build/host/libmrseat.so (`--impl c`).

The library is firmware/core + firmware/gen + firmware/port/common + firmware/port/host/mrs_host.c, built by
`make -C firmware host` (library_path() runs it when the library is missing or older than its
sources, so a clean checkout works). The Structures below mirror mrs_inputs_t, mrs_outputs_t,
mrs_params_t, mrs_lut_t, mrs_param_meta_t, and the CAN node's mrs_frame_t and mrs_node_stats_t
(firmware/port/common/mrs_node.h, bound by cnode.py) field for field; store_load binds the store reader
(firmware/port/common/mrs_store.h). The state (mrs_state_t) and the node (mrs_node_t) are opaque,
suitably aligned buffers of mrs_state_size() / mrs_node_size() bytes. On loading, every Structure is checked
against the compiler's sizeof/offsetof (mrs_host_layout(), and MRS_PARAM_META's offsetof for the
parameters): a header change that the binding does not follow fails loudly instead of corrupting
memory.

CController takes and returns the Python mirror's Inputs/Outputs (mrseat.control.core): field
names are those of the C structs, floats are numpy.float32, so C and mirror results compare exactly.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..config import REPO_ROOT
from ..memo import Recent
from . import core
from .params import FIELDS as PARAM_FIELDS

F32 = np.float32

FIRMWARE_DIR = REPO_ROOT / "firmware"
DEFAULT_BUILD_DIR = FIRMWARE_DIR / "build"
LIB_NAME = "libmrseat.so"
LUT_MAX_V = 32  # MRS_LUT_MAX_V
LUT_MAX_M = 32  # MRS_LUT_MAX_M


class BuildError(RuntimeError):
    """The host library could not be built (missing toolchain or a compile error)."""


class LayoutError(RuntimeError):
    """A ctypes Structure does not match the compiled C layout."""


# ---------------------------------------------------------------------------------------- structs

class MrsInputs(ctypes.Structure):
    """mrs_inputs_t"""

    _fields_ = [
        ("load_N", ctypes.c_float),
        ("stroke_m", ctypes.c_float),
        ("seat_accel_ms2", ctypes.c_float),
        ("coil_current_A", ctypes.c_float),
        ("bus_voltage_V", ctypes.c_float),
        ("sink_rate_m_s", ctypes.c_float),
        ("vehicle_mass_kg", ctypes.c_float),
        ("fresh", ctypes.c_uint8),
        ("vehicle_flags", ctypes.c_uint8),
    ]


class MrsOutputs(ctypes.Structure):
    """mrs_outputs_t"""

    _fields_ = [
        ("duty", ctypes.c_float),
        ("current_cmd_A", ctypes.c_float),
        ("yield_cmd_N", ctypes.c_float),
        ("force_target_N", ctypes.c_float),
        ("v0_est_m_s", ctypes.c_float),
        ("mass_est_kg", ctypes.c_float),
        ("faults", ctypes.c_uint16),
        ("mode", ctypes.c_uint8),
        ("v0_source", ctypes.c_uint8),
        ("scheme", ctypes.c_uint8),
    ]


_PARAM_CTYPES: dict[str, type[ctypes._SimpleCData[Any]]] = {"f32": ctypes.c_float, "u16": ctypes.c_uint16,
                                                              "u8": ctypes.c_uint8}
_PARAM_TYPE_CODES = {"f32": 0, "u16": 1, "u8": 2}  # mrs_param_type_t
_PARAM_TYPES = dict(PARAM_FIELDS)


class MrsParams(ctypes.Structure):
    """mrs_params_t: the fields of mrseat.control.params.FIELDS (the order of config/params.toml and of the
    C struct; checked against the generated offsetof table on load)."""

    _fields_ = [(name, _PARAM_CTYPES[ctype]) for name, ctype in PARAM_FIELDS]


class MrsLut(ctypes.Structure):
    """mrs_lut_t"""

    _fields_ = [
        ("n_v", ctypes.c_uint16),
        ("n_m", ctypes.c_uint16),
        ("v0_min_m_s", ctypes.c_float),
        ("v0_step_m_s", ctypes.c_float),
        ("mass_min_kg", ctypes.c_float),
        ("mass_step_kg", ctypes.c_float),
        ("current_A", ctypes.c_float * (LUT_MAX_V * LUT_MAX_M)),
        ("crc", ctypes.c_uint32),
    ]


class MrsParamMeta(ctypes.Structure):
    """mrs_param_meta_t"""

    _fields_ = [
        ("name", ctypes.c_char_p),
        ("offset", ctypes.c_uint16),
        ("type", ctypes.c_uint8),
        ("def", ctypes.c_float),
        ("min", ctypes.c_float),
        ("max", ctypes.c_float),
    ]


class MrsFrame(ctypes.Structure):
    """mrs_frame_t (firmware/port/common/mrs_node.h): a classic CAN frame, standard id"""

    _fields_ = [
        ("id", ctypes.c_uint32),
        ("len", ctypes.c_uint8),
        ("data", ctypes.c_uint8 * 8),
    ]


NODE_STATS = ("rx_frames", "rx_crc_errors", "rx_bad_length", "rx_ignored", "rx_lost", "steps", "tx_command",
              "tx_status", "sensors_missed", "aux_missed")


class MrsNodeStats(ctypes.Structure):
    """mrs_node_stats_t (firmware/port/common/mrs_node.h)"""

    _fields_ = [(name, ctypes.c_uint32) for name in NODE_STATS]


class MrsHostField(ctypes.Structure):
    """mrs_host_field_t (firmware/port/host/mrs_host.h)"""

    _fields_ = [
        ("type", ctypes.c_char_p),
        ("field", ctypes.c_char_p),
        ("offset", ctypes.c_uint32),
        ("size", ctypes.c_uint32),
    ]


# Structures checked field by field against mrs_host_layout().
_CHECKED = {"mrs_inputs_t": MrsInputs, "mrs_outputs_t": MrsOutputs, "mrs_lut_t": MrsLut,
            "mrs_param_meta_t": MrsParamMeta, "mrs_frame_t": MrsFrame, "mrs_node_stats_t": MrsNodeStats}

_INPUT_NAMES = tuple(field[0] for field in MrsInputs._fields_)  # (name, type) pairs


# ---------------------------------------------------------------------------------------- build

def _sources() -> list[Path]:
    """The files the host library is built from (a newer one means a rebuild)."""
    files = [FIRMWARE_DIR / "Makefile"]
    for folder, patterns in ((FIRMWARE_DIR / "core", ("*.c", "*.h")), (FIRMWARE_DIR / "gen", ("*.c", "*.h")),
                             (FIRMWARE_DIR / "port" / "common", ("*.c", "*.h")),
                             (FIRMWARE_DIR / "port" / "host", ("mrs_host.c", "mrs_host.h"))):
        for pattern in patterns:
            files.extend(sorted(folder.glob(pattern)))
    return [f for f in files if f.is_file()]


def _is_stale(lib: Path) -> bool:
    if not lib.is_file():
        return True
    built = lib.stat().st_mtime
    return any(src.stat().st_mtime > built for src in _sources())


def build_host_library(build_dir: Path | None = None) -> Path:
    """`make -C firmware host` (into build_dir, default firmware/build); the path of the library."""
    build_dir = Path(build_dir) if build_dir is not None else DEFAULT_BUILD_DIR
    missing = [tool for tool in ("make", "gcc") if shutil.which(tool) is None]
    if missing:
        raise BuildError(f"building {LIB_NAME} needs {' and '.join(missing)}: apt-get install make gcc")
    build_dir.mkdir(parents=True, exist_ok=True)
    lock_path = build_dir / ".host-build.lock"
    with open(lock_path, "w") as lock:
        try:
            import fcntl

            fcntl.flock(lock, fcntl.LOCK_EX)  # two processes loading the library do not build at once
        except ImportError:  # pragma: no cover - not POSIX
            pass
        proc = subprocess.run(["make", "-C", str(FIRMWARE_DIR), f"BUILD={build_dir}", "host"],
                              capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"make -C {FIRMWARE_DIR} host failed:\n{proc.stdout}{proc.stderr}")
    return build_dir / "host" / LIB_NAME


def library_path(build_dir: Path | None = None) -> Path:
    """The host shared library, built first when missing or older than any of its sources.

    MRSEAT_LIBMRSEAT names a prebuilt library to use as it is (no staleness check)."""
    override = os.environ.get("MRSEAT_LIBMRSEAT")
    if override and build_dir is None:
        return Path(override)
    build_dir = Path(build_dir) if build_dir is not None else DEFAULT_BUILD_DIR
    lib = build_dir / "host" / LIB_NAME
    if _is_stale(lib):
        lib = build_host_library(build_dir)
    return lib


# ---------------------------------------------------------------------------------------- loading

_LIBRARIES: dict[str, ctypes.CDLL] = {}


def _declare(lib: ctypes.CDLL) -> None:
    lib.mrs_state_size.argtypes = []
    lib.mrs_state_size.restype = ctypes.c_size_t
    lib.mrs_host_layout.argtypes = [ctypes.POINTER(ctypes.c_uint32)]
    lib.mrs_host_layout.restype = ctypes.POINTER(MrsHostField)
    lib.mrs_host_lut.argtypes = []
    lib.mrs_host_lut.restype = ctypes.POINTER(MrsLut)
    lib.mrs_host_init_defaults.argtypes = [ctypes.c_void_p]
    lib.mrs_host_init_defaults.restype = None
    lib.mrs_params_defaults.argtypes = [ctypes.POINTER(MrsParams)]
    lib.mrs_params_defaults.restype = None
    lib.mrs_params_crc.argtypes = [ctypes.POINTER(MrsParams)]
    lib.mrs_params_crc.restype = ctypes.c_uint32
    lib.mrs_params_check.argtypes = [ctypes.POINTER(MrsParams)]
    lib.mrs_params_check.restype = ctypes.c_uint16
    lib.mrs_init.argtypes = [ctypes.c_void_p, ctypes.POINTER(MrsParams), ctypes.c_uint32, ctypes.POINTER(MrsLut)]
    lib.mrs_init.restype = None
    lib.mrs_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(MrsInputs), ctypes.POINTER(MrsOutputs)]
    lib.mrs_step.restype = None
    lib.mrs_flag_faults.argtypes = [ctypes.c_void_p, ctypes.c_uint16]
    lib.mrs_flag_faults.restype = None
    lib.mrs_lut_valid.argtypes = [ctypes.POINTER(MrsLut)]
    lib.mrs_lut_valid.restype = ctypes.c_int
    lib.mrs_lut_current_A.argtypes = [ctypes.POINTER(MrsLut), ctypes.c_float, ctypes.c_float]
    lib.mrs_lut_current_A.restype = ctypes.c_float
    lib.mrs_current_for_yield_A.argtypes = [ctypes.POINTER(MrsParams), ctypes.c_float]
    lib.mrs_current_for_yield_A.restype = ctypes.c_float
    lib.mrs_viscous_force_N.argtypes = [ctypes.POINTER(MrsParams), ctypes.c_float]
    lib.mrs_viscous_force_N.restype = ctypes.c_float
    # the CAN node (firmware/port/common/mrs_node.h); the node itself is an opaque buffer
    lib.mrs_node_size.argtypes = []
    lib.mrs_node_size.restype = ctypes.c_size_t
    lib.mrs_node_init.argtypes = [ctypes.c_void_p, ctypes.POINTER(MrsParams), ctypes.c_uint32, ctypes.POINTER(MrsLut)]
    lib.mrs_node_init.restype = None
    lib.mrs_node_receive.argtypes = [ctypes.c_void_p, ctypes.POINTER(MrsFrame)]
    lib.mrs_node_receive.restype = ctypes.c_int
    lib.mrs_node_step.argtypes = [ctypes.c_void_p, ctypes.POINTER(MrsFrame), ctypes.c_uint32]
    lib.mrs_node_step.restype = ctypes.c_uint32
    lib.mrs_node_stats.argtypes = [ctypes.c_void_p, ctypes.POINTER(MrsNodeStats)]
    lib.mrs_node_stats.restype = None


def c_layout(lib: ctypes.CDLL) -> dict[str, dict[str | None, tuple[int, int]]]:
    """The compiler's layout: struct -> {field: (offset, size)}, with the key None -> (0, sizeof).
    mrs_params_t's fields come from MRS_PARAM_META (offsetof per parameter, size from the type)."""
    count = ctypes.c_uint32(0)
    rows = lib.mrs_host_layout(ctypes.byref(count))
    layout: dict[str, dict[str | None, tuple[int, int]]] = {}
    for k in range(count.value):
        row = rows[k]
        field = row.field.decode() if row.field is not None else None
        layout.setdefault(row.type.decode(), {})[field] = (int(row.offset), int(row.size))
    sizes = {0: 4, 1: 2, 2: 1}
    params = layout.setdefault("mrs_params_t", {})
    for meta in param_meta(lib):
        params[meta.name.decode().lower()] = (int(meta.offset), sizes.get(int(meta.type), -1))
    return layout


def param_meta(lib: ctypes.CDLL) -> list[MrsParamMeta]:
    """The generated MRS_PARAM_META rows."""
    count = ctypes.c_uint16.in_dll(lib, "MRS_PARAM_COUNT").value
    table = (MrsParamMeta * count).in_dll(lib, "MRS_PARAM_META")
    return [table[k] for k in range(count)]


def layout_mismatches(lib: ctypes.CDLL) -> list[str]:
    """Every difference between the ctypes Structures and the compiled C layout (empty = they agree)."""
    layout = c_layout(lib)
    problems: list[str] = []
    structs = dict(_CHECKED, mrs_params_t=MrsParams)
    for cname, struct in structs.items():
        rows = layout.get(cname)
        if rows is None:
            problems.append(f"{cname}: not in the C layout table")
            continue
        c_size = rows.get(None, (0, -1))[1]
        if ctypes.sizeof(struct) != c_size:
            problems.append(f"{cname}: sizeof C {c_size}, ctypes {ctypes.sizeof(struct)}")
        py_fields = [field[0] for field in struct._fields_]
        for name in py_fields:
            descriptor = getattr(struct, name)
            if name not in rows:
                problems.append(f"{cname}.{name}: in ctypes, not in C")
            elif rows[name] != (descriptor.offset, descriptor.size):
                problems.append(f"{cname}.{name}: C (offset {rows[name][0]}, size {rows[name][1]}), "
                                f"ctypes (offset {descriptor.offset}, size {descriptor.size})")
        for c_field in rows:  # None: the struct's own row (its size)
            if c_field is not None and c_field not in py_fields:
                problems.append(f"{cname}.{c_field}: in C, not in ctypes")
    for meta in param_meta(lib):
        name = meta.name.decode().lower()
        ctype = _PARAM_TYPES.get(name)
        if ctype is not None and _PARAM_TYPE_CODES[ctype] != int(meta.type):
            problems.append(f"mrs_params_t.{name}: C type code {int(meta.type)}, ctypes {ctype}")
    state_rows = layout.get("mrs_state_t", {})
    if state_rows.get(None, (0, -1))[1] != lib.mrs_state_size():
        problems.append("mrs_state_t: mrs_state_size() disagrees with the layout table")
    return problems


def load_library(path: str | Path | None = None) -> ctypes.CDLL:
    """Load (once per path) and check the host library; path None = library_path()."""
    path = Path(path) if path is not None else library_path()
    key = str(path.resolve())
    lib = _LIBRARIES.get(key)
    if lib is None:
        lib = ctypes.CDLL(key)
        _declare(lib)
        problems = layout_mismatches(lib)
        if problems:
            raise LayoutError(f"{path}: ctypes layout differs from the C headers:\n  " + "\n  ".join(problems))
        _LIBRARIES[key] = lib
    return lib


# ---------------------------------------------------------------------------------------- values

def _set_param(params: MrsParams, key: str, value: Any) -> None:
    name = key.lower()
    ctype = _PARAM_TYPES.get(name)
    if ctype is None:
        raise KeyError(f"unknown parameter {key!r}")
    if ctype == "f32":
        setattr(params, name, float(value))
        return
    if isinstance(value, (float, np.floating)) and not float(value).is_integer():
        raise ValueError(f"{key}: {ctype} parameter needs an integer, got {value!r}")
    number = int(value)
    if not 0 <= number <= (0xFF if ctype == "u8" else 0xFFFF):
        raise ValueError(f"{key}: {number} does not fit a {ctype}")
    setattr(params, name, number)


def lut_struct(lut: Any) -> MrsLut:
    """An mrs_lut_t from a mrseat.control.lut.Lut (or anything with its attributes); the stored CRC is
    copied as it is, so a corrupted table stays corrupted."""
    if isinstance(lut, MrsLut):
        return lut
    table = np.asarray(lut.current_A, dtype=np.float32).reshape(-1)
    if table.size > LUT_MAX_V * LUT_MAX_M:
        raise ValueError(f"lookup table has {table.size} entries, more than {LUT_MAX_V * LUT_MAX_M}")
    out = MrsLut()
    out.n_v = int(lut.n_v) & 0xFFFF
    out.n_m = int(lut.n_m) & 0xFFFF
    out.v0_min_m_s = float(lut.v0_min_m_s)
    out.v0_step_m_s = float(lut.v0_step_m_s)
    out.mass_min_kg = float(lut.mass_min_kg)
    out.mass_step_kg = float(lut.mass_step_kg)
    ctypes.memmove(out.current_A, table.astype("<f4").tobytes(), table.size * 4)
    out.crc = int(lut.crc) & 0xFFFFFFFF
    return out


# ---------------------------------------------------------------------------------------- controller

# configured's structs by what they are made from (an envelope's drops share the parameter set and often the table:
# 54 ctypes sets and a CRC were ~0.1 ms of a 4 ms native drop), as bytes, copied out per call. The parameters' key is
# their names and their values as float64 bytes: exact for every value _set_param takes (a float32, an int below
# 2^16, a float64), and a float -0.0 is not taken for 0.0 (another float32); what does not convert is not cached.
_CONFIGURED = Recent(8)  # key -> (the library, MrsParams as bytes, MrsLut as bytes, the CRC)


def _lut_key(lut: Any) -> tuple | None:
    """The table's values as a key (None: a table not cached, the generated MRS_LUT or an MrsLut)."""
    if lut is None or isinstance(lut, MrsLut):
        return None
    table = np.asarray(lut.current_A, dtype=np.float32).reshape(-1)
    return (int(lut.n_v), int(lut.n_m), float(lut.v0_min_m_s), float(lut.v0_step_m_s), float(lut.mass_min_kg),
            float(lut.mass_step_kg), int(lut.crc), table.size, table.astype("<f4").tobytes())


def _values_key(params_values: Mapping[str, Any] | None) -> tuple | None:
    if not params_values:
        return ((), b"")
    try:
        values = np.fromiter(params_values.values(), dtype=np.float64, count=len(params_values))
    except (TypeError, ValueError, OverflowError):
        return None
    return (tuple(params_values), values.tobytes())


def configured(lib: ctypes.CDLL, params_values: Mapping[str, Any] | None, lut: Any, params_crc: int | None):
    """(MrsParams, MrsLut, pointer to it, params CRC) from the generated defaults with overrides: what
    mrs_init and mrs_node_init take. The caller keeps the MrsLut alive: the core holds a pointer to it.
    Fresh structs each call (made once per parameter values, table and CRC, then copied)."""
    values_key = _values_key(params_values)
    lut_key = _lut_key(lut)
    key = (id(lib), values_key, lut_key, params_crc) if values_key is not None and lut_key is not None else None
    entry = _CONFIGURED.get(key) if key is not None else None
    if entry is not None and entry[0] is lib:
        table = MrsLut.from_buffer_copy(entry[2])
        return MrsParams.from_buffer_copy(entry[1]), table, ctypes.pointer(table), entry[3]
    params = MrsParams()
    lib.mrs_params_defaults(ctypes.byref(params))
    for key_, value in (params_values or {}).items():
        _set_param(params, key_, value)
    if lut is None:
        lut_ptr = lib.mrs_host_lut()
        table = lut_ptr.contents
    else:
        table = lut_struct(lut)
        lut_ptr = ctypes.pointer(table)
    crc = int(lib.mrs_params_crc(ctypes.byref(params))) if params_crc is None else int(params_crc) & 0xFFFFFFFF
    if key is not None:
        _CONFIGURED.put(key, (lib, bytes(params), bytes(table), crc))
    return params, table, lut_ptr, crc


class CController:
    """The C core behind the interface of the Python mirror: step(Inputs) -> Outputs.

    params_values: parameter name (either case) -> value, over the generated defaults; None = the
    defaults. The values are written into mrs_params_t as they are (an out-of-range value makes
    mrs_init start in FAULT with MRS_FAULT_PARAM, as on the board). lut: a Lut (or MrsLut); None =
    the generated MRS_LUT. params_crc: the CRC the set is stored with; None = mrs_params_crc of it
    (give another value to test the CRC check). library: path of a libmrseat.so; None = library_path().
    """

    def __init__(self, params_values: Mapping[str, Any] | None = None, lut: Any = None, *,
                 params_crc: int | None = None, library: str | Path | None = None):
        self._lib = lib = load_library(library)
        self.params, self.lut, self._lut_ptr, self.params_crc = configured(lib, params_values, lut, params_crc)
        size = int(lib.mrs_state_size())
        self._state = (ctypes.c_uint64 * ((size + 7) // 8))()  # 8-byte aligned: the state holds a pointer
        self._in = MrsInputs()
        self._out = MrsOutputs()
        self._in_p = ctypes.pointer(self._in)
        self._out_p = ctypes.pointer(self._out)
        self.reset()

    def reset(self) -> None:
        """mrs_init again with the same parameters, CRC and table."""
        self._lib.mrs_init(self._state, ctypes.byref(self.params), self.params_crc, self._lut_ptr)

    def step(self, inputs: Any) -> core.Outputs:
        """One tick. inputs: a core.Inputs (or any object or mapping with the mrs_inputs_t field names)."""
        c_in = self._in
        if isinstance(inputs, Mapping):
            if "bus_voltage_V" not in inputs:  # as core.Inputs: no default for what the supply reads
                raise KeyError("CController.step: the inputs need bus_voltage_V (NaN = not available)")
            for name in _INPUT_NAMES:
                setattr(c_in, name, inputs.get(name, 0))
        else:
            for name in _INPUT_NAMES:
                setattr(c_in, name, getattr(inputs, name))
        self._lib.mrs_step(self._state, self._in_p, self._out_p)
        return self.outputs()

    def flag_faults(self, bits: int) -> None:
        """mrs_flag_faults: latch fault bits the port sets (MRS_FAULT_STORE, MRS_FAULT_RESET)."""
        self._lib.mrs_flag_faults(self._state, int(bits) & 0xFFFF)

    def outputs(self) -> core.Outputs:
        """The outputs of the last step, as the mirror's Outputs (float32 and int fields)."""
        o = self._out
        return core.Outputs(duty=F32(o.duty), current_cmd_A=F32(o.current_cmd_A), yield_cmd_N=F32(o.yield_cmd_N),
                            force_target_N=F32(o.force_target_N), v0_est_m_s=F32(o.v0_est_m_s),
                            mass_est_kg=F32(o.mass_est_kg), faults=int(o.faults), mode=int(o.mode),
                            v0_source=int(o.v0_source), scheme=int(o.scheme))

    def state_bytes(self) -> bytes:
        """The raw mrs_state_t (for debugging and bit-repeatability checks)."""
        return bytes(self._state)[: int(self._lib.mrs_state_size())]

    # helpers of the C core, handy for comparisons with the mirror
    def current_for_yield_A(self, yield_N: float) -> np.float32:
        return F32(self._lib.mrs_current_for_yield_A(ctypes.byref(self.params), float(yield_N)))

    def lut_current_A(self, v0_m_s: float, mass_kg: float) -> np.float32:
        return F32(self._lib.mrs_lut_current_A(self._lut_ptr, float(v0_m_s), float(mass_kg)))

    def lut_valid(self) -> bool:
        return bool(self._lib.mrs_lut_valid(self._lut_ptr))


# ---------------------------------------------------------------------------------------- parameter store

@dataclass(frozen=True)
class CStoreLoad:
    """What mrs_store_load (firmware/port/common/mrs_store.h) wrote: the status (mrs_store_status_t) and its
    mrs_store_status_name, the parameter set, the CRC to check it against, and the lookup table."""

    status: int
    name: str
    params: MrsParams
    params_crc: int
    lut: MrsLut

    def params_values(self) -> dict[str, Any]:
        """The parameter set as lower-case name -> value (float or int), in table order."""
        return {name: getattr(self.params, name) for name, _ in PARAM_FIELDS}


_STORE_DECLARED: set[int] = set()


def _declare_store(lib: ctypes.CDLL) -> None:
    """The store functions, declared on first use (a prebuilt library named by MRSEAT_LIBMRSEAT that predates
    them still serves everything else)."""
    if id(lib) in _STORE_DECLARED:
        return
    lib.mrs_store_load.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.POINTER(MrsParams),
                                   ctypes.POINTER(ctypes.c_uint32), ctypes.POINTER(MrsLut)]
    lib.mrs_store_load.restype = ctypes.c_int
    lib.mrs_store_size.argtypes = [ctypes.c_uint16, ctypes.c_uint16]
    lib.mrs_store_size.restype = ctypes.c_uint32
    lib.mrs_store_table_crc.argtypes = []
    lib.mrs_store_table_crc.restype = ctypes.c_uint32
    lib.mrs_store_status_name.argtypes = [ctypes.c_int]
    lib.mrs_store_status_name.restype = ctypes.c_char_p
    _STORE_DECLARED.add(id(lib))


def store_load(image: bytes | bytearray | None, library: str | Path | None = None) -> CStoreLoad:
    """mrs_store_load over a copy of image (None: a NULL image)."""
    lib = load_library(library)
    _declare_store(lib)
    params = MrsParams()
    crc = ctypes.c_uint32(0)
    lut = MrsLut()
    if image is None:
        buffer, size = None, 0
    else:
        data = bytes(image)
        buffer = ctypes.create_string_buffer(data, len(data))  # exactly len(data) bytes, no terminator
        size = len(data)
    status = int(lib.mrs_store_load(buffer, size, ctypes.byref(params), ctypes.byref(crc), ctypes.byref(lut)))
    return CStoreLoad(status, store_status_name(status, library), params, int(crc.value), lut)


def store_status_name(status: int, library: str | Path | None = None) -> str:
    """mrs_store_status_name."""
    lib = load_library(library)
    _declare_store(lib)
    return lib.mrs_store_status_name(int(status)).decode()


def store_size(n_v: int, n_m: int, library: str | Path | None = None) -> int:
    """mrs_store_size."""
    lib = load_library(library)
    _declare_store(lib)
    return int(lib.mrs_store_size(int(n_v) & 0xFFFF, int(n_m) & 0xFFFF))


def store_table_crc(library: str | Path | None = None) -> int:
    """mrs_store_table_crc."""
    lib = load_library(library)
    _declare_store(lib)
    return int(lib.mrs_store_table_crc())


def c_defaults(library: str | Path | None = None) -> dict[str, Any]:
    """The generated defaults (mrs_params_defaults) as upper-case name -> value."""
    lib = load_library(library)
    params = MrsParams()
    lib.mrs_params_defaults(ctypes.byref(params))
    return {name.upper(): getattr(params, name) for name, _ in PARAM_FIELDS}
