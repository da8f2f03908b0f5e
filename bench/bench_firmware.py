"""Issue 3's firmware-mode figures: the drop-tower matrix with the C controller, the CSLC load ripple,
and closed-loop against open-loop TTC under +-10% errors in the estimated drop velocity and mass.

    .venv/bin/python bench/bench_firmware.py [--impl c|python]

Prints the tables and writes bench/results/firmware.json. Not a test: it asserts nothing.
"""
from __future__ import annotations

import argparse
import itertools
import json
import time
from datetime import datetime, timezone
from pathlib import Path

from mrseat.analysis.firmware import simulate_firmware
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import build
from mrseat.units import INCH, LB

from machine import machine  # bench/machine.py

CASES = [(240, 35), (240, 60), (340, 35), (340, 60)]  # payload lb, drop height in (SPEC §3)


def drop(impl, controller, mass_lb, height_in, settings, vehicle=None, overrides=None):
    scenario = build("drop-tower", {"payload_mass": mass_lb * LB, "drop_height": height_in * INCH})
    _, _, record = simulate_firmware(scenario, controller, impl, settings, overrides=overrides or {},
                                     vehicle=vehicle)
    return scenario, record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--impl", default="c", choices=("c", "python"))
    args = parser.parse_args()
    settings = load_step_settings()
    started = time.perf_counter()
    matrix = []
    print(f"drop-tower matrix, firmware mode, impl {args.impl} (7 in usable stroke)")
    print(f"{'case':14s} {'scheme':11s} {'stroke in':>9s} {'end stop':>8s} {'v0 est':>7s} {'v0 true':>7s} "
          f"{'load mean kN':>12s} {'ripple rms %':>12s} {'chatter N':>9s}")
    for (mass, height), controller in itertools.product(CASES, ("cslc", "ttc", "oc", "ttc-closed")):
        scenario, r = drop(args.impl, controller, mass, height, settings)
        ripple = r["load_after_5ms"]
        row = {"payload_lb": mass, "height_in": height, "scheme": controller, "stroke_in": r["stroke_m"] / INCH,
               "end_stop_impact": r["end_stop_impact"], "v0_estimate_m_s": r["v0_estimate_m_s"],
               "v0_true_m_s": scenario.v0_m_s, "v0_source": r["v0_source"], "load_mean_N": ripple["mean_N"],
               "load_ripple_rms_N": ripple["ripple_rms_N"], "load_chatter_rms_N": ripple["chatter_rms_N"],
               "load_min_N": ripple["min_N"], "load_max_N": ripple["max_N"],
               "limit_load_N": scenario.limit_load_N, "peak_stroking_load_N": r["peak_stroking_load_N"],
               "final_mode": r["final_mode"], "fault_codes": r["fault_codes"]}
        matrix.append(row)
        print(f"{mass} lb/{height} in  {controller:11s} {row['stroke_in']:9.2f} {str(row['end_stop_impact']):>8s} "
              f"{row['v0_estimate_m_s']:7.3f} {row['v0_true_m_s']:7.3f} {row['load_mean_N'] / 1e3:12.2f} "
              f"{100 * row['load_ripple_rms_N'] / max(row['load_mean_N'], 1):12.1f} {row['load_chatter_rms_N']:9.0f}")

    print("\nTTC with +-10% error in the estimated v0 (VEHICLE sink rate) and mass (EST_MASS_KG):")
    robustness = {}
    for controller in ("ttc", "ttc-closed"):
        strokes = []
        for (mass, height), dv, dm in itertools.product(CASES, (-0.1, 0.0, 0.1), (-0.1, 0.0, 0.1)):
            scenario = build("drop-tower", {"payload_mass": mass * LB, "drop_height": height * INCH})
            total = scenario.inputs["total_mass_kg"]
            _, r = drop(args.impl, controller, mass, height, settings, vehicle=(scenario.v0_m_s * (1 + dv), None),
                        overrides={"EST_MASS_KG": total * (1 + dm)})
            strokes.append({"payload_lb": mass, "height_in": height, "v0_error": dv, "mass_error": dm,
                            "stroke_in": r["stroke_m"] / INCH, "end_stop_impact": r["end_stop_impact"],
                            "ripple_rms_N": r["load_after_5ms"]["ripple_rms_N"],
                            "chatter_rms_N": r["load_after_5ms"]["chatter_rms_N"]})
        values = [s["stroke_in"] for s in strokes]
        mean = sum(values) / len(values)
        spread = (max(values) - min(values)) / 2 / 7.0
        robustness[controller] = {"runs": strokes, "stroke_mean_in": mean, "stroke_min_in": min(values),
                                  "stroke_max_in": max(values), "half_spread_of_stroke": spread,
                                  "end_stop_impacts": sum(s["end_stop_impact"] for s in strokes),
                                  "ripple_rms_max_N": max(s["ripple_rms_N"] for s in strokes),
                                  "chatter_rms_max_N": max(s["chatter_rms_N"] for s in strokes)}
        print(f"  {controller:11s} stroke {min(values):.2f}..{max(values):.2f} in: +-{100 * spread:.1f}% of 7 in, "
              f"end-stop impacts {robustness[controller]['end_stop_impacts']}, "
              f"worst load ripple {robustness[controller]['ripple_rms_max_N']:.0f} N rms, "
              f"worst chatter {robustness[controller]['chatter_rms_max_N']:.0f} N rms")
    out = {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "impl": args.impl,
           "machine": machine(),
           "seconds": time.perf_counter() - started, "matrix": matrix, "robustness": robustness}
    path = Path(__file__).parent / "results" / "firmware.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"\nwritten {path} in {out['seconds']:.0f} s")


if __name__ == "__main__":
    main()
