"""The TTC lookup table: mirror of firmware/core/mrs_lut.h and of mrs_lut_valid, axis_locate and
mrs_lut_current_A in firmware/core/mrs_core.c; keep the two in step.

Coil current over (drop velocity, total mass) on a uniform grid, bilinear, float32 throughout.
current_A is flat and row-major like the C array: index = iv * n_m + im.
"""
from __future__ import annotations

import math
import struct
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import config_dir as _default_config_dir
from ..paramschema import crc32

F32 = np.float32
MAX_V = 32  # MRS_LUT_MAX_V
MAX_M = 32  # MRS_LUT_MAX_M
_ZERO = F32(0.0)
_CURRENT_LIMIT = F32(6.0)  # the 6.0f bound of mrs_lut_valid


@dataclass(frozen=True, eq=False)
class Lut:
    """mrs_lut_t. crc is the stored CRC (what the generated table carries)."""

    n_v: int
    n_m: int
    v0_min_m_s: np.float32
    v0_step_m_s: np.float32
    mass_min_kg: np.float32
    mass_step_kg: np.float32
    current_A: np.ndarray
    crc: int

    def __post_init__(self):
        with np.errstate(all="ignore"):
            for name in ("v0_min_m_s", "v0_step_m_s", "mass_min_kg", "mass_step_kg"):
                object.__setattr__(self, name, F32(getattr(self, name)))
            table = np.array(self.current_A, dtype=np.float32).reshape(-1)
        table.setflags(write=False)
        object.__setattr__(self, "current_A", table)
        object.__setattr__(self, "n_v", int(self.n_v) & 0xFFFF)
        object.__setattr__(self, "n_m", int(self.n_m) & 0xFFFF)
        object.__setattr__(self, "crc", int(self.crc) & 0xFFFFFFFF)

    @classmethod
    def build(cls, v0_min_m_s: float, v0_step_m_s: float, mass_min_kg: float, mass_step_kg: float,
              current_A: Any, crc: int | None = None) -> "Lut":
        """From a (n_v, n_m) array of currents; crc None = the correct CRC (as codegen stores it)."""
        grid = np.asarray(current_A, dtype=np.float32)
        if grid.ndim != 2:
            raise ValueError("current_A must be a 2-D array (n_v, n_m)")
        n_v, n_m = grid.shape
        with np.errstate(all="ignore"):  # as __post_init__: an overflow to inf is the caller's to find (lut_valid)
            v0_min, v0_step = F32(v0_min_m_s), F32(v0_step_m_s)
            mass_min, mass_step = F32(mass_min_kg), F32(mass_step_kg)
        lut = cls(n_v, n_m, v0_min, v0_step, mass_min, mass_step, grid.reshape(-1), 0)
        if crc is None:
            crc = lut_crc(lut)
        object.__setattr__(lut, "crc", int(crc) & 0xFFFFFFFF)
        return lut

    @classmethod
    def from_toml(cls, path: str | Path | None = None) -> "Lut":
        """Read config/controller/ttc_table.toml (or path): a [grid] table with v0_min, v0_step, n_v,
        mass_min, mass_step, n_m, and a [table] table with current_A as n_v arrays of n_m numbers.
        The CRC is computed, as codegen does when it writes the C table. Checking the file (ranges,
        unknown keys) is mrseat.codegen.lut's job; this reads what the firmware would hold."""
        if path is None:
            path = _default_config_dir() / "controller" / "ttc_table.toml"
        path = Path(path)
        with open(path, "rb") as handle:
            table = tomllib.load(handle)
        grid = table.get("grid")
        if not isinstance(grid, dict):
            raise ValueError(f"{path}: missing [grid] table")
        rows = table.get("table", {}).get("current_A", grid.get("current_A"))
        if rows is None:
            raise ValueError(f"{path}: missing current_A")
        n_v, n_m = int(grid["n_v"]), int(grid["n_m"])
        if len(rows) != n_v or any(len(row) != n_m for row in rows):
            raise ValueError(f"{path}: current_A is not {n_v} rows of {n_m}")
        return cls.build(grid["v0_min"], grid["v0_step"], grid["mass_min"], grid["mass_step"], rows)

    def grid(self) -> np.ndarray:
        """The table as (n_v, n_m)."""
        return self.current_A[: self.n_v * self.n_m].reshape(self.n_v, self.n_m)


def _is_finite(x: np.float32) -> bool:
    with np.errstate(all="ignore"):
        return bool((x == x) and ((x - x) == _ZERO))


def lut_crc(lut: Lut) -> int:
    """The CRC mrs_lut_valid computes, and codegen writes into MRS_LUT (the one definition): mrs_crc32 over
    n_v, n_m (u16 LE), the four axis floats and the n_v * n_m currents (f32 LE), in that order."""
    n = lut.n_v * lut.n_m
    head = struct.pack("<HH", lut.n_v, lut.n_m)
    axes = np.array([lut.v0_min_m_s, lut.v0_step_m_s, lut.mass_min_kg, lut.mass_step_kg], dtype="<f4")
    body = np.asarray(lut.current_A[:n], dtype="<f4")
    return crc32(head + axes.tobytes() + body.tobytes())


def lut_valid(lut: Lut | None) -> bool:
    """mrs_lut_valid."""
    if lut is None or lut.n_v < 2 or lut.n_v > MAX_V or lut.n_m < 2 or lut.n_m > MAX_M:
        return False
    if (not _is_finite(lut.v0_min_m_s) or not _is_finite(lut.mass_min_kg) or not (lut.v0_step_m_s > _ZERO)
            or not (lut.mass_step_kg > _ZERO) or not _is_finite(lut.v0_step_m_s)
            or not _is_finite(lut.mass_step_kg)):
        return False
    n = lut.n_v * lut.n_m
    if lut.current_A.size < n:
        return False  # (no C counterpart: the C array always holds MAX_V * MAX_M entries)
    for k in range(n):
        c = lut.current_A[k]
        if not _is_finite(c) or c < _ZERO or c > _CURRENT_LIMIT:
            return False
    return lut_crc(lut) == lut.crc


def _clampf(x, lo, hi):
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


def _to_u16(f: np.float32) -> int:
    """(uint16_t)f for the f >= 0 of axis_locate. NaN is undefined behaviour in C; the x86-64 and
    Cortex-M4 conversions both give 0, which is what this returns."""
    if not math.isfinite(float(f)):
        return 0
    return int(f) & 0xFFFF


def axis_locate(x, x_min, step, n: int) -> tuple[int, np.float32]:
    """Index of the lower node and the fraction towards the next on one uniform axis."""
    top = F32((n - 1) & 0xFFFFFFFF)  # (float)(n - 1u)
    f = _clampf((x - x_min) / step, _ZERO, top)
    i = _to_u16(f)
    if i >= ((n - 1) & 0xFFFF):
        i = (n - 2) & 0xFFFF
    return i, f - F32(i)


def lut_current_A(lut: Lut, v0_m_s, mass_kg) -> np.float32:
    """mrs_lut_current_A: bilinear in (v0, mass), clamped to the grid."""
    with np.errstate(all="ignore"):
        v0_m_s = F32(v0_m_s)
        mass_kg = F32(mass_kg)
        iv, tv = axis_locate(v0_m_s, lut.v0_min_m_s, lut.v0_step_m_s, lut.n_v)
        im, tm = axis_locate(mass_kg, lut.mass_min_kg, lut.mass_step_kg, lut.n_m)
        k = (iv * lut.n_m + im) & 0xFFFFFFFF
        table = lut.current_A
        c00 = table[k]
        c01 = table[k + 1]
        c10 = table[k + lut.n_m]
        c11 = table[k + lut.n_m + 1]
        c0 = c00 + (c01 - c00) * tm
        c1 = c10 + (c11 - c10) * tm
        return c0 + (c1 - c0) * tv
