"""The parameter store image: the Python writer (mrseat.link.store.store_image) against the C reader
(firmware/port/common/mrs_store.c, mrs_store_load through ctypes), and the Python reader mirror against the C
on every status. The library is built into a temporary directory; skips only when make or gcc is missing.
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from mrseat.control import cimpl, core
from mrseat.control.lut import Lut, lut_crc
from mrseat.control.params import FIELDS, Params, load_defaults, load_metadata, params_crc
from mrseat.link import store
from mrseat.link.store import StoreError

F32 = np.float32
METADATA = load_metadata()
N_PARAMS = len(METADATA)
INDEX = {row.name.lower(): k for k, row in enumerate(METADATA)}
REST = core.Inputs(load_N=1068.0, stroke_m=0.0, seat_accel_ms2=9.81, coil_current_A=0.0, fresh=3,
                   bus_voltage_V=70.0)


@pytest.fixture(scope="module")
def library(host_build) -> Path:
    return host_build.library  # the run's one host build (tests/conftest.py)


# ---------------------------------------------------------------------------------------- inputs

def custom_params() -> Params:
    """Unlike the defaults in floats and integers, in range."""
    return load_defaults().replace(ctl_rate_hz=1000.0, ctl_scheme=2, imp_hold=7, set_ticks=123, veh_timeout=4321,
                                   ff_g1=1.2345, mr_fmr_quad=-100.5, ttc_min_left_m=0.0123)


def custom_lut() -> Lut:
    grid = (0.25 * np.arange(12, dtype=np.float64) + 0.125).reshape(3, 4)
    return Lut.build(2.0, 1.5, 50.0, 25.0, grid)


@pytest.fixture(scope="module")
def generated_lut() -> Lut:
    return Lut.from_toml()


@pytest.fixture(scope="module")
def image() -> bytes:
    return store.store_image(custom_params(), custom_lut())


# offsets of an image with N_PARAMS parameters
OFF_PARAMS_CRC = 12 + 4 * N_PARAMS
OFF_DIMS = OFF_PARAMS_CRC + 4
OFF_AXES = OFF_DIMS + 4
OFF_CURRENTS = OFF_AXES + 16


def patched(image: bytes, offset: int, fmt: str, value, reseal: bool = True) -> bytes:
    """image with one field replaced (struct format, little-endian), the image CRC recomputed unless not."""
    data = bytearray(image)
    struct.pack_into("<" + fmt, data, offset, value)
    return store.seal(bytes(data[:-4])) if reseal else bytes(data)


def with_value(image: bytes, name: str, value: float) -> bytes:
    return patched(image, 12 + 4 * INDEX[name], "f", value)


# ---------------------------------------------------------------------------------------- comparisons

def assert_params_equal(c_params: cimpl.MrsParams, params: Params) -> None:
    for name, ctype in FIELDS:
        c_value, py_value = getattr(c_params, name), getattr(params, name)
        if ctype == "f32":
            assert F32(c_value).tobytes() == F32(py_value).tobytes(), name
        else:
            assert isinstance(py_value, int) and c_value == py_value, name


def assert_lut_equal(c_lut: cimpl.MrsLut, lut: Lut) -> None:
    assert (c_lut.n_v, c_lut.n_m) == (lut.n_v, lut.n_m)
    for name in ("v0_min_m_s", "v0_step_m_s", "mass_min_kg", "mass_step_kg"):
        assert F32(getattr(c_lut, name)).tobytes() == F32(getattr(lut, name)).tobytes(), name
    n = lut.n_v * lut.n_m
    table = np.ctypeslib.as_array(c_lut.current_A).astype(np.float32)
    assert table[:n].tobytes() == np.asarray(lut.current_A[:n], dtype=np.float32).tobytes()
    assert not table[n:].any()  # the rest of the C array is 0
    assert c_lut.crc == lut.crc


def c_faults(library: Path, loaded: cimpl.CStoreLoad) -> int:
    """The fault bits after mrs_init on what the store gave and one tick at rest."""
    ctl = cimpl.CController(loaded.params_values(), lut=loaded.lut, params_crc=loaded.params_crc, library=library)
    return ctl.step(REST).faults


def check_same_status(library: Path, data: bytes, expected: str) -> None:
    """C and the Python reader give the expected status on data, with the same outputs."""
    c = cimpl.store_load(data, library)
    assert c.name == expected
    assert c.status == store.STATUS[expected]
    py = store.load_store_image(data)
    assert py.status == expected
    assert_params_equal(c.params, py.params)
    assert c.params_crc == py.params_crc
    assert_lut_equal(c.lut, py.lut)
    if expected == "OK":
        params, crc, lut = store.read_store_image(data)
        assert_params_equal(c.params, params)
        assert crc == c.params_crc
        assert_lut_equal(c.lut, lut)
    else:
        with pytest.raises(StoreError) as caught:
            store.read_store_image(data)
        assert caught.value.status == expected


# ---------------------------------------------------------------------------------------- helpers agree

def test_crc32_is_zlib(library):
    lib = cimpl.load_library(library)
    lib.mrs_crc32.argtypes = [cimpl.ctypes.c_uint32, cimpl.ctypes.c_char_p, cimpl.ctypes.c_size_t]
    lib.mrs_crc32.restype = cimpl.ctypes.c_uint32
    assert lib.mrs_crc32(0, b"123456789", 9) == 0xCBF43926 == zlib.crc32(b"123456789")
    for start in (0, 1, 0xDEADBEEF, 0xFFFFFFFF):
        assert lib.mrs_crc32(start, b"mrseat", 6) == zlib.crc32(b"mrseat", start)


def test_table_crc_and_size_agree(library):
    assert cimpl.store_table_crc(library) == store.table_crc()
    assert store.table_crc() == zlib.crc32(b"".join(row.name.encode() + b"\0" for row in METADATA))
    for n_v, n_m in ((2, 2), (3, 4), (19, 17), (32, 32), (1, 4), (4, 33), (0, 0)):
        assert cimpl.store_size(n_v, n_m, library) == store.store_size(n_v, n_m)
    assert store.store_size(32, 32) <= store.SECTOR_SIZE
    assert store.STATUS_NAMES == tuple(cimpl.store_status_name(k, library) for k in range(len(store.STATUS_NAMES)))
    assert cimpl.store_status_name(99, library) == "UNKNOWN"


# ---------------------------------------------------------------------------------------- writer -> C reader

@pytest.mark.parametrize("which", ["custom", "generated"])
def test_writer_image_accepted_by_c(library, generated_lut, which):
    params, lut = (custom_params(), custom_lut()) if which == "custom" else (load_defaults(), generated_lut)
    data = store.store_image(params, lut)
    assert len(data) == store.store_size(lut.n_v, lut.n_m) == cimpl.store_size(lut.n_v, lut.n_m, library)
    c = cimpl.store_load(data, library)
    assert c.name == "OK"
    assert_params_equal(c.params, params)
    assert_lut_equal(c.lut, lut)
    assert c.params_crc == params_crc(params) == int(cimpl.load_library(library).mrs_params_crc(c.params))
    assert c_faults(library, c) == 0
    # the Python reader gives the same back
    back_params, back_crc, back_lut = store.read_store_image(data)
    assert back_params == params
    assert back_crc == c.params_crc
    assert_lut_equal(c.lut, back_lut)


def test_padded_sector_accepted(library, image):
    sector = store.pad(image)
    assert len(sector) == store.SECTOR_SIZE and sector[len(image):] == b"\xff" * (len(sector) - len(image))
    check_same_status(library, sector, "OK")
    with pytest.raises(ValueError):
        store.pad(image, len(image) - 1)


def test_writer_refuses_what_the_reader_refuses():
    params, lut = custom_params(), custom_lut()
    with pytest.raises(ValueError):
        store.store_image(params.replace(ff_g1=float("nan")), lut)
    with pytest.raises(ValueError):
        store.store_image(params, Lut.build(1.0, 0.5, 40.0, 10.0, np.full((3, 4), np.inf)))
    with pytest.raises(ValueError):
        store.store_image(params, Lut.build(1.0, 0.5, 40.0, 10.0, np.zeros((1, 4))))
    with pytest.raises(ValueError):
        store.store_image(params, Lut.build(1.0, 0.5, 40.0, 10.0, np.zeros((33, 2))))


def test_ranges_and_stored_crcs_refused(library):
    """Out-of-range values and wrong stored CRCs refuse the whole image (issue 18): the defaults, no fault."""
    lut = custom_lut()
    data = store.store_image(custom_params().replace(ctl_scheme=200), lut)
    c = cimpl.store_load(data, library)
    assert c.name == "BAD_RANGE" and c.params.ctl_scheme == load_defaults().ctl_scheme
    assert store.load_store_image(data).bad_param == INDEX["ctl_scheme"] + 1
    assert c_faults(library, c) == 0
    bad_lut = Lut(lut.n_v, lut.n_m, lut.v0_min_m_s, lut.v0_step_m_s, lut.mass_min_kg, lut.mass_step_kg,
                  lut.current_A, lut_crc(lut) ^ 1)
    c = cimpl.store_load(store.store_image(custom_params(), bad_lut), library)
    assert c.name == "BAD_LUT" and c.lut.crc == Lut.from_toml().crc
    assert c_faults(library, c) == 0
    c = cimpl.store_load(patched(data, OFF_PARAMS_CRC, "I", params_crc(custom_params()) ^ 2), library)
    assert c.name == "BAD_RANGE"  # the range is checked before the stored CRC
    good = store.store_image(custom_params(), lut)
    c = cimpl.store_load(patched(good, OFF_PARAMS_CRC, "I", params_crc(custom_params()) ^ 2), library)
    assert c.name == "BAD_PARAMS_CRC"
    assert c_faults(library, c) == 0


# ---------------------------------------------------------------------------------------- statuses

def corruptions(image: bytes) -> list[tuple[str, bytes, str]]:
    """(what, data, expected status) for the same corruptions as firmware/tests/test_store.c."""
    n_params = struct.unpack_from("<H", image, 6)[0]
    cases = [
        ("valid", image, "OK"),
        ("erased 4 bytes", b"\xff" * 4, "EMPTY"),
        ("erased sector", b"\xff" * store.SECTOR_SIZE, "EMPTY"),
        ("zeroed", bytes(len(image)), "BAD_MAGIC"),
        ("magic", patched(image, 0, "4s", b"MRS2"), "BAD_MAGIC"),
        ("almost erased", b"\xff\xff\xff\xfe" + image[4:], "BAD_MAGIC"),
        ("version 2", patched(image, 4, "H", 2), "BAD_VERSION"),
        ("version 0", patched(image, 4, "H", 0), "BAD_VERSION"),
        ("n_params + 1", patched(image, 6, "H", n_params + 1), "BAD_SIZE"),
        ("n_params - 1", patched(image, 6, "H", n_params - 1), "BAD_SIZE"),
        ("n_v 1", patched(image, OFF_DIMS, "H", 1), "BAD_SIZE"),
        ("n_v 33", patched(image, OFF_DIMS, "H", 33), "BAD_SIZE"),
        ("n_m 0", patched(image, OFF_DIMS + 2, "H", 0), "BAD_SIZE"),
        ("n_m 33", patched(image, OFF_DIMS + 2, "H", 33), "BAD_SIZE"),
        ("table larger than image", patched(image, OFF_DIMS, "H", 4), "BAD_SIZE"),
        ("table CRC", patched(image, 8, "I", store.table_crc() ^ 1), "BAD_TABLE"),
        ("table CRC without terminators",
         patched(image, 8, "I", zlib.crc32(b"".join(row.name.encode() for row in METADATA))), "BAD_TABLE"),
        ("image CRC", patched(image, len(image) - 4, "I", zlib.crc32(image[:-4]) ^ 0x80000000, reseal=False),
         "BAD_CRC"),
        ("value byte, not resealed", patched(image, 12, "B", image[12] ^ 1, reseal=False), "BAD_CRC"),
        ("table CRC, not resealed", patched(image, 8, "I", store.table_crc() ^ 1, reseal=False), "BAD_CRC"),
        ("NaN f32", with_value(image, "ctl_rate_hz", float("nan")), "BAD_VALUE"),
        ("inf f32", with_value(image, "ff_g1", float("inf")), "BAD_VALUE"),
        ("NaN u8", with_value(image, "ctl_scheme", float("nan")), "BAD_VALUE"),
        ("2.5 u8", with_value(image, "ctl_scheme", 2.5), "BAD_VALUE"),
        ("300 u8", with_value(image, "ctl_scheme", 300.0), "BAD_VALUE"),
        ("256 u8", with_value(image, "imp_hold", 256.0), "BAD_VALUE"),
        ("-1 u8", with_value(image, "imp_hold", -1.0), "BAD_VALUE"),
        ("65536 u16", with_value(image, "set_ticks", 65536.0), "BAD_VALUE"),
        ("100.5 u16", with_value(image, "veh_timeout", 100.5), "BAD_VALUE"),
        ("NaN current", patched(image, OFF_CURRENTS + 20, "f", float("nan")), "BAD_VALUE"),
        ("inf axis", patched(image, OFF_AXES + 4, "f", float("inf")), "BAD_VALUE"),
        ("255 u8 (out of range)", with_value(image, "ctl_scheme", 255.0), "BAD_RANGE"),
        ("65535 u16 (out of range)", with_value(image, "set_ticks", 65535.0), "BAD_RANGE"),
        ("current above 6 A", patched(image, OFF_CURRENTS + 20, "f", 7.0), "BAD_LUT"),
    ]
    return cases


CASE_NAMES = [what for what, _, _ in corruptions(store.store_image(custom_params(), custom_lut()))]


@pytest.mark.parametrize("what", CASE_NAMES)
def test_reader_agrees_with_c(library, image, what):
    _, data, expected = next(case for case in corruptions(image) if case[0] == what)
    check_same_status(library, data, expected)
    c = cimpl.store_load(data, library)
    faults = c_faults(library, c)
    if expected == "EMPTY":
        assert c.params_crc == params_crc(load_defaults())
        assert faults == 0  # a fresh board runs on its defaults
    elif expected != "OK":
        assert c.params_crc == params_crc(load_defaults())
        assert faults == 0  # refused whole: the defaults and the generated table (the port flags STORE)


def test_every_truncation_is_bad_size(library, image):
    metadata = load_metadata()
    for size in range(len(image)):
        data = image[:size]
        assert cimpl.store_load(data, library).name == "BAD_SIZE", size
        assert store._check(data, metadata)[0] == "BAD_SIZE", size


def test_null_image(library):
    c = cimpl.store_load(None, library)
    assert c.name == "BAD_ARG"
    py = store.load_store_image(None)
    assert py.status == "BAD_ARG" and py.params_crc == c.params_crc
    assert_params_equal(c.params, py.params)


# ---------------------------------------------------------------------------------------- properties

@pytest.fixture(scope="module")
def images(generated_lut) -> list[bytes]:
    return [store.store_image(custom_params(), custom_lut()), store.store_image(load_defaults(), generated_lut)]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_any_single_bit_flip_is_refused(library, images, data):
    image = data.draw(st.sampled_from(images), label="image")
    bit = data.draw(st.integers(0, 8 * len(image) - 1), label="bit")
    flipped = bytearray(image)
    flipped[bit // 8] ^= 1 << (bit % 8)
    flipped = bytes(flipped)
    c = cimpl.store_load(flipped, library)
    assert c.name != "OK"
    with pytest.raises(StoreError) as caught:
        store.read_store_image(flipped)
    assert caught.value.status == c.name


finite_f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


# a 32 x 32 table is 1024 floats: Hypothesis discards some of those large draws (filter_too_much), by chance
@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.filter_too_much,
                                 HealthCheck.data_too_large])
@given(n_v=st.integers(2, 32), n_m=st.integers(2, 32), data=st.data())
def test_any_table_round_trips(library, n_v, n_m, data):
    # what mrs_lut_valid and mrs_params_check accept (anything else is refused: test_reader_agrees_with_c)
    step = st.floats(2.0 ** -10, 1024.0, width=32)
    axes = [data.draw(finite_f32), data.draw(step), data.draw(finite_f32), data.draw(step)]
    grid = np.array(data.draw(st.lists(st.floats(0.0, 6.0, width=32), min_size=n_v * n_m, max_size=n_v * n_m)),
                    dtype=np.float32).reshape(n_v, n_m)
    lut = Lut.build(*axes, grid)
    params = custom_params().replace(ff_g2=data.draw(st.floats(0.0, 1000.0, width=32)),
                                     fs_stale_ticks=data.draw(st.integers(1, 10000)),
                                     fs_mode=data.draw(st.integers(0, 1)))
    image = store.store_image(params, lut)
    c = cimpl.store_load(image, library)
    assert c.name == "OK"
    assert_params_equal(c.params, params)
    assert_lut_equal(c.lut, lut)
    assert c.params_crc == params_crc(params)
    back_params, back_crc, back_lut = store.read_store_image(image)
    assert back_params == params and back_crc == c.params_crc
    assert_lut_equal(c.lut, back_lut)
