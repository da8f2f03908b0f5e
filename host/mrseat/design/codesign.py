"""Co-design: each design of the front against the sink-rate crash envelope (beyond the source; docs/DESIGN.md).

The source builds the design of the largest dynamic range. A seat needs the lowest injury risk over its envelope,
so each design is written as a device into a scratch copy of the config directory and flown through the sink-rate
scenario (SPEC §3: vertical, gravity on, 16 in of stroke, seat 13.5 kg) for every (body mass, v0) of the envelope
(default 5th female .. 95th male, 4 .. 12 m/s), the compliant 4-DOF occupant scaled to each mass (SPEC §2.4), in
analysis mode under two controllers (SPEC §4):

  ttc-cc  the constant yield force solved with the compliant occupant itself so the seat stops at the end of the
          stroke: bisection on F in [0, F_MR,max], all drops of the envelope at once, each round one batched
          physics/sweep.sink_rate_sweep call; a drop that still over-strokes at F_MR,max saturates there (an
          end-stop drop);
  cslc    F_MR = F_DL - F_V(v) - F_FR - F_acc(s), F_DL = 14.5 g (carried mass + seat) (the scenario's limit load):
          not a constant force, so it runs through integrate.run on sweep.sweep_system (the same scaled occupants,
          one batched call) and the sweep's own trace_metrics.

Per design: the worst lumbar load and pelvis g over the envelope and both controllers, and the fraction of drops
that end on the end stop (largest stroke past the usable stroke). Ranking: the sum of a design's ranks on those
three (ties: the lower worst lumbar load), so no one figure decides alone. One task per design on the batch
executor.
"""
from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..batch import executor
from ..config import config_dir, load_named
from ..physics.occupant import load_occupant
from ..physics.scenarios import limit_load_N
from ..units import G, INCH
from .device import write_device
from .model import Basis

ENVELOPE_OCCUPANTS = ("5th-female", "50th-male", "95th-male")
DEFAULT_V0_M_S = (4.0, 6.0, 8.0, 10.0, 12.0)
SEAT_MASS_KG = 13.5
STROKE_M = 16 * INCH
BISECTION_ROUNDS = 12  # F_MR,max / 2^12: under 5 N
CONTROLLERS = ("ttc-cc", "cslc")


@dataclass(frozen=True)
class Envelope:
    body_mass_kg: tuple[float, ...]
    v0_m_s: tuple[float, ...]
    seat_mass_kg: float = SEAT_MASS_KG
    stroke_m: float = STROKE_M

    def grid(self) -> tuple[np.ndarray, np.ndarray]:
        mass, v0 = np.meshgrid(self.body_mass_kg, self.v0_m_s, indexing="ij")
        return mass.ravel(), v0.ravel()


def default_envelope(config: Path | None = None) -> Envelope:
    """5th female, 50th male and 95th male body masses (their occupant files) x 4, 6, .. 12 m/s."""
    masses = tuple(float(np.asarray(load_occupant(name, config).body_mass_kg).ravel()[0])
                   for name in ENVELOPE_OCCUPANTS)
    return Envelope(masses, DEFAULT_V0_M_S)


def _ttc_cc(mass: np.ndarray, v0: np.ndarray, device: str, env: Envelope, config: str) -> dict[str, np.ndarray]:
    from ..physics.absorber import load_device
    from ..physics.sweep import sink_rate_sweep

    top = float(load_device(device, None, Path(config)).law.max_yield_force_N)
    common: dict[str, Any] = {"seat_mass_kg": env.seat_mass_kg, "stroke_m": env.stroke_m, "device": device, "config": Path(config)}
    lo, hi = np.zeros(mass.size), np.full(mass.size, top)
    at_top = sink_rate_sweep(mass, v0, hi, **common)
    saturated = at_top["stroke_m"] > env.stroke_m
    for _ in range(BISECTION_ROUNDS):
        mid = 0.5 * (lo + hi)
        over = sink_rate_sweep(mass, v0, mid, **common)["stroke_m"] > env.stroke_m
        lo, hi = np.where(over, mid, lo), np.where(over, hi, mid)
    result = sink_rate_sweep(mass, v0, np.where(saturated, top, hi), **common)  # hi: within the stroke
    result["saturated"] = saturated
    return result


def _cslc(mass: np.ndarray, v0: np.ndarray, device: str, env: Envelope, config: str) -> dict[str, np.ndarray]:
    from ..physics.integrate import load_step_settings, run
    from ..physics.sweep import sweep_system, trace_metrics

    path = Path(config)
    system = sweep_system(mass, seat_mass_kg=env.seat_mass_kg, stroke_m=env.stroke_m, device=device, config=path)
    section = load_named("scenarios/base/sink-rate.toml", path).sub("limit_load")
    carried = np.asarray(system.occupant.carried_mass_kg, dtype=float)
    target = np.array([limit_load_N(section, float(c), env.seat_mass_kg) for c in np.broadcast_to(carried, mass.shape)])
    law_dev = system.device
    precharge = system.precharge_Pa

    def law(t, stroke_m, rel_velocity_m_s):
        return (target - law_dev.law.viscous_force_N(rel_velocity_m_s) - law_dev.seal_friction_N
                - law_dev.accumulator_force_N(stroke_m, precharge))

    settings = load_step_settings(path)
    trace = run(system, law, v0, mass.size, settings)
    out = trace_metrics(system, trace, settings)
    out["limit_load_N"] = target
    return out


def evaluate_design(device: str, env: Envelope, config: str) -> dict[str, Any]:
    """One design over the envelope: per controller the per-drop metrics and the worst case."""
    mass, v0 = env.grid()
    record: dict[str, Any] = {"device": device}
    for controller, fn in (("ttc-cc", _ttc_cc), ("cslc", _cslc)):
        r = fn(mass, v0, device, env, config)
        end_stop = np.asarray(r["stroke_m"]) > env.stroke_m * (1 + 1e-9)
        record[controller] = {
            "worst_lumbar_N": float(np.max(r["lumbar_peak_N"])),
            "worst_pelvis_g": float(np.max(r["pelvis_peak_g"])),
            "end_stop_fraction": float(np.mean(end_stop)),
            "per_drop": {"body_mass_kg": mass.tolist(), "v0_m_s": v0.tolist(),
                         "lumbar_peak_N": np.asarray(r["lumbar_peak_N"]).tolist(),
                         "pelvis_peak_g": np.asarray(r["pelvis_peak_g"]).tolist(),
                         "stroke_m": np.asarray(r["stroke_m"]).tolist(), "end_stop": end_stop.tolist()},
        }
    record["worst_lumbar_N"] = max(record[c]["worst_lumbar_N"] for c in CONTROLLERS)
    record["worst_pelvis_g"] = max(record[c]["worst_pelvis_g"] for c in CONTROLLERS)
    record["end_stop_fraction"] = float(np.mean([record[c]["end_stop_fraction"] for c in CONTROLLERS]))
    return record


def _ranks(values: list[float]) -> list[int]:
    order = sorted(range(len(values)), key=lambda i: values[i])
    ranks = [0] * len(values)
    for position, i in enumerate(order):
        ranks[i] = position + 1
    return ranks


def select(fronts: dict[str, list], every: int) -> list[dict[str, Any]]:
    """Every `every`-th design of each front (from the first), each with its coil count."""
    chosen = []
    for coils, points in fronts.items():
        for point in points[::every]:
            chosen.append(dict(point, coils=int(point.get("coils", coils))))
    return chosen


def codesign(fronts: dict[str, list], basis: Basis, env: Envelope, every: int = 4, current_limit_A: float | None =
             None, model: str = "bpm", speed_m_s: float = 8.0, workers: int = 1, scheduler: str | None = None,
             config: Path | None = None) -> dict[str, Any]:
    """Rank the designs of the front over the envelope; say which to build and why."""
    designs = select(fronts, every)
    if not designs:
        raise ValueError("the front has no designs")
    scratch = Path(tempfile.mkdtemp(prefix="mrseat-codesign-"))
    try:
        work = scratch / "config"
        shutil.copytree(config or config_dir(), work)
        names = []
        for d in designs:
            name = f"codesign_{d['coils']}c_{int(round(d['eps_N']))}N"
            write_device(name, d, basis, current_limit_A, model, speed_m_s, work, overwrite=True)
            names.append(name)
        with executor(workers=workers, scheduler=scheduler) as batch:
            results = batch.map(evaluate_design, names, [env] * len(names), [str(work)] * len(names))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    rows = []
    for d, r in zip(designs, results, strict=True):
        rows.append({"coils": d["coils"], "eps_N": d["eps_N"], "F_MR_N": d["F_MR_N"], "F_V_N": d["F_V_N"],
                     "dynamic_range": (d["F_V_N"] + d["F_MR_N"]) / d["F_V_N"], "bore_m": d["bore_m"],
                     "gap_m": d["gap_m"], "worst_lumbar_N": r["worst_lumbar_N"], "worst_pelvis_g": r["worst_pelvis_g"],
                     "end_stop_fraction": r["end_stop_fraction"],
                     "by_controller": {c: {k: v for k, v in r[c].items() if k != "per_drop"} for c in CONTROLLERS},
                     "per_drop": {c: r[c]["per_drop"] for c in CONTROLLERS}})
    score = [sum(t) for t in zip(_ranks([r["worst_lumbar_N"] for r in rows]),
                                 _ranks([r["worst_pelvis_g"] for r in rows]),
                                 _ranks([r["end_stop_fraction"] for r in rows]), strict=True)]
    for r, s in zip(rows, score, strict=True):
        r["rank_score"] = s
    rows.sort(key=lambda r: (r["rank_score"], r["worst_lumbar_N"]))
    for i, r in enumerate(rows):
        r["rank"] = i + 1
    best = rows[0]
    source = max(rows, key=lambda r: r["dynamic_range"])
    why = (f"build {best['coils']} coils at eps = {best['eps_N'] / 1e3:g} kN (F_MR {best['F_MR_N'] / 1e3:.2f} kN, "
           f"F_V {best['F_V_N'] / 1e3:.2f} kN, bore {best['bore_m'] / INCH:.3f} in): over {len(env.body_mass_kg)} "
           f"body masses x {len(env.v0_m_s)} impact speeds under TTC-cc and CSLC its worst lumbar load is "
           f"{best['worst_lumbar_N'] / 1e3:.2f} kN, worst pelvis {best['worst_pelvis_g']:.1f} g, "
           f"{best['end_stop_fraction']:.0%} of the drops on the end stop; the largest dynamic range "
           f"(the source's pick: {source['coils']} coils, eps {source['eps_N'] / 1e3:g} kN, DR "
           f"{source['dynamic_range']:.2f}) gives {source['worst_lumbar_N'] / 1e3:.2f} kN, "
           f"{source['worst_pelvis_g']:.1f} g, {source['end_stop_fraction']:.0%} (rank {source['rank']}).")
    return {"designs": rows, "build": {k: best[k] for k in ("coils", "eps_N", "F_MR_N", "F_V_N", "bore_m",
                                                              "gap_m", "worst_lumbar_N", "worst_pelvis_g",
                                                              "end_stop_fraction", "rank_score")},
            "why": why, "largest_dynamic_range": {"coils": source["coils"], "eps_N": source["eps_N"],
                                                  "rank": source["rank"]},
            "envelope": {"body_mass_kg": list(env.body_mass_kg), "v0_m_s": list(env.v0_m_s),
                         "seat_mass_kg": env.seat_mass_kg, "stroke_m": env.stroke_m, "controllers": list(CONTROLLERS),
                         "gravity_ms2": G},
            "ranking": "sum of the ranks on worst lumbar load, worst pelvis g and end-stop fraction (ties: lumbar)"}


def plot_codesign(path: Path, record: dict[str, Any]) -> Path:
    """Worst lumbar load, worst pelvis g and end-stop fraction against eps per coil count; the pick starred."""
    from matplotlib.figure import Figure

    path.parent.mkdir(parents=True, exist_ok=True)
    figure = Figure(figsize=(13, 4.5), layout="constrained")
    axes = figure.subplots(1, 3)
    panels = (("worst_lumbar_N", 1e-3, "worst lumbar load (kN)", 6.67), ("worst_pelvis_g", 1.0,
                                                                        "worst pelvis (g)", 18.0),
              ("end_stop_fraction", 1.0, "fraction of drops on the end stop", None))
    rows = record["designs"]
    best = record["build"]
    for ax, (key, scale, label, level) in zip(axes, panels, strict=True):
        for coils in sorted({r["coils"] for r in rows}):
            mine = sorted((r for r in rows if r["coils"] == coils), key=lambda r: r["eps_N"])
            ax.plot([r["eps_N"] / 1e3 for r in mine], [r[key] * scale for r in mine], "o-", label=f"{coils} coils")
        ax.plot(best["eps_N"] / 1e3, best[key] * scale, "*", ms=16, color="k", label="build")
        if level is not None:
            ax.axhline(level, color="grey", lw=1)
        ax.set(xlabel="eps (kN)", ylabel=label)
    axes[0].legend()
    figure.suptitle("co-design over the sink-rate envelope (TTC-cc and CSLC, worst case)")
    figure.savefig(path, dpi=110)
    return path


__all__ = ["CONTROLLERS", "Envelope", "codesign", "default_envelope", "evaluate_design", "plot_codesign", "select"]
