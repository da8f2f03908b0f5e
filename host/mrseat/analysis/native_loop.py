"""Firmware in the loop, natively (`mrseat sim --mode firmware --impl native`, issue 16): a whole drop of
analysis/firmware.py run_loop in one C call (native_loop.c beside this file).

The library links three parts, each compiled with its own flags:
  physics/native/plant.c        the compiled plant (double; physics/native's CFLAGS)
  firmware core, gen, port/common, port/host/mrs_host.c
                                the firmware as libmrseat.so has it (float32; the firmware Makefile's
                                HOST_CFLAGS, read with `make -s print-HOST_CFLAGS`)
  native_loop.c                 the loop: the plant's readings framed with the generated CAN codec, the CAN node
                                (mrs_node.c) stepping the core, COMMAND and STATUS decoded for the plant
(physics does not depend on firmware: this layer, analysis, puts them together). The build is file-locked and
the library atomically replaced, so parallel workers may load it while another one builds.

What C cannot take from Python per tick is drawn up front: the sensor noise (numpy, seeded, SensorReader's
order) for the longest run, and the sensor faults of a campaign as per-tick masks (TickFaults). An `inject`
callable of run_loop is Python code: `--impl native` refuses it (NativeLoopError, exit 2) rather than differ.
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..canmsg import SENSOR_SIGNALS, SignalCodec, message_set
from ..config import REPO_ROOT, config_dir
from ..control import core
from ..control.cimpl import FIRMWARE_DIR, configured, load_library
from ..control.params import FIELDS as PARAM_FIELDS
from ..memo import Recent
from ..physics import native
from ..physics.actuated import ActuatedPlant
from ..physics.integrate import StepSettings
from ..physics.scenarios import InputError
from .sensors import SENSOR_KEYS, SensorReader, load_sensor_model

SOURCE = Path(__file__).resolve().parent / "native_loop.c"
BUILD_DIR = REPO_ROOT / "build" / "native_loop"
LIB_NAME = "libmrseat_fil.so"
# the firmware objects of libmrseat.so that the loop needs (the node, its CRC, the layout table of mrs_host.c)
FIRMWARE_SOURCES = ("core/*.c", "gen/*.c", "port/common/mrs_node.c", "port/common/mrs_can_crc.c",
                    "port/common/mrs_store.c", "port/host/mrs_host.c")
FIRMWARE_HEADERS = ("core/*.h", "gen/*.h", "port/common/*.h", "port/host/*.h")
OK, BEYOND_TABLE, BAD_ARGUMENT, FULL = 0, 1, 2, 3
TICK_COLUMNS = ("load_N", "stroke_m", "seat_accel_ms2", "coil_current_A", "duty", "current_cmd_A", "yield_cmd_N",
                "mode", "faults", "v0_est_m_s", "v0_source", "mass_est_kg", "field_A")  # run_loop's tick rows
INTEGER_COLUMNS = ("mode", "faults", "v0_source")
LOST_SENSORS, LOST_AUX, LOST_VEHICLE = 0x01, 0x02, 0x04  # native_loop.c FIL_LOST_*
MESSAGE_BITS = {"SENSORS": LOST_SENSORS, "SENSORS_AUX": LOST_AUX, "VEHICLE": LOST_VEHICLE}
FRESH_OF = {LOST_SENSORS: core.FRESH_SENSORS, LOST_AUX: core.FRESH_AUX, LOST_VEHICLE: core.FRESH_VEHICLE}
_PARAM_NAMES = tuple(name for name, _ in PARAM_FIELDS)  # Params' fields, in table order
_PARAM_KEYS = tuple(name.upper() for name in _PARAM_NAMES)
SUPPORTED_FAULTS = ("stuck-sensor", "nan-burst", "vehicle-out-of-range", "lost-frames", "corrupt-crc")


class NativeBuildError(RuntimeError):
    """The native loop's library cannot be built or loaded (no compiler, a failed compile or link, a layout that
    disagrees): an environment failure (the CLI: exit 1), not the user's input."""


class NativeLoopError(InputError):
    """What `--impl native` cannot run: a fault it cannot represent, a plant plant.c does not model. An InputError:
    the CLI exits 2 with the message."""

    def __init__(self, reason: str):
        super().__init__("--impl native", reason)


# ---- build and load ---------------------------------------------------------------------------------------------

def _firmware_files(patterns: Sequence[str]) -> list[Path]:
    return sorted(p for pattern in patterns for p in FIRMWARE_DIR.glob(pattern) if p.is_file())


def _inputs() -> list[Path]:
    return [SOURCE, native.SOURCES[0], FIRMWARE_DIR / "Makefile", *_firmware_files(FIRMWARE_SOURCES),
            *_firmware_files(FIRMWARE_HEADERS)]


def _fresh(lib: Path) -> bool:
    return lib.is_file() and lib.stat().st_mtime >= max(p.stat().st_mtime for p in _inputs())


def _firmware_cflags() -> list[str]:
    """The firmware's host flags, from its Makefile (one place for them)."""
    proc = subprocess.run(["make", "-s", "-C", str(FIRMWARE_DIR), "print-HOST_CFLAGS"], capture_output=True,
                          text=True)
    if proc.returncode != 0 or not proc.stdout.strip():
        raise NativeBuildError(f"cannot read the firmware's HOST_CFLAGS: {proc.stderr.strip() or proc.stdout}")
    return proc.stdout.split()


def library_path(build_dir: Path | None = None) -> Path:
    """The loop library, built when missing or older than a source (one builder at a time, atomically replaced)."""
    build_dir = Path(build_dir) if build_dir is not None else BUILD_DIR
    lib = build_dir / LIB_NAME
    compiler = os.environ.get("CC", "gcc")

    def build(partial: Path) -> None:
        missing = [tool for tool in (compiler, "make") if shutil.which(tool) is None]
        if missing:
            raise NativeBuildError(f"building {LIB_NAME} needs {' and '.join(missing)}: apt-get install gcc make")
        firmware_flags = _firmware_cflags()
        plant_flags = [f for f in native.CFLAGS if f != "-shared"]
        with tempfile.TemporaryDirectory(dir=build_dir) as tmp:
            objects: list[str] = []
            jobs = [(source, firmware_flags) for source in _firmware_files(FIRMWARE_SOURCES)]
            jobs += [(native.SOURCES[0], plant_flags), (SOURCE, firmware_flags)]
            for i, (source, flags) in enumerate(jobs):
                obj = str(Path(tmp) / f"{i:02d}_{source.stem}.o")
                proc = subprocess.run([compiler, *flags, "-c", str(source), "-o", obj], capture_output=True,
                                      text=True)
                if proc.returncode != 0:
                    raise NativeBuildError(f"compiling {source} failed:\n{proc.stdout}{proc.stderr}")
                objects.append(obj)
            proc = subprocess.run([compiler, "-shared", "-Wl,--no-undefined", "-o", str(partial), *objects, "-lm"],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                raise NativeBuildError(f"linking {lib} failed:\n{proc.stdout}{proc.stderr}")

    return native.built_library(lib, _fresh, build)


_D, _I, _U8, _U32 = ctypes.c_double, ctypes.c_int32, ctypes.c_uint8, ctypes.c_uint32
_VP = ctypes.c_void_p


class CSignal(ctypes.Structure):
    """mrs_fil_signal_t"""

    _fields_ = [("scale", _D), ("offset", _D), ("lo", _I), ("hi", _I), ("na", _I), ("no_na", _I)]


class CSetup(ctypes.Structure):
    """mrs_fil_setup_t"""

    _fields_ = [
        ("plant", _VP * 2), ("max_substep_s", _D * 2), ("record_interval_s", _D),
        ("n_bodies", _I), ("n_state", _I), ("true_gravity_ms2", _D), ("tick_s", _D),
        ("impact_tick", _I), ("impact_changes", _I), ("set_body_velocity", _I), ("body_velocity_m_s", _D),
        ("set_floor_velocity", _I), ("floor_velocity_m_s", _D),
        ("stopped_speed_m_s", _D), ("quiet_ticks", _I), ("pulse_end_s", _D), ("max_after_s", _D),
        ("sensors_every", _I), ("aux_every", _I), ("send_vehicle", _I), ("vehicle_every", _I),
        ("vehicle_sink_raw", _I), ("vehicle_mass_raw", _I), ("vehicle_flags", _I),
        ("sensor", CSignal * 4), ("duty", CSignal), ("current_cmd", CSignal), ("yield_cmd", CSignal),
        ("v0_est", CSignal), ("mass_est", CSignal), ("noise_scale", _D * 4),
        ("bus_voltage", CSignal), ("bus_voltage_V", _D),
    ]


class CTicks(ctypes.Structure):
    """mrs_fil_ticks_t"""

    _fields_ = [("noise", _VP), ("stuck", _VP), ("nan", _VP), ("lost", _VP), ("corrupt", _VP), ("sink_set", _VP),
                ("sink_raw", _VP), ("bus_voltage_V", _VP)]


class CResult(ctypes.Structure):
    """mrs_fil_result_t"""

    _fields_ = [("n_ticks", _I), ("n_records", _I), ("status", _I), ("rx_frames", _U32), ("rx_crc_errors", _U32),
                ("rx_lost", _U32), ("tx_command", _U32), ("tx_status", _U32)]


_LIB: ctypes.CDLL | None = None


def library() -> ctypes.CDLL:
    """The loop library, loaded once and checked: its structs against ctypes, the firmware's against cimpl's."""
    global _LIB
    if _LIB is None:
        native.library()  # plant.c and physics/native agree on the plant struct (checked there)
        path = library_path()
        lib = load_library(path)  # cimpl's declarations and layout check (mrs_host.c is linked in)
        for name in ("mrs_fil_setup_sizeof", "mrs_fil_ticks_sizeof", "mrs_fil_result_sizeof", "mrs_fil_row_width"):
            getattr(lib, name).restype = _I
        sizes = {"mrs_fil_setup_t": (lib.mrs_fil_setup_sizeof(), ctypes.sizeof(CSetup)),
                 "mrs_fil_ticks_t": (lib.mrs_fil_ticks_sizeof(), ctypes.sizeof(CTicks)),
                 "mrs_fil_result_t": (lib.mrs_fil_result_sizeof(), ctypes.sizeof(CResult))}
        wrong = [f"{name}: C {c} bytes, ctypes {py}" for name, (c, py) in sizes.items() if c != py]
        if wrong or lib.mrs_fil_row_width() != len(TICK_COLUMNS):
            raise NativeBuildError(f"native_loop.c and {__name__} disagree on the layout: {'; '.join(wrong)}")
        lib.mrs_fil_run.argtypes = [ctypes.POINTER(CSetup), _VP, _U32, _VP, ctypes.POINTER(CTicks), _VP, _I, _VP, _I,
                                    _VP, ctypes.POINTER(CResult)]
        lib.mrs_fil_run.restype = _I
        _LIB = lib
    return _LIB


# ---- faults as per-tick changes ----------------------------------------------------------------------------------

@dataclass
class TickFaults:
    """Sensor-side faults of one run as per-tick masks over ticks 0..n_ticks-1: what both the in-process loop
    (as run_loop's inject, `injector()`) and the native loop (as arrays) apply, so the two are held equal.

    stuck/nan: bit i = SENSOR_KEYS[i] (held at the last reading outside the mask / not available);
    lost/corrupt: LOST_* bits (the frame is not sent / sent with a broken CRC: the core sees the message stale);
    sink_set, sink_m_s: the sink rate a VEHICLE message of that tick carries instead."""

    n_ticks: int
    stuck: np.ndarray = field(init=False)
    nan: np.ndarray = field(init=False)
    lost: np.ndarray = field(init=False)
    corrupt: np.ndarray = field(init=False)
    sink_set: np.ndarray = field(init=False)
    sink_m_s: np.ndarray = field(init=False)

    def __post_init__(self):
        n = self.n_ticks
        self.stuck, self.nan, self.lost, self.corrupt = (np.zeros(n, np.uint8) for _ in range(4))
        self.sink_set = np.zeros(n, np.uint8)
        self.sink_m_s = np.zeros(n, np.float64)

    def _ticks(self, first: int, end: float) -> slice:
        return slice(max(int(first), 0), self.n_ticks if math.isinf(end) else min(int(end), self.n_ticks))

    def add_stuck(self, signal: str, first: int, end: float) -> None:
        self.stuck[self._ticks(first, end)] |= 1 << SENSOR_KEYS.index(signal)

    def add_nan(self, signal: str, first: int, end: float) -> None:
        self.nan[self._ticks(first, end)] |= 1 << SENSOR_KEYS.index(signal)

    def add_vehicle_sink(self, sink_m_s: float, first: int, end: float) -> None:
        window = self._ticks(first, end)
        self.sink_set[window] = 1
        self.sink_m_s[window] = sink_m_s

    def add_lost(self, message: str, first: int, end: float, due: Callable[[int], bool] | None = None,
                 rate: float = 0.0, seed: int = 0, corrupt: bool = False) -> None:
        """Frames of `message` lost (or corrupt) in the window; with a rate, each frame sent (due(k)) with that
        probability, drawn as the bench's Wire draws it (one uniform per targeted frame, in tick order)."""
        bit = MESSAGE_BITS[message]
        target = self.corrupt if corrupt else self.lost
        window = self._ticks(first, end)
        if rate == 0.0:
            target[window] |= bit
            return
        rng = np.random.default_rng(seed)
        for k in range(window.start, window.stop):
            if (due is None or due(k)) and rng.random() < rate:
                target[k] |= bit

    def any(self) -> bool:
        return bool(self.stuck.any() or self.nan.any() or self.lost.any() or self.corrupt.any()
                    or self.sink_set.any())

    def injector(self) -> Callable[[int, core.Inputs], core.Inputs]:
        """run_loop's inject(k, inputs) doing what the native loop does with the masks (for --impl c/python)."""
        held: dict[str, Any] = {}

        def inject(k: int, inputs: core.Inputs) -> core.Inputs:
            if k >= self.n_ticks:
                raise IndexError(f"tick {k} is past the {self.n_ticks} ticks the faults were made for")
            values: dict[str, Any] = {}
            for i, key in enumerate(SENSOR_KEYS):
                bit = 1 << i
                if self.stuck[k] & bit:
                    values[key] = held.get(key, getattr(inputs, key))
                else:
                    held[key] = getattr(inputs, key)
                if self.nan[k] & bit:
                    values[key] = math.nan
            if self.sink_set[k] and inputs.fresh & core.FRESH_VEHICLE:
                values["sink_rate_m_s"] = float(self.sink_m_s[k])
            gone = int(self.lost[k] | self.corrupt[k])
            if gone:
                fresh = inputs.fresh
                for bit, fresh_bit in FRESH_OF.items():
                    if gone & bit:
                        fresh &= ~fresh_bit
                values["fresh"] = fresh
            return replace(inputs, **values) if values else inputs

        return inject

    @staticmethod
    def from_campaign(fault: Any, first_tick: int, end_tick: float, n_ticks: int,
                      due: Callable[[str, int], bool]) -> "TickFaults":
        """The masks of a campaign fault (hil's Fault: kind, signal, message, rate, seed, value) in its window;
        a kind the native loop cannot represent is refused."""
        faults = TickFaults(n_ticks)
        kind = fault.kind
        if kind == "stuck-sensor":
            faults.add_stuck(fault.signal, first_tick, end_tick)
        elif kind == "nan-burst":
            faults.add_nan(fault.signal, first_tick, end_tick)
        elif kind == "vehicle-out-of-range":
            faults.add_vehicle_sink(float(fault.value), first_tick, end_tick)
        elif kind in ("lost-frames", "corrupt-crc"):
            if fault.message not in MESSAGE_BITS:
                raise NativeLoopError(f"{kind} of {fault.message}: the native loop sends no {fault.message} frames "
                                      f"(it can lose {sorted(MESSAGE_BITS)})")
            faults.add_lost(fault.message, first_tick, end_tick, lambda k: due(fault.message, k),
                            fault.rate if kind == "lost-frames" else 0.0, fault.seed, corrupt=kind == "corrupt-crc")
        else:
            raise NativeLoopError(f"cannot represent a {kind} fault as per-tick inputs (it can: "
                                  f"{', '.join(SUPPORTED_FAULTS)}); run it with --impl c over the bench")
        return faults


# ---- one drop ------------------------------------------------------------------------------------------------------

def _signal(codec: SignalCodec) -> CSignal:
    lo, hi = codec._finite_range
    return CSignal(codec.scale, codec.offset, lo, hi, codec.not_available or 0, int(codec.not_available is None))


def _representable(codec: SignalCodec, value: float, what: str) -> int:
    """The raw code carrying value, refused when the firmware would not decode exactly the float32 value the
    in-process loop hands the core (a value between two codes, or beyond the signal)."""
    raw = codec.raw_of(value)
    decoded = codec.value_f32(raw)
    if not (decoded == np.float32(value) or (math.isnan(value) and math.isnan(decoded))):
        raise NativeLoopError(f"{what} = {value!r} is not a value of the CAN signal {codec.message}.{codec.name} "
                              f"(it would arrive as {float(decoded)!r}), so the native loop cannot send it")
    return raw


# What a run reads of the configuration, made once per content (a run is a few ms: parsing firmware_mode.toml and
# converting ten CAN signals cost ~0.2 ms of it): the sensor model by its file's os.stat (modification time in ns,
# size, inode: an edited or replaced file is read again), the signals' C form by the message set (message_set: one
# per path). A file's clock ticks coarsely (a few ms on Linux, 2 s on FAT), so a same-size edit within the tick of the
# last one leaves os.stat as it was: an entry read less than _RACY_NS after the file's mtime has its bytes compared
# (git's "racily clean" index entries), an older one is trusted on os.stat alone.
_SENSOR_MODELS = Recent(8)  # stat key -> (model, the bytes it was read from, when)
_RACY_NS = 2_000_000_000
_SIGNALS: dict[int, tuple[Any, dict[tuple[str, str], bytes]]] = {}
_CACHE_LOCK = threading.Lock()  # a worker's threads may run drops at once


_SENSOR_PATHS: dict[tuple[Path | None, str | None], str] = {}  # (config, $MRSEAT_CONFIG) -> the file's path


def _sensor_model(config: Path | None):
    where = (config, os.environ.get("MRSEAT_CONFIG"))  # what config_dir() and the path depend on
    path = _SENSOR_PATHS.get(where)
    if path is None:
        path = str((config or config_dir()) / "controller" / "firmware_mode.toml")
        with _CACHE_LOCK:
            if len(_SENSOR_PATHS) >= 64:
                _SENSOR_PATHS.clear()
            _SENSOR_PATHS[where] = path
    try:
        st = os.stat(path)
    except OSError:
        return load_sensor_model(config)  # its error names the file
    key = (config, path, st.st_mtime_ns, st.st_size, st.st_ino, st.st_dev)
    entry = _SENSOR_MODELS.get(key)
    if entry is not None and st.st_mtime_ns + _RACY_NS < entry[2]:
        return entry[0]  # modified well before it was read: a later edit would have moved the mtime
    read_ns = time.time_ns()  # before the read: an edit after it has an mtime at or past this, less a tick
    try:
        content = Path(path).read_bytes()
    except OSError:
        return load_sensor_model(config)  # its error names the file
    if entry is not None and entry[1] == content:
        model = entry[0]
    else:  # read from the file again (the model may be newer than content if the file changes now: read again next)
        model = load_sensor_model(config)
    _SENSOR_MODELS.put(key, (model, content, read_ns))
    return model


def _signal_of(messages, message: str, name: str) -> CSignal:
    """_signal of messages' signal message.name, converted once per message set."""
    entry = _SIGNALS.get(id(messages))
    if entry is None or entry[0] is not messages:
        entry = (messages, {})
        _SIGNALS[id(messages)] = entry
    raw = entry[1].get((message, name))
    if raw is None:
        raw = entry[1][(message, name)] = bytes(_signal(messages.signal(message, name)))
    return CSignal.from_buffer_copy(raw)


_NOISE = Recent(4)  # (seed, rows) -> the standard normals, read-only


def _noise(sensors, n_rows: int) -> np.ndarray:
    """The first n_rows x 4 standard normals of the sensor model's seeded Generator, drawn once per (seed, rows)
    (every drop with the same seed draws the same numbers: ~0.1 ms of numpy a run), read-only."""
    key = (int(sensors.seed), n_rows)
    noise = _NOISE.get(key)
    if noise is None:
        noise = np.ascontiguousarray(sensors.generator().standard_normal((n_rows, 4)))
        noise.setflags(write=False)
        _NOISE.put(key, noise)
    return noise


_SETUPS = Recent(8)  # (id(messages), id(sensors)) -> (messages, sensors, the CSetup as bytes)


def _setup_template(messages, sensors) -> bytes:
    """A CSetup with what depends only on the message set and the sensor model filled (the ten signals' C form,
    the noise scales), as bytes: a run copies it and fills the rest."""
    key = (id(messages), id(sensors))
    entry = _SETUPS.get(key)
    if entry is None or entry[0] is not messages or entry[1] is not sensors:
        setup = CSetup()
        for i, key_ in enumerate(SENSOR_KEYS):
            setup.sensor[i] = _signal_of(messages, *SENSOR_SIGNALS[key_])
        setup.duty = _signal_of(messages, "COMMAND", "duty")
        setup.current_cmd = _signal_of(messages, "COMMAND", "current_cmd_A")
        setup.yield_cmd = _signal_of(messages, "COMMAND", "yield_cmd_N")
        setup.v0_est, setup.mass_est = _signal_of(messages, "STATUS", "v0_est_m_s"), _signal_of(messages, "STATUS",
                                                                                                "mass_est_kg")
        scales = (sensors.load_noise_N, sensors.stroke_noise_m, sensors.accel_noise_ms2, sensors.current_noise_A)
        for i, scale in enumerate(scales):
            setup.noise_scale[i] = scale
        setup.bus_voltage = _signal_of(messages, "SENSORS_AUX", "bus_voltage_V")
        entry = (messages, sensors, bytes(setup))
        _SETUPS.put(key, entry)
    return entry[2]


def max_ticks(impact_tick: int, tick_s: float, max_after_s: float) -> int:
    """Ticks enough for run_loop's stop rule (after >= max_after) to end any run."""
    return impact_tick + int(math.ceil(max_after_s / tick_s)) + 2


def impact_change(fw, phase) -> tuple[bool, float | None, float | None]:
    """run_loop's event at the impact tick: (the stroking system replaces the free-fall one, the bodies' velocity
    set, the floor's velocity set). phase: firmware._Phase of fw."""
    name = fw.scenario.name
    if name == "drop-tower":
        mass = fw.scenario.inputs["total_mass_kg"]
        v0 = math.sqrt(max(phase.entry_speed ** 2 - 2.0 * fw.scenario.inputs["honeycomb_energy_J"] / mass, 0.0))
        return True, -v0, 0.0
    if name == "sink-rate":
        return False, None, 0.0
    return False, None, None


def run(fw, params, lut, settings: StepSettings, tick_s: float, max_after_impact_s: float | None = None,
        faults: TickFaults | None = None, config: Path | None = None,
        bus_voltage_V: float | Sequence[float] | np.ndarray | None = None):
    """run_loop of analysis/firmware.py with the C core behind the CAN node, in one C call: the same
    FirmwareTrace, tick for tick. params: control.params.Params; lut: control.lut.Lut. bus_voltage_V: what
    SENSORS_AUX carries as the H-bridge supply, one value or one per tick (at least as many as the run may take);
    None = the coil's nominal bus voltage (SeatSystem.device.coil.bus_voltage_V), as run_loop sends it."""
    from .firmware import FirmwareTrace, _Phase, plant_signals

    lib = library()
    phase = _Phase(fw)
    max_after = max_after_impact_s if max_after_impact_s is not None else settings.max_duration_s
    impact_tick = int(round(phase.impact_s / tick_s))
    n_max = max_ticks(impact_tick, tick_s, max_after)
    if faults is not None and faults.n_ticks < n_max:
        raise NativeLoopError(f"the faults cover {faults.n_ticks} ticks, the run may take {n_max}")
    armed = fw.params.get("CTL_ARMED_A", 0.0)
    try:
        plant = ActuatedPlant(phase.systems[0], phase.y0.copy(), tick_s, settings, phase.true_gravity, armed)
        switch, body_v, floor_v = impact_change(fw, phase)
        first = (plant.packed, plant.max_substep_s)
        if switch:
            plant.use(phase.systems[1])
        second = (plant.packed, plant.max_substep_s)
    except native.Unsupported as exc:
        raise NativeLoopError(str(exc)) from None
    messages = message_set(config)
    sensors = _sensor_model(config)
    setup = CSetup.from_buffer_copy(_setup_template(messages, sensors))  # the signals and noise scales
    for i, (packed, max_substep_s) in enumerate((first, second)):
        setup.plant[i] = ctypes.addressof(packed.struct)
        setup.max_substep_s[i] = max_substep_s
    setup.record_interval_s = plant.record_interval_s
    nb = plant.nb
    setup.n_bodies, setup.n_state = nb, plant.n
    setup.true_gravity_ms2, setup.tick_s = phase.true_gravity, tick_s
    setup.impact_tick = impact_tick
    setup.impact_changes = int(switch or body_v is not None or floor_v is not None)
    setup.set_body_velocity, setup.body_velocity_m_s = int(body_v is not None), body_v or 0.0
    setup.set_floor_velocity, setup.floor_velocity_m_s = int(floor_v is not None), floor_v or 0.0
    setup.stopped_speed_m_s = settings.stopped_speed_m_s
    setup.quiet_ticks = int(round(settings.settle_s / tick_s))
    pulse = fw.scenario.system.pulse
    setup.pulse_end_s = pulse.duration_s if pulse is not None else 0.0
    setup.max_after_s = max_after
    schedule = fw.schedule
    setup.sensors_every, setup.aux_every = schedule.every_ticks["SENSORS"], schedule.every_ticks["SENSORS_AUX"]
    setup.vehicle_every = max(1, int(round(fw.vehicle_period_s / tick_s)))
    vehicle = messages["VEHICLE"].signals
    sink_codec = vehicle["sink_rate_m_s"]
    if fw.vehicle_sink_m_s is not None:
        setup.send_vehicle = 1
        setup.vehicle_sink_raw = sink_codec.raw_of(fw.vehicle_sink_m_s)
        setup.vehicle_mass_raw = vehicle["occupant_mass_kg"].raw_of(fw.vehicle_mass_kg or 0.0)
        setup.vehicle_flags = core.VEH_SINK_VALID | (core.VEH_MASS_VALID if fw.vehicle_mass_kg is not None else 0)
    per_tick_V: np.ndarray | None = None
    if bus_voltage_V is None:
        setup.bus_voltage_V = float(phase.systems[0].device.coil.bus_voltage_V)
    elif np.ndim(bus_voltage_V) == 0:
        setup.bus_voltage_V = float(bus_voltage_V)  # type: ignore[arg-type]
    else:
        per_tick_V = np.ascontiguousarray(bus_voltage_V, dtype=np.float64).ravel()
        if per_tick_V.size < n_max:
            raise NativeLoopError(f"bus_voltage_V has {per_tick_V.size} ticks, the run may take {n_max}")
    # the noise of every tick the run may take, as SensorReader draws it (one Generator, rows of 4, whole blocks)
    noise = _noise(sensors, -(-n_max // SensorReader.BLOCK) * SensorReader.BLOCK)
    ticks = CTicks(noise.ctypes.data)
    keep: list[np.ndarray] = [noise]
    if per_tick_V is not None:
        keep.append(per_tick_V)
        ticks.bus_voltage_V = per_tick_V.ctypes.data
    if faults is not None and faults.any():
        sink_raw = np.zeros(faults.n_ticks, np.int32)
        for k in np.nonzero(faults.sink_set)[0]:
            sink_raw[k] = _representable(sink_codec, float(faults.sink_m_s[k]), "the VEHICLE sink rate")
        arrays = [np.ascontiguousarray(a) for a in (faults.stuck, faults.nan, faults.lost, faults.corrupt,
                                                    faults.sink_set, sink_raw)]
        keep += arrays
        ticks.stuck, ticks.nan, ticks.lost, ticks.corrupt, ticks.sink_set, ticks.sink_raw = (a.ctypes.data
                                                                                             for a in arrays)
    values = dict(zip(_PARAM_KEYS, map(params.__getattribute__, _PARAM_NAMES), strict=True))  # as_dict, upper case
    c_params, c_lut, lut_ptr, crc = configured(lib, values, lut, None)
    y = np.ascontiguousarray(plant.state.ravel().copy())
    width = native.record_width(nb)
    max_records = n_max * native.records_per_tick(tick_s, plant.record_interval_s)
    records = np.empty((max_records, width))
    rows = np.empty((n_max, len(TICK_COLUMNS)))
    result = CResult()
    code = lib.mrs_fil_run(ctypes.byref(setup), ctypes.addressof(c_params), crc, ctypes.addressof(c_lut),
                           ctypes.byref(ticks), y.ctypes.data, n_max, records.ctypes.data, max_records,
                           rows.ctypes.data, ctypes.byref(result))
    del keep, lut_ptr
    if code == BEYOND_TABLE:
        raise native.NativeError(f"tick: a piston speed beyond the viscous table of the absorber (status {code})")
    if code != OK:
        raise native.NativeError(f"native_loop.c refused its arguments or ran out of room (status {code})")
    n_ticks = result.n_ticks
    t, signals = plant_signals(fw, records[:result.n_records], phase.impact_s)
    tick_rows = rows[:n_ticks].T.copy()  # one copy, each column a contiguous row of it
    tick_values = {key: (tick_rows[i].astype(np.int64) if key in INTEGER_COLUMNS else tick_rows[i])
                   for i, key in enumerate(TICK_COLUMNS)}
    tick_t = np.arange(n_ticks) * tick_s - phase.impact_s
    return FirmwareTrace(t, signals, tick_t, tick_values, impact_tick)
