"""Unit tests of the float32 Python mirror of the firmware core (host/mrseat/control), without the C.

The back-to-back comparison with the compiled C is elsewhere; here the mirror's own behaviour is
checked: the yield-model inverse, the lookup table, the mode machine on a synthetic drop, the v0
sources, the fault paths and fallbacks, anti-windup, the slew limit, and a few invariants under
hypothesis (including arbitrary float inputs, NaN and infinities among them).
"""
from __future__ import annotations

import dataclasses
import itertools
import re
import struct
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from mrseat.config import REPO_ROOT
from mrseat.control import core
from mrseat.control.core import Inputs, Outputs
from mrseat.control.lut import Lut, axis_locate, lut_crc, lut_current_A, lut_valid
from mrseat.control.params import FIELDS, Params, check, load_defaults, load_metadata, params_crc

F32 = np.float32
SENSORS_AUX = core.FRESH_SENSORS | core.FRESH_AUX


# ----------------------------------------------------------------------------------------------
# fixtures and helpers


@pytest.fixture(scope="module")
def meta():
    return load_metadata()


@pytest.fixture(scope="module")
def base(meta):
    return load_defaults()


def _ff(s, inputs, target, out):
    """force_feedback_A on a tick whose SENSORS passed the checks (mrs_step copies them first)."""
    s.load_ok_N = inputs.load_N
    return core.force_feedback_A(s, target, out)


def _duty(s, measured_A, target_A):
    s.current_ok_A = F32(measured_A)
    return core.current_loop_duty(s, target_A)


def _cttc(s, inputs, out):
    s.stroke_ok_m = inputs.stroke_m
    return core.closed_loop_ttc_A(s, out)


def make_lut(crc=None) -> Lut:
    """A smooth synthetic table: v0 1..12 m/s step 0.5 (23 rows), mass 60..180 kg step 10 (13 columns)."""
    v = 1.0 + 0.5 * np.arange(23)
    m = 60.0 + 10.0 * np.arange(13)
    grid = np.clip(0.2 + 0.02 * v[:, None] ** 1.5 * (m[None, :] / 100.0) + 0.001 * m[None, :], 0.0, 6.0)
    return Lut.build(1.0, 0.5, 60.0, 10.0, grid, crc=crc)


LUT = make_lut()


def start(params: Params, lut: Lut | None = LUT, crc: int | None = None) -> core.State:
    return core.init(params, params_crc(params) if crc is None else crc, lut)


def drop(n=900, v0=6.0, ff_ticks=300, accel_spike=True, stroke_max=0.15, vehicle=None, noise=True):
    """A synthetic drop at 2 kHz: free fall (accelerometer ~0) for ff_ticks, an impact spike, the stroke
    rising at a constant deceleration to stroke_max then constant; the load alternates by 1 N so it is
    never bit-for-bit frozen (noise=False makes it constant)."""
    rows = []
    stroke, speed = 0.0, v0
    decel = v0 * v0 / (2.0 * stroke_max)
    for k in range(n):
        t = k - ff_ticks
        wiggle = float(k % 2) if noise else 0.0
        if t < 0:
            accel, load = 0.05, 50.0 + wiggle
        else:
            accel = 200.0 if (accel_spike and t < 20) else 9.81
            if speed > 0.0:
                stroke += speed / 2000.0
                speed = max(0.0, speed - decel / 2000.0)
            load = (9000.0 if speed > 0.0 else 1000.0) + wiggle
        fresh, sink, mass, flags = SENSORS_AUX, 0.0, 0.0, 0
        if vehicle is not None and k % 20 == 0:
            fresh |= core.FRESH_VEHICLE
            sink, mass, flags = vehicle
        rows.append(Inputs(load, stroke, accel, 0.0, sink, mass, fresh, flags, bus_voltage_V=70.0))
    return rows


COIL_L_H, COIL_R_OHM, VBUS_V = 0.1, 12.0, 70.0  # the coil of config/ (tau = L/R = 8.3 ms) on the nominal bus


def coil_step(current_A: float, duty: float, dt_s: float = 1.0 / 2000.0, vbus_V: float = VBUS_V) -> float:
    """One tick of a healthy coil, L di/dt = duty V - R i, solved exactly over the tick (duty held)."""
    steady = float(duty) * vbus_V / COIL_R_OHM
    return steady + (current_A - steady) * float(np.exp(-dt_s * COIL_R_OHM / COIL_L_H))


def run(state: core.State, rows, coil: bool = True) -> list[Outputs]:
    """Step through rows. With coil, a row whose coil current is 0.0 reads what a healthy coil driven by the
    duties so far carries (a row given another value, NaN included, is sent as it is): an open loop on a coil
    current of 0 would be an open coil (COIL_OPEN)."""
    outs = []
    current = 0.0
    for r in rows:
        if coil and r.coil_current_A == 0.0:
            r = dataclasses.replace(r, coil_current_A=current)
        out = core.step(state, r)
        outs.append(out)
        current = coil_step(current, out.duty)
    return outs


def modes(outs) -> list[int]:
    """The sequence of distinct modes, in order."""
    seq = []
    for o in outs:
        if not seq or seq[-1] != o.mode:
            seq.append(o.mode)
    return seq


def assert_float32_state(state: core.State, outs=()):
    for f in dataclasses.fields(state):
        value = getattr(state, f.name)
        if f.name in ("p", "lut"):
            continue
        assert isinstance(value, (int, np.float32)) and not isinstance(value, bool), (f.name, type(value))
        if f.type in ("np.float32",):
            assert isinstance(value, np.float32), f.name
    for o in outs:
        for name in ("duty", "current_cmd_A", "yield_cmd_N", "force_target_N", "v0_est_m_s", "mass_est_kg"):
            assert isinstance(getattr(o, name), np.float32), name


# ----------------------------------------------------------------------------------------------
# parameters


def test_fields_follow_params_toml_and_the_c_struct(meta):
    assert [(m.name.lower(), m.type) for m in meta] == list(FIELDS)
    header = (REPO_ROOT / "firmware/gen/mrs_params_gen.h").read_text()  # the struct, generated
    body = header[header.index("typedef struct {"):header.index("} mrs_params_t;")]
    c_types = {"float": "f32", "uint8_t": "u8", "uint16_t": "u16"}
    struct_fields = [(name, c_types[ctype]) for ctype, name in re.findall(r"^\s*(\w+)\s+(\w+);", body, re.M)]
    assert struct_fields == list(FIELDS)
    assert [f.name for f in dataclasses.fields(Params)] == [name for name, _ in FIELDS]


def test_defaults_types_check_and_crc(base, meta):
    for name, ctype in FIELDS:
        value = getattr(base, name)
        assert isinstance(value, np.float32) if ctype == "f32" else type(value) is int
    assert base.ctl_rate_hz == F32(2000.0) and base.imp_hold == 4
    assert check(base, meta) == 0
    data = b"".join(struct.pack("<f", float(F32(getattr(base, name)))) for name, _ in FIELDS)
    assert params_crc(base) == zlib.crc32(data) == params_crc(base, meta)
    assert params_crc(base, [m.name for m in meta]) == params_crc(base)
    assert params_crc(base.replace(ff_g1=F32(0.75) + F32(1e-7))) != params_crc(base)
    # first out-of-range parameter, 1-based; NaN and inf are out of range
    index = [m.name for m in meta].index("IMP_HOLD")
    assert check(base.replace(imp_hold=0), meta) == index + 1
    assert check(base.replace(ctl_rate_hz=float("nan")), meta) == 1
    assert check(base.replace(ctl_rate_hz=float("inf"), imp_hold=0), meta) == 1
    assert check(base.replace(veh_timeout=60001), meta) == len(meta)
    # the bounds are compared as float32
    low = F32([m for m in meta if m.name == "TTC_MIN_LEFT_M"][0].min)
    assert check(base.replace(ttc_min_left_m=low), meta) == 0
    assert check(base.replace(ttc_min_left_m=np.nextafter(low, F32(0))), meta) != 0


def test_params_from_dict_either_case_and_type_limits(base):
    values = {name.upper(): value for name, value in base.as_dict().items()}
    assert Params.from_dict(values) == base
    assert Params.from_dict(base.as_dict()) == base
    with pytest.raises(KeyError):
        Params.from_dict({k: v for k, v in values.items() if k != "FF_G1"})
    with pytest.raises(KeyError):
        Params.from_dict({**values, "NOPE": 1.0})
    with pytest.raises(ValueError):
        base.replace(imp_hold=256)
    with pytest.raises(ValueError):
        base.replace(set_ticks=1.5)


def test_bad_parameter_set_or_crc_starts_in_fault_on_the_defaults(base):
    odd = base.replace(ff_g1=3.0, imp_hold=0)
    s = start(odd)
    assert s.faults == core.FAULT_PARAM and s.mode == core.MODE_FAULT
    assert s.p == base and s.dt_s == F32(1.0) / F32(2000.0)
    s = start(base.replace(ff_g1=3.0), crc=params_crc(base))
    assert s.faults == core.FAULT_PARAM and s.p.ff_g1 == base.ff_g1
    s = start(base)
    assert s.faults == 0 and s.mode == core.MODE_BOOT and s.p == base


# ----------------------------------------------------------------------------------------------
# yield model


def test_current_for_yield_inverts_the_yield_model(base):
    p = base
    for current in np.linspace(0.0, float(p.cur_max_a), 56, dtype=np.float32):
        force = core.yield_force_N(p, current)
        back = core.current_for_yield_A(p, force)
        assert isinstance(back, np.float32)
        assert abs(float(back) - float(current)) <= 2e-6 * max(1.0, float(current))
    assert core.current_for_yield_A(p, F32(-100.0)) == F32(0.0)
    assert core.current_for_yield_A(p, F32(1e9)) == p.cur_max_a
    assert core.current_for_yield_A(p, F32(0.0)) == F32(0.0)


def test_viscous_force_is_even_in_speed(base):
    assert core.viscous_force_N(base, F32(-2.0)) == core.viscous_force_N(base, F32(2.0))
    expected = (base.mr_fv_quad * F32(2.0) + base.mr_fv_lin) * F32(2.0)
    assert core.viscous_force_N(base, 2.0) == expected


# ----------------------------------------------------------------------------------------------
# lookup table


def test_lut_crc_and_validity():
    lut = make_lut()
    n = lut.n_v * lut.n_m
    data = struct.pack("<HH", lut.n_v, lut.n_m) + struct.pack("<4f", 1.0, 0.5, 60.0, 10.0) + \
        lut.current_A[:n].astype("<f4").tobytes()
    assert lut.crc == lut_crc(lut) == zlib.crc32(data)
    assert lut_valid(lut)
    assert not lut_valid(None)
    assert not lut_valid(make_lut(crc=lut.crc ^ 1))
    grid = lut.grid().copy()
    for bad in (np.nan, np.inf, -0.1, 6.01):
        changed = grid.copy()
        changed[3, 4] = bad
        assert not lut_valid(Lut.build(1.0, 0.5, 60.0, 10.0, changed))
    assert not lut_valid(Lut.build(1.0, 0.0, 60.0, 10.0, grid))
    assert not lut_valid(Lut.build(1.0, 0.5, 60.0, np.inf, grid))
    assert not lut_valid(Lut.build(1.0, 0.5, 60.0, 10.0, grid[:1]))
    assert not lut_valid(Lut.build(1.0, 0.5, 60.0, 10.0, np.zeros((33, 2))))


def test_lut_exact_at_nodes_and_linear_between():
    lut = LUT
    grid = lut.grid()
    for iv in range(lut.n_v):
        for im in range(lut.n_m):
            v0 = F32(1.0) + F32(0.5) * F32(iv)
            mass = F32(60.0) + F32(10.0) * F32(im)
            assert lut_current_A(lut, v0, mass) == grid[iv, im]
    for iv, im in ((0, 0), (5, 7), (21, 11)):
        v0 = F32(1.0 + 0.5 * iv + 0.25)
        mass = F32(60.0 + 10.0 * im)
        assert float(lut_current_A(lut, v0, mass)) == pytest.approx(0.5 * (grid[iv, im] + grid[iv + 1, im]), abs=1e-6)
        v0 = F32(1.0 + 0.5 * iv)
        mass = F32(60.0 + 10.0 * im + 2.5)
        expected = grid[iv, im] + 0.25 * (grid[iv, im + 1] - grid[iv, im])
        assert float(lut_current_A(lut, v0, mass)) == pytest.approx(expected, abs=1e-6)
        corner = lut_current_A(lut, F32(1.0 + 0.5 * iv + 0.25), F32(60.0 + 10.0 * im + 5.0))
        mean = grid[iv:iv + 2, im:im + 2].mean()
        assert float(corner) == pytest.approx(mean, abs=1e-6)
    # clamped outside the grid, including the top node (index n - 2, fraction 1)
    assert lut_current_A(lut, F32(-5.0), F32(0.0)) == grid[0, 0]
    assert lut_current_A(lut, F32(100.0), F32(1000.0)) == grid[-1, -1]
    assert axis_locate(F32(12.0), F32(1.0), F32(0.5), 23) == (21, F32(1.0))
    assert axis_locate(F32(np.inf), F32(1.0), F32(0.5), 23) == (21, F32(1.0))
    assert axis_locate(F32(np.nan), F32(1.0), F32(0.5), 23)[0] == 0  # UB in C; 0 on both targets


def test_lut_from_toml(tmp_path):
    text = """[grid]
v0_min = 1.0
v0_step = 0.5
n_v = 2
mass_min = 40.0
mass_step = 10.0
n_m = 3

[table]
current_A = [
  [0.1, 0.2, 0.3],
  [0.4, 0.5, 0.6],
]
"""
    path = tmp_path / "ttc_table.toml"
    path.write_text(text)
    lut = Lut.from_toml(path)
    assert (lut.n_v, lut.n_m) == (2, 3) and lut_valid(lut)
    assert lut.current_A[4] == F32(0.5) and lut.current_A.dtype == np.float32
    assert lut_current_A(lut, F32(1.25), F32(40.0)) == F32(0.1) + (F32(0.4) - F32(0.1)) * F32(0.5)


def test_the_repository_table_is_valid():
    lut = Lut.from_toml(REPO_ROOT / "config/controller/ttc_table.toml")
    assert lut_valid(lut)


# ----------------------------------------------------------------------------------------------
# small helpers


def test_helpers():
    assert core.age_step(0) == 1 and core.age_step(0xFFFE) == 0xFFFF and core.age_step(0xFFFF) == 0xFFFF
    assert core.is_finite(F32(1.0)) and not core.is_finite(F32(np.nan))
    with np.errstate(all="ignore"):
        assert not core.is_finite(F32(np.inf)) and not core.is_finite(F32(-np.inf))
    assert core.clampf(F32(2.0), F32(0.0), F32(1.0)) == F32(1.0)
    assert core.clampf(F32(-2.0), F32(0.0), F32(1.0)) == F32(0.0)
    assert core.clampf(F32(np.nan), F32(0.0), F32(1.0)) == F32(0.0)  # as in C: NaN goes to the lower bound
    assert core.FAULTS_CRITICAL == 0x8DFF  # all but VEHICLE, SUPPLY, STORE and RESET


# ----------------------------------------------------------------------------------------------
# mode machine and v0 sources


def test_drop_boot_armed_stroking_settled_with_free_fall_v0(base):
    s = start(base)
    rows = drop()
    outs = run(s, rows)
    assert modes(outs) == [core.MODE_ARMED, core.MODE_STROKING, core.MODE_SETTLED]
    assert outs[0].mode == core.MODE_ARMED  # first valid sensors
    first_stroking = next(k for k, o in enumerate(outs) if o.mode == core.MODE_STROKING)
    assert first_stroking == 300 + base.imp_hold - 1  # the spike starts at tick 300
    assert all(o.faults == 0 for o in outs)
    last = outs[-1]
    assert last.v0_source == core.V0_FREE_FALL
    # 300 ticks below EST_FF_MS2: free_fall_s = 300 dt; v0 = gain g t_ff
    assert float(s.free_fall_s) == pytest.approx(300 / 2000.0, rel=1e-5)
    assert last.v0_est_m_s == base.est_ff_gain * core.G_MS2 * s.free_fall_s
    assert last.mass_est_kg == base.est_mass_kg + base.ctl_seat_mass_kg
    # TTC (default scheme): the lookup current while stroking, 0 once settled
    stroking = outs[first_stroking + 10]
    assert stroking.yield_cmd_N == core.yield_force_N(base, lut_current_A(LUT, last.v0_est_m_s, last.mass_est_kg))
    assert last.current_cmd_A == F32(0.0)
    assert_float32_state(s, outs)


def test_free_fall_gain_and_crush_pad_energy(base):
    p = base.replace(est_ff_gain=0.81, est_ff_hc_j=20.0)
    s = start(p)
    out = run(s, drop())[-1]
    fall = p.est_ff_gain * core.G_MS2 * s.free_fall_s
    assert out.v0_source == core.V0_FREE_FALL
    assert out.v0_est_m_s == np.sqrt(fall * fall - F32(2.0) * p.est_ff_hc_j / s.mass_kg)
    assert float(out.v0_est_m_s) == pytest.approx(np.sqrt((0.81 * 9.81 * 0.15) ** 2 - 40 / 108.9), rel=1e-5)
    # more pad energy than the fall gave: v0 = 0, not NaN
    s = start(p.replace(est_ff_hc_j=5000.0))
    assert run(s, drop())[-1].v0_est_m_s == F32(0.0)


def test_free_fall_is_not_cut_by_short_spikes(base):
    hold = base.imp_hold
    rows = drop()
    for k in range(100, 100 + hold - 1):  # IMP_HOLD - 1 ticks above EST_FF_MS2: still one fall
        rows[k] = dataclasses.replace(rows[k], seat_accel_ms2=5.0)
    s = start(base)
    run(s, rows)
    # short spikes count as falling: noise must not shorten the fall (that would bias v0 low)
    assert float(s.free_fall_s) == pytest.approx(300 / 2000.0, rel=1e-5)
    rows = drop()
    for k in range(100, 100 + hold):  # IMP_HOLD ticks above: the fall ends there, a new one starts
        rows[k] = dataclasses.replace(rows[k], seat_accel_ms2=5.0)
    s = start(base)
    run(s, rows)
    assert float(s.free_fall_s) == pytest.approx((300 - 100 - hold) / 2000.0, rel=1e-5)


def test_onset_v0_without_free_fall(base):
    # no free fall, no spike: the stroke-rate trigger latches v0 = onset gain x rate
    rows = drop(ff_ticks=400, accel_spike=False, v0=3.0)
    for r in rows:
        if r.seat_accel_ms2 < F32(1.0):
            r.seat_accel_ms2 = F32(9.81)
    p = base.replace(est_onset_gain=1.2)
    s = start(p)
    rate_at_latch = None
    for r in rows:
        before = s.mode
        out = core.step(s, r)
        if before == core.MODE_ARMED and out.mode == core.MODE_STROKING:
            rate_at_latch = s.rate_m_s
    assert rate_at_latch is not None
    assert out.v0_source == core.V0_ONSET
    assert out.v0_est_m_s == p.est_onset_gain * rate_at_latch
    assert float(rate_at_latch) == pytest.approx(3.0 * (1 - 0.5 ** 4), rel=0.02)  # the speed falls a little meanwhile


def test_vehicle_v0_and_mass(base):
    s = start(base.replace(ctl_seat_mass_kg=12.0))
    out = run(s, drop(vehicle=(7.0, 90.0, core.VEH_SINK_VALID | core.VEH_MASS_VALID)))[-1]
    assert out.v0_source == core.V0_VEHICLE and out.v0_est_m_s == F32(7.0)
    assert out.mass_est_kg == F32(90.0) + F32(12.0)
    assert out.faults == 0
    # mass only: the free-fall v0 with the vehicle mass
    s = start(base)
    out = run(s, drop(vehicle=(7.0, 90.0, core.VEH_MASS_VALID)))[-1]
    assert out.v0_source == core.V0_FREE_FALL and out.mass_est_kg == F32(90.0)


def test_vehicle_sink_too_old_is_not_used(base):
    rows = drop()
    rows[0] = dataclasses.replace(rows[0], fresh=SENSORS_AUX | core.FRESH_VEHICLE, sink_rate_m_s=7.0,
                                  vehicle_flags=core.VEH_SINK_VALID)
    out = run(start(base), rows)[-1]
    assert out.v0_source == core.V0_FREE_FALL  # 300 ticks > VEH_TIMEOUT


def test_vehicle_out_of_range_sets_its_bit_without_fault_mode(base):
    for sink, mass in ((70.0, 90.0), (-1.0, 90.0), (np.nan, 90.0), (7.0, 5.0), (7.0, np.inf)):
        s = start(base)
        outs = run(s, drop(vehicle=(sink, mass, core.VEH_SINK_VALID | core.VEH_MASS_VALID)))
        assert outs[-1].faults == core.FAULT_VEHICLE
        assert core.MODE_FAULT not in modes(outs)
        assert modes(outs) == [core.MODE_ARMED, core.MODE_STROKING, core.MODE_SETTLED]
        assert outs[-1].v0_source == core.V0_FREE_FALL  # its data ignored
        assert outs[-1].mass_est_kg == base.est_mass_kg


# ----------------------------------------------------------------------------------------------
# faults and fallbacks


def run_with(params, rows, tick, **changes):
    rows = list(rows)
    rows[tick] = dataclasses.replace(rows[tick], **changes)
    s = start(params)
    return s, run(s, rows)


@pytest.mark.parametrize("field, value, bit", [
    ("load_N", np.nan, core.FAULT_LOAD),
    ("load_N", 1e6, core.FAULT_LOAD),
    ("stroke_m", -0.02, core.FAULT_STROKE),
    ("stroke_m", np.inf, core.FAULT_STROKE),
    ("seat_accel_ms2", -np.inf, core.FAULT_ACCEL),
    ("seat_accel_ms2", 2000.0, core.FAULT_ACCEL),
    ("coil_current_A", np.nan, core.FAULT_CURRENT),
    ("coil_current_A", -9.0, core.FAULT_CURRENT | core.FAULT_OVERCURRENT),  # beyond the sensor and FS_OC_A
    ("coil_current_A", 7.0, core.FAULT_OVERCURRENT),  # within the sensor's range, above FS_OC_A
])
def test_bad_input_faults_and_fallback(base, field, value, bit):
    tick = 350  # mid-stroke (the stroke runs from tick 300 to about 400)
    for fs_mode in (0, 1):
        p = base.replace(fs_mode=fs_mode)
        s, outs = run_with(p, drop(), tick, **{field: value})
        assert outs[tick - 1].mode == core.MODE_STROKING and outs[tick - 1].faults == 0
        assert outs[tick].faults == bit and outs[tick].mode == core.MODE_FAULT
        assert modes(outs)[-1] == core.MODE_FAULT and outs[-1].faults == bit
        if bit & core.FAULT_OVERCURRENT:  # the H-bridge off from that tick: no fallback current
            assert all(o.duty == 0.0 and o.current_cmd_A == 0.0 for o in outs[tick:])
            assert s.current_integral == 0.0
            continue
        expected = lut_current_A(LUT, s.v0_m_s, s.mass_kg) if fs_mode == 1 else p.fs_fallback_a
        assert outs[-1].current_cmd_A == expected
        if bit == core.FAULT_CURRENT:  # open loop on the feedforward
            assert outs[-1].duty == p.cur_r_ohm * outs[-1].current_cmd_A / p.cur_vbus_v


def test_fallback_before_impact_is_the_fixed_current(base):
    s, outs = run_with(base.replace(fs_mode=1), drop(), 100, load_N=np.nan)
    assert outs[-1].mode == core.MODE_FAULT and outs[-1].v0_source == core.V0_NONE
    assert outs[-1].current_cmd_A == base.fs_fallback_a


def test_stale_sensors_and_aux(base):
    rows = drop()
    for k in range(200, 200 + base.fs_stale_ticks + 1):
        rows[k] = dataclasses.replace(rows[k], fresh=core.FRESH_AUX)
    outs = run(start(base), rows)
    assert outs[200 + base.fs_stale_ticks - 1].faults == 0
    assert outs[200 + base.fs_stale_ticks].faults == core.FAULT_STALE
    assert outs[-1].mode == core.MODE_FAULT
    rows = drop()
    for k in range(200, 200 + base.fs_stale_ticks + 1):
        rows[k] = dataclasses.replace(rows[k], fresh=core.FRESH_SENSORS)
    outs = run(start(base), rows)
    assert outs[200 + base.fs_stale_ticks].faults == core.FAULT_STALE_AUX
    assert outs[-1].mode == core.MODE_FAULT
    # a gap shorter than FS_STALE_TICKS is fine
    rows = drop()
    for k in range(200, 200 + base.fs_stale_ticks):
        rows[k] = dataclasses.replace(rows[k], fresh=0)
    outs = run(start(base), rows)
    assert outs[-1].faults == 0 and outs[-1].mode == core.MODE_SETTLED


def test_frozen_sensors_while_stroking(base):
    rows = drop()
    for k in range(330, 330 + base.fs_frozen_ticks + 5):
        rows[k] = dataclasses.replace(rows[k], load_N=rows[329].load_N, stroke_m=rows[329].stroke_m)
    outs = run(start(base), rows)
    assert outs[329].mode == core.MODE_STROKING
    assert outs[330 + base.fs_frozen_ticks - 2].faults == 0
    assert outs[330 + base.fs_frozen_ticks - 1].faults == core.FAULT_FROZEN
    assert outs[-1].mode == core.MODE_FAULT


def test_lut_fault_at_init(base):
    s = start(base, lut=None)
    assert s.faults == core.FAULT_LUT and s.mode == core.MODE_FAULT
    outs = run(s, drop(n=50))
    assert outs[-1].current_cmd_A == base.fs_fallback_a  # FS_MODE 1 but no table: the fixed current


# ----------------------------------------------------------------------------------------------
# schemes, anti-windup, slew


@pytest.mark.parametrize("scheme", range(6))
def test_every_scheme_runs_a_drop(base, scheme):
    p = base.replace(ctl_scheme=scheme, ctl_fixed_a=3.0)
    s = start(p)
    outs = run(s, drop())
    assert modes(outs) == [core.MODE_ARMED, core.MODE_STROKING, core.MODE_SETTLED]
    assert all(-1.0 <= o.duty <= 1.0 and 0.0 <= o.current_cmd_A <= p.cur_max_a for o in outs)
    assert all(o.scheme == scheme for o in outs)
    stroking = [o for o in outs if o.mode == core.MODE_STROKING]
    if scheme in (core.SCHEME_CSLC, core.SCHEME_OC):
        assert all(o.force_target_N > 0 for o in stroking)
    if scheme == core.SCHEME_FIXED:
        assert stroking[-1].current_cmd_A == F32(3.0)
    assert_float32_state(s, outs)


def test_force_feedback_and_closed_loop_ttc_take_off_the_preload(base):
    p = base.replace(mr_preload_n=1500.0)
    s = start(p)
    s.mode, s.rate_m_s, s.mass_kg = core.MODE_STROKING, F32(3.0), F32(100.0)
    out = Outputs()
    _ff(s, Inputs(load_N=9000.0, stroke_m=0.05, bus_voltage_V=70.0), p.ff_limit_n, out)
    assert out.yield_cmd_N == p.ff_limit_n - core.viscous_force_N(p, F32(3.0)) - p.mr_preload_n
    s.ttc_yield_N = F32(0.0)
    s0 = start(base)
    s0.mode, s0.rate_m_s, s0.mass_kg, s0.ttc_yield_N = s.mode, s.rate_m_s, s.mass_kg, F32(0.0)
    out0 = Outputs()
    for _ in range(200):  # let the rate limit settle
        _cttc(s, Inputs(stroke_m=0.05, bus_voltage_V=70.0), out)
        _cttc(s0, Inputs(stroke_m=0.05, bus_voltage_V=70.0), out0)
    assert float(out0.yield_cmd_N) - float(out.yield_cmd_N) == pytest.approx(1500.0, abs=0.01)


def test_force_feedback_anti_windup(base):
    p = base.replace(ctl_scheme=core.SCHEME_CSLC, ff_g2=100.0)
    s = start(p)
    s.mode = core.MODE_STROKING
    out = Outputs()
    # load far below the target: raw above CUR_MAX_A, the error pushes further: no integration
    low = Inputs(load_N=0.0, fresh=SENSORS_AUX, bus_voltage_V=70.0)
    for _ in range(50):
        current = _ff(s, low, p.ff_limit_n, out)
        assert current == p.cur_max_a and s.integral_kN_s == F32(0.0)
    # within range: integrates the error
    near = Inputs(load_N=float(p.ff_limit_n) - 100.0, fresh=SENSORS_AUX, bus_voltage_V=70.0)
    _ff(s, near, p.ff_limit_n, out)
    assert s.integral_kN_s == F32(0.0) + F32(100.0) * F32(0.001) * s.dt_s
    # clamped high but the error would bring it back: integrates
    s.integral_kN_s = F32(100.0)
    high = Inputs(load_N=float(p.ff_limit_n) + 500.0, fresh=SENSORS_AUX, bus_voltage_V=70.0)
    before = s.integral_kN_s
    assert _ff(s, high, p.ff_limit_n, out) == p.cur_max_a
    assert s.integral_kN_s < before


def test_current_loop_anti_windup_and_duty_clamp(base):
    p = base.replace(cur_kp=5.0, cur_ki=1000.0)
    s = start(p)
    # coil open: measured 0 A while commanding CUR_MAX_A; the duty saturates, the integral stops
    integrals = []
    for _ in range(200):
        duty = _duty(s, 0.0, p.cur_max_a)
        integrals.append(s.current_integral)
        assert -1.0 <= duty <= 1.0
    assert duty == F32(1.0)
    assert integrals[-1] == integrals[-100]  # frozen while clamped
    assert float(integrals[-1]) < 0.01


def test_slew_limit(base):
    p = base.replace(cur_slew_a_s=500.0, ctl_scheme=core.SCHEME_FIXED, ctl_fixed_a=5.0)
    s = start(p)
    outs = run(s, drop())
    step_max = p.cur_slew_a_s * s.dt_s
    cmd = [F32(0.0)] + [o.current_cmd_A for o in outs]
    assert max(abs(float(b) - float(a)) for a, b in itertools.pairwise(cmd)) <= float(step_max) * (1 + 1e-6)
    rising = [float(b) - float(a) for a, b in itertools.pairwise(cmd) if b > a]
    assert rising and max(rising) == pytest.approx(float(step_max), rel=1e-5)
    # the target is reached exactly and held
    assert any(o.current_cmd_A == F32(5.0) for o in outs)


# ----------------------------------------------------------------------------------------------
# invariants (hypothesis)

finite = st.floats(-1e4, 1e4, width=32)
anything = st.floats(width=32, allow_nan=True, allow_infinity=True)
LEGAL_NEXT = {
    core.MODE_BOOT: {core.MODE_BOOT, core.MODE_ARMED, core.MODE_FAULT},
    core.MODE_ARMED: {core.MODE_ARMED, core.MODE_STROKING, core.MODE_FAULT},
    core.MODE_STROKING: {core.MODE_STROKING, core.MODE_SETTLED, core.MODE_FAULT},
    core.MODE_SETTLED: {core.MODE_SETTLED, core.MODE_FAULT},
    core.MODE_FAULT: {core.MODE_FAULT},
}
ALL_FAULTS = 0x1FFF  # every bit the core sets itself (STORE and RESET come from the port)
BASE = load_defaults()
DROP = drop(n=700, ff_ticks=250)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scheme=st.integers(0, 5), fs_mode=st.integers(0, 1),
       glitches=st.lists(st.tuples(st.integers(0, 699), st.sampled_from(core.INPUT_F32_FIELDS), anything), max_size=6),
       dropouts=st.lists(st.tuples(st.integers(0, 699), st.integers(0, 7)), max_size=20))
def test_invariants_on_a_glitched_drop(scheme, fs_mode, glitches, dropouts):
    """The inputs hold the last delivered value of every field (what the port does); glitches deliver
    any float32, NaN and infinities included, and dropouts clear fresh bits."""
    p = BASE.replace(ctl_scheme=scheme, fs_mode=fs_mode, ctl_fixed_a=2.5, ctl_armed_a=0.4)
    s = start(p)
    rows = [dataclasses.replace(r) for r in DROP]
    for tick, name, value in glitches:
        setattr(rows[tick], name, F32(value))
    for tick, fresh in dropouts:
        rows[tick].fresh = fresh
    held = rows[0]
    previous = s.mode
    for r in rows:
        # a field not refreshed this tick keeps its last delivered value
        sensors = r.fresh & core.FRESH_SENSORS
        aux = r.fresh & core.FRESH_AUX
        held = dataclasses.replace(
            r,
            load_N=r.load_N if sensors else held.load_N,
            stroke_m=r.stroke_m if sensors else held.stroke_m,
            seat_accel_ms2=r.seat_accel_ms2 if sensors else held.seat_accel_ms2,
            coil_current_A=r.coil_current_A if aux else held.coil_current_A,
            bus_voltage_V=r.bus_voltage_V if aux else held.bus_voltage_V)
        out = core.step(s, held)
        assert F32(-1.0) <= out.duty <= F32(1.0)
        assert F32(0.0) <= out.current_cmd_A <= p.cur_max_a
        assert out.mode in LEGAL_NEXT[previous]
        assert out.faults & ~ALL_FAULTS == 0
        previous = out.mode
    assert_float32_state(s, [out])


@settings(max_examples=100, deadline=None)
@given(rows=st.lists(st.tuples(anything, anything, anything, anything, anything, anything,
                               st.integers(0, 255), st.integers(0, 255), anything), min_size=1, max_size=40),
       scheme=st.integers(0, 5))
def test_any_float_inputs_never_raise(rows, scheme):
    s = start(BASE.replace(ctl_scheme=scheme))
    for row in rows:
        out = core.step(s, Inputs(*row[:8], bus_voltage_V=row[8]))
        assert out.mode in LEGAL_NEXT
        assert out.faults & ~ALL_FAULTS == 0
        assert isinstance(out.duty, np.float32)


@settings(max_examples=200, deadline=None)
@given(v0=anything, mass=anything)
def test_lut_current_bounded_for_finite_inputs(v0, mass):
    value = lut_current_A(LUT, v0, mass)
    if np.isfinite(v0) and np.isfinite(mass):
        assert LUT.current_A.min() - 1e-6 <= value <= LUT.current_A.max() + 1e-6


@settings(max_examples=60, deadline=None)
@given(levels=st.lists(st.floats(0.0, 6.0), min_size=1, max_size=6), hold=st.integers(1, 200),
       bus_V=st.floats(20.0, 150.0), slew=st.floats(100.0, 100000.0), kp=st.floats(0.0, 5.0),
       ki=st.floats(0.0, 2000.0), aux_every=st.integers(1, 3))
def test_a_healthy_coil_never_looks_open(levels, hold, bus_V, slew, kp, ki, aux_every):
    """Whatever current is asked (standby levels switched every `hold` ticks, steps from and to 0 A included),
    on any supply, slew and loop gains, a healthy coil (L = 0.1 H, R = 12 ohm) read every aux_every ticks follows
    the drive fast enough that COIL_OPEN is never set (FS_OPEN_READS is twice the worst-case rise time)."""
    p = BASE.replace(cur_slew_a_s=F32(slew), cur_kp=F32(kp), cur_ki=F32(ki))
    s = start(p)
    current = 0.0
    for k in range(len(levels) * hold * 2):
        level = levels[k // hold % len(levels)] if (k // hold) % 2 == 0 else 0.0
        s.p = s.p.replace(ctl_armed_a=F32(level))
        fresh = core.FRESH_SENSORS | (core.FRESH_AUX if k % aux_every == 0 else 0)
        out = core.step(s, Inputs(load_N=1068.0 + k % 2, seat_accel_ms2=9.81, coil_current_A=current, fresh=fresh,
                                  bus_voltage_V=bus_V))
        current = coil_step(current, out.duty, vbus_V=bus_V)
        assert out.faults & core.FAULT_COIL_OPEN == 0, (k, out)  # (stiff gains may overshoot: OVERCURRENT is real)
