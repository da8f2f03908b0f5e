"""Absorber identification (SPEC §1.1, §1.3): the empirical law from drop tests, the low-speed law from cycles.

empirical  F_D = (a V^2 + b V + c I^2 + d I) |tanh(psi V)| is linear in (a, b, c, d) once tanh(psi V) ~ 1, so
           only samples with |V| >= V_min are used, V_min = atanh(TANH_LEVEL) / psi (psi of the base device,
           100 s/m -> 0.038 m/s: the smoothing is then within 0.1% of a sign); ordinary least squares on
           (V^2, |V|, I^2, |I|) against the force along the motion, F sgn(V). The 95% intervals are the
           coefficient +- t(0.975, n - 4) sqrt(diag(s^2 (J^T J)^-1)), J the Jacobian (the design matrix).
cyclic     per current level (the current rounded to CURRENT_LEVEL_A groups the cycles),
           F_D = K_acc z + C_eq z' + (F_FR + F_MR) sgn(z'): least squares with a robust loss (soft L1, scale the
           median absolute residual of the plain fit) from several starts, the lowest cost kept; the push
           (compression, z' > 0) and pull (z' < 0) RMS residuals are reported apart, since a single law fits
           the two phases unequally (the source's push-phase fits were poor).
"""
from __future__ import annotations

import math
import re
import shutil
import tempfile
from datetime import date
from pathlib import Path

import numpy as np
from scipy import optimize, stats

from ..config import ConfigError, config_dir
from ..physics.absorber import device_names, load_device
from ..tomledit import set_keys
from .data import DataError, Record

TANH_LEVEL = 0.999
CURRENT_LEVEL_A = 0.05
MIN_LEVEL_SAMPLES = 16
EMPIRICAL_KEYS = ("viscous_quadratic_N_s2_per_m2", "viscous_linear_N_s_per_m", "yield_quadratic_N_per_A2",
                  "yield_linear_N_per_A")
IDENTIFIED_MARK = "# Identified by `mrseat identify absorber`"
_END = "# ---- (end of the identification record; the device follows)"


def speed_threshold_m_s(tanh_sharpness_s_per_m: float) -> float:
    return math.atanh(TANH_LEVEL) / tanh_sharpness_s_per_m


def fit_empirical(record: Record, tanh_sharpness_s_per_m: float) -> dict:
    v, current, force = record["velocity_m_s"], record["current_A"], record["force_N"]
    v_min = speed_threshold_m_s(tanh_sharpness_s_per_m)
    used = np.abs(v) >= v_min
    n = int(used.sum())
    if n < 8:
        raise DataError(record.file, "velocity_m_s", f"only {n} samples have |V| >= {v_min:.3g} m/s (where "
                        f"tanh(psi V) >= {TANH_LEVEL}); the fit of 4 coefficients needs at least 8")
    speed, amps = np.abs(v[used]), np.abs(current[used])
    along = force[used] * np.sign(v[used])  # the force opposing the motion
    jac = np.column_stack([speed ** 2, speed, amps ** 2, amps])
    scale = np.max(np.abs(jac), axis=0)
    if np.any(scale == 0.0) or np.linalg.matrix_rank(jac / scale) < 4:
        raise DataError(record.file, "current_A" if np.ptp(amps) == 0.0 else "velocity_m_s",
                        "the samples do not vary enough to separate V^2, V, I^2 and I (test at several speeds "
                        "and at least two non-zero currents)")
    coef, *_ = np.linalg.lstsq(jac, along, rcond=None)
    residual = along - jac @ coef
    dof = n - 4
    s2 = float(residual @ residual) / dof if dof > 0 else 0.0
    cov = s2 * np.linalg.inv(jac.T @ jac)
    half = stats.t.ppf(0.975, max(dof, 1)) * np.sqrt(np.maximum(np.diag(cov), 0.0))
    result: dict = {key: float(c) for key, c in zip(EMPIRICAL_KEYS, coef, strict=True)}
    result["ci95"] = {key: [float(c - h), float(c + h)] for key, c, h in zip(EMPIRICAL_KEYS, coef, half, strict=True)}
    result["residual_rms_N"] = float(np.sqrt(np.mean(residual ** 2)))
    result.update(samples_used=n, samples=record.n, speed_threshold_m_s=v_min,
                  threshold_rule=f"|V| >= atanh({TANH_LEVEL}) / psi, psi = {tanh_sharpness_s_per_m:g} s/m")
    return result


def _cyclic_level(z, zdot, force, starts: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    jac = np.column_stack([z, zdot, np.sign(zdot)])
    plain, *_ = np.linalg.lstsq(jac, force, rcond=None)
    scale = float(np.median(np.abs(force - jac @ plain))) or 1.0

    def residual(p):
        return jac @ p - force

    best = None
    for k in range(starts):
        guess = plain if k == 0 else plain * rng.uniform(0.2, 2.0, 3)
        sol = optimize.least_squares(residual, guess, loss="soft_l1", f_scale=scale)
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    return best.x, residual(best.x)


def fit_cyclic(record: Record, starts: int = 8, seed: int = 0) -> dict:
    z, zdot, current, force = (record["displacement_m"], record["velocity_m_s"], record["current_A"],
                               record["force_N"])
    level = np.round(np.abs(current) / CURRENT_LEVEL_A) * CURRENT_LEVEL_A
    rng = np.random.default_rng(seed)
    levels = []
    for value in np.unique(level):
        mask = (level == value) & (zdot != 0.0)
        if mask.sum() < MIN_LEVEL_SAMPLES:
            raise DataError(record.file, "current_A", f"level {value:.3g} A has {int(mask.sum())} moving samples; a "
                            f"level's fit needs at least {MIN_LEVEL_SAMPLES} (a whole cycle)")
        push, pull = zdot[mask] > 0.0, zdot[mask] < 0.0
        if not push.any() or not pull.any():
            raise DataError(record.file, "velocity_m_s", f"level {value:.3g} A: no {'push' if not push.any() else 'pull'}"
                            " samples; a cycle needs both directions")
        p, r = _cyclic_level(z[mask], zdot[mask], force[mask], starts, rng)
        levels.append({"current_A": float(value), "K_acc_N_per_m": float(p[0]), "C_eq_N_s_per_m": float(p[1]),
                       "F_FR_plus_MR_N": float(p[2]), "residual_push_N": float(np.sqrt(np.mean(r[push] ** 2))),
                       "residual_pull_N": float(np.sqrt(np.mean(r[pull] ** 2))), "samples": int(mask.sum())})
    return {"levels": levels, "starts": starts, "loss": "soft_l1"}


# ---- writing a device file -----------------------------------------------------------------------------------------

_NAME = re.compile(r"^[a-z0-9][a-z0-9._-]{0,63}$")


def _float(value: float) -> str:
    return repr(float(f"{value:.7g}"))


def write_device(name: str, base: str, values: dict[str, str | float], header: list[str],
                 config: Path | None = None) -> Path:
    """config/absorbers/<name>.toml: the base device's file with the identified values set (section.key ->
    value), a provenance header, loaded back with load_device before it is kept (every tool then accepts it)."""
    folder = (config or config_dir()) / "absorbers"
    if not _NAME.match(name):
        raise DataError("--write-device", name, "a device name is lower-case letters, digits, '.', '_', '-'")
    if base not in device_names(config):
        raise ConfigError(folder, "device", f"base {base!r} is not a device file there; devices: "
                          f"{list(device_names(config))}")
    path = folder / f"{name}.toml"
    if path.exists() and IDENTIFIED_MARK not in path.read_text():
        raise DataError("--write-device", name, f"{path} exists and was not written by `mrseat identify`; "
                        "choose another name")
    history: list[str] = []
    if path.exists():  # identified before: keep what the earlier identification wrote (the other form's values)
        text = path.read_text()
        if _END in text:
            history, text = text.split(_END + "\n", 1)[0].splitlines(), text.split(_END + "\n", 1)[1]
    else:
        text = (folder / f"{base}.toml").read_text()
    text = set_keys(text, None, {"name": f'"{name}"',
                                 "description": f'"identified from test data (base device {base})"'})
    for dotted, value in values.items():
        section, key = dotted.split(".")
        text = set_keys(text, section, {key: value if isinstance(value, str) else _float(value)})
    provenance = "\n".join([IDENTIFIED_MARK + f" on {date.today().isoformat()}, base device {base!r}."]
                           + [f"# {line}" for line in header] + history + [_END])
    # checked as a device in a scratch copy of the folder first, so a file that would not load never replaces the one
    # there (an earlier identification is never lost)
    with tempfile.TemporaryDirectory(prefix="mrseat-identify-") as scratch:
        probe = Path(scratch) / "config"
        shutil.copytree(folder.parent, probe, ignore=shutil.ignore_patterns("ttc", "envelopes", "scenarios"))
        (probe / "absorbers" / f"{name}.toml").write_text(provenance + "\n" + text)
        load_device(name, config=probe)
    partial = folder / f".{name}.toml.partial"
    partial.write_text(provenance + "\n" + text)
    partial.replace(path)  # atomic: a reader sees the old file or the new one
    return path
