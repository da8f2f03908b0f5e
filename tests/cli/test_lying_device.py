"""A MAVLink device that lies (issue 13): `mrseat params` must answer every lie with a named error, exit 2, print no
NaN or Infinity, and finish within its own deadline (the subprocess timeout below is only a hang guard, far above
it). The fake device is a TCP server on 127.0.0.1 speaking the mrseat dialect with pymavlink's own encoder."""
from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time

import pytest

from mrseat.config import REPO_ROOT
from mrseat.link import dialect

HANG_GUARD_S = 120


class LyingDevice:
    """Accepts one client, sends HEARTBEATs, and answers PARAM_REQUEST_LIST / _READ with what `lie` says."""

    def __init__(self, lie: str):
        from mrseat.paramschema import load_params

        self.lie = lie
        rows = {p.name: p for p in load_params()}
        self.ttc_min_left = (float(rows["TTC_MIN_LEFT_M"].min), float(rows["TTC_MIN_LEFT_M"].max))
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        mav_module = dialect.python_dialect()
        self.server.settimeout(HANG_GUARD_S)
        try:
            conn, _ = self.server.accept()
        except OSError:
            return
        conn.settimeout(0.05)
        mav = mav_module.MAVLink(None, srcSystem=1, srcComponent=1)
        mav.robust_parsing = True
        end = time.monotonic() + HANG_GUARD_S
        last_beat = 0.0
        with conn:
            while not self.stop.is_set() and time.monotonic() < end:
                now = time.monotonic()
                if now - last_beat > 0.2:
                    conn.sendall(mav.heartbeat_encode(18, 0, 0, 0, 3).pack(mav))
                    last_beat = now
                try:
                    data = conn.recv(4096)
                except TimeoutError:
                    continue
                except OSError:
                    return
                if not data:
                    return
                for msg in mav.parse_buffer(data) or []:
                    if msg.get_type() in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ"):
                        for frame in self._answer(mav, mav_module):
                            conn.sendall(frame)

    def _answer(self, mav, mod) -> list[bytes]:
        real32, uint8 = mod.MAV_PARAM_TYPE_REAL32, mod.MAV_PARAM_TYPE_UINT8
        rows = {  # (name, value, type, count, index)
            "nan": [(b"FF_G1", float("nan"), real32, 2, 0), (b"FF_G2", 1.5, real32, 2, 1)],
            "inf": [(b"FF_G1", float("inf"), real32, 1, 0)],
            "announces-65535": [(b"FF_G1", 0.75, real32, 65535, 0)],
            "announces-1000-sends-one": [(b"FF_G1", 0.75, real32, 1000, 0)],
            "bad-name": [(b"\xff\xfe\x01", 0.75, real32, 1, 0)],
            "out-of-range": [(b"FF_G1", 90.0, real32, 1, 0)],
            "index-past-count": [(b"FF_G1", 0.75, real32, 2, 7)],
            "fractional-integer": [(b"CTL_SCHEME", 2.5, uint8, 1, 0)],
            "silent": [],
            "same-name-twice": [(b"FF_G1", 0.75, real32, 2, 0), (b"FF_G1", 0.5, real32, 2, 1)],
            # honest: every value at its declared edge, as the float32 the firmware holds (0.01 -> 0.0099999998)
            "at-the-edges": [(b"CTL_STROKE_M", 0.01, real32, 3, 0), (b"TTC_MIN_LEFT_M", self.ttc_min_left[1],
                                                                       real32, 3, 1),
                             (b"EST_FF_MIN_S", 0.005, real32, 3, 2)],
        }[self.lie]
        return [mav.param_value_encode(name, value, ptype, count, index).pack(mav)
                for name, value, ptype, count, index in rows]

    def close(self) -> None:
        self.stop.set()
        self.server.close()
        self.thread.join(timeout=5)


def params_list_against(lie: str) -> subprocess.CompletedProcess:
    """`mrseat params list --json` against a LyingDevice telling `lie` (a separate process, as a user runs it)."""
    device = LyingDevice(lie)
    try:
        return subprocess.run([sys.executable, "-m", "mrseat.cli", "params", "list", "--json", "--timeout", "0.5",
                               "--link", f"tcp:127.0.0.1:{device.port}"], capture_output=True, text=True,
                              timeout=HANG_GUARD_S, cwd=REPO_ROOT, check=False)
    finally:
        device.close()


@pytest.mark.parametrize("lie, reason", [
    ("nan", "must be finite"),
    ("inf", "must be finite"),
    ("announces-65535", "announces 65535 parameters"),
    ("announces-1000-sends-one", "before the list's deadline"),
    ("bad-name", "printable ASCII"),
    ("out-of-range", "outside its declared range [0, 20]"),
    ("index-past-count", "contradicts"),
    ("fractional-integer", "for an integer parameter"),
    ("silent", "no PARAM_VALUE"),
    ("same-name-twice", "the same parameter name at two indices"),
])
def test_params_list_answers_a_lying_device_with_a_named_error(lie, reason):
    proc = params_list_against(lie)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert reason in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    for word in ("NaN", "Infinity"):
        assert word not in proc.stdout


def test_params_list_accepts_an_honest_device_at_the_edges_of_its_ranges():
    """Values at a declared min or max arrive as their float32 (0.01 -> 0.0099999998): no DeviceError."""
    import json

    proc = params_list_against("at-the-edges")
    assert proc.returncode == 0, proc.stderr
    assert set(json.loads(proc.stdout)["params"]) == {"CTL_STROKE_M", "TTC_MIN_LEFT_M", "EST_FF_MIN_S"}

