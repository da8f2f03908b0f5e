"""`mrseat envelope run`: firmware-in-the-loop drops over an envelope file on the one executor (Dask), and
`mrseat tune robust`: NSGA-II over firmware parameters, each candidate scored by an envelope run."""
from __future__ import annotations

import argparse
from pathlib import Path

from .common import PLOT_SUFFIXES, config_dir, emit_json, input_file, number, output_dir, output_file

IMPL_CHOICES = ("c", "python", "native")
# c, not native: an envelope drop's time is its Python set-up (config tree, occupant scaling, equilibrium, metrics),
# so native gains little (16 4-DOF drops: 499 against 440 drops/min, same digest), and it cannot take the sensor-bias
# injector of a tolerance envelope; --impl native is there for envelopes without bias
DEFAULT_IMPL = "c"


def _executor_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=number(1, 64, integer=True), default=1, metavar="N",
                   help="local worker processes, [1, 64] (a Dask LocalCluster for N > 1; default 1: in-process)")
    p.add_argument("--scheduler", metavar="ADDR", help="run on an existing Dask cluster (tcp://HOST:PORT)")
    p.add_argument("--impl", choices=IMPL_CHOICES, default=DEFAULT_IMPL,
                   help=f"the firmware loop's implementation (default {DEFAULT_IMPL})")
    p.add_argument("--config", metavar="DIR", type=config_dir, help="config directory (default: config/)")


def register(verbs) -> None:
    verbs.group("envelope", help="the crash envelope: firmware-in-the-loop drops over populations and tolerances")
    r = verbs.add_to("envelope", "run", cmd_run, help="run every drop of an envelope file (config/envelopes/)",
                     epilog="Exit status: 0 done (failed drops are counted, not fatal); 2 bad input, envelope "
                            "file or scheduler address; 3 no cluster at the scheduler address; 1 an environment "
                            "failure (a part that cannot be built).")
    r.add_argument("file", metavar="FILE", help="an envelope file (config/envelopes/*.toml)")
    r.add_argument("--out", required=True, metavar="DIR", help="where results.json, drops.csv, report.md go")
    r.add_argument("--samples", type=number(1, 10_000_000, integer=True), metavar="N",
                   help="override the file's sample count, [1, 1e7] (not for sampling grid)")
    r.add_argument("--seed", type=number(0, 2 ** 63 - 1, integer=True), metavar="S",
                   help="override the file's seed, [0, 2^63 - 1]")
    r.add_argument("--chunk", type=number(1, 100_000, integer=True), metavar="N",
                   help="drops per task (default: a few tasks per worker); results do not depend on it")
    _executor_flags(r)
    r.add_argument("--json", action="store_true", help="print results.json")
    t = verbs.add_to("tune", "robust", cmd_robust,
                     help="NSGA-II over FF_G1, FF_G2, CUR_KP, CUR_KI, IMP_ACCEL_MS2 scored on an envelope",
                     epilog="Objectives (all over the envelope's drops): worst lumbar load, worst pelvis g, "
                            "P(end-stop impact), mean stroke margin (see docs/ENVELOPE.md).")
    t.add_argument("--envelope", required=True, metavar="FILE", help="an envelope file (config/envelopes/*.toml)")
    t.add_argument("--samples", type=number(1, 100_000, integer=True), metavar="N",
                   help="drops per candidate, [1, 1e5] (default: the file's count, at most 16)")
    t.add_argument("--generations", type=number(1, 1000, integer=True), default=4, metavar="G",
                   help="NSGA-II generations, [1, 1000] (default 4)")
    t.add_argument("--population", type=number(2, 1000, integer=True), default=8, metavar="P",
                   help="NSGA-II population, [2, 1000] (default 8)")
    t.add_argument("--seed", type=number(0, 2 ** 31 - 1, integer=True), default=1, metavar="S",
                   help="NSGA-II seed, [0, 2^31 - 1]")
    t.add_argument("--plot", metavar="FILE", help=f"write the Pareto plot ({', '.join(PLOT_SUFFIXES)})")
    t.add_argument("--write", action="store_true",
                   help="write the chosen point into params.toml's defaults (of --config DIR, else config/)")
    _executor_flags(t)
    t.add_argument("--json", action="store_true")


def _envelope(path: str, samples: int | None, seed: int | None, config: Path | None):
    from dataclasses import replace

    from ..envelope.spec import check_samples, load_envelope

    env = check_samples(load_envelope(input_file("FILE", path), config), samples)
    return replace(env, seed=seed) if seed is not None else env


def cmd_run(args: argparse.Namespace) -> int:
    from ..envelope.run import run

    out = output_dir("--out", args.out)
    assert out is not None
    impl = args.impl
    env = _envelope(args.file, args.samples, args.seed, args.config)
    summary = run(env, out, impl, args.workers, args.scheduler, args.config, args.chunk)
    if args.json:
        emit_json(summary)
    else:
        p2, p4 = summary["p_ais2"], summary["p_ais4"]
        fmt = lambda d: ", ".join(f"{k} {'n/a' if v is None else f'{v:.3f}'}" for k, v in d.items())  # noqa: E731
        print(f"{summary['drops']} drops ({summary['failed']} failed) on {summary['workers']} workers, "
              f"{summary['drops_per_min']:.1f} drops/min\nP(AIS>=2): {fmt(p2)}\nP(AIS>=4): {fmt(p4)}\n"
              f"P(end stop) {summary['p_end_stop']}\ndigest {summary['digest']}\nwritten: {out}/results.json, "
              f"drops.csv, report.md")
    return 0


def cmd_robust(args: argparse.Namespace) -> int:
    from ..envelope.robust import tune

    plot = output_file("--plot", args.plot, PLOT_SUFFIXES)
    impl = args.impl
    env = _envelope(args.envelope, None, None, args.config)
    result = tune(env, args.samples, args.generations, args.population, args.seed, impl, args.workers,
                  args.scheduler, args.config, plot, args.write)
    if args.write and result.get("diff"):
        import sys

        print(result["diff"], file=sys.stderr if args.json else sys.stdout)
    if args.json:
        emit_json(result)
    else:
        c = result["chosen"]
        print(f"{len(result['pareto'])} Pareto points of {result['evaluated']} candidates; chosen "
              f"({result['rule']}): {c['params']} -> {c['objectives']}; baseline {result['baseline']['objectives']}")
    return 0
