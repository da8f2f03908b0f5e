"""The CLI's one error model: what the user gave is wrong -> exit 2; the environment or the program failed -> exit 1;
a resource the run needs is not there (an emulator, a bus) -> exit 3. Never a traceback unless asked for.

Every exception a verb may raise on bad input or a failed environment is mapped here, by class, to its exit status
and a label (`mrseat VERB: LABEL: message`). Layers below the CLI raise their own classes (ConfigError,
InputError, ...) and know nothing of exit codes; a plugin (the SIL bench of hil/) adds its classes with `register`.
An exception that is not mapped is a bug: it exits 1 as an internal error and says how to get the traceback
(--debug or MRSEAT_DEBUG=1).
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass

USER_ERROR = 2
ENVIRONMENT_ERROR = 1
UNAVAILABLE = 3


class UsageError(Exception):
    """Bad input on the command line (a flag, its value, a path): the message names the flag and what is allowed."""


class EnvironmentFailure(Exception):
    """Something outside the user's input failed (a tool, a build, a device): the message says what to do."""


@dataclass(frozen=True)
class Mapping:
    status: int
    label: str


_MAPPINGS: dict[type[BaseException], Mapping] = {}
_PATH_ERROR = Mapping(USER_ERROR, "error")  # an unregistered OSError on a path the user named
_DEFAULTS: list[bool] = []  # [True] once the classes of mrseat's own layers are mapped


def register(exc_type: type[BaseException], status: int, label: str = "error") -> None:
    """Map an exception class (and its subclasses) to an exit status and a label."""
    _MAPPINGS[exc_type] = Mapping(status, label)


def _register_defaults() -> None:
    from ..analysis.native_loop import NativeBuildError
    from ..batch import BatchError, SchedulerAddressError
    from ..config import ConfigError
    from ..control.cimpl import BuildError
    from ..design.model import DesignInputError
    from ..fw import BuildFailed, ToolchainMissing
    from ..link.flashing import FlashError
    from ..link.image import ImageError
    from ..link.mavlink import LinkError
    from ..link.param_files import ParamsInputError
    from ..physics.injury import NonFiniteSignal
    from ..physics.native import NativeError
    from ..physics.scenarios import InputError

    register(UsageError, USER_ERROR)
    register(InputError, USER_ERROR)
    register(ConfigError, USER_ERROR, "configuration error")
    register(ParamsInputError, USER_ERROR)
    register(LinkError, USER_ERROR, "link")
    register(ImageError, USER_ERROR, "refused")
    register(ToolchainMissing, USER_ERROR, "toolchain missing")
    register(EnvironmentFailure, ENVIRONMENT_ERROR)
    register(BuildError, ENVIRONMENT_ERROR)  # the firmware library cannot be built or loaded
    register(NativeError, ENVIRONMENT_ERROR)  # the compiled plant cannot be built or run
    register(NativeBuildError, ENVIRONMENT_ERROR)  # the native firmware loop's library cannot be built
    register(DesignInputError, USER_ERROR)
    register(SchedulerAddressError, USER_ERROR)
    register(BatchError, UNAVAILABLE, "cluster unavailable")
    register(NonFiniteSignal, ENVIRONMENT_ERROR, "the simulation diverged (check the occupant, device and step)")
    register(BuildFailed, ENVIRONMENT_ERROR)
    register(FlashError, ENVIRONMENT_ERROR)


def classify(exc: BaseException) -> Mapping | None:
    """The mapping of the nearest registered base class of exc, or None (a bug)."""
    if not _DEFAULTS:
        _register_defaults()
        _DEFAULTS.append(True)
    for cls in type(exc).__mro__:
        if cls in _MAPPINGS:
            return _MAPPINGS[cls]
    if isinstance(exc, OSError) and exc.filename is not None and isinstance(
            exc, (FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError, PermissionError)):
        return _PATH_ERROR  # a path the user named that cannot be read or written
    return None


def debug_requested(argv_debug: bool) -> bool:
    return argv_debug or os.environ.get("MRSEAT_DEBUG", "") not in ("", "0")


def report(command: str, exc: BaseException) -> int:
    """Print exc as the CLI's one-line answer; its exit status."""
    mapping = classify(exc)
    if mapping is None:
        print(f"mrseat {command}: internal error: {type(exc).__name__}: {exc}\n"
              "  this is a bug in mrseat: rerun with --debug (or MRSEAT_DEBUG=1) and report the traceback",
              file=sys.stderr)
        return ENVIRONMENT_ERROR
    message = str(exc)
    if mapping is _PATH_ERROR and isinstance(exc, OSError):
        message = f"{exc.filename}: {exc.strerror or exc}"
    print(f"mrseat {command}: {mapping.label}: {message}", file=sys.stderr)
    return mapping.status
