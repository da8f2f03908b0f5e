"""Design-study speed: the full epsilon-constraint front (3 coil counts x 25 eps, 25 SLSQP starts each).

    .venv/bin/python bench/bench_design.py [--workers W] [--current-limit A]

Times `pareto_front` with 1 worker (in process) and with W workers (default 2, the Dask LocalCluster of
mrseat.batch, cluster start-up included), checks that both give the same front, and writes
bench/results/design.json with the machine. Goal: well under a minute on 2 cores. Timings only: no assertions.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from mrseat.design.model import load_basis
from mrseat.design.pareto import EPS_DEFAULT_N, eps_grid, pareto_front

from machine import machine  # bench/machine.py

RESULTS = Path(__file__).resolve().parent / "results" / "design.json"
GOAL_S = 60.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--current-limit", type=float, default=None)
    args = parser.parse_args(argv)
    basis = load_basis()
    eps = eps_grid(*EPS_DEFAULT_N)
    runs = {}
    fronts = {}
    for workers in sorted({1, args.workers}):
        start = time.perf_counter()
        fronts[workers] = pareto_front(basis, (3, 4, 5), eps, current_limit_A=args.current_limit, workers=workers)
        runs[workers] = time.perf_counter() - start
    points = sum(len(v) for v in fronts[1].values())
    # in-process and worker processes agree to rounding (numpy's SIMD loops may round a last bit differently)
    same = max(abs(a["F_MR_N"] - b["F_MR_N"]) / a["F_MR_N"] for n in fronts[1]
               for a, b in zip(fronts[1][n], fronts[args.workers][n], strict=True))
    evaluations = sum(p["evaluations"] for v in fronts[1].values() for p in v)
    record = {"when": datetime.now(timezone.utc).isoformat(), "machine": machine(), "points": points,
              "starts_per_point": 25, "current_limit_A": args.current_limit,
              "wall_s": {str(w): t for w, t in runs.items()}, "goal_s": GOAL_S,
              "vectorised_bpm_calls": evaluations, "max_relative_F_MR_difference_between_worker_counts": same}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(record, indent=2) + "\n")
    for w, t in runs.items():
        print(f"{points} designs ({len(eps)} eps x 3 coil counts, 25 starts) with {w} worker(s): {t:.1f} s "
              f"(goal < {GOAL_S:.0f} s)")
    print(f"{evaluations} vectorised BPM calls; largest relative F_MR difference between worker counts: {same:.1e}; wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
