"""report.md of an envelope run, with its plots: P(AIS >= 2) and >= 4 per region and the end-stop probability
over each sampled axis (binned), stroke-margin and peak-load histograms, the worst drops with their replay."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .drop import REGIONS, DropSpec

BINS = 8


def _axis_values(specs: list[DropSpec], name: str) -> np.ndarray | None:
    values = [s.inputs.get(name) for s in specs]
    if not values or any(not isinstance(v, (int, float)) for v in values):  # no drop ran: nothing to bin
        return None
    array = np.array(values, dtype=float)
    return array if np.ptp(array) > 0 else None


def _p(value: float | None, digits: int = 4) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _by_fault(groups: dict[str, Any]) -> list[str]:
    """The results per value of the fault axis: what each injected fault costs against "none"."""
    lines = ["## Results by fault", "",
             "| fault | kind | drops | failed | P(end stop) | worst pelvis g | P(AIS >= 2), any region | "
             "fault bits latched (share of drops) |", "|---|---|---|---|---|---|---|---|"]
    for name, g in groups.items():
        bits = ", ".join(f"{bit} {share:.2f}" for bit, share in g["faults"].items()) or "none"
        worst = "n/a" if g["worst_pelvis_g"] is None else f"{g['worst_pelvis_g']:.2f}"
        lines.append(f"| {name} | {g['kind'] or '-'} | {g['drops']} | {g['failed']} | {_p(g['p_end_stop'])} | "
                     f"{worst} | {_p(g['p_ais2_any'])} | {bits} |")
    return lines + [""]


def write_report(out_dir: Path, summary: dict[str, Any], specs: list[DropSpec],
                 results: list[dict[str, Any]]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [i for i, r in enumerate(results) if "metrics" in r]
    metrics = [results[i]["metrics"] for i in ok]
    figures = []
    axes = [a for a in summary["envelope"]["axes"] if _axis_values([specs[i] for i in ok], a) is not None]
    if metrics and axes:
        fig, grid = plt.subplots(len(axes), 2, figsize=(10, 2.8 * len(axes)), squeeze=False)
        for row, name in enumerate(axes):
            x = _axis_values([specs[i] for i in ok], name)
            assert x is not None
            edges = np.linspace(x.min(), x.max(), BINS + 1)
            which = np.clip(np.digitize(x, edges) - 1, 0, BINS - 1)
            centres = 0.5 * (edges[1:] + edges[:-1])
            for col, level in enumerate((2, 4)):
                ax = grid[row][col]
                for region in REGIONS:
                    ais = [m[f"ais_{region}"] for m in metrics]
                    if all(a is None for a in ais):
                        continue
                    hit = np.array([a is not None and a >= level for a in ais], dtype=float)
                    p = [hit[which == b].mean() if np.any(which == b) else np.nan for b in range(BINS)]
                    ax.plot(centres, p, marker="o", label=region)
                end = np.array([bool(m["end_stop_impact"]) for m in metrics], dtype=float)
                ax.plot(centres, [end[which == b].mean() if np.any(which == b) else np.nan for b in range(BINS)],
                        "k--", label="end stop")
                ax.set_xlabel(name)
                ax.set_ylabel(f"P(AIS >= {level})")
                ax.set_ylim(-0.05, 1.05)
                ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out_dir / "p_ais.png", dpi=90)
        plt.close(fig)
        figures.append(("Probability of AIS >= 2 and >= 4 per region, and of an end-stop impact, over each sampled "
                        "axis (drops binned)", "p_ais.png"))
    if metrics:
        fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.2))
        a.hist([m["stroke_margin_m"] * 1e3 for m in metrics], bins=30)
        a.set_xlabel("stroke margin (usable stroke - peak stroke), mm")
        a.set_ylabel("drops")
        b.hist([m["peak_stroking_load_N"] / 1e3 for m in metrics], bins=30)
        b.set_xlabel("peak stroking load, kN")
        fig.tight_layout()
        fig.savefig(out_dir / "histograms.png", dpi=90)
        plt.close(fig)
        figures.append(("Stroke margin and peak stroking load", "histograms.png"))
    env = summary["envelope"]
    lines = [f"# Envelope {env['name']}", "", env["description"], "",
             f"- file `{env['file']}`, scenario {env['scenario']}, controller {env['controller']}, impl "
             f"{summary['impl']}",
             f"- {summary['drops']} drops ({env['sampling']}, seed {env['seed']}), {summary['failed']} failed, "
             f"{summary['workers']} workers, {summary['drops_per_min']:.1f} drops/min",
             f"- digest `{summary['digest']}`", "",
             "| region | P(AIS >= 2) | P(AIS >= 4) |", "|---|---|---|"]
    for region in REGIONS:
        p2, p4 = summary["p_ais2"][region], summary["p_ais4"][region]
        lines.append(f"| {region} | {'n/a' if p2 is None else f'{p2:.4f}'} | {'n/a' if p4 is None else f'{p4:.4f}'} |")
    p_end = summary["p_end_stop"]
    lines += ["", f"P(end-stop impact) = {'n/a' if p_end is None else f'{p_end:.4f}'}", ""]
    if summary.get("by_fault"):
        lines += _by_fault(summary["by_fault"])
    for caption, name in figures:
        lines += [f"![{caption}]({name})", "", f"*{caption}*", ""]
    lines += ["## Worst drops", ""]
    for w in summary["worst"]:
        m = w["metrics"]
        lines += [f"- drop {w['index']}: AIS pelvis {m['ais_pelvis']} chest {m['ais_chest']} lumbar "
                  f"{m['ais_lumbar']} head {m['ais_head']}, end stop {'yes' if m['end_stop_impact'] else 'no'}, "
                  f"pelvis {m['pelvis_peak_g']:.1f} g"
                  + ("" if w["replay_exact"] else f" (replay omits {', '.join(w['replay_missing'])})"),
                  f"  `{w['replay']}`"]
        if "fault" in w:
            lines.append(f"  fault {w['fault']['name']} (the replay's --fault; the campaign's keys): `{w['fault']['campaign_table']}`")
    if summary["failures"]:
        lines += ["", "## Failed drops", ""] + [f"- drop {f['index']}: {f['error']}" for f in summary["failures"]]
    lines += ["", "## Definitions", "", "```", summary["definitions"], "```", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path
