"""A small ISO-MME (ISO/TS 13499) reader: the .mme file, its Channel/ folder, the channel files (.001, .002, ...).

Why not pyisomme (PyPI): 1.1.0 pins numpy ~1.26, scipy ~1.12, pandas ~2.2 and astropy ~6.0, which conflict
with this project's environment (numpy 2, scipy 1.17); the part we need, a channel file's `Name :value` header
then one value a line, is a few lines.

Channel codes (16 characters, ISO/TS 13499 and its code list): 1 test object, 2 position, 3-6 main location,
7-12 fine locations, 13-14 physical dimension, 15 direction, 16 filter class, e.g. 11PELV0000H2ACZA. Mapped:
    seat_accel_m_s2    main location SEAT, dimension AC, direction Z
    pelvis_accel_m_s2  PELV  AC Z        chest_accel_m_s2  CHST AC Z        head_accel_m_s2  HEAD AC Z
    lumbar_N           LUSP  FO Z
Sign: ISO-MME follows SAE J211 (a dummy's and a seat's +Z points down, a spine load cell's +Fz is tension), so
each channel is negated into this project's convention (accelerations up positive, lumbar compression
positive). Units honoured: g, m/s**2 (m/s^2, m/s2), N, kN, daN. Of several matching channels the first file
in name order is taken; a channel's time axis is `Time of first sample` + k `Sampling interval`.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..units import G
from .data import DataError

CODES = {  # our channel: (main location, physical dimension, direction)
    "seat_accel_m_s2": ("SEAT", "AC", "Z"),
    "pelvis_accel_m_s2": ("PELV", "AC", "Z"),
    "chest_accel_m_s2": ("CHST", "AC", "Z"),
    "head_accel_m_s2": ("HEAD", "AC", "Z"),
    "lumbar_N": ("LUSP", "FO", "Z"),
}
J211_TO_OURS = -1.0  # +Z down (J211) -> up positive; +Fz tension -> compression positive
UNITS = {"g": G, "m/s**2": 1.0, "m/s^2": 1.0, "m/s2": 1.0, "n": 1.0, "kn": 1e3, "dan": 10.0}
_LINE = re.compile(r"^([^:]*[^:\s])\s*:(.*)$")


def _header_and_values(path: Path) -> tuple[dict[str, str], np.ndarray]:
    try:
        lines = path.read_text(encoding="latin-1").splitlines()
    except OSError as exc:
        raise DataError(path, "-", f"cannot be read ({exc.strerror})") from None
    header: dict[str, str] = {}
    start = len(lines)
    for i, line in enumerate(lines):
        text = line.strip()
        if not text:
            continue
        match = _LINE.match(text)
        if match is None:
            start = i
            break
        header.setdefault(match.group(1).strip(), match.group(2).strip())
    values = []
    for i, line in enumerate(lines[start:], start + 1):
        text = line.strip()
        if not text:
            continue
        if text.upper() == "NOVALUE":
            values.append(np.nan)
            continue
        try:
            values.append(float(text))
        except ValueError:
            raise DataError(path, header.get("Channel code", "-"), f"line {i}: {text!r} is not a number") from None
    return header, np.array(values)


def _number(path: Path, header: dict[str, str], key: str) -> float:
    try:
        return float(header[key])
    except KeyError:
        raise DataError(path, header.get("Channel code", "-"), f"header has no {key!r}") from None
    except ValueError:
        raise DataError(path, header.get("Channel code", "-"), f"{key!r} = {header[key]!r} is not a number") from None


def read_mme(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Time (s, from the seat channel's first sample) and the five occupant channels, SI, this project's signs."""
    mme, _ = _header_and_values(path)
    if not any(key.lower().startswith("data format edition") for key in mme):
        raise DataError(path, "-", "not an ISO-MME file (no 'Data format edition number' line)")
    folders = [p for p in path.parent.iterdir() if p.is_dir() and p.name.lower() == "channel"]
    if not folders:
        raise DataError(path, "-", f"no Channel/ folder beside it in {path.parent}")
    files = sorted(p for p in folders[0].iterdir() if re.fullmatch(r"\.\d{3}", p.suffix))
    found: dict[str, tuple[Path, dict[str, str], np.ndarray]] = {}
    for file in files:
        header, values = _header_and_values(file)
        code = header.get("Channel code", "").upper()
        if len(code) != 16:
            continue
        for name, (location, dimension, direction) in CODES.items():
            if name not in found and code[2:6] == location and code[12:14] == dimension and code[14] == direction:
                found[name] = (file, header, values)
    missing = [name for name in CODES if name not in found]
    if missing:
        location, dimension, direction = CODES[missing[0]]
        raise DataError(path, missing[0], f"no channel file in {folders[0]} has a code with main location "
                        f"{location}, dimension {dimension}, direction {direction}; missing: {missing}")
    times, channels = {}, {}
    for name, (file, header, values) in found.items():
        unit = header.get("Unit", "").strip().lower()
        if unit not in UNITS:
            raise DataError(file, header["Channel code"], f"unit {header.get('Unit', '')!r} is not one of "
                            f"{sorted(UNITS)}")
        step = _number(file, header, "Sampling interval")
        if not step > 0.0:
            raise DataError(file, header["Channel code"], f"sampling interval {step!r} s must be > 0")
        first = _number(file, header, "Time of first sample")
        times[name] = first + step * np.arange(values.size)
        channels[name] = J211_TO_OURS * UNITS[unit] * values
    t = times["seat_accel_m_s2"]
    for name, other in times.items():
        if other.size != t.size or not np.allclose(other, t, rtol=0.0, atol=1e-9):
            raise DataError(found[name][0], found[name][1]["Channel code"],
                            "its time axis differs from the seat channel's (resample to one axis)")
    return t, channels
