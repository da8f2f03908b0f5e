"""The mrseat MAVLink dialect (config/mavlink/mrseat.xml) through pymavlink's mavgen, for C and for Python.

config/mavlink/mrseat.xml includes minimal.xml, kept next to it (a copy of pymavlink's), and defines the few
messages of common.xml the image speaks, copied verbatim (so their CRC extras are common's). The generator input
is that directory alone, not the installed pymavlink's XML; the generator is pymavlink's mavgen, pinned exactly
in constraints.txt (scripts/setup.sh installs with it). The firmware's C (`mrseat codegen` ->
firmware/gen/mavlink/) and the host's Python (python_dialect()) are generated from the same files. mavgen
resolves an include next to the including file, so it runs on config/mavlink/mrseat.xml where it is.

Used by mrseat.codegen.mavlink (C) and mrseat.link.mavlink (Python); imports nothing of mrseat but config.
"""
from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import io
import os
import sys
import tempfile
import types
from pathlib import Path

from ..config import REPO_ROOT, ConfigError, config_dir

DIALECT = "mrseat"
XML_FILE = "mavlink/mrseat.xml"  # relative to the config directory
INCLUDES = ("minimal.xml",)  # what mrseat.xml includes, next to it (copies of pymavlink's)
WIRE_PROTOCOL = "2.0"


def pymavlink_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pymavlink")
    except PackageNotFoundError:  # an unpacked pymavlink without metadata
        return "unknown"


def xml_path(config: str | Path | None = None) -> Path:
    return Path(config if config is not None else config_dir()) / XML_FILE


def sources(config: str | Path | None = None) -> tuple[Path, ...]:
    """mrseat.xml and the files it includes; a missing one is a ConfigError naming it."""
    source = xml_path(config)
    paths = (source, *(source.parent / name for name in INCLUDES))
    for path in paths:
        if not path.is_file():
            raise ConfigError(str(path), "<file>", "not found" if path == source
                              else f"not found (included by {source.name})")
    return paths


def sources_digest(config: str | Path | None = None) -> str:
    """SHA-256 (hex, 16 digits) over the dialect's XML files and the pymavlink version: the key of a generated
    Python dialect in the cache."""
    h = hashlib.sha256(pymavlink_version().encode())
    for path in sources(config):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def run_mavgen(xml: Path, output: Path, language: str) -> str:
    """mavgen (validating the XML) of one dialect file into output; returns what it printed. A refusal is a
    ConfigError naming config/mavlink/mrseat.xml and mavgen's own words."""
    from pymavlink.generator import mavgen

    opts = mavgen.Opts(str(output), wire_protocol=WIRE_PROTOCOL, language=language, validate=True)
    printed = io.StringIO()
    try:
        with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(printed):
            ok = mavgen.mavgen(opts, [str(xml)])
    except Exception as exc:  # noqa: BLE001 -- mavparse raises MAVParseError and plain exceptions alike
        raise ConfigError(f"config/{XML_FILE}", "<mavgen>", f"{exc}; {printed.getvalue().strip()[-500:]}") from None
    if not ok:
        raise ConfigError(f"config/{XML_FILE}", "<mavgen>", printed.getvalue().strip()[-500:])
    return printed.getvalue()


def cache_dir() -> Path:
    """Where generated Python dialects are kept: $MRSEAT_CACHE, else .cache/mavlink/ at the repository root (as
    .cache/ttc/ of the TTC tables; git ignores .cache/); a temporary directory when that is not writable."""
    if os.environ.get("MRSEAT_CACHE"):
        return Path(os.environ["MRSEAT_CACHE"])
    return REPO_ROOT / ".cache" / "mavlink"


def _module_file(config: str | Path | None) -> Path:
    key = sources_digest(config)
    fallback = Path(tempfile.gettempdir()) / f"mrseat-mavlink-{os.getuid() if hasattr(os, 'getuid') else 0}"
    for base in (cache_dir(), fallback):
        target = base / key / f"{DIALECT}.py"
        if target.is_file():
            return target
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        # generate next to the target and rename: a concurrent user sees the whole file or none
        with tempfile.TemporaryDirectory(prefix="gen-", dir=target.parent) as tmp:
            out = Path(tmp) / f"{DIALECT}.py"
            run_mavgen(sources(config)[0], out, "Python3")
            os.replace(out, target)
        return target
    raise OSError(f"no writable cache directory for the generated MAVLink dialect (tried {cache_dir()})")


def python_dialect(config: str | Path | None = None) -> types.ModuleType:
    """The generated Python module of the dialect, registered as pymavlink.dialects.v20.mrseat (so that
    mavutil.mavlink_connection(..., dialect="mrseat") with MAVLINK20 set finds it). Generated once per
    content of the XML files and pymavlink version (about 1 s), then loaded from the cache."""
    from pymavlink.dialects import v20

    name = f"pymavlink.dialects.v20.{DIALECT}"
    path = _module_file(config)
    loaded = sys.modules.get(name)
    if loaded is not None and getattr(loaded, "__file__", None) == str(path):
        return loaded
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    setattr(v20, DIALECT, module)
    return module
