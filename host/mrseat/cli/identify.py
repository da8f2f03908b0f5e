"""`mrseat identify absorber | occupant`: models from test data (docs/IDENTIFY.md)."""
from __future__ import annotations

import argparse
from pathlib import Path

from .common import PLOT_SUFFIXES, emit_json, input_file, number, output_file
from .errors import UsageError


def register(verbs) -> None:
    verbs.group("identify", help="identify the absorber or the occupant from test data")
    a = verbs.add_to("identify", "absorber", cmd_absorber,
                     help="fit the empirical law (drop tests) or the low-speed law (cyclic tests) of an absorber")
    a.add_argument("--data", required=True, metavar="FILE",
                   help="CSV (empirical: t_s, velocity_m_s, current_A, force_N; cyclic: t_s, displacement_m, "
                        "velocity_m_s, current_A, force_N; unit suffixes such as _kN are converted) or a SIL "
                        "campaign's trace.csv")
    a.add_argument("--form", required=True, choices=("empirical", "cyclic"))
    a.add_argument("--base-device", default="built", metavar="NAME",
                   help="device whose tanh sharpness sets the speed threshold and whose file --write-device copies "
                        "(default built)")
    a.add_argument("--write-device", metavar="NAME",
                   help="write config/absorbers/NAME.toml: the base device with the fitted [empirical] table "
                        "(empirical) or accumulator stiffness and seal friction (cyclic)")
    a.add_argument("--starts", type=number(1, 100, integer=True), default=8,
                   help="cyclic: starts of the robust fit per level, [1, 100] (default 8)")
    a.add_argument("--config", metavar="DIR", type=Path)
    a.add_argument("--json", action="store_true")
    o = verbs.add_to("identify", "occupant", cmd_occupant,
                     help="fit the proposed 4-DOF occupant (5 x 6 link parameters, 4 masses) to dummy channels")
    o.add_argument("--data", required=True, metavar="FILE",
                   help="CSV (t_s, seat_accel_m_s2, pelvis_accel_m_s2, lumbar_N, chest_accel_m_s2, "
                        "head_accel_m_s2), a SIL trace.csv, or an ISO-MME .mme file (its Channel/ folder beside it)")
    o.add_argument("--start", default="50th-male", metavar="NAME",
                   help="start model and centre of the search box (default 50th-male)")
    o.add_argument("--seed", type=number(0, 2**32 - 1, integer=True), default=0, help="seed of the search, default 0")
    o.add_argument("--workers", type=number(1, 64, integer=True), default=1,
                   help="processes of the batch executor, [1, 64] (default 1)")
    o.add_argument("--scheduler", metavar="ADDR", help="a Dask scheduler, tcp://HOST:PORT (instead of --workers)")
    o.add_argument("--maxiter", type=number(1, 10000, integer=True), default=60,
                   help="generations of differential evolution, [1, 10000] (default 60)")
    o.add_argument("--popsize", type=number(2, 100, integer=True), default=8,
                   help="population per unknown (34 unknowns), [2, 100] (default 8)")
    o.add_argument("--polish", type=number(0, 100000, integer=True), default=2000,
                   help="evaluations of the L-BFGS-B polish, [0, 100000] (default 2000)")
    o.add_argument("--out", required=True, metavar="FILE.toml", help="the identified occupant (TOML)")
    o.add_argument("--plot", metavar="FILE", help=f"measured against fitted per channel ({', '.join(PLOT_SUFFIXES)})")
    o.add_argument("--config", metavar="DIR", type=Path)
    o.add_argument("--json", action="store_true")


def cmd_absorber(args: argparse.Namespace) -> int:
    from ..identify import absorber, data
    from ..physics.absorber import load_device

    path = input_file("--data", args.data)
    device = load_device(args.base_device, config=args.config)
    record = data.read(path, args.form)
    if args.form == "empirical":
        result = absorber.fit_empirical(record, device.tanh_sharpness_s_per_m)
        values: dict[str, str | float] = {f"empirical.{k}": result[k] for k in absorber.EMPIRICAL_KEYS}
    else:
        result = absorber.fit_cyclic(record, starts=args.starts)
        levels = result["levels"]
        values = {"accumulator.stiffness": f'"{_median([lv["K_acc_N_per_m"] for lv in levels]):.6g} N/m"'}
        unpowered = [lv for lv in levels if lv["current_A"] == 0.0]
        if unpowered:  # at 0 A, F_FR + F_MR is the seal friction
            values["seal_friction.force"] = f'"{max(unpowered[0]["F_FR_plus_MR_N"], 0.0):.6g} N"'
    result["data"] = {"file": record.file, "sha256": record.sha256, "source": record.source}
    if args.write_device:
        header = [f"data file: {record.file}", f"data SHA-256: {record.sha256}", f"form: {args.form}"]
        result["written"] = str(absorber.write_device(args.write_device, args.base_device, values, header,
                                                      args.config))
    if args.json:
        emit_json(result)
    elif args.form == "empirical":
        for key in absorber.EMPIRICAL_KEYS:
            lo, hi = result["ci95"][key]
            print(f"{key:32s} {result[key]:12.5g}   95% CI [{lo:.5g}, {hi:.5g}]")
        print(f"residual RMS {result['residual_rms_N']:.4g} N on {result['samples_used']} of {result['samples']} "
              f"samples ({result['threshold_rule']} = {result['speed_threshold_m_s']:.3g} m/s)")
    else:
        for lv in result["levels"]:
            print(f"I = {lv['current_A']:5.2f} A  K_acc {lv['K_acc_N_per_m']:10.4g} N/m  C_eq {lv['C_eq_N_s_per_m']:9.4g} "
                  f"N s/m  F_FR+F_MR {lv['F_FR_plus_MR_N']:8.4g} N  residual push {lv['residual_push_N']:.3g} N, "
                  f"pull {lv['residual_pull_N']:.3g} N")
    if "written" in result and not args.json:
        print(f"written: {result['written']}")
    return 0


def _median(values: list[float]) -> float:
    ordered = sorted(values)
    mid = len(ordered) // 2
    return ordered[mid] if len(ordered) % 2 else 0.5 * (ordered[mid - 1] + ordered[mid])


def cmd_occupant(args: argparse.Namespace) -> int:
    from ..identify import data, occupant
    from ..physics.occupant import load_occupant, occupant_names

    path = input_file("--data", args.data)
    out = output_file("--out", args.out, (".toml",))
    assert out is not None
    plot_path = output_file("--plot", args.plot, PLOT_SUFFIXES)
    if args.start not in occupant_names(args.config):
        raise UsageError(f"--start {args.start!r}: not an occupant of config/occupants/; "
                         f"occupants: {list(occupant_names(args.config))}")
    if args.scheduler is not None and args.workers != 1:
        raise UsageError("--scheduler and --workers: give one (the scheduler's workers do the work)")
    start = load_occupant(args.start, args.config)
    try:
        occupant.check_start(start)
    except occupant.StartError as exc:
        raise UsageError(str(exc)) from None
    record = data.read(path, "occupant")
    problem = occupant.problem_for(record, start, args.config)
    result_fit = occupant.fit(problem, seed=args.seed, workers=args.workers, scheduler=args.scheduler,
                              maxiter=args.maxiter, popsize=args.popsize, polish_evaluations=args.polish,
                              name=out.stem)
    fitted = occupant.table(problem, result_fit.responses)
    stock = occupant.stock_tables(problem, args.config)
    header = occupant.provenance(record, args.seed, result_fit.objective,
                                 {"search": f"differential_evolution maxiter {args.maxiter}, popsize {args.popsize}, "
                                            f"L-BFGS-B polish {args.polish} evaluations, {result_fit.evaluations} "
                                            f"evaluations in all", "start model": args.start})
    text = occupant.to_toml(result_fit.occupant, start, header)
    out.write_text(text)
    if plot_path:
        occupant.plot(plot_path, problem, result_fit.responses, f"{record.file}: measured and identified")
    result = {"error": fitted, "objective": result_fit.objective, "stock": stock,
              "masses_kg": [float(m) for m in result_fit.occupant.masses_kg], "written": str(out),
              "evaluations": result_fit.evaluations, "generations": result_fit.generations,
              "samples": problem.n, "sample_interval_s": problem.step_s,
              "data": {"file": record.file, "sha256": record.sha256, "source": record.source}}
    if args.json:
        emit_json(result)
    else:
        print("er[f] / sqrt(N) per channel (Table 3.4):")
        print(f"  {'model':14s}" + "".join(f"{k:>10s}" for k in occupant.CHANNELS))
        for name, row in [("identified", fitted), *stock.items()]:
            print(f"  {name:14s}" + "".join(f"{row[k]:10.4f}" for k in occupant.CHANNELS))
        print(f"objective {result_fit.objective:.5g} after {result_fit.evaluations} evaluations; written: {out}")
    return 0
