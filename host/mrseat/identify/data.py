"""Test data for identification: CSV with SI columns, a SIL campaign's trace.csv, or ISO-MME (ISO/TS 13499).

Every reader returns a Record: the time (s, strictly increasing) and the named SI channels the identification
asks for, checked (present, finite, not all zero, enough samples). What is wrong is a DataError naming the file,
the column and why (the CLI exits 2 on it).

Columns (SI; a unit suffix in place of the SI one is converted, e.g. `pelvis_accel_g`, `lumbar_kN`, `t_ms`):
  empirical  t_s, velocity_m_s, current_A, force_N
  cyclic     t_s, displacement_m, velocity_m_s, current_A, force_N
  occupant   t_s, seat_accel_m_s2, pelvis_accel_m_s2, lumbar_N, chest_accel_m_s2, head_accel_m_s2
Accelerations are kinematic and upward positive; the lumbar load is compression positive.
"""
from __future__ import annotations

import csv
import hashlib
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..physics.scenarios import InputError
from ..units import G, INCH, KN_TO_N, LBF

KINDS = {
    "empirical": ("velocity_m_s", "current_A", "force_N"),
    "cyclic": ("displacement_m", "velocity_m_s", "current_A", "force_N"),
    "occupant": ("seat_accel_m_s2", "pelvis_accel_m_s2", "lumbar_N", "chest_accel_m_s2", "head_accel_m_s2"),
}
MIN_SAMPLES = {"empirical": 8, "cyclic": 16, "occupant": 50}

# SI suffix -> {other suffix: factor to SI}; a column is its base name plus one of these
_UNITS = {
    "s": {"s": 1.0, "ms": 1e-3},
    "m_s2": {"m_s2": 1.0, "ms2": 1.0, "g": G},
    "N": {"N": 1.0, "kN": KN_TO_N, "lbf": LBF},
    "m_s": {"m_s": 1.0, "mm_s": 1e-3, "in_s": INCH},
    "m": {"m": 1.0, "mm": 1e-3, "in": INCH},
    "A": {"A": 1.0, "mA": 1e-3},
}
_SI_SUFFIX = re.compile(r"^(.*?)_(m_s2|m_s|N|m|A|s)$")

# a SIL campaign's trace.csv (mrseat.results.TRACE_COLUMNS): how each identification reads it
TRACE_MARKERS = ("stroke_m", "rel_velocity_m_s", "damper_N")


class DataError(InputError):
    """Test data that cannot be identified from: names the file, the column and why."""

    def __init__(self, file: str | Path, column: str, reason: str):
        self.file, self.column, self.reason = str(file), column, reason
        ValueError.__init__(self, f"{file}: column {column!r}: {reason}")
        self.flag = "--data"


@dataclass(frozen=True)
class Record:
    file: str
    sha256: str
    t_s: np.ndarray
    channels: dict[str, np.ndarray]
    source: str  # "csv", "trace.csv" or "iso-mme"

    @property
    def n(self) -> int:
        return int(self.t_s.size)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.channels[name]


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 16), b""):
            digest.update(block)
    return digest.hexdigest()


def read(path: str | Path, kind: str) -> Record:
    """The channels of `kind` (KINDS) from a CSV, a trace.csv or an ISO-MME .mme file, checked."""
    path = Path(path)
    if kind not in KINDS:
        raise ValueError(f"kind {kind!r}: expected one of {list(KINDS)}")
    if not path.is_file():
        raise DataError(path, "-", "no such file")
    if path.suffix.lower() == ".mme":
        if kind != "occupant":
            raise DataError(path, "-", "ISO-MME data are read for the occupant identification only")
        from .isomme import read_mme

        t, channels = read_mme(path)
        source = "iso-mme"
    else:
        header, columns = _read_csv(path)
        if all(marker in header for marker in TRACE_MARKERS):
            t, channels = _from_trace(path, header, columns, kind)
            source = "trace.csv"
        else:
            t, channels = _from_columns(path, header, columns, kind)
            source = "csv"
    return check(Record(str(path), sha256_of(path), t, channels, source), kind)


def _read_csv(path: Path) -> tuple[list[str], list[np.ndarray]]:
    try:
        with path.open(newline="") as handle:
            rows = list(csv.reader(line for line in handle if line.strip() and not line.lstrip().startswith("#")))
    except UnicodeDecodeError:
        raise DataError(path, "-", "not a text CSV file") from None
    if not rows:
        raise DataError(path, "-", "empty: expected a header row of column names and data rows")
    header = [name.strip() for name in rows[0]]
    if len(set(header)) != len(header):
        raise DataError(path, next(h for h in header if header.count(h) > 1), "appears twice in the header")
    data = rows[1:]
    columns = []
    for j, name in enumerate(header):
        values = np.empty(len(data))
        for i, row in enumerate(data):
            if len(row) != len(header):
                raise DataError(path, name, f"row {i + 2} has {len(row)} fields, the header {len(header)}")
            try:
                values[i] = float(row[j])
            except ValueError:
                raise DataError(path, name, f"row {i + 2}: {row[j]!r} is not a number") from None
        columns.append(values)
    return header, columns


def _find(path: Path, header: list[str], columns: list[np.ndarray], wanted: str) -> np.ndarray:
    """Column `wanted` (base_SI), or base_OTHER converted to SI."""
    if wanted in header:
        return columns[header.index(wanted)]
    match = _SI_SUFFIX.match(wanted)
    assert match is not None, wanted
    base, si = match.groups()
    for suffix, factor in _UNITS[si].items():
        name = f"{base}_{suffix}"
        if name in header:
            return columns[header.index(name)] * factor
    near = [h for h in header if h.lower().startswith(base.lower().split("_")[0])]
    hint = f" (found {near}: the unit suffix must be one of {list(_UNITS[si])})" if near else ""
    raise DataError(path, wanted, f"missing; the header has {header}{hint}")


def _from_columns(path, header, columns, kind):
    t = _find(path, header, columns, "t_s")
    return t, {name: _find(path, header, columns, name) for name in KINDS[kind]}


def _from_trace(path, header, columns, kind):
    """A trace.csv: the piston's compression speed is -rel_velocity_m_s, the dissipative force damper_N (positive
    while compressing), the stroke the displacement; accelerations are the plant's kinematic ones (up positive)."""
    col = {name: columns[header.index(name)] for name in header}

    def need(name: str) -> np.ndarray:
        if name not in col:
            raise DataError(path, name, f"missing from this trace.csv (header {header})")
        return col[name]

    t = need("t_s")
    if kind == "empirical":
        channels = {"velocity_m_s": -need("rel_velocity_m_s"), "current_A": need("coil_current_A"),
                    "force_N": need("damper_N")}
    elif kind == "cyclic":
        channels = {"displacement_m": need("stroke_m"), "velocity_m_s": -need("rel_velocity_m_s"),
                    "current_A": need("coil_current_A"), "force_N": need("damper_N") + need("accumulator_N")}
    else:
        channels = {"seat_accel_m_s2": need("seat_accel_ms2"), "pelvis_accel_m_s2": need("pelvis_accel_ms2"),
                    "lumbar_N": need("lumbar_N"), "chest_accel_m_s2": need("chest_accel_ms2"),
                    "head_accel_m_s2": need("head_accel_ms2")}
    return t, channels


# The largest magnitude a channel of a seat or dummy test can carry, by its SI unit suffix: far above any test (a
# 100 kN load, 1000 m/s^2 = 100 g are large), far below where a least-squares fit overflows.
_LIMITS = {"_s": 1e5, "_m": 1e2, "_m_s": 1e3, "_m_s2": 1e6, "_N": 1e7, "_A": 1e3}


def _physical_limit(column: str) -> float:
    for suffix in sorted(_LIMITS, key=len, reverse=True):
        if column.endswith(suffix):
            return _LIMITS[suffix]
    return 1e12


def check(record: Record, kind: str) -> Record:
    """Refuse what cannot be identified from: too few samples, NaN/inf, time not increasing, a zero channel,
    a seat-pan acceleration whose integral is not a plausible motion."""
    path, t = record.file, record.t_s
    if record.n < MIN_SAMPLES[kind]:
        raise DataError(path, "t_s", f"{record.n} samples; the {kind} identification needs at least "
                        f"{MIN_SAMPLES[kind]}")
    for name, values in [("t_s", t), *record.channels.items()]:
        bad = ~np.isfinite(values)
        if bad.any():
            raise DataError(path, name, f"{int(bad.sum())} non-finite values (NaN/inf), the first at row "
                            f"{int(np.argmax(bad)) + 2}")
        limit = _physical_limit(name)
        if np.any(np.abs(values) > limit):
            row = int(np.argmax(np.abs(values) > limit)) + 2
            raise DataError(path, name, f"{values[row - 2]:.6g} at row {row} is beyond any test rig (|value| <= "
                            f"{limit:g} in SI): a unit or a corrupt row")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        i = int(np.argmax(steps <= 0.0))
        raise DataError(path, "t_s", f"time does not increase at row {i + 3} ({t[i]:.9g} s then {t[i + 1]:.9g} s)")
    for name, values in record.channels.items():
        if not np.any(values != 0.0):
            raise DataError(path, name, "all zero: the channel carries no signal")
    if kind == "occupant":
        _check_base_motion(record)
    return record


# a measured seat motion the seat can have: any tool's impact speed is at most 30 m/s, a drop tower 20 m high
MAX_BASE_SPEED_M_S, MAX_BASE_TRAVEL_M = 30.0, 20.0


def _check_base_motion(record: Record) -> None:
    """The seat-pan acceleration integrated from rest must stay a motion a seat test can make: a channel in g
    labelled m/s^2, a sign or offset error, or a long drift gives speeds of hundreds of m/s."""
    t, a = record.t_s, record["seat_accel_m_s2"]
    v = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(t))])
    z = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    if np.max(np.abs(v)) > MAX_BASE_SPEED_M_S:
        i = int(np.argmax(np.abs(v) > MAX_BASE_SPEED_M_S))
        raise DataError(record.file, "seat_accel_m_s2", f"integrated from rest it reaches {v[i]:.3g} m/s at "
                        f"t = {t[i]:.4g} s (a seat test stays within {MAX_BASE_SPEED_M_S:g} m/s): check its "
                        "unit (g or m/s^2), sign and offset")
    if np.max(np.abs(z)) > MAX_BASE_TRAVEL_M:
        raise DataError(record.file, "seat_accel_m_s2", f"integrated twice from rest it travels "
                        f"{np.max(np.abs(z)):.3g} m (more than {MAX_BASE_TRAVEL_M:g} m): check its offset")


def uniform(record: Record, names: tuple[str, ...]) -> tuple[float, dict[str, np.ndarray]]:
    """The channels on a uniform grid from the first sample (the plant's base table needs a fixed step): the
    median step, the data interpolated onto it if the sampling is not already uniform to 1e-6."""
    t = record.t_s - record.t_s[0]
    step = float(np.median(np.diff(t)))
    n = int(math.floor(t[-1] / step + 1e-9)) + 1
    grid = np.arange(n) * step
    if n == t.size and np.allclose(t, grid, rtol=0.0, atol=1e-6 * step):
        return step, {name: np.array(record[name], dtype=float) for name in names}
    return step, {name: np.interp(grid, t, record[name]) for name in names}
