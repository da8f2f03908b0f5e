"""The result record: JSON (never NaN or inf), CSV traces and plots."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .units import G, INCH

# The keys every `mrseat sim --json` record carries (issue 2's contract); other tools call them.
SIM_JSON_KEYS = ("stroke_m", "stroke_fraction", "t_stop_s", "end_stop_impact", "peak_stroking_load_N",
                 "energy_absorbed_J", "pelvis_peak_g", "chest_peak_g", "lumbar_peak_N", "lumbar_time_above_3800N_s",
                 "hic15", "dri", "yield_force_N", "ais", "inputs")


def plain(value: Any) -> Any:
    """numpy scalars and arrays to plain Python; refuse NaN and inf so no result prints them."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if not math.isfinite(value):
            raise ValueError("a result is not finite (NaN or inf); refusing to report it")
        return value
    return value


def to_json(record: dict, indent: int | None = 2) -> str:
    return json.dumps(plain(record), indent=indent, allow_nan=False)


TRACE_COLUMNS = ("stroke_m", "rel_velocity_m_s", "damper_N", "accumulator_N", "end_stop_N", "yield_N",
                 "seat_accel_ms2", "pelvis_accel_ms2", "chest_accel_ms2", "head_accel_ms2", "lumbar_N",
                 "floor_accel_ms2", "coil_current_A")


def write_csv(path: str | Path, t_s: np.ndarray, signals: dict[str, np.ndarray]) -> Path:
    """One row per recorded sample: time, then every trace column (1-D signals)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = [c for c in TRACE_COLUMNS if c in signals]
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["t_s", *columns])
        for i, t in enumerate(t_s):
            writer.writerow([f"{t:.6f}", *(f"{signals[c][i]:.6g}" for c in columns)])
    return path


def plot_run(path: str | Path, t_s: np.ndarray, signals: dict[str, np.ndarray], record: dict,
             title: str = "") -> Path:
    """Load, stroke, velocity and accelerations against time, with the SPEC §5 thresholds drawn in."""
    from matplotlib.figure import Figure  # no pyplot: no global state, no display needed

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ms = t_s * 1e3
    figure = Figure(figsize=(11, 8), layout="constrained")
    axes = figure.subplots(2, 2)
    ax = axes[0, 0]
    ax.plot(ms, (signals["damper_N"] + signals["accumulator_N"]) / 1e3, label="stroking load")
    if signals["end_stop_N"].max() > 0:
        ax.plot(ms, signals["end_stop_N"] / 1e3, label="end stop")
    if record.get("target_load_N"):
        ax.axhline(record["target_load_N"] / 1e3, ls="--", c="gray", label="target load")
    if record.get("lumbar_peak_N") is not None:
        ax.plot(ms, signals["lumbar_N"] / 1e3, label="lumbar (compression)")
        ax.axhline(3.8, ls=":", c="orange", label="lumbar 3.8 kN (30 ms)")
        ax.axhline(6.67, ls=":", c="red", label="lumbar 6.67 kN")
    ax.set(xlabel="time (ms)", ylabel="force (kN)", title="loads")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    ax.plot(ms, signals["stroke_m"] / INCH, label="stroke")
    usable = record["inputs"]["stroke_m"] / INCH
    ax.axhline(usable, ls="--", c="gray", label=f"usable stroke {usable:.1f} in")
    ax.set(xlabel="time (ms)", ylabel="stroke (in)", title="stroke")
    ax.legend(fontsize=7)
    ax = axes[1, 0]
    ax.plot(ms, -signals["rel_velocity_m_s"], label="piston speed")
    ax.set(xlabel="time (ms)", ylabel="m/s", title="stroking velocity")
    ax2 = ax.twinx()
    ax2.plot(ms, signals["yield_N"] / 1e3, c="C2", label="yield force")
    ax2.set_ylabel("yield force (kN)")
    if "coil_current_A" in signals:  # firmware mode: the coil current behind the yield force
        ax3 = ax.twinx()
        ax3.spines["right"].set_position(("axes", 1.12))
        ax3.plot(ms, signals["coil_current_A"], c="C3", lw=0.8, label="coil current")
        ax3.set_ylabel("coil current (A)", color="C3")
    ax = axes[1, 1]
    for key, label in (("pelvis_accel_ms2", "pelvis"), ("chest_accel_ms2", "chest"), ("head_accel_ms2", "head"),
                       ("floor_accel_ms2", "floor")):
        ax.plot(ms, signals[key] / G, label=label)
    for level, style in ((18, ":"), (23, "--"), (40, "-.")):
        ax.axhline(level, ls=style, c="gray", lw=0.8)
    ax.set(xlabel="time (ms)", ylabel="acceleration (g)", title="accelerations (pelvis 18/23 g, chest 40 g)")
    ax.legend(fontsize=7)
    figure.suptitle(title)
    figure.savefig(path, dpi=110)
    return path
