"""The C side of the parameter table: C types and enumerators, float32 literals, and MRS_PARAM_META_CRC.

The rows themselves come from the one loader of config/params.toml, mrseat.paramschema (re-exported here:
Param, load_params, defaults); the value CRC mrs_params_crc is mrseat.control.params.params_crc.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from ..paramschema import NAME_MAX, PARAMS_FILE, Param, crc32, defaults, load_params

__all__ = ["C_ENUM", "C_TYPE", "NAME_MAX", "PARAMS_FILE", "Param", "c_float", "defaults", "f32_text", "load_params",
           "meta_crc", "meta_text"]

C_TYPE = {"f32": "float", "u16": "uint16_t", "u8": "uint8_t"}
C_ENUM = {"f32": "MRS_PARAM_F32", "u16": "MRS_PARAM_U16", "u8": "MRS_PARAM_U8"}


def f32_text(x: float | int) -> str:
    """The float32 nearest x written exactly: repr of that float32 as a Python float (no f suffix)."""
    return repr(float(np.float32(x)))


def c_float(x: float | int) -> str:
    """A C float literal of the float32 nearest x: "2000.0f"."""
    return f"{f32_text(x)}f"


def meta_text(params: Sequence[Param]) -> str:
    """The text hashed into MRS_PARAM_META_CRC: one line per parameter in table order,
    "NAME TYPE DEFAULT MIN MAX\\n", numbers as the float32 text of the C literals (without f).
    Example: "CTL_RATE_HZ f32 2000.0 500.0 10000.0\\n"."""
    return "".join(f"{p.name} {p.type} {f32_text(p.default)} {f32_text(p.min)} {f32_text(p.max)}\n" for p in params)


def meta_crc(params: Sequence[Param]) -> int:
    """MRS_PARAM_META_CRC: CRC-32 (mrs_crc32) of meta_text(params) as ASCII."""
    return crc32(meta_text(params).encode("ascii"))
