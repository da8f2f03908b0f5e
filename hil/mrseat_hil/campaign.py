"""Campaigns (config/scenarios/*.toml): a matrix of drop and sled tests run over CAN, with a record,
a CSV trace, a .blf CAN log and a plot per run, and results.json plus a report for the campaign.

A campaign file:
  [campaign]   name, description, scenario (sink-rate | drop-tower | sled | far-27-562)
  [defaults]   inputs every run starts from (the `mrseat sim` inputs: payload_mass = "240 lb", ...,
               controller, current, set = {PARAM = value}, max_after_impact)
  [matrix]     lists whose product makes runs (optional)
  [[runs]]     single runs (optional): name, inputs, fault = {...}, expect = {...}
  [expect]     the expected outcome of every run unless a run has its own
  [[checks]]   campaign checks shown in the report (range of a metric over some runs; a comparison)
"""
from __future__ import annotations

import itertools
import json
import math
import multiprocessing
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

import can
import numpy as np

from mrseat.analysis.firmware import SCHEMES, FirmwareTrace, impact_tick, prepare, record as firmware_record, run_loop
from mrseat.canmsg import check_bus_load, load_schedule
from mrseat.config import Section, load
from mrseat.paramschema import load_params
from mrseat.physics.absorber import ABSORBER_MODELS, device_names
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.occupant import occupant_names
from mrseat.physics.scenarios import ACCEPTS, COMMON, LIMITS, InputError, build
from mrseat.results import plain, plot_run, to_json, write_csv

from .bus import open_bus, parse_bus_url, with_free_ports
from .faults import (
    FAULT_BITS,
    WIRE_KINDS,
    Expectation,
    Fault,
    Wire,
    first_fault_after_start_s,
    hardware_fault,
    judge,
    sensor_injector,
    window_of,
)
from .link import PlantLink, StatusTap, hold_ticks_for
from .nodes import IMPLS, InProcessNode, ProcessNode, ResettingNode, bus_arg_for_process, make_node, restart_from_store
from .qemu import DEFAULT_CPU as DEFAULT_QEMU_CPU, check_cpu as check_qemu_cpu
from .qemu_gdb import DEFAULT_LINK as DEFAULT_QEMU_LINK, check_link as check_qemu_link

if TYPE_CHECKING:
    from .qemu import QemuNode  # imported when used: QEMU is optional

DIMENSIONS = {"v0": "velocity", "stroke": "length", "seat_mass": "mass", "payload_mass": "mass",
              "drop_height": "length", "pulse_g": "dimensionless", "pulse_dv": "velocity", "limit_load": "force"}
STRINGS = ("occupant", "device", "absorber_model")
RUN_KEYS = ("name", "controller", "current", "set", "max_after_impact", "fault", "expect", "vehicle")
CAMPAIGN_SCENARIOS = tuple(ACCEPTS)
RECORD_KEYS = ("name", "scheme", "impl", "bus", "frames_sent", "frames_lost", "frames_corrupt", "fault_codes")
HOLD_S = 0.005  # the plant's H-bridge holds a lost command this long, then coasts


@dataclass(frozen=True)
class RunSpec:
    name: str
    scenario: str
    inputs: dict[str, Any]  # scenario overrides, SI
    shown: dict[str, Any]  # the inputs as written in the file (for the report)
    controller: str
    current_A: float | None = None
    overrides: dict[str, float] = field(default_factory=dict)
    max_after_impact_s: float | None = None
    fault: Fault | None = None
    expect: Expectation | None = None
    vehicle: bool | None = None  # VEHICLE messages with the true sink rate (None: the scenario's default)


@dataclass(frozen=True)
class Campaign:
    file: str
    name: str
    description: str
    scenario: str
    runs: tuple[RunSpec, ...]
    checks: tuple[dict[str, Any], ...]


def _label(value: Any) -> str:
    return str(value).replace(" ", "").replace("/", "_")


def _run_spec(table: Section, scenario: str, campaign_expect: Expectation | None, name: str | None,
              config: Path | None = None) -> RunSpec:
    """One run of a campaign file, every value checked here against the range `mrseat sim` and the firmware's
    params.toml allow, so a bad value is refused at load naming the file and key, not half-way through a campaign."""
    allowed = set(ACCEPTS[scenario]) | COMMON | set(RUN_KEYS)
    table.check_keys(sorted(allowed))
    inputs: dict[str, Any] = {}
    shown: dict[str, Any] = {}
    names = {"occupant": occupant_names(config), "device": device_names(config), "absorber_model": ABSORBER_MODELS}
    for key in table.keys():
        if key in DIMENSIONS:
            inputs[key] = table.quantity(key, DIMENSIONS[key], *LIMITS[key], lo_open=True)
            shown[key] = table.raw(key)
        elif key in STRINGS:
            inputs[key] = shown[key] = table.string(key, names[key])
    controller = table.string("controller", sorted(SCHEMES))
    shown["controller"] = controller
    current = table.quantity("current", "current", 0.0, 20.0) if table.has("current") else None
    overrides: dict[str, float] = {}
    if table.has("set"):
        sets = table.sub("set")
        ranges = {p.name: (float(p.min), float(p.max)) for p in load_params(config)}
        for key in sets.keys():
            if key.upper() not in ranges:
                raise sets.error(key, f"not a parameter of config/params.toml; parameters: {sorted(ranges)}")
            overrides[key.upper()] = sets.number(key, *ranges[key.upper()])
    max_after = table.quantity("max_after_impact", "time", 0.01, 5.0) if table.has("max_after_impact") else None
    fault = Fault.from_section(table.sub("fault")) if table.has("fault") else None
    expect = Expectation.from_section(table.sub("expect")) if table.has("expect") else campaign_expect
    run_name = table.string("name") if table.has("name") else name
    vehicle = table.boolean("vehicle") if table.has("vehicle") else None
    return RunSpec(run_name or "run", scenario, inputs, shown, controller, current, overrides, max_after, fault, expect,
                   vehicle)


def load_campaign(path: str | Path, config: Path | None = None) -> Campaign:
    top = load(path)
    top.check_keys(["campaign", "defaults", "matrix", "runs", "expect", "checks"])
    head = top.sub("campaign")
    head.check_keys(["name", "description", "scenario"])
    scenario = head.string("scenario", CAMPAIGN_SCENARIOS)
    defaults = top.raw("defaults", {})
    if not isinstance(defaults, dict):
        raise top.error("defaults", "expected a table")
    expect = Expectation.from_section(top.sub("expect")) if top.has("expect") else None
    runs: list[RunSpec] = []
    if top.has("matrix"):
        matrix = top.sub("matrix")
        keys = list(matrix.keys())
        for key in keys:
            values = matrix.raw(key)
            if not isinstance(values, list) or not values:
                raise matrix.error(key, "expected a non-empty list of values")
        for combo in itertools.product(*(matrix.raw(k) for k in keys)):
            data = {**defaults, **dict(zip(keys, combo, strict=True))}
            name = "-".join(_label(v) for v in combo)
            runs.append(_run_spec(Section(data, top.file, f"matrix[{name}]"), scenario, expect, name, config))
    if top.has("runs"):
        for i, table in enumerate(top.subs("runs")):
            data = {**defaults, **table.data}
            runs.append(_run_spec(Section(data, top.file, table.prefix), scenario, expect, f"run{i}", config))
    if not runs:
        raise top.error("matrix", "a campaign needs a [matrix] or [[runs]]")
    names = [r.name for r in runs]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise top.error("runs", f"run names must be unique: {duplicates}")
    checks = tuple(_check(c) for c in top.subs("checks")) if top.has("checks") else ()
    return Campaign(str(path), head.string("name"), head.string("description", default=""), scenario, tuple(runs),
                    checks)


def _check(section: Section) -> dict[str, Any]:
    section.check_keys(["description", "kind", "schemes", "metric", "min", "max", "where", "scheme", "than",
                        "ratio_max", "end_stop_impact"])
    kind = section.string("kind", ("range", "compare"))
    check: dict[str, Any] = {
        "description": section.string("description"), "kind": kind,
        "metric": section.string("metric", ("stroke_in", "stroke_fraction", "peak_stroking_load_N",
                                            "pelvis_peak_g", "lumbar_peak_N"))}
    if kind == "range":
        check.update(schemes=section.raw("schemes"), min=section.number("min"), max=section.number("max"),
                     end_stop_impact=section.boolean("end_stop_impact", default=False))
    else:
        check.update(scheme=section.string("scheme"), than=section.string("than"),
                     ratio_max=section.number("ratio_max", 0.0, 10.0), where=section.raw("where", {}))
    return check


# ---------------------------------------------------------------- one run

def run_one(spec: RunSpec, impl: str, bus_url: str, out_dir: Path | None, config: Path | None = None,
            write_files: bool = True, qemu_link: str = DEFAULT_QEMU_LINK,
            qemu_cpu: str | int = DEFAULT_QEMU_CPU) -> dict[str, Any]:
    """One run over CAN: plant node + controller node in lockstep. Returns the result record."""
    return run_traced(spec, impl, bus_url, out_dir, config, write_files, qemu_link, qemu_cpu)[0]


def run_traced(spec: RunSpec, impl: str, bus_url: str, out_dir: Path | None, config: Path | None = None,
               write_files: bool = True, qemu_link: str = DEFAULT_QEMU_LINK,
               qemu_cpu: str | int = DEFAULT_QEMU_CPU) -> tuple[dict[str, Any], FirmwareTrace]:
    """run_one, with the run's trace (plant signals, ticks) beside its record. qemu_link (--impl qemu): how the
    plant reaches the image, "gdb" (the gdbstub mailbox, qemu_gdb.py) or "slcan" (SLCAN on its USART1);
    qemu_cpu: the one CPU of the run's plant and QEMU, "auto", "none" or N (qemu.LockstepCpu)."""
    if impl not in IMPLS:
        raise InputError("--impl", f"{impl!r} is not one of {list(IMPLS)}")
    settings = load_step_settings(config)
    scenario = build(spec.scenario, spec.inputs, config)
    vehicle = (scenario.v0_m_s, None) if spec.vehicle else None
    fw, params, lut = prepare(scenario, spec.controller, settings, spec.current_A, spec.overrides, config, vehicle)
    tick_s = 1.0 / float(params.ctl_rate_hz)
    schedule = load_schedule(config)
    check_bus_load(schedule, float(params.ctl_rate_hz), config)
    run_dir = (out_dir / spec.name) if out_dir is not None else None
    if run_dir is not None:
        run_dir.mkdir(parents=True, exist_ok=True)
    window = window_of(spec.fault, impact_tick(fw, tick_s), tick_s) if spec.fault else None
    wire = Wire(spec.fault if spec.fault and spec.fault.kind in WIRE_KINDS else None, window, tick_s,
                bitrate_bps=schedule.bitrate_bps)
    hardware = hardware_fault(spec.fault, window, tick_s)
    log = can.BLFWriter(str(run_dir / "can.blf")) if (run_dir is not None and write_files) else None
    node: InProcessNode | None = None
    tap: StatusTap | None = None
    link: PlantLink | None = None
    process: ProcessNode | QemuNode | None = None
    run_bus = bus_url  # the image under QEMU: its own SLCAN port
    parsed = parse_bus_url(bus_url)
    resetting = spec.fault is not None and spec.fault.kind == "controller-reset"
    if resetting and impl not in ("c", "python"):
        raise InputError("--impl", "a controller-reset run restarts the in-process node from its store: --impl c or "
                         "python (the image's own reset is measured under QEMU: tests/hil/test_reset.py)")
    try:
        if impl == "c-process":
            plant_url, node_arg = bus_arg_for_process(bus_url)
            plant_bus = open_bus(plant_url, role="plant")
            process = ProcessNode(node_arg, params, lut, (run_dir or Path("/tmp")) / "node", schedule.process_timeout_s)
            pump = None
        elif impl == "qemu":
            from .qemu_gdb import start_qemu

            process, plant_bus = start_qemu(params, lut, (run_dir or Path(tempfile.mkdtemp())) / "qemu",
                                            schedule.process_timeout_s, qemu_link,
                                            schedule.process_command_timeout_s, qemu_cpu)
            run_bus = process.url
            pump = None
        else:
            url = f"virtual:mrseat-{uuid.uuid4().hex[:12]}" if parsed.scheme == "virtual" else with_free_ports(bus_url)
            plant_bus = open_bus(url, role="plant")
            tap = StatusTap(open_bus(url, role="firmware"), config)
            wait_s = 0.0 if parsed.scheme == "virtual" else schedule.command_timeout_s
            if resetting and window is not None:
                node = ResettingNode(make_node(impl, params, lut, config), tap,  # type: ignore[arg-type]
                                     wait_s, window.first_tick, int(window.end_tick - window.first_tick),
                                     restart_from_store(impl, params, lut, config))
            else:
                node = InProcessNode(make_node(impl, params, lut, config), tap,  # type: ignore[arg-type]  # a bus proxy
                                     wait_s=wait_s)
            pump = node.service
        timeout = schedule.command_timeout_s if pump is not None else schedule.process_command_timeout_s
        # under QEMU the BLF log is written at the end of the run, not inside each tick (the same file:
        # tests/hil/test_qemu_lean.py); the in-process nodes keep writing as they go, so a crash keeps the log
        link = PlantLink(plant_bus, tick_s, timeout, pump, wire, log, hold_ticks_for(HOLD_S, tick_s), config,
                         defer_log=impl == "qemu")
        started = time.perf_counter()
        trace = run_loop(fw, link, settings, tick_s, spec.max_after_impact_s, sensor_injector(spec.fault, window),
                         config, hardware)
        wall = time.perf_counter() - started
        if impl == "qemu":
            from .qemu_gdb import link_record

            qemu_link_info = link_record(process, plant_bus)  # type: ignore[arg-type]  # before QEMU stops
    finally:
        try:
            if log is not None:
                try:
                    if link is not None:
                        link.flush_log()  # what the run sent and received, also when it broke off
                finally:
                    log.stop()
        finally:
            node_stats = process.stop() if process is not None else (node.stats() if node is not None else {})
            if node is not None:
                node.close()
            if "plant_bus" in locals():
                plant_bus.shutdown()
    assert link is not None  # made before the run, which got here
    rec = firmware_record(fw, trace, settings, impl)
    stats = link.stats
    n_ticks = len(trace.tick_t_s)
    lost_on_wire = wire.counts["dropped"] + wire.counts["lost_arbitration"] + wire.counts["bus_off_dropped"]
    rec.update({"name": spec.name, "bus": run_bus, "frames_sent": stats.frames_sent,
                "frames_lost": stats.frames_lost + lost_on_wire, "frames_corrupt": stats.frames_corrupt,
                "frames_received": stats.frames_received, "commands_held": stats.commands_held,
                "wire": dict(wire.counts), "controller_node": node_stats, "ticks": n_ticks,
                "wall_s": wall, "ticks_per_s": n_ticks / wall if wall > 0 else None,
                **({"qemu_link": qemu_link_info} if impl == "qemu" else {}),
                "real_time_factor": n_ticks * tick_s / wall if wall > 0 else None,
                "inputs_as_written": spec.shown})
    rec["frames_corrupt"] += int(node_stats.get("rx_crc_errors", 0)) if isinstance(node_stats, dict) else 0
    if spec.fault is not None:
        rec["fault"] = {"kind": spec.fault.kind, "description": spec.fault.describe()}
    if trace.hardware is not None:
        rec["hardware"] = trace.hardware
        if spec.fault is not None and spec.fault.kind == "sensor-drift":
            rec["sensor_error"] = dict(trace.hardware["sensor_error"])  # the reading against the truth, largest
    # the fault bits per tick as the controller reported them (an in-process node: read at its transmitter, one
    # step per tick), else as the plant received them in STATUS (they differ when a fault keeps STATUS off the bus)
    tick_faults = trace.ticks["faults"]
    if tap is not None and len(tap.faults_per_step) == n_ticks:
        tick_faults = np.array(tap.faults_per_step, dtype=np.int64)
        rec["fault_codes"] = int(np.bitwise_or.reduce(tick_faults)) | int(rec["fault_codes"])
    expect = spec.expect
    if expect is not None and tap is None and window is not None and wire.counts["answers_lost_arbitration"]:
        # a node in another process: the bench sees its faults in STATUS only, which a babbling node keeps off
        # the bus for its whole window; the bound grows by that window
        blocked_s = (min(window.end_tick, n_ticks) - window.first_tick) * tick_s
        expect = replace(expect, within_s=expect.within_s + blocked_s)
        rec["within_extended_by_s"] = blocked_s
    if expect is not None:
        met, outcome = judge(expect, rec, tick_faults, window, tick_s, trace.ticks["duty"])
        if window is not None and tick_faults is not trace.ticks["faults"]:
            wanted = 0
            for name in expect.faults:
                wanted |= FAULT_BITS[name]
            outcome["bench_saw_first_fault_after_start_s"] = first_fault_after_start_s(  # through STATUS on the bus
                trace.ticks["faults"], wanted, window, tick_s)
        rec["expected_outcome"] = expect.describe()
        rec["expectation"] = {"faults": list(expect.faults), "final_mode": expect.final_mode,
                              "within_s": expect.within_s if math.isfinite(expect.within_s) else None,
                              "driver_off": expect.driver_off, "fallback": expect.fallback,
                              "occupant": expect.occupant}
        rec["expected_outcome_met"] = met
        rec["outcome"] = outcome
    if run_dir is not None and write_files:
        _write_run_files(run_dir, spec, fw, params, lut, trace, rec)
    return rec, trace


def _write_run_files(run_dir: Path, spec: RunSpec, fw, params, lut, trace, rec: dict[str, Any]) -> None:
    t_s, signals = trace.t_s, trace.signals
    write_csv(run_dir / "trace.csv", t_s, signals)
    _write_ticks_csv(run_dir / "ticks.csv", trace)
    shown = t_s >= -0.02
    plot_run(run_dir / "plot.png", t_s[shown], {k: v[shown] for k, v in signals.items()}, rec,
             title=f"{spec.name}: {rec['scheme']}, impl {rec['impl']}, {rec['bus']}")
    setup = {"params": {k.upper(): v for k, v in params.as_dict().items()},
             "lut": {"n_v": lut.n_v, "n_m": lut.n_m, "v0_min_m_s": lut.v0_min_m_s, "v0_step_m_s": lut.v0_step_m_s,
                     "mass_min_kg": lut.mass_min_kg, "mass_step_kg": lut.mass_step_kg,
                     "current_A": np.asarray(lut.current_A).tolist(), "crc": lut.crc}}
    (run_dir / "can.setup.json").write_text(json.dumps(plain(setup), indent=1))
    (run_dir / "record.json").write_text(to_json(rec))


def _write_ticks_csv(path: Path, trace) -> None:
    """One row a tick: what the plant sent, what the controller commanded, then the plant's side (the bus voltage
    it sent, the duty its coil saw)."""
    columns = {**trace.ticks, **{k: v for k, v in trace.plant_ticks.items() if k not in trace.ticks}}
    keys = list(columns)
    rows = np.column_stack([trace.tick_t_s] + [columns[k] for k in keys])
    np.savetxt(path, rows, delimiter=",", header=",".join(["t_s", *keys]), comments="", fmt="%.9g")


# ---------------------------------------------------------------- the campaign

def _worker(job: tuple[RunSpec, str, str, str | None, str | None, str, str | int]) -> dict[str, Any]:
    spec, impl, bus, out, config, qemu_link, qemu_cpu = job
    try:
        return plain(run_one(spec, impl, bus, Path(out) if out else None, Path(config) if config else None,
                             qemu_link=qemu_link, qemu_cpu=qemu_cpu))
    except Exception as exc:  # one broken run is reported, the campaign goes on
        return {"name": spec.name, "scheme": spec.controller, "impl": impl, "bus": bus,
                "error": f"{type(exc).__name__}: {exc}"}


class Progress:
    """A progress bar on stderr (one line per run when stderr is not a terminal). stream: where to write; None
    (default): sys.stderr as it is at each write, not the one of when this module was imported (pytest's capture
    replaces and closes it; a default bound at import wrote to a closed file later)."""

    def __init__(self, total: int, stream=None):
        self.total, self.done, self._stream, self.started = total, 0, stream, time.perf_counter()

    @property
    def stream(self):
        return self._stream if self._stream is not None else sys.stderr

    @property
    def tty(self) -> bool:
        return bool(getattr(self.stream, "isatty", lambda: False)())

    def update(self, name: str) -> None:
        self.done += 1
        width = 30
        filled = int(width * self.done / self.total)
        line = (f"[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
                f"{time.perf_counter() - self.started:6.1f} s  {name}")
        if self.tty:
            self.stream.write("\r" + line.ljust(100))
            if self.done == self.total:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def run_campaign(path: str | Path, impl: str = "c", bus: str = "virtual", out: Path | None = None,
                 workers: int = 1, config: Path | None = None, progress: bool = True,
                 qemu_link: str | None = None, qemu_cpu: str | int | None = None) -> dict[str, Any]:
    """qemu_link: with --impl qemu, "gdb" (default) or "slcan" (qemu_gdb.LINKS); None: the default.
    qemu_cpu: with --impl qemu, "auto" (default: each run on a CPU no other lockstep run holds, so --workers 2
    puts the two on two cores), "none" or a CPU number (qemu.LockstepCpu)."""
    campaign = load_campaign(path, config)
    parse_bus_url(bus)
    if impl not in IMPLS:
        raise InputError("--impl", f"{impl!r} is not one of {list(IMPLS)}")
    if qemu_link is not None and impl != "qemu":
        raise InputError("--qemu-link", f"chooses how the plant reaches the image under QEMU: only with --impl qemu, "
                         f"not {impl!r}")
    qemu_link = check_qemu_link(qemu_link if qemu_link is not None else DEFAULT_QEMU_LINK)
    if qemu_cpu is not None and impl != "qemu":
        raise InputError("--qemu-cpu", f"pins the plant and QEMU to one CPU: only with --impl qemu, not {impl!r}")
    qemu_cpu = check_qemu_cpu(qemu_cpu)
    if parse_bus_url(bus).scheme == "udp" and workers > 1 and parse_bus_url(bus).port != 0:
        raise InputError("--workers", "a fixed udp:// port serves one run at a time; use udp://127.0.0.1:0 "
                         "(free ports per run) or --workers 1")
    if impl == "qemu" and bus != "virtual":
        raise InputError("--bus", "--impl qemu brings its own bus (SLCAN on the image's USART1 over TCP); leave --bus")
    if parse_bus_url(bus).scheme == "virtual" and impl == "c-process":
        raise InputError("--bus", "--impl c-process runs in another process: the in-process virtual bus cannot "
                         "reach it; use --bus udp://127.0.0.1:0 (or socketcan://vcan0)")
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    out = Path(out) if out is not None else Path("results") / f"{campaign.name}-{stamp}"
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(spec, impl, bus, str(out), str(config) if config else None, qemu_link, qemu_cpu)
            for spec in campaign.runs]
    bar = Progress(len(jobs)) if progress else None
    started = time.perf_counter()
    records: dict[str, dict[str, Any]] = {}
    if workers > 1 and len(jobs) > 1:
        with multiprocessing.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            for rec in pool.imap_unordered(_worker, jobs):
                records[rec["name"]] = rec
                if bar:
                    bar.update(rec["name"])
    else:
        for job in jobs:
            rec = _worker(job)
            records[rec["name"]] = rec
            if bar:
                bar.update(rec["name"])
    wall = time.perf_counter() - started
    runs = [records[spec.name] for spec in campaign.runs]
    compare_with_baseline(campaign, runs)
    checks = [evaluate_check(c, campaign, runs) for c in campaign.checks]
    from mrseat.machine import machine

    from .report import write_report

    head = {"name": campaign.name, "description": campaign.description, "file": campaign.file,
            "scenario": campaign.scenario, "impl": impl, "bus": bus, "workers": workers, "wall_s": wall,
            **({"qemu_link": qemu_link, "qemu_cpu": qemu_cpu} if impl == "qemu" else {}),
            "date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "machine": machine(),
            "runs": len(runs), "errors": sum(1 for r in runs if "error" in r),
            "expected_outcomes_met": sum(1 for r in runs if r.get("expected_outcome_met") is True),
            "expected_outcomes": sum(1 for r in runs if "expected_outcome_met" in r),
            "checks": checks, "checks_passed": all(c["passed"] for c in checks)}
    results = {"campaign": head, "runs": runs}
    (out / "results.json").write_text(to_json(results))
    head["report"] = str(write_report(out, results))
    (out / "results.json").write_text(to_json(results))
    return results


CONSEQUENCE_KEYS = ("stroke_m", "peak_stroking_load_N", "lumbar_peak_N", "pelvis_peak_g")


def baseline_of(campaign: Campaign, runs: list[dict[str, Any]], scheme: str) -> dict[str, Any] | None:
    """The fault-free run a faulty run of `scheme` is compared with: the one named "baseline" when it has that
    scheme, else the first run without a fault of that scheme."""
    specs = {s.name: s for s in campaign.runs}
    clean = [r for r in runs if "error" not in r and specs[r["name"]].fault is None and r["scheme"] == scheme]
    named = [r for r in clean if r["name"] == "baseline"]
    chosen = named or clean
    return chosen[0] if chosen else None


def compare_with_baseline(campaign: Campaign, runs: list[dict[str, Any]]) -> None:
    """Each faulty run's consequence against the fault-free run of its scheme (rec["against_baseline"]: the
    baseline's name, its values and the differences, faulty minus baseline)."""
    specs = {s.name: s for s in campaign.runs}
    for rec in runs:
        if "error" in rec or specs[rec["name"]].fault is None:
            continue
        base = baseline_of(campaign, runs, rec["scheme"])
        if base is None:
            continue
        values = {k: base.get(k) for k in CONSEQUENCE_KEYS}
        delta = {k: (rec[k] - base[k]) if rec.get(k) is not None and base.get(k) is not None else None
                 for k in CONSEQUENCE_KEYS}
        rec["against_baseline"] = {"baseline": base["name"], "baseline_values": values, "difference": delta,
                                   "baseline_end_stop_impact": base["end_stop_impact"]}


def _stroke_in(rec: dict[str, Any]) -> float:
    return rec["stroke_m"] / 0.0254


def evaluate_check(check: dict[str, Any], campaign: Campaign, runs: list[dict[str, Any]]) -> dict[str, Any]:
    def metric(rec):
        return _stroke_in(rec) if check["metric"] == "stroke_in" else rec[check["metric"]]

    good = [r for r in runs if "error" not in r]
    result = dict(check)
    if check["kind"] == "range":
        chosen = [r for r in good if r["scheme"] in check["schemes"]]
        values = {r["name"]: metric(r) for r in chosen}
        failing = [n for n, v in values.items() if not check["min"] <= v <= check["max"]]
        if not check["end_stop_impact"]:
            failing += [r["name"] for r in chosen if r["end_stop_impact"]]
        result.update(values=values, failing=sorted(set(failing)), passed=bool(chosen) and not failing)
        return result
    specs = {s.name: s for s in campaign.runs}

    def matches(rec):
        shown = specs[rec["name"]].shown
        return all(str(shown.get(k)) == str(v) for k, v in check["where"].items())

    a = [r for r in good if r["scheme"] == check["scheme"] and matches(r)]
    b = [r for r in good if r["scheme"] == check["than"] and matches(r)]
    if not a or not b:
        result.update(passed=False, failing=["no runs match"], values={})
        return result
    ratio = max(metric(r) for r in a) / min(metric(r) for r in b)
    result.update(values={r["name"]: metric(r) for r in a + b}, ratio=ratio, passed=ratio <= check["ratio_max"],
                  failing=[] if ratio <= check["ratio_max"] else [f"ratio {ratio:.2f}"])
    return result


def campaign_ok(results: dict[str, Any]) -> bool:
    head = results["campaign"]
    return head["errors"] == 0 and head["checks_passed"] and head["expected_outcomes_met"] == head["expected_outcomes"]

