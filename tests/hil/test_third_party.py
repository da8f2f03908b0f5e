"""Third-party clients on mrseat's outputs (issue 17 part 3): CAN log tools on a campaign's can.blf, and a MAVLink
ground station's parameter protocol against the image in QEMU.

CAN: one rigid drop-tower run is logged to can.blf by `mrseat campaign run`; python-can's own converter
(`python -m can.logconvert`, a separate process) turns it into Vector ASC, the ASC back into BLF, and the ASC into a
candump -l log, which `cantools decode` (its command line, with config/can/mrseat.dbc) decodes. The frame counts are
checked against the run's record.json and ticks.csv, and decoded signals against ticks.csv row by row.

MAVLink: MAVProxy (PyPI MAVProxy 1.8.75) is not installed: its install requirements pull opencv-python (the GUI
build of OpenCV, bundling Qt) and vtk (an OpenGL/X11 rendering toolkit) into the environment (docs/FLASHING.md).
The same checks are made as a ground station makes them with pymavlink alone: mavutil with the *common* dialect (no
mrseat code on this side of the link), PARAM_REQUEST_LIST into a mavparm.MAVParmDict as MAVProxy's param module
does, and MAVParmDict.mavset for `param set`.
"""
from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mrseat.cli import main

REPO = Path(__file__).resolve().parents[2]
DBC = REPO / "config" / "can" / "mrseat.dbc"
ONE_DROP = """
[campaign]
name = "one-drop"
description = "one rigid 340 lb drop from 35 in, TTC"
scenario = "drop-tower"

[defaults]
payload_mass = "340 lb"
drop_height = "35 in"

[matrix]
controller = ["ttc"]

[expect]
final_mode = "SETTLED"
"""
SYNC, SENSORS, SENSORS_AUX, COMMAND, STATUS = 0x080, 0x100, 0x101, 0x200, 0x300
TOOL_TIMEOUT_S = 120


def run_tool(*argv: str, stdin=None) -> subprocess.CompletedProcess:
    proc = subprocess.run(list(argv), capture_output=True, text=True, timeout=TOOL_TIMEOUT_S, cwd=REPO, stdin=stdin,
                          check=False)
    assert proc.returncode == 0, f"{argv}: {proc.stderr[-2000:]}"
    return proc


def cantools() -> str:
    exe = Path(sys.executable).with_name("cantools")
    return str(exe) if exe.exists() else "cantools"


@pytest.fixture(scope="module")
def drop(tmp_path_factory):
    """(run dir, record, ticks rows) of one campaign run, with can.asc, back.blf and can.log converted from it."""
    root = tmp_path_factory.mktemp("third-party")
    (root / "one.toml").write_text(ONE_DROP)
    assert main(["campaign", "run", str(root / "one.toml"), "--impl", "python", "--out", str(root / "out")]) == 0
    run = root / "out" / "ttc"
    for source, target in (("can.blf", "can.asc"), ("can.asc", "back.blf"), ("can.asc", "can.log")):
        run_tool(sys.executable, "-m", "can.logconvert", str(run / source), str(run / target))
    record = json.loads((run / "record.json").read_text())
    with (run / "ticks.csv").open() as handle:
        ticks = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]
    return run, record, ticks


def asc_frames(path: Path) -> list[tuple[float, int, str, bytes]]:
    """(time, id, Tx/Rx, data) of every frame line of a Vector ASC file, read as text (not through python-can)."""
    frames = []
    line_re = re.compile(r"^\s*(\d+\.\d+)\s+\d+\s+([0-9A-Fa-f]+)x?\s+(Tx|Rx)\s+d\s+(\d+)((?:\s+[0-9A-Fa-f]{2})*)")
    for line in path.read_text().splitlines():
        match = line_re.match(line)
        if match:
            data = bytes.fromhex(match.group(5).replace(" ", ""))
            assert len(data) == int(match.group(4)), line
            frames.append((float(match.group(1)), int(match.group(2), 16), match.group(3), data))
    return frames


def test_blf_to_asc_and_back_keeps_every_frame(drop):
    import can

    run, record, ticks = drop
    with can.BLFReader(str(run / "can.blf")) as reader:
        original = [(m.timestamp, m.arbitration_id, m.is_rx, bytes(m.data)) for m in reader]
    with can.BLFReader(str(run / "back.blf")) as reader:
        back = [(m.timestamp, m.arbitration_id, m.is_rx, bytes(m.data)) for m in reader]
    asc = asc_frames(run / "can.asc")
    assert len(original) == len(back) == len(asc) == record["frames_sent"] + record["frames_received"]
    start = original[0][0]
    for (t0, id0, rx0, d0), (t1, id1, rx1, d1), (ta, ida, dira, da) in zip(original, back, asc, strict=True):
        assert (id0, rx0, d0) == (id1, rx1, d1) == (ida, dira == "Rx", da)
        assert abs((t0 - start) - ta) < 1e-6  # ASC keeps microseconds, relative to the first frame
        assert abs((t1 - back[0][0]) - ta) < 1e-6
    # the plant sends (Tx), the controller node answers (Rx): the counts of the run's record
    assert sum(not rx for _, _, rx, _ in original) == record["frames_sent"]
    assert sum(rx for _, _, rx, _ in original) == record["frames_received"]
    by_id = {i: sum(1 for f in original if f[1] == i) for i in (SYNC, SENSORS, SENSORS_AUX, COMMAND, STATUS)}
    assert by_id[SYNC] == by_id[SENSORS] == by_id[COMMAND] == len(ticks) == record["ticks"]
    assert by_id[SENSORS_AUX] == math.ceil(len(ticks) / 2)  # every second tick
    assert sum(by_id.values()) == len(original)


def decoded(run: Path) -> list[tuple[int, str, dict[str, float]]]:
    """`cantools decode --single-line --no-decode-choices mrseat.dbc < can.log`: (id, message, signals) each."""
    with (run / "can.log").open() as log:
        out = run_tool(cantools(), "decode", "--single-line", "--no-decode-choices", str(DBC), stdin=log).stdout
    rows = []
    for line in out.splitlines():
        match = re.match(r"^\(\d+\.\d+\) \w+ ([0-9A-F]{3})#[0-9A-F]* [TR] :: (\w+)\((.*)\)$", line)
        assert match, f"cantools printed an undecoded line: {line!r}"
        signals = {}
        for item in match.group(3).split(", "):
            name, value = item.split(": ")
            signals[name] = float(value.split()[0])
        rows.append((int(match.group(1), 16), match.group(2), signals))
    return rows


def test_cantools_decodes_the_log_as_the_run_ticked(drop):
    run, _, ticks = drop
    rows = decoded(run)
    names = {SYNC: "SYNC", SENSORS: "SENSORS", SENSORS_AUX: "SENSORS_AUX", COMMAND: "COMMAND", STATUS: "STATUS"}
    assert all(names[i] == name for i, name, _ in rows)
    sync = [s for i, _, s in rows if i == SYNC]
    sensors = [s for i, _, s in rows if i == SENSORS]
    command = [s for i, _, s in rows if i == COMMAND]
    assert [int(s["tick"]) for s in sync] == [k % 65536 for k in range(len(ticks))]
    assert len(sensors) == len(command) == len(ticks)
    # one row of ticks.csv a tick: what the plant sent, what the controller commanded; the DBC's scale is the LSB
    for k, (row, sent, cmd) in enumerate(zip(ticks, sensors, command, strict=True)):
        assert sent["load_N"] == row["load_N"], k
        assert abs(sent["stroke_m"] - row["stroke_m"]) <= 0.5e-4 + 1e-9, k
        assert abs(sent["seat_accel_ms2"] - row["seat_accel_ms2"]) <= 0.025 + 1e-6, k
        assert abs(cmd["duty"] - row["duty"]) <= 0.5e-4 + 1e-9, k
        assert cmd["mode"] == row["mode"], k
        assert sent["counter"] == cmd["counter"] == k % 16, k
    assert max(s["load_N"] for s in sensors) > 5000  # the drop was logged, not only the wait before it
    assert any(c["mode"] != command[0]["mode"] for c in command)


# ---------------------------------------------------------------------------------------------- MAVLink, QEMU
def _mavlink():
    os.environ["MAVLINK20"] = "1"  # before pymavlink's import picks a protocol version
    from pymavlink import mavparm, mavutil
    return mavparm, mavutil


@pytest.fixture(scope="module")
def device(tmp_path_factory):
    from mrseat.control.lut import Lut
    from mrseat.control.params import load_defaults
    from mrseat.link.store import store_image
    from mrseat_hil.qemu import QemuNode, qemu_available

    ok, reason = qemu_available()
    if not ok:
        pytest.skip(reason)
    params = load_defaults()
    node = QemuNode(params, Lut.from_toml(), tmp_path_factory.mktemp("qemu-gcs"),
                    store=store_image(params, Lut.from_toml()))
    try:
        yield node, params
    finally:
        node.stop()


def fetch(conn, timeout_s: float = 10.0) -> tuple[dict, int | None]:
    """`param fetch` as MAVProxy's param module does it: PARAM_REQUEST_LIST, then every PARAM_VALUE into a
    MAVParmDict until param_count names are in (missing indices asked again with PARAM_REQUEST_READ)."""
    mavparm, _ = _mavlink()
    params, count = mavparm.MAVParmDict(), None
    conn.param_fetch_all()
    deadline = time.monotonic() + timeout_s
    asked_again = False
    while time.monotonic() < deadline and (count is None or len(params) < count):
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if msg is None:
            if count is not None and not asked_again:
                for index in range(count):
                    conn.param_fetch_one(index)  # lost ones; the already-received are overwritten unchanged
                asked_again = True
            continue
        count = int(msg.param_count)
        params[msg.param_id] = msg.param_value
    return params, count


def fetch_one(conn, name: str, timeout_s: float = 5.0) -> float | None:
    """`param fetch NAME`: PARAM_REQUEST_READ by name, the PARAM_VALUE of that name."""
    conn.param_fetch_one(name)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if msg is not None and msg.param_id == name:
            return msg.param_value
    return None


def param_set(params, conn, name: str, value: float) -> tuple[float, str | None]:
    """`param set NAME VALUE`: MAVParmDict.mavset, then the echo and the STATUSTEXT that came before it."""
    conn.messages.pop("STATUSTEXT", None)
    assert params.mavset(conn, name, value, retries=3), f"no echo of {name}"
    text = conn.messages.get("STATUSTEXT")
    return conn.messages["PARAM_VALUE"].param_value, (text.text if text is not None else None)


def test_a_ground_station_fetches_and_sets_parameters(device):
    from mrseat.control.params import load_metadata

    node, stored = device
    _, mavutil = _mavlink()
    conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{node.mavlink_port}", dialect="common", source_system=255,
                                      source_component=190)
    try:
        assert conn.wait_heartbeat(timeout=10) is not None and conn.target_system == 1
        params, count = fetch(conn)
        names = [row.name for row in load_metadata()]
        assert count == len(names) and sorted(params) == sorted(names)
        assert params["FF_G1"] == pytest.approx(stored.ff_g1, rel=1e-6)
        assert params["VEH_TIMEOUT"] == stored.veh_timeout  # C-cast integer

        assert param_set(params, conn, "FF_G1", 1.25) == (1.25, None)  # in range: echoed
        assert param_set(params, conn, "VEH_TIMEOUT", 300) == (300.0, None)
        echoed, reason = param_set(params, conn, "FF_G1", 90.0)  # out of range: the old value, and why
        assert (echoed, reason) == (1.25, "FF_G1=90 outside [0, 20]")
        # mavset keeps what it asked for (it checks only that an echo came); the device's values, read again:
        assert (fetch_one(conn, "FF_G1"), fetch_one(conn, "VEH_TIMEOUT")) == (1.25, 300.0)
        assert param_set(params, conn, "VEH_TIMEOUT", stored.veh_timeout)[1] is None  # as stored again
    finally:
        conn.close()
