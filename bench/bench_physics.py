"""Physics speed benchmark: one 4-DOF sink-rate drop, a batch of drops in one call, and scipy's solve_ivp.

    .venv/bin/python bench/bench_physics.py [--drops N] [--workers W] [--ivp-cases K] [--single-drops M]

(a) one 4-DOF sink-rate drop through integrate.run (wall time, best of 3);
(b) N drops (default 10 000) in one `sink_rate_sweep` call, v0 uniform in [5, 10] m/s and body mass uniform in
    [54, 101] kg (5th female .. 95th male), each with the rigid closed-form yield force of
    sweep.rigid_closed_form_yield_N on 90% of the 16 in stroke (E/S minus the stroke-mean viscous force,
    clipped to [0, F_MR,max]), each at the RK4 substep its yield allows (integrate.substep_for); timed with W
    workers on all N drops and with 1 worker on the first M of them (default 2 500, to keep the default run
    near 3 minutes; pass --single-drops N for the full batch);
(c) scipy.integrate.solve_ivp on the first K of the same cases in a loop (Kernel.rates wrapped for B = 1),
    LSODA and Radau at rtol 1e-6, each to the drop's own end time; seconds per case, speed-up of the batch
    over the loop, and the agreement of the largest strokes with the batch.

Prints a table and writes bench/results/physics.json with the machine. Timings only: no assertions.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from mrseat.physics.integrate import load_step_settings, run, substep_for
from mrseat.physics.occupant import load_occupant
from mrseat.physics.scenarios import build
from mrseat.physics.sweep import rigid_closed_form_yield_N, sink_rate_sweep, sweep_system

from machine import machine  # bench/machine.py

RESULTS = Path(__file__).resolve().parent / "results" / "physics.json"
V0_RANGE = (5.0, 10.0)
MASS_RANGE = (54.0, 101.0)  # 5th percentile female (120 lb) .. 95th percentile male
TARGET_FRACTION = 0.9
RTOL, ATOL = 1e-6, 1e-8
GOAL_DROPS_PER_MIN, GOAL_SPEEDUP = 10_000, 50.0


def cases(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    v0 = rng.uniform(*V0_RANGE, n)
    mass = rng.uniform(*MASS_RANGE, n)
    return mass, v0, rigid_closed_form_yield_N(mass, v0, target_fraction=TARGET_FRACTION)


def bench_single_drop(settings) -> dict:
    """One drop of the default scenario (50th male, 8 m/s) as `mrseat sim` integrates it."""
    scenario = build("sink-rate", {"v0": 8.0})
    body = float(load_occupant("50th-male").body_mass_kg)
    force = float(rigid_closed_form_yield_N(body, 8.0, target_fraction=TARGET_FRACTION))
    law = lambda t, s, v: np.full_like(s, force)  # noqa: E731
    times = []
    for _ in range(3):
        start = time.perf_counter()
        trace = run(scenario.system, law, scenario.v0_m_s, 1, settings)
        times.append(time.perf_counter() - start)
    return {"wall_s_best_of_3": min(times), "wall_s_all": times, "v0_m_s": 8.0, "occupant": "50th-male",
            "yield_N": force, "simulated_s": float(trace.t_s[-1]), "stroke_m": float(trace.signals["stroke_m"].max()),
            "substep_s": substep_for(scenario.system, settings)}


def _cpu_s() -> float:
    """CPU time of this process and its finished children (the worker processes)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def _machine_busy_s() -> float:
    """CPU time used by every process on the machine (all CPUs, from /proc/stat), or NaN."""
    try:
        fields = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    except (OSError, ValueError, IndexError):
        return float("nan")
    user, nice, system, _idle, _iowait, irq, softirq, steal = (fields + [0] * 8)[:8]
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def timed_sweep(mass, v0, force, workers: int, chunk: int) -> tuple[dict, dict]:
    """The sweep's wall and CPU time, and the CPU time other processes took meanwhile (a shared machine)."""
    cpu, busy, start = _cpu_s(), _machine_busy_s(), time.perf_counter()
    result = sink_rate_sweep(mass, v0, force, workers=workers, chunk=chunk)
    wall, cpu, busy = time.perf_counter() - start, _cpu_s() - cpu, _machine_busy_s() - busy
    return result, {"drops": int(mass.size), "workers": workers, "chunk": chunk, "wall_s": wall,
                    "drops_per_min": 60.0 * mass.size / wall, "ms_per_drop": 1e3 * wall / mass.size,
                    "cpu_s": cpu, "cpu_ms_per_drop": 1e3 * cpu / mass.size,
                    "other_processes_cpu_s": max(busy - cpu, 0.0)}


def ivp_stroke(mass: float, v0: float, force: float, t_end: float, record_s: float, method: str) -> tuple[float, dict]:
    """Largest stroke of one drop by solve_ivp on the same derivative (B = 1), on the batch's record grid."""
    system = sweep_system(np.array([mass]))
    kernel = system.kernel()
    shape = (system.n_state, 1)

    def rates(t, y):
        return kernel.rates(t, y.reshape(shape), force)[0].ravel()

    grid = np.minimum(np.arange(int(round(t_end / record_s)) + 1) * record_s, t_end)
    start = time.perf_counter()
    solution = solve_ivp(rates, (0.0, t_end), system.initial_state(v0, 1).ravel(), method=method, rtol=RTOL,
                         atol=ATOL, t_eval=grid)
    wall = time.perf_counter() - start
    nb = system.n_bodies
    stroke = float(np.max(solution.y[2 * nb] - solution.y[0]))
    return stroke, {"wall_s": wall, "nfev": int(solution.nfev), "njev": int(solution.njev),
                    "success": bool(solution.success)}


def bench_ivp(mass, v0, force, batch: dict, record_s: float, k: int) -> dict:
    out = {}
    for method in ("LSODA", "Radau"):
        walls, rel, nfev, ok = [], [], [], True
        for i in range(k):
            stroke, info = ivp_stroke(float(mass[i]), float(v0[i]), float(force[i]), float(batch["duration_s"][i]),
                                      record_s, method)
            walls.append(info["wall_s"])
            nfev.append(info["nfev"])
            ok &= info["success"]
            rel.append(abs(stroke - batch["stroke_m"][i]) / batch["stroke_m"][i])
        out[method] = {"cases": k, "s_per_case_mean": float(np.mean(walls)), "s_per_case_min": float(np.min(walls)),
                       "s_per_case_max": float(np.max(walls)), "nfev_mean": float(np.mean(nfev)),
                       "all_succeeded": bool(ok), "stroke_max_rel_diff_vs_batch": float(np.max(rel))}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drops", type=int, default=10_000, help="drops in the batch (default 10000)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes of the parallel run (default 2)")
    parser.add_argument("--ivp-cases", type=int, default=20, help="cases integrated by solve_ivp (default 20)")
    parser.add_argument("--single-drops", type=int, default=2500,
                        help="drops of the 1-worker run, the first of the batch (default 2500)")
    parser.add_argument("--chunk", type=int, default=1000, help="drops whose metrics are computed together")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    started = time.perf_counter()
    report = {"benchmark": "physics", "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
              "machine": machine()}
    settings = load_step_settings()

    report["single_drop"] = single = bench_single_drop(settings)
    print(f"(a) one 4-DOF drop: {single['wall_s_best_of_3']:.2f} s (best of 3), "
          f"{single['simulated_s']:.3f} s simulated", flush=True)

    mass, v0, force = cases(args.drops, args.seed)
    ones = min(args.single_drops, args.drops)
    one, timing_one = timed_sweep(mass[:ones], v0[:ones], force[:ones], 1, args.chunk)
    print(f"(b) {ones} drops, 1 worker: {timing_one['wall_s']:.1f} s (other processes meanwhile: "
          f"{timing_one['other_processes_cpu_s']:.0f} CPU s)", flush=True)
    many, timing_many = timed_sweep(mass, v0, force, args.workers, args.chunk)
    print(f"(b) {args.drops} drops, {args.workers} workers: {timing_many['wall_s']:.1f} s (other processes "
          f"meanwhile: {timing_many['other_processes_cpu_s']:.0f} CPU s)", flush=True)
    identical = all(np.array_equal(one[key], many[key][:ones]) for key in one)
    probe = sweep_system(mass[:1])
    substeps_us = np.round([1e6 * substep_for(probe, settings, f) for f in force], 3)  # each drop's own (its yield)
    record_s = settings.record_interval_s  # the batch's record grid (a whole number of each drop's substeps)
    report["batch"] = {
        "cases": {"v0_m_s": V0_RANGE, "body_mass_kg": MASS_RANGE, "seed": args.seed, "occupant": "50th-male scaled",
                  "device": "study (BPM)", "yield": f"rigid closed form E/S - mean F_V on {TARGET_FRACTION} x 16 in, "
                                                    "clipped to [0, F_MR,max]",
                  "yield_N_range": [float(force.min()), float(force.max())]},
        "runs": [timing_one, timing_many],
        "identical_results_1_vs_many_workers": bool(identical),
        "mean_simulated_s_per_drop": float(many["duration_s"].mean()),
        "drops_per_substep_us": {f"{u:g}": int(c) for u, c in zip(*np.unique(substeps_us, return_counts=True), strict=True)},
        "stroke_m_range": [float(many["stroke_m"].min()), float(many["stroke_m"].max())],
        "max_abs_energy_balance_error": float(np.max(np.abs(many["energy_balance_error"]))),
        "all_settled": bool(np.all(many["settled"])),
    }

    k = min(args.ivp_cases, args.drops)
    ivp = bench_ivp(mass, v0, force, many, record_s, k)
    print(f"(c) solve_ivp on {k} cases: LSODA {ivp['LSODA']['s_per_case_mean']:.3f} s/case, "
          f"Radau {ivp['Radau']['s_per_case_mean']:.3f} s/case", flush=True)
    per_drop = {1: timing_one["wall_s"] / ones, args.workers: timing_many["wall_s"] / args.drops}
    speedup = {method: {f"{w}_workers": ivp[method]["s_per_case_mean"] / t for w, t in per_drop.items()}
               for method in ivp}
    report["solve_ivp"] = {"rtol": RTOL, "atol": ATOL, "headline_method": "LSODA",
                           "why": "the drop is non-stiff while stroking and stiff once the seat sticks (tanh of the "
                                  "absorber, psi (F_V + F_MR) / M_seat ~ 1e5 1/s) and on the end stop; LSODA switches "
                                  "between Adams and BDF by itself, so it is the fair (fastest accurate) opponent; "
                                  "Radau is timed too",
                           "methods": ivp}
    report["speedup_batch_vs_solve_ivp"] = speedup
    best_rate = max(timing_one["drops_per_min"], timing_many["drops_per_min"])
    report["goals"] = {
        "drops_per_min_target": GOAL_DROPS_PER_MIN, "drops_per_min_measured": best_rate,
        "drops_per_min_met": bool(best_rate >= GOAL_DROPS_PER_MIN),
        "speedup_target": GOAL_SPEEDUP, "speedup_measured_vs_LSODA_1_worker": speedup["LSODA"]["1_workers"],
        "speedup_met_1_worker": bool(speedup["LSODA"]["1_workers"] >= GOAL_SPEEDUP),
    }
    report["machine"]["load_average_at_end"] = list(os.getloadavg())
    report["bench_wall_s"] = time.perf_counter() - started

    rows = [("one 4-DOF drop, integrate.run", f"{single['wall_s_best_of_3']:.2f} s", "best of 3"),
            (f"batch, 1 worker ({ones} drops)", f"{timing_one['drops_per_min']:,.0f} drops/min",
             f"{timing_one['ms_per_drop']:.1f} ms/drop wall, {timing_one['cpu_ms_per_drop']:.1f} ms CPU"),
            (f"batch, {args.workers} workers ({args.drops} drops)", f"{timing_many['drops_per_min']:,.0f} drops/min",
             f"{timing_many['ms_per_drop']:.1f} ms/drop wall, {timing_many['cpu_ms_per_drop']:.1f} ms CPU"),
            (f"solve_ivp LSODA ({k} cases)", f"{ivp['LSODA']['s_per_case_mean'] * 1e3:.0f} ms/case",
             f"stroke max rel diff {ivp['LSODA']['stroke_max_rel_diff_vs_batch']:.1e}"),
            (f"solve_ivp Radau ({k} cases)", f"{ivp['Radau']['s_per_case_mean'] * 1e3:.0f} ms/case",
             f"stroke max rel diff {ivp['Radau']['stroke_max_rel_diff_vs_batch']:.1e}"),
            ("speed-up vs LSODA loop", f"{speedup['LSODA']['1_workers']:.1f}x (1 worker)",
             f"{speedup['LSODA'][f'{args.workers}_workers']:.1f}x ({args.workers} workers)"),
            ("speed-up vs Radau loop", f"{speedup['Radau']['1_workers']:.1f}x (1 worker)",
             f"{speedup['Radau'][f'{args.workers}_workers']:.1f}x ({args.workers} workers)")]
    width = max(len(r[0]) for r in rows)
    print()
    print(f"{report['machine']['cpu_model']}, {report['machine']['cpu_count']} CPUs, numpy "
          f"{np.__version__}, load {report['machine']['load_average_at_start'][0]:.2f} at start")
    for name, value, note in rows:
        print(f"  {name:<{width}}  {value:>22}  {note}")
    print(f"  identical results 1 vs {args.workers} workers: {identical}; max |energy balance error| "
          f"{report['batch']['max_abs_energy_balance_error']:.1e}; goals: {GOAL_DROPS_PER_MIN:,} drops/min "
          f"{'met' if report['goals']['drops_per_min_met'] else 'NOT met'}, {GOAL_SPEEDUP:.0f}x "
          f"{'met' if report['goals']['speedup_met_1_worker'] else 'NOT met'}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out} ({report['bench_wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
