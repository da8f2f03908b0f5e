"""Issue 16's figure: real-time factor of firmware mode, `--impl native` (analysis/native_loop: the whole loop in
one C call) against `--impl c` (run_loop in Python with the C core over ctypes), measured in one run on a 4-DOF
sink-rate drop (50th male, study device, TTC, 7.5 m/s) and a drop-tower drop (240 lb from 60 in, TTC).

    .venv/bin/python bench/bench_native_loop.py [--repeat N]

Two times per case and impl, each the best of --repeat runs, in CPU seconds of this process (time.process_time:
one core's work, less disturbed by other processes than the wall clock, which is recorded too), each run on a
fresh scenario and set-up (built untimed before it: its occupant is packed and its equilibrium solved afresh; what
the drops of an envelope share is reused as there, by value: the absorber's force law, the parameter set and table's
C structs, the sensor model, the CAN signals):
  loop   the closed loop alone (native_loop.run / firmware.run_loop) on a prepared set-up
  run    simulate_firmware whole: prepare (parameters, TTC table), the loop, the record (metrics, injury)
The real-time factor is the simulated time (ticks x tick) over that time. For --impl native the loop's time is
split into the one C call (mrs_fil_run) and the Python around it (set-up: static equilibrium, plant packing, noise,
parameters; the traces after). The runs are checked equal first
(the test of tests/analysis/test_native_loop.py, once more here: a figure of a loop that differs is no figure).
Writes bench/results/native_loop.json with the machine. Not a test: it asserts nothing about speed.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from datetime import datetime, timezone
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from mrseat.analysis import native_loop
from mrseat.analysis.firmware import prepare, run_loop, simulate_firmware
from mrseat.control.impl import make_controller
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import build
from mrseat.units import INCH, LB

from machine import machine  # bench/machine.py

CASES: dict[str, tuple[str, dict[str, Any], str]] = {
    "sink-rate 4-DOF (50th male, 7.5 m/s, TTC)": ("sink-rate", {"v0": 7.5, "occupant": "50th-male"}, "ttc"),
    "drop-tower (240 lb, 60 in, TTC)": ("drop-tower", {"payload_mass": 240 * LB, "drop_height": 60 * INCH}, "ttc"),
}


class TimedLibrary:
    """The loop library with its one C call timed: CPU s of the last mrs_fil_run (the rest of the loop is Python)."""

    def __init__(self, lib):
        self.lib, self.last_call_cpu_s = lib, 0.0

    def __getattr__(self, name):
        return getattr(self.lib, name)

    def mrs_fil_run(self, *args):
        c0 = time.process_time()
        code = self.lib.mrs_fil_run(*args)
        self.last_call_cpu_s = time.process_time() - c0
        return code


def best(make, repeat: int, timed: TimedLibrary | None = None) -> tuple[float, float, Any, float | None]:
    """(CPU s, wall s, result, CPU s in the C call or None) of the fastest of `repeat` calls (by CPU time) of the
    callable make() returns; make() itself (a fresh scenario and set-up, untimed) runs before each, so no repeat
    reuses the occupant a previous one packed or solved (an envelope's drops each have their own occupant)."""
    cpu, wall, result, in_c = float("inf"), float("inf"), None, None
    for _ in range(repeat):
        fn = make()
        c0, w0 = time.process_time(), time.perf_counter()
        result = fn()
        c1, w1 = time.process_time(), time.perf_counter()
        if c1 - c0 < cpu:
            cpu, wall = c1 - c0, w1 - w0
            in_c = timed.last_call_cpu_s if timed is not None else None
    return cpu, wall, result, in_c


def c_loop(fw, params, lut, settings, tick_s):
    """`--impl c`'s loop: a fresh C controller each run, as simulate_firmware makes it."""
    return run_loop(fw, make_controller("c", params, lut), settings, tick_s)


def equal(a, b) -> bool:
    return (np.array_equal(a.t_s, b.t_s) and all(np.array_equal(a.signals[k], b.signals[k]) for k in a.signals)
            and all(np.array_equal(a.ticks[k], b.ticks[k], equal_nan=True) for k in a.ticks))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5, help="runs per figure, the fastest kept (default 5)")
    args = parser.parse_args()
    settings = load_step_settings()
    timed = TimedLibrary(native_loop.library())  # built before anything is timed
    native_loop._LIB = timed  # the loaded library, its C call timed (native_loop.library() returns it)
    rows: list[dict[str, Any]] = []
    print(f"{'case':44s} {'impl':6s} {'ticks':>6s} {'sim s':>6s} {'loop x RT':>10s} {'run x RT':>9s} "
          f"{'loop ms':>8s} {'C ms':>6s} {'Py ms':>6s}")
    for label, (name, inputs, controller) in CASES.items():

        def loop_of(impl: str, name=name, inputs=inputs, controller=controller):
            """A fresh scenario and set-up (untimed), and the loop on it."""
            fw, params, lut = prepare(build(name, inputs), controller, settings)
            tick_s = 1.0 / float(params.ctl_rate_hz)
            return partial(c_loop if impl == "c" else native_loop.run, fw, params, lut, settings, tick_s)

        def run_of(impl: str, name=name, inputs=inputs, controller=controller):
            return partial(simulate_firmware, build(name, inputs), controller, impl, settings)

        tick_s = 1.0 / float(prepare(build(name, inputs), controller, settings)[1].ctl_rate_hz)
        traces = {impl: loop_of(impl)() for impl in ("c", "native")}  # warm (tables cached, libraries loaded)
        same = equal(traces["c"], traces["native"])
        for impl in ("c", "native"):
            watch = timed if impl == "native" else None
            loop_cpu, loop_wall, trace, loop_c = best(partial(loop_of, impl), args.repeat, watch)
            run_cpu, run_wall, _, run_c = best(partial(run_of, impl), args.repeat, watch)
            simulated = len(trace.tick_t_s) * tick_s
            row = {"case": label, "scenario": name, "controller": controller, "impl": impl,
                   "n_bodies": build(name, inputs).system.n_bodies, "ticks": len(trace.tick_t_s),
                   "simulated_s": simulated, "equal_to_c": same,
                   "loop_cpu_s": loop_cpu, "loop_wall_s": loop_wall, "loop_real_time_factor": simulated / loop_cpu,
                   "run_cpu_s": run_cpu, "run_wall_s": run_wall, "run_real_time_factor": simulated / run_cpu,
                   # native only: the loop's CPU time in its C call and in the Python around it
                   "loop_c_cpu_s": loop_c, "loop_python_cpu_s": None if loop_c is None else loop_cpu - loop_c,
                   "run_c_cpu_s": run_c, "run_python_cpu_s": None if run_c is None else run_cpu - run_c}
            rows.append(row)
            split = (f" {loop_cpu * 1e3:8.2f} {loop_c * 1e3:6.2f} {(loop_cpu - loop_c) * 1e3:6.2f}"
                     if loop_c is not None else f" {loop_cpu * 1e3:8.2f}")
            print(f"{label:44s} {impl:6s} {row['ticks']:6d} {simulated:6.3f} {row['loop_real_time_factor']:10.1f} "
                  f"{row['run_real_time_factor']:9.1f}" + split + ("" if same else "  NOT EQUAL TO c"))
    speedups = {}
    for label in CASES:
        c, n = (next(r for r in rows if r["case"] == label and r["impl"] == impl) for impl in ("c", "native"))
        speedups[label] = {"loop": c["loop_cpu_s"] / n["loop_cpu_s"], "run": c["run_cpu_s"] / n["run_cpu_s"]}
        print(f"{label}: native is {speedups[label]['loop']:.1f}x faster in the loop, "
              f"{speedups[label]['run']:.1f}x in the whole run")
    load = os.getloadavg()
    print(f"load average over the run (1, 5, 15 min): {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} "
          f"on {os.cpu_count()} cores")
    out = {"bench": "native_loop", "date": datetime.now(timezone.utc).isoformat(), "machine": machine(),
           "load_average_1_5_15_min": load,
           "repeat": args.repeat, "timer": "time.process_time (CPU s of this process), best of repeat",
           "rows": rows, "speedup_native_over_c": speedups}
    path = Path(__file__).parent / "results" / "native_loop.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
