"""Injected hardware faults as envelope axes (issue 16 with issue 18's plant-side faults, analysis/hardware.py).

    [faults.coil-open]                # a named fault: its kind and the keys of config/scenarios/faults.toml
    kind = "coil-open"                # coil-open | coil-short | supply-sag | sensor-drift
    start = "10 ms"                   # from the impact (may be negative: before it); default 0
    [faults.sag]
    kind = "supply-sag"
    to = 0.4                          # share of the nominal bus voltage; ramp = "5 ms"
    [faults.drift]
    kind = "sensor-drift"
    signal = "load_N"                 # load_N (offset share of reference, and/or scale) or stroke_m (scale)
    offset = 0.03
    reference = "60 kN"

    [vary]
    fault = { dist = "list", values = ["none", "coil-open", "sag", "drift"] }  # or fault = "sag" (fixed)
    fault_start = { dist = "uniform", low = "0 ms", high = "20 ms" }           # every fault's onset
    sag_to = { dist = "uniform", low = 0.1, high = 1.0 }                       # the supply-sag faults' `to`

A fault acts on the control ticks [impact + round(start / tick), + round(duration / tick)), as the campaign's
window_of puts it (hil/mrseat_hil/faults.py), so a drop's fault is the campaign's fault of the same keys. The bus,
sensor and controller faults of the campaign live on the SIL bench (mrseat_hil), not here. A table is checked
by analysis.hardware.fault_from_table, the validator `mrseat sim --fault` uses too, so a worst drop's fault
replays with `mrseat sim ... --fault '{ kind = ... }'` (FaultDef.campaign_table: the drop's own values).
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from ..analysis.hardware import FaultDef, fault_from_table
from ..config import Section

__all__ = ["AXIS_FIELDS", "NONE", "FaultDef", "applies", "for_drop", "load_fault"]

NONE = "none"  # the fault axis' value for a drop without a fault
# the continuous fault axes of [vary]: the FaultDef field each sets and the kinds it applies to (None: all);
# their dimensions and limits are spec.AXES' (the ranges of faults.toml's keys)
AXIS_FIELDS: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "fault_start": ("start_s", None),
    "fault_duration": ("duration_s", None),
    "short_resistance": ("r_short_ohm", ("coil-short",)),
    "sag_to": ("to", ("supply-sag",)),
    "sag_ramp": ("ramp_s", ("supply-sag",)),
    "drift_offset": ("offset", ("sensor-drift",)),  # a load-cell zero offset: a share of the table's reference
    "drift_scale": ("scale", ("sensor-drift",)),
}
# the axes that may give a key a [faults.NAME] table otherwise needs (fault_from_table's `supplied`)
SUPPLYING_AXES = {"sag_to": "to", "drift_offset": "offset", "drift_scale": "scale"}
HINTS = {"to": " (or a sag_to axis in [vary])", "scale": " (or a drift_scale / drift_offset axis)"}


def applies(fault: FaultDef, axis: str) -> bool:
    """Whether the fault axis `axis` changes this fault."""
    kinds = AXIS_FIELDS[axis][1]
    if kinds is not None and fault.kind not in kinds:
        return False
    return not (axis == "drift_offset" and fault.signal != "load_N")


def for_drop(fault: FaultDef, inputs: dict[str, Any]) -> FaultDef:
    """The fault with the drop's fault axes applied (the axes of other kinds leave it as it is)."""
    changes: dict[str, Any] = {AXIS_FIELDS[a][0]: float(v) for a, v in inputs.items()
                               if a in AXIS_FIELDS and applies(fault, a)}
    return replace(fault, **changes) if changes else fault


def load_fault(section: Section, name: str, axes: set[str], config: Path | None = None) -> FaultDef:
    """One [faults.NAME] table, checked (the ranges of faults.toml, a start before the end of the run config's
    plant.toml allows); `axes`: the fault axes [vary] gives, which may supply a key the table leaves out (sag_to
    for `to`, drift_offset / drift_scale for the drift)."""
    if name == NONE:
        raise section.error(name, f"{NONE!r} is the fault axis' value for no fault: name the fault otherwise")
    supplied = {key for axis, key in SUPPLYING_AXES.items() if axis in axes}
    return fault_from_table(section.sub(name), name, supplied, HINTS, config)
