"""`mrseat verify pil`: processor in the loop. One drop-tower case runs with the Cortex-M4 image under QEMU and
with the host C build; their ticks are compared one by one; a parameter is set and read back over MAVLink,
an out-of-range value is tried; and the image's own step profile gives the instructions per control step.

Instructions are counted with QEMU's -icount (shift 0: the virtual clock advances 1 ns per instruction):
the image reads SysTick (168 MHz in QEMU's netduinoplus2) around every mrs_node_step and keeps a histogram
(port/stm32f405/mrs_profile.c), read afterwards through the QEMU monitor. One SysTick count is
1e9 / 168e6 = 5.95 instructions: that is the resolution of the figures.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from mrseat.analysis.firmware import prepare, run_loop
from mrseat.control.impl import make_controller
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import build
from mrseat.units import INCH, LB

from .link import PlantLink
from .qemu import QemuNode

CASE = {"payload_mass": 340 * LB, "drop_height": 35 * INCH}
SCHEME = "ttc"
INSTRUCTIONS_GOAL = 3000
CURRENT_TOLERANCE_A = 1e-6  # back-to-back tolerance: the same float32 arithmetic (-ffp-contract=off) on both
ROUNDTRIP_PARAM = "FF_G1"


def _mavlink_checks(port: int, params) -> dict[str, Any]:
    """Set and read back a parameter, then try an out-of-range value (mrseat.link.mavlink)."""
    from mrseat.control.params import load_metadata
    from mrseat.link.mavlink import ParamLink

    meta = {m.name: m for m in load_metadata()}[ROUNDTRIP_PARAM]
    old = float(getattr(params, ROUNDTRIP_PARAM.lower()))
    new = float(np.float32(min(float(meta.max), old + 0.25)))
    with ParamLink(f"tcp:127.0.0.1:{port}") as link:
        accepted, echoed, _ = link.set(ROUNDTRIP_PARAM, new)
        read_back = link.get(ROUNDTRIP_PARAM)
        roundtrip = bool(accepted and echoed == new and read_back == new)
        too_big = float(meta.max) * 2.0 + 1.0
        refused_ok, refused_echo, text = link.set(ROUNDTRIP_PARAM, too_big)
        rejected = bool(not refused_ok and refused_echo == read_back and link.get(ROUNDTRIP_PARAM) == read_back)
        link.set(ROUNDTRIP_PARAM, old)
        build_id = link.build_id().hex()
    return {"param_roundtrip": roundtrip, "out_of_range_rejected": rejected, "out_of_range_statustext": text,
            "param": ROUNDTRIP_PARAM, "set_to": new, "tried": too_big, "build_id": build_id}


def verify_pil(workdir: Path | None = None, max_after_impact_s: float | None = None) -> dict[str, Any]:
    settings = load_step_settings()
    scenario = build("drop-tower", CASE)
    fw, params, lut = prepare(scenario, SCHEME, settings)
    tick_s = 1.0 / float(params.ctl_rate_hz)
    host = run_loop(fw, make_controller("c", params, lut), settings, tick_s, max_after_impact_s)
    workdir = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="mrseat-pil-"))
    node = QemuNode(params, lut, workdir, icount_shift=0)
    try:
        bus = node.open_plant_bus()
        link = PlantLink(bus, tick_s, 2.0, None)
        started = time.perf_counter()
        image = run_loop(fw, link, settings, tick_s, max_after_impact_s)
        wall = time.perf_counter() - started
        bus.shutdown()
        profile = node.read_profile()
        mavlink = _mavlink_checks(node.mavlink_port, params)
    finally:
        node.stop()
    n = min(len(host.tick_t_s), len(image.tick_t_s))
    current = np.abs(image.ticks["current_cmd_A"][:n] - host.ticks["current_cmd_A"][:n])
    duty = np.abs(image.ticks["duty"][:n] - host.ticks["duty"][:n])
    report = {
        "ticks": int(n), "ticks_host": len(host.tick_t_s), "ticks_image": len(image.tick_t_s),
        "max_abs_current_diff_A": float(current.max()) if n else None,
        "max_abs_duty_diff": float(duty.max()) if n else None,
        "mode_mismatches": int(np.sum(image.ticks["mode"][:n] != host.ticks["mode"][:n])),
        "fault_mismatches": int(np.sum(image.ticks["faults"][:n] != host.ticks["faults"][:n])),
        "frames_lost": link.stats.frames_lost, "frames_late": link.stats.frames_late,
        "param_roundtrip": mavlink["param_roundtrip"], "out_of_range_rejected": mavlink["out_of_range_rejected"],
        "instructions_per_step_max": profile["instructions_max"],
        "instructions_per_step_median": profile["instructions_median"],
        "instructions_per_step_min": profile["instructions_min"],
        "instructions_per_step_mean": profile["instructions_mean"],
        "instructions_resolution": profile["resolution_instructions"],
        "instructions_method": profile["method"], "profiled_steps": profile["steps"],
        "mavlink": mavlink, "real_time_factor": n * tick_s / wall if wall > 0 else None,
        "case": {"scenario": "drop-tower", "payload_lb": 340, "drop_height_in": 35, "scheme": SCHEME},
    }
    report["pass"] = bool(
        n >= 200 and report["ticks_host"] == report["ticks_image"] and current.max() <= CURRENT_TOLERANCE_A
        and report["mode_mismatches"] == 0 and report["fault_mismatches"] == 0 and report["param_roundtrip"]
        and report["out_of_range_rejected"] and profile["instructions_max"] is not None
        and profile["instructions_max"] <= INSTRUCTIONS_GOAL)
    return report
