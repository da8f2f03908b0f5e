"""mirror of firmware/core/mrs_core.c; keep the two in step.

Statement for statement the C controller core, in float32: every float is a numpy.float32 and every
intermediate result is rounded to float32 in the order the C evaluates it (left to right, no fused
multiply-add: the C is built with -ffp-contract=off). Constants are written as float32 explicitly so
no Python float (double) enters an expression. Unsigned C integers are Python ints with the same
saturation (age_step) or wrap. The functions carry the C names without the mrs_ prefix; a reviewer
should be able to read this file and mrs_core.c side by side.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .lut import Lut, lut_current_A, lut_valid
from .params import Params, check as params_check, defaults_from, load_metadata, params_crc as crc_of_params

F32 = np.float32

G_MS2 = F32(9.81)  # MRS_G_MS2 9.81f

# mrs_mode_t
MODE_BOOT = 0
MODE_ARMED = 1
MODE_STROKING = 2
MODE_SETTLED = 3
MODE_FAULT = 4

# mrs_scheme_t
SCHEME_PASSIVE = 0
SCHEME_FIXED = 1
SCHEME_CSLC = 2
SCHEME_OC = 3
SCHEME_TTC = 4
SCHEME_TTC_CLOSED = 5

# mrs_v0_source_t
V0_NONE = 0
V0_VEHICLE = 1
V0_FREE_FALL = 2
V0_ONSET = 3

# Fault bits (latched until init)
FAULT_PARAM = 0x0001
FAULT_LUT = 0x0002
FAULT_LOAD = 0x0004
FAULT_STROKE = 0x0008
FAULT_ACCEL = 0x0010
FAULT_CURRENT = 0x0020
FAULT_STALE = 0x0040
FAULT_STALE_AUX = 0x0080
FAULT_FROZEN = 0x0100
FAULT_VEHICLE = 0x0200
FAULT_COIL_OPEN = 0x0400
FAULT_OVERCURRENT = 0x0800
FAULT_SUPPLY = 0x1000
FAULT_STORE = 0x2000
FAULT_RESET = 0x4000
FAULTS_CRITICAL = 0xFFFF & ~(FAULT_VEHICLE | FAULT_SUPPLY | FAULT_STORE | FAULT_RESET)
FAULT_BITS = {"PARAM": FAULT_PARAM, "LUT": FAULT_LUT, "LOAD": FAULT_LOAD, "STROKE": FAULT_STROKE,
              "ACCEL": FAULT_ACCEL, "CURRENT": FAULT_CURRENT, "STALE": FAULT_STALE, "STALE_AUX": FAULT_STALE_AUX,
              "FROZEN": FAULT_FROZEN, "VEHICLE": FAULT_VEHICLE, "COIL_OPEN": FAULT_COIL_OPEN,
              "OVERCURRENT": FAULT_OVERCURRENT, "SUPPLY": FAULT_SUPPLY, "STORE": FAULT_STORE, "RESET": FAULT_RESET}


def fault_names(bits: int) -> list[str]:
    """The names of the fault bits set in `bits` (MRS_FAULT_* without the prefix)."""
    return [name for name, bit in FAULT_BITS.items() if bits & bit]

# Input freshness bits
FRESH_SENSORS = 0x01
FRESH_AUX = 0x02
FRESH_VEHICLE = 0x04

# VEHICLE flags
VEH_SINK_VALID = 0x01
VEH_MASS_VALID = 0x02

# float32 literals of the C
_0 = F32(0.0)
_F32_MAX = float(np.finfo(np.float32).max)
_0_5 = F32(0.5)
_1 = F32(1.0)
_2 = F32(2.0)
_4 = F32(4.0)
_TWO_THIRDS = F32(2.0) / F32(3.0)  # 2.0f / 3.0f, folded in float32
_MILLI = F32(0.001)  # 0.001f
_1_5 = F32(1.5)
_STROKE_MIN_M = F32(-0.01)  # -0.01f
_VEH_MASS_MIN = F32(10.0)
_VEH_MASS_MAX = F32(500.0)

_U16_MAX = 0xFFFF
_U8_MAX = 0xFF

INPUT_F32_FIELDS = ("load_N", "stroke_m", "seat_accel_ms2", "coil_current_A", "sink_rate_m_s", "vehicle_mass_kg",
                    "bus_voltage_V")


Real32 = Any  # a float32 field: any real number on construction, np.float32 after __post_init__


@dataclass
class Inputs:
    """mrs_inputs_t. Floats are converted to float32, fresh and vehicle_flags to uint8 (so a field is given as any
    real number and read as np.float32: typed Real32, whose reads are float32 at run time).

    bus_voltage_V (after coil_current_A in the C struct) comes last here and has no default: a caller that does not
    say what the supply reads fails at construction (pass it by keyword; NaN = not available)."""

    load_N: Real32 = _0
    stroke_m: Real32 = _0
    seat_accel_ms2: Real32 = _0
    coil_current_A: Real32 = _0
    sink_rate_m_s: Real32 = _0
    vehicle_mass_kg: Real32 = _0
    fresh: int = 0
    vehicle_flags: int = 0
    bus_voltage_V: Real32 = field(kw_only=True)  # measured H-bridge supply (SENSORS_AUX); NaN = not available

    def __post_init__(self):
        for name in INPUT_F32_FIELDS:
            value = getattr(self, name)
            if -_F32_MAX <= value <= _F32_MAX:  # the common case needs no errstate (it costs microseconds)
                setattr(self, name, F32(value))
            else:  # NaN, inf or overflow: the C cast, without numpy's warning
                with np.errstate(all="ignore"):
                    setattr(self, name, F32(value))
        self.fresh = int(self.fresh) & _U8_MAX
        self.vehicle_flags = int(self.vehicle_flags) & _U8_MAX


@dataclass
class Outputs:
    """mrs_outputs_t."""

    duty: np.float32 = _0
    current_cmd_A: np.float32 = _0
    yield_cmd_N: np.float32 = _0
    force_target_N: np.float32 = _0
    v0_est_m_s: np.float32 = _0
    mass_est_kg: np.float32 = _0
    faults: int = 0
    mode: int = MODE_BOOT
    v0_source: int = V0_NONE
    scheme: int = SCHEME_PASSIVE


@dataclass
class State:
    """mrs_state_t (the zeroed struct of memset)."""

    p: Params
    lut: Lut | None
    dt_s: np.float32 = _0
    mode: int = MODE_BOOT
    scheme: int = SCHEME_PASSIVE
    faults: int = 0
    # estimation
    prev_stroke_m: np.float32 = _0
    rate_m_s: np.float32 = _0
    free_fall_s: np.float32 = _0
    free_fall_run_s: np.float32 = _0
    above_count: int = 0
    vehicle_sink_m_s: np.float32 = _0
    vehicle_mass_kg: np.float32 = _0
    vehicle_age: int = 0
    free_fall_age: int = 0
    have_vehicle_sink: int = 0
    have_vehicle_mass: int = 0
    trigger_count: int = 0
    v0_source: int = V0_NONE
    v0_m_s: np.float32 = _0
    mass_kg: np.float32 = _0
    # force feedback
    integral_kN_s: np.float32 = _0
    ttc_yield_N: np.float32 = _0
    # current loop
    current_cmd_A: np.float32 = _0
    current_integral: np.float32 = _0
    prev_duty: np.float32 = _0  # the duty of the last tick: what drove the coil since the last reading
    vbus_use_V: np.float32 = _0  # the last valid measured bus voltage, else CUR_VBUS_V
    i_reach_A: np.float32 = _0  # min(CUR_MAX_A, vbus_use_V / CUR_R_OHM): the current the supply can reach
    open_count: int = 0  # consecutive fresh readings below FS_OPEN_A under a drive of >= 4 FS_OPEN_A
    vbus_ok: int = 0  # the last SENSORS_AUX carried a valid bus voltage: the drive estimate can be trusted
    ttc_closed: int = 0  # open-loop TTC handed over to the closed-loop law (supply out of reach, or a late latch)
    # supervision
    sensors_age: int = 0
    aux_age: int = 0
    load_frozen_count: int = 0
    stroke_frozen_count: int = 0
    last_load_N: np.float32 = _0
    last_stroke_m: np.float32 = _0
    # the latest values that passed the checks: the schemes never read a stale or invalid input
    load_ok_N: np.float32 = _0
    stroke_ok_m: np.float32 = _0
    current_ok_A: np.float32 = _0
    accel_ok_ms2: np.float32 = _0
    mass_meas_kg: np.float32 = _0
    settle_count: int = 0
    settle_ref_m: np.float32 = _0
    have_prev: int = 0


def clampf(x, lo, hi):
    """NaN goes to lo: a NaN can never reach the coil."""
    if not (x >= lo):
        return lo
    if x > hi:
        return hi
    return x


def is_finite(x) -> bool:
    """NaN fails x == x; +-inf fails x - x == 0."""
    return bool((x == x) and ((x - x) == _0))


def age_step(age: int) -> int:
    return age + 1 if age < _U16_MAX else age


def viscous_force_N(p: Params, speed_m_s) -> np.float32:
    """mrs_viscous_force_N."""
    with np.errstate(all="ignore"):
        v = abs(F32(speed_m_s))
        return (p.mr_fv_quad * v + p.mr_fv_lin) * v


def yield_force_N(p: Params, current_A) -> np.float32:
    i = clampf(current_A, _0, p.cur_max_a)
    return (p.mr_fmr_quad * i + p.mr_fmr_lin) * i


def current_for_yield_A(p: Params, yield_N) -> np.float32:
    """mrs_current_for_yield_A: inverse of F_MR(I) = c I^2 + d I on [0, I_max], c <= 0, as
    I = 2F / (d + sqrt(d^2 + 4 c F))."""
    with np.errstate(all="ignore"):
        max_yield = yield_force_N(p, p.cur_max_a)
        force = clampf(F32(yield_N), _0, max_yield)
        d = p.mr_fmr_lin
        disc = d * d + _4 * p.mr_fmr_quad * force
        if disc < _0:
            disc = _0
        return clampf((_2 * force) / (d + np.sqrt(disc)), _0, p.cur_max_a)


def init(params: Params, params_crc: int, lut: Lut | None, metadata: Sequence[Any] | None = None) -> State:
    """mrs_init. metadata stands for MRS_PARAM_META (ranges, defaults, table order); None = the rows
    of config/params.toml."""
    meta = load_metadata() if metadata is None else metadata
    s = State(p=params, lut=lut)
    s.mode = MODE_BOOT
    # F_MR(I) must rise up to I_max so it can be inverted: dF/dI = 2 c I_max + d >= 0; the over-current limit lies
    # above what the loop may command and at or below the sensor's range (every out-of-range reading is then an
    # over-current too: the bridge is switched off, never driven open loop into a short); the nominal supply lies
    # inside the bus-voltage sense range
    if (params_check(params, meta) != 0 or crc_of_params(params, meta) != (int(params_crc) & 0xFFFFFFFF)
            or not (_2 * params.mr_fmr_quad * params.cur_max_a + params.mr_fmr_lin >= _0)
            or not (params.fs_oc_a > params.cur_max_a and params.fs_oc_a <= params.sns_cur_max_a)
            or not (params.cur_vbus_v >= params.sns_vbus_min_v and params.cur_vbus_v <= params.sns_vbus_max_v)):
        s.faults |= FAULT_PARAM
        s.p = defaults_from(meta)  # never run on an unchecked set: the defaults are known good
    if not lut_valid(lut):
        s.faults |= FAULT_LUT
    s.dt_s = _1 / s.p.ctl_rate_hz
    s.scheme = s.p.ctl_scheme
    s.vbus_use_V = s.p.cur_vbus_v
    s.i_reach_A = s.p.cur_max_a
    if s.faults != 0:
        s.mode = MODE_FAULT
    return s


def supervise(s: State, inp: Inputs) -> None:
    """Input checks: range and finiteness, and staleness of each message."""
    p = s.p
    s.sensors_age = 0 if (inp.fresh & FRESH_SENSORS) else age_step(s.sensors_age)
    s.aux_age = 0 if (inp.fresh & FRESH_AUX) else age_step(s.aux_age)
    s.vehicle_age = age_step(s.vehicle_age)
    if s.sensors_age > p.fs_stale_ticks:
        s.faults |= FAULT_STALE
    if s.aux_age > p.fs_stale_ticks:
        s.faults |= FAULT_STALE_AUX
    if inp.fresh & FRESH_SENSORS:
        if not is_finite(inp.load_N) or abs(inp.load_N) > p.sns_load_max_n:
            s.faults |= FAULT_LOAD
        if not is_finite(inp.stroke_m) or inp.stroke_m < _STROKE_MIN_M or inp.stroke_m > p.sns_stroke_max_m:
            s.faults |= FAULT_STROKE
        if not is_finite(inp.seat_accel_ms2) or abs(inp.seat_accel_ms2) > p.sns_acc_max_ms2:
            s.faults |= FAULT_ACCEL
    if inp.fresh & FRESH_AUX:
        v = inp.bus_voltage_V
        if not is_finite(inp.coil_current_A) or abs(inp.coil_current_A) > p.sns_cur_max_a:
            s.faults |= FAULT_CURRENT
        # a short (coil, lead or bridge) reads high: also beyond the sensor's range, where CURRENT is set too
        if is_finite(inp.coil_current_A) and abs(inp.coil_current_A) > p.fs_oc_a:
            s.faults |= FAULT_OVERCURRENT
        s.vbus_ok = int(is_finite(v) and v >= p.sns_vbus_min_v and v <= p.sns_vbus_max_v)
        if s.vbus_ok:
            s.vbus_use_V = v
            if v < p.fs_vbus_low * p.cur_vbus_v:
                s.faults |= FAULT_SUPPLY
        else:
            # no usable reading (not available, a broken sense line at 0 V): the last valid one (or CUR_VBUS_V)
            # stands, so a lost reading never starves the coil
            s.faults |= FAULT_SUPPLY
    if inp.fresh & FRESH_VEHICLE:
        sink = (inp.vehicle_flags & VEH_SINK_VALID) != 0
        mass = (inp.vehicle_flags & VEH_MASS_VALID) != 0
        ok = True
        if sink and (not is_finite(inp.sink_rate_m_s) or inp.sink_rate_m_s < _0
                     or inp.sink_rate_m_s > p.veh_sink_max_ms):
            ok = False
        if mass and (not is_finite(inp.vehicle_mass_kg) or inp.vehicle_mass_kg < _VEH_MASS_MIN
                     or inp.vehicle_mass_kg > _VEH_MASS_MAX):
            ok = False
        if not ok:
            s.faults |= FAULT_VEHICLE  # its data is ignored; the configured values stand
        elif s.mode <= MODE_ARMED:
            if sink:
                s.vehicle_sink_m_s = inp.sink_rate_m_s
                s.have_vehicle_sink = 1
                s.vehicle_age = 0
            if mass:
                s.vehicle_mass_kg = inp.vehicle_mass_kg
                s.have_vehicle_mass = 1


def estimate(s: State, inp: Inputs) -> None:
    """Stroke rate, free-fall time, frozen-sensor detection (on fresh, valid SENSORS only)."""
    p = s.p
    if s.have_prev:
        raw_rate = (inp.stroke_m - s.prev_stroke_m) / s.dt_s
        s.rate_m_s = s.rate_m_s + p.est_rate_alpha * (raw_rate - s.rate_m_s)
    s.have_prev = 1
    s.prev_stroke_m = inp.stroke_m
    if s.mode == MODE_STROKING:
        # a live load cell never repeats bit for bit; a stroke may stand still, but not under a load
        # well above what holds it at rest
        s.load_frozen_count = age_step(s.load_frozen_count) if inp.load_N == s.last_load_N else 0
        s.stroke_frozen_count = (age_step(s.stroke_frozen_count)
                                 if (inp.stroke_m == s.last_stroke_m and inp.load_N > p.mr_preload_n + p.fs_moving_n)
                                 else 0)
        if s.load_frozen_count >= p.fs_frozen_ticks or s.stroke_frozen_count >= p.fs_frozen_ticks:
            s.faults |= FAULT_FROZEN
    s.last_load_N = inp.load_N
    s.last_stroke_m = inp.stroke_m
    if s.mode <= MODE_ARMED:
        # a free fall ends only when the reading stays above the level for IMP_HOLD ticks, so
        # accelerometer noise does not cut it into pieces
        if inp.seat_accel_ms2 < p.est_ff_ms2:
            s.free_fall_run_s = s.free_fall_run_s + s.dt_s
            s.above_count = 0
        elif s.free_fall_run_s > _0:
            # counted as falling until the reading has stayed up IMP_HOLD ticks; those ticks come off
            s.free_fall_run_s = s.free_fall_run_s + s.dt_s
            s.above_count = s.above_count + 1 if s.above_count < _U8_MAX else _U8_MAX
            if s.above_count >= p.imp_hold:
                s.free_fall_s = s.free_fall_run_s - F32(s.above_count) * s.dt_s  # the fall ended
                s.free_fall_run_s = _0
                s.free_fall_age = 0
        s.free_fall_age = age_step(s.free_fall_age)


def latch_impact(s: State) -> None:
    """The drop velocity and mass are latched at impact."""
    p = s.p
    s.mass_kg = (s.vehicle_mass_kg if s.have_vehicle_mass else p.est_mass_kg) + p.ctl_seat_mass_kg
    if s.have_vehicle_sink and s.vehicle_age <= p.veh_timeout:
        s.v0_m_s = s.vehicle_sink_m_s
        s.v0_source = V0_VEHICLE
    elif ((s.free_fall_run_s - F32(s.above_count) * s.dt_s if s.free_fall_run_s > _0 else s.free_fall_s)
          >= p.est_ff_min_s
          and (s.free_fall_run_s > _0 or s.free_fall_age <= (2 * p.imp_hold + 2) & _U16_MAX)):
        # a fall still running at the trigger, or one that just ended: the speed at its end, less what
        # a crush pad took first (drop-tower fixture)
        fall_s = s.free_fall_run_s - F32(s.above_count) * s.dt_s if s.free_fall_run_s > _0 else s.free_fall_s
        fall = p.est_ff_gain * G_MS2 * fall_s
        squared = fall * fall - _2 * p.est_ff_hc_j / s.mass_kg
        if squared < _0:
            squared = _0
        s.v0_m_s = np.sqrt(squared)
        s.v0_source = V0_FREE_FALL
    else:
        s.v0_m_s = p.est_onset_gain * s.rate_m_s
        s.v0_source = V0_ONSET
    s.integral_kN_s = _0
    s.mass_meas_kg = s.mass_kg
    s.ttc_yield_N = yield_force_N(p, table_current_A(s))
    # the table plans the whole stroke from its start: with much of it used (a restart mid-stroke) the closed-loop
    # law stops the seat on what is left
    s.ttc_closed = int(s.stroke_ok_m > p.ttc_replan_m)
    s.settle_count = 0
    s.settle_ref_m = s.stroke_ok_m


def watch_coil(s: State) -> None:
    """Open coil: on each fresh, valid current reading, the drive of the last tick (its duty on the bus voltage,
    over the coil resistance) would have pushed >= 4 FS_OPEN_A while the reading stays below FS_OPEN_A. A healthy
    coil driven so passes FS_OPEN_A within L/R ln(4/3) (2.4 ms); FS_OPEN_READS such readings in a row cannot be
    one."""
    p = s.p
    drive_A = s.prev_duty * s.vbus_use_V / p.cur_r_ohm
    if not s.vbus_ok:
        return  # the drive is not known (a dead supply reads as no voltage): no verdict, the count holds
    if drive_A >= _4 * p.fs_open_a and abs(s.current_ok_A) < p.fs_open_a:
        s.open_count = age_step(s.open_count)
        if s.open_count >= p.fs_open_reads:
            s.faults |= FAULT_COIL_OPEN
    else:
        s.open_count = 0


def advance_mode(s: State, inp: Inputs, sensors_ok: bool) -> None:
    p = s.p
    if (s.faults & FAULTS_CRITICAL) != 0:
        s.mode = MODE_FAULT
        return
    if s.mode == MODE_BOOT:
        if sensors_ok:
            s.mode = MODE_ARMED
    elif s.mode == MODE_ARMED:
        trigger = sensors_ok and (inp.seat_accel_ms2 > p.imp_accel_ms2 or s.rate_m_s > p.imp_rate_ms)
        s.trigger_count = ((s.trigger_count + 1 if s.trigger_count < _U8_MAX else _U8_MAX) if trigger else 0)
        if s.trigger_count >= p.imp_hold:
            s.mode = MODE_STROKING
            latch_impact(s)
    elif s.mode == MODE_STROKING:
        # settled when the stroke has moved less than SET_RATE_MS x SET_TICKS ticks since the count began:
        # a window on the stroke itself, which a quantised sensor's rate estimate would keep resetting
        if abs(s.stroke_ok_m - s.settle_ref_m) < p.set_rate_ms * F32(p.set_ticks) * s.dt_s:
            s.settle_count = age_step(s.settle_count)
        else:
            s.settle_ref_m = s.stroke_ok_m
            s.settle_count = 0
        if s.settle_count >= p.set_ticks:
            s.mode = MODE_SETTLED


def force_feedback_A(s: State, target_N, out: Outputs) -> np.float32:
    """Force feedback (CSLC, OC): feedforward through the inverse yield model, PI on the load error in
    kN, integration stopped while the output is clamped and the error would push it further."""
    p = s.p
    yield_ff = target_N - viscous_force_N(p, s.rate_m_s) - p.mr_preload_n
    pre = current_for_yield_A(p, yield_ff)
    error_kN = (target_N - s.load_ok_N) * _MILLI
    raw = pre + p.ff_g1 * error_kN + p.ff_g2 * s.integral_kN_s
    current = clampf(raw, _0, s.i_reach_A)
    if raw == current or (raw > current and error_kN < _0) or (raw < current and error_kN > _0):
        s.integral_kN_s = s.integral_kN_s + error_kN * s.dt_s
    out.force_target_N = target_N
    out.yield_cmd_N = yield_ff
    return current


def closed_loop_ttc_A(s: State, out: Outputs) -> np.float32:
    """Closed-loop TTC: the constant yield force that stops the seat, moving at the measured rate, in
    the stroke that is left (mean viscous force a v^2/2 + 2 b v/3) and the accumulator pre-charge,
    rate limited; at most the yield of the current the supply can reach."""
    p = s.p
    max_yield = yield_force_N(p, s.i_reach_A)
    left = p.ctl_stroke_m - s.stroke_ok_m
    v = s.rate_m_s
    if left < p.ttc_min_left_m:
        left = p.ttc_min_left_m
    if v < _0:
        v = _0
    if p.ttc_mass_meas != 0 and s.accel_ok_ms2 > _0_5 * G_MS2 and s.load_ok_N > _0:
        # one body on the absorber: its mass is the load over the specific force the seat feels
        s.mass_meas_kg = s.mass_meas_kg + p.est_rate_alpha * (s.load_ok_N / s.accel_ok_ms2 - s.mass_meas_kg)
    need = ((s.mass_meas_kg if p.ttc_mass_meas != 0 else s.mass_kg) * (v * v / (_2 * left) + G_MS2)
            - (p.mr_fv_quad * v * v * _0_5 + p.mr_fv_lin * v * _TWO_THIRDS) - p.mr_preload_n)
    need = clampf(need, _0, max_yield)
    step = p.ttc_rate_n_s * s.dt_s
    if v > p.set_rate_ms:
        s.ttc_yield_N = s.ttc_yield_N + clampf(need - s.ttc_yield_N, -step, step)
    else:
        # (nearly) stopped: hold the seat where it is against its weight and the accumulator, with a margin
        hold = clampf(_1_5 * abs(s.mass_kg * G_MS2 - p.mr_preload_n), _0, max_yield)
        if s.ttc_yield_N < hold:
            s.ttc_yield_N = hold
    out.yield_cmd_N = s.ttc_yield_N
    return current_for_yield_A(p, s.ttc_yield_N)


def _table(s: State) -> Lut:
    """The lookup table, there whenever it is read: a missing one latches FAULT_LUT at init, so the mode
    never leaves FAULT (the C always has MRS_LUT)."""
    if s.lut is None:
        raise RuntimeError("the lookup table was read but none is loaded (FAULT_LUT should hold the mode)")
    return s.lut


def table_current_A(s: State) -> np.float32:
    """The table's current for the latched drop, scaled by TTC_SCALE (x 1.0 is exact: the table as it is)."""
    return lut_current_A(_table(s), s.v0_m_s, s.mass_kg) * s.p.ttc_scale


def fallback_A(s: State) -> np.float32:
    if s.p.fs_mode == 1 and s.v0_source != V0_NONE and (s.faults & FAULT_LUT) == 0:
        return table_current_A(s)
    return s.p.fs_fallback_a


def scheme_current_A(s: State, out: Outputs) -> np.float32:
    p = s.p
    if s.mode in (MODE_ARMED, MODE_SETTLED):
        return p.ctl_armed_a  # the standby current holds the seat before and after the stroke
    if s.mode == MODE_FAULT:
        return fallback_A(s)
    if s.mode != MODE_STROKING:
        return _0  # BOOT
    if s.scheme == SCHEME_FIXED:
        return p.ctl_fixed_a
    if s.scheme == SCHEME_CSLC:
        return force_feedback_A(s, p.ff_limit_n, out)
    if s.scheme == SCHEME_OC:
        m = s.mass_kg
        target = (_0_5 * m * s.v0_m_s * s.v0_m_s + m * G_MS2 * p.ctl_stroke_m) / p.ctl_stroke_m
        return force_feedback_A(s, target, out)
    if s.scheme == SCHEME_TTC:
        current = table_current_A(s)
        if (s.faults & FAULT_SUPPLY) != 0 and current > s.i_reach_A:
            s.ttc_closed = 1  # the table's current is out of reach: re-plan on the stroke left, for good
        if s.ttc_closed:
            return closed_loop_ttc_A(s, out)
        out.yield_cmd_N = yield_force_N(p, current)
        return current
    if s.scheme == SCHEME_TTC_CLOSED:
        return closed_loop_ttc_A(s, out)
    return _0  # passive


def current_loop_duty(s: State, target_A) -> np.float32:
    """Coil current loop: slew-limited command up to the reachable current, feedforward R I / V_bus on the
    measured bus voltage plus PI on the current error; open loop on the feedforward alone when the current
    sensor cannot be trusted."""
    p = s.p
    step = p.cur_slew_a_s * s.dt_s
    target = clampf(target_A, _0, s.i_reach_A)
    feedforward = _0  # a dead bus (0 V) moves no current whatever the duty
    s.current_cmd_A = s.current_cmd_A + clampf(target - s.current_cmd_A, -step, step)
    if s.vbus_use_V > _0:
        feedforward = p.cur_r_ohm * s.current_cmd_A / s.vbus_use_V
    if (s.faults & (FAULT_CURRENT | FAULT_STALE_AUX)) == 0:
        error = s.current_cmd_A - s.current_ok_A
        raw = feedforward + p.cur_kp * error + p.cur_ki * s.current_integral
        duty = clampf(raw, -_1, _1)
        if raw == duty or (raw > duty and error < _0) or (raw < duty and error > _0):
            s.current_integral = s.current_integral + error * s.dt_s
        return duty
    return clampf(feedforward, -_1, _1)


def flag_faults(s: State, bits: int) -> None:
    """mrs_flag_faults: latch fault bits the port detects outside the core (STORE, RESET after init); a critical
    bit puts the core in FAULT at the next step."""
    s.faults = (s.faults | int(bits)) & _U16_MAX


def step(s: State, inp: Inputs) -> Outputs:
    """mrs_step: one control tick."""
    out = Outputs()
    with np.errstate(all="ignore"):  # inf - inf, overflow: IEEE results as in C, without warnings
        supervise(s, inp)
        reach_A = s.vbus_use_V / s.p.cur_r_ohm
        s.i_reach_A = reach_A if reach_A < s.p.cur_max_a else s.p.cur_max_a
        sensors_ok = ((inp.fresh & FRESH_SENSORS) != 0
                      and (s.faults & (FAULT_LOAD | FAULT_STROKE | FAULT_ACCEL)) == 0)
        if sensors_ok:
            s.load_ok_N = inp.load_N
            s.stroke_ok_m = inp.stroke_m
            s.accel_ok_ms2 = inp.seat_accel_ms2
            estimate(s, inp)
        if (inp.fresh & FRESH_AUX) != 0 and (s.faults & FAULT_CURRENT) == 0:
            s.current_ok_A = inp.coil_current_A
            watch_coil(s)
        advance_mode(s, inp, sensors_ok)
        out.force_target_N = _0
        out.yield_cmd_N = _0
        if (s.faults & (FAULT_COIL_OPEN | FAULT_OVERCURRENT)) != 0:
            # the driver's safe state: H-bridge off (an open coil takes no current, a short must get none)
            s.current_cmd_A = _0
            s.current_integral = _0
            out.duty = _0
        else:
            out.duty = current_loop_duty(s, scheme_current_A(s, out))
        s.prev_duty = out.duty
    out.current_cmd_A = s.current_cmd_A
    out.v0_est_m_s = s.v0_m_s
    out.mass_est_kg = s.mass_kg
    out.faults = s.faults
    out.mode = s.mode
    out.v0_source = s.v0_source
    out.scheme = s.scheme
    return out
