"""Issue 4's speed figures: lockstep ticks per second per transport and controller node, with the plant
and without it (the bus and the node alone), and the default campaign's wall time.

    .venv/bin/python bench/bench_lockstep.py [--quick]

Whole drops are timed best of 3 (QEMU: once). Prints the tables and writes bench/results/lockstep.json. Not a
test: it asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import time
from datetime import datetime, timezone
from pathlib import Path

from mrseat import canmsg
from mrseat.analysis.firmware import prepare, run_loop
from mrseat.control import core
from mrseat.control.impl import make_controller
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import build
from mrseat.units import INCH, LB
from mrseat_hil.bus import open_bus, with_free_ports
from mrseat_hil.campaign import run_campaign
from mrseat_hil.link import PlantLink
from mrseat_hil.nodes import InProcessNode, ProcessNode, bus_arg_for_process, make_node

from machine import machine  # bench/machine.py

ROOT = Path(__file__).resolve().parents[1]
TRANSPORTS = [("in-process, no bus", "c", None), ("virtual", "python", "virtual:bench"), ("virtual", "c", "virtual:bench"),
              ("udp loopback, one process", "c", "udp://127.0.0.1:0"),
              ("udp loopback, separate process", "c-process", "udp://127.0.0.1:0"),
              ("slcan over tcp, image under qemu", "qemu", "qemu")]


def controller_for(impl, url, params, lut, tick_s, workdir):
    """(controller for run_loop, closer)."""
    if url is None:
        return make_controller(impl, params, lut), lambda: None
    if impl == "qemu":
        from mrseat_hil.qemu_gdb import start_qemu

        node, plant = start_qemu(params, lut, workdir / "qemu", 10.0, "slcan")  # pinned: --qemu-cpu auto
        return PlantLink(plant, tick_s, 2.0, None), lambda: (plant.shutdown(), node.stop())
    if impl == "c-process":
        plant_url, node_arg = bus_arg_for_process(url)
        plant = open_bus(plant_url, role="plant")
        process = ProcessNode(node_arg, params, lut, workdir, 10.0)
        return PlantLink(plant, tick_s, 1.0, None), lambda: (process.stop(), plant.shutdown())
    url = with_free_ports(url)
    plant = open_bus(url, role="plant")
    node = InProcessNode(make_node(impl, params, lut), open_bus(url, role="firmware"),
                         wait_s=0.0 if url.startswith("virtual") else 1.0)
    return PlantLink(plant, tick_s, 1.0, node.service), lambda: (node.close(), plant.shutdown())


class NullPlant:
    """Constant sensor readings: the bus and the controller node without the physics. The supply reads what the
    parameter set says it is (CUR_VBUS_V): no SUPPLY fault, nothing to re-plan."""

    def __init__(self, k, bus_voltage_V):
        self.inputs = core.Inputs(load_N=1000.0, stroke_m=0.0, seat_accel_ms2=9.81, coil_current_A=0.5,
                                  fresh=core.FRESH_SENSORS | (core.FRESH_AUX if k % 2 == 0 else 0),
                                  bus_voltage_V=bus_voltage_V)


def time_bus_only(impl, url, params, lut, tick_s, ticks, workdir):
    ctl, close = controller_for(impl, url, params, lut, tick_s, workdir)
    try:
        bus_voltage_V = float(params.cur_vbus_v)
        started = time.perf_counter()
        for k in range(ticks):
            ctl.step(NullPlant(k, bus_voltage_V).inputs)
        return ticks / (time.perf_counter() - started)
    finally:
        close()


def qemu_usart_bytes_per_s(params, lut, workdir, frames: int = 400, extra_args=()) -> dict:
    """How fast QEMU's USART model takes bytes in: `frames` SLCAN lines of an id the node ignores, then a SYNC,
    timed until the image's COMMAND answers (the bytes the image reads, over the wall time)."""
    import can

    from mrseat_hil.qemu import QemuNode

    node = QemuNode(params, lut, workdir / "qemu-usart", extra_args=tuple(extra_args))
    bus = node.open_plant_bus()
    try:
        ms = canmsg.message_set()
        ignored = can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False)  # 't7FF8' + 16 hex + CR
        started = time.perf_counter()
        for _ in range(frames):
            bus.send(ignored)
        bus.send(can.Message(arbitration_id=canmsg.SYNC, data=ms["SYNC"].pack({"tick": 0}, 0), is_extended_id=False))
        while True:
            msg = bus.recv(timeout=30.0)
            if msg is None or msg.arbitration_id == canmsg.COMMAND:
                break
        wall = time.perf_counter() - started
    finally:
        bus.shutdown()
        node.stop()
    line = 22  # bytes of one SLCAN data frame line
    return {"frames": frames + 1, "bytes": (frames + 1) * line, "wall_s": wall,
            "bytes_per_s": (frames + 1) * line / wall, "us_per_byte": 1e6 * wall / ((frames + 1) * line),
            "answered": msg is not None}


def time_drop(name, overrides, controller, impl, url, settings, workdir, repeats):
    """The best of `repeats` whole drops (a shared machine: the best is the least disturbed)."""
    scenario = build(name, overrides)
    fw, params, lut = prepare(scenario, controller, settings)
    tick_s = 1.0 / float(params.ctl_rate_hz)
    walls = []
    for _ in range(repeats):
        ctl, close = controller_for(impl, url, params, lut, tick_s, workdir)
        try:
            started = time.perf_counter()
            trace = run_loop(fw, ctl, settings, tick_s)
            walls.append(time.perf_counter() - started)
        finally:
            close()
    ticks, wall = len(trace.tick_t_s), min(walls)
    return {"ticks": ticks, "wall_s": wall, "wall_s_all": walls, "ticks_per_s": ticks / wall,
            "real_time_factor": ticks * tick_s / wall}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer ticks, no campaign")
    args = parser.parse_args()
    settings = load_step_settings()
    workdir = Path("/tmp/mrseat-bench-lockstep")
    scenario = build("drop-tower", {"payload_mass": 340 * LB, "drop_height": 35 * INCH})
    _, params, lut = prepare(scenario, "ttc", settings)
    tick_s = 1.0 / float(params.ctl_rate_hz)
    load = canmsg.bus_load(canmsg.load_schedule(), float(params.ctl_rate_hz))
    print(f"bus schedule: {load['frames_per_s']:.0f} frames/s, {100 * load['bus_load']:.1f}% of 1 Mbit/s (worst case)")
    results = {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "machine": machine(),
               "control_rate_hz": float(params.ctl_rate_hz), "bus_load": load["bus_load"], "bus_only": [],
               "drops": []}
    n = 2000 if args.quick else 10000
    print(f"\nbus and controller node alone (constant sensor frames), {n} ticks:")
    for transport, impl, url in TRANSPORTS:
        rate = time_bus_only(impl, url, params, lut, tick_s, n, workdir)
        results["bus_only"].append({"transport": transport, "impl": impl, "ticks_per_s": rate,
                                    "real_time_factor": rate * tick_s})
        print(f"  {transport:32s} {impl:10s} {rate:9.0f} ticks/s  {rate * tick_s:6.1f}x real time")
    usart = qemu_usart_bytes_per_s(params, lut, workdir)
    results["qemu_usart"] = usart
    # the QEMU options that could change it (docs/ARCHITECTURE.md cites these figures)
    results["qemu_usart_options"] = {" ".join(extra): qemu_usart_bytes_per_s(params, lut, workdir, 400, extra)
                                     for extra in (("-icount", "shift=0,sleep=off"), ("-accel", "tcg,thread=single"))}
    print(f"\nQEMU's USART model takes {usart['bytes_per_s']:.0f} bytes/s ({usart['us_per_byte']:.1f} us a byte); a "
          f"lockstep tick sends the image SENSORS, SYNC and every other tick SENSORS_AUX: 55 bytes of SLCAN")
    for option, figure in results["qemu_usart_options"].items():
        print(f"  with {option}: {figure['us_per_byte']:.1f} us a byte")
    cases = [("drop-tower", {"payload_mass": 340 * LB, "drop_height": 35 * INCH}, "ttc", "rigid payload"),
             ("sink-rate", {"v0": 10.0}, "ttc", "4-DOF 50th male")]
    print("\nwhole drops with the plant (lockstep, plant + node in the loop):")
    for name, overrides, controller, plant in cases:
        for transport, impl, url in TRANSPORTS:
            if args.quick and name == "sink-rate" and impl != "c":
                continue
            r = time_drop(name, overrides, controller, impl, url, settings, workdir, 1 if impl == "qemu" else 3)
            r.update(scenario=name, plant=plant, transport=transport, impl=impl)
            results["drops"].append(r)
            print(f"  {name:10s} {plant:16s} {transport:32s} {impl:10s} {r['ticks']:5d} ticks "
                  f"{r['ticks_per_s']:7.0f} ticks/s  {r['real_time_factor']:5.2f}x real time")
    if not args.quick:
        started = time.perf_counter()
        out = run_campaign(ROOT / "config" / "scenarios" / "drop_tower.toml", "c", "virtual",
                           workdir / "campaign", workers=2, progress=False)
        results["default_campaign"] = {"runs": len(out["runs"]), "workers": 2, "wall_s": time.perf_counter() - started,
                                       "checks_passed": out["campaign"]["checks_passed"]}
        print(f"\ndefault campaign (drop_tower.toml, c, virtual, 2 workers): {len(out['runs'])} runs in "
              f"{results['default_campaign']['wall_s']:.1f} s")
    path = ROOT / "bench" / "results" / "lockstep.json"
    path.write_text(json.dumps(results, indent=2))
    print(f"\nwritten {path}")


if __name__ == "__main__":
    main()
