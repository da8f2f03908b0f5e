"""`mrseat sim --mode firmware`: the sampled controller (Python mirror or C) in the loop with the plant.

The plant runs at the control rate with sensor noise, quantisation and coil dynamics, and each scenario
starts before its impact so impact detection and the drop-velocity estimate work on what the sensors show:
  sink-rate   seat, occupant (in static equilibrium under gravity) and floor descend at v0; VEHICLE
              messages give the sink rate and mass at 100 Hz; the floor stops at the impact
  drop-tower  released at rest from the drop height; the carriage falls at (1 - friction) g; at contact
              the honeycomb takes its energy (an instantaneous loss: its crush history is not published)
  sled        everything at rest; the floor pulse starts after the pre-impact time
  far-27-562  as sink-rate, with the triangular floor pulse instead of an instant stop
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np

from ..canmsg import BusSchedule, CommandView, load_schedule, message_set
from ..config import load_named
from ..control import core
from ..physics import injury, native
from ..physics.actuated import ActuatedPlant
from ..physics.integrate import StepSettings
from ..physics.plant import SeatSystem
from ..physics.pulse import Constant, HalfSine, Shifted, Triangle
from ..physics.scenarios import InputError, Scenario, honeycomb_energy_J
from ..tuning.ttc_table import table_for
from ..units import G
from .hardware import FaultDef, HardwareFault
from .run import end_stop_impact_speed_m_s, stroking_metrics
from .sensors import load_sensor_model

# analysis controller name -> firmware scheme
SCHEMES = {"passive": core.SCHEME_PASSIVE, "fixed-current": core.SCHEME_FIXED, "cslc": core.SCHEME_CSLC,
           "oc": core.SCHEME_OC, "ttc": core.SCHEME_TTC, "ttc-rc": core.SCHEME_TTC, "ttc-cc": core.SCHEME_TTC,
           "ttc-closed": core.SCHEME_TTC_CLOSED}
SCHEME_NAMES = {core.SCHEME_PASSIVE: "passive", core.SCHEME_FIXED: "fixed-current", core.SCHEME_CSLC: "cslc",
                core.SCHEME_OC: "oc", core.SCHEME_TTC: "ttc", core.SCHEME_TTC_CLOSED: "ttc-closed"}


@dataclass(frozen=True)
class FirmwareSetup:
    """Everything one firmware-mode run needs, resolved from the scenario and config."""

    scenario: Scenario
    params: dict[str, float]  # upper-case parameter names
    table_name: str
    table_variant: str
    pre_impact_s: float
    vehicle_period_s: float
    schedule: BusSchedule  # config/can/bus.toml: which messages go out on which tick
    vehicle_sink_m_s: float | None  # VEHICLE sink rate sent before the impact (None: no VEHICLE messages)
    vehicle_mass_kg: float | None
    notes: tuple[str, ...] = field(default=())


class Controller(Protocol):
    """What the loop needs of an implementation: step(inputs) -> outputs (core.Inputs / core.Outputs), or
    the plant's view of them (CommandView keys) from a controller that answers over CAN."""

    def step(self, inputs: core.Inputs) -> core.Outputs | dict[str, float | int]: ...


def plant_view(outputs: core.Outputs | dict[str, float | int], config: Path | None = None,
               view: CommandView | None = None) -> dict[str, float | int]:
    """What the plant reads of a controller step, as COMMAND and STATUS carry it (view: a CommandView made once,
    for a loop)."""
    if isinstance(outputs, dict):
        return outputs
    view = view or CommandView(config)
    return view(float(outputs.duty), float(outputs.current_cmd_A), float(outputs.yield_cmd_N), outputs.mode,
                outputs.faults, float(outputs.v0_est_m_s), outputs.v0_source, float(outputs.mass_est_kg))


def quadratic_fit(law, max_current_A: float) -> dict[str, float]:
    """The firmware's force model (F_V = a v^2 + b v, F_MR = c I^2 + d I) for any absorber model:
    the coefficients themselves for the empirical fit, a least-squares fit over 0-10 m/s and 0-I_max otherwise."""
    if hasattr(law, "viscous_quadratic"):
        return {"MR_FV_QUAD": law.viscous_quadratic, "MR_FV_LIN": law.viscous_linear,
                "MR_FMR_QUAD": law.yield_quadratic, "MR_FMR_LIN": law.yield_linear}
    v = np.linspace(0.0, 10.0, 101)
    a, b = np.linalg.lstsq(np.stack([v * v, v], axis=1), law.viscous_force_N(v), rcond=None)[0]
    i = np.linspace(0.0, max_current_A, 56)
    c, d = np.linalg.lstsq(np.stack([i * i, i], axis=1), law.yield_force_N(i), rcond=None)[0]
    return {"MR_FV_QUAD": float(max(a, 0.0)), "MR_FV_LIN": float(max(b, 0.0)), "MR_FMR_QUAD": float(min(c, 0.0)),
            "MR_FMR_LIN": float(d)}


def holding_current_A(fit: dict[str, float], weight_N: float, max_current_A: float) -> float:
    """Standby current whose yield force is twice the carried weight: the seat holds while ARMED."""
    c, d = fit["MR_FMR_QUAD"], fit["MR_FMR_LIN"]
    force = 2.0 * weight_N
    disc = d * d + 4.0 * c * force
    return float(min(max_current_A, 2.0 * force / (d + math.sqrt(max(disc, 0.0)))))


def setup(scenario: Scenario, controller: str, current_A: float | None, overrides: dict[str, float],
          config: Path | None = None, vehicle: tuple[float, float | None] | None = None) -> FirmwareSetup:
    """vehicle: (sink rate, mass) to send in VEHICLE messages before the impact; default: the true values
    for sink-rate and FAR 27.562 (a vehicle reports them), none for the drop tower and the sled."""
    if controller not in SCHEMES:
        raise InputError("--controller", f"{controller!r} has no firmware scheme; firmware mode accepts "
                         f"{sorted(SCHEMES)}")
    system = scenario.system
    law = system.device.law
    fit = quadratic_fit(law, law.max_current_A)
    total = scenario.inputs["total_mass_kg"]
    params: dict[str, float] = dict(fit)
    params.update({
        "CTL_SCHEME": SCHEMES[controller],
        "CTL_STROKE_M": scenario.stroke_m,
        "CTL_SEAT_MASS_KG": 0.0,
        "FF_LIMIT_N": scenario.limit_load_N,
        "EST_MASS_KG": total,
        "CUR_MAX_A": law.max_current_A,
        "CUR_R_OHM": system.device.coil.resistance_ohm,
        "CUR_VBUS_V": system.device.coil.bus_voltage_V,
        "SNS_STROKE_MAX_M": min(2.0, system.stroke_limit_m + 0.05),
        "MR_PRELOAD_N": system.precharge_Pa * system.device.rod_area_m2,
    })
    if controller == "fixed-current":
        if current_A is None:
            raise InputError("--current", "is required by --controller fixed-current")
        params["CTL_FIXED_A"] = current_A
    notes = []
    profile = load_named("controller/profiles.toml", config)
    if profile.has(scenario.name):
        section = profile.sub(scenario.name)
        for key in section.keys():
            if key != "high_pulse":
                params[key] = section.number(key)
        if section.has("high_pulse") and scenario.inputs["pulse"] is not None:
            high = section.sub("high_pulse")
            if scenario.inputs["pulse"]["peak_g"] >= high.number("from_peak_g", 0.0, 200.0):
                params.update({k: high.number(k) for k in high.keys() if k != "from_peak_g"})
                notes.append(f"high-pulse gains G1 = {params['FF_G1']}, G2 = {params['FF_G2']} (SPEC §4.1)")
    timing = load_named("controller/firmware_mode.toml", config)
    pre_impact = timing.sub("timing").quantity("pre_impact", "time", 0.0, 1.0)
    schedule = load_schedule(config)
    vehicle_period = message_set(config)["VEHICLE"].message.cycle_time / 1000.0
    if scenario.name == "drop-tower":
        friction = timing.sub("drop_tower").number("friction_share_of_g", 0.0, 1.0)
        params["EST_FF_GAIN"] = 1.0 - friction  # speed after a fall against carriage friction
        params["EST_FF_HC_J"] = honeycomb_energy_J(config)
    if scenario.name == "sled":
        # the floor pulse is on the seat within milliseconds of the start: the absorber waits pre-magnetised
        # at the limit load's yield force, as a load limiter would, and force feedback takes over at impact
        yield_N = scenario.limit_load_N - params["MR_PRELOAD_N"]
        params["CTL_ARMED_A"] = float(law.current_for_yield_A(yield_N))
        notes.append(f"standby current {params['CTL_ARMED_A']:.2f} A: pre-magnetised at the limit load")
    if scenario.name in ("sink-rate", "far-27-562"):
        params["CTL_ARMED_A"] = holding_current_A(fit, total * scenario.system.gravity_ms2, law.max_current_A)
        notes.append(f"standby current {params['CTL_ARMED_A']:.2f} A holds the seat before the impact")
    params.update(overrides)
    if vehicle is None and scenario.name in ("sink-rate", "far-27-562"):
        vehicle = (scenario.v0_m_s, total)
    sink, mass = vehicle if vehicle is not None else (None, None)
    return FirmwareSetup(scenario, params, scenario.name, "rigid", pre_impact, vehicle_period, schedule, sink, mass,
                         tuple(notes))


EQUILIBRIUM_TOL_MS2 = 1e-9  # at rest means no segment accelerating by more than this (1e-10 g)


def static_equilibrium(system: SeatSystem) -> np.ndarray:
    """Occupant segment positions (seat held at z = 0) where the link forces carry the weights.

    Newton's method in the compiled plant (native.equilibrium, ~20 us: fsolve on numpy's kernel took ~1 ms), from
    fsolve's guess, taken when plant.c's segment accelerations there are below a tenth of EQUILIBRIUM_TOL_MS2 (plant.c
    holds numpy's kernel to 1e-12 of the terms, ~1e-11 m/s^2, so numpy's are below the tolerance); otherwise, or
    for a system plant.c does not model, fsolve as before. Not bit for bit fsolve's answer: the two agree to rounding
    (1e-16 m, tests/analysis/test_native_loop.py)."""
    nb = system.n_bodies
    if nb == 1:
        return np.zeros(1)
    guess = -np.cumsum(np.ones(nb - 1)) * 0.005
    if system.occupant.groups:
        try:
            z, worst_ms2 = native.equilibrium(native.pack(system), guess)
            if worst_ms2 <= 0.1 * EQUILIBRIUM_TOL_MS2:
                return z
        except native.Unsupported:
            pass
    return _fsolve_equilibrium(system, guess)


def _fsolve_equilibrium(system: SeatSystem, guess: np.ndarray) -> np.ndarray:
    """static_equilibrium by fsolve on numpy's kernel (the reference)."""
    from scipy.optimize import fsolve  # here, not at import: the CLI's start-up and native runs need no scipy

    nb = system.n_bodies
    kernel = system.kernel()
    rest = system.initial_state(0.0, 1)

    def links_only(z_segments):
        # the same values bit for bit from the links alone (a fifth of rates' cost)
        z = rest[:nb].copy()
        z[1:, 0] = z_segments
        return kernel.segment_accelerations_ms2(z, rest[nb:2 * nb])[1:, 0]

    def residual(z_segments):
        y = system.initial_state(0.0, 1)
        y[1:nb, 0] = z_segments
        dy, _ = kernel.rates(0.0, y, 0.0)
        return dy[nb + 1:2 * nb, 0]  # segment accelerations

    solution, info, ok, message = fsolve(links_only if kernel.groups else residual, guess, full_output=True,
                                         xtol=1e-12)
    # judged by what it is for, the segments' accelerations: fsolve's step test (xtol) can report "not making good
    # progress" at a solution already at rounding level (a scaled 58.4 kg occupant: 4e-12 m/s^2)
    worst_ms2 = float(np.max(np.abs(residual(solution))))
    if not worst_ms2 <= EQUILIBRIUM_TOL_MS2:
        raise RuntimeError(f"no static equilibrium for the occupant: {message} (segment acceleration "
                           f"{worst_ms2:.3g} m/s^2 left)")
    return np.concatenate([[0.0], solution])


@dataclass
class FirmwareTrace:
    t_s: np.ndarray  # plant samples, time from the impact
    signals: dict[str, np.ndarray]  # plant signals (N,)
    tick_t_s: np.ndarray  # control ticks, time from the impact
    ticks: dict[str, np.ndarray]  # sensor readings and controller outputs per tick
    impact_tick: int
    # the plant's side per tick (run_loop; the native loop leaves it empty): bus_voltage_V, the H-bridge supply
    # the plant sends in SENSORS_AUX; coil_duty, the duty the coil sees (the command changed by a hardware fault)
    plant_ticks: dict[str, np.ndarray] = field(default_factory=dict)
    hardware: dict[str, Any] | None = None  # HardwareFault.summary() of the run's hardware fault


class _Phase:
    """The plant's phases: before the impact, then the stroke."""

    def __init__(self, fw: FirmwareSetup):
        scenario = fw.scenario
        base = scenario.system
        self.scenario = scenario
        self.name = scenario.name
        self.v0 = scenario.v0_m_s
        self.true_gravity = base.gravity_ms2
        nb = base.n_bodies
        if self.name == "drop-tower":
            friction_g = 1.0 - fw.params["EST_FF_GAIN"]
            fall_accel = base.gravity_ms2 * (1.0 - friction_g)
            height = scenario.inputs["drop_height_m"]
            self.impact_s = math.sqrt(2.0 * height / fall_accel)
            self.entry_speed = fall_accel * self.impact_s
            # falling: the base (floor) and the payload accelerate together at (1 - friction) g
            falling = replace(base, gravity_ms2=fall_accel, pulse=Constant(-fall_accel))
            self.systems = (falling, replace(base, pulse=None))
            y0 = base.initial_state(0.0, 1)
        elif self.name == "sled":
            self.impact_s = fw.pre_impact_s
            pulse = base.pulse
            assert isinstance(pulse, (HalfSine, Triangle)), "a sled scenario has a floor pulse"
            self.systems = (replace(base, pulse=Shifted(pulse, fw.pre_impact_s)),) * 2
            y0 = base.initial_state(0.0, 1)
            y0[2 * nb + 1] = 0.0  # at rest: the floor accelerates from 0 to +dv
        else:  # sink-rate, far-27-562: descending at v0 in static equilibrium
            self.impact_s = fw.pre_impact_s
            if base.pulse is not None:
                assert isinstance(base.pulse, (HalfSine, Triangle)), "a scenario's floor pulse"
                self.systems = (replace(base, pulse=Shifted(base.pulse, fw.pre_impact_s)),) * 2
            else:
                self.systems = (replace(base, pulse=None),) * 2
            y0 = base.initial_state(self.v0, 1)
            y0[:nb, 0] = static_equilibrium(base)
            y0[2 * nb + 1] = -self.v0
        self.y0 = y0


def run_loop(fw: FirmwareSetup, controller: Controller, settings: StepSettings, tick_s: float,
             max_after_impact_s: float | None = None,
             inject: Callable[[int, core.Inputs], core.Inputs | None] | None = None,
             config: Path | None = None, hardware: HardwareFault | None = None) -> FirmwareTrace:
    """Run the closed loop until the stroke has settled (or max_after_impact_s after the impact).

    inject(k, inputs) may alter or drop (return None) the inputs of tick k: fault injection in what the
    controller receives. hardware: a fault of the plant itself (analysis.hardware: coil, supply, sensors).
    The plant sends the coil's bus voltage every tick (the nominal one unless the supply sags)."""
    phase = _Phase(fw)
    sensors = load_sensor_model(config)
    reader = sensors.reader()
    command_view = CommandView(config)
    armed = fw.params.get("CTL_ARMED_A", 0.0)
    plant = ActuatedPlant(phase.systems[0], phase.y0.copy(), tick_s, settings, phase.true_gravity, armed)
    max_after = max_after_impact_s if max_after_impact_s is not None else settings.max_duration_s
    impact_tick = int(round(phase.impact_s / tick_s))
    vehicle_every = max(1, int(round(fw.vehicle_period_s / tick_s)))
    quiet_ticks = int(round(settings.settle_s / tick_s))
    send_vehicle = fw.vehicle_sink_m_s is not None
    observe = getattr(controller, "observe", None)
    vehicle_signals = message_set(config)["VEHICLE"].signals
    vehicle_sink = vehicle_mass = 0.0
    if fw.vehicle_sink_m_s is not None:  # what the firmware decodes from VEHICLE
        vehicle_sink = vehicle_signals["sink_rate_m_s"].quantised(fw.vehicle_sink_m_s)
        vehicle_mass = vehicle_signals["occupant_mass_kg"].quantised(fw.vehicle_mass_kg or 0.0)
    samples: list[np.ndarray] = []  # record rows of the compiled plant, a block per tick
    tick_rows: list[dict[str, float]] = []
    duty = 0.0
    quiet = 0
    k = 0
    nb = plant.nb
    nominal_V = float(phase.systems[0].device.coil.bus_voltage_V)
    bus_rows: list[float] = []
    coil_rows: list[float] = []
    while True:
        if k == impact_tick:  # the event that starts the stroke
            if phase.name == "drop-tower":
                plant.use(phase.systems[1])
                mass = fw.scenario.inputs["total_mass_kg"]
                v0 = math.sqrt(max(phase.entry_speed ** 2 - 2.0 * fw.scenario.inputs["honeycomb_energy_J"] / mass,
                                   0.0))
                plant.set_velocity(body_velocity_m_s=-v0, floor_velocity_m_s=0.0)
            elif phase.name == "sink-rate":
                plant.set_velocity(floor_velocity_m_s=0.0)
        bus_V = nominal_V
        if hardware is not None:
            hardware.begin_tick(k, plant)
            bus_V = hardware.bus_voltage_V(k, nominal_V)
        out = plant.outputs()
        true = plant.sensed(out)
        if hardware is not None:
            true = hardware.sensed(k, true, duty, bus_V)
        if observe is not None:  # a CAN link also sends the floor accelerometer (specific force)
            observe(float(out[native.COLUMN["floor_accel_ms2"]]) + phase.true_gravity)
        read = reader.read(**true)
        bus_read = reader.bus_voltage(bus_V)
        fresh = (core.FRESH_SENSORS if fw.schedule.due("SENSORS", k) else 0) | \
            (core.FRESH_AUX if fw.schedule.due("SENSORS_AUX", k) else 0)
        sent = core.Inputs(load_N=read["load_N"], stroke_m=read["stroke_m"], seat_accel_ms2=read["seat_accel_ms2"],
                             coil_current_A=read["coil_current_A"], sink_rate_m_s=0.0, vehicle_mass_kg=0.0,
                             fresh=fresh, vehicle_flags=0, bus_voltage_V=bus_read)
        if send_vehicle and k < impact_tick and k % vehicle_every == 0:
            flags = core.VEH_SINK_VALID | (core.VEH_MASS_VALID if fw.vehicle_mass_kg is not None else 0)
            sent = replace(sent, sink_rate_m_s=vehicle_sink, vehicle_mass_kg=vehicle_mass,
                           fresh=sent.fresh | core.FRESH_VEHICLE, vehicle_flags=flags)
        inputs = inject(k, sent) if inject is not None else sent
        outputs = controller.step(inputs) if inputs is not None else controller.step(
            core.Inputs(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0, bus_voltage_V=0.0))
        view = plant_view(outputs, view=command_view)
        duty = float(view["duty"])
        tick_rows.append({"load_N": read["load_N"], "stroke_m": read["stroke_m"], "seat_accel_ms2": read["seat_accel_ms2"],
                          "coil_current_A": read["coil_current_A"], **view, "field_A": plant.field_current_A})
        coil_duty = hardware.coil_duty(k, duty, bus_V, nominal_V) if hardware is not None else duty
        bus_rows.append(bus_V)
        coil_rows.append(coil_duty)
        samples.append(plant.tick(coil_duty))
        k += 1
        if k > impact_tick:
            v_rel = float(plant.state[nb, 0] - plant.state[2 * nb + 1, 0])
            quiet = quiet + 1 if abs(v_rel) < settings.stopped_speed_m_s else 0
            after = (k - impact_tick) * tick_s
            pulse_end = fw.scenario.system.pulse.duration_s if fw.scenario.system.pulse is not None else 0.0
            if (quiet >= quiet_ticks and after > pulse_end) or after >= max_after:
                break
    t, signals = plant_signals(fw, np.concatenate(samples, axis=0), phase.impact_s)
    ticks = {key: np.array([row[key] for row in tick_rows]) for key in tick_rows[0]}
    tick_t = np.arange(len(tick_rows)) * tick_s - phase.impact_s
    plant_ticks = {"bus_voltage_V": np.array(bus_rows), "coil_duty": np.array(coil_rows)}
    return FirmwareTrace(t, signals, tick_t, ticks, impact_tick, plant_ticks,
                         hardware.summary() if hardware is not None else None)


def plant_signals(fw: FirmwareSetup, rows: np.ndarray, impact_s: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Time from the impact and the plant signals of FirmwareTrace, from the compiled plant's record rows
    (run_loop's and the native loop's)."""
    column = native.COLUMN
    accel = len(native.RECORD_COLUMNS)  # then one column per body
    occupant = fw.scenario.system.occupant
    columns = rows.T.copy()  # one copy, each signal a contiguous row of it (13 strided copies cost 3x as much)
    t = columns[column["t_s"]] - impact_s
    signals = {key: columns[column[key]] for key in ("stroke_m", "rel_velocity_m_s", "damper_N", "accumulator_N",
                                                     "end_stop_N", "yield_N", "lumbar_N", "floor_accel_ms2",
                                                     "coil_current_A")}
    signals.update({"seat_accel_ms2": columns[accel], "pelvis_accel_ms2": columns[accel + occupant.pelvis],
                    "chest_accel_ms2": columns[accel + occupant.chest],
                    "head_accel_ms2": columns[accel + occupant.head]})
    return t, signals


def record(fw: FirmwareSetup, trace: FirmwareTrace, settings: StepSettings, impl: str) -> dict[str, Any]:
    """The result record of a firmware-mode run: the ideal-mode keys, from the plant's signals after the impact."""
    scenario = fw.scenario
    after = trace.t_s >= 0.0
    t = trace.t_s[after]
    sig = {k: v[after] for k, v in trace.signals.items()}
    rec: dict[str, Any] = stroking_metrics(t, sig, scenario.stroke_m, scenario.system.stroke_limit_m,
                                           settings.stopped_speed_m_s, end_stop_impact_speed_m_s())
    damper_work = np.trapezoid(-sig["damper_N"] * sig["rel_velocity_m_s"], t)
    rec["energy_absorbed_J"] = float(damper_work)
    occupant = scenario.system.occupant
    has_spine = occupant.lumbar_link is not None or occupant.lumbar_mass is not None
    metrics = injury.assess(t, sig["pelvis_accel_ms2"], sig["chest_accel_ms2"], sig["head_accel_ms2"],
                            sig["lumbar_N"] if has_spine else np.zeros_like(t), sig["seat_accel_ms2"])
    rec.update(metrics)
    if not has_spine:
        for key in [k for k in rec if k.startswith("lumbar_")]:
            rec[key] = None
        rec["ais"] = dict(rec["ais"], lumbar=None)
    ticks = trace.ticks
    post = trace.tick_t_s >= 0.0
    stroking = post & (ticks["mode"] == core.MODE_STROKING)
    first = int(np.argmax(stroking)) if stroking.any() else None
    rec["yield_force_N"] = float(ticks["yield_cmd_N"][first]) if first is not None and \
        fw.params["CTL_SCHEME"] == core.SCHEME_TTC else None
    rec["impact_detected_after_s"] = float(trace.tick_t_s[first]) if first is not None else None
    rec["v0_estimate_m_s"] = float(ticks["v0_est_m_s"][-1])
    rec["v0_source"] = {0: "none", 1: "vehicle", 2: "free-fall", 3: "onset"}[int(ticks["v0_source"][-1])]
    rec["mass_estimate_kg"] = float(ticks["mass_est_kg"][-1])
    rec["final_mode"] = {0: "BOOT", 1: "ARMED", 2: "STROKING", 3: "SETTLED", 4: "FAULT"}[int(ticks["mode"][-1])]
    rec["fault_codes"] = int(np.bitwise_or.reduce(ticks["faults"].astype(np.int64)))
    load = sig["damper_N"] + sig["accumulator_N"]
    rec["load_after_5ms"] = _ripple(t, load, rec["t_stop_s"])
    rec["scheme"] = SCHEME_NAMES[int(fw.params["CTL_SCHEME"])]
    rec["impl"] = impl
    rec["mode"] = "firmware"
    rec["controller"] = {"name": rec["scheme"], "params": fw.params, "ttc_table": fw.table_name}
    rec["notes"] = list(scenario.notes) + list(fw.notes)
    rec["inputs"] = dict(scenario.inputs, controller=rec["scheme"], mode="firmware", impl=impl,
                         pre_impact_s=fw.pre_impact_s, control_rate_hz=fw.params.get("CTL_RATE_HZ", 2000.0))
    rec["g_ms2"] = G
    return rec


def _ripple(t: np.ndarray, load: np.ndarray, t_stop: float) -> dict[str, float]:
    """The stroking load from 5 ms after the impact to the stop (issue 3's CSLC figure): mean, rms about
    the mean (ripple; includes a scheme's intended trend, e.g. TTC's falling viscous part), and chatter:
    rms about its own 5 ms moving average (what is left is oscillation, not trend)."""
    window = (t >= 0.005) & (t <= t_stop)
    if window.sum() < 2:
        return {"mean_N": 0.0, "ripple_rms_N": 0.0, "chatter_rms_N": 0.0, "min_N": 0.0, "max_N": 0.0}
    part = load[window]
    dt = float(t[1] - t[0])
    width = max(1, int(round(0.005 / dt)))
    if part.size > width:
        trend = np.convolve(part, np.ones(width) / width, mode="valid")
        offset = (width - 1) // 2
        chatter = float(np.sqrt(np.mean((part[offset:offset + trend.size] - trend) ** 2)))
    else:
        chatter = 0.0
    return {"mean_N": float(part.mean()), "ripple_rms_N": float(part.std()), "chatter_rms_N": chatter,
            "min_N": float(part.min()), "max_N": float(part.max())}


def lut_for(fw: FirmwareSetup, settings: StepSettings, config: Path | None = None):
    """The TTC table for this scenario (stored, cached or solved), as the controllers' Lut."""
    from ..control.lut import Lut

    scenario = fw.scenario
    table = table_for(fw.table_name, scenario.system, scenario.stroke_m, settings, fw.table_variant,
                      config=config)
    g = table.grid
    return Lut.build(g.v0_min_m_s, g.v0_step_m_s, g.mass_min_kg, g.mass_step_kg, table.current_A)


# the flags (or scenario keys) a firmware parameter of `setup` is derived from, for the error that names them
DERIVED_FROM = {"CTL_STROKE_M": "--stroke", "SNS_STROKE_MAX_M": "--stroke", "FF_LIMIT_N": "--limit-load",
                "EST_MASS_KG": "--payload-mass / --occupant / --seat-mass", "CTL_FIXED_A": "--current",
                "CUR_MAX_A": "--device", "CUR_R_OHM": "--device", "CUR_VBUS_V": "--device", "MR_FV_QUAD": "--device",
                "MR_FV_LIN": "--device", "MR_FMR_QUAD": "--device", "MR_FMR_LIN": "--device",
                "MR_PRELOAD_N": "--device", "CTL_ARMED_A": "--device / --occupant", "EST_FF_HC_J": "the honeycomb"}


def prepare(scenario: Scenario, controller: str, settings: StepSettings, current_A: float | None = None,
            overrides: dict[str, float] | None = None, config: Path | None = None,
            vehicle: tuple[float, float | None] | None = None):
    """The set-up of one firmware-mode run: (FirmwareSetup, Params, Lut), overrides checked against
    config/params.toml."""
    from ..control.impl import resolve_params
    from ..control.params import load_metadata

    ranges = {m.name: (float(m.min), float(m.max)) for m in load_metadata(config)}
    for name, value in (overrides or {}).items():
        if name.upper() not in ranges:
            raise InputError("--set", f"{name!r} is not a parameter of config/params.toml")
        lo, hi = ranges[name.upper()]
        if not lo <= value <= hi:
            raise InputError("--set", f"{name}={value!r} is outside its range [{lo:g}, {hi:g}] (config/params.toml)")
    fw = setup(scenario, controller, current_A, overrides or {}, config, vehicle)
    for name, value in fw.params.items():  # what the scenario sets: refused here, not by the firmware's FAULT later
        lo, hi = ranges[name.upper()]
        if name.upper() not in {k.upper() for k in overrides or {}} and not lo <= value <= hi:
            raise InputError(DERIVED_FROM.get(name.upper(), "the scenario"),
                             f"sets the firmware's {name.upper()} to {value:g}, outside its range [{lo:g}, {hi:g}] "
                             "(config/params.toml): the firmware would refuse the set and fault")
    try:
        params = resolve_params(fw.params, config)
    except KeyError as exc:
        raise InputError("--set", str(exc)) from None
    return fw, params, lut_for(fw, settings, config)


def impact_tick(fw: FirmwareSetup, tick_s: float) -> int:
    """The control tick at which the scenario's impact happens (run_loop's tick numbering)."""
    return int(round(_Phase(fw).impact_s / tick_s))


def simulate_firmware(scenario: Scenario, controller: str, impl: str, settings: StepSettings,
                      current_A: float | None = None, overrides: dict[str, float] | None = None,
                      config: Path | None = None, inject=None, max_after_impact_s: float | None = None,
                      vehicle: tuple[float, float | None] | None = None, hardware: HardwareFault | None = None,
                      fault: FaultDef | None = None):
    """One firmware-mode run: (setup, trace, record).

    impl: "python" or "c" (the controller in run_loop), or "native" (the whole loop in C: analysis/native_loop,
    equal to "c" tick for tick). inject: run_loop's inject(k, inputs) callable, or a native_loop.TickFaults (the
    sensor faults every impl can run; "native" refuses a callable, which it cannot represent). fault: a hardware
    fault as written (`mrseat sim --fault`, an envelope's [faults.NAME]), its window counted from this run's
    impact tick; hardware: one already placed on the ticks (not both). The record gains "fault" (the fault as
    written, None without one) and, with a hardware fault, "hardware" (its model's summary: ticks, reading
    errors), as the campaign's records have them."""
    from ..control.impl import make_controller
    from .native_loop import NativeLoopError, TickFaults, run as run_native

    if hardware is not None and fault is not None:
        raise ValueError("give a hardware fault as written (fault) or placed on the ticks (hardware), not both")
    if impl == "native" and inject is not None and not isinstance(inject, TickFaults):
        raise NativeLoopError("a fault injected by a Python callable cannot be represented in the native loop; "
                              "give it as native_loop.TickFaults (stuck, NaN burst, lost or corrupt frames, "
                              "VEHICLE sink rate) or run --impl c")
    if impl == "native" and (hardware is not None or fault is not None):
        kind = hardware.kind if hardware is not None else fault.kind if fault is not None else ""
        raise NativeLoopError(f"a {kind} fault (analysis.hardware: the plant's coil, supply or sensors) "
                              "is modelled in run_loop, not in the native loop; run --impl c")
    fw, params, lut = prepare(scenario, controller, settings, current_A, overrides, config, vehicle)
    tick_s = 1.0 / float(params.ctl_rate_hz)
    if fault is not None:
        hardware = fault.hardware(impact_tick(fw, tick_s), tick_s, max_after_impact_s)
    if impl == "native":
        trace = run_native(fw, params, lut, settings, tick_s, max_after_impact_s, inject, config)
    else:
        ctl = make_controller(impl, params, lut, config)
        injector = inject.injector() if isinstance(inject, TickFaults) else inject
        trace = run_loop(fw, ctl, settings, tick_s, max_after_impact_s, injector, config, hardware)
    rec = record(fw, trace, settings, impl)
    if fault is not None:
        rec["fault"] = dict(fault.describe(), table=fault.campaign_table())
    elif hardware is not None:
        rec["fault"] = {"kind": hardware.kind}
    else:
        rec["fault"] = None
    if trace.hardware is not None:
        rec["hardware"] = trace.hardware
    return fw, trace, rec
