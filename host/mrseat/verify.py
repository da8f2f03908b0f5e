"""Back-to-back verification of the controller: the C core and the Python mirror fed the same inputs
(issue 3, `mrseat verify b2b`). Passes when |dI| <= 1e-4 A, |d duty| <= 1e-5 and the mode and fault
sequences are identical at every tick.

Two kinds of input:
  generated sequences  random drops (quiet, optional free fall, impact at a random tick, stroke, settle)
                       with random parameter sets and injected NaN, out-of-range, stale, frozen and
                       VEHICLE values, from a seeded generator (repeatable); and hardware faults: a random
                       bus voltage that may sag, go NaN or out of range, open-like (about 0 A) and
                       short-like (above FS_OC_A) current readings
  closed-loop drops    the firmware-mode loop with the C controller driving the plant and the mirror
                       shadowing it on the same inputs
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .control import core
from .control.impl import make_controller, resolve_params
from .control.lut import Lut
from .control.params import load_metadata

if TYPE_CHECKING:
    from .analysis.firmware import Controller

CURRENT_TOLERANCE_A = 1e-4
DUTY_TOLERANCE = 1e-5


@dataclass
class Comparison:
    ticks: int = 0
    max_abs_current_diff_A: float = 0.0
    max_abs_duty_diff: float = 0.0
    mode_mismatches: int = 0
    fault_mismatches: int = 0
    first_mismatch: dict | None = None
    sequences: int = 0
    closed_loop_drops: int = 0
    faults_seen: int = 0  # OR of every fault bit raised: shows the fault paths were exercised
    modes_seen: int = 0

    def add(self, k: int, inputs: core.Inputs, c_out, py_out) -> None:
        self.ticks += 1
        d_current = abs(float(c_out.current_cmd_A) - float(py_out.current_cmd_A))
        d_duty = abs(float(c_out.duty) - float(py_out.duty))
        if not math.isfinite(d_current):
            d_current = math.inf
        if not math.isfinite(d_duty):
            d_duty = math.inf
        self.max_abs_current_diff_A = max(self.max_abs_current_diff_A, d_current)
        self.max_abs_duty_diff = max(self.max_abs_duty_diff, d_duty)
        mode_bad = int(c_out.mode) != int(py_out.mode)
        fault_bad = int(c_out.faults) != int(py_out.faults)
        self.mode_mismatches += mode_bad
        self.fault_mismatches += fault_bad
        self.faults_seen |= int(c_out.faults)
        self.modes_seen |= 1 << int(c_out.mode)
        bad = mode_bad or fault_bad or d_current > CURRENT_TOLERANCE_A or d_duty > DUTY_TOLERANCE
        if bad and self.first_mismatch is None:
            self.first_mismatch = {"sequence": self.sequences, "tick": k, "inputs": _plain(inputs),
                                   "c": _plain(c_out), "python": _plain(py_out)}

    @property
    def passed(self) -> bool:
        return (self.max_abs_current_diff_A <= CURRENT_TOLERANCE_A and self.max_abs_duty_diff <= DUTY_TOLERANCE
                and self.mode_mismatches == 0 and self.fault_mismatches == 0)

    def report(self) -> dict:
        return {"ticks": self.ticks, "max_abs_current_diff_A": self.max_abs_current_diff_A,
                "max_abs_duty_diff": self.max_abs_duty_diff, "mode_mismatches": self.mode_mismatches,
                "fault_mismatches": self.fault_mismatches, "pass": self.passed, "sequences": self.sequences,
                "closed_loop_drops": self.closed_loop_drops, "faults_exercised": self.faults_seen,
                "modes_exercised": self.modes_seen, "first_mismatch": self.first_mismatch,
                "tolerances": {"current_A": CURRENT_TOLERANCE_A, "duty": DUTY_TOLERANCE}}


def _plain(obj) -> dict:
    out = {}
    for name in ("load_N", "stroke_m", "seat_accel_ms2", "coil_current_A", "bus_voltage_V", "sink_rate_m_s",
                 "vehicle_mass_kg",
                 "fresh", "vehicle_flags", "duty", "current_cmd_A", "yield_cmd_N", "force_target_N", "v0_est_m_s",
                 "mass_est_kg", "faults", "mode", "v0_source", "scheme"):
        if hasattr(obj, name):
            value = getattr(obj, name)
            value = float(value) if isinstance(value, (float, np.floating)) else int(value)
            out[name] = value if not isinstance(value, float) or math.isfinite(value) else repr(value)
    return out


def random_lut(rng: np.random.Generator) -> Lut:
    n_v, n_m = int(rng.integers(2, 12)), int(rng.integers(2, 12))
    current = np.clip(np.cumsum(rng.uniform(0.0, 1.0, (n_v, n_m)), axis=0), 0.0, 5.5)
    return Lut.build(float(rng.uniform(0.5, 2.0)), float(rng.uniform(0.2, 1.5)), float(rng.uniform(20.0, 60.0)),
                     float(rng.uniform(5.0, 30.0)), current)


def random_params(rng: np.random.Generator, config: Path | None = None) -> dict:
    """Random values inside each parameter's [min, max] for the ones a drop exercises."""
    meta = {m.name: m for m in load_metadata(config)}

    def uniform(name, lo=None, hi=None):
        m = meta[name]
        return float(rng.uniform(m.min if lo is None else lo, m.max if hi is None else hi))

    return {
        "CTL_SCHEME": int(rng.integers(0, 6)), "CTL_STROKE_M": uniform("CTL_STROKE_M", 0.1, 0.5),
        "CTL_FIXED_A": uniform("CTL_FIXED_A", 0.0, 5.5), "CTL_ARMED_A": uniform("CTL_ARMED_A", 0.0, 1.0),
        "FF_G1": uniform("FF_G1", 0.0, 3.0), "FF_G2": uniform("FF_G2", 0.0, 200.0),
        "FF_LIMIT_N": uniform("FF_LIMIT_N", 3000.0, 15000.0), "MR_PRELOAD_N": uniform("MR_PRELOAD_N", 0.0, 2000.0),
        "EST_FF_HC_J": uniform("EST_FF_HC_J", 0.0, 500.0), "EST_MASS_KG": uniform("EST_MASS_KG", 40.0, 200.0),
        "TTC_RATE_N_S": uniform("TTC_RATE_N_S", 1e4, 1e6), "CUR_KP": uniform("CUR_KP", 0.0, 2.0),
        "CUR_KI": uniform("CUR_KI", 0.0, 1000.0), "CUR_SLEW_A_S": uniform("CUR_SLEW_A_S", 100.0, 10000.0),
        "FS_MODE": int(rng.integers(0, 2)), "IMP_HOLD": int(rng.integers(1, 8)), "TTC_MASS_MEAS": int(rng.integers(0, 2)),
        "FS_STALE_TICKS": int(rng.integers(2, 30)), "FS_FROZEN_TICKS": int(rng.integers(5, 60)),
        "TTC_SCALE": uniform("TTC_SCALE"),
    }


FAULT_KINDS = ("nan", "range", "stale", "frozen", "vehicle_bad", "inf", "aux_stale", "current_nan", "accel_range")


def generated_sequence(rng: np.random.Generator, ticks: int, dt: float = 5e-4, must: str | None = None):
    """A random drop as the sensors would report it, with faults injected at random ticks (`must`: one
    fault kind this sequence certainly contains, so a campaign cycles through all of them)."""
    g = 9.81
    v0 = float(rng.uniform(1.0, 10.0))
    decel = float(rng.uniform(20.0, 200.0))
    impact = int(rng.integers(ticks // 10, ticks // 2))
    fall = int(rng.integers(0, impact)) if rng.random() < 0.5 else 0
    vehicle = rng.random() < 0.5
    stroke = 0.0
    v = v0
    load_level = float(rng.uniform(2000.0, 12000.0))
    current = 0.0
    events = {}
    chosen = [str(rng.choice(FAULT_KINDS)) for _ in range(int(rng.integers(0, 4)))] + ([must] if must else [])
    for kind in chosen:  # injected faults: (tick, kind); frozen ones while stroking
        if kind == "frozen":  # while the seat is still stroking
            stroking_ticks = int(v0 / decel / dt)
            lo = min(impact + 5, ticks - 2)
            events[int(rng.integers(lo, max(lo + 1, min(impact + 5 + stroking_ticks // 2, ticks - 1))))] = kind
        else:
            events[int(rng.integers(0, ticks))] = kind
    frozen_until, stale_until, aux_stale_until = -1, -1, -1
    frozen_value = None
    # hardware faults from a generator of their own, seeded from the drop, so the sequence above stays as it was
    hw = np.random.default_rng([ticks, impact, int(v0 * 1e6), int(decel * 1e3)])
    bus_V = 70.0 if hw.random() < 0.6 else float(hw.uniform(20.0, 150.0))
    sag = (int(hw.integers(0, ticks)), int(hw.integers(10, 200)), float(hw.uniform(0.2, 0.9))) \
        if hw.random() < 0.3 else None
    bus_bad = {int(hw.integers(0, ticks)): (math.nan if hw.random() < 0.5 else 180.0)} if hw.random() < 0.2 else {}
    short_from = int(hw.integers(impact, ticks)) if hw.random() < 0.25 else ticks
    short_until = short_from + int(hw.integers(1, 6))
    open_from = min(impact + int(hw.integers(0, 40)), ticks) if hw.random() < 0.3 else ticks
    open_until = open_from + int(hw.integers(20, 100))
    for k in range(ticks):
        if k >= impact and v > 0.0:
            stroke += v * dt
            v = max(v - decel * dt, 0.0)
        accel = g * 0.05 if impact - fall <= k < impact else g
        if impact <= k < impact + int(0.1 / dt) and v > 0.0:
            accel = decel + g
        load = load_level if (k >= impact and v > 0.0) else 100.0
        current = 0.9 * current + 0.1 * float(rng.uniform(0.0, 5.0))
        reading = current
        if short_from <= k < short_until:
            reading = float(hw.uniform(6.6, 12.0))
        elif open_from <= k < open_until:
            reading = float(hw.uniform(-0.05, 0.05))
        vbus = bus_V
        if sag is not None and k >= sag[0]:
            vbus = bus_V * (1.0 - (1.0 - sag[2]) * min((k - sag[0]) / sag[1], 1.0))
        vbus = bus_bad.get(k, vbus)
        inputs = core.Inputs(load_N=load + float(rng.normal(0.0, 30.0)), stroke_m=round(stroke, 4),
                             seat_accel_ms2=accel + float(rng.normal(0.0, 0.5)), coil_current_A=reading,
                             fresh=core.FRESH_SENSORS | core.FRESH_AUX, bus_voltage_V=vbus)
        if vehicle and k < impact and k % 20 == 0:
            inputs = replace(inputs, sink_rate_m_s=v0, vehicle_mass_kg=float(rng.uniform(40.0, 150.0)),
                             fresh=inputs.fresh | core.FRESH_VEHICLE,
                             vehicle_flags=core.VEH_SINK_VALID | core.VEH_MASS_VALID)
        kind = events.get(k, "")
        if kind == "nan":
            field = str(rng.choice(["load_N", "stroke_m", "seat_accel_ms2"]))
            changes: dict[str, Any] = {field: float("nan")}  # one of the float32 inputs
            inputs = replace(inputs, **changes)
        elif kind == "inf":
            inputs = replace(inputs, load_N=float("inf"))
        elif kind == "range":
            inputs = replace(inputs, stroke_m=5.0)
        elif kind == "accel_range":
            inputs = replace(inputs, seat_accel_ms2=1e5)
        elif kind == "current_nan":
            inputs = replace(inputs, coil_current_A=float("nan"))
        elif kind == "stale":
            stale_until = k + int(rng.integers(1, 60))
        elif kind == "aux_stale":
            aux_stale_until = k + int(rng.integers(1, 60))
        elif kind == "frozen":
            frozen_until = k + int(rng.integers(70, 150))  # longer than FS_FROZEN_TICKS can be
            frozen_value = (inputs.load_N, inputs.stroke_m)
        elif kind == "vehicle_bad":
            inputs = replace(inputs, sink_rate_m_s=-3.0, fresh=inputs.fresh | core.FRESH_VEHICLE,
                             vehicle_flags=core.VEH_SINK_VALID)
        if k <= frozen_until and frozen_value is not None:
            inputs = replace(inputs, load_N=frozen_value[0], stroke_m=frozen_value[1])
        if k <= stale_until:
            inputs = replace(inputs, fresh=inputs.fresh & ~core.FRESH_SENSORS)
        if k <= aux_stale_until:
            inputs = replace(inputs, fresh=inputs.fresh & ~core.FRESH_AUX)
        yield inputs


def compare_sequence(comparison: Comparison, params: dict, lut: Lut, inputs_seq, config: Path | None = None) -> None:
    resolved = resolve_params(params, config)
    c_ctl = make_controller("c", resolved, lut, config)
    py_ctl = make_controller("python", resolved, lut, config)
    for k, inputs in enumerate(inputs_seq):
        comparison.add(k, inputs, c_ctl.step(inputs), py_ctl.step(inputs))
    comparison.sequences += 1


@dataclass
class ShadowController:
    """Drives the loop with the C controller while the mirror steps on the same inputs."""

    c_ctl: Controller
    py_ctl: Controller
    comparison: Comparison
    k: int = 0

    def step(self, inputs):
        c_out = self.c_ctl.step(inputs)
        py_out = self.py_ctl.step(inputs)
        assert isinstance(c_out, core.Outputs) and isinstance(py_out, core.Outputs)  # in-process, not over CAN
        self.comparison.add(self.k, inputs, c_out, py_out)
        self.k += 1
        return c_out


CLOSED_LOOP_CASES = (("drop-tower", "ttc"), ("drop-tower", "cslc"), ("drop-tower", "ttc-closed"),
                     ("sink-rate", "oc"))


def closed_loop(comparison: Comparison, cases=CLOSED_LOOP_CASES, config: Path | None = None) -> None:
    from .analysis import firmware
    from .physics.integrate import load_step_settings
    from .physics.scenarios import build

    settings = load_step_settings(config)
    for scenario_name, controller in cases:
        fw = firmware.setup(build(scenario_name, {}, config), controller, None, {}, config)
        params = resolve_params(fw.params, config)
        lut = firmware.lut_for(fw, settings, config)
        shadow = ShadowController(make_controller("c", params, lut, config),
                                  make_controller("python", params, lut, config), comparison)
        firmware.run_loop(fw, shadow, settings, 1.0 / float(params.ctl_rate_hz), config=config)
        comparison.sequences += 1
        comparison.closed_loop_drops += 1


def b2b(ticks: int = 20000, seed: int = 1, closed_loop_cases=CLOSED_LOOP_CASES, config: Path | None = None) -> dict:
    """Generated sequences until `ticks` ticks are compared, then the closed-loop drops."""
    comparison = Comparison()
    rng = np.random.default_rng(seed)
    while comparison.ticks < ticks:
        length = min(max(ticks - comparison.ticks, 50), int(rng.integers(400, 3000)))
        params, lut = random_params(rng, config), random_lut(rng)
        if comparison.sequences % 7 == 5:  # a parameter outside its range: both start in FAULT (PARAM)
            params["FF_G1"] = 1e3
        elif comparison.sequences % 7 == 6:  # a table whose CRC does not match: MRS_FAULT_LUT
            lut = Lut.build(float(lut.v0_min_m_s), float(lut.v0_step_m_s), float(lut.mass_min_kg),
                            float(lut.mass_step_kg),
                            lut.current_A.reshape(lut.n_v, lut.n_m), crc=lut.crc ^ 1)
        must = FAULT_KINDS[comparison.sequences % len(FAULT_KINDS)]
        compare_sequence(comparison, params, lut, generated_sequence(rng, length, must=must), config)
    if closed_loop_cases:
        closed_loop(comparison, closed_loop_cases, config)
    return comparison.report()
