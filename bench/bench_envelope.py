"""Issue 16's envelope figures: drops per minute of `mrseat envelope run` on 1 and 2 local workers (a Dask
LocalCluster for 2), their ratio (the scaling across a 2-worker local cluster), the digests (equal by design).

    .venv/bin/python bench/bench_envelope.py [--envelope FILE] [--samples N] [--impl c|python|native]

Prints the table and writes bench/results/envelope.json with the machine. Not a test: it asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import tempfile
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
    args = parser.parse_args()
    env = load_envelope(args.envelope).with_samples(args.samples)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            summary = run(env, Path(tmp) / f"w{workers}", args.impl, workers, report=False, progress=False)
            rows.append({"workers": workers, "drops": summary["drops"], "failed": summary["failed"],
                         "wall_s": summary["wall_s"], "drops_per_min": summary["drops_per_min"],
                         "digest": summary["digest"]})
            print(f"{workers} worker(s): {summary['drops']} drops in {summary['wall_s']:.1f} s, "
                  f"{summary['drops_per_min']:.1f} drops/min, digest {summary['digest'][:16]}")
    scaling = rows[1]["drops_per_min"] / rows[0]["drops_per_min"]
    print(f"scaling 1 -> 2 workers: x{scaling:.2f}; digests equal: {rows[0]['digest'] == rows[1]['digest']}")
    out = REPO / "bench" / "results" / "envelope.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"envelope": args.envelope, "impl": args.impl, "rows": rows, "scaling_2_over_1": scaling,
                               "machine": machine(), "when": datetime.now(timezone.utc).isoformat()}, indent=2)
                   + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
