"""Issue 16, part 1: where the time of a firmware-in-the-loop drop goes in the compiled plant (physics/native/plant.c),
and the plant before and after a change, measured in one run.

    .venv/bin/python bench/bench_plant_kernel.py [--repeat N] [--before REV]

Two drops (bench_native_loop.py's cases): a sink-rate 4-DOF drop (50th male, study device, 7.5 m/s, TTC) and the
drop tower (240 lb from 60 in, TTC, a rigid payload). Each is run once through `--impl native` (native_loop.run) for
its duty per tick; that duty sequence is then replayed open-loop through mrs_plant_tick, tick by tick as
native_loop.c calls it (the free-fall system, at the impact tick the stroking one and the velocities set), by
  before   plant.c of git revision REV (default HEAD), built here with physics/native's CFLAGS
  after    plant.c of the working tree (physics.native.library())
  numpy    the reference kernel (plant.py Kernel.rates with the coil of absorber.py, the RK4 of integrate.py)
The figures, CPU seconds of this process (time.process_time: the machine is shared), best of --repeat:
  plant    the replay, less the harness's own cost (the same loop with every call refused at once);
           derivative calls = ticks x substeps x 4, so ns per derivative call
  loop     native_loop.run whole, and the part of it inside the C call (mrs_fil_run): the rest is Python
and the real-time factor of each (simulated time over CPU time). Differences: max |after - before| and
max |after - numpy| over the replay's record rows (stroke, load, lumbar, accelerations) and the final state.
Writes bench/results/plant_kernel.json with the machine. Not a test: it asserts nothing about speed.
"""
from __future__ import annotations

import argparse
import ctypes
import json
import subprocess
import tempfile
import time
from datetime import datetime, timezone
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from mrseat.analysis import native_loop
from mrseat.analysis.firmware import _Phase, prepare
from mrseat.config import REPO_ROOT
from mrseat.physics import native
from mrseat.physics.actuated import ActuatedPlant
from mrseat.physics.integrate import load_step_settings, rk4_step
from mrseat.physics.scenarios import build
from mrseat.units import INCH, LB

from machine import machine  # bench/machine.py

CASES: dict[str, tuple[str, dict[str, Any], str]] = {
    "sink-rate 4-DOF (50th male, 7.5 m/s, TTC)": ("sink-rate", {"v0": 7.5, "occupant": "50th-male"}, "ttc"),
    "drop-tower (240 lb, 60 in, TTC)": ("drop-tower", {"payload_mass": 240 * LB, "drop_height": 60 * INCH}, "ttc"),
}
PLANT_SOURCE = "host/mrseat/physics/native/plant.c"
COLUMNS = {"stroke_m": 1, "load_N": (3, 4), "lumbar_N": 7}


def tick_function(lib: ctypes.CDLL):
    f = lib.mrs_plant_tick
    f.argtypes = [ctypes.POINTER(native.CPlant), ctypes.POINTER(ctypes.c_double), ctypes.c_void_p, ctypes.c_int32,
                  ctypes.c_double, ctypes.c_double, ctypes.c_int32, ctypes.c_void_p, ctypes.c_int32,
                  ctypes.POINTER(ctypes.c_int32), ctypes.c_void_p]
    f.restype = ctypes.c_int32
    return f


def build_before(rev: str, directory: Path) -> ctypes.CDLL:
    """plant.c of `rev` as a library (git show: reads the repository, changes nothing)."""
    source = directory / "plant_before.c"
    source.write_text(subprocess.run(["git", "-C", str(REPO_ROOT), "show", f"{rev}:{PLANT_SOURCE}"], check=True,
                                     capture_output=True, text=True).stdout)
    lib = directory / "libplant_before.so"
    subprocess.run(["gcc", *native.CFLAGS, str(source), "-o", str(lib), "-lm"], check=True)
    return ctypes.CDLL(str(lib))


class Replay:
    """One drop's plant side: the systems and step of each phase, the impact tick and its velocity changes, and
    the duty per tick the firmware commanded."""

    def __init__(self, name: str, inputs: dict[str, Any], controller: str, settings):
        scenario = build(name, inputs)
        fw, params, lut = prepare(scenario, controller, settings)
        self.tick_s = 1.0 / float(params.ctl_rate_hz)
        trace = native_loop.run(fw, params, lut, settings, self.tick_s)
        self.duty = np.nan_to_num(np.clip(np.asarray(trace.ticks["duty"], dtype=float), -1.0, 1.0), nan=0.0)
        phase = _Phase(fw)
        self.impact_tick = int(round(phase.impact_s / self.tick_s))
        switch, self.body_v, self.floor_v = native_loop.impact_change(fw, phase)
        plant = ActuatedPlant(phase.systems[0], phase.y0.copy(), self.tick_s, settings, phase.true_gravity,
                              fw.params.get("CTL_ARMED_A", 0.0))
        self.state0 = plant.state.copy()
        self.phases = [(phase.systems[0], plant.packed, plant.substeps, plant.dt, plant.record_every)]
        if switch:
            plant.use(phase.systems[1])
        self.phases.append((phase.systems[1] if switch else phase.systems[0], plant.packed, plant.substeps,
                            plant.dt, plant.record_every))
        self.nb, self.n = phase.systems[0].n_bodies, phase.systems[0].n_state
        self.ticks = len(self.duty)
        self.simulated_s = self.ticks * self.tick_s
        self.derivatives = 4 * sum(self.phases[int(k >= self.impact_tick)][2] for k in range(self.ticks))
        self.fw, self.params, self.lut = fw, params, lut

    def _impact(self, y: np.ndarray) -> None:
        if self.body_v is not None:
            y[self.nb:2 * self.nb] = self.body_v
        if self.floor_v is not None:
            y[2 * self.nb + 1] = self.floor_v

    def run_c(self, f, dry: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The replay through one library's mrs_plant_tick: (final state, record rows). dry: the same loop with
        every call refused at once (0 substeps), the harness's own cost, taken off the figures."""
        y = self.state0.ravel().copy()
        t, got = ctypes.c_double(0.0), ctypes.c_int32(0)
        t_ref, got_ref, y_address = ctypes.byref(t), ctypes.byref(got), y.ctypes.data
        width = native.record_width(self.nb)
        capacity = max(-(-sub // every) for _, _, sub, _, every in self.phases)
        rows = np.empty((self.ticks * capacity, width))
        base, filled = rows.ctypes.data, 0
        phases = [(packed.ref, 0 if dry else sub, dt, every) for _, packed, sub, dt, every in self.phases]
        duty = self.duty.tolist()
        for k in range(self.ticks):
            if k == self.impact_tick:
                self._impact(y)
            ref, sub, dt, every = phases[k >= self.impact_tick]
            status = f(ref, t_ref, y_address, sub, dt, duty[k], every, base + filled * width * 8, capacity, got_ref,
                       None)
            if dry:
                continue
            if status != native.OK:
                raise RuntimeError(f"mrs_plant_tick returned {status} at tick {k}")
            filled += got.value
        return y, rows[:filled]

    def run_numpy(self) -> tuple[np.ndarray, np.ndarray]:
        """The same replay in the numpy reference kernel (tests/physics/test_native.py's numpy_tick)."""
        y = self.state0.copy()
        t = 0.0
        rows = []
        for k in range(self.ticks):
            if k == self.impact_tick:
                self._impact(y[:, 0])
            system, _, sub, dt, every = self.phases[int(k >= self.impact_tick)]
            kernel, law, coil, n = system.kernel(), system.device.law, system.device.coil, system.n_state
            duty = float(self.duty[k])

            def f(time_s, Y, kernel=kernel, law=law, coil=coil, n=n, duty=duty):
                dy, out = kernel.rates(time_s, Y[:n], law.yield_force_N(Y[n + 1]))
                dY = np.empty_like(Y)
                dY[:n] = dy
                dY[n] = coil.current_rate_A_per_s(Y[n], duty)
                dY[n + 1] = coil.field_rate_A_per_s(Y[n + 1], Y[n])
                return dY, out

            for j in range(sub):
                nxt, out = rk4_step(f, t, y, dt)
                if j % every == 0:
                    rows.append([t, out.stroke_m[0], out.rel_velocity_m_s[0], out.damper_N[0], out.accumulator_N[0],
                                 out.end_stop_N[0], out.yield_N[0], out.lumbar_N[0], out.floor_accel_ms2[0],
                                 y[n, 0], *out.accel_ms2[:, 0]])
                y = nxt
                t += dt
        return y.ravel(), np.array(rows)


def differences(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray], nb: int) -> dict[str, float]:
    (ya, ra), (yb, rb) = a, b
    load = lambda r: r[:, 3] + r[:, 4]  # noqa: E731  (damper + accumulator, as the load cell)
    out = {"stroke_m": float(np.max(np.abs(ra[:, 1] - rb[:, 1]))),
           "load_N": float(np.max(np.abs(load(ra) - load(rb)))),
           "lumbar_N": float(np.max(np.abs(ra[:, 7] - rb[:, 7]))),
           "accel_ms2": float(np.max(np.abs(ra[:, 10:10 + nb] - rb[:, 10:10 + nb]))),
           "final_state": float(np.max(np.abs(ya - yb)))}
    scale = np.max(np.abs(rb), axis=0)
    out["max_relative_to_column_peak"] = float(np.max(np.abs(ra - rb) / np.where(scale > 0.0, scale, 1.0)))
    return out


def best(fn, repeat: int) -> float:
    cpu = float("inf")
    for _ in range(repeat):
        c0 = time.process_time()
        fn()
        cpu = min(cpu, time.process_time() - c0)
    return cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5, help="runs per figure, the fastest kept (default 5)")
    parser.add_argument("--before", default="HEAD", help="git revision of the 'before' plant.c (default HEAD)")
    parser.add_argument("--no-numpy", action="store_true", help="skip the numpy reference replay (slow: seconds)")
    args = parser.parse_args()
    settings = load_step_settings()
    native_loop.library()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        impls = {"before": tick_function(build_before(args.before, Path(tmp))),
                 "after": tick_function(native.library())}
        lib = native_loop.library()
        real_run = lib.mrs_fil_run
        inside = [0.0]

        def timed_run(*a):
            c0 = time.process_time()
            status = real_run(*a)
            inside[0] += time.process_time() - c0
            return status

        for label, (name, inputs, controller) in CASES.items():
            replay = Replay(name, inputs, controller, settings)
            results = {impl: replay.run_c(f) for impl, f in impls.items()}
            call_s = best(partial(replay.run_c, impls["after"], dry=True), args.repeat)
            row: dict[str, Any] = {"case": label, "scenario": name, "n_bodies": replay.nb, "ticks": replay.ticks,
                                   "simulated_s": replay.simulated_s, "derivative_calls": replay.derivatives,
                                   "substeps_per_tick": [ph[2] for ph in replay.phases],
                                   "harness_cpu_s": call_s}
            cpu: dict[str, float] = {}
            for _ in range(args.repeat):  # interleaved, so load on the machine falls on both alike
                for impl, f in impls.items():
                    c0 = time.process_time()
                    replay.run_c(f)
                    cpu[impl] = min(cpu.get(impl, float("inf")), time.process_time() - c0)
            for impl in impls:
                net = max(cpu[impl] - call_s, 1e-9)
                row[f"plant_{impl}_cpu_s"] = net
                row[f"plant_{impl}_ns_per_derivative"] = net / replay.derivatives * 1e9
                row[f"plant_{impl}_real_time_factor"] = replay.simulated_s / net
            row["plant_speedup"] = row["plant_before_cpu_s"] / row["plant_after_cpu_s"]
            row["after_minus_before"] = differences(results["after"], results["before"], replay.nb)
            if not args.no_numpy:
                row["after_minus_numpy"] = differences(results["after"], replay.run_numpy(), replay.nb)
                row["before_minus_numpy"] = differences(results["before"], replay.run_numpy(), replay.nb)
            lib.mrs_fil_run = timed_run
            try:
                loop_cpu, loop_c = float("inf"), 0.0
                for _ in range(args.repeat):
                    inside[0] = 0.0
                    c0 = time.process_time()
                    native_loop.run(replay.fw, replay.params, replay.lut, settings, replay.tick_s)
                    spent = time.process_time() - c0
                    if spent < loop_cpu:
                        loop_cpu, loop_c = spent, inside[0]
            finally:
                lib.mrs_fil_run = real_run
            row.update({"loop_cpu_s": loop_cpu, "loop_real_time_factor": replay.simulated_s / loop_cpu,
                        "loop_inside_c_cpu_s": loop_c, "loop_inside_c_real_time_factor": replay.simulated_s / loop_c,
                        "loop_python_cpu_s": loop_cpu - loop_c})
            rows.append(row)
            print(f"{label}: {replay.ticks} ticks, {replay.simulated_s:.3f} s simulated, "
                  f"{replay.derivatives} derivative calls")
            for impl in impls:
                print(f"  plant {impl:6s} {row[f'plant_{impl}_cpu_s'] * 1e3:7.2f} ms  "
                      f"{row[f'plant_{impl}_ns_per_derivative']:6.0f} ns/derivative  "
                      f"{row[f'plant_{impl}_real_time_factor']:6.1f}x real time")
            print(f"  plant speed-up {row['plant_speedup']:.2f}x; max |after - before|: "
                  + ", ".join(f"{k} {v:.2g}" for k, v in row["after_minus_before"].items()))
            if "after_minus_numpy" in row:
                for key in ("after_minus_numpy", "before_minus_numpy"):
                    print(f"  max |{key.replace('_minus_', ' - ')}|: "
                          + ", ".join(f"{k} {v:.2g}" for k, v in row[key].items()))
            print(f"  loop (native_loop.run) {loop_cpu * 1e3:.2f} ms = {row['loop_real_time_factor']:.1f}x real time; "
                  f"inside the C call {loop_c * 1e3:.2f} ms ({row['loop_inside_c_real_time_factor']:.1f}x), "
                  f"Python around it {row['loop_python_cpu_s'] * 1e3:.2f} ms")
    out = {"bench": "plant_kernel", "date": datetime.now(timezone.utc).isoformat(), "machine": machine(),
           "repeat": args.repeat, "before": args.before,
           "timer": "time.process_time (CPU s of this process), best of repeat", "rows": rows}
    path = Path(__file__).parent / "results" / "plant_kernel.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
