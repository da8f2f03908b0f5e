"""One envelope drop: its inputs become a config tree and `mrseat sim` flags, then a firmware-mode run.

Every drop runs on a private copy of the caller's config tree (a snapshot shipped to the workers, so a remote
worker needs no shared disk), with the drop's own files written into it: the sensor noise and seed
(controller/firmware_mode.toml [sensors]), the occupant scaled to the drop's body mass
(occupants/envelope-drop.toml, scale_from), the plant's coil (absorbers/<device>.toml [coil]). The same tree,
kept for the worst drops, replays a drop exactly with `mrseat sim --config TREE ...`, an injected hardware fault
(envelope/faults.py) with `--fault '{ ... }'` (the drop's fault as written, its axes applied). Sensor bias and
the vehicle's reporting errors have no sim flag: such drops are marked replay_exact = false.
"""
from __future__ import annotations

import atexit
import hashlib
import math
import shlex
import shutil
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import config_dir
from ..tomledit import set_keys
from .faults import FaultDef

OCCUPANT_FILE = "envelope-drop"
SCENARIO_FLAGS = ("v0", "drop_height", "pulse_g", "pulse_dv", "payload_mass", "seat_mass", "stroke")
SENSOR_KEYS = {"load_noise": "load_noise", "stroke_noise": "stroke_noise", "accel_noise": "accel_noise",
               "current_noise": "current_noise"}
COIL_KEYS = {"coil_resistance": "resistance", "bus_voltage": "bus_voltage", "field_lag": "field_lag"}
# the metrics of the per-drop table, in its column order (SPEC §5; the digest hashes them)
METRICS = ("stroke_m", "stroke_margin_m", "stroke_fraction", "end_stop_impact", "end_stop_contact_speed_m_s",
           "end_stop_peak_N", "peak_stroking_load_N", "mean_stroking_load_N", "energy_absorbed_J", "pelvis_peak_g",
           "chest_peak_g", "lumbar_peak_N", "hic15", "dri", "ais_pelvis", "ais_chest", "ais_lumbar", "ais_head",
           "v0_estimate_m_s", "mass_estimate_kg", "final_mode", "fault_codes")
REGIONS = ("pelvis", "chest", "lumbar", "head")


@dataclass(frozen=True)
class Snapshot:
    """The caller's config tree as bytes: what every worker runs on."""

    files: tuple[tuple[str, bytes], ...]
    digest: str

    def text(self, relative: str) -> str:
        return dict(self.files)[relative].decode()


def snapshot(config: Path | None = None) -> Snapshot:
    root = Path(config or config_dir())
    files = tuple(sorted((p.relative_to(root).as_posix(), p.read_bytes())
                         for p in root.rglob("*") if p.is_file() and not p.name.startswith(".")))
    h = hashlib.sha256()
    for name, data in files:
        h.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    return Snapshot(files, h.hexdigest())


@dataclass(frozen=True)
class DropSpec:
    """Everything one drop depends on (and nothing else): the task's argument."""

    index: int
    scenario: str
    controller: str
    impl: str
    device: str
    occupant_base: str
    inputs: dict[str, Any]  # axis name -> value (SI), fixed axes included
    noise_seed: int
    overrides: dict[str, float]  # firmware parameters: [set], varied params, the nominal coil the firmware knows
    current_A: float | None = None
    fault: FaultDef | None = None  # the drop's hardware fault, its fault axes applied (None: no fault)


_TREES: dict[tuple[str, int], Path] = {}
_WRITTEN: dict[Path, dict[str, str]] = {}  # tree -> the per-drop files as last written there
_LOCK = threading.Lock()


def _tree(snap: Snapshot) -> Path:
    """This thread's private copy of the snapshot (made once; its per-drop files are rewritten each drop)."""
    key = (snap.digest, threading.get_ident())
    with _LOCK:
        if key not in _TREES:
            root = Path(tempfile.mkdtemp(prefix="mrseat-envelope-"))
            atexit.register(shutil.rmtree, root, True)
            for name, data in snap.files:
                path = root / name
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
            _TREES[key] = root
            _WRITTEN[root] = {}
        return _TREES[key]


def _overwrite(path: Path, text: str) -> None:
    """path's content replaced by text in place: a rewrite that truncates to zero first (write_text) makes ext4
    flush the file on close (auto_da_alloc), ~1.5 ms of wall time per file, three files a drop."""
    data = text.encode("utf-8")
    try:
        with path.open("r+b") as handle:
            handle.write(data)
            handle.truncate()
    except FileNotFoundError:
        path.write_bytes(data)


def _write_drop_files(spec: DropSpec, snap: Snapshot, root: Path) -> None:
    """The drop's files into this thread's tree, skipping a file whose text is already there (the device file
    of an envelope whose coil does not vary)."""
    written = _WRITTEN[root]
    for name, text in drop_files(spec, snap).items():
        if written.get(name) != text:
            written.pop(name, None)  # unknown until the write is done (a failed write is redone next drop)
            _overwrite(root / name, text)
            written[name] = text


def drop_files(spec: DropSpec, snap: Snapshot) -> dict[str, str]:
    """The files of the config tree this drop changes (relative path -> text)."""
    sensors = {"seed": str(spec.noise_seed)}
    sensors.update({SENSOR_KEYS[k]: repr(float(v)) for k, v in spec.inputs.items() if k in SENSOR_KEYS})
    files = {"controller/firmware_mode.toml": set_keys(snap.text("controller/firmware_mode.toml"), "sensors",
                                                       sensors)}
    device_file = f"absorbers/{spec.device}.toml"
    coil = {COIL_KEYS[k]: repr(float(v)) for k, v in spec.inputs.items() if k in COIL_KEYS}
    files[device_file] = set_keys(snap.text(device_file), "coil", coil) if coil else snap.text(device_file)
    if "body_mass" in spec.inputs:
        files[f"occupants/{OCCUPANT_FILE}.toml"] = (
            f'name = "{OCCUPANT_FILE}"\n'
            f'description = "envelope drop {spec.index}: {spec.occupant_base} scaled to '
            f'{float(spec.inputs["body_mass"]):.3f} kg (SPEC §2.4)"\n'
            f'scale_from = "{spec.occupant_base}"\nbody_mass = {float(spec.inputs["body_mass"])!r}\n')
    return files


def write_tree(spec: DropSpec, snap: Snapshot, root: Path) -> Path:
    """The drop's config tree at root (a full copy: what a replay's --config names)."""
    for name, data in snap.files:
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    for name, text in drop_files(spec, snap).items():
        (root / name).write_text(text)
    return root


def scenario_overrides(spec: DropSpec) -> dict[str, Any]:
    out: dict[str, Any] = {k: float(v) for k, v in spec.inputs.items() if k in SCENARIO_FLAGS}
    if "occupant" in spec.inputs:
        out["occupant"] = spec.inputs["occupant"]
    if "body_mass" in spec.inputs:
        out["occupant"] = OCCUPANT_FILE
    return out


def firmware_overrides(spec: DropSpec) -> dict[str, float]:
    out = dict(spec.overrides)
    out.update({k.split(".", 1)[1]: float(v) for k, v in spec.inputs.items() if k.startswith("params.")})
    return out


def _bias_injector(spec: DropSpec, config: Path):
    """inject(k, inputs) adding each sensor's bias before the CAN encoding (None when there is no bias)."""
    import numpy as np

    from ..canmsg import SENSOR_SIGNALS, message_set
    from ..control import core
    from .spec import BIAS_KEYS

    bias = {BIAS_KEYS[k]: float(v) for k, v in spec.inputs.items() if k in BIAS_KEYS and float(v) != 0.0}
    if not bias:
        return None
    messages = message_set(config)
    biased = tuple((key, messages.signal(*SENSOR_SIGNALS[key]).quantised, b) for key, b in bias.items())
    f32, f32_max, new = core.F32, float(np.finfo(np.float32).max), object.__new__

    def as_f32(value: float):
        """A float field as core.Inputs.__post_init__ converts it (NaN, inf, overflow: without the warning)."""
        if -f32_max <= value <= f32_max:
            return f32(value)
        with np.errstate(all="ignore"):
            return f32(value)

    def inject(k, inputs):
        # what dataclasses.replace(inputs, **biased) gives, without its per-call cost (every tick of every drop):
        # the fields copied, the biased ones converted as Inputs.__post_init__ converts them (the others were
        # converted when inputs was made: converting again changes nothing)
        out = new(type(inputs))
        out.__dict__.update(inputs.__dict__)
        for key, quantised, b in biased:
            setattr(out, key, as_f32(quantised(getattr(inputs, key) + b)))
        return out

    return inject


def _vehicle(spec: DropSpec, scenario) -> tuple[float, float] | None:
    sink_error = float(spec.inputs.get("vehicle_sink_error", 0.0))
    mass_error = float(spec.inputs.get("vehicle_mass_error", 0.0))
    if sink_error == 0.0 and mass_error == 0.0:
        return None
    return scenario.v0_m_s * (1.0 + sink_error), scenario.inputs["total_mass_kg"] * (1.0 + mass_error)


def simulate(spec: DropSpec, config: Path) -> dict[str, Any]:
    """The firmware-mode record of one drop on the config tree `config` (already written): simulate_firmware,
    the run `mrseat sim --mode firmware` makes, its hardware fault included (placed from the impact tick)."""
    from ..analysis.firmware import simulate_firmware
    from ..physics.integrate import load_step_settings
    from ..physics.scenarios import build

    if spec.fault is not None and spec.impl not in ("c", "python"):  # drop_specs refuses this before any drop
        raise ValueError(f"impl {spec.impl!r} cannot run a hardware fault (run_loop only: c or python)")
    scenario = build(spec.scenario, scenario_overrides(spec), config)
    settings = load_step_settings(config)
    _, _, record = simulate_firmware(scenario, spec.controller, spec.impl, settings, spec.current_A,
                                     firmware_overrides(spec), config, inject=_bias_injector(spec, config),
                                     vehicle=_vehicle(spec, scenario), fault=spec.fault)
    return record


def row(spec: DropSpec, record: dict[str, Any]) -> dict[str, Any]:
    """The drop's metrics (SPEC §5), the per-drop table's row. stroke_margin_m: the usable stroke minus the
    peak stroke (negative: beyond the stroke TTC targets)."""
    out: dict[str, Any] = {k: record.get(k) for k in METRICS if k in record}
    out["stroke_margin_m"] = float(record["inputs"]["stroke_m"]) - float(record["stroke_m"])
    for region in REGIONS:
        out[f"ais_{region}"] = record["ais"].get(region)
    return {k: out.get(k) for k in METRICS}


def run_one(spec: DropSpec, snap: Snapshot) -> dict[str, Any]:
    """One drop on this thread's tree: {"index", "metrics" | "error"}. A drop that raises is reported, never
    raised: one drop that cannot be simulated must not stop a run of thousands."""
    root = _tree(snap)
    try:
        _write_drop_files(spec, snap, root)
        metrics = row(spec, simulate(spec, root))
        for key, value in metrics.items():
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"metric {key} is not finite ({value!r})")
        return {"index": spec.index, "metrics": metrics}
    except Exception as exc:  # noqa: BLE001 - reported per drop, by design
        message = f"{type(exc).__name__}: {exc}".replace(str(root), "<config>")
        return {"index": spec.index, "error": message}


def run_chunk(specs: list[DropSpec], snap: Snapshot) -> list[dict[str, Any]]:
    """A chunk of drops: the unit of work on the executor (Dask reruns a chunk whose worker died)."""
    return [run_one(spec, snap) for spec in specs]


def replay_command(spec: DropSpec, tree: str | None) -> tuple[str, bool, list[str]]:
    """(one-line `mrseat sim` command replaying the drop, shell-quoted; exact?; the inputs sim cannot express).
    A hardware fault is carried by --fault as the drop's own values (its fault axes applied)."""
    from .spec import BIAS_KEYS

    parts = ["mrseat", "sim", "--scenario", spec.scenario, "--mode", "firmware", "--impl", spec.impl,
             "--controller", spec.controller]
    for key, value in scenario_overrides(spec).items():
        parts += [f"--{key.replace('_', '-')}", value if isinstance(value, str) else repr(float(value))]
    if spec.current_A is not None:
        parts += ["--current", repr(float(spec.current_A))]
    for name, value in sorted(firmware_overrides(spec).items()):
        parts += ["--set", f"{name}={float(value)!r}"]
    if spec.fault is not None:
        parts += ["--fault", spec.fault.campaign_table()]
    if tree is not None:
        parts += ["--config", tree]
    parts.append("--json")
    missing = sorted(k for k, v in spec.inputs.items()
                     if (k in BIAS_KEYS or k.startswith("vehicle_")) and float(v) != 0.0)
    return shlex.join(parts), not missing, missing
