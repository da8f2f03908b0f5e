"""The `mrseat` command line. Subcommands call into the packages; bad input exits 2 naming the flag."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .analysis import sweep_cli
from .codegen.cli import add_parser as _codegen_parser, run as cmd_codegen
from .fw import add_parser as _fw_parser, run as cmd_fw
from .link.flash_cli import add_parser as _flash_parser, run as cmd_flash
from .link.params_cli import add_parser as _params_parser, run as cmd_params
from .config import ConfigError
from .control.cimpl import BuildError
from .physics.native import NativeError
from .physics.absorber import ABSORBER_MODELS, DEVICES
from .physics.occupant import OCCUPANTS
from .physics.scenarios import SCENARIOS, InputError
from .results import to_json


class UsageError(Exception):
    """Bad input: printed with its flag, exit status 2."""


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    return value


def _sim_parser(sub) -> None:
    p = sub.add_parser("sim", help="simulate one drop or sled test and report the SPEC §5 metrics")
    p.add_argument("--scenario", required=True, choices=SCENARIOS)
    p.add_argument("--v0", type=_positive, metavar="M_S", help="impact speed (sink-rate), m/s, (0, 30]")
    p.add_argument("--stroke", type=_positive, metavar="M", help="usable stroke, m, (0, 2]")
    p.add_argument("--seat-mass", type=_positive, metavar="KG", help="seat pan mass, kg")
    p.add_argument("--payload-mass", type=_positive, metavar="KG", help="rigid payload mass incl. seat, kg")
    p.add_argument("--drop-height", type=_positive, metavar="M", help="drop-tower release height, m")
    p.add_argument("--pulse-g", type=_positive, metavar="G", help="floor pulse peak, g")
    p.add_argument("--pulse-dv", type=_positive, metavar="M_S", help="floor pulse velocity change, m/s")
    p.add_argument("--occupant", choices=OCCUPANTS)
    p.add_argument("--controller", default="cslc",
                   choices=("passive", "fixed-current", "cslc", "ttc-rc", "ttc-cc", "oc", "oc-cubic", "ttc",
                            "ttc-closed"),
                   help="ideal mode: all but ttc/ttc-closed; firmware mode: passive, fixed-current, cslc, oc, "
                        "ttc (lookup; ttc-rc/ttc-cc are taken as ttc), ttc-closed")
    p.add_argument("--current", type=_positive, metavar="A", help="coil current for --controller fixed-current")
    p.add_argument("--limit-load", type=_positive, metavar="N", help="override the limit load F_DL, N")
    p.add_argument("--device", choices=DEVICES)
    p.add_argument("--absorber-model", choices=ABSORBER_MODELS)
    p.add_argument("--mode", default="ideal", choices=("ideal", "firmware"))
    p.add_argument("--impl", choices=("python", "c"), help="firmware mode: the controller implementation "
                   "(default c)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="firmware mode: override a firmware parameter of config/params.toml")
    p.add_argument("--json", action="store_true", help="print the result record as JSON")
    p.add_argument("--plot", metavar="FILE", help="write a PNG of the run")
    p.add_argument("--csv", metavar="FILE", help="write the trace as CSV")
    p.add_argument("--config", metavar="DIR", type=Path, help="config directory (default: config/)")


def _tune_parser(sub) -> None:
    p = sub.add_parser("tune", help="tuning tools")
    tune = p.add_subparsers(dest="tool", required=True)
    b = tune.add_parser("bingham", help="optimal Bingham number of a linear viscous damper (SPEC §4)")
    b.add_argument("--mass", type=_positive, required=True, metavar="KG")
    b.add_argument("--stroke", type=_positive, required=True, metavar="M")
    b.add_argument("--damping", type=_positive, required=True, metavar="N_S_PER_M")
    b.add_argument("--v0", type=_positive, required=True, metavar="M_S")
    b.add_argument("--spring", type=_positive, metavar="N_PER_M", help="spring mount, no gravity")
    b.add_argument("--json", action="store_true")
    t = tune.add_parser("ttc-table", help="solve the TTC lookup table (current over drop velocity and mass)")
    t.add_argument("--scenario", default="drop-tower", choices=SCENARIOS,
                   help="device, stroke, gravity and accumulator of this scenario (default drop-tower)")
    t.add_argument("--variant", default="rigid", choices=("rigid", "compliant"))
    t.add_argument("--write", action="store_true",
                   help="store it as config/controller/ttc/<scenario>.toml (drop-tower: also the firmware's "
                        "config/controller/ttc_table.toml, then run `mrseat codegen`)")
    t.add_argument("--config", metavar="DIR", type=Path)
    t.add_argument("--json", action="store_true")
    g = tune.add_parser("gains", help="choose the force-feedback gains G1/G2 on simulated firmware-mode drops")
    g.add_argument("--scenario", default="drop-tower", choices=SCENARIOS)
    g.add_argument("--impl", default="c", choices=("c", "python"))
    g.add_argument("--g1", type=float, nargs="+", metavar="A_PER_KN", help="G1 values to try")
    g.add_argument("--g2", type=float, nargs="+", metavar="A_PER_KN_S", help="G2 values to try")
    g.add_argument("--config", metavar="DIR", type=Path)
    g.add_argument("--json", action="store_true")
    h = tune.add_parser("honeycomb", help="calibrate the drop-tower honeycomb energy (SPEC §3)")
    h.add_argument("--write", action="store_true", help="write the result into config/scenarios/base/honeycomb.toml")
    h.add_argument("--config", metavar="DIR", type=Path)
    h.add_argument("--json", action="store_true")


def _absorber_parser(sub) -> None:
    p = sub.add_parser("absorber", help="absorber models")
    tool = p.add_subparsers(dest="tool", required=True)
    c = tool.add_parser("curves", help="force against velocity, 0-5.5 A, for each absorber model")
    c.add_argument("--device", default="built", choices=DEVICES)
    c.add_argument("--out", required=True, metavar="FILE")
    c.add_argument("--config", metavar="DIR", type=Path)


def _verify_parser(sub) -> None:
    p = sub.add_parser("verify", help="back-to-back checks of the controller implementations")
    tool = p.add_subparsers(dest="tool", required=True)
    b = tool.add_parser("b2b", help="C core against the Python mirror: generated sequences and closed-loop drops")
    b.add_argument("--ticks", type=int, default=20000, help="generated ticks to compare (default 20000)")
    b.add_argument("--seed", type=int, default=1)
    b.add_argument("--no-closed-loop", action="store_true", help="skip the closed-loop drops")
    b.add_argument("--json", action="store_true")
    b.add_argument("--config", metavar="DIR", type=Path)
    pil = tool.add_parser("pil", help="processor in the loop: the Cortex-M4 image under QEMU against the host C build, "
                          "MAVLink parameter round trip, instructions per step")
    pil.add_argument("--json", action="store_true")
    pil.add_argument("--out", type=Path, metavar="DIR", help="keep QEMU's files here (default: a temporary directory)")


def _campaign_parser(sub) -> None:
    p = sub.add_parser("campaign", help="SIL campaigns over CAN: the plant node and the firmware in lockstep")
    tool = p.add_subparsers(dest="tool", required=True)
    r = tool.add_parser("run", help="run a campaign file (config/scenarios/*.toml); writes results.json, a report, "
                        "and per run a record, CSV traces, a .blf CAN log and a plot")
    r.add_argument("file", type=Path, metavar="FILE.toml")
    r.add_argument("--impl", default="c", choices=("python", "c", "c-process", "qemu"),
                   help="controller node: Python mirror or C in this process, the C host executable in its own "
                   "process, or the Cortex-M4 image under QEMU over SLCAN (default c)")
    r.add_argument("--bus", default="virtual", metavar="URL",
                   help="virtual (default), udp://127.0.0.1:PORT[?peer=PORT] (PORT 0: free ports per run), "
                   "socketcan://vcan0")
    r.add_argument("--out", type=Path, metavar="DIR", help="default results/<campaign>-<timestamp>")
    r.add_argument("--workers", type=int, default=1, help="runs in parallel (processes; default 1)")
    r.add_argument("--json", action="store_true", help="print results.json to stdout")
    r.add_argument("--config", metavar="DIR", type=Path)
    y = tool.add_parser("replay", help="feed a run's logged plant frames to a controller; compare its commands")
    y.add_argument("log", type=Path, metavar="LOG.blf")
    y.add_argument("--impl", default="c", choices=("python", "c"))
    y.add_argument("--setup", type=Path, help="the run's can.setup.json (default: beside the log)")
    y.add_argument("--json", action="store_true")


def _can_parser(sub) -> None:
    p = sub.add_parser("can", help="the CAN message set")
    tool = p.add_subparsers(dest="tool", required=True)
    b = tool.add_parser("busload", help="frames per second and worst-case bus load of a schedule; refuses > max_load")
    b.add_argument("--config", type=Path, metavar="FILE", help="a bus schedule (default config/can/bus.toml)")
    b.add_argument("--rate", type=float, help="control rate in Hz (default CTL_RATE_HZ of config/params.toml)")
    b.add_argument("--json", action="store_true")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mrseat", description="Adaptive crashworthy seat: physics, firmware, SIL")
    sub = parser.add_subparsers(dest="command", required=True)
    _sim_parser(sub)
    sweep_cli.add_parser(sub)
    _tune_parser(sub)
    _absorber_parser(sub)
    _codegen_parser(sub)
    _verify_parser(sub)
    _fw_parser(sub)
    _flash_parser(sub)
    _params_parser(sub)
    _campaign_parser(sub)
    _can_parser(sub)
    return parser


def cmd_sim(args) -> int:
    from .analysis.controllers import plan
    from .analysis.run import result_record, simulate
    from .physics.integrate import load_step_settings
    from .physics.scenarios import build
    from .results import plot_run, write_csv

    overrides = {"v0": args.v0, "stroke": args.stroke, "seat_mass": args.seat_mass,
                 "payload_mass": args.payload_mass, "drop_height": args.drop_height, "pulse_g": args.pulse_g,
                 "pulse_dv": args.pulse_dv, "occupant": args.occupant, "limit_load": args.limit_load,
                 "device": args.device, "absorber_model": args.absorber_model}
    scenario = build(args.scenario, overrides, args.config)
    settings = load_step_settings(args.config)
    if args.mode == "firmware":
        from .analysis.firmware import simulate_firmware

        _, trace, record = simulate_firmware(scenario, args.controller, args.impl or "c", settings, args.current,
                                             _parameter_overrides(args.set), args.config)
        t_s, signals = trace.t_s, trace.signals
    else:
        if args.impl is not None or args.set:
            raise UsageError("--impl and --set apply to --mode firmware only")
        if args.controller in ("ttc", "ttc-closed"):
            raise UsageError(f"--controller {args.controller} is a firmware scheme; use --mode firmware "
                             "(ideal mode has ttc-rc and ttc-cc)")
        controller_plan = plan(args.controller, scenario, settings, args.current)
        trace = simulate(scenario, controller_plan, settings)
        record = result_record(scenario, controller_plan, trace, settings, args.mode)
        t_s, signals = trace.t_s, {k: v[0] for k, v in trace.signals.items()}
    text = to_json(record)  # checks every value is finite before anything is written
    if args.csv:
        write_csv(args.csv, t_s, signals)
    if args.plot:
        shown = t_s >= -0.02  # firmware mode starts long before the impact (a drop-tower fall): show its end
        plot_run(args.plot, t_s[shown], {k: v[shown] for k, v in signals.items()}, record,
                 f"{args.scenario}, {args.controller}, {args.mode}")
    if args.json:
        print(text)
    else:
        print(_summary(record))
    return 0


def cmd_sweep(args) -> int:
    try:
        record = sweep_cli.run(args)
    except sweep_cli.SweepUsageError as exc:
        raise UsageError(str(exc)) from None
    text = to_json(record)  # checks every value is finite before anything is written
    if args.csv:
        sweep_cli.write_csv(args.csv, record["per_drop"])
    if args.plot:
        sweep_cli.plot_sweep(args.plot, record)
    print(text if args.json else sweep_cli.summary(record))
    return 0


def _parameter_overrides(items: list[str]) -> dict[str, float]:
    values = {}
    for item in items:
        name, sep, text = item.partition("=")
        try:
            if not sep:
                raise ValueError
            values[name.strip().upper()] = float(text)
        except ValueError:
            raise UsageError(f"--set {item!r}: expected NAME=VALUE with a number") from None
    return values


def _summary(record: dict) -> str:
    from .units import INCH

    lumbar = record.get("lumbar_peak_N")
    lines = [
        f"stroke {record['stroke_m'] / INCH:.2f} in ({record['stroke_fraction'] * 100:.0f}% of usable), "
        f"stop at {record['t_stop_s'] * 1e3:.1f} ms, end-stop impact: {'yes' if record['end_stop_impact'] else 'no'}",
        f"peak stroking load {record['peak_stroking_load_N'] / 1e3:.2f} kN, mean {record['mean_stroking_load_N'] / 1e3:.2f} kN,"
        f" energy absorbed {record['energy_absorbed_J']:.0f} J",
        f"pelvis {record['pelvis_peak_g']:.1f} g, chest {record['chest_peak_g']:.1f} g, "
        f"lumbar {'n/a' if lumbar is None else f'{lumbar / 1e3:.2f} kN'}, HIC15 {record['hic15']:.0f}, DRI {record['dri']:.1f}",
        f"AIS {record['ais']}",
    ]
    if record.get("yield_force_N") is not None:
        lines.append(f"TTC yield force {record['yield_force_N'] / 1e3:.3f} kN")
    return "\n".join(lines)


def cmd_tune(args) -> int:
    if args.tool == "bingham":
        from .tuning import bingham

        try:
            if args.spring is None:
                result = {"bingham": bingham.bingham_payload(args.mass, args.stroke, args.damping, args.v0)}
            else:
                bi_c, bi_r = bingham.bingham_mount(args.mass, args.stroke, args.damping, args.spring, args.v0)
                result = {"bingham_compression": bi_c, "bingham_rebound": bi_r}
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        print(to_json(result, indent=None) if args.json else
              "  ".join(f"{k} = {v:.6g}" for k, v in result.items()))
        return 0
    if args.tool == "ttc-table":
        return cmd_ttc_table(args)
    if args.tool == "gains":
        return cmd_gains(args)
    from .tuning.honeycomb import calibrate, write_energy

    result = calibrate(args.config)
    if args.write:
        write_energy(result["energy_J"], args.config)
    print(to_json(result) if args.json else f"honeycomb energy {result['energy_J']:.2f} J (least squares)")
    return 0


def cmd_ttc_table(args) -> int:
    from dataclasses import replace as dc_replace

    from .physics.integrate import load_step_settings
    from .physics.scenarios import build
    from .tuning.ttc_table import load_grid, solve_table, stored_table_path, table_key, to_toml

    scenario = build(args.scenario, {}, args.config)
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
    print(to_json(summary) if args.json else
          f"{summary['cells']} cells, {summary['infeasible_cells']} beyond I_max; written: {written or 'nothing'}")
    return 0


GAIN_CASES = {  # the drops each scenario's gains are tuned on
    "drop-tower": [("drop-tower", {"payload_mass": 108.86, "drop_height": 0.889}),
                   ("drop-tower", {"payload_mass": 154.22, "drop_height": 1.524})],
    "sled": [("sled", {"pulse_g": 30.0, "pulse_dv": 9.56}), ("sled", {"pulse_g": 40.0, "pulse_dv": 12.72})],
    "sink-rate": [("sink-rate", {"v0": 6.0}), ("sink-rate", {"v0": 10.0})],
    "far-27-562": [("far-27-562", {})],
}


def cmd_gains(args) -> int:
    from dataclasses import asdict

    from .physics.integrate import load_step_settings
    from .tuning import gains

    for flag, values in (("--g1", args.g1), ("--g2", args.g2)):
        if values and any(not (v >= 0.0) or v > 1000.0 for v in values):
            raise UsageError(f"{flag}: values must lie in [0, 1000]")
    best, table = gains.tune(GAIN_CASES[args.scenario], load_step_settings(args.config),
                             tuple(args.g1 or gains.G1_GRID_A_PER_KN), tuple(args.g2 or gains.G2_GRID_A_PER_KN_S),
                             args.impl, args.config)
    result = {"scenario": args.scenario, "best": asdict(best), "table": [asdict(s) for s in table],
              "objective": gains.__doc__.split("\n\n")[1].strip(), "units": {"g1": "A/kN", "g2": "A/(kN s)"}}
    if args.json:
        print(to_json(result))
    else:
        for s in table:
            print(f"G1 {s.g1:5.2f} A/kN  G2 {s.g2:6.1f} A/(kN s)  J {s.objective:.4f}  ripple {s.ripple:.3f}  "
                  f"overshoot {s.overshoot:.3f}  crossings/10ms {s.crossings_per_10ms:.2f}  end-stop {s.end_stop_impacts}")
        print(f"best: G1 = {best.g1} A/kN, G2 = {best.g2} A/(kN s)")
    return 0


def cmd_absorber(args) -> int:
    from .absorber_curves import plot_curves

    summary = plot_curves(args.device, args.out, args.config)
    print(json.dumps(summary, indent=2, default=str))
    return 0


def cmd_verify(args) -> int:
    from .verify import CLOSED_LOOP_CASES, b2b

    if args.tool == "pil":
        from mrseat_hil.pil import verify_pil
        from mrseat_hil.qemu import QemuUnavailable

        try:
            report = verify_pil(args.out)
        except QemuUnavailable as exc:
            print(f"mrseat verify pil: {exc}", file=sys.stderr)
            return 3
        if args.json:
            print(to_json(report))
        else:
            print(f"{report['ticks']} ticks: max |dI| {report['max_abs_current_diff_A']:.3g} A, mode mismatches "
                  f"{report['mode_mismatches']}; parameter round trip {report['param_roundtrip']}, out-of-range "
                  f"refused {report['out_of_range_rejected']}; instructions per step median "
                  f"{report['instructions_per_step_median']:.0f}, max {report['instructions_per_step_max']:.0f} "
                  f"({report['instructions_method']}): {'PASS' if report['pass'] else 'FAIL'}")
        return 0 if report["pass"] else 1

    if args.ticks < 1:
        raise UsageError("--ticks must be at least 1")
    report = b2b(args.ticks, args.seed, () if args.no_closed_loop else CLOSED_LOOP_CASES, args.config)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{report['ticks']} ticks in {report['sequences']} sequences ({report['closed_loop_drops']} closed-loop): "
              f"max |dI| {report['max_abs_current_diff_A']:.3g} A, max |d duty| {report['max_abs_duty_diff']:.3g}, "
              f"mode mismatches {report['mode_mismatches']}, fault mismatches {report['fault_mismatches']}: "
              f"{'PASS' if report['pass'] else 'FAIL'}")
    return 0 if report["pass"] else 1


def cmd_campaign(args) -> int:
    from mrseat_hil.bus import BusUnavailable, BusUrlError
    from mrseat_hil.replay import ReplayError

    try:
        if args.tool == "replay":
            from mrseat_hil.replay import replay

            result = replay(args.log, args.impl, args.setup)
            if args.json:
                print(json.dumps(result, indent=2))
            else:
                print(f"{result['frames']} plant frames fed, {result['commands_matched']}/{result['commands_logged']} "
                      f"commands reproduced" + ("" if result["first_mismatch"] is None
                                                else f"; first mismatch {result['first_mismatch']}"))
            return 0 if result["reproduced"] else 1
        from mrseat_hil.campaign import campaign_ok, run_campaign

        if args.workers < 1:
            raise UsageError("--workers must be at least 1")
        results = run_campaign(args.file, args.impl, args.bus, args.out, args.workers, args.config)
    except (BusUrlError, ReplayError) as exc:
        raise UsageError(str(exc)) from None
    except BusUnavailable as exc:
        print(f"mrseat campaign: bus unavailable: {exc}", file=sys.stderr)
        return 3
    head = results["campaign"]
    if args.json:
        print(to_json(results))
    print(f"campaign {head['name']}: {head['runs']} runs, {head['errors']} errors, checks "
          f"{'passed' if head['checks_passed'] else 'FAILED'}"
          + (f", expected outcomes met {head['expected_outcomes_met']}/{head['expected_outcomes']}"
             if head["expected_outcomes"] else "") + f", {head['wall_s']:.1f} s", file=sys.stderr)
    print(f"report: {head['report']}", file=sys.stderr)
    return 0 if campaign_ok(results) else 1


def cmd_fw_run(args) -> int:
    from mrseat_hil.qemu import QemuUnavailable, boot_and_identify

    try:
        result = boot_and_identify()
    except QemuUnavailable as exc:
        print(f"mrseat fw run: {exc}", file=sys.stderr)
        return 3
    if args.json:
        print(to_json(result))
    else:
        print(f"{result['image']}: booted under QEMU; build id {result['build_id_reported']} over MAVLink "
              f"{'matches' if result['build_id_matches'] else 'DOES NOT match'} the image's {result['build_id']}")
    return 0 if result["build_id_matches"] else 1


def cmd_can(args) -> int:
    from .canmsg import bus_load, load_schedule
    from .control.impl import resolve_params

    schedule = load_schedule(file=args.config) if args.config else load_schedule()
    rate = args.rate if args.rate is not None else float(resolve_params({}).ctl_rate_hz)
    if not 1.0 <= rate <= 100e3:
        raise UsageError(f"--rate {rate:g} is outside [1, 100000] Hz")
    load = bus_load(schedule, rate)
    if args.json:
        print(json.dumps(load, indent=2))
    else:
        for name, row in load["messages"].items():
            print(f"{name:12s} {row['frames_per_s']:8.0f} frames/s  {100 * row['bus_load']:5.1f}%"
                  + ("  (lockstep only, not counted)" if name == "SYNC" else ""))
        print(f"total        {load['frames_per_s']:8.0f} frames/s  {100 * load['bus_load']:5.1f}% of "
              f"{load['bitrate_bps'] / 1e3:g} kbit/s (limit {100 * load['max_load']:.0f}%)")
    if not load["ok"]:
        print(f"mrseat can busload: refused: bus load {100 * load['bus_load']:.1f}% is above the "
              f"{100 * load['max_load']:.0f}% limit of {load['file']}", file=sys.stderr)
        return 2
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    commands = {"sim": cmd_sim, "sweep": cmd_sweep, "tune": cmd_tune, "absorber": cmd_absorber, "codegen": cmd_codegen,
                "verify": cmd_verify, "fw": cmd_fw, "flash": cmd_flash, "params": cmd_params,
                "campaign": cmd_campaign, "can": cmd_can}
    try:
        if args.command == "fw" and args.fw_command == "run":
            return cmd_fw_run(args)
        return commands[args.command](args)
    except (InputError, UsageError) as exc:
        print(f"mrseat {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except ConfigError as exc:
        print(f"mrseat {args.command}: configuration error: {exc}", file=sys.stderr)
        return 2
    except (BuildError, NativeError) as exc:  # a C part (firmware library, compiled plant) cannot be built or run
        print(f"mrseat {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
