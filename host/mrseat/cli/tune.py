"""`mrseat tune bingham | ttc-table | gains | honeycomb`: the tuning tools."""
from __future__ import annotations

import argparse
from dataclasses import asdict, replace as dc_replace

from ..physics.scenarios import SCENARIOS
from .common import config_dir, emit_json, json_text, number
from .errors import UsageError

# what a Bingham input may be: SI, positive, and far enough from float's edges that m v0^2, c v0, k S stay finite
_BINGHAM = number(1e-9, 1e12, lo_open=True)


def register(verbs) -> None:
    verbs.group("tune", help="tuning tools")
    b = verbs.add_to("tune", "bingham", cmd_bingham,
                     help="optimal Bingham number of a linear viscous damper (SPEC §4)")
    b.add_argument("--mass", type=_BINGHAM, required=True, metavar="KG", help="mass, kg, (1e-9, 1e12]")
    b.add_argument("--stroke", type=_BINGHAM, required=True, metavar="M", help="stroke S, m, (1e-9, 1e12]")
    b.add_argument("--damping", type=_BINGHAM, required=True, metavar="N_S_PER_M",
                   help="viscous coefficient c, N s/m, (1e-9, 1e12]")
    b.add_argument("--v0", type=_BINGHAM, required=True, metavar="M_S", help="impact speed, m/s, (1e-9, 1e12]")
    b.add_argument("--spring", type=_BINGHAM, metavar="N_PER_M", help=_spring_help())
    b.add_argument("--json", action="store_true")
    t = verbs.add_to("tune", "ttc-table", cmd_ttc_table,
                     help="solve the TTC lookup table (current over drop velocity and mass)")
    t.add_argument("--scenario", default="drop-tower", choices=SCENARIOS,
                   help="device, stroke, gravity and accumulator of this scenario (default drop-tower)")
    t.add_argument("--variant", default="rigid", choices=("rigid", "compliant"))
    t.add_argument("--device", metavar="NAME", help="a device file of config/absorbers/ (default: the scenario's)")
    t.add_argument("--occupant", metavar="NAME",
                   help="an occupant file of config/occupants/ (scenarios that carry an occupant)")
    t.add_argument("--write", action="store_true",
                   help="store it as config/controller/ttc/<scenario>.toml (drop-tower: also the firmware's "
                        "config/controller/ttc_table.toml, then run `mrseat codegen`)")
    t.add_argument("--config", metavar="DIR", type=config_dir)
    t.add_argument("--json", action="store_true")
    g = verbs.add_to("tune", "gains", cmd_gains,
                     help="choose the force-feedback gains G1/G2 on simulated firmware-mode drops")
    g.add_argument("--scenario", default="drop-tower", choices=SCENARIOS)
    g.add_argument("--impl", default="c", choices=("c", "python"))
    g.add_argument("--g1", type=number(0.0, 1000.0), nargs="+", metavar="A_PER_KN", help="G1 values to try, [0, 1000]")
    g.add_argument("--g2", type=number(0.0, 1000.0), nargs="+", metavar="A_PER_KN_S",
                   help="G2 values to try, [0, 1000]")
    g.add_argument("--config", metavar="DIR", type=config_dir)
    g.add_argument("--json", action="store_true")
    h = verbs.add_to("tune", "honeycomb", cmd_honeycomb, help="calibrate the drop-tower honeycomb energy (SPEC §3)")
    h.add_argument("--write", action="store_true", help="write the result into config/scenarios/base/honeycomb.toml")
    h.add_argument("--config", metavar="DIR", type=config_dir)
    h.add_argument("--json", action="store_true")


def _spring_help() -> str:
    from ..tuning import bingham

    return "spring mount stiffness k, N/m, (1e-9, 1e12], no gravity. " + bingham.SPRING_MOUNT_HELP


def cmd_bingham(args: argparse.Namespace) -> int:
    from ..tuning import bingham

    try:
        if args.spring is None:
            result = {"bingham": bingham.bingham_payload(args.mass, args.stroke, args.damping, args.v0)}
        else:
            result = bingham.mount_summary(args.mass, args.stroke, args.damping, args.spring, args.v0)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print(json_text(result, indent=None) if args.json else
          "  ".join(f"{k} = {v:.6g}" for k, v in result.items()))
    return 0


def cmd_ttc_table(args: argparse.Namespace) -> int:
    from ..physics.integrate import load_step_settings
    from ..physics.scenarios import build
    from ..tuning.ttc_table import load_grid, solve_table, stored_table_path, table_key, to_toml

    scenario = build(args.scenario, {"device": args.device, "occupant": args.occupant}, args.config)
    settings = load_step_settings(args.config)
    seat = scenario.inputs["seat_mass_kg"] if args.variant == "compliant" else 0.0
    grid = load_grid(args.config)
    table = solve_table(scenario.system, scenario.stroke_m, settings, grid, args.variant, seat, config=args.config)
    key = table_key(scenario.system, scenario.stroke_m, settings, args.variant, seat, grid, args.config)
    table = dc_replace(table, provenance=dict(table.provenance, key=key, scenario=args.scenario))
    written = []
    if args.write:
        path = stored_table_path(args.scenario, args.config)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(to_toml(table))
        written.append(str(path))
        if args.scenario == "drop-tower" and args.variant == "rigid":
            product = path.parent.parent / "ttc_table.toml"
            product.write_text(to_toml(table))
            written.append(str(product))
    summary = {"scenario": args.scenario, "variant": args.variant, "cells": int(table.current_A.size),
               "infeasible_cells": int((~table.feasible).sum()), "max_current_A": float(table.current_A.max()),
               "written": written, "provenance": table.provenance}
    if args.json:
        emit_json(summary)
    else:
        print(f"{summary['cells']} cells, {summary['infeasible_cells']} beyond I_max; written: {written or 'nothing'}")
    return 0


def cmd_gains(args: argparse.Namespace) -> int:
    from ..analysis import gains
    from ..physics.integrate import load_step_settings

    best, table = gains.tune(gains.GAIN_CASES[args.scenario], load_step_settings(args.config),
                             tuple(args.g1 or gains.G1_GRID_A_PER_KN), tuple(args.g2 or gains.G2_GRID_A_PER_KN_S),
                             args.impl, args.config)
    result = {"scenario": args.scenario, "best": asdict(best), "table": [asdict(s) for s in table],
              "objective": (gains.__doc__ or "").split("\n\n")[1].strip(),
              "units": {"g1": "A/kN", "g2": "A/(kN s)"}}
    if args.json:
        emit_json(result)
    else:
        for s in table:
            print(f"G1 {s.g1:5.2f} A/kN  G2 {s.g2:6.1f} A/(kN s)  J {s.objective:.4f}  ripple {s.ripple:.3f}  "
                  f"overshoot {s.overshoot:.3f}  crossings/10ms {s.crossings_per_10ms:.2f}  "
                  f"end-stop {s.end_stop_impacts}")
        print(f"best: G1 = {best.g1} A/kN, G2 = {best.g2} A/(kN s)")
    return 0


def cmd_honeycomb(args: argparse.Namespace) -> int:
    from ..tuning.honeycomb import calibrate, write_energy

    result = calibrate(args.config)
    if args.write:
        write_energy(result["energy_J"], args.config)
    if args.json:
        emit_json(result)
    else:
        print(f"honeycomb energy {result['energy_J']:.2f} J (least squares)")
    return 0
