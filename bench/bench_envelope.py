"""Issue 16's envelope figures: drops per minute of `mrseat envelope run` on 1 and 2 local workers (a Dask
LocalCluster for 2), their ratio (the scaling across a 2-worker local cluster), the digests (equal by design).

    .venv/bin/python bench/bench_envelope.py [--envelope FILE] [--samples N] [--impl c|python|native]
                                             [--workers N [N ...]] [--repeat R]

drops_per_min is wall time (what a user waits for); for 1 worker (in-process) the run's CPU time is recorded too
(cpu_s, drops_per_cpu_min: less disturbed by the other processes of a loaded machine). With --repeat R each
worker count runs R times and the fastest (by CPU time for 1 worker, wall time otherwise) is kept.
Prints the table and writes bench/results/envelope.json with the machine. Not a test: it asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

from mrseat.envelope.run import run
from mrseat.envelope.spec import load_envelope

from machine import machine  # bench/machine.py

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--envelope", default=str(REPO / "config/envelopes/drop_tower_tolerances.toml"))
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--impl", default="c", choices=("c", "python", "native"))
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts (default 1 2)")
    parser.add_argument("--repeat", type=int, default=1, help="runs per worker count, the fastest kept")
    args = parser.parse_args()
    env = load_envelope(args.envelope).with_samples(args.samples)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for workers in args.workers:
            kept = None
            for attempt in range(args.repeat):
                c0 = time.process_time()
                summary = run(env, Path(tmp) / f"w{workers}-{attempt}", args.impl, workers, report=False,
                              progress=False)
                cpu_s = time.process_time() - c0 if workers == 1 else None  # in-process: this process's work
                rank = cpu_s if cpu_s is not None else summary["wall_s"]
                if kept is None or rank < kept[0]:
                    kept = (rank, cpu_s, summary)
            _, cpu_s, summary = kept
            rows.append({"workers": workers, "drops": summary["drops"], "failed": summary["failed"],
                         "wall_s": summary["wall_s"], "drops_per_min": summary["drops_per_min"],
                         "cpu_s": cpu_s, "drops_per_cpu_min": summary["drops"] / cpu_s * 60.0 if cpu_s else None,
                         "digest": summary["digest"]})
            cpu = f", {rows[-1]['drops_per_cpu_min']:.1f} drops/CPU-min" if cpu_s else ""
            print(f"{workers} worker(s): {summary['drops']} drops in {summary['wall_s']:.1f} s, "
                  f"{summary['drops_per_min']:.1f} drops/min{cpu}, digest {summary['digest'][:16]}")
    by_workers = {r["workers"]: r for r in rows}
    scaling = (by_workers[2]["drops_per_min"] / by_workers[1]["drops_per_min"]
               if 1 in by_workers and 2 in by_workers else None)
    if scaling is not None:
        print(f"scaling 1 -> 2 workers: x{scaling:.2f}; digests equal: "
              f"{by_workers[1]['digest'] == by_workers[2]['digest']}")
    out = REPO / "bench" / "results" / "envelope.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"envelope": args.envelope, "impl": args.impl, "rows": rows, "scaling_2_over_1": scaling,
                               "machine": machine(), "when": datetime.now(timezone.utc).isoformat()}, indent=2)
                   + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
