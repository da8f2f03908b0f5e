"""The parameter store image: writer, and a mirror of the firmware's reader
(firmware/port/common/mrs_store.h/.c, mrs_store_load); keep the two in step.

The board keeps its parameter set and TTC lookup table in one flash sector (STM32F405 sector 11,
SECTOR_ADDR, SECTOR_SIZE bytes). The host writes the image of that sector: under QEMU it is loaded with
``-device loader,file=store.bin,addr=0x080E0000``, on a board it is flashed. Layout (little-endian)::

    offset  size
    0       4          magic b"MRS1"
    4       2          format version (VERSION)
    6       2          n_params (the firmware's MRS_PARAM_COUNT)
    8       4          table CRC: CRC-32 over the parameter names in table order, each followed by a 0 byte
    12      4 n        the values as float32 in table order (integer parameters as float32)
    ..      4          params_crc (mrseat.control.params.params_crc, = mrs_params_crc)
    ..      2 + 2      n_v, n_m (2..32 each)
    ..      4 * 4      v0_min_m_s, v0_step_m_s, mass_min_kg, mass_step_kg (float32)
    ..      4 n_v n_m  currents (float32, row-major)
    ..      4          lut crc as stored (Lut.crc)
    ..      4          image CRC: CRC-32 over every byte before it

The CRC-32 is that of mrs_crc32: IEEE 802.3, reflected, init and xorout 0xFFFFFFFF, in zlib's convention
(mrs_crc32(crc, data, n) == zlib.crc32(data, crc)): the host's one implementation, mrseat.paramschema.crc32.

This image is the one persisted form of a parameter set and table: the board's flash sector, QEMU's loader
file and the host executable's ``mrseat-node --store FILE`` (write_store_file) all read it with mrs_store_load.

The table order and names are those of config/params.toml (load_metadata, the one checked loader), from which
the firmware's MRS_PARAM_META is generated; ``config`` everywhere is a config directory (None =
mrseat.config.config_dir()).
"""
from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..control.lut import MAX_M, MAX_V, Lut, lut_valid
from ..control.params import ParamMeta, Params, check as params_check, crc32, defaults_from, load_metadata, params_crc

SECTOR_ADDR = 0x080E0000  # MRS_STORE_SECTOR_ADDR: STM32F405 flash sector 11
SECTOR_SIZE = 0x20000  # MRS_STORE_SECTOR_SIZE: 128 KB
MAGIC = b"MRS1"
VERSION = 1  # MRS_STORE_VERSION
HEADER_SIZE = 12  # MRS_STORE_HEADER_SIZE
ERASED = 0xFF  # the value of an erased flash byte

# mrs_store_status_t, in its order (the value of a status is its index).
STATUS_NAMES: tuple[str, ...] = ("OK", "EMPTY", "BAD_MAGIC", "BAD_VERSION", "BAD_SIZE", "BAD_TABLE", "BAD_CRC",
                                 "BAD_VALUE", "BAD_ARG", "BAD_RANGE", "BAD_PARAMS_CRC", "BAD_LUT")
# What a port flags with FAULT_STORE: every status but OK and EMPTY (a fresh board runs on its defaults).
REFUSED = tuple(name for name in STATUS_NAMES if name not in ("OK", "EMPTY"))
STATUS = {name: code for code, name in enumerate(STATUS_NAMES)}

_INT_MAX = {"u8": 255.0, "u16": 65535.0}
_TYPES = ("f32", "u16", "u8")


class StoreError(ValueError):
    """A store image the firmware refuses: status is the mrs_store_status_name of the C ("BAD_CRC", ...)."""

    def __init__(self, status: str, detail: str = ""):
        self.status = status
        self.detail = detail
        super().__init__(f"parameter store: {status}" + (f": {detail}" if detail else ""))


@dataclass(frozen=True)
class StoreLoad:
    """What mrs_store_load_why gives: the status name, the parameter set, the CRC it is to be checked against,
    the lookup table, and bad_param (1 + the table index of a refused parameter, else 0). For every status but
    OK these are the defaults, their CRC and the generated table (never a part of the image): mrs_init runs on
    them without a fault, and the port flags FAULT_STORE for the statuses of REFUSED."""

    status: str
    params: Params
    params_crc: int
    lut: Lut
    bad_param: int = 0

    @property
    def refused(self) -> bool:
        return self.status in REFUSED

    @property
    def ok(self) -> bool:
        return self.status == "OK"


# ---------------------------------------------------------------------------------------- helpers

def _metadata(config: str | Path | None) -> list[ParamMeta]:
    return load_metadata(config)


def table_crc(metadata: Sequence[Any] | None = None, config: str | Path | None = None) -> int:
    """mrs_store_table_crc: CRC-32 over the parameter names in table order, each name's bytes and a 0 byte.
    metadata: ParamMeta rows or names (None = load_metadata(config))."""
    rows = _metadata(config) if metadata is None else metadata
    names = [row if isinstance(row, str) else row.name for row in rows]
    return crc32(b"".join(name.upper().encode("ascii") + b"\0" for name in names))


def store_size(n_v: int, n_m: int, n_params: int | None = None, config: str | Path | None = None) -> int:
    """mrs_store_size: bytes of the content of an image (44 + 4 n_params + 4 n_v n_m); 0 when n_v or n_m is
    out of 2..32. n_params None = the length of the parameter table of config."""
    if not (2 <= n_v <= MAX_V and 2 <= n_m <= MAX_M):
        return 0
    if n_params is None:
        n_params = len(_metadata(config))
    return 44 + 4 * n_params + 4 * n_v * n_m


def seal(body: bytes) -> bytes:
    """body followed by its image CRC (little-endian): re-seal an image edited on purpose (fault injection)."""
    return bytes(body) + struct.pack("<I", crc32(body))


def write_store_file(path: str | Path, params: Params, lut: Lut, config: str | Path | None = None) -> Path:
    """Write the store image of params and lut to path (content only, as mrseat-node --store reads it)."""
    path = Path(path)
    path.write_bytes(store_image(params, lut, config))
    return path


def pad(image: bytes, size: int = SECTOR_SIZE) -> bytes:
    """The image followed by erased bytes (0xFF) up to size: the whole sector as it reads after flashing."""
    if len(image) > size:
        raise ValueError(f"store image of {len(image)} bytes does not fit {size} bytes")
    return bytes(image) + bytes([ERASED]) * (size - len(image))


def _f32_bits(value: Any) -> int:
    return struct.unpack("<I", np.array(value, dtype="<f4").tobytes())[0]


def _finite_bits(bits: int) -> bool:
    return ((bits >> 23) & 0xFF) != 0xFF


# ---------------------------------------------------------------------------------------- writer

def store_image(params: Params, lut: Lut, config: str | Path | None = None) -> bytes:
    """The store image (content only, no padding; see pad) of a parameter set and a lookup table.

    params_crc is computed (mrseat.control.params.params_crc in table order); the lut's crc is written as it
    is (Lut.build computes it; a Lut carrying a wrong one yields an image the reader refuses as BAD_LUT).
    Ranges are not checked (the reader refuses them as BAD_RANGE: a fault-injection test can write one).
    What the format cannot hold raises
    ValueError instead of being written: a non-finite value, a table axis out of 2..32 points, fewer
    entries than n_v * n_m, or a table parameter that is not a field of Params."""
    metadata = _metadata(config)
    values = params.as_dict()
    out = bytearray()
    out += MAGIC
    out += struct.pack("<HHI", VERSION, len(metadata), table_crc(metadata))
    for row in metadata:
        name = row.name.lower()
        if name not in values:
            raise ValueError(f"parameter {row.name} of the table is not a field of Params")
        bits = _f32_bits(params.value_f32(name))
        if not _finite_bits(bits):
            raise ValueError(f"parameter {row.name} is not finite: {values[name]!r}")
        out += struct.pack("<I", bits)
    out += struct.pack("<I", params_crc(params, metadata))
    n_v, n_m = int(lut.n_v), int(lut.n_m)
    if not (2 <= n_v <= MAX_V and 2 <= n_m <= MAX_M):
        raise ValueError(f"lookup table of {n_v} x {n_m} points: each axis takes 2..{MAX_V}")
    table = np.asarray(lut.current_A, dtype=np.float32).reshape(-1)
    if table.size < n_v * n_m:
        raise ValueError(f"lookup table has {table.size} entries, fewer than {n_v} x {n_m}")
    floats = np.concatenate([np.array([lut.v0_min_m_s, lut.v0_step_m_s, lut.mass_min_kg, lut.mass_step_kg],
                                      dtype=np.float32), table[: n_v * n_m]]).astype("<f4")
    if not np.all(np.isfinite(floats)):
        raise ValueError("lookup table holds a non-finite value")
    out += struct.pack("<HH", n_v, n_m)
    out += floats.tobytes()
    out += struct.pack("<I", int(lut.crc) & 0xFFFFFFFF)
    return seal(bytes(out))


# ---------------------------------------------------------------------------------------- reader

def _default_lut(config: str | Path | None) -> Lut:
    """MRS_LUT: the table the firmware was generated from (config/controller/ttc_table.toml)."""
    path = None if config is None else Path(config) / "controller" / "ttc_table.toml"
    return Lut.from_toml(path)


def _u16(data: bytes, off: int) -> int:
    return data[off] | (data[off + 1] << 8)


def _u32(data: bytes, off: int) -> int:
    return struct.unpack_from("<I", data, off)[0]


def _check(data: bytes, metadata: Sequence[ParamMeta]) -> tuple[str, dict[str, Any] | None, int, Lut | None]:
    """The checks of mrs_store_load in its order: (status, values, stored params_crc, lut)."""
    status, values, stored_crc, lut, _ = _check_why(data, metadata)
    return status, values, stored_crc, lut


def _check_why(data: bytes, metadata: Sequence[ParamMeta]
               ) -> tuple[str, dict[str, Any] | None, int, Lut | None, int]:
    """mrs_store_load_why: (status, values, stored params_crc, lut, bad_param); values and lut None unless OK."""
    status, values, stored_crc, lut, bad = _parse(data, metadata)
    if status != "OK":
        return status, None, 0, None, bad
    assert values is not None and lut is not None
    # what mrs_init would fault on refuses the whole image (mrs_store.c, in its order)
    params = defaults_from(metadata).replace(**{name.lower(): v for name, v in values.items()})
    bad = params_check(params, metadata)
    if bad:
        return "BAD_RANGE", None, 0, None, bad
    if stored_crc != params_crc(params, metadata):
        return "BAD_PARAMS_CRC", None, 0, None, 0
    if not lut_valid(lut):
        return "BAD_LUT", None, 0, None, 0
    return "OK", values, stored_crc, lut, 0


def _parse(data: bytes, metadata: Sequence[ParamMeta]) -> tuple[str, dict[str, Any] | None, int, Lut | None, int]:
    """The format checks of mrs_store_load_why, up to the values: (status, values, stored params_crc, lut,
    bad_param)."""
    size = len(data)
    if size < 4:
        return "BAD_SIZE", None, 0, None, 0
    if data[:4] == bytes([ERASED]) * 4:
        return "EMPTY", None, 0, None, 0
    if data[:4] != MAGIC:
        return "BAD_MAGIC", None, 0, None, 0
    if size < 6:
        return "BAD_SIZE", None, 0, None, 0
    if _u16(data, 4) != VERSION:
        return "BAD_VERSION", None, 0, None, 0
    if size < 8:
        return "BAD_SIZE", None, 0, None, 0
    n_params = _u16(data, 6)
    if n_params != len(metadata):
        return "BAD_SIZE", None, 0, None, 0
    off_dims = HEADER_SIZE + 4 * n_params + 4
    if size < off_dims + 4:
        return "BAD_SIZE", None, 0, None, 0
    n_v, n_m = _u16(data, off_dims), _u16(data, off_dims + 2)
    if not (2 <= n_v <= MAX_V and 2 <= n_m <= MAX_M):
        return "BAD_SIZE", None, 0, None, 0
    n = n_v * n_m
    off_axes = off_dims + 4
    off_currents = off_axes + 16
    off_lut_crc = off_currents + 4 * n
    off_image_crc = off_lut_crc + 4
    if size < off_image_crc + 4:
        return "BAD_SIZE", None, 0, None, 0
    if crc32(data[:off_image_crc]) != _u32(data, off_image_crc):
        return "BAD_CRC", None, 0, None, 0
    if _u32(data, 8) != table_crc(metadata):
        return "BAD_TABLE", None, 0, None, 0
    values: dict[str, Any] = {}
    for index, row in enumerate(metadata):
        if row.type not in _TYPES:
            return "BAD_TABLE", None, 0, None, 0
        bits = _u32(data, HEADER_SIZE + 4 * index)
        if not _finite_bits(bits):
            return "BAD_VALUE", None, 0, None, index + 1
        value = float(struct.unpack("<f", struct.pack("<I", bits))[0])
        if row.type == "f32":
            values[row.name] = np.float32(value)
            continue
        if not (0.0 <= value <= _INT_MAX[row.type]) or not value.is_integer():
            return "BAD_VALUE", None, 0, None, index + 1
        values[row.name] = int(value)
    floats = []
    for k in range(4 + n):
        bits = _u32(data, off_axes + 4 * k)
        if not _finite_bits(bits):
            return "BAD_VALUE", None, 0, None, 0
        floats.append(bits)
    as_f32 = np.array(floats, dtype="<u4").view("<f4").astype(np.float32)
    lut = Lut(n_v, n_m, as_f32[0], as_f32[1], as_f32[2], as_f32[3], as_f32[4:], _u32(data, off_lut_crc))
    return "OK", values, _u32(data, HEADER_SIZE + 4 * n_params), lut, 0


def load_store_image(data: bytes | bytearray | memoryview | None, config: str | Path | None = None) -> StoreLoad:
    """mrs_store_load_why: never raises on a bad image; the status says what was wrong and the outputs are the
    firmware's fallback (see StoreLoad). data None is BAD_ARG (the C's NULL image)."""
    metadata = _metadata(config)
    defaults = defaults_from(metadata)
    if data is None:
        status, values, stored_crc, lut, bad = "BAD_ARG", None, 0, None, 0
    else:
        status, values, stored_crc, lut, bad = _check_why(bytes(data), metadata)
    if status == "OK":
        assert values is not None and lut is not None
        return StoreLoad(status, defaults.replace(**{name.lower(): v for name, v in values.items()}), stored_crc,
                         lut)
    return StoreLoad(status, defaults, params_crc(defaults, metadata), _default_lut(config), bad)


def reason(status: str, bad_param: int = 0, config: str | Path | None = None) -> str:
    """mrs_store_reason: the status name, and the refused parameter's name when there is one ("BAD_RANGE FF_G1")."""
    if bad_param:
        metadata = _metadata(config)
        if 1 <= bad_param <= len(metadata):
            return f"{status} {metadata[bad_param - 1].name}"
    return status


def read_store_image(data: bytes | bytearray | memoryview, config: str | Path | None = None
                     ) -> tuple[Params, int, Lut]:
    """(params, stored params_crc, lut) of a store image; StoreError(status name) for any status but OK,
    EMPTY included (the board would then run on its defaults: load_store_image gives them)."""
    if data is None:
        raise StoreError("BAD_ARG", "no image")
    metadata = _metadata(config)
    status, values, stored_crc, lut, bad = _check_why(bytes(data), metadata)
    if status != "OK":
        raise StoreError(status, reason(status, bad, config) if bad else "")
    assert values is not None and lut is not None
    params = defaults_from(metadata).replace(**{name.lower(): v for name, v in values.items()})
    return params, stored_crc, lut
