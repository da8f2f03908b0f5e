"""Back-to-back: the C core (ctypes) and the Python mirror fed the same inputs agree at every tick."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings as hsettings, strategies as st

from mrseat.control import core
from mrseat.control.impl import make_controller, resolve_params
from mrseat.verify import FAULT_KINDS, Comparison, b2b, random_lut


def test_verify_b2b_20000_ticks_and_a_closed_loop_drop():
    """The contract of `mrseat verify b2b --ticks 20000` (one closed-loop drop here; the CLI runs four)."""
    report = b2b(ticks=20000, closed_loop_cases=(("drop-tower", "ttc"),))
    assert report["ticks"] >= 20000 and report["closed_loop_drops"] == 1
    assert report["pass"], report["first_mismatch"]
    assert report["max_abs_current_diff_A"] <= 1e-4 and report["max_abs_duty_diff"] <= 1e-5
    assert report["mode_mismatches"] == 0 and report["fault_mismatches"] == 0
    # every fault bit the core raises itself was raised somewhere (COIL_OPEN, OVERCURRENT and SUPPLY included;
    # STORE and RESET come from the port: test_port_bits_agree)
    assert report["faults_exercised"] == 0x1FFF
    assert report["modes_exercised"] == 0b11110  # ARMED, STROKING, SETTLED, FAULT (BOOT lasts no full tick)
    assert len(FAULT_KINDS) >= 9


floats = st.floats(allow_nan=True, allow_infinity=True, width=32)
tick = st.builds(core.Inputs, load_N=floats, stroke_m=st.one_of(floats, st.floats(-0.01, 0.3)),
                 seat_accel_ms2=st.one_of(floats, st.floats(-20.0, 200.0)),
                 coil_current_A=st.one_of(floats, st.floats(0.0, 6.0), st.floats(-0.3, 0.3), st.floats(6.0, 12.0)),
                 sink_rate_m_s=floats, vehicle_mass_kg=floats, fresh=st.integers(0, 7), vehicle_flags=st.integers(0, 3),
                 bus_voltage_V=st.one_of(floats, st.floats(0.0, 204.7), st.just(70.0), st.floats(40.0, 70.0)))


@hsettings(max_examples=40, deadline=None)
@given(ticks=st.lists(tick, min_size=1, max_size=120), scheme=st.integers(0, 5), seed=st.integers(0, 1000),
       replan_m=st.sampled_from([0.04, 0.0, 0.01, 0.1]))
def test_arbitrary_inputs_agree(ticks, scheme, seed, replan_m):
    """Any sequence of inputs, NaN and infinities included, in any scheme; a TTC_REPLAN_M the strokes drawn pass
    or not (the late-latch hand-over to the closed-loop law)."""
    lut = random_lut(np.random.default_rng(seed))
    params = resolve_params({"CTL_SCHEME": scheme, "IMP_HOLD": 1, "TTC_REPLAN_M": replan_m})
    c_ctl, py_ctl = make_controller("c", params, lut), make_controller("python", params, lut)
    comparison = Comparison()
    for k, inputs in enumerate(ticks):
        comparison.add(k, inputs, c_ctl.step(inputs), py_ctl.step(inputs))
    assert comparison.passed, comparison.first_mismatch


@hsettings(max_examples=25, deadline=None)
@given(ticks=st.lists(tick, min_size=1, max_size=80), scheme=st.integers(0, 5), bits=st.integers(0, 0xFFFF),
       after=st.integers(0, 80))
def test_port_bits_agree(ticks, scheme, bits, after):
    """mrs_flag_faults and core.flag_faults latch the same bits at any tick, critical or not."""
    params = resolve_params({"CTL_SCHEME": scheme, "IMP_HOLD": 1})
    lut = random_lut(np.random.default_rng(scheme))
    c_ctl, py_ctl = make_controller("c", params, lut), make_controller("python", params, lut)
    comparison = Comparison()
    for k, inputs in enumerate(ticks):
        if k == after:
            c_ctl.flag_faults(bits)
            py_ctl.flag_faults(bits)
        comparison.add(k, inputs, c_ctl.step(inputs), py_ctl.step(inputs))
    assert comparison.passed, comparison.first_mismatch


def test_supply_sag_and_coil_faults_agree_in_a_closed_coil_loop():
    """C and mirror driving the same healthy coil model (L = 0.1 H, R = 12 ohm) through a drop whose bus sags
    from 70 V to 30 V after the impact, then a coil that opens while it strokes: same duties, modes and faults at every tick, with
    SUPPLY then COIL_OPEN raised."""
    params = resolve_params({"CTL_SCHEME": core.SCHEME_TTC, "IMP_HOLD": 2})
    lut = random_lut(np.random.default_rng(3))
    c_ctl, py_ctl = make_controller("c", params, lut), make_controller("python", params, lut)
    comparison = Comparison()
    current, stroke, speed = 0.0, 0.0, 6.0
    decay = float(np.exp(-12.0 / 0.1 / 2000.0))
    broken = False
    for k in range(1200):
        stroking = k >= 100 and speed > 0.0
        if stroking:
            stroke += speed / 2000.0
            speed = max(0.0, speed - 100.0 / 2000.0)
        bus = 70.0 if k < 120 else max(30.0, 70.0 - 0.5 * (k - 120))
        inputs = core.Inputs(load_N=(8000.0 if stroking else 1000.0) + (k % 2), stroke_m=round(stroke, 4),
                             seat_accel_ms2=200.0 if 100 <= k < 110 else 9.81, coil_current_A=current,
                             fresh=core.FRESH_SENSORS | core.FRESH_AUX, bus_voltage_V=bus)
        c_out, py_out = c_ctl.step(inputs), py_ctl.step(inputs)
        comparison.add(k, inputs, c_out, py_out)
        broken = broken or k >= 180  # the coil opens: no current whatever the drive
        steady = 0.0 if broken else float(c_out.duty) * bus / 12.0
        current = steady + (current - steady) * decay
    assert comparison.passed, comparison.first_mismatch
    assert c_out.faults & core.FAULT_SUPPLY and c_out.faults & core.FAULT_COIL_OPEN, hex(c_out.faults)
    assert c_out.mode == core.MODE_FAULT and c_out.duty == 0.0 and c_out.current_cmd_A == 0.0
