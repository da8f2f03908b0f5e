"""Controller implementations behind one interface: the Python mirror or the C core (ctypes).

Both take the same parameter values (upper-case names, over the config/params.toml defaults) and the
same lookup table, and answer step(Inputs) -> Outputs.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from . import core
from .lut import Lut
from .params import Params, load_defaults, load_metadata, params_crc

CONTROLLER_IMPLS = ("python", "c")  # make_controller's
# firmware mode's choices: "native" is no controller object but the whole loop compiled with the C core
# (analysis/native_loop, dispatched by analysis/firmware.simulate_firmware), equal to "c" tick for tick
IMPLS = (*CONTROLLER_IMPLS, "native")


def resolve_params(overrides: Mapping[str, Any], config: Path | None = None) -> Params:
    """The defaults of config/params.toml with overrides (upper- or lower-case names)."""
    values = {k.upper(): v for k, v in load_defaults(config).as_dict().items()}
    for key, value in overrides.items():
        if key.upper() not in values:
            raise KeyError(f"unknown parameter {key!r}")
        values[key.upper()] = value
    return Params.from_dict(values)


class PythonController:
    def __init__(self, params: Params, lut: Lut, config: Path | None = None):
        metadata = load_metadata(config)
        self.state = core.init(params, params_crc(params, metadata), lut, metadata)

    def step(self, inputs: core.Inputs) -> core.Outputs:
        return core.step(self.state, inputs)

    def flag_faults(self, bits: int) -> None:
        """core.flag_faults (mrs_flag_faults): the port's STORE / RESET bits."""
        core.flag_faults(self.state, bits)


def make_controller(impl: str, params: Params, lut: Lut, config: Path | None = None):
    if impl == "python":
        return PythonController(params, lut, config)
    if impl == "c":
        from .cimpl import CController

        return CController({k.upper(): v for k, v in params.as_dict().items()}, lut)
    if impl == "native":
        raise ValueError("impl 'native' runs the whole loop (analysis.firmware.simulate_firmware), not a controller "
                         f"step; make_controller takes {list(CONTROLLER_IMPLS)}")
    raise ValueError(f"impl {impl!r} is not one of {list(CONTROLLER_IMPLS)}")
