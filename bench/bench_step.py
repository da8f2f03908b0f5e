"""Instructions per mrs_step on the host, counted by valgrind's callgrind.

    .venv/bin/python bench/bench_step.py [--ticks N]

bench/step_driver.c (compiled with the host library's flags, `make -s -C firmware print-HOST_CFLAGS`,
linked statically with firmware/core and firmware/gen) runs N ticks (default 1200) of a synthetic drop
(rest, 0.3 s free fall, 12 g stroke, rest) for each scheme, and once more for TTC with the load cell
failing mid-stroke (FAULT). Under `valgrind --tool=callgrind --toggle-collect=mrs_step
--dump-after=mrs_step` every call of mrs_step is one dump, so each tick's instruction count (Ir,
everything executed inside mrs_step and its callees) is known. Prints min / median / max per case and
per mode, and writes bench/results/step.json with the machine. The goal is <= 1500 instructions per step.
A measurement, not a test: no assertions.
"""
from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
from datetime import datetime, timezone
from pathlib import Path

from machine import machine  # bench/machine.py

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
DRIVER = Path(__file__).resolve().parent / "step_driver.c"
RESULTS = Path(__file__).resolve().parent / "results" / "step.json"
GOAL_INSTRUCTIONS = 1500
MODES = {0: "BOOT", 1: "ARMED", 2: "STROKING", 3: "SETTLED", 4: "FAULT"}
# (name, scheme, fault tick or None)
CASES = [("passive", 0, None), ("fixed", 1, None), ("cslc", 2, None), ("oc", 3, None), ("ttc", 4, None),
         ("ttc_closed", 5, None), ("ttc_load_fault", 4, 690)]


def _version(cmd: list[str]) -> str:
    return subprocess.run(cmd, capture_output=True, text=True, check=False).stdout.splitlines()[0].strip()


def build_driver(out_dir: Path) -> tuple[Path, str]:
    flags = subprocess.run(["make", "-s", "-C", str(FIRMWARE), "print-HOST_CFLAGS"], capture_output=True,
                           text=True, check=True).stdout.strip()
    exe = out_dir / "step_driver"
    sources = [str(DRIVER), *map(str, sorted((FIRMWARE / "core").glob("*.c"))),
               *map(str, sorted((FIRMWARE / "gen").glob("*.c")))]
    subprocess.run(["gcc", *flags.split(), "-o", str(exe), *sources, "-lm"], check=True)
    return exe, flags


def _dump_instructions(path: Path) -> int:
    for line in path.read_text().splitlines():
        if line.startswith("totals:") or line.startswith("summary:"):
            return int(line.split()[1])
    raise RuntimeError(f"{path}: no totals line")


def measure(exe: Path, scheme: int, ticks: int, fault_tick: int | None, work: Path) -> list[tuple[int, int]]:
    """(mode after the tick, instructions of that mrs_step call) for every tick."""
    out_base = work / f"cg.{scheme}.{fault_tick}"
    args = [str(exe), str(scheme), str(ticks)] + ([str(fault_tick)] if fault_tick is not None else [])
    proc = subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=mrs_step", "--dump-after=mrs_step",
                           f"--callgrind-out-file={out_base}", *args], capture_output=True, text=True, check=True)
    modes = [int(line.split()[1]) for line in proc.stdout.splitlines()]
    parts = {}
    for path in work.glob(out_base.name + ".*"):
        suffix = path.name[len(out_base.name) + 1:]
        if suffix.isdigit():
            parts[int(suffix)] = _dump_instructions(path)
    counts = [parts[k] for k in range(1, ticks + 1)]
    if len(modes) != ticks:
        raise RuntimeError(f"driver printed {len(modes)} modes for {ticks} ticks")
    return list(zip(modes, counts, strict=True))


def stats(values: list[int]) -> dict:
    return {"min": min(values), "median": statistics.median(values), "max": max(values),
            "mean": round(statistics.fmean(values), 1), "ticks": len(values)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=1200)
    args = parser.parse_args(argv)
    for tool, package in (("valgrind", "valgrind"), ("gcc", "gcc"), ("make", "make")):
        if shutil.which(tool) is None:
            print(f"bench_step: {tool} not found (apt-get install {package})", file=sys.stderr)
            return 2
    with tempfile.TemporaryDirectory(prefix="mrseat-bench-step-") as tmp:
        work = Path(tmp)
        exe, flags = build_driver(work)
        cases = {}
        everything: list[int] = []
        print(f"instructions per mrs_step (callgrind Ir), {args.ticks} ticks per case; goal <= {GOAL_INSTRUCTIONS}")
        print(f"{'case':16s} {'min':>6s} {'median':>7s} {'max':>6s}   by mode (median / max)")
        for name, scheme, fault_tick in CASES:
            rows = measure(exe, scheme, args.ticks, fault_tick, work)
            counts = [c for _, c in rows]
            everything += counts
            by_mode = {}
            for mode in sorted({m for m, _ in rows}):
                by_mode[MODES.get(mode, str(mode))] = stats([c for m, c in rows if m == mode])
            cases[name] = {"scheme": scheme, "fault_tick": fault_tick, **stats(counts), "by_mode": by_mode}
            modes_text = "  ".join(f"{m} {s['median']:g}/{s['max']}" for m, s in by_mode.items())
            print(f"{name:16s} {min(counts):6d} {statistics.median(counts):7g} {max(counts):6d}   {modes_text}")
    overall = stats(everything)
    print(f"{'all':16s} {overall['min']:6d} {overall['median']:7g} {overall['max']:6d}   "
          f"({'within' if overall['max'] <= GOAL_INSTRUCTIONS else 'OVER'} the {GOAL_INSTRUCTIONS} goal)")
    record = {
        "benchmark": "instructions per mrs_step (valgrind callgrind, --toggle-collect=mrs_step, one dump per call)",
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "goal_max_instructions": GOAL_INSTRUCTIONS,
        "within_goal": overall["max"] <= GOAL_INSTRUCTIONS,
        "overall": overall,
        "cases": cases,
        "build": {"compiler": _version(["gcc", "--version"]), "flags": flags, "valgrind": _version(["valgrind", "--version"])},
        "machine": machine(),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
