"""Hardware faults on the plant side of the firmware-mode loop (issue 18): the coil, its H-bridge, the supply
and the sensors as they fail in a seat, modelled around the compiled plant (physics/native/plant.c is not
changed: what the coil sees is the duty it is driven with, and the coil current is part of the plant's state).

  coil-open     the coil (or a lead) open: at the onset its current is zeroed (no current can flow) and it
                gets no voltage for the rest of the window; the current sense reads 0 (+ its noise)
  coil-short    the coil's terminals shorted: the coil gets 0 V (its current decays with L/R, the field with it)
                and the current sense reads the bridge current duty x V_bus / R_short, saturating at its CAN signal
  supply-sag    the H-bridge supply falls from its nominal voltage to `to` x nominal over `ramp`, then stays
                there to the end of the window; the coil sees duty x V(t) (the clipped duty scaled by
                V(t) / V_nominal, which is the same in the compiled plant), SENSORS_AUX carries V(t)
  sensor-drift  a load-cell zero offset (N) or a stroke-sensor scale error (share) on the truth the sensor sees,
                before its noise and the CAN signal's resolution

A fault acts on ticks [first_tick, end_tick). The bus voltage is sampled at the tick's start and held over the
tick, as the duty is (zero-order hold at the control rate).

A fault as a user writes it (FaultDef, read by fault_from_table: the ONE validator of these keys, used by the
envelope's [faults.NAME] tables and `mrseat sim --fault`) has the keys and units of config/scenarios/faults.toml,
its start counted from the impact; FaultDef.hardware turns it into the HardwareFault of a run once the run's
impact tick is known.

A fault must be able to act (docs/FAULTS.md, "When a fault can act"): a firmware-mode run lasts from its first
control tick, its pre-impact time before the impact (the free fall of the drop tower, controller/firmware_mode.toml
pre_impact for the others), to at most max_duration after the impact (config/plant.toml: run_loop and the native
loop stop there). A start at or past max_duration is refused by fault_from_table; when the run is set up,
FaultDef.hardware refuses a start that rounds past the run's last tick and a window that closes before its first
tick. A start before the first tick (without a duration) acts from that tick: faults.toml's `start = "-2 s"`.
"""
from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from ..config import Section, config_dir
from ..physics.integrate import load_step_settings
from ..physics.scenarios import InputError

HARDWARE_KINDS = ("coil-open", "coil-short", "supply-sag", "sensor-drift")
DRIFT_SIGNALS = ("load_N", "stroke_m")
FAULT_KEYS = ("kind", "start", "duration", "r_short", "to", "ramp", "signal", "offset", "reference", "scale")
# the keys that belong to some kinds only (a key of another kind is refused, never ignored)
KEY_KINDS = {"r_short": ("coil-short",), "to": ("supply-sag",), "ramp": ("supply-sag",),
             "signal": ("sensor-drift",), "offset": ("sensor-drift",), "reference": ("sensor-drift",),
             "scale": ("sensor-drift",)}
START_LIMITS_S = (-10.0, 10.0)  # the range of faults.toml's `start`, before the run's own end is applied


def run_end_s(config: Path | None = None) -> float:
    """The latest time after the impact a firmware-mode run can reach: max_duration of config/plant.toml (run_loop
    and the native loop stop there; a run that settles stops earlier)."""
    return load_step_settings(config).max_duration_s


def plant_file(config: Path | None = None) -> str:
    """Where max_duration comes from, as messages name it."""
    return str(Path(config or config_dir()) / "plant.toml")


def late_start_reason(start_s: float, end_s: float, source: str = "plant.toml") -> str | None:
    """Why a fault starting start_s after the impact can never act in a run that ends at most end_s after it, or
    None when it can (the message of every entry point: the range in seconds, what bounds it)."""
    if start_s < end_s:
        return None
    return (f"{start_s:g} s is at or past the end of every run, so the fault would never act: a firmware-mode run "
            f"lasts from its first tick (its pre-impact time before the impact) to at most max_duration = "
            f"{end_s:g} s after the impact ({source}); allowed [{START_LIMITS_S[0]:g}, {end_s:g}) s from "
            "the impact (a start before the run's first tick acts from that tick)")


def ticks_after_impact(end_s: float, tick_s: float) -> int:
    """The most control ticks a run has from its impact tick on (that tick included): run_loop stops after tick k
    once (k + 1 - impact) x tick_s >= end_s, so this is the least m >= 1 with m x tick_s >= end_s, in floats."""
    m = max(1, math.ceil(end_s / tick_s))
    while m > 1 and (m - 1) * tick_s >= end_s:
        m -= 1
    while m * tick_s < end_s:
        m += 1
    return m


def _clip_duty(duty: float) -> float:
    """The duty the H-bridge applies (ActuatedPlant.tick's clip; NaN: the coast)."""
    return min(max(duty, -1.0), 1.0) if duty == duty else 0.0


@dataclass
class HardwareFault:
    """One hardware fault of a run. Made fresh for each run: it records its onset and the reading errors it
    caused (sensor_error_max: per signal, the reading minus the truth of the largest magnitude, before noise)."""

    kind: str
    first_tick: int
    end_tick: float = math.inf  # exclusive
    tick_s: float = 5e-4
    short_ohm: float = 0.5  # coil-short: the short's resistance across the bridge
    sag_to: float = 1.0  # supply-sag: the share of the nominal voltage at the end of the ramp
    sag_ramp_s: float = 0.0
    drift_signal: str = "load_N"
    drift_offset: float = 0.0  # sensor-drift: added to the truth (N for the load cell, m for the stroke sensor)
    drift_scale: float = 0.0  # sensor-drift: relative scale error (reading = truth x (1 + scale) + offset)
    onset_tick: int | None = field(default=None, init=False)
    sensor_error_max: dict[str, float] = field(default_factory=lambda: {k: 0.0 for k in DRIFT_SIGNALS}, init=False)

    def __post_init__(self):
        if self.kind not in HARDWARE_KINDS:
            raise InputError("fault.kind", f"{self.kind!r} is not a hardware fault; one of {list(HARDWARE_KINDS)}")
        if not self.short_ohm > 0.0:
            raise InputError("fault.r_short", f"{self.short_ohm!r} ohm: a short's resistance must be > 0")
        if not 0.0 <= self.sag_to <= 1.0:
            raise InputError("fault.to", f"{self.sag_to!r}: the sag's end voltage is a share of the nominal, 0..1")
        if not self.sag_ramp_s >= 0.0:
            raise InputError("fault.ramp", f"{self.sag_ramp_s!r} s: the ramp must be >= 0")
        if self.drift_signal not in DRIFT_SIGNALS:
            raise InputError("fault.signal", f"{self.drift_signal!r}: sensor drift acts on {list(DRIFT_SIGNALS)}")

    def active(self, k: int) -> bool:
        return self.first_tick <= k < self.end_tick

    def bus_voltage_V(self, k: int, nominal_V: float) -> float:
        """The H-bridge supply at the start of tick k."""
        if self.kind != "supply-sag" or not self.active(k):
            return nominal_V
        elapsed_s = (k - self.first_tick) * self.tick_s
        share = 1.0 if self.sag_ramp_s <= 0.0 else min(elapsed_s / self.sag_ramp_s, 1.0)
        return nominal_V * (1.0 - (1.0 - self.sag_to) * share)

    def begin_tick(self, k: int, plant) -> None:
        """What happens to the plant's state at the start of tick k: an open coil carries no current from its
        onset (the current is zeroed; with no voltage it then stays at 0)."""
        if self.active(k) and self.onset_tick is None:
            self.onset_tick = k
            if self.kind == "coil-open":
                plant.set_coil_current(0.0)

    def sensed(self, k: int, true: dict[str, float], duty: float, bus_V: float) -> dict[str, float]:
        """The values the sensors see at tick k (the plant's truth, changed by the fault). duty: the duty the
        H-bridge was commanded over the tick just ended (a short's bridge current follows it)."""
        if not self.active(k):
            return true
        if self.kind == "coil-short":
            return dict(true, coil_current_A=_clip_duty(duty) * bus_V / self.short_ohm)
        if self.kind == "sensor-drift":
            value = true[self.drift_signal]
            drifted = value * (1.0 + self.drift_scale) + self.drift_offset
            error = drifted - value
            if abs(error) > abs(self.sensor_error_max[self.drift_signal]):
                self.sensor_error_max[self.drift_signal] = error
            return dict(true, **{self.drift_signal: drifted})
        return true

    def coil_duty(self, k: int, duty: float, bus_V: float, nominal_V: float) -> float:
        """The duty the coil sees (as a share of the nominal bus voltage, the compiled plant's reference)."""
        if not self.active(k):
            return duty
        if self.kind in ("coil-open", "coil-short"):
            return 0.0  # open: no path for the current; short: the terminals at the same potential
        if self.kind == "supply-sag":
            return _clip_duty(duty) * bus_V / nominal_V
        return duty

    def summary(self) -> dict[str, object]:
        """For the run's record: the model and, for sensor drift, the largest reading error it caused."""
        out: dict[str, object] = {"kind": self.kind, "first_tick": self.first_tick,
                                  "end_tick": None if math.isinf(self.end_tick) else int(self.end_tick),
                                  "onset_tick": self.onset_tick}
        if self.kind == "coil-short":
            out["r_short_ohm"] = self.short_ohm
        if self.kind == "supply-sag":
            out.update(to=self.sag_to, ramp_s=self.sag_ramp_s)
        if self.kind == "sensor-drift":
            out.update(signal=self.drift_signal, offset=self.drift_offset, scale=self.drift_scale,
                       sensor_error=dict(self.sensor_error_max))
        return out


@dataclass(frozen=True)
class FaultDef:
    """A hardware fault as a user writes it, in SI: the keys of config/scenarios/faults.toml, start (and the
    window) counted from the impact."""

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
    # the longest a run lasts after its impact (run_end_s of the config the fault was read for; inf: unchecked),
    # so hardware() can refuse a start that falls past the run's last tick; not part of the fault as written
    run_end_s: float = field(default=math.inf, compare=False)

    def hardware(self, impact_tick: int, tick_s: float, max_after_impact_s: float | None = None) -> HardwareFault:
        """The plant-side model of this fault for a run whose impact is at control tick impact_tick: ticks
        [impact + round(start / tick), + round(duration / tick)), as the campaign's window_of puts it. Refused
        (InputError naming the fault) when no tick of the run is in that window: it ends before the run's first
        tick (t = -impact_tick x tick_s), or it starts after the run's last possible tick (run_end_s, or the
        run's own max_after_impact_s where that is sooner)."""
        first = impact_tick + int(round(self.start_s / tick_s))
        # a duration shorter than half a tick still acts on one tick (it is accepted as > 0)
        end = math.inf if math.isinf(self.duration_s) else first + max(1, int(round(self.duration_s / tick_s)))
        pre_impact_s = impact_tick * tick_s
        if end <= 0:
            raise InputError(self.name, f"key 'duration': start {self.start_s:g} s + duration {self.duration_s:g} s "
                             f"ends before this run's first tick, {pre_impact_s:g} s before the impact (its "
                             f"pre-impact time), so the fault would never act: the window must end after "
                             f"{-pre_impact_s:g} s from the impact")
        run_end_s, bound = self.run_end_s, f"max_duration = {self.run_end_s:g} s of plant.toml"
        if max_after_impact_s is not None and max_after_impact_s < run_end_s:
            run_end_s, bound = max_after_impact_s, f"this run stops {max_after_impact_s:g} s after the impact"
        if math.isfinite(run_end_s):
            after = ticks_after_impact(run_end_s, tick_s)  # ticks impact .. impact + after - 1
            if first - impact_tick >= after:
                latest_s = (after - 0.5) * tick_s  # a start rounding to the last tick is below this
                raise InputError(self.name, f"key 'start': {self.start_s:g} s falls on tick {first - impact_tick} "
                                 f"after the impact, past the run's last one ({after - 1}, {tick_s:g} s ticks, "
                                 f"{bound}), so the fault would never act: "
                                 f"allowed [{START_LIMITS_S[0]:g}, {latest_s:g}) s from the impact")
        return HardwareFault(self.kind, max(first, 0), end, tick_s, short_ohm=self.r_short_ohm, sag_to=self.to,
                             sag_ramp_s=self.ramp_s, drift_signal=self.signal,
                             drift_offset=self.offset * self.reference_N, drift_scale=self.scale)

    def describe(self) -> dict[str, object]:
        out: dict[str, object] = {"kind": self.kind, "start_s": self.start_s,
                                  "duration_s": None if math.isinf(self.duration_s) else self.duration_s}
        if self.kind == "coil-short":
            out["r_short_ohm"] = self.r_short_ohm
        if self.kind == "supply-sag":
            out.update(to=self.to, ramp_s=self.ramp_s)
        if self.kind == "sensor-drift":
            out.update(signal=self.signal, offset=self.offset, reference_N=self.reference_N, scale=self.scale)
        return out

    def campaign_table(self) -> str:
        """The fault as an inline table of config/scenarios/faults.toml, which `mrseat sim --fault` reads back
        (in seconds, ohms and newtons with repr floats, so what is read back is the same floats)."""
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
            if self.scale or not self.offset:  # a drift of neither (both axes drew 0) still reads back
                parts.append(f"scale = {self.scale!r}")
        return "{ " + ", ".join(parts) + " }"


def fault_from_table(table: Section, name: str, supplied: Collection[str] = (),
                     hints: Mapping[str, str] | None = None, config: Path | None = None) -> FaultDef:
    """A fault table checked (kind, the keys of its kind only, the ranges of faults.toml, a start before the end
    of every run: late_start_reason) as a FaultDef.

    supplied: the keys given elsewhere (an envelope's fault axes: `to` by sag_to, `offset` by drift_offset,
    `scale` by drift_scale), so a table may leave them out; hints: per key, how else it may be given (said in
    the error when it is missing); config: the config tree whose plant.toml bounds the run (default config/)."""
    hints = hints or {}
    table.check_keys(FAULT_KEYS)
    kind = table.raw("kind")
    if kind not in HARDWARE_KINDS:
        raise table.error("kind", f"{kind!r} is not a hardware fault; one of {list(HARDWARE_KINDS)} (the bus, "
                          "sensor and controller faults run on the SIL bench: mrseat campaign, hil/)")
    for key, kinds in KEY_KINDS.items():
        if table.has(key) and kind not in kinds:
            raise table.error(key, f"belongs to a {' or '.join(kinds)} fault, not {kind}")
    fault = FaultDef(
        name, kind,
        start_s=table.quantity("start", "time", *START_LIMITS_S, default=0.0),
        duration_s=table.quantity("duration", "time", 0.0, 10.0, lo_open=True) if table.has("duration") else math.inf,
        r_short_ohm=table.quantity("r_short", "resistance", 0.0, 1e3, lo_open=True, default=0.5),
        to=table.number("to", 0.0, 1.0, default=1.0),
        ramp_s=table.quantity("ramp", "time", 0.0, 10.0, default=0.0),
        signal=table.string("signal", DRIFT_SIGNALS, default="load_N"),
        offset=table.number("offset", -1.0, 1.0, default=0.0),
        reference_N=table.quantity("reference", "force", 0.0, 1e6, lo_open=True, default=1.0),
        scale=table.number("scale", -0.5, 0.5, default=0.0),
        run_end_s=run_end_s(config))
    late = late_start_reason(fault.start_s, fault.run_end_s, plant_file(config))
    if late is not None:
        raise table.error("start", late)
    if kind == "supply-sag" and not table.has("to") and "to" not in supplied:
        raise table.error("to", "missing: supply-sag needs the share of the nominal bus voltage it falls to, "
                          f"[0, 1]{hints.get('to', '')}")
    if kind == "sensor-drift":
        offset_given = table.has("offset") or (fault.signal == "load_N" and "offset" in supplied)
        if offset_given and (fault.signal != "load_N" or not table.has("reference")):
            raise table.error("reference" if fault.signal == "load_N" else "offset",
                              "a nonzero offset is a load-cell drift: signal = \"load_N\" with the reference load it "
                              "is a share of (e.g. reference = \"60 kN\")")
        if not (table.has("offset") or table.has("scale")) and not {"offset", "scale"} & set(supplied):
            raise table.error("scale", "missing: sensor-drift needs a scale error, [-0.5, 0.5], or for load_N "
                              f"an offset, [-1, 1] of its reference{hints.get('scale', '')}")
    return fault
