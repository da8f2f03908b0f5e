"""The TTC lookup table file config/controller/ttc_table.toml: format, checks, and its CRC.

Format (SI units; comments carry the provenance, and an optional [provenance] table is copied
into the generated C as a comment):

    [grid]
    v0_min = 1.0        # m/s, first drop velocity (>= 0)
    v0_step = 0.5       # m/s (> 0)
    n_v = 19            # points along v0, 2..MRS_LUT_MAX_V (32)
    mass_min = 40.0     # kg, first total mass (> 0)
    mass_step = 10.0    # kg (> 0)
    n_m = 17            # points along mass, 2..MRS_LUT_MAX_M (32)

    [table]
    current_A = [       # n_v rows (one per v0), each of n_m currents (one per mass), in [0, 6] A
      [0.1, 0.2, ...],
      ...
    ]

    [provenance]        # optional: strings, numbers or booleans
    generator = "mrseat.codegen.lut_seed"

The firmware holds the table as mrs_lut_t (firmware/core/mrs_lut.h), row-major, index iv * n_m + im.
Its crc field is mrseat.control.lut.lut_crc (the one definition, shared with the mirror): CRC-32 (mrs_crc32)
over n_v and n_m as little-endian u16, then v0_min, v0_step, mass_min, mass_step, then the n_v * n_m currents
in row-major order, each as little-endian float32.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import config as _config
from ..config import load
from ..control.lut import Lut

TABLE_FILE = "controller/ttc_table.toml"
MAX_V = 32  # MRS_LUT_MAX_V in firmware/core/mrs_lut.h
MAX_M = 32  # MRS_LUT_MAX_M
CURRENT_MAX_A = 6.0
GRID_KEYS = ("v0_min", "v0_step", "n_v", "mass_min", "mass_step", "n_m")


@dataclass(frozen=True)
class TtcTable:
    """The checked table; every float already rounded to float32 (what the firmware holds)."""

    v0_min_m_s: float
    v0_step_m_s: float
    mass_min_kg: float
    mass_step_kg: float
    current_A: tuple[tuple[float, ...], ...]  # n_v rows of n_m
    provenance: tuple[tuple[str, str], ...] = ()

    @property
    def n_v(self) -> int:
        return len(self.current_A)

    @property
    def n_m(self) -> int:
        return len(self.current_A[0])

    def flat(self) -> list[float]:
        return [x for row in self.current_A for x in row]

    def as_lut(self) -> Lut:
        """The table as the firmware holds it (mrs_lut_t), with its CRC computed."""
        return Lut.build(self.v0_min_m_s, self.v0_step_m_s, self.mass_min_kg, self.mass_step_kg, self.current_A)

    def crc(self) -> int:
        """The mrs_lut_t crc field (mrseat.control.lut.lut_crc)."""
        return self.as_lut().crc


def _f32(x: float) -> float:
    return float(np.float32(x))


def parse_table(data: dict, file: str) -> TtcTable:
    root = _config.Section(data, file)
    root.check_keys(("grid", "table", "provenance"))
    grid = root.sub("grid")
    grid.check_keys(GRID_KEYS)
    n_v = grid.integer("n_v", 2, MAX_V)
    n_m = grid.integer("n_m", 2, MAX_M)
    v0_min = grid.number("v0_min", 0.0, 1000.0)
    v0_step = grid.number("v0_step", 0.0, 1000.0, lo_open=True)
    mass_min = grid.number("mass_min", 0.0, 1.0e5, lo_open=True)
    mass_step = grid.number("mass_step", 0.0, 1.0e5, lo_open=True)
    table = root.sub("table")
    table.check_keys(("current_A",))
    rows = table.raw("current_A")
    if not isinstance(rows, list) or len(rows) != n_v:
        raise table.error("current_A", f"expected an array of n_v = {n_v} rows")
    current = []
    for iv, row in enumerate(rows):
        key = f"current_A[{iv}]"
        if not isinstance(row, list) or len(row) != n_m:
            raise table.error(key, f"expected an array of n_m = {n_m} numbers")
        out = []
        for im, x in enumerate(row):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) \
                    or not 0.0 <= x <= CURRENT_MAX_A:
                raise table.error(f"{key}[{im}]", f"{x!r} is not a finite current in [0, {CURRENT_MAX_A:g}] A")
            out.append(_f32(x))
        current.append(tuple(out))
    provenance = []
    if root.has("provenance"):
        prov = root.sub("provenance")
        for key in prov.keys():
            value = prov.raw(key)
            if not isinstance(value, (str, int, float, bool)):
                raise prov.error(key, "expected a string, number or boolean")
            text = str(value)
            if "*/" in text or "\n" in text:
                raise prov.error(key, "must be one line without '*/' (it goes into a C comment)")
            provenance.append((key, text))
    return TtcTable(_f32(v0_min), _f32(v0_step), _f32(mass_min), _f32(mass_step), tuple(current), tuple(provenance))


def load_table(config_dir: str | Path | None = None) -> TtcTable:
    """Read and check <config>/controller/ttc_table.toml."""
    path = Path(config_dir if config_dir is not None else _config.config_dir()) / TABLE_FILE
    return parse_table(load(path).data, str(path))

