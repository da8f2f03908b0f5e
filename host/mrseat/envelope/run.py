"""`mrseat envelope run`: every drop of an envelope on the one executor (mrseat.batch), then the statistics.

Bit-identical whatever the worker count, chunk size or scheduler: a drop's inputs and noise seed derive from
(seed, drop index) only (numpy SeedSequence; Latin hypercube and Sobol designs from (seed, samples)), every drop
runs on a copy of the same config snapshot, and results are put back in drop order. Definitions:
  p_ais2[region]  share of the simulated drops (failed drops excluded) whose AIS of that region is >= 2
                  (None for a region no drop has, e.g. lumbar with a rigid payload); p_ais4 likewise with >= 4
  p_end_stop      share of the simulated drops that strike the end stop (SPEC §5: end_stop_impact)
  digest          SHA-256 of the per-drop table (drop index, metrics or error) as canonical JSON in drop order
  worst           the drops ranked by highest AIS of any region, then end-stop impact, then pelvis peak g
  by_fault        with a fault axis, per value of it ("none" or a [faults.NAME]): drops, failed, p_end_stop,
                  worst_pelvis_g (the highest pelvis peak), p_ais2_any (AIS >= 2 in any region), p_ais2 per region,
                  fault_share (drops whose firmware latched any fault bit), faults (each bit's share of the drops)
"""
from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable

from ..batch import chunks as cut, default_chunk, executor
from ..physics.scenarios import InputError
from .drop import METRICS, REGIONS, DropSpec, Snapshot, replay_command, run_chunk, snapshot, write_tree
from .faults import NONE as NO_FAULT, FaultDef, for_drop
from .spec import Envelope, describe, drop_inputs, noise_seed

IMPLS = ("c", "python", "native")
WORST = 5


def nominal_device(env: Envelope, config: Path | None) -> tuple[str, dict[str, float]]:
    """The scenario's device and the firmware parameters that pin what the firmware knows of the coil (the
    nominal device's CUR_R_OHM / CUR_VBUS_V) when the plant's coil varies."""
    from ..physics.scenarios import build

    scenario = build(env.scenario, {}, config)
    coil = scenario.system.device.coil
    pins = {}
    names = {a.name for a in env.axes}
    if "coil_resistance" in names:
        pins["CUR_R_OHM"] = coil.resistance_ohm
    if "bus_voltage" in names:
        pins["CUR_VBUS_V"] = coil.bus_voltage_V
    return str(scenario.inputs["device"]), pins


def drop_specs(env: Envelope, impl: str, config: Path | None = None) -> list[DropSpec]:
    if impl == "native":  # refused before any drop runs, not drop by drop
        from .spec import BIAS_KEYS

        biased = sorted(a.name for a in env.axes if a.name in BIAS_KEYS)
        if biased:
            raise InputError("--impl", f"native cannot add the sensor bias of {biased} (it takes per-tick faults, "
                             f"not the Python injector bias needs): use --impl c for {env.file}")
        faulted = [v for v in env.fault_values() if v != NO_FAULT]
        if faulted:
            raise InputError("--impl", f"native cannot run the hardware faults of axis 'fault' ({faulted}: the "
                             f"plant's coil, supply and sensors are modelled in run_loop, not in the native loop): "
                             f"use --impl c for {env.file}")
    device, pins = nominal_device(env, config)
    overrides = dict(pins, **env.overrides)  # the envelope's [set] wins
    return [DropSpec(i, env.scenario, env.controller, impl, device, env.occupant_base, inputs, noise_seed(env, i),
                     overrides, env.current_A, _drop_fault(env, inputs))
            for i, inputs in enumerate(drop_inputs(env))]


def _drop_fault(env: Envelope, inputs: dict[str, Any]) -> FaultDef | None:
    """The drop's hardware fault: its [faults.NAME] with the drop's fault axes applied (None: "none")."""
    name = inputs.get("fault", NO_FAULT)
    return None if name == NO_FAULT else for_drop(env.faults[name], inputs)


def canonical(value: Any) -> Any:
    """Plain JSON values with floats as repr (exact), so the digest is a function of the bits."""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, dict):
        return {k: canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    return value


def digest(results: list[dict[str, Any]]) -> str:
    text = json.dumps([canonical(r) for r in results], sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


class Progress:
    """A progress bar on stderr, only when it is a terminal."""

    def __init__(self, total: int, enabled: bool | None = None):
        self.total, self.done = total, 0
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.started = time.perf_counter()

    def advance(self, n: int) -> None:
        self.done += n
        if self.enabled:
            width = 30
            filled = int(width * self.done / max(self.total, 1))
            rate = self.done / max(time.perf_counter() - self.started, 1e-9) * 60.0
            sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} drops "
                             f"({rate:.0f}/min)")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def execute(specs: list[DropSpec], snap: Snapshot, workers: int = 1, scheduler: str | None = None,
            chunk: int | None = None, on_chunk: Callable[[int], None] | None = None,
            progress: bool | None = None) -> tuple[list[dict[str, Any]], int]:
    """Every drop in chunks on the executor: (results in drop order, the workers that ran them)."""
    with executor(workers=workers, scheduler=scheduler) as batch:
        return execute_on(batch, specs, snap, chunk, on_chunk, progress), batch.workers


def execute_on(batch: Any, specs: list[DropSpec], snap: Snapshot, chunk: int | None = None,
               on_chunk: Callable[[int], None] | None = None, progress: bool | None = None) -> list[dict[str, Any]]:
    """The drops on a started executor (mrseat.batch.Batch), in chunks; results in drop order."""
    bar = Progress(len(specs), progress)
    size = chunk or default_chunk(len(specs), batch.workers)
    pieces = [list(p) for p in cut(specs, size)]
    if batch.client is None:
        out = []
        for piece in pieces:
            out.append(run_chunk(piece, snap))
            bar.advance(len(piece))
            if on_chunk:
                on_chunk(len(out))
    else:  # the executor's client: futures, so the bar moves as chunks finish
        from dask.distributed import as_completed

        shared = batch.client.scatter(snap, broadcast=True, hash=False)
        futures = batch.client.map(run_chunk, pieces, [shared] * len(pieces), pure=False)
        sizes = {f.key: len(p) for f, p in zip(futures, pieces, strict=True)}
        for done, future in enumerate(as_completed(futures), 1):
            bar.advance(sizes[future.key])
            if on_chunk:
                on_chunk(done)
        out = batch.client.gather(futures)
    bar.close()
    return [r for piece in out for r in piece]


def _share(values: list[bool]) -> float | None:
    return float(sum(values)) / len(values) if values else None


def statistics(results: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r["metrics"] for r in results if "metrics" in r]
    out: dict[str, Any] = {}
    for level in (2, 4):
        out[f"p_ais{level}"] = {region: _share([m[f"ais_{region}"] >= level for m in ok
                                                if m[f"ais_{region}"] is not None]) for region in REGIONS}
    out["p_end_stop"] = _share([bool(m["end_stop_impact"]) for m in ok])
    return out


def by_fault(env: Envelope, specs: list[DropSpec], results: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The statistics per value of the fault axis, in the axis' order (None without a fault axis)."""
    from ..control.core import FAULT_BITS

    values = env.fault_values()
    if not values:
        return None
    out: dict[str, Any] = {}
    for value in values:
        group = [r for s, r in zip(specs, results, strict=True) if s.inputs.get("fault") == value]
        ok = [r["metrics"] for r in group if "metrics" in r]
        stats = statistics(group)
        any2 = [max((m[f"ais_{r}"] for r in REGIONS if m[f"ais_{r}"] is not None), default=0) >= 2 for m in ok]
        codes = [int(m["fault_codes"]) for m in ok]
        out[value] = {"kind": env.faults[value].kind if value in env.faults else None, "drops": len(group),
                      "failed": len(group) - len(ok), "p_end_stop": stats["p_end_stop"],
                      "worst_pelvis_g": max((float(m["pelvis_peak_g"]) for m in ok), default=None),
                      "p_ais2_any": _share(any2), "p_ais2": stats["p_ais2"],
                      "fault_share": _share([c != 0 for c in codes]),
                      "faults": {name: _share([bool(c & bit) for c in codes]) for name, bit in FAULT_BITS.items()
                                 if any(c & bit for c in codes)}}
    return out


def severity(metrics: dict[str, Any]) -> tuple:
    ais = max((v for v in (metrics[f"ais_{r}"] for r in REGIONS) if v is not None), default=0)
    return (ais, bool(metrics["end_stop_impact"]), float(metrics["pelvis_peak_g"]))


def run(env: Envelope, out_dir: Path, impl: str = "c", workers: int = 1, scheduler: str | None = None,
        config: Path | None = None, chunk: int | None = None, on_chunk: Callable[[int], None] | None = None,
        progress: bool | None = None, report: bool = True) -> dict[str, Any]:
    """Run the envelope, write out_dir/{results.json, drops.csv, report.md, plots, replay/}; the summary."""
    specs = drop_specs(env, impl, config)
    snap = snapshot(config)
    started = time.perf_counter()
    results, used = execute(specs, snap, workers, scheduler, chunk, on_chunk, progress)
    wall_s = time.perf_counter() - started
    failed = [{"index": r["index"], "inputs": specs[r["index"]].inputs, "error": r["error"]}
              for r in results if "error" in r]
    ranked = sorted((r for r in results if "metrics" in r), key=lambda r: (severity(r["metrics"]), -r["index"]),
                    reverse=True)[:WORST]
    out_dir.mkdir(parents=True, exist_ok=True)
    worst = []
    for r in ranked:
        spec = specs[r["index"]]
        tree = out_dir / "replay" / f"drop-{spec.index:06d}"
        write_tree(spec, snap, tree)
        command, exact, missing = replay_command(spec, str(tree))
        entry = {"index": spec.index, "inputs": spec.inputs, "metrics": r["metrics"], "replay": command,
                 "replay_exact": exact, "replay_missing": missing}
        if spec.fault is not None:  # what the replay omits, in the campaign's keys (config/scenarios/faults.toml)
            entry["fault"] = dict(spec.fault.describe(), name=spec.fault.name,
                                  campaign_table=spec.fault.campaign_table())
        worst.append(entry)
    summary = {"envelope": describe(env), "impl": impl, "drops": len(specs), "failed": len(failed),
               "failures": failed, "digest": digest(results), **statistics(results), "worst": worst,
               "wall_s": wall_s, "drops_per_min": len(specs) / max(wall_s, 1e-9) * 60.0, "workers": used,
               "scheduler": scheduler, "config_digest": snap.digest,
               "definitions": (__doc__ or "").split("Definitions:\n", 1)[-1].rstrip()}
    grouped = by_fault(env, specs, results)
    if grouped is not None:
        summary["by_fault"] = grouped
    from ..results import to_json

    (out_dir / "results.json").write_text(to_json(summary) + "\n")
    write_table(out_dir / "drops.csv", specs, results)
    if report:
        from .report import write_report

        write_report(out_dir, summary, specs, results)
    return summary


def write_table(path: Path, specs: list[DropSpec], results: list[dict[str, Any]]) -> Path:
    """The per-drop table as CSV: index, the inputs, the metrics, the error (empty for a simulated drop)."""
    import csv

    inputs = sorted({k for s in specs for k in s.inputs})
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["index", *inputs, "noise_seed", *METRICS, "error"])
        for spec, result in zip(specs, results, strict=True):
            metrics = result.get("metrics", {})
            writer.writerow([spec.index, *(_cell(spec.inputs.get(k)) for k in inputs), spec.noise_seed,
                             *(_cell(metrics.get(k)) for k in METRICS), result.get("error", "")])
    return path


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)

