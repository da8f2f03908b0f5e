"""The host side of the firmware's MAVLink endpoint (firmware/port/common/mrs_mavlink.h): parameters, build id,
telemetry, persistence, over pymavlink.

    with ParamLink("tcp:127.0.0.1:5760") as link:     # QemuNode(...).mavlink_port under QEMU
        values = link.list()                          # {"CTL_RATE_HZ": 2000.0, "CTL_SCHEME": 4, ...}
        accepted, echoed, text = link.set("FF_G1", 1.5)
        link.save()                                   # MAV_CMD_PREFLIGHT_STORAGE write -> SaveResult
        link.build_id(), link.status()                # AUTOPILOT_VERSION's 8 bytes, the next MRSEAT_STATUS

The link is a pymavlink mavutil connection (tcp:HOST:PORT, udpin:, udpout:, a serial device path) speaking the
mrseat dialect, generated from config/mavlink/mrseat.xml (mrseat.link.dialect.python_dialect; MAVLink 2).
The device is system 1, component 1 (MAV_COMP_ID_AUTOPILOT1); this side is system 255, component 190
(MAV_COMP_ID_MISSIONPLANNER).

Conventions of the device (and so of this module):
  - integer parameters (param_type UINT8 / UINT16) travel C-cast: param_value is the integer as a float
    (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST); they are returned as int, REAL32 ones as float (the float32
    value exactly);
  - the echoed PARAM_VALUE acknowledges a PARAM_SET; a refusal echoes the old value after a STATUSTEXT that
    says why ("FF_G1=90 outside [0, 20]"); an unknown name gets only the STATUSTEXT;
  - MAV_CMD_PREFLIGHT_STORAGE param1 = 1 is answered by COMMAND_ACK ACCEPTED when the store sector was written,
    FAILED with "store kept in RAM: flash not programmable here" where the flash cannot be programmed (QEMU).

Every wait is bounded by timeout_s (default 5 s); a device that does not answer raises LinkError naming the
link. The QEMU chardev serves one client at a time: close a ParamLink before opening another to the same port.
"""
from __future__ import annotations

import builtins
import math
import os
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

DEVICE_SYSTEM = 1
DEVICE_COMPONENT = 1  # MAV_COMP_ID_AUTOPILOT1
OUR_SYSTEM = 255
OUR_COMPONENT = 190  # MAV_COMP_ID_MISSIONPLANNER
NAME_MAX = 16
DEFAULT_TIMEOUT_S = 5.0
LIST_RETRIES = 3  # rounds of PARAM_REQUEST_READ for values the list stream lost
MAX_PARAMS = 1024  # more than any mrseat image has: a larger param_count is a device that breaks the protocol
LIST_S_PER_PARAM = 0.02  # a list's overall deadline: 3 x timeout_s plus this per parameter received (a PARAM_VALUE
#                          is ~37 bytes: 3.2 ms at 115 200 baud)


class LinkError(RuntimeError):
    """The link cannot be opened, or the device did not answer in time: the message names the link."""


class DeviceError(LinkError):
    """The device answered but broke the protocol (a NaN or infinite value, a name that is not a parameter name,
    a count or index that contradicts itself, a value outside its declared range): the message says which."""


@dataclass(frozen=True)
class SetResult:
    """What a PARAM_SET came to: accepted, the echoed value (the new one, or the old one when refused; None when
    no PARAM_VALUE came, as for an unknown name) and the device's STATUSTEXT about it (None when it sent none).
    Unpacks as (accepted, echoed, statustext)."""

    name: str
    accepted: bool
    echoed: float | int | None
    statustext: str | None

    def __iter__(self):
        return iter((self.accepted, self.echoed, self.statustext))


@dataclass(frozen=True)
class SaveResult:
    """The COMMAND_ACK of MAV_CMD_PREFLIGHT_STORAGE (write): result name ("ACCEPTED", "FAILED", ...), persisted
    (True only when ACCEPTED: the flash sector was written) and the STATUSTEXT(s) that came with it."""

    result: str
    persisted: bool
    statustext: list[str] = field(default_factory=list)


def _f32(value: float) -> float:
    """value rounded to float32 (what goes on the wire), inf for values beyond float32's range."""
    with_inf = float(value)
    if math.isfinite(with_inf) and abs(with_inf) > 3.4028234663852886e38:
        return math.copysign(math.inf, with_inf)
    return struct.unpack("<f", struct.pack("<f", with_inf))[0]


def _is_value_of(index: int, msg: Any) -> bool:
    return bool(msg.get_type() == "PARAM_VALUE" and msg.param_index == index)


class ParamLink:
    """A connection to the device's MAVLink endpoint. url: a pymavlink connection string (tcp:127.0.0.1:PORT,
    udpin:0.0.0.0:14550, /dev/ttyUSB0 with baud). Opening waits for the device's HEARTBEAT (timeout_s)."""

    def __init__(self, url: str, timeout_s: float = DEFAULT_TIMEOUT_S, baud: int = 115200,
                 config: str | Path | None = None):
        from pymavlink import mavutil

        from .dialect import DIALECT, python_dialect

        self.url = url
        self.timeout_s = float(timeout_s)
        self.mav = python_dialect(config)
        os.environ["MAVLINK20"] = "1"  # mavutil's switch to the MAVLink 2 dialects (process-wide)
        self.texts: list[tuple[float, int, str]] = []  # every STATUSTEXT seen: (time, severity, text)
        self.last_status: Any = None
        self._config = config
        self._declared: dict[str, tuple[float, float]] | None = None
        try:
            self.conn = mavutil.mavlink_connection(url, baud=baud, dialect=DIALECT, source_system=OUR_SYSTEM,
                                                   source_component=OUR_COMPONENT, retries=1,
                                                   reconnect_delay=0.2)
        except (OSError, ValueError) as exc:
            raise LinkError(f"cannot open the MAVLink link {url}: {exc}") from None
        if self._wait(lambda m: m.get_type() == "HEARTBEAT" and self._from_device(m)) is None:
            self.close()
            raise LinkError(f"no HEARTBEAT from system {DEVICE_SYSTEM} on {url} within {self.timeout_s:g} s")

    # ------------------------------------------------------------------ plumbing

    def __enter__(self) -> ParamLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        conn = getattr(self, "conn", None)
        if conn is not None:
            conn.close()
            self.conn = None

    @staticmethod
    def _from_device(msg) -> bool:
        return msg.get_srcSystem() == DEVICE_SYSTEM and msg.get_srcComponent() == DEVICE_COMPONENT

    def _wait(self, match: Callable[[Any], bool], timeout_s: float | None = None):
        """The first message from the device for which match is true, within timeout_s (None: self.timeout_s);
        None when none came. STATUSTEXT and MRSEAT_STATUS are recorded on the way."""
        if self.conn is None:
            raise LinkError(f"the MAVLink link {self.url} is closed")
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                msg = self.conn.recv_match(blocking=True, timeout=min(left, 0.5))
            except (OSError, ConnectionError) as exc:
                raise LinkError(f"the MAVLink link {self.url} failed: {exc}") from None
            if msg is None or msg.get_type() == "BAD_DATA" or not self._from_device(msg):
                continue
            if msg.get_type() == "STATUSTEXT":
                self.texts.append((time.monotonic(), int(msg.severity), str(msg.text)))
            elif msg.get_type() == "MRSEAT_STATUS":
                self.last_status = msg
            if match(msg):
                return msg

    def _texts_since(self, start: int) -> list[str]:
        return [text for _, _, text in self.texts[start:]]

    def _value(self, msg) -> float | int:
        """A PARAM_VALUE's value, checked: finite, an integer for integer types, inside the range params.toml
        declares for a parameter the host knows (DeviceError otherwise)."""
        name = self._param_name(msg)
        value = float(msg.param_value)
        if not math.isfinite(value):
            raise DeviceError(f"{self.url}: the device sent {name} = {value!r}: a parameter value must be finite")
        integer = msg.param_type in (self.mav.MAV_PARAM_TYPE_UINT8, self.mav.MAV_PARAM_TYPE_UINT16,
                                     self.mav.MAV_PARAM_TYPE_UINT32, self.mav.MAV_PARAM_TYPE_INT8,
                                     self.mav.MAV_PARAM_TYPE_INT16, self.mav.MAV_PARAM_TYPE_INT32)
        if integer and not value.is_integer():
            raise DeviceError(f"{self.url}: the device sent {name} = {value!r} for an integer parameter "
                              "(C cast: the integer as a float)")
        declared = self._ranges().get(name)
        # compared in float32, as the firmware's mrs_params_check does: a device at its own minimum 0.01 sends the
        # float32 0.0099999998, which is no lie
        if declared is not None and not np.float32(declared[0]) <= np.float32(value) <= np.float32(declared[1]):
            raise DeviceError(f"{self.url}: the device sent {name} = {value:g}, outside its declared range "
                              f"[{declared[0]:g}, {declared[1]:g}] (config/params.toml)")
        return int(value) if integer else value

    def _param_name(self, msg) -> str:
        """PARAM_VALUE.param_id as a parameter name: 1..16 printable ASCII characters (DeviceError otherwise)."""
        raw = msg.param_id
        name = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
        if not 1 <= len(name) <= NAME_MAX or not all(33 <= ord(c) < 127 for c in name):
            raise DeviceError(f"{self.url}: the device sent a parameter name {name!r} that is not 1..{NAME_MAX} "
                              "printable ASCII characters")
        return name

    def _ranges(self) -> dict[str, tuple[float, float]]:
        """[min, max] of every parameter of config/params.toml (the declared ranges a device must respect)."""
        if self._declared is None:
            from ..paramschema import load_params

            # a broken params.toml is the user's to mend (ConfigError: exit 2), not a reason to check nothing
            self._declared = {p.name: (float(p.min), float(p.max)) for p in load_params(self._config)}
        return self._declared

    @staticmethod
    def _check_name(name: str) -> bytes:
        try:
            encoded = name.encode("ascii")
        except UnicodeEncodeError:
            raise ValueError(f"parameter name {name!r} is not ASCII") from None
        if not 1 <= len(encoded) <= NAME_MAX:
            raise ValueError(f"parameter name {name!r} is not 1..{NAME_MAX} characters")
        return encoded

    # ------------------------------------------------------------------ parameters

    def list(self) -> dict[str, float | int]:
        """Every parameter, name -> value, in the device's index order (PARAM_REQUEST_LIST; values the stream
        lost are read again by index, LIST_RETRIES rounds). The whole exchange has a deadline, 3 x timeout_s plus
        LIST_S_PER_PARAM for each parameter received, so a device that announces more parameters than it sends, or
        drips them, cannot hold it."""
        self._drain()
        self.conn.mav.param_request_list_send(DEVICE_SYSTEM, DEVICE_COMPONENT)
        values: dict[int, tuple[str, float | int]] = {}
        count: int | None = None
        deadline = time.monotonic() + 3.0 * self.timeout_s

        def left() -> float:
            return min(self.timeout_s, deadline - time.monotonic())

        while count is None or len(values) < count:
            msg = self._wait(lambda m: m.get_type() == "PARAM_VALUE", left()) if left() > 0 else None
            if msg is None:
                break
            announced, index = int(msg.param_count), int(msg.param_index)
            if count is None:
                if not 1 <= announced <= MAX_PARAMS:
                    raise DeviceError(f"{self.url}: the device announces {announced} parameters; expected "
                                      f"1..{MAX_PARAMS}")
                count = announced
            if announced != count or not 0 <= index < count:
                raise DeviceError(f"{self.url}: PARAM_VALUE index {index} of {announced} contradicts the "
                                  f"{count} parameters announced first")
            if index not in values:
                deadline += LIST_S_PER_PARAM
            values[index] = (self._param_name(msg), self._value(msg))
        if count is None:
            raise LinkError(f"no PARAM_VALUE from {self.url} within {self.timeout_s:g} s of PARAM_REQUEST_LIST")
        for _ in range(LIST_RETRIES):
            missing = [i for i in range(count) if i not in values]
            if not missing or left() <= 0:
                break
            for index in missing:
                if left() <= 0:
                    break
                self.conn.mav.param_request_read_send(DEVICE_SYSTEM, DEVICE_COMPONENT, b"", index)
                msg = self._wait(partial(_is_value_of, index), left())
                if msg is not None:
                    values[index] = (self._param_name(msg), self._value(msg))
        missing = [i for i in range(count) if i not in values]
        if missing:
            shown = ", ".join(map(str, missing[:10])) + (f", ... ({len(missing)} in all)" if len(missing) > 10 else "")
            raise LinkError(f"{self.url}: no value for parameter indices {shown} of {count} before the list's "
                            f"deadline (3 x --timeout + {LIST_S_PER_PARAM:g} s a parameter received)")
        names = [values[i][0] for i in range(count)]
        if len(set(names)) != count:
            raise DeviceError(f"{self.url}: the device sent the same parameter name at two indices")
        return {values[i][0]: values[i][1] for i in range(count)}

    def get(self, name: str) -> float | int:
        """One parameter by name (PARAM_REQUEST_READ). KeyError when the device does not know it."""
        encoded = self._check_name(name)
        self._drain()
        self.conn.mav.param_request_read_send(DEVICE_SYSTEM, DEVICE_COMPONENT, encoded, -1)
        unknown = f"unknown parameter {name}"
        msg = self._wait(lambda m: (m.get_type() == "PARAM_VALUE" and m.param_id == name)
                         or (m.get_type() == "STATUSTEXT" and m.text == unknown))
        if msg is None:
            raise LinkError(f"no PARAM_VALUE of {name} from {self.url} within {self.timeout_s:g} s")
        if msg.get_type() == "STATUSTEXT":
            raise KeyError(f"{self.url}: {unknown}")
        return self._value(msg)

    def set(self, name: str, value: float) -> SetResult:
        """PARAM_SET name = value (sent as float32: C cast for integer parameters); the echoed PARAM_VALUE is
        the answer. accepted: the echo carries the value asked for and no STATUSTEXT refused it."""
        encoded = self._check_name(name)
        wire = _f32(value)
        self._drain()  # an older echo of the same name must not be taken for this one's
        start = len(self.texts)
        self.conn.mav.param_set_send(DEVICE_SYSTEM, DEVICE_COMPONENT, encoded, wire,
                                     self.mav.MAV_PARAM_TYPE_REAL32)
        unknown = f"unknown parameter {name}"
        msg = self._wait(lambda m: (m.get_type() == "PARAM_VALUE" and m.param_id == name)
                         or (m.get_type() == "STATUSTEXT" and m.text == unknown))
        if msg is None:
            raise LinkError(f"no answer to PARAM_SET {name} from {self.url} within {self.timeout_s:g} s")
        texts = [t for t in self._texts_since(start) if t.startswith(f"{name}=") or t == unknown]
        text = texts[-1] if texts else None
        if msg.get_type() == "STATUSTEXT":
            return SetResult(name, False, None, text)
        echoed = self._value(msg)
        same = (echoed == wire) if not (isinstance(echoed, float) and math.isnan(echoed)) else False
        return SetResult(name, bool(same and text is None), echoed, text)

    # ------------------------------------------------------------------ commands

    def _command(self, command: int, *params: float):
        p = list(params) + [0.0] * (7 - len(params))
        self._drain()
        self.conn.mav.command_long_send(DEVICE_SYSTEM, DEVICE_COMPONENT, command, 0, *p)
        msg = self._wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command)
        if msg is None:
            raise LinkError(f"no COMMAND_ACK of command {command} from {self.url} within {self.timeout_s:g} s")
        return msg

    def _result_name(self, result: int) -> str:
        entry = self.mav.enums["MAV_RESULT"].get(int(result))
        return entry.name.replace("MAV_RESULT_", "") if entry is not None else str(result)

    def save(self) -> SaveResult:
        """MAV_CMD_PREFLIGHT_STORAGE param1 = 1: the device writes its live set into the store sector."""
        self._drain()
        start = len(self.texts)
        ack = self._command(self.mav.MAV_CMD_PREFLIGHT_STORAGE, 1.0)  # its STATUSTEXT comes just before it
        name = self._result_name(ack.result)
        return SaveResult(name, name == "ACCEPTED", self._texts_since(start))

    def reload(self) -> SaveResult:
        """MAV_CMD_PREFLIGHT_STORAGE param1 = 0: the device reloads its live set from the store (the RAM copy of
        its last save when the flash could not be programmed, else the sector). persisted: ACCEPTED."""
        self._drain()
        start = len(self.texts)
        ack = self._command(self.mav.MAV_CMD_PREFLIGHT_STORAGE, 0.0)
        name = self._result_name(ack.result)
        return SaveResult(name, name == "ACCEPTED", self._texts_since(start))

    def build_id(self) -> bytes:
        """The first 8 bytes of the image's GNU build id (AUTOPILOT_VERSION.flight_custom_version), asked with
        MAV_CMD_REQUEST_MESSAGE."""
        self._drain()
        self.conn.mav.command_long_send(DEVICE_SYSTEM, DEVICE_COMPONENT, self.mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                        float(self.mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION), 0, 0, 0, 0, 0, 0)
        msg = self._wait(lambda m: m.get_type() == "AUTOPILOT_VERSION")
        if msg is None:
            raise LinkError(f"no AUTOPILOT_VERSION from {self.url} within {self.timeout_s:g} s")
        self.version = msg
        return bytes(msg.flight_custom_version)

    def _drain(self, limit: int = 10000) -> None:
        """Read what has already arrived (bounded by limit messages), recording STATUSTEXT and MRSEAT_STATUS."""
        for _ in range(limit):
            try:
                msg = self.conn.recv_match(blocking=False)
            except (OSError, ConnectionError) as exc:
                raise LinkError(f"the MAVLink link {self.url} failed: {exc}") from None
            if msg is None:
                return
            if msg.get_type() == "STATUSTEXT" and self._from_device(msg):
                self.texts.append((time.monotonic(), int(msg.severity), str(msg.text)))
            elif msg.get_type() == "MRSEAT_STATUS" and self._from_device(msg):
                self.last_status = msg

    def status(self) -> dict[str, Any]:
        """The next MRSEAT_STATUS (20 Hz) sent after this call, as a dict of its fields (what had already arrived
        is read past first)."""
        self._drain()
        msg = self._wait(lambda m: m.get_type() == "MRSEAT_STATUS")
        if msg is None:
            raise LinkError(f"no MRSEAT_STATUS from {self.url} within {self.timeout_s:g} s")
        return {name: getattr(msg, name) for name in msg.get_fieldnames()}

    def statustexts(self) -> builtins.list[str]:
        """Every STATUSTEXT received so far."""
        return [text for _, _, text in self.texts]
