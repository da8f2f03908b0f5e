"""Force-feedback gain tuning (issue 3, `mrseat tune gains`): choose G1 (A/kN) and G2 (A/(kN s)) of the CSLC
loop on simulated firmware-mode drops.

Objective, per drop, on the stroking load from 5 ms after the impact to the stop, with e = (load - F_DL) / F_DL:
    J = rms(e) + 0.5 max(0, max e) + 0.02 x (zero crossings of e per 10 ms) + 10 x (end-stop impact)
i.e. load flatness, no overshoot, no oscillation (chatter), and the stroke kept within the device. The
gains minimise the mean J over the drops; every pair is reported so the choice can be checked.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..physics.integrate import StepSettings
from ..physics.scenarios import build
from .firmware import simulate_firmware

# the drops each scenario's gains are tuned on (`mrseat tune gains --scenario`)
GAIN_CASES: dict[str, list[tuple[str, dict[str, float]]]] = {
    "drop-tower": [("drop-tower", {"payload_mass": 108.86, "drop_height": 0.889}),
                   ("drop-tower", {"payload_mass": 154.22, "drop_height": 1.524})],
    "sled": [("sled", {"pulse_g": 30.0, "pulse_dv": 9.56}), ("sled", {"pulse_g": 40.0, "pulse_dv": 12.72})],
    "sink-rate": [("sink-rate", {"v0": 6.0}), ("sink-rate", {"v0": 10.0})],
    "far-27-562": [("far-27-562", {})],
}
G1_GRID_A_PER_KN = (0.25, 0.5, 0.75, 1.0, 1.5)
G2_GRID_A_PER_KN_S = (0.0, 1.5, 10.0, 100.0)


@dataclass(frozen=True)
class GainScore:
    g1: float
    g2: float
    objective: float
    ripple: float
    overshoot: float
    crossings_per_10ms: float
    end_stop_impacts: int


def drop_objective(t_s: np.ndarray, load_N: np.ndarray, limit_N: float, t_stop_s: float,
                   end_stop_impact: bool) -> tuple[float, float, float, float]:
    """(J, ripple, overshoot, crossings per 10 ms) of one drop; see the module docstring."""
    window = (t_s >= 0.005) & (t_s <= t_stop_s)
    if window.sum() < 3:
        return 10.0 * end_stop_impact, 0.0, 0.0, 0.0
    error = (load_N[window] - limit_N) / limit_N
    ripple = float(np.sqrt(np.mean(error ** 2)))
    overshoot = float(max(0.0, error.max()))
    crossings = int(np.count_nonzero(np.diff(np.sign(error)) != 0))
    duration = float(t_s[window][-1] - t_s[window][0])
    per_10ms = crossings / max(duration / 0.01, 1e-9)
    return ripple + 0.5 * overshoot + 0.02 * per_10ms + 10.0 * end_stop_impact, ripple, overshoot, per_10ms


def score(g1: float, g2: float, cases: list[tuple[str, dict]], settings: StepSettings, impl: str = "c",
          config: Path | None = None) -> GainScore:
    parts = []
    for scenario_name, overrides in cases:
        scenario = build(scenario_name, overrides, config)
        _, trace, record = simulate_firmware(scenario, "cslc", impl, settings, overrides={"FF_G1": g1, "FF_G2": g2},
                                             config=config)
        after = trace.t_s >= 0.0
        load = trace.signals["damper_N"][after] + trace.signals["accumulator_N"][after]
        parts.append(drop_objective(trace.t_s[after], load, scenario.limit_load_N, record["t_stop_s"],
                                    record["end_stop_impact"]) + (record["end_stop_impact"],))
    parts_array = np.array(parts, dtype=float)
    mean = parts_array.mean(axis=0)
    return GainScore(g1, g2, float(mean[0]), float(mean[1]), float(mean[2]), float(mean[3]),
                     int(parts_array[:, 4].sum()))


def tune(cases: list[tuple[str, dict]], settings: StepSettings, g1_grid=G1_GRID_A_PER_KN, g2_grid=G2_GRID_A_PER_KN_S,
         impl: str = "c", config: Path | None = None) -> tuple[GainScore, list[GainScore]]:
    """Every (G1, G2) of the grid scored on every case; the best and the whole table."""
    table = [score(g1, g2, cases, settings, impl, config) for g1, g2 in itertools.product(g1_grid, g2_grid)]
    return min(table, key=lambda s: s.objective), table
