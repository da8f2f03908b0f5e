"""Controller parameters: mirror of firmware/core/mrs_params.h (mrs_params_t, mrs_params_check,
mrs_params_crc, mrs_crc32); keep the two in step.

The fields are those of config/params.toml in lower case, in its order (the table order): FIELDS and the
fields of Params come from mrseat.control.params_gen, which `mrseat codegen` writes from the same rows as
the C struct. f32 parameters are numpy.float32, u8/u16 parameters Python ints. The rows of a config
directory (defaults, ranges) are read by the one loader, mrseat.paramschema.load_params, which checks every
row when the file is read.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..config import ConfigError
from ..paramschema import INT_RANGE, Param, crc32, load_params, params_path
from .params_gen import FIELDS, ParamsFields

__all__ = ["FIELDS", "FIELD_TYPES", "ParamMeta", "Params", "check", "crc32", "defaults_from", "field_names",
           "load_defaults", "load_metadata", "params_crc"]

F32 = np.float32
FIELD_TYPES: dict[str, str] = dict(FIELDS)
# A row of the table: name, type, default, min, max (and unit, doc), as checked by mrseat.paramschema.
ParamMeta = Param


def _field_value(name: str, ctype: str, value: Any):
    """A value as the C struct field holds it: float32, or an int that fits the unsigned type."""
    if ctype == "f32":
        with np.errstate(all="ignore"):
            return F32(value)
    if isinstance(value, (float, np.floating)):
        if not float(value).is_integer():
            raise ValueError(f"{name}: {ctype} parameter needs an integer, got {value!r}")
    number = int(value)
    low, high = INT_RANGE[ctype]
    if not low <= number <= high:
        raise ValueError(f"{name}: {number} does not fit a {ctype}")
    return number


@dataclass(frozen=True)
class Params(ParamsFields):
    """mrs_params_t: one field per parameter (params_gen.ParamsFields), float32 for f32 and int for u8/u16."""

    def __post_init__(self):
        for name, ctype in FIELDS:
            object.__setattr__(self, name, _field_value(name, ctype, getattr(self, name)))

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "Params":
        """From name -> value; names in either case (CTL_RATE_HZ or ctl_rate_hz), all required."""
        lowered: dict[str, Any] = {}
        for key, value in values.items():
            name = key.lower()
            if name not in FIELD_TYPES:
                raise KeyError(f"unknown parameter {key!r}")
            if name in lowered:
                raise KeyError(f"parameter {key!r} given twice")
            lowered[name] = value
        missing = [name.upper() for name, _ in FIELDS if name not in lowered]
        if missing:
            raise KeyError(f"missing parameters: {', '.join(missing)}")
        return cls(**lowered)

    def replace(self, **changes: Any) -> "Params":
        """A copy with some fields changed (lower-case names)."""
        values = self.as_dict()
        for key, value in changes.items():
            if key.lower() not in FIELD_TYPES:
                raise KeyError(f"unknown parameter {key!r}")
            values[key.lower()] = value
        return Params(**values)

    def as_dict(self) -> dict[str, Any]:
        """Lower-case name -> value, in table order."""
        return {name: getattr(self, name) for name, _ in FIELDS}

    def value_f32(self, name: str) -> np.float32:
        """A parameter as a float32, as mrs_param_get reports it (integers converted)."""
        return F32(getattr(self, name.lower()))


def load_metadata(config_dir: str | Path | None = None) -> list[Param]:
    """The rows of <config>/params.toml in table order, checked (mrseat.paramschema.load_params). ConfigError
    when the file is bad, or when its parameters are not the fields this mirror was generated for
    (params_gen.py is stale: run `mrseat codegen`)."""
    rows = list(load_params(config_dir))
    found = tuple((row.field, row.type) for row in rows)
    if found != FIELDS:
        k = next(i for i in range(max(len(found), len(FIELDS)))
                 if i >= len(found) or i >= len(FIELDS) or found[i] != FIELDS[i])
        got = f"{found[k][0].upper()} ({found[k][1]})" if k < len(found) else "the end of the file"
        want = f"{FIELDS[k][0].upper()} ({FIELDS[k][1]})" if k < len(FIELDS) else "no more parameters"
        raise ConfigError(params_path(config_dir), f"[{found[k][0].upper()}]" if k < len(found) else "<file>",
                          f"parameter {k} is {got} but the mirror (host/mrseat/control/params_gen.py) has {want}: "
                          "run `mrseat codegen` after changing the parameter list")
    return rows


def load_defaults(config_dir: str | Path | None = None) -> Params:
    """mrs_params_defaults: the defaults of config/params.toml."""
    return defaults_from(load_metadata(config_dir))


def _entry(entry: Any, key: str) -> Any:
    if isinstance(entry, Mapping):
        return entry[key]
    return getattr(entry, key)


def _name(entry: Any) -> str:
    return entry if isinstance(entry, str) else str(_entry(entry, "name"))


def defaults_from(metadata: Iterable[Any]) -> Params:
    """mrs_params_defaults from metadata entries (name/default, by attribute or key)."""
    return Params.from_dict({_name(entry): _entry(entry, "default") for entry in metadata})


def _is_finite(x: np.float32) -> bool:
    with np.errstate(all="ignore"):
        return bool((x == x) and ((x - x) == F32(0.0)))


def check(params: Params, metadata: Sequence[Any]) -> int:
    """mrs_params_check: 0 when every parameter is finite and inside [min, max] (compared as float32,
    integers converted to float first), else 1 + the table index of the first that is not."""
    for index, entry in enumerate(metadata):
        value = params.value_f32(_name(entry))
        low = F32(_entry(entry, "min"))
        high = F32(_entry(entry, "max"))
        if not _is_finite(value) or value < low or value > high:
            return index + 1
    return 0


def params_crc(params: Params, order: Sequence[Any] | None = None) -> int:
    """mrs_params_crc: CRC-32 (mrs_crc32) over each value as little-endian float32 bytes, in table order.

    order: the table order as names (either case) or metadata entries; None = FIELDS order, which
    is that of config/params.toml."""
    names = [name for name, _ in FIELDS] if order is None else [_name(entry) for entry in order]
    data = np.array([params.value_f32(name) for name in names], dtype="<f4").tobytes()
    return crc32(data)


def field_names() -> list[str]:
    """Lower-case field names in table order."""
    return [f.name for f in fields(Params)]
