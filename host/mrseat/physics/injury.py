"""Injury metrics of SPEC section 5: HIC, DRI, time above a level, and the AIS criteria.

Every function takes arrays with time along the last axis: shape (N,) for one run or (B, N)
for B runs of N samples, so a sweep is one call. One run gives plain floats; a batch gives
arrays of shape (B,). Signals are used exactly as given (no filtering): filter measured
channels first with mrseat.physics.filters.cfc_filter.

Sign conventions (SPEC: z positive up): the accelerations are judged on their positive
(upward, +z) values, which is how the seat decelerates a downward drop. Pass a resultant
magnitude instead if the direction should not matter. Lumbar load is positive in compression.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Section, load_named
from ..units import G

CRITERIA_FILE = "criteria/injury.toml"
TIME_ABOVE_METHODS = ("longest-contiguous", "cumulative")


class NonFiniteSignal(ValueError):
    """A signal to assess holds NaN or inf: the simulation that made it diverged (a model or step it cannot
    integrate), so no metric of it means anything."""


def _as_runs(x: Any, name: str) -> tuple[np.ndarray, bool]:
    """x as a float (B, N) array and whether it was one 1-D run; rejects NaN and infinities."""
    runs = np.asarray(x, dtype=float)
    if runs.ndim not in (1, 2):
        raise ValueError(f"{name}: expected shape (N,) or (B, N), got {runs.shape}")
    if runs.shape[-1] == 0:
        raise ValueError(f"{name}: no samples")
    if not np.all(np.isfinite(runs)):
        raise NonFiniteSignal(f"{name}: contains NaN or infinite samples")
    return np.atleast_2d(runs), runs.ndim == 1


def _check_step(dt: float) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"time step must be a positive number of seconds, got {dt!r}")
    return dt


def _unbatch(values: np.ndarray, single: bool) -> Any:
    return values.item() if single else values


# --------------------------------------------------------------------------------------------
# HIC


def hic(accel_g: np.ndarray, dt: float, max_window_s: float = 0.015):
    """Head Injury Criterion and its window: (hic, t1_s, t2_s), times from the first sample.

    HIC = max over sample pairs i < j with t_j - t_i <= max_window_s of
    (t_j - t_i) * [mean of a over the window, in g]^2.5, the integral being the trapezoid rule.
    Every pair is searched: one numpy operation per window length (lag), covering every start
    sample of every run; only each length's largest mean is raised to the power (for one length
    the score rises with the mean; an earlier start whose mean rounds to the same score wins). A window with a mean of zero or less scores 0, so a signal that
    is never positive gives HIC = 0 with t1 = t2 = 0. Ties keep the shortest, then earliest window.
    """
    runs, single = _as_runs(accel_g, "hic accel_g")
    dt = _check_step(dt)
    if not (math.isfinite(max_window_s) and max_window_s > 0.0):
        raise ValueError(f"HIC window must be a positive number of seconds, got {max_window_s!r}")
    from scipy import integrate  # here, not at import: `mrseat --help` must not wait for scipy

    n_runs, n_samples = runs.shape
    velocity = integrate.cumulative_trapezoid(runs, dx=dt, axis=-1, initial=0.0)  # g*s
    max_lag = min(math.floor(max_window_s / dt + 1e-9), n_samples - 1)
    best = np.zeros(n_runs)
    start = np.zeros(n_runs, dtype=int)
    lag_best = np.zeros(n_runs, dtype=int)
    rows = np.arange(n_runs)
    for lag in range(1, max_lag + 1):
        width_s = lag * dt
        mean_g = (velocity[:, lag:] - velocity[:, :-lag]) / width_s
        i = np.argmax(mean_g, axis=1)  # the first largest mean
        top_mean = mean_g[rows, i]
        top = width_s * np.maximum(top_mean, 0.0) ** 2.5
        better = top > best
        if better.any():
            for r in np.flatnonzero(better):  # the first largest score may be an earlier, rounding-close mean
                i[r] = _first_equal_score(mean_g[r, :i[r]], top_mean[r], top[r], width_s, i[r])
            best = np.where(better, top, best)
            start = np.where(better, i, start)
            lag_best = np.where(better, lag, lag_best)
    t1 = start * dt
    t2 = (start + lag_best) * dt
    return _unbatch(best, single), _unbatch(t1, single), _unbatch(t2, single)


def _first_equal_score(earlier_g: np.ndarray, top_mean_g: float, top: float, width_s: float, at: int) -> int:
    """The first start whose score equals top, the score of the largest mean (first found at `at`): a mean below
    it can round to the same score only within a few units in the last place (the score moves 2.5x as fast as
    the mean), so only the starts within 1e-12 of it are scored; `at` when none of them ties."""
    near = np.flatnonzero(earlier_g >= top_mean_g * (1.0 - 1e-12))
    if near.size:
        tied = near[width_s * np.maximum(earlier_g[near], 0.0) ** 2.5 == top]
        if tied.size:
            return int(tied[0])
    return int(at)


# --------------------------------------------------------------------------------------------
# DRI


def dri_modes(dt: float, omega: float = 52.9, zeta: float = 0.224) -> list[tuple[complex, complex, complex, complex]]:
    """The DRI model's two first-order modes, stepped exactly every dt: for each pole (decay, w_new, w_old,
    w_held), its decay per sample, the weights of the new and the old sample of an input linear between
    samples, q[k+1] = decay q[k] + w_old u[k] + w_new u[k+1], and the weight of a constant held from rest
    (see spine_compression_m). The second pole is the first's conjugate."""
    dt = _check_step(dt)
    if not (omega > 0.0 and 0.0 <= zeta < 1.0):
        raise ValueError(f"DRI model needs omega > 0 and 0 <= zeta < 1, got omega={omega!r}, zeta={zeta!r}")
    damped = omega * math.sqrt(1.0 - zeta * zeta)
    poles = np.array([complex(-zeta * omega, damped), complex(-zeta * omega, -damped)])
    residues = 1.0 / (poles - poles[::-1])
    modes = []
    for pole, residue in zip(poles, residues, strict=True):
        x = pole * dt
        decay = np.exp(x)
        whole = np.expm1(x) / pole  # integral of exp(pole (dt - tau)) over one step
        ramp = (np.expm1(x) - x) / (pole * x)  # same, weighted by tau / dt
        modes.append((complex(decay), complex(residue * ramp), complex(residue * (whole - ramp)),
                      complex(residue * whole)))
    return modes


def spine_compression_m(accel_ms2: np.ndarray, dt: float, omega: float = 52.9,
                        zeta: float = 0.224) -> np.ndarray:
    """delta(t) in m of delta'' + 2 zeta omega delta' + omega^2 delta = a, at rest at the first sample.

    Exact for an input that is linear between samples. The transfer function is split into its
    two poles, 1/((s - p1)(s - p2)) = r1/(s - p1) + r2/(s - p2), and each first-order mode is
    stepped exactly with its own complex one-pole filter (dri_modes): one-pole recursions stay
    accurate at high sampling rates, where a second-order polynomial filter loses digits. A zero-state
    filter assumes the input was 0 before the first sample, so the input is split into
    (a - a[0]), which starts at 0, and the constant a[0] applied from rest.
    """
    from scipy import signal  # here, not at import: `mrseat --help` must not wait for scipy

    runs, single = _as_runs(accel_ms2, "DRI accel_ms2")
    modes = dri_modes(dt, omega, zeta)
    a0 = runs[:, :1]
    delta = np.zeros(runs.shape, dtype=complex)
    for decay, w_new, w_old, w_held in modes:
        varying = signal.lfilter(np.array([w_new, w_old]), [1.0, -decay], runs - a0, axis=-1)
        constant = signal.lfilter(np.array([0.0, w_held]), [1.0, -decay], np.ones(runs.shape[-1]))
        delta += varying + a0 * constant
    return delta.real[0] if single else delta.real


def dri(accel_ms2: np.ndarray, dt: float, omega: float = 52.9, zeta: float = 0.224):
    """Dynamic Response Index omega^2 * max(delta) / G (a up = positive, delta = compression)."""
    delta = np.atleast_2d(spine_compression_m(accel_ms2, dt, omega, zeta))
    single = np.asarray(accel_ms2).ndim == 1
    return _unbatch(omega * omega * np.max(delta, axis=-1) / G, single)


# --------------------------------------------------------------------------------------------
# Time above a level


def time_above(x: np.ndarray, level: float, dt: float):
    """(longest_contiguous_s, cumulative_s) for which x > level (strictly).

    Each sample stands for one time step dt: a run of n samples above the level lasts n * dt.
    """
    runs, single = _as_runs(x, "time_above x")
    dt = _check_step(dt)
    above = runs > level
    index = np.arange(runs.shape[-1])
    last_below = np.maximum.accumulate(np.where(above, -1, index), axis=-1)
    run_length = np.where(above, index - last_below, 0)  # samples in the current run so far
    longest = run_length.max(axis=-1) * dt
    cumulative = above.sum(axis=-1) * dt
    return _unbatch(longest, single), _unbatch(cumulative, single)


# --------------------------------------------------------------------------------------------
# Criteria


@dataclass(frozen=True)
class InjuryCriteria:
    """Thresholds of SPEC section 5 in SI (m/s^2, N, s), read from config/criteria/injury.toml."""

    time_above_method: str
    pelvis_minor_peak_ms2: float
    pelvis_moderate_peak_ms2: float
    pelvis_severe_level_ms2: float
    pelvis_severe_duration_s: float
    chest_low_level_ms2: float
    chest_low_duration_s: float
    chest_high_level_ms2: float
    chest_high_duration_s: float
    lumbar_sustained_level_N: float
    lumbar_sustained_duration_s: float
    lumbar_peak_N: float
    hic_window_s: float
    hic_moderate: float
    hic_severe: float
    dri_omega_rad_s: float
    dri_zeta: float
    source: str


def _accel(section: Section, key: str) -> float:
    return section.quantity(key, "acceleration", 0.0, 1000 * G, lo_open=True)


def _duration(section: Section, key: str) -> float:
    return section.quantity(key, "time", 0.0, 1.0)


def _force(section: Section, key: str) -> float:
    return section.quantity(key, "force", 0.0, 1e6, lo_open=True)


def _pelvis(section: Section) -> dict[str, float]:
    section.check_keys(["minor_peak", "moderate_peak", "severe_level", "severe_duration"])
    minor, moderate = _accel(section, "minor_peak"), _accel(section, "moderate_peak")
    if moderate < minor:
        raise section.error("moderate_peak", "must not be below minor_peak")
    return {"pelvis_minor_peak_ms2": minor, "pelvis_moderate_peak_ms2": moderate,
            "pelvis_severe_level_ms2": _accel(section, "severe_level"),
            "pelvis_severe_duration_s": _duration(section, "severe_duration")}


def _chest(section: Section) -> dict[str, float]:
    section.check_keys(["low_level", "low_duration", "high_level", "high_duration"])
    return {"chest_low_level_ms2": _accel(section, "low_level"),
            "chest_low_duration_s": _duration(section, "low_duration"),
            "chest_high_level_ms2": _accel(section, "high_level"),
            "chest_high_duration_s": _duration(section, "high_duration")}


def _lumbar(section: Section) -> dict[str, float]:
    section.check_keys(["sustained_level", "sustained_duration", "peak"])
    return {"lumbar_sustained_level_N": _force(section, "sustained_level"),
            "lumbar_sustained_duration_s": _duration(section, "sustained_duration"),
            "lumbar_peak_N": _force(section, "peak")}


def _head(section: Section) -> dict[str, float]:
    section.check_keys(["hic_window", "hic_moderate", "hic_severe"])
    moderate = section.number("hic_moderate", 0.0, 1e5, lo_open=True)
    severe = section.number("hic_severe", 0.0, 1e5, lo_open=True)
    if severe < moderate:
        raise section.error("hic_severe", "must not be below hic_moderate")
    return {"hic_window_s": section.quantity("hic_window", "time", 0.0, 0.1, lo_open=True),
            "hic_moderate": moderate, "hic_severe": severe}


def _dri(section: Section) -> dict[str, float]:
    section.check_keys(["omega", "zeta"])
    return {"dri_omega_rad_s": section.number("omega", 0.0, 1e4, lo_open=True),
            "dri_zeta": section.number("zeta", 0.0, 10.0)}


def load_criteria(config: Path | None = None) -> InjuryCriteria:
    """Read config/criteria/injury.toml; a bad or missing value raises ConfigError naming file and key."""
    root = load_named(CRITERIA_FILE, config)
    root.check_keys(["time_above_method", "pelvis", "chest", "lumbar", "head", "dri"])
    values: dict[str, Any] = {"time_above_method": root.string("time_above_method", TIME_ABOVE_METHODS),
                              "source": root.file}
    for table, read in (("pelvis", _pelvis), ("chest", _chest), ("lumbar", _lumbar),
                        ("head", _head), ("dri", _dri)):
        values.update(read(root.sub(table)))
    return InjuryCriteria(**values)


# --------------------------------------------------------------------------------------------
# Assessment


def _uniform_step(t_s: Any, n_samples: int) -> tuple[float, np.ndarray]:
    """The common time step of t_s (shape (N,) or (B, N)) and the start time of each run."""
    t = np.atleast_2d(np.asarray(t_s, dtype=float))
    if t.shape[-1] != n_samples or n_samples < 2:
        raise ValueError(f"t_s has {t.shape[-1]} samples, the signals {n_samples}; need at least 2")
    steps = np.diff(t, axis=-1)
    dt = float(steps.mean())
    if not (np.all(np.isfinite(steps)) and dt > 0.0 and np.allclose(steps, dt, rtol=1e-6, atol=0.0)):
        raise ValueError("t_s must be uniformly increasing with the same step in every run")
    return dt, t[:, 0]


def _label(value: float) -> str:
    """A threshold as it appears in key names and messages: 23, 3800, 15."""
    return f"{round(value, 6):g}"


def _longer_than(duration_s: np.ndarray, limit_s: float) -> np.ndarray:
    # Durations are sample counts times dt: 70 * 1e-4 s must not count as more than 7 ms.
    return duration_s > limit_s * (1.0 + 1e-9)


def _metric_names(c: InjuryCriteria) -> dict[str, str]:
    """Key stems carrying the configured thresholds, e.g. pelvis_time_above_23g and hic15."""
    return {"pelvis": f"pelvis_time_above_{_label(c.pelvis_severe_level_ms2 / G)}g",
            "chest_low": f"chest_time_above_{_label(c.chest_low_level_ms2 / G)}g",
            "chest_high": f"chest_time_above_{_label(c.chest_high_level_ms2 / G)}g",
            "lumbar": f"lumbar_time_above_{_label(c.lumbar_sustained_level_N)}N",
            "hic": f"hic{_label(c.hic_window_s * 1000.0)}"}


def _metrics(c: InjuryCriteria, dt: float, t0: np.ndarray, pelvis: np.ndarray, chest: np.ndarray,
             head: np.ndarray, lumbar: np.ndarray, seat: np.ndarray) -> dict[str, np.ndarray]:
    """Every numeric result as an array over runs."""
    names = _metric_names(c)
    out: dict[str, np.ndarray] = {}

    def durations(stem: str, x: np.ndarray, level: float) -> None:
        out[f"{stem}_s"], out[f"{stem}_cumulative_s"] = time_above(x, level, dt)

    out["pelvis_peak_g"] = pelvis.max(axis=-1) / G
    durations(names["pelvis"], pelvis, c.pelvis_severe_level_ms2)
    out["chest_peak_g"] = chest.max(axis=-1) / G
    durations(names["chest_low"], chest, c.chest_low_level_ms2)
    durations(names["chest_high"], chest, c.chest_high_level_ms2)
    out["lumbar_peak_N"] = lumbar.max(axis=-1)
    durations(names["lumbar"], lumbar, c.lumbar_sustained_level_N)
    value, t1, t2 = hic(head / G, dt, c.hic_window_s)
    out[names["hic"]], out[f"{names['hic']}_t1_s"], out[f"{names['hic']}_t2_s"] = value, t0 + t1, t0 + t2
    out["dri"] = dri(seat, dt, c.dri_omega_rad_s, c.dri_zeta)
    return out


def _ais_rules(c: InjuryCriteria, m: dict[str, np.ndarray]) -> dict[str, list[tuple[int, str, np.ndarray]]]:
    """(AIS level, criterion, tripped per run) for each region, from SPEC section 5."""
    names = _metric_names(c)
    suffix = "_s" if c.time_above_method == "longest-contiguous" else "_cumulative_s"

    def held(stem: str, level_text: str, limit_s: float) -> tuple[str, np.ndarray]:
        text = f"above {level_text} for more than {_label(limit_s * 1000.0)} ms"
        return text, _longer_than(m[stem + suffix], limit_s)

    g = {key: f"{_label(value / G)} g" for key, value in (
        ("minor", c.pelvis_minor_peak_ms2), ("moderate", c.pelvis_moderate_peak_ms2),
        ("severe", c.pelvis_severe_level_ms2), ("low", c.chest_low_level_ms2), ("high", c.chest_high_level_ms2))}
    hic_value = m[names["hic"]]
    return {
        "pelvis": [(4, *held(names["pelvis"], g["severe"], c.pelvis_severe_duration_s)),
                   (2, f"peak >= {g['moderate']}", m["pelvis_peak_g"] >= c.pelvis_moderate_peak_ms2 / G),
                   (1, f"peak >= {g['minor']}", m["pelvis_peak_g"] >= c.pelvis_minor_peak_ms2 / G)],
        "chest": [(4, *held(names["chest_low"], g["low"], c.chest_low_duration_s)),
                  (4, *held(names["chest_high"], g["high"], c.chest_high_duration_s))],
        "lumbar": [(4, *held(names["lumbar"], f"{_label(c.lumbar_sustained_level_N)} N",
                             c.lumbar_sustained_duration_s)),
                   (4, f"peak >= {_label(c.lumbar_peak_N)} N", m["lumbar_peak_N"] >= c.lumbar_peak_N)],
        "head": [(4, f"{names['hic']} >= {_label(c.hic_severe)}", hic_value >= c.hic_severe),
                 (2, f"{names['hic']} >= {_label(c.hic_moderate)}", hic_value >= c.hic_moderate)],
    }


def _ais(rules: dict[str, list[tuple[int, str, np.ndarray]]], n_runs: int):
    """Highest tripped AIS level per region and run, and the list of tripped criteria per run."""
    levels = {region: np.zeros(n_runs, dtype=int) for region in rules}
    details: list[dict[str, list[str]]] = [{region: [] for region in rules} for _ in range(n_runs)]
    for region, region_rules in rules.items():
        for level, text, tripped in region_rules:
            levels[region] = np.where(tripped, np.maximum(levels[region], level), levels[region])
            for run in np.flatnonzero(tripped):
                details[run][region].append(text)
    return levels, details


def assess(t_s, pelvis_accel_ms2, chest_accel_ms2, head_accel_ms2, lumbar_compression_N,
           seat_accel_ms2, criteria: InjuryCriteria | None = None) -> dict[str, Any]:
    """Injury metrics and AIS levels of SPEC section 5 for one run (1-D) or a batch (B, N).

    t_s is (N,) or (B, N) with one uniform step. Durations are reported both as the longest
    contiguous time and as the cumulative time above each level; the AIS levels use
    criteria.time_above_method ("longest-contiguous" in the shipped config), reported under
    "time_above_method". Key names carry the configured thresholds (pelvis_time_above_23g_s,
    hic15, ...). One run gives floats and ints; a batch gives arrays, "ais" maps each region to
    an int array and "ais_detail" is a list with one entry per run.
    """
    c = criteria or load_criteria()
    signals = {"pelvis": pelvis_accel_ms2, "chest": chest_accel_ms2, "head": head_accel_ms2,
               "lumbar": lumbar_compression_N, "seat": seat_accel_ms2}
    runs = {name: _as_runs(x, f"assess {name}") for name, x in signals.items()}
    shapes = {r.shape for r, _ in runs.values()}
    if len(shapes) != 1:
        raise ValueError(f"assess: all signals need the same shape, got {sorted(shapes)}")
    single = all(one for _, one in runs.values())
    pelvis, chest, head, lumbar, seat = (runs[name][0] for name in signals)
    dt, t0 = _uniform_step(t_s, pelvis.shape[-1])

    metrics = {key: np.atleast_1d(value) for key, value in
               _metrics(c, dt, t0, pelvis, chest, head, lumbar, seat).items()}
    levels, details = _ais(_ais_rules(c, metrics), pelvis.shape[0])
    if single:
        out: dict[str, Any] = {key: float(value[0]) for key, value in metrics.items()}
        out["ais"] = {region: int(level[0]) for region, level in levels.items()}
        out["ais_detail"] = details[0]
    else:
        out = dict(metrics)
        out["ais"], out["ais_detail"] = levels, details
    out["time_above_method"] = c.time_above_method
    return out
