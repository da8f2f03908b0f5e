"""Force-velocity curves of an absorber for each force law (empirical, BPM, modified BPM), as one PNG.

The force drawn is the plant's damper force (SPEC §1.1: (F_V + F_MR) |tanh(psi V)|, plus seal friction), so the
curves are what the simulations use, at the coil currents 0, 1.1, ..., 5.5 A.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .config import load_named
from .physics.absorber import ABSORBER_MODELS, Device, load_device

CURRENTS_A = (0.0, 1.1, 2.2, 3.3, 4.4, 5.5)
MAX_SPEED_M_S = 8.0
TITLES = {"empirical": "Empirical fit (SPEC §1.1)", "bpm": "BPM (SPEC §1.2)", "bpm-modified": "Modified BPM"}


def _has_empirical_fit(device: str, config: Path | None) -> bool:
    return load_named(f"absorbers/{device}.toml", config).has("empirical")


def _summary(dev: Device) -> dict:
    """Passive force and dynamic range at 8 m/s, yield force at the maximum current."""
    passive = float(dev.law.viscous_force_N(MAX_SPEED_M_S))
    max_yield = dev.law.max_yield_force_N
    return {
        "passive_force_at_8_m_s_N": round(passive, 1),
        "max_current_A": dev.law.max_current_A,
        "yield_force_at_max_current_N": round(max_yield, 1),
        "dynamic_range_at_8_m_s": round((passive + max_yield) / passive, 3),
    }


def _draw_panel(ax, dev: Device, speeds_m_s: np.ndarray) -> None:
    for current in CURRENTS_A:
        force = dev.damper_force_N(speeds_m_s, dev.law.yield_force_N(current))
        ax.plot(speeds_m_s, force / 1e3, label=f"{current:.1f} A")
    ax.grid(True, alpha=0.3)
    ax.legend(title="coil current", fontsize=8)


def plot_curves(device: str, out_path, config: Path | None = None) -> dict:
    """Draw force against piston speed for the three force laws side by side; return a summary per model."""
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    speeds = np.linspace(0.0, MAX_SPEED_M_S, 161)

    fig = Figure(figsize=(15, 4.8), layout="constrained")
    FigureCanvasAgg(fig)  # Agg: draws to a file, needs no display
    axes = fig.subplots(1, len(ABSORBER_MODELS), sharey=True)
    models: dict[str, dict | None] = {}
    for ax, model in zip(axes, ABSORBER_MODELS, strict=True):
        ax.set_title(TITLES[model])
        ax.set_xlabel("piston speed [m/s]")
        ax.set_xlim(0.0, MAX_SPEED_M_S)
        if model == "empirical" and not _has_empirical_fit(device, config):
            ax.text(0.5, 0.5, "no empirical fit\nfor this device", transform=ax.transAxes, ha="center", va="center")
            models[model] = None
            continue
        dev = load_device(device, model, config)
        _draw_panel(ax, dev, speeds)
        models[model] = _summary(dev)
    axes[0].set_ylabel("stroking load [kN]")
    axes[0].set_ylim(bottom=0.0)
    fig.suptitle(f"Absorber '{device}': force against velocity")
    fig.savefig(out_path, dpi=120)
    return {"device": device, "out_path": str(out_path), "models": models}
