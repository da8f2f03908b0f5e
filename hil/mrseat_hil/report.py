"""The campaign report (Markdown): the criteria, a summary table, the checks, one plot per run."""
from __future__ import annotations

from pathlib import Path
from typing import Any

from mrseat.physics.injury import load_criteria
from mrseat.units import G, INCH


def _f(value: Any, fmt: str, scale: float = 1.0) -> str:
    if value is None:
        return "–"
    return format(value * scale, fmt)


def _criteria_lines() -> list[str]:
    c = load_criteria()
    return [
        "| region | criterion (SPEC §5) |", "|---|---|",
        f"| pelvis | AIS 2 above {c.pelvis_moderate_peak_ms2 / G:.0f} g; "
        f"AIS 4 above {c.pelvis_severe_level_ms2 / G:.0f} g "
        f"for more than {1e3 * c.pelvis_severe_duration_s:.0f} ms |",
        f"| chest | AIS 4 above {c.chest_low_level_ms2 / G:.0f} g for {1e3 * c.chest_low_duration_s:.0f} ms or "
        f"{c.chest_high_level_ms2 / G:.0f} g for {1e3 * c.chest_high_duration_s:.0f} ms |",
        f"| lumbar | AIS 4 above {c.lumbar_sustained_level_N / 1e3:.2f} kN "
        f"for {1e3 * c.lumbar_sustained_duration_s:.0f} ms "
        f"or a peak above {c.lumbar_peak_N / 1e3:.2f} kN |",
        f"| head | HIC15: AIS 2 above {c.hic_moderate:.0f}, AIS 4 above {c.hic_severe:.0f} |",
    ]


def _max_ais(rec: dict[str, Any]) -> str:
    levels = [v for v in rec.get("ais", {}).values() if v is not None]
    return str(max(levels)) if levels else "–"


def _delta(r: dict[str, Any], key: str, fmt: str, scale: float = 1.0) -> str:
    """A run's value of `key`, then its difference from the fault-free run of its scheme."""
    value = _f(r.get(key), fmt, scale)
    base = r.get("against_baseline")
    if base is None or base["difference"].get(key) is None:
        return value
    return f"{value} ({format(base['difference'][key] * scale, '+' + fmt)})"


def _safe_state(r: dict[str, Any]) -> str:
    """What the seat did once the fault was seen: measured (the duty after detection, the final mode), then the
    expectation's words for the fallback."""
    o = r["outcome"]
    parts = []
    duty = o.get("duty_after_detection_max")
    if duty is not None:
        parts.append("H-bridge off (duty 0) from detection" if duty == 0.0 else f"duty up to {duty:.2f} after it")
    parts.append(o["final_mode"])
    fallback = r.get("expectation", {}).get("fallback")
    if fallback:
        parts.append(fallback)
    return "; ".join(parts)


def _detection(r: dict[str, Any]) -> str:
    o = r["outcome"]
    if not o["faults"]:
        return "no fault bit"
    first = o.get("first_fault_after_start_s")
    text = f"{', '.join(o['faults'])} after {_f(first, '.1f', 1e3)} ms" if first is not None else ", ".join(o["faults"])
    within = r.get("expectation", {}).get("within_s")
    if within is not None:
        text += f" (bound {within * 1e3:.2f} ms)"
    seen = o.get("bench_saw_first_fault_after_start_s")
    if first is not None and seen is not None and seen != first:
        text += f"; STATUS reached the bench after {seen * 1e3:.1f} ms"
    return text


def _fault_lines(runs: list[dict[str, Any]]) -> list[str]:
    """Every faulty run but sensor drift: the fault, its detection, the safe state and what the occupant gets,
    against the fault-free run of the same scheme; then the sensor drifts with the reading error they cause."""
    faulty = [r for r in runs if "error" not in r and "fault" in r and "outcome" in r]
    drift = [r for r in faulty if r["fault"]["kind"] == "sensor-drift"]
    others = [r for r in faulty if r["fault"]["kind"] != "sensor-drift"]
    lines: list[str] = []
    spine = any(r.get("lumbar_peak_N") is not None for r in faulty)  # a rigid payload has no lumbar load
    if others:
        lines += ["## Faults: detection, safe state, consequence", "",
                  "Detection: the first expected fault bit, from the fault's start, as the controller reported it "
                  "(its STATUS, read at its transmitter when the node runs in this process). Consequence: the run's "
                  "value, in brackets its difference from the fault-free run of the same scheme "
                  f"({', '.join(sorted({r['against_baseline']['baseline'] for r in others if 'against_baseline' in r})) or 'none'}).",
                  "",
                  "| run | fault | detection | safe state | stroke in | end stop (contact speed) | peak load kN "
                  "| pelvis g |" + (" lumbar kN |" if spine else "") + " occupant gets | met |",
                  "|---|---|---|---|---|---|---|---|" + ("---|" if spine else "") + "---|---|"]
        for r in others:
            occupant = r.get("expectation", {}).get("occupant") or "–"
            end_stop = (f"**yes** ({r['end_stop_contact_speed_m_s']:.2f} m/s)" if r["end_stop_impact"] and
                        r.get("end_stop_contact_speed_m_s") is not None else ("**yes**" if r["end_stop_impact"] else "no"))
            lines.append(
                f"| {r['name']} | {r['fault']['description']} | {_detection(r)} | {_safe_state(r)} "
                f"| {_delta(r, 'stroke_m', '.2f', 1 / INCH)} | {end_stop} "
                f"| {_delta(r, 'peak_stroking_load_N', '.2f', 1e-3)} | {_delta(r, 'pelvis_peak_g', '.1f')} |"
                + (f" {_delta(r, 'lumbar_peak_N', '.2f', 1e-3)} |" if spine else "")
                + f" {occupant} | {'yes' if r['expected_outcome_met'] else '**NO**'} |")
        lines.append("")
    if drift:
        lines += ["## Sensor drift: reading error and what it causes", "",
                  "Reading error: the drifted reading minus the truth (largest magnitude over the run, before the "
                  "sensor noise). Stroke and peak load: the run's value and its difference from the fault-free run "
                  "of the same scheme.", "",
                  "| run | scheme | drift | load error N | stroke error mm | faults | stroke in | peak load kN "
                  "| pelvis g | occupant gets |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in drift:
            error = {k: v for k, v in r.get("sensor_error", {}).items() if v}  # the drifting signal's
            lines.append(
                f"| {r['name']} | {r['scheme']} | {r['fault']['description']} | {_f(error.get('load_N'), '+.0f')} "
                f"| {_f(error.get('stroke_m'), '+.2f', 1e3)} | {', '.join(r['outcome']['faults']) or 'none'} "
                f"| {_delta(r, 'stroke_m', '.2f', 1 / INCH)} | {_delta(r, 'peak_stroking_load_N', '.2f', 1e-3)} "
                f"| {_delta(r, 'pelvis_peak_g', '.1f')} | {r.get('expectation', {}).get('occupant') or '–'} |")
        lines.append("")
    return lines


def write_report(out: Path, results: dict[str, Any]) -> Path:
    head, runs = results["campaign"], results["runs"]
    lines = [f"# Campaign {head['name']}", "", head["description"], "",
             f"- file: `{head['file']}`; scenario `{head['scenario']}`; "
             f"controller `{head['impl']}` on bus `{head['bus']}`",
             f"- {head['runs']} runs in {head['wall_s']:.1f} s wall ({head['workers']} worker(s)) on "
             f"{head['machine']['cpu_model']} ({head['machine']['cpu_count']} CPUs), {head['date']}",
             f"- errors: {head['errors']}; checks passed: {'yes' if head['checks_passed'] else 'NO'}"
             + (f"; expected outcomes met: {head['expected_outcomes_met']}/{head['expected_outcomes']}"
                if head["expected_outcomes"] else ""), ""]
    lines += ["## Criteria", ""] + _criteria_lines() + [""]
    lines += ["## Summary", "",
              "| run | scheme | stroke in (of usable) | end stop | peak load kN | mean load kN | pelvis g | chest g "
              "| lumbar kN | lumbar >3.8 kN ms | HIC15 | DRI | max AIS | faults | final mode "
              "| frames sent/lost/corrupt |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        if "error" in r:
            lines.append(f"| {r['name']} | {r['scheme']} | **error**: {r['error']} |" + " |" * 13)
            continue
        usable = r["inputs"]["stroke_m"]
        faults = ", ".join(r.get("outcome", {}).get("faults", [])) if "outcome" in r else (
            f"0x{r['fault_codes']:03x}" if r["fault_codes"] else "none")
        lines.append(
            f"| {r['name']} | {r['scheme']} "
            f"| {_f(r['stroke_m'], '.2f', 1 / INCH)} ({_f(r['stroke_m'] / usable, '.0%')}) "
            f"| {'**yes**' if r['end_stop_impact'] else 'no'} | {_f(r['peak_stroking_load_N'], '.2f', 1e-3)} "
            f"| {_f(r['load_after_5ms']['mean_N'], '.2f', 1e-3)} | {_f(r['pelvis_peak_g'], '.1f')} "
            f"| {_f(r['chest_peak_g'], '.1f')} | {_f(r['lumbar_peak_N'], '.2f', 1e-3)} "
            f"| {_f(r.get('lumbar_time_above_3800N_s'), '.1f', 1e3)} | {_f(r['hic15'], '.0f')} | {_f(r['dri'], '.1f')} "
            f"| {_max_ais(r)} | {faults or 'none'} | {r['final_mode']} "
            f"| {r['frames_sent']}/{r['frames_lost']}/{r['frames_corrupt']} |")
    lines.append("")
    expected = [r for r in runs if "expected_outcome_met" in r]
    if expected:
        lines += ["## Expected outcomes", "",
                  "| run | fault injected | expected | outcome | met |", "|---|---|---|---|---|"]
        for r in expected:
            lines.append(f"| {r['name']} | {r.get('fault', {}).get('description', 'none')} | {r['expected_outcome']} "
                         f"| {r['outcome']['summary']}; faults {', '.join(r['outcome']['faults']) or 'none'}, "
                         f"ends {r['outcome']['final_mode']}, stroke {r['stroke_m'] / INCH:.2f} in "
                         f"| {'yes' if r['expected_outcome_met'] else '**NO**'} |")
        lines.append("")
    lines += _fault_lines(runs)
    if head["checks"]:
        lines += ["## Checks", ""]
        for c in head["checks"]:
            mark = "passed" if c["passed"] else "**FAILED**"
            values = ", ".join(f"{k} {v:.2f}" for k, v in c.get("values", {}).items())
            extra = f" (ratio {c['ratio']:.2f}, allowed ≤ {c['ratio_max']:.2f})" if "ratio" in c else ""
            lines.append(f"- {c['description']}: {mark}{extra}. {values}"
                         + (f" Failing: {', '.join(c['failing'])}." if c.get("failing") else ""))
        lines.append("")
    timing = [r for r in runs if r.get("real_time_factor")]
    if timing:
        rtf = sorted(r["real_time_factor"] for r in timing)
        lines += ["## Speed", "",
                  "Lockstep real-time factor per run (simulated time / wall time, plant and controller "
                  f"together): min {rtf[0]:.2f}, median {rtf[len(rtf) // 2]:.2f}, max {rtf[-1]:.2f}.", ""]
    lines += ["## Plots", ""]
    for r in runs:
        if "error" not in r and (out / r["name"] / "plot.png").is_file():
            lines += [f"### {r['name']}", "", f"![{r['name']}]({r['name']}/plot.png)", "",
                      f"Files: [trace.csv]({r['name']}/trace.csv), [ticks.csv]({r['name']}/ticks.csv), "
                      f"[can.blf]({r['name']}/can.blf), [record.json]({r['name']}/record.json)", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
