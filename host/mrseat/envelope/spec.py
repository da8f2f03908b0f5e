"""Envelope files (config/envelopes/*.toml): a scenario, what varies and how, the sampling, the controller.

    [envelope]
    name = "sink-rate-population"
    scenario = "sink-rate"            # a scenario of config/scenarios/base/
    controller = "ttc"                # a firmware scheme (mrseat.analysis.firmware.SCHEMES)
    sampling = "sobol"                # grid | monte-carlo | latin-hypercube | sobol
    samples = 1024                    # drops (not with grid: the grid's product is the count)
    seed = 16
    occupant_base = "50th-male"       # the occupant that body_mass scales (SPEC §2.4), default 50th-male

    [vary]                            # every axis: a plain value (fixed) or a table with `dist`
    v0 = { dist = "uniform", low = "4 m/s", high = "12 m/s" }
    body_mass = { dist = "uniform", low = "120 lb", high = "223 lb" }
    load_noise = { dist = "normal", mean = "20 N", sd = "5 N", low = "0 N", high = "60 N" }  # truncated
    occupant = { dist = "list", values = ["5th-female", "95th-male"] }
    drop_height = { dist = "grid", low = "20 in", high = "60 in", points = 3 }

    [vary.params]                     # firmware parameters (config/params.toml names and ranges)
    EST_FF_GAIN = { dist = "normal", mean = 0.81, sd = 0.02 }

    [set]                             # fixed firmware parameter overrides
    FF_G1 = 0.75

    [faults.sag]                      # named hardware faults (envelope/faults.py), then in [vary]:
    kind = "supply-sag"               #   fault = { dist = "list", values = ["none", "sag"] }
    to = 0.4                          #   fault_start, fault_duration, short_resistance, sag_to, sag_ramp,
    ramp = "5 ms"                     #   drift_offset, drift_scale: the faults' keys as axes

Everything is checked here, at load, against one schema: an unknown key, a distribution without its parameters,
a value or range outside the axis' limits (the sim's LIMITS, config/params.toml for parameters) or zero samples
is a ConfigError naming the file, the key and the allowed range.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.firmware import SCHEMES
from ..analysis.hardware import late_start_reason, plant_file, run_end_s
from ..config import ConfigError, Section, load
from ..paramschema import load_params
from ..physics.occupant import occupant_names
from ..physics.scenarios import ACCEPTS, LIMITS, SCENARIOS
from .faults import AXIS_FIELDS as FAULT_AXIS_FIELDS, NONE as NO_FAULT, FaultDef, applies as fault_applies, load_fault

SAMPLINGS = ("grid", "monte-carlo", "latin-hypercube", "sobol")
DISTS = ("fixed", "grid", "uniform", "normal", "list")
MAX_SAMPLES = 10_000_000
DIST_KEYS = {"fixed": ("value",), "grid": ("low", "high", "points"), "uniform": ("low", "high"),
             "normal": ("mean", "sd"), "list": ("values",)}
OPTIONAL_KEYS = {"normal": ("low", "high")}  # truncation; default: the axis' limits


@dataclass(frozen=True)
class AxisKind:
    """What an axis is: its SI dimension, allowed [lo, hi] (lo excluded if lo_open), where it acts."""

    dimension: str
    lo: float
    hi: float
    lo_open: bool
    target: str  # "scenario" (a sim flag), "body_mass", "sensors", "bias", "coil", "vehicle", "param"
    unit: str


def _scenario_axis(name: str, dimension: str) -> AxisKind:
    lo, hi = LIMITS[name]
    return AxisKind(dimension, lo, hi, True, "scenario", {"velocity": "m/s", "length": "m", "mass": "kg",
                                                           "dimensionless": "g"}[dimension])


AXES: dict[str, AxisKind] = {
    "v0": _scenario_axis("v0", "velocity"),
    "drop_height": _scenario_axis("drop_height", "length"),
    "pulse_g": _scenario_axis("pulse_g", "dimensionless"),
    "pulse_dv": _scenario_axis("pulse_dv", "velocity"),
    "payload_mass": _scenario_axis("payload_mass", "mass"),
    "seat_mass": _scenario_axis("seat_mass", "mass"),
    "stroke": _scenario_axis("stroke", "length"),
    # the body masses an occupant file may be scaled to (occupant.py: scale_from's body_mass)
    "body_mass": AxisKind("mass", 10.0, 300.0, False, "body_mass", "kg"),
    # the ranges of config/controller/firmware_mode.toml [sensors]
    "load_noise": AxisKind("force", 0.0, 1e4, False, "sensors", "N"),
    "stroke_noise": AxisKind("length", 0.0, 0.01, False, "sensors", "m"),
    "accel_noise": AxisKind("acceleration", 0.0, 100.0, False, "sensors", "m/s^2"),
    "current_noise": AxisKind("current", 0.0, 1.0, False, "sensors", "A"),
    # a constant offset on each reading (before the CAN encoding): as large as the noise may be
    "load_bias": AxisKind("force", -1e4, 1e4, False, "bias", "N"),
    "stroke_bias": AxisKind("length", -0.01, 0.01, False, "bias", "m"),
    "accel_bias": AxisKind("acceleration", -100.0, 100.0, False, "bias", "m/s^2"),
    "current_bias": AxisKind("current", -1.0, 1.0, False, "bias", "A"),
    # the plant's coil (the device file's [coil] ranges); the firmware keeps the nominal CUR_R_OHM / CUR_VBUS_V
    "coil_resistance": AxisKind("resistance", 0.0, 1e3, True, "coil", "ohm"),
    "bus_voltage": AxisKind("voltage", 0.0, 1e3, True, "coil", "V"),
    "field_lag": AxisKind("time", 0.0, 1.0, True, "coil", "s"),
    # estimator errors: the relative error of the sink rate and mass a vehicle reports in VEHICLE
    "vehicle_sink_error": AxisKind("dimensionless", -0.5, 0.5, False, "vehicle", ""),
    "vehicle_mass_error": AxisKind("dimensionless", -0.5, 0.5, False, "vehicle", ""),
    # the named faults' keys as axes (envelope/faults.py; the ranges of config/scenarios/faults.toml)
    "fault_start": AxisKind("time", -10.0, 10.0, False, "fault", "s"),
    "fault_duration": AxisKind("time", 0.0, 10.0, True, "fault", "s"),
    "short_resistance": AxisKind("resistance", 0.0, 1e3, True, "fault", "ohm"),
    "sag_to": AxisKind("dimensionless", 0.0, 1.0, False, "fault", ""),
    "sag_ramp": AxisKind("time", 0.0, 10.0, False, "fault", "s"),
    "drift_offset": AxisKind("dimensionless", -1.0, 1.0, False, "fault", ""),
    "drift_scale": AxisKind("dimensionless", -0.5, 0.5, False, "fault", ""),
}
assert {k for k, v in AXES.items() if v.target == "fault"} == set(FAULT_AXIS_FIELDS)
BIAS_KEYS = {"load_bias": "load_N", "stroke_bias": "stroke_m", "accel_bias": "seat_accel_ms2",
             "current_bias": "coil_current_A"}
VEHICLE_SCENARIOS = ("sink-rate", "far-27-562")


@dataclass(frozen=True)
class Axis:
    """One varied quantity: its distribution and parameters in SI."""

    name: str  # an AXES key, "occupant", "fault", or "params.NAME"
    dist: str
    value: Any = None  # fixed
    values: tuple[Any, ...] = ()  # list, grid (the points)
    low: float = 0.0
    high: float = 0.0
    mean: float = 0.0
    sd: float = 0.0

    @property
    def discrete(self) -> bool:
        return self.dist in ("fixed", "grid", "list")

    def points(self) -> tuple[Any, ...]:
        return (self.value,) if self.dist == "fixed" else self.values

    def at(self, u: float) -> Any:
        """The value at the quantile u in [0, 1) of this axis' distribution."""
        if self.dist == "fixed":
            return self.value
        if self.dist in ("grid", "list"):
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.dist == "uniform":
            return float(self.low + u * (self.high - self.low))
        from scipy.stats import truncnorm

        a, b = (self.low - self.mean) / self.sd, (self.high - self.mean) / self.sd
        return float(truncnorm.ppf(u, a, b, loc=self.mean, scale=self.sd))

    def describe(self) -> dict[str, Any]:
        keys = {"fixed": ("value",), "grid": ("values",), "list": ("values",), "uniform": ("low", "high"),
                "normal": ("mean", "sd", "low", "high")}[self.dist]
        out: dict[str, Any] = {"dist": self.dist}
        for key in keys:
            value = getattr(self, key)
            out[key] = list(value) if isinstance(value, tuple) else value
        return out


@dataclass(frozen=True)
class Envelope:
    file: str
    name: str
    description: str
    scenario: str
    controller: str
    sampling: str
    samples: int
    seed: int
    occupant_base: str
    axes: tuple[Axis, ...]  # in canonical (sorted) order
    overrides: dict[str, float] = field(default_factory=dict)  # [set]
    current_A: float | None = None
    faults: dict[str, FaultDef] = field(default_factory=dict)  # [faults.NAME], every one a value of the fault axis

    def fault_values(self) -> tuple[str, ...]:
        """The fault axis' values ("none" and fault names; () without a fault axis)."""
        return next((a.points() for a in self.axes if a.name == "fault"), ())

    @property
    def varied(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.dist != "fixed")

    def with_samples(self, samples: int) -> "Envelope":
        from dataclasses import replace

        return replace(self, samples=samples)


def _limits_text(kind: AxisKind) -> str:
    return f"{'(' if kind.lo_open else '['}{kind.lo:g}, {kind.hi:g}] {kind.unit}".rstrip()


def _number(section: Section, key: str, kind: AxisKind, value: Any, what: str) -> float:
    """value (a number in SI or 'number unit') converted and checked against the axis' limits."""
    probe = Section({key: value}, section.file, section.prefix)
    si = probe.quantity(key, kind.dimension)
    below = si <= kind.lo if kind.lo_open else si < kind.lo
    if below or si > kind.hi:
        raise section.error(key, f"{what} {value!r} is outside the allowed range {_limits_text(kind)}")
    return si


def _param_kind(name: str, rows: dict[str, Any]) -> AxisKind:
    row = rows[name]
    return AxisKind("dimensionless", float(row.min), float(row.max), False, "param", row.unit)


def _axis(section: Section, key: str, kind: AxisKind | None, occupants: tuple[str, ...]) -> Axis:
    """One entry of [vary]: a plain value (fixed) or a table {dist = ..., ...}. kind None: a named axis
    (occupant, fault) whose allowed names are `occupants`."""
    raw = section.raw(key)
    if not isinstance(raw, dict):
        raw = {"dist": "fixed", "value": raw}
        table = Section(raw, section.file, section.prefix)
        where, sub = table, key
    else:
        table = section.sub(key)
        where, sub = table, "value"
    dist = table.string("dist", DISTS) if isinstance(section.raw(key), dict) else "fixed"
    allowed = ("dist",) + DIST_KEYS[dist] + OPTIONAL_KEYS.get(dist, ())
    if isinstance(section.raw(key), dict):
        table.check_keys(allowed)
        for needed in DIST_KEYS[dist]:
            if not table.has(needed):
                raise table.error(needed, f"missing: a {dist} distribution needs {', '.join(DIST_KEYS[dist])}")
    if kind is None:  # occupant, fault: names only
        what = {"occupant": "occupant", "fault": "fault"}[key]
        if dist not in ("fixed", "list"):
            raise table.error("dist", f"{dist!r}: {what}s are named, use fixed or list")
        names = [raw["value"]] if dist == "fixed" else raw["values"]
        if not isinstance(names, list) or not names:
            raise table.error("values", f"expected a non-empty list of {what} names")
        for name in names:
            if name not in occupants:
                where_ = "values" if dist == "list" else sub
                raise table.error(where_, f"{name!r} is not one of {list(occupants)}"
                                  + (" (\"none\" or a [faults.NAME] table)" if key == "fault" else ""))
        if len(set(names)) != len(names):
            raise table.error("values", f"{names}: a {what} named twice")
        return Axis(key, dist, value=names[0], values=tuple(names))

    def num(k: str, what: str | None = None) -> float:
        return _number(where, k if isinstance(section.raw(key), dict) else key, kind, raw[k], what or k)

    if dist == "fixed":
        return Axis(key, dist, value=num("value", "value"))
    if dist == "list":
        values = raw["values"]
        if not isinstance(values, list) or not values:
            raise table.error("values", "expected a non-empty list")
        probe = Section({"values": 0}, table.file, table.prefix)
        return Axis(key, dist, values=tuple(_number(probe, "values", kind, v, "value") for v in values))
    if dist == "grid":
        lo, hi = num("low"), num("high")
        points = table.integer("points", 1, 100_000)
        if hi < lo:
            raise table.error("high", f"{raw['high']!r} is below low {raw['low']!r}")
        return Axis(key, dist, values=tuple(float(v) for v in np.linspace(lo, hi, points)), low=lo, high=hi)
    if dist == "uniform":
        lo, hi = num("low"), num("high")
        if not hi > lo:
            raise table.error("high", f"{raw['high']!r} must be above low {raw['low']!r}")
        return Axis(key, dist, low=lo, high=hi)
    mean = num("mean")
    sd = Section({"sd": raw["sd"]}, table.file, table.prefix).quantity("sd", kind.dimension, 0.0, math.inf,
                                                                         lo_open=True)
    lo = num("low") if "low" in raw else (kind.lo if not kind.lo_open else math.nextafter(kind.lo, math.inf))
    hi = num("high") if "high" in raw else kind.hi
    if not lo <= mean <= hi or not hi > lo:
        raise table.error("mean", f"{raw['mean']!r} must lie in the truncation [{lo:g}, {hi:g}] {kind.unit}")
    return Axis(key, dist, low=lo, high=hi, mean=mean, sd=sd)


def load_envelope(path: str | Path, config: Path | None = None) -> Envelope:
    """Read and check an envelope file (ConfigError naming the file, the key and the allowed range)."""
    top = load(path)
    top.check_keys(["envelope", "vary", "set", "faults"])
    head = top.sub("envelope")
    head.check_keys(["name", "description", "scenario", "controller", "sampling", "samples", "seed",
                     "occupant_base", "current"])
    scenario = head.string("scenario", SCENARIOS)
    controller = head.string("controller", sorted(SCHEMES))
    sampling = head.string("sampling", SAMPLINGS)
    occupants = occupant_names(config)
    rows = {p.name: p for p in load_params(config)}
    axes: list[Axis] = []
    vary = top.sub("vary") if top.has("vary") else Section({}, top.file, "vary")
    faults: dict[str, FaultDef] = {}
    if top.has("faults"):
        tables = top.sub("faults")
        given = {k for k in vary.keys() if k in FAULT_AXIS_FIELDS}
        faults = {name: load_fault(tables, name, given, config) for name in tables.keys()}
    for key in vary.keys():
        if key == "params":
            params = vary.sub("params")
            for name in params.keys():
                if name not in rows:
                    raise params.error(name, "is not a parameter of config/params.toml")
                if rows[name].type != "f32":
                    raise params.error(name, f"is a {rows[name].type} parameter; only f32 parameters may vary")
                axis = _axis(params, name, _param_kind(name, rows), occupants)
                axes.append(Axis(f"params.{name}", **{k: v for k, v in axis.__dict__.items() if k != "name"}))
            continue
        if key == "occupant":
            axes.append(_axis(vary, key, None, occupants))
            continue
        if key == "fault":
            axes.append(_axis(vary, key, None, (NO_FAULT, *faults)))
            continue
        if key not in AXES:
            raise vary.error(key, f"unknown axis; allowed: {sorted([*AXES, 'occupant', 'fault', 'params'])}")
        kind = AXES[key]
        if kind.target == "scenario" and key not in ACCEPTS[scenario]:
            raise vary.error(key, f"does not apply to the {scenario} scenario (it accepts "
                             f"{sorted(ACCEPTS[scenario])})")
        if kind.target == "body_mass" and "occupant" not in ACCEPTS[scenario]:
            raise vary.error(key, f"the {scenario} scenario carries a rigid payload, not an occupant")
        if kind.target == "vehicle" and scenario not in VEHICLE_SCENARIOS:
            raise vary.error(key, f"the {scenario} scenario has no VEHICLE messages (only {list(VEHICLE_SCENARIOS)})")
        if key == "field_lag" and controller == "ttc":
            raise vary.error(key, "the TTC lookup table is solved for the device's field lag: varying it with "
                             "controller ttc would solve a new table per drop; use ttc-closed, cslc, oc or passive")
        axes.append(_axis(vary, key, kind, occupants))
    names = {a.name for a in axes}
    _check_faults(top, vary, axes, faults, config)
    if "occupant" in names and "body_mass" in names:
        raise vary.error("body_mass", "conflicts with occupant: give named occupants or a scaled body mass")
    if "payload_mass" in names and names & {"occupant", "body_mass", "seat_mass"}:
        raise vary.error("payload_mass", "conflicts with occupant / body_mass / seat_mass: a rigid payload "
                         "includes the seat")
    overrides: dict[str, float] = {}
    if top.has("set"):
        section = top.sub("set")
        for name in section.keys():
            if name not in rows:
                raise section.error(name, "is not a parameter of config/params.toml")
            overrides[name] = section.number(name, float(rows[name].min), float(rows[name].max))
            if f"params.{name}" in names:
                raise section.error(name, "is also varied in [vary.params]")
    axes.sort(key=lambda a: a.name)
    if sampling == "grid":
        for axis in axes:
            if not axis.discrete:
                raise vary.error(axis.name, f"{axis.dist!r}: sampling grid takes fixed, grid or list axes")
        if head.has("samples"):
            raise head.error("samples", "not with sampling grid: the drop count is the product of the grids")
        samples = int(np.prod([len(a.points()) for a in axes])) if axes else 1
    else:
        samples = head.integer("samples", 1, MAX_SAMPLES)
    base = head.string("occupant_base", occupants, default="50th-male")
    current = head.quantity("current", "current", 0.0, 6.0) if head.has("current") else None
    if controller == "fixed-current" and current is None:
        raise head.error("current", "missing: controller fixed-current needs a coil current, [0, 6] A")
    return Envelope(str(path), head.string("name"), head.string("description", default=""), scenario, controller,
                    sampling, samples, head.integer("seed", 0, 2 ** 63 - 1), base, tuple(axes), overrides, current,
                    faults)


def _check_faults(top: Section, vary: Section, axes: list[Axis], faults: dict[str, FaultDef],
                  config: Path | None = None) -> None:
    """Every [faults.NAME] a value of the fault axis, every fault axis acting on some fault of the drops, every
    fault_start a drop may draw before the end of the run (analysis.hardware.late_start_reason)."""
    used = next((set(a.points()) for a in axes if a.name == "fault"), set())
    for name in faults:
        if name not in used:
            have = f"[vary] fault's values {sorted(used)}" if used else "no [vary] fault axis"
            raise top.sub("faults").error(name, f"is not a value of the fault axis ({have}): name it there, e.g. "
                                          f'fault = {{ dist = "list", values = ["none", "{name}"] }}')
    for axis in axes:
        if axis.name not in FAULT_AXIS_FIELDS:
            continue
        acted = [f for n, f in faults.items() if n in used and fault_applies(f, axis.name)]
        if not acted:
            kinds = FAULT_AXIS_FIELDS[axis.name][1]
            which = "any fault" if kinds is None else f"{' or '.join(kinds)} faults" + (
                " of signal load_N" if axis.name == "drift_offset" else "")
            raise vary.error(axis.name, f"acts on {which}, and the fault axis has none "
                             f"({sorted(used) or 'no fault axis'}; the faults are [faults.NAME] tables)")
        if axis.name == "fault_start":  # its largest draw: a uniform's or truncated normal's high, a point
            latest = max(axis.points()) if axis.discrete else axis.high
            late = late_start_reason(float(latest), run_end_s(config), plant_file(config))
            if late is not None:
                raise vary.error(axis.name, f"its largest draw ({'its high, the axis limit unless given' if not axis.discrete else 'its largest point'}): {late}")


def check_samples(env: Envelope, samples: int | None) -> Envelope:
    """--samples N for a sampled envelope (refused for a grid, whose count is fixed)."""
    if samples is None:
        return env
    if env.sampling == "grid":
        raise ConfigError(env.file, "envelope.sampling", "grid: the drop count is the grid's product; "
                          "--samples applies to monte-carlo, latin-hypercube and sobol")
    if not 1 <= samples <= MAX_SAMPLES:
        raise ConfigError(env.file, "samples", f"{samples} is outside [1, {MAX_SAMPLES}]")
    return env.with_samples(samples)


def seed_sequence(seed: int, index: int) -> np.random.SeedSequence:
    """The drop's own SeedSequence: the index-th child of SeedSequence(seed).spawn (computed without spawning
    the others, so it depends on (seed, index) only)."""
    return np.random.SeedSequence(seed, spawn_key=(index,))


def quantiles(env: Envelope) -> np.ndarray:
    """(samples, varied axes) points in [0, 1): the design of a random or quasi-random sampling (a grid's points
    are enumerated by drop_inputs instead)."""
    d = len(env.varied)
    n = env.samples
    if d == 0:
        return np.zeros((n, 0))
    if env.sampling == "monte-carlo":
        return np.array([np.random.default_rng(seed_sequence(env.seed, i).spawn(2)[0]).random(d) for i in range(n)])
    from scipy.stats import qmc

    if env.sampling == "latin-hypercube":
        return qmc.LatinHypercube(d=d, seed=np.random.default_rng(env.seed)).random(n)
    import warnings

    sampler = qmc.Sobol(d=d, scramble=True, seed=np.random.default_rng(env.seed))
    with warnings.catch_warnings():  # n not a power of two: balance is slightly off, the points stay valid
        warnings.simplefilter("ignore")
        return sampler.random(n)


def drop_inputs(env: Envelope) -> list[dict[str, Any]]:
    """The inputs of every drop, in drop order: {axis name: value}, fixed axes included."""
    if env.sampling == "grid":
        grids = [a.points() for a in env.axes]
        import itertools

        return [dict(zip([a.name for a in env.axes], combo, strict=True)) for combo in itertools.product(*grids)]
    u = quantiles(env)
    varied = env.varied
    fixed = {a.name: a.value for a in env.axes if a.dist == "fixed"}
    return [dict(fixed, **{a.name: a.at(float(u[i, j])) for j, a in enumerate(varied)}) for i in range(env.samples)]


def noise_seed(env: Envelope, index: int) -> int:
    """The drop's sensor-noise seed (firmware_mode.toml [sensors] seed is in [0, 2^31 - 1])."""
    return int(seed_sequence(env.seed, index).spawn(2)[1].generate_state(1)[0]) & 0x7FFFFFFF


def describe(env: Envelope) -> dict[str, Any]:
    return {"file": env.file, "name": env.name, "description": env.description, "scenario": env.scenario,
            "controller": env.controller, "sampling": env.sampling, "samples": env.samples, "seed": env.seed,
            "occupant_base": env.occupant_base, "axes": {a.name: a.describe() for a in env.axes},
            "set": env.overrides, "current_A": env.current_A,
            "faults": {name: f.describe() for name, f in env.faults.items()}}
