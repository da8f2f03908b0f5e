"""Issue 17, part 1: the links to the image under QEMU, measured on this machine.

    .venv/bin/python bench/bench_qemu_link.py [--quick] [--repeat N]

For each link (--qemu-link gdb | slcan) and each QEMU option tried: one lockstep drop (340 lb from 35 in, TTC, to
the end of the stroke), its ticks per second and real-time factor at 2 kHz, the CPU time of the QEMU process and
of this one per tick, and (gdb) the packets and continue/stop cycles a tick, each drop the best (least wall
time) of --repeat runs (3), the others kept in the JSON, the cases' runs interleaved (a busy moment of the shared
machine falls on all of them). The gdb drop is run pinned (--qemu-cpu auto: the plant and QEMU on one CPU), pinned
with the rings through the gdbstub's packets (direct_ram=False: not in QEMU's memory), pinned on the general path,
pinned with another build of the image (--image-b, e.g. one built from the committed main.c: an A/B of the image),
unpinned (none), and (without --quick) with the two processes, or QEMU's two busy threads (its main loop, which
runs the gdbstub, and the vCPU thread), placed on the two CPUs apart; then the pieces: an `m` round trip,
a round of the image's loop with nothing to do, QEMU's USART intake in bytes/s (what a binary framing on the same
USART could reach); and (without --quick) the drop-tower campaign with --impl qemu over the gdb link (pinned,
unpinned, and --workers 2: each run on its own CPU) beside --impl c. The load average is recorded with the figures: the machine is shared. Prints a table, writes
bench/results/qemu_link.json. Not a test: it asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

from mrseat.analysis.firmware import prepare, run_loop
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import build
from mrseat.units import INCH, LB
from mrseat_hil.campaign import run_campaign
from mrseat_hil.gdb_replay import Recorder, Replayer
from mrseat_hil.link import PlantLink
from mrseat_hil.qemu_gdb import link_record, qemu_cpu_s, start_qemu

from machine import machine  # bench/machine.py

ROOT = Path(__file__).resolve().parents[1]
SLCAN_LINE_BYTES = 22  # 't' + 3 id + 1 dlc + 16 hex + CR
BINARY_FRAME_BYTES = 12  # a binary framing's frame: start, id (2), dlc, 8 data bytes; no escaping counted
OPTIONS = {"": (), "-accel tcg,thread=single": ("-accel", "tcg,thread=single"),
           "-icount shift=0,align=off,sleep=off": ("-icount", "shift=0,align=off,sleep=off")}


# where the plant's thread, QEMU's main loop (and its other threads) and its vCPU thread run: (plant, main, vcpu)
# as indices into the CPUs this process may use; "auto"/"none" are --qemu-cpu's own
PLACEMENTS = {"split: plant | QEMU": (0, 1, 1), "QEMU's vCPU apart: plant + main loop | vCPU": (0, 0, 1),
              "QEMU's main loop apart: plant + vCPU | main loop": (0, 1, 0)}


def best_of(runs: list[dict]) -> dict:
    """The run of least wall time, with the wall and CPU figures of every run beside it (the machine is shared:
    the best run is the one least disturbed)."""
    best = dict(min(runs, key=lambda r: r["wall_s"]))
    best["repeat"] = len(runs)
    best["runs"] = [{k: r[k] for k in ("wall_us_per_tick", "real_time_factor", "qemu_cpu_us_per_tick",
                                       "plant_cpu_us_per_tick", "load_average_1min")} for r in runs]
    return best


def _place(node, placement: tuple[int, int, int]) -> dict:
    """Put this thread and QEMU's threads on the CPUs of `placement` (QEMU started unpinned with named threads:
    its vCPU thread is "CPU 0/TCG"); the mask to give back."""
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        raise SystemExit("the placements need two CPUs in this process's affinity mask")
    plant, main, vcpu = (cpus[i] for i in placement)
    previous = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {plant})
    for tid in os.listdir(f"/proc/{node.proc.pid}/task"):
        name = Path(f"/proc/{node.proc.pid}/task/{tid}/comm").read_text().strip()
        os.sched_setaffinity(int(tid), {vcpu if name.startswith("CPU ") else main})
    return {"previous": previous, "plant_cpu": plant, "qemu_main_cpu": main, "qemu_vcpu_cpu": vcpu}


def one_drop(link: str, extra: tuple[str, ...], settings, workdir: Path, cpu: str = "auto",
             placement: tuple[int, int, int] | None = None, lean: bool = True, direct_ram: bool = True,
             image: Path | None = None) -> dict:
    """One drop; cpu: --qemu-cpu's choice; placement: (plant, QEMU main loop, vCPU thread) placed by hand instead
    (QEMU started with cpu "none"); lean: False for the general path of every tick (PlantLink, GdbMailboxBus);
    direct_ram: False for the rings through the gdbstub's packets only; image: another ELF (an A/B)."""
    scenario = build("drop-tower", {"payload_mass": 340 * LB, "drop_height": 35 * INCH})
    fw, params, lut = prepare(scenario, "ttc", settings)
    tick_s = 1.0 / float(params.ctl_rate_hz)
    if placement is not None:
        cpu, extra = "none", (*extra, "-name", "mrseat,debug-threads=on")
    kwargs = {"image": image} if image is not None else {}
    node, bus = start_qemu(params, lut, Path(tempfile.mkdtemp(dir=workdir)), 10.0, link, extra_args=extra, cpu=cpu,
                           direct_ram=direct_ram, **kwargs)
    placed = _place(node, placement) if placement is not None else None
    try:
        plant = PlantLink(bus, tick_s, 1.0, None, lean=lean)
        bus.lean = lean
        qemu0, own0, started = qemu_cpu_s(node.proc.pid), time.process_time(), time.perf_counter()
        trace = run_loop(fw, plant, settings, tick_s)
        wall = time.perf_counter() - started
        qemu1, own1 = qemu_cpu_s(node.proc.pid), time.process_time()
        record = link_record(node, bus)
    finally:
        node.stop()
        bus.shutdown()
        if placed is not None:
            os.sched_setaffinity(0, placed.pop("previous"))
    ticks = len(trace.tick_t_s)
    out = {"link": link, "qemu_args": " ".join(extra), "qemu_cpu": cpu, "lean": lean, "direct_ram": direct_ram,
           "image": str(image) if image is not None else "build/stm32f405/mrseat.elf",
           "lockstep_cpu": placed if placed is not None else record["lockstep_cpu"],
           "load_average_1min": os.getloadavg()[0], "ticks": ticks, "wall_s": wall, "ticks_per_s": ticks / wall,
           "real_time_factor": ticks * tick_s / wall, "wall_us_per_tick": 1e6 * wall / ticks,
           "qemu_cpu_us_per_tick": 1e6 * (qemu1 - qemu0) / ticks if qemu0 is not None and qemu1 is not None else None,
           "plant_cpu_us_per_tick": 1e6 * (own1 - own0) / ticks, "frames_lost": plant.stats.frames_lost,
           "frames_late": plant.stats.frames_late}
    if link == "gdb":
        rounds = record["continues"] - 1  # the attach's first
        out.update(packets_per_tick=record["packets"] / ticks, replies_per_tick=record["replies"] / ticks,
                   continue_stop_cycles_per_tick=rounds / ticks, batches_per_tick=record["batches"] / ticks,
                   stop_wait_us_per_tick=1e6 * record["stop_wait_s"] / ticks,
                   ring_bytes_per_tick=record["ring_bytes"] / ticks, out_bytes_per_tick=record["out_bytes"] / ticks,
                   guest_ram=record["guest_ram"])
    return out


def gdb_pieces(settings, workdir: Path, n: int = 500) -> dict:
    """An `m` of the rings (one round trip) and a round of the loop with one ignored SLCAN line (write, continue,
    stop, read the rings), timed alone."""
    import can

    scenario = build("drop-tower", {"payload_mass": 340 * LB, "drop_height": 35 * INCH})
    _, params, lut = prepare(scenario, "ttc", settings)
    node, bus = start_qemu(params, lut, Path(tempfile.mkdtemp(dir=workdir)), 10.0, "gdb")
    try:
        started = time.perf_counter()
        for _ in range(n):
            bus._indices()  # noqa: SLF001 (the bench times the link's own pieces)
        read_us = 1e6 * (time.perf_counter() - started) / n
        ignored = can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False)
        qemu0, started = qemu_cpu_s(node.proc.pid), time.perf_counter()
        for _ in range(n):
            bus.send(ignored)
            bus.recv(0.0)
        round_us = 1e6 * (time.perf_counter() - started) / n
        qemu1 = qemu_cpu_s(node.proc.pid)
        straight = bus.ram is not None
    finally:
        node.stop()
        bus.shutdown()
    return {"m_round_trip_us": read_us, "round_us": round_us,
            "round_qemu_cpu_us": 1e6 * (qemu1 - qemu0) / n if qemu0 is not None and qemu1 is not None else None,
            "round": ("ring words + 22 bytes and mrs_loop_count written, c ADDR, stop, the ring words and the transmit "
                      "window read: the memory straight in QEMU's process (GuestRam)" if straight else
                      "M (ring words + 22 bytes), M (mrs_loop_count), c ADDR, stop, m (ring words), m (transmit window)")}


def plant_side_alone(settings, workdir: Path, repeat: int) -> dict:
    """The plant's side of the gdb link without QEMU: one drop's gdbstub traffic (and the RAM's, reached straight)
    recorded, then the same drop run `repeat` times against the recording (its writes checked byte for byte, its
    ticks against the recorded run's), so the plant's CPU time a tick is its Python alone, no system call and no
    wake-up; three paths: the lean tick with the RAM straight (recorded so), the lean tick and the general one with
    the RAM through the gdbstub (recorded so: the two write the same); beside them run_loop with the C core called
    directly (the plant's physics and the controller, no link)."""
    import copy

    from mrseat.control.impl import make_controller
    from mrseat_hil.gdb_replay import RamRecorder, RamReplayer
    from mrseat_hil.qemu import LockstepCpu
    from mrseat_hil.qemu_gdb import GdbRemote, GdbStats

    scenario = build("drop-tower", {"payload_mass": 340 * LB, "drop_height": 35 * INCH})
    fw, params, lut = prepare(scenario, "ttc", settings)
    tick_s = 1.0 / float(params.ctl_rate_hz)
    recordings = {}
    for direct in (True, False):
        node, bus = start_qemu(params, lut, Path(tempfile.mkdtemp(dir=workdir)), 10.0, "gdb", direct_ram=direct)
        try:
            if direct and bus.ram is None:
                raise SystemExit(f"the guest's RAM is not reachable here: {bus.ram_why}")
            start = copy.deepcopy((bus.mailbox, bus.slcan._buffer, bus.gdb._buffer))  # noqa: SLF001
            recorder = Recorder(bus.gdb.sock)
            bus.gdb.sock = recorder
            ram = bus.ram = RamRecorder(bus.ram) if bus.ram is not None else None
            recorded = run_loop(fw, PlantLink(bus, tick_s, 1.0, None), settings, tick_s)
        finally:
            bus.gdb.sock = recorder.sock
            node.stop()
            bus.shutdown()
        recordings[direct] = (bus, start, recorder, ram, recorded)
    paths = {"lean, RAM straight": (True, True), "lean, RAM through the gdbstub": (True, False),
             "general, RAM through the gdbstub": (False, False)}
    alone: dict[str, list[float]] = {name: [] for name in paths}
    floor = []
    pin = LockstepCpu("auto")  # on one CPU, as the drop was
    for _ in range(repeat):
        for name, (lean, direct) in paths.items():
            bus, start, recorder, ram, recorded = recordings[direct]
            # the bus as it stood after the attach, its socket the recording (built without connecting anything)
            gdb = GdbRemote.__new__(GdbRemote)
            gdb.timeout_s, gdb.stats, gdb._recv_timeout_s, gdb._can_fill = 1.0, GdbStats(), -1.0, True  # noqa: SLF001
            mailbox, slcan_buffer, gdb._buffer = copy.deepcopy(start)  # noqa: SLF001
            gdb.sock = Replayer(recorder.batches)
            replay = copy.copy(bus)
            replay.gdb, replay.mailbox, replay._pending, replay._replies = gdb, mailbox, bytearray(), []  # noqa: SLF001
            replay.lean = lean
            replay.ram = RamReplayer(ram.ops) if ram is not None else None
            replay._made_once()  # noqa: SLF001
            replay.slcan = copy.copy(bus.slcan)
            replay.slcan._buffer, replay.slcan._frames = slcan_buffer, type(bus.slcan._frames)()  # noqa: SLF001
            started = time.process_time()
            trace = run_loop(fw, PlantLink(replay, tick_s, 1.0, None, lean=lean), settings, tick_s)
            alone[name].append(1e6 * (time.process_time() - started) / len(trace.tick_t_s))
            if any(not (trace.ticks[k] == recorded.ticks[k]).all() for k in recorded.ticks):
                raise SystemExit("the replayed drop's ticks differ from the recorded drop's")
            if gdb.sock.i != len(recorder.batches) or (ram is not None and replay.ram.i != len(ram.ops)):
                raise SystemExit(f"the replay ({name}) made fewer writes than the recording")
        started = time.process_time()
        direct_loop = run_loop(fw, make_controller("c", params, lut), settings, tick_s)
        floor.append(1e6 * (time.process_time() - started) / len(direct_loop.tick_t_s))
    pin.release()
    return {"plant_cpu_us_per_tick_alone": alone["lean, RAM straight"],
            "plant_cpu_us_per_tick_alone_ram_through_gdbstub": alone["lean, RAM through the gdbstub"],
            "plant_cpu_us_per_tick_alone_general_path": alone["general, RAM through the gdbstub"],
            "run_loop_with_c_core_us_per_tick": floor,
            "cpu": pin.cpu, "load_average_1min": os.getloadavg()[0], "ticks": len(recordings[True][4].tick_t_s),
            "runs": repeat,
            "method": "one drop's gdbstub traffic (and RAM reads and writes) recorded, the plant's side replayed "
                      "against it (its writes equal to the recording byte for byte, its ticks to the recorded drop's)"}


def usart_intake(settings, workdir: Path) -> dict:
    """QEMU's USART model: bytes/s into the image (bench_lockstep's measure), and what that allows a tick."""
    from bench_lockstep import qemu_usart_bytes_per_s

    scenario = build("drop-tower", {"payload_mass": 340 * LB, "drop_height": 35 * INCH})
    _, params, lut = prepare(scenario, "ttc", settings)
    usart = qemu_usart_bytes_per_s(params, lut, workdir)
    frames_per_tick = 2.5  # SENSORS and SYNC every tick, SENSORS_AUX every other tick (VEHICLE rarely)
    for name, per_frame in (("slcan", SLCAN_LINE_BYTES), ("binary", BINARY_FRAME_BYTES)):
        per_tick = frames_per_tick * per_frame
        usart[f"{name}_bytes_per_tick"] = per_tick
        usart[f"{name}_intake_limit_ticks_per_s"] = 1e6 / (per_tick * usart["us_per_byte"])
    return usart


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="no campaign, no QEMU options, no slcan drop")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each drop, the best kept (default 3)")
    parser.add_argument("--image-b", type=Path, default=None,
                        help="another build of the image (e.g. the committed main.c's) run pinned beside the default")
    args = parser.parse_args()
    settings = load_step_settings()
    workdir = Path(tempfile.mkdtemp(prefix="mrseat-bench-qemu-link-"))
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    if args.image_b is not None and not args.image_b.is_file():
        parser.error(f"--image-b {args.image_b}: no such file (an ELF of the image, e.g. made with make -C firmware "
                     "stm32f405 BUILD=DIR)")
    results = {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "machine": machine(),
               "load_average_before": os.getloadavg(), "control_rate_hz": 2000.0, "drops": []}
    print(f"load average {results['load_average_before'][0]:.2f} (1 min) on {os.cpu_count()} cores")
    # (label, link, QEMU option, --qemu-cpu, placement, lean tick, RAM straight, image)
    cases = [("pinned (auto)", "gdb", "", "auto", None, True, True, None),
             ("pinned (auto), RAM through the gdbstub", "gdb", "", "auto", None, True, False, None),
             ("unpinned (none)", "gdb", "", "none", None, True, True, None),
             ("pinned (auto), general path (lean=False)", "gdb", "", "auto", None, False, True, None)]
    if args.image_b is not None:
        cases += [(f"pinned (auto), image {args.image_b}", "gdb", "", "auto", None, True, True, args.image_b)]
    if not args.quick:
        cases += [(name, "gdb", "", "none", placement, True, True, None) for name, placement in PLACEMENTS.items()]
        cases += [("pinned (auto)", "gdb", o, "auto", None, True, True, None) for o in OPTIONS if o]
        cases += [("pinned (auto)", "slcan", "", "auto", None, True, True, None),
                  ("unpinned (none)", "slcan", "", "none", None, True, True, None)]
    print("one drop, 340 lb from 35 in, TTC, to the end of the stroke (the cases' runs interleaved):")
    runs: list[list[dict]] = [[] for _ in cases]
    for _ in range(args.repeat):
        for i, (_, link, option, cpu, placement, lean, direct, image) in enumerate(cases):
            runs[i].append(one_drop(link, OPTIONS[option], settings, workdir, cpu, placement, lean, direct, image))
    for (label, link, option, *_), case_runs in zip(cases, runs, strict=True):
        r = best_of(case_runs)
        r["case"] = label
        results["drops"].append(r)
        extra = (f"  {r['packets_per_tick']:.1f} packets, {r['continue_stop_cycles_per_tick']:.2f} continue/stop a "
                 f"tick" if link == "gdb" else "")
        print(f"  {link:5s} {option or '(default)':20s} {label:48s} {r['ticks']:5d} ticks {r['ticks_per_s']:6.0f} "
              f"ticks/s {r['real_time_factor']:5.2f}x  QEMU {r['qemu_cpu_us_per_tick']:4.0f} us CPU/tick, plant "
              f"{r['plant_cpu_us_per_tick']:4.0f} us CPU/tick{extra} (best of {r['repeat']}: "
              f"{min(x['real_time_factor'] for x in r['runs']):.2f}-{r['real_time_factor']:.2f}x)")
    results["gdb_pieces"] = pieces = gdb_pieces(settings, workdir)
    print(f"gdb link pieces: an m round trip {pieces['m_round_trip_us']:.0f} us; a round of the loop with one "
          f"ignored line {pieces['round_us']:.0f} us (QEMU {pieces['round_qemu_cpu_us']:.0f} us CPU)")
    results["plant_side_alone"] = alone = plant_side_alone(settings, workdir, max(3, args.repeat))
    print(f"the plant's side alone (gdb link replayed, no QEMU, no system call): "
          f"{min(alone['plant_cpu_us_per_tick_alone']):.0f} us CPU a tick (best of {alone['runs']}; the RAM through "
          f"the gdbstub {min(alone['plant_cpu_us_per_tick_alone_ram_through_gdbstub']):.0f} us, the general path "
          f"{min(alone['plant_cpu_us_per_tick_alone_general_path']):.0f} us); run_loop with the C "
          f"core called directly {min(alone['run_loop_with_c_core_us_per_tick']):.0f} us")
    results["usart"] = usart = usart_intake(settings, workdir)
    print(f"QEMU's USART takes {usart['bytes_per_s']:.0f} bytes/s ({usart['us_per_byte']:.1f} us a byte): SLCAN "
          f"{usart['slcan_bytes_per_tick']:.0f} bytes a tick allow at most {usart['slcan_intake_limit_ticks_per_s']:.0f}"
          f" ticks/s, a binary framing ({usart['binary_bytes_per_tick']:.0f} bytes) "
          f"{usart['binary_intake_limit_ticks_per_s']:.0f} ticks/s; real time at 2 kHz needs 2000")
    if not args.quick:
        for impl, link, cpu, workers in (("qemu", "gdb", "auto", 1), ("qemu", "gdb", "none", 1),
                                         ("qemu", "gdb", "auto", 2), ("c", None, None, 1)):
            started = time.perf_counter()
            load_before = os.getloadavg()[0]
            out = run_campaign(ROOT / "config" / "scenarios" / "drop_tower.toml", impl, "virtual",
                               workdir / f"campaign-{impl}-{cpu}-{workers}", workers=workers, progress=False,
                               qemu_link=link, qemu_cpu=cpu)
            runs = out["runs"]
            rtf = sorted(r["real_time_factor"] for r in runs)
            entry = {"impl": impl, "qemu_link": link, "qemu_cpu": cpu, "workers": workers,
                     "load_average_1min_before": load_before, "load_average_1min_after": os.getloadavg()[0],
                     "cpus_used": sorted({c for r in runs if (c := r.get("qemu_link", {}).get("lockstep_cpu", {})
                                                              .get("cpu")) is not None}) if impl == "qemu" else None,
                     "runs": len(runs), "wall_s": time.perf_counter() - started,
                     "real_time_factor_min": rtf[0], "real_time_factor_median": rtf[len(rtf) // 2],
                     "real_time_factor_max": rtf[-1], "checks_passed": out["campaign"]["checks_passed"],
                     "errors": out["campaign"]["errors"],
                     "qemu_cpu_s": sum(r["qemu_link"]["qemu_cpu_s"] or 0.0 for r in runs) if impl == "qemu" else None}
            results.setdefault("campaign", []).append(entry)
            print(f"drop_tower.toml --impl {impl}{' --qemu-link ' + link + ' --qemu-cpu ' + cpu if link else ''}"
                  f" --workers {workers}: {len(runs)} runs in "
                  f"{entry['wall_s']:.1f} s, real-time factor {rtf[0]:.2f}-{rtf[-1]:.2f}x (median "
                  f"{entry['real_time_factor_median']:.2f}x), checks {'passed' if entry['checks_passed'] else 'FAILED'}")
    results["load_average_after"] = os.getloadavg()
    results["note"] = ("a shared 2-core machine (other engineers' builds and tests ran meanwhile): figures vary by "
                       "about +-30 % between runs; CPU times per tick are the steadier measure")
    print(f"load average {results['load_average_after'][0]:.2f} (1 min) after")
    path = ROOT / "bench" / "results" / "qemu_link.json"
    path.write_text(json.dumps(results, indent=2, default=str))
    print(f"written {path}")


if __name__ == "__main__":
    main()
