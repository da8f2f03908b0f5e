"""`mrseat sim`: one drop or sled test, analysis mode (continuous time, exact knowledge) or firmware mode (the
sampled controller in the loop), with every SPEC §5 metric."""
from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

from ..analysis.controllers import CONTROLLERS
from ..analysis.firmware import SCHEMES as FIRMWARE_SCHEMES
from ..analysis.hardware import FAULT_KEYS, HARDWARE_KINDS, FaultDef, fault_from_table
from ..config import ConfigError, Section
from ..control.core import fault_names
from ..control.impl import IMPLS
from ..physics.absorber import ABSORBER_MODELS
from ..physics.scenarios import SCENARIOS
from ..units import INCH
from .common import PLOT_SUFFIXES, config_dir, json_text, output_file
from .errors import UsageError

SCHEMES = tuple(FIRMWARE_SCHEMES)  # the firmware-mode controllers, in their order
FIRMWARE_ONLY = tuple(name for name in SCHEMES if name not in CONTROLLERS)  # ttc, ttc-closed
# schemes whose purpose is to use the stroke without striking the end stop (TTC-rc is the rigid solution, which a
# compliant occupant overshoots by design, SPEC §4; passive, fixed current and CSLC are load limiters)
STROKE_TARGETING = ("ttc-cc", "oc", "oc-cubic", "ttc", "ttc-closed")
OUTCOME_NOT_MET = 4
OUTCOME_RULE = ("exit status 4 (the run completed, its outcome is what the scheme exists to prevent): a firmware-mode "
                "run that ends in FAULT, or a stroke-targeting scheme (" + ", ".join(STROKE_TARGETING) + ") that "
                "strikes the end stop; the summary says so on its first line")


def register(verbs) -> None:
    p = verbs.add("sim", cmd_sim, help="simulate one drop or sled test and report the SPEC §5 metrics",
                  epilog=f"Exit status: 0 done; 2 bad input; 1 a part that cannot be built or run; {OUTCOME_RULE}.")
    p.add_argument("--scenario", required=True, choices=SCENARIOS)
    p.add_argument("--v0", type=float, metavar="M_S", help="impact speed (sink-rate), m/s, (0, 30]")
    p.add_argument("--stroke", type=float, metavar="M", help="usable stroke, m, (0, 2]")
    p.add_argument("--seat-mass", type=float, metavar="KG", help="seat pan mass, kg")
    p.add_argument("--payload-mass", type=float, metavar="KG", help="rigid payload mass incl. seat, kg")
    p.add_argument("--drop-height", type=float, metavar="M", help="drop-tower release height, m")
    p.add_argument("--pulse-g", type=float, metavar="G", help="floor pulse peak, g")
    p.add_argument("--pulse-dv", type=float, metavar="M_S", help="floor pulse velocity change, m/s")
    p.add_argument("--occupant", metavar="NAME", help="a file of config/occupants/ (shipped: 50th-male, "
                   "50th-male-rigid, liu-50th, patil-50th, 5th-female, 95th-male)")
    p.add_argument("--controller", default="cslc", choices=(*CONTROLLERS, *FIRMWARE_ONLY),
                   help=f"ideal mode: {', '.join(CONTROLLERS)}; firmware mode: "
                        f"{', '.join(n for n in SCHEMES if n not in ('ttc-rc', 'ttc-cc'))} (ttc-rc/ttc-cc are taken "
                        "as ttc, the lookup)")
    p.add_argument("--current", type=float, metavar="A", help="coil current for --controller fixed-current")
    p.add_argument("--limit-load", type=float, metavar="N", help="override the limit load F_DL, N")
    p.add_argument("--device", metavar="NAME", help="a device file of config/absorbers/ (shipped: built, study)")
    p.add_argument("--absorber-model", choices=ABSORBER_MODELS)
    p.add_argument("--mode", default="ideal", choices=("ideal", "firmware"))
    p.add_argument("--impl", choices=IMPLS, help="firmware mode: the controller implementation (default c)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="firmware mode: override a firmware parameter of config/params.toml")
    p.add_argument("--fault", metavar="TABLE",
                   help="firmware mode, --impl c or python: inject one hardware fault of the plant, an inline TOML "
                        "table with the keys and units of config/scenarios/faults.toml and of an envelope's "
                        "[faults.NAME], start counted from the impact and before the run's end (plant.toml "
                        "max_duration after the impact), e.g. "
                        "--fault 'kind = \"coil-open\", start = \"10 ms\"' (braces optional); kind: "
                        f"{', '.join(HARDWARE_KINDS)} (docs/FAULTS.md)")
    p.add_argument("--json", action="store_true", help="print the result record as JSON")
    p.add_argument("--plot", metavar="FILE", help=f"write a plot of the run ({', '.join(PLOT_SUFFIXES)})")
    p.add_argument("--csv", metavar="FILE", help="write the trace as CSV")
    p.add_argument("--config", metavar="DIR", type=config_dir, help="config directory (default: config/)")


def parameter_overrides(items: list[str]) -> dict[str, float]:
    """--set NAME=VALUE items as {NAME: value}."""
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


FAULT_EXAMPLE = "e.g. --fault 'kind = \"supply-sag\", to = 0.4, ramp = \"5 ms\", start = \"5 ms\"'"


def fault_option(text: str, config: Path | None = None) -> FaultDef:
    """--fault TABLE as a FaultDef: the inline table parsed by tomllib, then checked by the validator of the
    envelope's [faults.NAME] tables (analysis.hardware.fault_from_table: same keys, units and ranges, a start
    before the end of the run that config's plant.toml allows)."""
    body = text.strip()
    if not body.startswith("{"):
        body = "{ " + body + " }"
    try:
        data = tomllib.loads("fault = " + body)["fault"]
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"--fault {text!r}: not an inline TOML table on one line ({exc}); keys "
                         f"{list(FAULT_KEYS)}, {FAULT_EXAMPLE}") from None
    if not isinstance(data, dict):
        raise UsageError(f"--fault {text!r}: expected an inline table of keys {list(FAULT_KEYS)}, {FAULT_EXAMPLE}")
    try:
        return fault_from_table(Section(data, "--fault"), "--fault", config=config)
    except ConfigError as exc:
        if exc.file != "--fault":  # plant.toml itself is bad: its own error, file and key
            raise
        raise UsageError(f"--fault: key {exc.key!r}: {exc.reason}") from None


def cmd_sim(args: argparse.Namespace) -> int:
    from ..analysis.controllers import plan
    from ..analysis.run import result_record, simulate
    from ..physics.integrate import load_step_settings
    from ..physics.scenarios import build
    from ..results import plot_run, write_csv

    fault = None
    if args.fault is not None:  # checked before anything runs
        if args.mode != "firmware":
            raise UsageError("--fault applies to --mode firmware only (a fault of the plant under the firmware)")
        if args.impl == "native":
            raise UsageError("--impl native cannot run --fault: the hardware faults (coil, supply, sensors) are "
                             "modelled in run_loop, not in the native loop; use --impl c (the default) or python")
        fault = fault_option(args.fault, args.config)
    plot_path = output_file("--plot", args.plot, PLOT_SUFFIXES)
    csv_path = output_file("--csv", args.csv)
    overrides = {"v0": args.v0, "stroke": args.stroke, "seat_mass": args.seat_mass,
                 "payload_mass": args.payload_mass, "drop_height": args.drop_height, "pulse_g": args.pulse_g,
                 "pulse_dv": args.pulse_dv, "occupant": args.occupant, "limit_load": args.limit_load,
                 "device": args.device, "absorber_model": args.absorber_model}
    scenario = build(args.scenario, overrides, args.config)
    settings = load_step_settings(args.config)
    if args.mode == "firmware":
        from ..analysis.firmware import simulate_firmware

        _, trace, record = simulate_firmware(scenario, args.controller, args.impl or "c", settings, args.current,
                                             parameter_overrides(args.set), args.config, fault=fault)
        t_s, signals = trace.t_s, trace.signals
    else:
        if args.impl is not None or args.set:
            raise UsageError("--impl and --set apply to --mode firmware only")
        if args.controller in FIRMWARE_ONLY:
            raise UsageError(f"--controller {args.controller} is a firmware scheme; use --mode firmware "
                             "(ideal mode has ttc-rc and ttc-cc)")
        controller_plan = plan(args.controller, scenario, settings, args.current)
        trace = simulate(scenario, controller_plan, settings)
        record = result_record(scenario, controller_plan, trace, settings, args.mode)
        t_s, signals = trace.t_s, {k: v[0] for k, v in trace.signals.items()}
    text = json_text(record)  # checks every value is finite before anything is written
    if csv_path:
        write_csv(csv_path, t_s, signals)
    if plot_path:
        shown = t_s >= -0.02  # firmware mode starts long before the impact (a drop-tower fall): show its end
        plot_run(plot_path, t_s[shown], {k: v[shown] for k, v in signals.items()}, record,
                 f"{args.scenario}, {args.controller}, {args.mode}")
    print(text if args.json else summary(record))
    return OUTCOME_NOT_MET if outcome_warnings(record, args.controller) else 0


def outcome_warnings(record: dict, controller: str) -> list[str]:
    """What a user must not miss: the firmware ended in FAULT, or a stroke-targeting scheme struck the end stop."""
    warnings = []
    if record.get("final_mode") == "FAULT":
        names = ", ".join(fault_names(int(record.get("fault_codes", 0)))) or "none latched"
        warnings.append(f"FAULT: the firmware ended in its safe state (fault bits 0x{int(record['fault_codes']):04x}: "
                        f"{names}); the stroke below is the fallback's, not the scheme's")
    if record.get("end_stop_impact") and controller in STROKE_TARGETING:
        warnings.append(f"END-STOP IMPACT: {controller} is meant to stop within the stroke; it struck the end stop "
                        f"at {record.get('end_stop_contact_speed_m_s', 0.0):.2f} m/s "
                        f"(peak {record.get('end_stop_peak_N', 0.0) / 1e3:.1f} kN)")
    return warnings


def summary(record: dict) -> str:
    lumbar = record.get("lumbar_peak_N")
    controller = str(record.get("scheme") or record.get("inputs", {}).get("controller", ""))
    lines = [*outcome_warnings(record, controller),
        f"stroke {record['stroke_m'] / INCH:.2f} in ({record['stroke_fraction'] * 100:.0f}% of usable), "
        f"stop at {record['t_stop_s'] * 1e3:.1f} ms, end-stop impact: {'yes' if record['end_stop_impact'] else 'no'}",
        f"peak stroking load {record['peak_stroking_load_N'] / 1e3:.2f} kN, mean "
        f"{record['mean_stroking_load_N'] / 1e3:.2f} kN, energy absorbed {record['energy_absorbed_J']:.0f} J",
        f"pelvis {record['pelvis_peak_g']:.1f} g, chest {record['chest_peak_g']:.1f} g, "
        f"lumbar {'n/a' if lumbar is None else f'{lumbar / 1e3:.2f} kN'}, HIC15 {record['hic15']:.0f}, "
        f"DRI {record['dri']:.1f}",
        f"AIS {record['ais']}",
    ]
    if record.get("yield_force_N") is not None:
        lines.append(f"TTC yield force {record['yield_force_N'] / 1e3:.3f} kN")
    if record.get("fault") and "start_s" in record["fault"]:
        injected = record["fault"]
        lines.append(f"injected fault: {injected['kind']} from {injected['start_s'] * 1e3:.1f} ms after the impact"
                     + ("" if injected.get("duration_s") is None else f" for {injected['duration_s'] * 1e3:.1f} ms"))
    if record.get("mode") == "firmware":
        faults = fault_names(int(record.get("fault_codes", 0)))
        lines.append(f"firmware ({record.get('impl')}): final mode {record.get('final_mode')}, faults "
                     f"{', '.join(faults) or 'none'}, v0 estimate {record.get('v0_estimate_m_s', float('nan')):.2f} "
                     f"m/s ({record.get('v0_source')})")
    return "\n".join(lines)
