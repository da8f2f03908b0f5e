"""`mrseat design evaluate | pareto | codesign`: the MREA design study (SPEC §1.2; docs/DESIGN.md)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ..units import INCH
from .common import PLOT_SUFFIXES, emit_json, input_file, json_text, number, output_file
from .errors import UsageError

_LENGTH = number(0.0, 1.0, lo_open=True)
_MODELS = ("bpm", "bpm-modified")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rod", type=number(0.0, 0.2, lo_open=True), default=1.0 * INCH, metavar="M",
                   help="rod diameter D_r, m, (0, D_p) (default 1.0 in)")
    p.add_argument("--roughness", type=number(0.0, 1e-3), default=0.01e-3, metavar="M",
                   help="wall roughness, m, [0, 1e-3] (default 0.01 mm)")
    p.add_argument("--velocity", type=number(0.0, 30.0, lo_open=True), default=8.0, metavar="M_S",
                   help="piston speed of F_V, m/s, (0, 30] (default 8)")
    p.add_argument("--base-device", default="built", metavar="NAME",
                   help="the device whose fluid, steel field and carried-over parts are used (default built)")
    p.add_argument("--config", metavar="DIR", type=Path, help="config directory (default: config/)")


def _parallel(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=number(1, 64, integer=True), default=1, help="worker processes, [1, 64]")
    p.add_argument("--scheduler", metavar="ADDR", help="a Dask scheduler (tcp://HOST:PORT) instead of local workers")


def register(verbs) -> None:
    verbs.group("design", help="MREA design study: evaluate a geometry, the Pareto front, co-design")
    e = verbs.add_to("design", "evaluate", cmd_evaluate, help="every pressure-drop term, F_V, F_MR, current of one "
                                                               "geometry (plain and modified BPM)")
    e.add_argument("--coils", type=number(3, 5, integer=True), required=True, help="coil stages n, 3..5")
    for flag, what, rng in (("--active-length", "L_a", "[0.4, 1.2] in"), ("--coil-length", "L_c", "[0.4, 1.2] in"),
                            ("--gap", "d", "[0.1, 5] mm"), ("--coil-gap", "d_c", "[0.1, 5] mm, >= d"),
                            ("--bore", "D_in", "[2, 5] in")):
        e.add_argument(flag, type=_LENGTH, required=True, metavar="M", help=f"{what}, m, {rng}")
    e.add_argument("--turns", type=number(200, 400, integer=True), default=400, help="turns per coil N, 200..400")
    e.add_argument("--housing-length", type=_LENGTH, default=None, metavar="M",
                   help="inner housing length for the stroke left, m (default 18 in: the built device's 8 in piston "
                        "plus its 10 in stroke)")
    y = e.add_mutually_exclusive_group()
    y.add_argument("--yield-stress", type=number(0.0, 1e6, lo_open=True), metavar="PA",
                   help="design yield stress tau_MR, Pa (default 45 kPa)")
    y.add_argument("--current", type=number(0.0, 50.0), metavar="A", help="coil current instead: F_MR through the "
                                                                          "magnetic circuit and the fluid's tau(H)")
    _common(e)
    e.add_argument("--json", action="store_true")

    p = verbs.add_to("design", "pareto", cmd_pareto, help="epsilon-constraint front: max F_MR s.t. F_V(v) <= eps")
    p.add_argument("--coils", default="3,4,5", metavar="N[,N..]", help="coil counts of 3, 4, 5 (default 3,4,5); "
                                                                      "with --write-device the one count to write")
    p.add_argument("--eps-min", type=number(1.0, 1e6), default=12_000.0, metavar="N", help="default 12000")
    p.add_argument("--eps-max", type=number(1.0, 1e6), default=18_000.0, metavar="N", help="default 18000")
    p.add_argument("--eps-step", type=number(0.0, 1e6, lo_open=True), default=250.0, metavar="N", help="default 250")
    p.add_argument("--starts", type=number(1, 1000, integer=True), default=25, help="SLSQP starts per eps (default 25)")
    p.add_argument("--current-limit", type=number(0.0, 50.0, lo_open=True), metavar="A",
                   help="coil current limit of the magnetic circuit (default none, as published; 4.04 A reproduces "
                        "the published d = 3.5 mm)")
    p.add_argument("--model", choices=_MODELS, default="bpm", help="F_V of the plain (default) or modified BPM")
    p.add_argument("--yield-stress", type=number(0.0, 1e6, lo_open=True), default=45e3, metavar="PA",
                   help="design yield stress tau_MR, Pa (default 45 kPa)")
    _common(p)
    _parallel(p)
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", metavar="FILE", help=f"F_MR vs F_V and the design variables ({', '.join(PLOT_SUFFIXES)})")
    p.add_argument("--csv", metavar="FILE", help="one row per design")
    p.add_argument("--write-device", metavar="NAME", help="write config/absorbers/NAME.toml from the design at "
                                                         "--at-eps for --coils K")
    p.add_argument("--at-eps", type=number(1.0, 1e6), metavar="N", help="with --write-device: the eps of the design")
    p.add_argument("--overwrite", action="store_true", help="with --write-device: replace an existing file")

    c = verbs.add_to("design", "codesign", cmd_codesign, help="rank the designs of the front over the sink-rate "
                                                              "crash envelope (TTC-cc, CSLC)")
    c.add_argument("--front", metavar="FILE.json", help="the JSON of `mrseat design pareto --json` (default: solve "
                                                       "the default front)")
    c.add_argument("--envelope", metavar="MASSES/V0S", default=None,
                   help="body masses and impact speeds, 'KG,KG,../V,V,..' (default: 5th female, 50th male, 95th "
                        "male / 4,6,8,10,12 m/s)")
    c.add_argument("--every", type=number(1, 1000, integer=True), default=6,
                   help="take every K-th design of each front (default 6: eps 12, 13.5, .. 18 kN)")
    c.add_argument("--current-limit", type=number(0.0, 50.0, lo_open=True), metavar="A",
                   help="when solving the front here (no --front)")
    c.add_argument("--model", choices=_MODELS, default="bpm")
    _common(c)
    _parallel(c)
    c.add_argument("--json", action="store_true")
    c.add_argument("--plot", metavar="FILE", help=f"ranking plot ({', '.join(PLOT_SUFFIXES)})")


def _basis(args, yield_stress_Pa: float | None = None):
    from ..design.model import DesignInputError, load_basis

    try:
        return load_basis(args.base_device, args.config, yield_stress_Pa or 45e3, args.rod, args.roughness)
    except DesignInputError as exc:
        raise UsageError(str(exc)) from None


def cmd_evaluate(args: argparse.Namespace) -> int:
    from ..design.model import DEFAULT_HOUSING_LENGTH_M, DesignInputError, check_geometry, evaluate, geometry

    values = {"active_length_m": args.active_length, "coil_length_m": args.coil_length, "gap_m": args.gap,
              "coil_gap_m": args.coil_gap, "bore_m": args.bore}
    basis = _basis(args, args.yield_stress)
    try:
        check_geometry(args.coils, args.turns, values, args.rod)
    except DesignInputError as exc:
        raise UsageError(str(exc)) from None
    g = geometry(args.coils, basis, *values.values())
    record = evaluate(basis, g, args.turns, args.velocity, args.current,
                      args.housing_length or DEFAULT_HOUSING_LENGTH_M)
    if args.json:
        emit_json(record)
    else:
        print(f"F_V({args.velocity:g} m/s) = {record['F_V_N']:.1f} N plain, {record['F_V_modified_N']:.1f} N modified; "
              f"F_MR = {record['F_MR_N']:.1f} N at {record['yield_stress_Pa'] / 1e3:.2f} kPa, "
              f"{record['current_A']:.3f} A; DR {record['dynamic_range']:.3f}; piston "
              f"{record['piston_length_m'] * 1e3:.1f} mm, stroke left {record['stroke_left_m'] * 1e3:.1f} mm")
        for label, terms in record["pressure_drops_Pa"].items():
            print(f"  {label}: " + ", ".join(f"{k} {v / 1e6:.4f} MPa" for k, v in terms.items()))
    return 0


def _coils(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--coils {text!r}: expected a comma list of 3, 4, 5") from None
    if not values or any(v not in (3, 4, 5) for v in values) or len(set(values)) != len(values):
        raise UsageError(f"--coils {text!r}: expected distinct coil counts of 3, 4, 5")
    return tuple(sorted(values))


def _front(args, basis, coils, eps) -> dict[str, list]:
    from ..design.pareto import pareto_front

    return pareto_front(basis, coils, eps, args.velocity, args.current_limit, args.model == "bpm-modified",
                        getattr(args, "starts", 25), int(args.workers), args.scheduler)


def cmd_pareto(args: argparse.Namespace) -> int:
    from ..design.device import device_path, write_device
    from ..design.model import DesignInputError
    from ..design.pareto import Problem, eps_grid, plot_front, point_at, solve, write_csv

    plot_path = output_file("--plot", args.plot, PLOT_SUFFIXES)
    csv_path = output_file("--csv", args.csv)
    coils = _coils(args.coils)
    try:
        eps = eps_grid(args.eps_min, args.eps_max, args.eps_step)
        if args.write_device is not None:
            if args.at_eps is None or len(coils) != 1:
                raise UsageError("--write-device needs --at-eps N and one coil count --coils K (3, 4 or 5)")
            target = device_path(args.write_device, args.config)
            if target.exists() and not args.overwrite:
                raise UsageError(f"--write-device {args.write_device}: {target} exists; pass --overwrite")
        elif args.at_eps is not None or args.overwrite:
            raise UsageError("--at-eps and --overwrite apply to --write-device only")
    except DesignInputError as exc:
        raise UsageError(str(exc)) from None
    basis = _basis(args, args.yield_stress)
    fronts = _front(args, basis, coils, eps)
    record: dict[str, Any] = {"fronts": fronts, "inputs": {
        "coils": list(coils), "eps_N": eps.tolist(), "velocity_m_s": args.velocity, "starts": args.starts,
        "current_limit_A": args.current_limit, "model": args.model, "yield_stress_Pa": args.yield_stress,
        "rod_m": args.rod, "roughness_m": args.roughness, "base_device": args.base_device,
        "fluid": basis.fluid.name}}
    chosen = None
    if args.write_device is not None:
        at_eps = float(args.at_eps or 0.0)  # checked above: --write-device needs --at-eps
        point = point_at(fronts, coils[0], at_eps)
        if point is None:  # not on the grid: solve that eps alone
            try:
                point = solve(Problem(basis, coils[0], at_eps, args.velocity, args.current_limit,
                                      args.model == "bpm-modified", args.starts))
            except DesignInputError as exc:
                raise UsageError(str(exc)) from None
            fronts[str(coils[0])].append(point)
            fronts[str(coils[0])].sort(key=lambda p: p["eps_N"])
        try:
            path = write_device(args.write_device, point, basis, args.current_limit, args.model, args.velocity,
                                args.config, args.overwrite)
        except DesignInputError as exc:
            raise UsageError(str(exc)) from None
        record["written"] = {"device": args.write_device, "path": str(path), "coils": coils[0], "eps_N": args.at_eps}
        chosen = (coils[0], at_eps)
    elif point_at(fronts, coils[-1], 15_000.0) is not None:
        chosen = (coils[-1], 15_000.0)
    text = json_text(record)
    if csv_path:
        write_csv(csv_path, fronts)
    if plot_path:
        limit = "no current limit" if args.current_limit is None else f"current limit {args.current_limit:g} A"
        plot_front(plot_path, fronts, chosen, f"{args.model}, F_V at {args.velocity:g} m/s, {limit}")
    if args.json:
        print(text)
    else:
        for n, points in fronts.items():
            first, last = points[0], points[-1]
            print(f"{n} coils: {len(points)} designs, F_MR {first['F_MR_N'] / 1e3:.2f} .. {last['F_MR_N'] / 1e3:.2f} kN "
                  f"for eps {first['eps_N'] / 1e3:g} .. {last['eps_N'] / 1e3:g} kN")
        if "written" in record:
            print(f"wrote {record['written']['path']}")
    return 0


def _envelope(text: str | None, config):
    from ..design.codesign import Envelope, default_envelope

    if text is None:
        return default_envelope(config)
    usage = f"--envelope {text!r}: expected 'KG,KG,../V,V,..', masses in (0, 500] kg and speeds in (0, 30] m/s"
    try:
        masses, speeds = text.split("/")
        mass = tuple(float(v) for v in masses.split(","))
        v0 = tuple(float(v) for v in speeds.split(","))
    except ValueError:
        raise UsageError(usage) from None
    if not all(0.0 < m <= 500.0 for m in mass) or not all(0.0 < v <= 30.0 for v in v0):
        raise UsageError(usage)
    return Envelope(mass, v0)


def cmd_codesign(args: argparse.Namespace) -> int:
    from ..design.codesign import codesign, plot_codesign
    from ..design.pareto import POINT_KEYS

    plot_path = output_file("--plot", args.plot, PLOT_SUFFIXES)
    env = _envelope(args.envelope, args.config)
    basis = _basis(args)
    limit, model = args.current_limit, args.model
    if args.front is not None:
        path = input_file("--front", args.front)
        try:
            data = json.loads(path.read_text())
            fronts = data["fronts"]
            inputs = data.get("inputs", {})
            for n, points in fronts.items():
                if int(n) not in (3, 4, 5) or not points:
                    raise ValueError(f"front {n!r}")
                for point in points:
                    missing = [k for k in POINT_KEYS if k not in point]
                    if missing:
                        raise ValueError(f"a design of the {n}-coil front lacks {missing}")
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise UsageError(f"--front {path}: not the JSON of `mrseat design pareto --json` ({exc})") from None
        limit = inputs.get("current_limit_A", limit)
        model = inputs.get("model", model)
    else:
        from ..design.pareto import EPS_DEFAULT_N, eps_grid

        fronts = _front(args, basis, (3, 4, 5), eps_grid(*EPS_DEFAULT_N))
    record = codesign(fronts, basis, env, args.every, limit, model, args.velocity, int(args.workers),
                      args.scheduler, args.config)
    text = json_text(record)
    if plot_path:
        plot_codesign(plot_path, record)
    print(text if args.json else record["why"])
    return 0


__all__ = ["register"]
