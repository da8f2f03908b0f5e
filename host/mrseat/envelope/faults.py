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
sensor and controller faults of the campaign live on the SIL bench (mrseat_hil), not here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from ..analysis.hardware import DRIFT_SIGNALS, HARDWARE_KINDS, HardwareFault
from ..config import Section

NONE = "none"  # the fault axis' value for a drop without a fault
KEYS = ("kind", "start", "duration", "r_short", "to", "ramp", "signal", "offset", "reference", "scale")
OWNERS = {"r_short": ("coil-short",), "to": ("supply-sag",), "ramp": ("supply-sag",), "signal": ("sensor-drift",),
          "offset": ("sensor-drift",), "reference": ("sensor-drift",), "scale": ("sensor-drift",)}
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


@dataclass(frozen=True)
class FaultDef:
    """A named fault of an envelope file, in SI (the drop's own values once its fault axes are applied)."""

    name: str
    kind: str
    start_s: float = 0.0
    duration_s: float = math.inf
    r_short_ohm: float = 0.5
    to: float = 1.0
    ramp_s: float = 0.0
    signal: str = "load_N"
    offset: float = 0.0  # share of reference_N (load_N only)
    reference_N: float = 1.0
    scale: float = 0.0

    def applies(self, axis: str) -> bool:
        """Whether the fault axis `axis` changes this fault."""
        kinds = AXIS_FIELDS[axis][1]
        if kinds is not None and self.kind not in kinds:
            return False
        return not (axis == "drift_offset" and self.signal != "load_N")

    def for_drop(self, inputs: dict[str, Any]) -> "FaultDef":
        """This fault with the drop's fault axes applied (the axes of other kinds leave it as it is)."""
        changes: dict[str, Any] = {AXIS_FIELDS[a][0]: float(v) for a, v in inputs.items()
                                   if a in AXIS_FIELDS and self.applies(a)}
        return replace(self, **changes) if changes else self

    def hardware(self, impact_tick: int, tick_s: float) -> HardwareFault:
        """The plant-side model of this fault for a run whose impact is at control tick impact_tick."""
        first = impact_tick + int(round(self.start_s / tick_s))
        end = math.inf if math.isinf(self.duration_s) else first + int(round(self.duration_s / tick_s))
        return HardwareFault(self.kind, max(first, 0), end, tick_s, short_ohm=self.r_short_ohm, sag_to=self.to,
                             sag_ramp_s=self.ramp_s, drift_signal=self.signal,
                             drift_offset=self.offset * self.reference_N, drift_scale=self.scale)

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "start_s": self.start_s,
                               "duration_s": None if math.isinf(self.duration_s) else self.duration_s}
        if self.kind == "coil-short":
            out["r_short_ohm"] = self.r_short_ohm
        if self.kind == "supply-sag":
            out.update(to=self.to, ramp_s=self.ramp_s)
        if self.kind == "sensor-drift":
            out.update(signal=self.signal, offset=self.offset, reference_N=self.reference_N, scale=self.scale)
        return out

    def campaign_table(self) -> str:
        """The fault as an inline table of config/scenarios/faults.toml (the SIL campaign's keys; seconds, so the
        values read back are the same floats)."""
        parts = [f'kind = "{self.kind}"', f'start = "{self.start_s!r} s"']
        if not math.isinf(self.duration_s):
            parts.append(f'duration = "{self.duration_s!r} s"')
        if self.kind == "coil-short":
            parts.append(f'r_short = "{self.r_short_ohm!r} ohm"')
        if self.kind == "supply-sag":
            parts += [f"to = {self.to!r}", f'ramp = "{self.ramp_s!r} s"']
        if self.kind == "sensor-drift":
            parts.append(f'signal = "{self.signal}"')
            if self.offset:
                parts += [f"offset = {self.offset!r}", f'reference = "{self.reference_N!r} N"']
            if self.scale:
                parts.append(f"scale = {self.scale!r}")
        return "{ " + ", ".join(parts) + " }"


def load_fault(section: Section, name: str, axes: set[str]) -> FaultDef:
    """One [faults.NAME] table, checked (the ranges of faults.toml); `axes`: the fault axes [vary] gives, which
    may supply a key the table leaves out (sag_to for `to`, drift_offset / drift_scale for the drift)."""
    if name == NONE:
        raise section.error(name, f"{NONE!r} is the fault axis' value for no fault: name the fault otherwise")
    table = section.sub(name)
    table.check_keys(KEYS)
    kind = table.raw("kind")
    if kind not in HARDWARE_KINDS:
        raise table.error("kind", f"{kind!r} is not a hardware fault; one of {list(HARDWARE_KINDS)} (the bus, "
                          "sensor and controller faults run on the SIL bench: mrseat campaign, hil/)")
    for key, kinds in OWNERS.items():
        if table.has(key) and kind not in kinds:
            raise table.error(key, f"belongs to a {' or '.join(kinds)} fault, not {kind}")
    fault = FaultDef(
        name, kind,
        start_s=table.quantity("start", "time", -10.0, 10.0, default=0.0),
        duration_s=table.quantity("duration", "time", 0.0, 10.0, lo_open=True) if table.has("duration") else math.inf,
        r_short_ohm=table.quantity("r_short", "resistance", 0.0, 1e3, lo_open=True, default=0.5),
        to=table.number("to", 0.0, 1.0, default=1.0),
        ramp_s=table.quantity("ramp", "time", 0.0, 10.0, default=0.0),
        signal=table.string("signal", DRIFT_SIGNALS, default="load_N"),
        offset=table.number("offset", -1.0, 1.0, default=0.0),
        reference_N=table.quantity("reference", "force", 0.0, 1e6, lo_open=True, default=1.0),
        scale=table.number("scale", -0.5, 0.5, default=0.0))
    if kind == "supply-sag" and not table.has("to") and "sag_to" not in axes:
        raise table.error("to", "missing: supply-sag needs the share of the nominal bus voltage it falls to, "
                          "[0, 1] (or a sag_to axis in [vary])")
    if kind == "sensor-drift":
        offset_given = table.has("offset") or (fault.signal == "load_N" and "drift_offset" in axes)
        if offset_given and (fault.signal != "load_N" or not table.has("reference")):
            raise table.error("reference" if fault.signal == "load_N" else "offset",
                              "a zero offset is a load-cell drift: signal = \"load_N\" with the reference load it "
                              "is a share of (e.g. reference = \"60 kN\")")
        if not (table.has("offset") or table.has("scale")) and not axes & {"drift_offset", "drift_scale"}:
            raise table.error("scale", "missing: sensor-drift needs a scale error, [-0.5, 0.5], or for load_N "
                              "an offset, [-1, 1] of its reference (or a drift_scale / drift_offset axis)")
    return fault
