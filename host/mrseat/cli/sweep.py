"""`mrseat sweep`: a grid of sink-rate drops (impact speed x body mass) in one batched call (physics/sweep.py).

Each drop scales the compliant occupant to its body mass (SPEC §2.4) and holds one constant yield force: the
same force for every drop (--yield N) or the rigid closed form that would stop each drop in target-fraction of
the usable stroke (--yield closed-form, the default). Prints a summary, or with --json the inputs, the timing,
each metric's range and the metrics of every drop (columns, in grid order: v0 outer, mass inner); --csv writes
one row per drop; --plot maps stroke fraction, pelvis, lumbar and DRI over the grid.
"""
from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np

from ..physics.absorber import ABSORBER_MODELS, device_names
from ..physics.occupant import load_occupant, occupant_names, scaled
from ..units import INCH
from .common import PLOT_SUFFIXES, config_dir, json_text, output_file
from .errors import UsageError

MAX_DROPS = 1_000_000
V0_RANGE_M_S = (0.0, 30.0)  # open below
MASS_RANGE_KG = (10.0, 300.0)  # the body masses an occupant file may be scaled to (occupant.py: scale_from)


class SweepUsageError(UsageError):
    """Bad sweep input: the message names the flag and its allowed range."""


def grid_values(flag: str, text: str, low: float, high: float) -> np.ndarray:
    """LO:HI:N (N >= 2 evenly spaced values, both ends included) or a comma list; every value in (low, high]."""
    usage = f"{flag} {text!r}: expected LO:HI:N (N >= 2) or a comma-separated list"
    try:
        if ":" in text:
            lo, hi, n = text.split(":")
            ends, count = (float(lo), float(hi)), int(n)
        else:
            values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise SweepUsageError(usage) from None
    if ":" in text:
        if count < 2:
            raise SweepUsageError(usage)
        if count > MAX_DROPS:
            raise SweepUsageError(f"{flag} {text!r}: {count} values, at most {MAX_DROPS} drops in a sweep")
        values = np.linspace(*ends, count)
    if not np.all(np.isfinite(values)) or np.any(values <= low) or np.any(values > high):
        raise SweepUsageError(f"{flag} {text!r}: every value must lie in ({low:g}, {high:g}]")
    return values


def register(verbs) -> None:
    p = verbs.add("sweep", cmd_sweep, help="a grid of sink-rate drops (v0 x body mass) in one batched call")
    p.add_argument("--v0", default="5:10:6", metavar="LO:HI:N|A,B,..",
                   help=f"impact speeds, m/s, in ({V0_RANGE_M_S[0]:g}, {V0_RANGE_M_S[1]:g}] (default 5:10:6)")
    p.add_argument("--mass", default="54:101:5", metavar="LO:HI:N|A,B,..",
                   help="whole-body masses the occupant is scaled to, kg, in "
                        f"({MASS_RANGE_KG[0]:g}, {MASS_RANGE_KG[1]:g}] (default 54:101:5: 5th female .. 95th male)")
    p.add_argument("--yield", dest="yield_N", default="closed-form", metavar="N|closed-form",
                   help="constant yield force F_MR of every drop, N >= 0, or closed-form: each drop's rigid closed "
                        "form on --target-fraction of the stroke (default)")
    p.add_argument("--target-fraction", type=float, default=None, metavar="F",
                   help="with --yield closed-form: the stroke fraction to design for, (0, 1] (default 0.9)")
    p.add_argument("--occupant", default="50th-male", metavar="NAME",
                   help="the compliant occupant scaled to each mass: only occupants of proposed or linear links "
                        "scale (of those shipped: 50th-male, 5th-female, 95th-male); others exit 2 (default 50th-male)")
    p.add_argument("--seat-mass", type=float, default=13.5, metavar="KG", help="seat pan mass, kg, (0, 100]")
    p.add_argument("--stroke", type=float, default=16 * INCH, metavar="M", help="usable stroke, m, (0, 2]")
    p.add_argument("--device", default="study", metavar="NAME",
                   help="a device file of config/absorbers/ (default study)")
    p.add_argument("--absorber-model", choices=ABSORBER_MODELS)
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--chunk", type=int, default=1000, help="drops whose energy terms are computed together")
    p.add_argument("--json", action="store_true", help="print inputs, timing, ranges and every drop as JSON")
    p.add_argument("--csv", metavar="FILE", help="write one row per drop")
    p.add_argument("--plot", metavar="FILE", help="write a PNG: stroke fraction, pelvis, lumbar and DRI over the grid")
    p.add_argument("--config", metavar="DIR", type=config_dir, help="config directory (default: config/)")


def _inputs(args) -> dict:
    v0 = grid_values("--v0", args.v0, *V0_RANGE_M_S)
    mass = grid_values("--mass", args.mass, *MASS_RANGE_KG)
    if v0.size * mass.size > MAX_DROPS:
        raise SweepUsageError(f"--v0 x --mass: {v0.size * mass.size} drops, at most {MAX_DROPS}")
    closed_form = args.yield_N == "closed-form"
    if closed_form:
        fraction = 0.9 if args.target_fraction is None else args.target_fraction
        if not (math.isfinite(fraction) and 0.0 < fraction <= 1.0):
            raise SweepUsageError(f"--target-fraction {fraction!r}: must lie in (0, 1]")
        force = None
    else:
        if args.target_fraction is not None:
            raise SweepUsageError("--target-fraction applies to --yield closed-form only")
        try:
            force = float(args.yield_N)
        except ValueError:
            raise SweepUsageError(f"--yield {args.yield_N!r}: expected a force in N (>= 0) or closed-form") from None
        if not (math.isfinite(force) and force >= 0.0):
            raise SweepUsageError(f"--yield {args.yield_N!r}: a yield force must be finite and >= 0 N")
        fraction = None
    for flag, value, high in (("--seat-mass", args.seat_mass, 100.0), ("--stroke", args.stroke, 2.0)):
        if not (math.isfinite(value) and 0.0 < value <= high):
            raise SweepUsageError(f"{flag} {value!r}: must lie in (0, {high:g}]")
    for flag, name, known in (("--occupant", args.occupant, occupant_names(args.config)),
                              ("--device", args.device, device_names(args.config))):
        if name not in known:
            raise SweepUsageError(f"{flag} {name!r}: not one of {list(known)}")
    try:  # the sweep scales the occupant to each mass: only laws with a scaling rule (SPEC §2.4) can be swept
        scaled(load_occupant(args.occupant, args.config), np.array([MASS_RANGE_KG[1] / 2]))
    except ValueError as exc:
        raise SweepUsageError(f"--occupant {args.occupant}: {exc}") from None
    if args.workers < 1 or args.chunk < 1:
        raise SweepUsageError(f"--workers and --chunk must be >= 1, got {args.workers}, {args.chunk}")
    return {"v0_m_s": v0, "body_mass_kg": mass, "yield": "closed-form" if closed_form else force,
            "target_fraction": fraction, "occupant": args.occupant, "seat_mass_kg": args.seat_mass,
            "stroke_m": args.stroke, "device": args.device, "absorber_model": args.absorber_model,
            "workers": args.workers, "chunk": args.chunk}


def run(args) -> dict:
    """The sweep's record (what --json prints); raises SweepUsageError on bad input."""
    from ..physics.sweep import METRICS, rigid_closed_form_yield_N, sink_rate_sweep

    inputs = _inputs(args)
    v0, mass = (grid.ravel() for grid in np.meshgrid(inputs["v0_m_s"], inputs["body_mass_kg"], indexing="ij"))
    common = {"occupant": args.occupant, "seat_mass_kg": args.seat_mass, "stroke_m": args.stroke,
              "device": args.device, "model": args.absorber_model, "config": args.config}
    try:
        if inputs["yield"] == "closed-form":
            force = rigid_closed_form_yield_N(mass, v0, target_fraction=inputs["target_fraction"], **common)
        else:
            force = np.full(v0.size, inputs["yield"])
        start = time.perf_counter()
        result = sink_rate_sweep(mass, v0, force, workers=args.workers, chunk=args.chunk, **common)
        wall = time.perf_counter() - start
    except ValueError as exc:  # e.g. an occupant the sweep cannot scale
        raise SweepUsageError(str(exc)) from None
    over = result["stroke_m"] > args.stroke
    return {
        "scenario": "sink-rate",
        "inputs": inputs,
        "drops": int(v0.size),
        "wall_s": wall,
        "drops_per_min": 60.0 * v0.size / wall,
        "all_settled": bool(np.all(result["settled"])),
        "over_stroke_drops": int(np.count_nonzero(over)),
        "ranges": {name: {"min": float(np.min(result[name])), "max": float(np.max(result[name]))}
                   for name in METRICS if name != "settled"},
        "per_drop": {name: result[name] for name in ("v0_m_s", "body_mass_kg", "yield_N", *METRICS)},
    }


def write_csv(path: str | Path, per_drop: dict[str, np.ndarray]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(per_drop)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for row in zip(*(per_drop[name] for name in names), strict=True):
            writer.writerow([str(bool(v)).lower() if isinstance(v, (bool, np.bool_)) else f"{v:.9g}" for v in row])
    return path


# (metric, scale, label, a level to outline): SPEC §5's thresholds, the usable stroke
_MAPS = (("stroke_m", None, "stroke / usable stroke", 1.0), ("pelvis_peak_g", 1.0, "pelvis peak (g)", 18.0),
         ("lumbar_peak_N", 1e-3, "lumbar peak (kN)", 3.8), ("dri", 1.0, "DRI", 18.0))


def plot_sweep(path: str | Path, record: dict) -> Path:
    """Four maps over the grid (v0 across, body mass up), each with its threshold outlined where the grid
    reaches it."""
    from matplotlib.figure import Figure  # no pyplot: no global state, no display needed

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    v0, mass = np.asarray(record["inputs"]["v0_m_s"]), np.asarray(record["inputs"]["body_mass_kg"])
    figure = Figure(figsize=(11, 8), layout="constrained")
    for ax, (name, scale, label, level) in zip(figure.subplots(2, 2).ravel(), _MAPS, strict=True):
        values = np.asarray(record["per_drop"][name], dtype=float).reshape(v0.size, mass.size).T
        values = values / record["inputs"]["stroke_m"] if scale is None else values * scale
        mesh = ax.pcolormesh(v0, mass, values, shading="nearest")
        figure.colorbar(mesh, ax=ax, label=label)
        if v0.size > 1 and mass.size > 1 and values.min() < level < values.max():
            ax.contour(v0, mass, values, levels=[level], colors="white", linewidths=1.5)
        ax.set(xlabel="impact speed v0 (m/s)", ylabel="body mass (kg)", title=f"{label}, {level:g} outlined")
    inputs = record["inputs"]
    force = "closed-form yield" if inputs["yield"] == "closed-form" else f"yield {inputs['yield']:.0f} N"
    figure.suptitle(f"sink-rate sweep: {record['drops']} drops, {inputs['occupant']} scaled, {force}")
    figure.savefig(path, dpi=110)
    return path


def summary(record: dict) -> str:
    r, inputs = record["ranges"], record["inputs"]
    if inputs["yield"] == "closed-form":
        force = f"closed form on {inputs['target_fraction']:.0%} of the stroke"
    else:
        force = f"{inputs['yield']:.0f} N"
    return "\n".join([
        f"{record['drops']} drops ({len(inputs['v0_m_s'])} speeds x {len(inputs['body_mass_kg'])} masses, "
        f"{inputs['occupant']} scaled, yield {force}) in {record['wall_s']:.1f} s "
        f"({record['drops_per_min']:.0f} drops/min)",
        f"stroke {r['stroke_m']['min'] / INCH:.2f}-{r['stroke_m']['max'] / INCH:.2f} in "
        f"(usable {inputs['stroke_m'] / INCH:.2f} in; {record['over_stroke_drops']} drops past it), "
        f"all settled: {'yes' if record['all_settled'] else 'no'}",
        f"pelvis {r['pelvis_peak_g']['min']:.1f}-{r['pelvis_peak_g']['max']:.1f} g, "
        f"lumbar {r['lumbar_peak_N']['min'] / 1e3:.2f}-{r['lumbar_peak_N']['max'] / 1e3:.2f} kN, "
        f"HIC15 {r['hic15']['min']:.0f}-{r['hic15']['max']:.0f}, DRI {r['dri']['min']:.1f}-{r['dri']['max']:.1f}",
    ])


def cmd_sweep(args) -> int:
    plot_path = output_file("--plot", args.plot, PLOT_SUFFIXES)
    csv_path = output_file("--csv", args.csv)
    record = run(args)
    text = json_text(record)  # checks every value is finite before anything is written
    if csv_path:
        write_csv(csv_path, record["per_drop"])
    if plot_path:
        plot_sweep(plot_path, record)
    print(text if args.json else summary(record))
    return 0


__all__ = ["register", "run", "summary", "write_csv", "plot_sweep", "SweepUsageError", "grid_values"]
