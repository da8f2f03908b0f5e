"""A design of the front written as a device file of config/absorbers/ (a [bpm] device, default model bpm), so that
`mrseat sim --device NAME`, `mrseat absorber curves --device NAME`, the sweep, codegen and the other tools load it
through physics.absorber.load_device like the shipped ones.

From the design: the BPM geometry (coils, L_a, L_c, d, d_c, D_in, rod, roughness), the turns N and the current
range: current_max is the current the magnetic circuit needs for the design's yield stress (F_MR,max of the file is
then the design's F_MR), or the coil current limit if one was given and is higher. Carried over from the base
device, unchanged, and marked so in the file: the fluid, the steel/fluid operating fields, the coil (resistance,
inductance, bus voltage, field lag: its winding is not designed here), the end stop, the accumulator and the seal
friction.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from ..config import config_dir, load_named
from ..physics.absorber import load_device
from .model import Basis, DesignInputError

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")
RESERVED = ("bpm_losses",)
_CARRIED = ("coil", "end_stop", "accumulator", "seal_friction")


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'


def device_path(name: str, config: Path | None = None) -> Path:
    if not NAME_PATTERN.match(name) or name in RESERVED or name.startswith("fluid_"):
        raise DesignInputError("--write-device", f"{name!r}: a device name is 1-64 letters, digits, '-' or '_' "
                                                 "(not bpm_losses or fluid_*)")
    return (config or config_dir()) / "absorbers" / f"{name}.toml"


def device_text(name: str, point: dict[str, Any], basis: Basis, current_limit_A: float | None, model: str,
                speed_m_s: float, config: Path | None = None) -> str:
    """The TOML of the device (comments say what is designed and what is carried over)."""
    base = load_named(f"absorbers/{basis.base_device}.toml", config)
    bpm = base.sub("bpm")
    description = (f"designed MREA: {point['coils']} coils, eps {point['eps_N']:.0f} N "
                   f"(mrseat design pareto, base {basis.base_device})")
    current_max = point["current_A"] if current_limit_A is None else max(point["current_A"], current_limit_A)
    lines = [
        f"# Written by `mrseat design pareto --write-device {name}` (docs/DESIGN.md): the design of the",
        f"# epsilon-constraint front at eps = {point['eps_N']:.0f} N, {point['coils']} coils ({model} model, F_V at "
        f"{speed_m_s:g} m/s = {point['F_V_N']:.1f} N,",
        f"# F_MR at {basis.yield_stress_Pa / 1e3:g} kPa = {point['F_MR_N']:.1f} N, current limit "
        f"{'none' if current_limit_A is None else f'{current_limit_A:g} A'}).",
        f"# Carried over from the base device {basis.base_device!r} unchanged: the fluid, the operating fields, "
        "[coil], [end_stop],",
        "# [accumulator] and [seal_friction] (the winding and the housing are not designed by the study).",
        f"name = {_toml_value(name)}",
        f"description = {_toml_value(description)}",
        'default_model = "bpm"',
        f"tanh_sharpness_s_per_m = {_toml_value(base.number('tanh_sharpness_s_per_m', 1.0, 1e5))}",
        "",
        "[bpm]",
        "# designed (SI)",
        f"coils = {int(point['coils'])}",
        f"active_length = {_toml_value(point['active_length_m'])}",
        f"coil_length = {_toml_value(point['coil_length_m'])}",
        f"gap = {_toml_value(point['gap_m'])}",
        f"coil_gap = {_toml_value(point['coil_gap_m'])}",
        f"bore = {_toml_value(point['bore_m'])}",
        f"rod_diameter = {_toml_value(point['rod_m'])}",
        f"roughness = {_toml_value(basis.roughness_m)}",
        f"turns_per_coil = {int(point['turns'])}",
        "# the current the magnetic circuit needs for the design yield stress (or the current limit, if higher)",
        f"current_max = {_toml_value(float(current_max))}",
        f"# carried over from {basis.base_device}",
        f"fluid = {_toml_value(bpm.string('fluid'))}",
        f"operating_steel_field = {_toml_value(basis.operating_steel_field_A_per_m)}",
        f"operating_fluid_field = {_toml_value(basis.operating_fluid_field_A_per_m)}",
    ]
    for section in _CARRIED:
        lines += ["", f"[{section}]", f"# carried over from {basis.base_device}"]
        for key, value in base.sub(section).data.items():
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def write_device(name: str, point: dict[str, Any], basis: Basis, current_limit_A: float | None, model: str,
                 speed_m_s: float, config: Path | None = None, overwrite: bool = False) -> Path:
    """Write config/absorbers/NAME.toml and load it back (the file must be a device every tool accepts)."""
    path = device_path(name, config)
    if name == basis.base_device:
        raise DesignInputError("--write-device", f"{name!r} is the base device; choose another name")
    if path.exists() and not overwrite:
        raise DesignInputError("--write-device", f"{path} exists; pass --overwrite to replace it")
    text = device_text(name, point, basis, current_limit_A, model, speed_m_s, config)
    path.parent.mkdir(parents=True, exist_ok=True)
    previous = path.read_text() if path.exists() else None
    path.write_text(text)
    try:
        load_device(name, None, config)
    except Exception:
        if previous is None:
            path.unlink()
        else:
            path.write_text(previous)
        raise
    return path


__all__ = ["device_path", "device_text", "write_device"]
