"""The fast pack/unpack of mrseat.canmsg against cantools itself, over every message's full raw ranges: the same
bytes, the same values (the not-available codes and NaN readings included), the same errors where cantools
refuses."""
from __future__ import annotations

import math

import pytest
from hypothesis import example, given, settings, strategies as st

from mrseat import canmsg

MS = canmsg.message_set()
CODECS = list(MS.messages.values())
FRAMING = ("counter", "crc")


def _range(codec, name):
    sig = codec.signals[name]
    return sig.raw_min, sig.raw_max


def _cantools_pack(codec, raw, count):
    """What MessageCodec.pack gave before the fast form: cantools' encode, then the CRC sealed in byte 7."""
    values = {name: 0 for name in codec.signals}
    values.update(raw)
    values["counter"] = count & 0xF
    values["crc"] = 0
    return canmsg.seal(codec.message.encode(values, scaling=False, strict=False))


def _raw_values(codec):
    """Every payload signal over its whole raw range (the not-available code at one end of it)."""
    fields = {name: st.integers(*_range(codec, name)) for name in codec.signals if name not in FRAMING}
    ends = {name: st.sampled_from(_range(codec, name)) for name in fields}
    return st.one_of(st.fixed_dictionaries(fields), st.fixed_dictionaries(ends))


def test_every_message_takes_the_fast_form():
    """The message set is all plain little-endian integers: none falls back to cantools by its form."""
    assert all(codec._layout is not None for codec in CODECS)  # noqa: SLF001


@pytest.mark.parametrize("codec", CODECS, ids=lambda c: c.name)
@settings(max_examples=300, deadline=None)
@given(data=st.data(), count=st.integers(-40, 40))
def test_pack_is_cantools_bytes(codec, data, count):
    raw = data.draw(_raw_values(codec))
    packed = codec.pack(raw, count)
    assert type(packed) is bytes
    assert packed == _cantools_pack(codec, raw, count)
    assert canmsg.crc_ok(packed) and canmsg.counter(packed) == count & 0xF


@pytest.mark.parametrize("codec", CODECS, ids=lambda c: c.name)
@settings(max_examples=300, deadline=None)
@given(data=st.binary(min_size=8, max_size=8))
@example(data=bytes(8))
@example(data=b"\xff" * 8)
@example(data=b"\x80" * 8)
def test_unpack_is_cantools_values(codec, data):
    """Any 8 bytes (a corrupt frame too): the same raw values, in the same order, as cantools decodes."""
    expected = codec.message.decode(data, scaling=False, decode_choices=False)
    for given_as in (data, bytearray(data)):
        got = codec.unpack(given_as)
        assert list(got.items()) == list(expected.items())
        assert all(type(v) is int for v in got.values())


@pytest.mark.parametrize("codec", CODECS, ids=lambda c: c.name)
@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_pack_then_unpack_gives_the_raw_values_back(codec, data):
    raw = data.draw(_raw_values(codec))
    packed = codec.pack(raw, 9)
    back = codec.unpack(packed)
    assert {k: back[k] for k in raw} == raw and back["counter"] == 9 and back["crc"] == packed[7]


PHYSICAL = [(codec, name) for codec in CODECS for name in codec.signals
            if name not in FRAMING and codec.signals[name].scale != 1.0]


@pytest.mark.parametrize("codec,name", PHYSICAL, ids=lambda x: getattr(x, "name", x))
@settings(max_examples=300, deadline=None)
@given(x=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e5, 1e5),
                   st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324])))
def test_readings_through_raw_of_and_pack_are_cantools_bytes(codec, name, x):
    """A plant reading (NaN, inf and beyond the field included) through raw_of and pack: cantools' frame, and
    raw_of's quick float path gives what its general path gives."""
    sig = codec.signals[name]
    raw = sig.raw_of(x)
    assert raw == _reference_raw_of(sig, x)
    assert codec.pack({name: raw}, 3) == _cantools_pack(codec, {name: raw}, 3)
    back = codec.unpack(codec.pack({name: raw}, 3))[name]
    assert back == raw
    if math.isnan(x) and sig.not_available is not None:
        assert back == sig.not_available and math.isnan(sig.value_of(back))


def _reference_raw_of(sig, value):
    """SignalCodec.raw_of as it was before its quick float path (the general path alone)."""
    lo, hi = sig._finite_range  # noqa: SLF001
    if not math.isfinite(value):
        if sig.not_available is not None:
            return sig.not_available
        return 0 if math.isnan(value) else (hi if value > 0 else lo)
    scaled = float((value - sig.offset) / sig.scale)
    if not math.isfinite(scaled):
        return hi if scaled > 0 else lo
    return min(max(round(scaled), lo), hi)


@pytest.mark.parametrize("codec", CODECS, ids=lambda c: c.name)
@pytest.mark.parametrize("kind", ["above", "below", "float", "half", "bool"])
def test_values_outside_the_fast_form_go_through_cantools(codec, kind):
    """A raw value beyond its field, a float or a bool: cantools' answer, bytes or error, not the fast form's."""
    name = next(n for n in codec.signals if n not in FRAMING)
    lo, hi = _range(codec, name)
    value = {"above": hi + 1, "below": lo - 1, "float": 2.6, "half": 2.5, "bool": True}[kind]
    try:
        expected: bytes | type = _cantools_pack(codec, {name: value}, 1)
    except Exception as exc:  # cantools' own refusal (OverflowError, bitstruct.Error ...)
        expected = type(exc)
    if isinstance(expected, bytes):
        assert codec.pack({name: value}, 1) == expected
    else:
        with pytest.raises(expected):
            codec.pack({name: value}, 1)


@pytest.mark.parametrize("length", [0, 1, 7, 9, 16])
def test_unpack_of_another_length_is_cantools_answer(length):
    """Not 8 bytes: what cantools says (an error when too short, the first 8 bytes' values when longer)."""
    codec = MS["COMMAND"]
    data = bytes(range(0xA0, 0xA0 + length))
    try:
        expected: dict | type = codec.message.decode(data, scaling=False, decode_choices=False)
    except Exception as exc:  # cantools' DecodeError
        expected = type(exc)
    if isinstance(expected, dict):
        assert list(codec.unpack(data).items()) == list(expected.items())
    else:
        with pytest.raises(expected):
            codec.unpack(data)


def test_a_message_of_another_form_uses_cantools():
    """A big-endian signal: no fast form, cantools packs it (the same bytes as before)."""
    import cantools

    db = cantools.database.load_string(
        'VERSION ""\n\nBS_:\n\nBU_: A\n\nBO_ 1 M: 8 A\n SG_ x : 7|16@0+ (1,0) [0|65535] "" A\n'
        ' SG_ counter : 52|4@1+ (1,0) [0|15] "" A\n SG_ crc : 56|8@1+ (1,0) [0|255] "" A\n', database_format="dbc")
    codec = canmsg.MessageCodec(db.get_message_by_name("M"))
    assert codec._layout is None  # noqa: SLF001
    assert codec.pack({"x": 0x1234}, 2) == _cantools_pack(codec, {"x": 0x1234}, 2)
    assert codec.unpack(codec.pack({"x": 0x1234}, 2))["x"] == 0x1234
