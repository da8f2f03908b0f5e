"""Occupant identification of one 150 ms test (10 kHz, 1501 samples) on 2 workers: the wall time of
`mrseat identify occupant`'s search (differential evolution at the CLI defaults, maxiter 60 x popsize 8, then
the L-BFGS-B polish) on the synthetic 1%-noise test of identify/synthetic.py, and its Table 3.4 errors. Goal:
under 10 minutes on 2 cores. Writes bench/results/identify.json with the machine. Not a test (no timed
assertions): run `.venv/bin/python bench/bench_identify.py [--workers N] [--maxiter N] [--popsize N]`.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mrseat.identify import occupant as oc, synthetic  # noqa: E402
from mrseat.physics.occupant import load_occupant  # noqa: E402

from machine import machine  # noqa: E402  bench/machine.py

RESULTS = Path(__file__).resolve().parent / "results" / "identify.json"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--maxiter", type=int, default=60)
    parser.add_argument("--popsize", type=int, default=8)
    parser.add_argument("--polish", type=int, default=2000)
    args = parser.parse_args()
    start = load_occupant("50th-male")
    truth = synthetic.perturbed(start)
    noisy, clean = synthetic.occupant_record(truth, duration_s=0.15, step_s=1e-4, noise=0.01, seed=1)
    problem = oc.problem_for(noisy, start)
    t0 = time.perf_counter()
    one = [problem(problem.vector(start)) for _ in range(20)]
    per_eval_s = (time.perf_counter() - t0) / len(one)
    t0 = time.perf_counter()
    fit = oc.fit(problem, seed=1, workers=args.workers, maxiter=args.maxiter, popsize=args.popsize,
                 polish_evaluations=args.polish)
    wall_s = time.perf_counter() - t0
    against_truth = oc.problem_for(clean, start)
    record = {
        "case": "150 ms, 1501 samples, 34 unknowns, synthetic 1% noise",
        "workers": args.workers, "maxiter": args.maxiter, "popsize": args.popsize, "polish": args.polish,
        "evaluations": fit.evaluations, "generations": fit.generations, "wall_s": wall_s,
        "per_evaluation_ms": per_eval_s * 1e3, "objective": fit.objective,
        "error_vs_noisy_data": oc.table(problem, fit.responses),
        "error_vs_noise_free_truth": oc.table(against_truth, fit.responses),
        "stock_vs_noisy_data": oc.stock_tables(problem),
        "machine": machine(),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(record, indent=2) + "\n")
    print(f"identify occupant: {wall_s:.1f} s wall on {args.workers} workers, {fit.evaluations} evaluations "
          f"({per_eval_s * 1e3:.2f} ms each serially), objective {fit.objective:.4g}")
    print(f"{'model':14s}" + "".join(f"{k:>10s}" for k in oc.CHANNELS))
    rows = [("identified", record["error_vs_noisy_data"]), *record["stock_vs_noisy_data"].items()]
    for name, row in rows:
        print(f"{name:14s}" + "".join(f"{row[k]:10.4f}" for k in oc.CHANNELS))
    print(f"written {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
