"""The message-set codec both ends use (mrseat.canmsg): scaling, saturation, not-available codes, CRC."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from mrseat import canmsg

MS = canmsg.message_set()
SENSOR = [MS.signal(m, s) for m, s in canmsg.SENSOR_SIGNALS.values()]


def test_crc_check_value_and_frame_bits():
    assert canmsg.crc8_j1850(b"123456789") == canmsg.CHECK_VALUE
    assert canmsg.frame_bits(8) == 135  # 111 bits + 24 worst-case stuff bits
    assert canmsg.frame_bits(0) == 55


@pytest.mark.parametrize("sig", SENSOR, ids=lambda s: s.name)
@given(x=st.floats(-1e4, 1e4, allow_nan=False))
def test_plant_encoding_saturates_and_stays_within_half_a_bit(sig, x):
    raw = sig.raw_of(x)
    assert sig.raw_min < raw <= sig.raw_max  # the lowest code is kept for "not available"
    value = sig.value_of(raw)
    lo, hi = sig.value_of(sig.raw_min + 1), sig.value_of(sig.raw_max)
    if lo <= x <= hi:
        assert abs(value - x) <= 0.5 * sig.scale * (1 + 1e-9)
    else:
        assert value == (lo if x < lo else hi)


@pytest.mark.parametrize("sig", SENSOR, ids=lambda s: s.name)
def test_not_available(sig):
    assert sig.raw_of(math.nan) == sig.raw_min == sig.not_available
    assert sig.raw_of(math.inf) == sig.raw_min
    assert math.isnan(sig.value_f32(sig.raw_min))


@given(raw=st.integers(-32767, 32767))
def test_firmware_decode_is_float32_arithmetic(raw):
    sig = MS.signal("SENSORS", "stroke_m")
    assert sig.value_f32(raw) == np.float32(raw) * np.float32(1e-4)
    assert sig.raw_of(float(sig.value_f32(raw))) == raw  # the in-process reading round-trips through the frame


@given(duty=st.floats(-2.0, 2.0, allow_nan=False))
def test_firmware_encoding_clamps_to_the_design_range_and_rounds_half_away(duty):
    sig = MS.signal("COMMAND", "duty")
    raw = sig.fw_raw(duty)
    assert -10000 <= raw <= 10000
    assert sig.fw_raw(math.nan) == 0
    assert sig.wire(sig.wire(duty)) == sig.wire(duty)  # idempotent: a decoded command re-encodes to itself


def test_roundf_is_c_roundf():
    assert [canmsg.roundf(x) for x in (0.5, 1.5, 2.5, -0.5, -2.5, 0.49999997)] == [1, 2, 3, -1, -3, 0]


def test_pack_sets_counter_and_crc():
    data = MS["SENSORS"].pack({"load_N": -5, "stroke_m": 123, "seat_accel_ms2": -3}, 21)
    assert canmsg.crc_ok(data) and canmsg.counter(data) == 5
    assert MS["SENSORS"].unpack(data) == {"load_N": -5, "stroke_m": 123, "seat_accel_ms2": -3, "counter": 5,
                                          "crc": data[7]}


ALL_FLOAT_SIGNALS = [sig for codec in MS.messages.values() for sig in codec.signals.values()
                     if sig.name not in ("counter", "crc") and sig.scale != 1.0]


def _reference_fw_raw(sig, value):
    """The generated C encode in numpy float32 arithmetic (what SignalCodec.fw_raw computes faster)."""
    with np.errstate(all="ignore"):
        v = np.float32(value)
        if v != v:
            v = np.float32(0.0)
        v = min(max(v, np.float32(sig.minimum)), np.float32(sig.maximum))
        if sig.offset != 0.0:
            v = v - np.float32(sig.offset)
        return int(canmsg.roundf(float(v / np.float32(sig.scale))))


@pytest.mark.parametrize("sig", ALL_FLOAT_SIGNALS, ids=lambda s: f"{s.message}.{s.name}")
@given(x=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e5, 1e5),
                   st.floats(-1e5, 1e5).map(np.float32)))
def test_fast_float32_codec_equals_numpy_float32(sig, x):
    """fw_raw and quantised (Python floats rounded through a C float) equal the numpy float32 forms bit for bit."""
    assert sig.fw_raw(x) == _reference_fw_raw(sig, x)
    if not isinstance(x, np.float32):
        expected = float(sig.value_f32(sig.raw_of(x)))
        got = sig.quantised(x)
        assert (math.isnan(got) and math.isnan(expected)) or got == expected
