"""The MAVLink parameter link without a device (issue 5, item 3): the dialect against the controller's enums, the
firmware's store writer (mrs_store_write, through ctypes) against host/mrseat/link/store.py byte for byte, the
files `mrseat params diff` reads, and the CLI's exit 2 on bad input (before any link is opened, or naming the
link that cannot be). The device itself: test_params_qemu.py; the C endpoint: firmware/tests/test_mavlink.c.
"""
from __future__ import annotations

import ctypes
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from inprocess_cli import cli

from mrseat.config import REPO_ROOT, ConfigError
from mrseat.control import cimpl, core
from mrseat.control.lut import Lut
from mrseat.control.params import load_defaults, load_metadata
from mrseat.link import dialect, param_files as params_cli
from mrseat.link.mavlink import _f32
from mrseat.link.store import store_image

# ---------------------------------------------------------------------------------------- dialect

def test_dialect_enums_are_the_controllers():
    mav = dialect.python_dialect()
    for prefix, enum in (("MODE", "MRSEAT_MODE"), ("SCHEME", "MRSEAT_SCHEME"), ("V0", "MRSEAT_V0_SOURCE"),
                         ("FAULT", "MRSEAT_FAULT")):
        ours = {name: getattr(core, name) for name in dir(core) if name.startswith(prefix + "_")
                and isinstance(getattr(core, name), int)}
        theirs = {entry.name.replace("MRSEAT_", "", 1): value for value, entry in mav.enums[enum].items()
                  if not entry.name.endswith("_ENUM_END")}
        assert theirs == ours, enum


def test_mrseat_status_message():
    mav = dialect.python_dialect()
    assert mav.MAVLINK_MSG_ID_MRSEAT_STATUS == 42100
    fields = mav.MAVLink_mrseat_status_message.fieldnames
    assert fields == ["time_boot_ms", "mode", "scheme", "faults", "v0_source", "v0_est", "mass_est", "current_cmd",
                      "duty", "steps", "rx_crc_errors", "rx_lost"]
    # the id is free in every dialect pymavlink ships
    import pymavlink

    upstream = Path(pymavlink.__file__).resolve().parent / "dialects" / "v20"
    assert not any('id="42100"' in path.read_text() for path in upstream.glob("*.xml"))


def test_dialect_reads_only_config_mavlink(tmp_path, monkeypatch):
    """The generator input is config/mavlink alone: without its minimal.xml the dialect is refused, naming the
    file, even though pymavlink has one."""
    monkeypatch.setenv("MRSEAT_CACHE", str(tmp_path / "cache"))
    (tmp_path / "mavlink").mkdir()
    shutil.copy(REPO_ROOT / "config" / "mavlink" / "mrseat.xml", tmp_path / "mavlink" / "mrseat.xml")
    with pytest.raises(ConfigError, match=r"minimal\.xml.*not found \(included by mrseat\.xml\)"):
        dialect.python_dialect(tmp_path)
    shutil.copy(REPO_ROOT / "config" / "mavlink" / "minimal.xml", tmp_path / "mavlink" / "minimal.xml")
    assert dialect.python_dialect(tmp_path).MAVLINK_MSG_ID_MRSEAT_STATUS == 42100


def test_python_dialect_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("MRSEAT_CACHE", str(tmp_path))
    first = dialect.python_dialect()
    files = list(tmp_path.rglob("mrseat.py"))
    assert len(files) == 1 and first.__file__ == str(files[0])
    assert dialect.python_dialect() is first


# ---------------------------------------------------------------------------------------- store writer

@pytest.fixture(scope="module")
def library(host_build):
    lib = cimpl.load_library(host_build.library)  # the run's one host build (tests/conftest.py)
    lib.mrs_store_write.argtypes = [ctypes.POINTER(cimpl.MrsParams), ctypes.POINTER(cimpl.MrsLut), ctypes.c_void_p,
                                    ctypes.c_uint32]
    lib.mrs_store_write.restype = ctypes.c_uint32
    return lib


def c_store_image(lib, values, lut) -> bytes:
    params, _table, lut_ptr, _ = cimpl.configured(lib, values, lut, None)  # _table: kept alive meanwhile
    buffer = ctypes.create_string_buffer(8192)
    n = lib.mrs_store_write(ctypes.byref(params), lut_ptr, buffer, len(buffer))
    assert n > 0
    return buffer.raw[:n]


@pytest.mark.parametrize("case", ["defaults", "custom"])
def test_c_store_writer_equals_the_python_writer(library, case):
    if case == "defaults":
        values, params, lut = {}, load_defaults(), None
    else:
        values = {"ff_g1": 1.2345, "ctl_scheme": 2, "veh_timeout": 4321, "mr_fmr_quad": -100.5, "set_ticks": 123,
                  "ttc_min_left_m": 0.0123}
        params = load_defaults().replace(**values)
        grid = (0.25 * np.arange(12, dtype=np.float64) + 0.125).reshape(3, 4)
        lut = Lut.build(2.0, 1.5, 50.0, 25.0, grid)
    python_lut = lut if lut is not None else Lut.from_toml()
    assert c_store_image(library, values, lut) == store_image(params, python_lut)


# ---------------------------------------------------------------------------------------- diff files

def test_read_values_of_each_kind(tmp_path):
    toml = params_cli.read_values(REPO_ROOT / "config" / "params.toml")
    assert list(toml) == [row.name for row in load_metadata()] and toml["FF_G1"] == 0.75
    lines = tmp_path / "my.params"
    lines.write_text("# tuned on the drop tower\nFF_G1 1.5\nctl_scheme=2   # lower case and '=' are fine\n\n")
    assert params_cli.read_values(lines) == {"FF_G1": 1.5, "CTL_SCHEME": 2.0}
    setup = tmp_path / "can.setup.json"
    setup.write_text(json.dumps({"params": {"FF_G1": 0.5, "IMP_HOLD": 4}, "lut": {"n_v": 2}}))
    assert params_cli.read_values(setup) == {"FF_G1": 0.5, "IMP_HOLD": 4.0}
    flat = tmp_path / "flat.json"
    flat.write_text(json.dumps({"FF_G2": 2.0}))
    assert params_cli.read_values(flat) == {"FF_G2": 2.0}


@pytest.mark.parametrize("text, reason", [
    ("FF_G1\n", "expected NAME VALUE"),
    ("FF_G1 1 2\n", "expected NAME VALUE"),
    ("FF_G1 fast\n", "is not a number"),
    ("FF_G1 1\nFF_G1 2\n", "given twice"),
    ("# nothing\n", "no parameters"),
])
def test_bad_params_files(tmp_path, text, reason):
    path = tmp_path / "bad.params"
    path.write_text(text)
    with pytest.raises(params_cli.ParamsInputError, match=reason):
        params_cli.read_values(path)


def test_diff_compares_as_the_device_holds_values():
    device = {"FF_G1": 0.75, "CTL_SCHEME": 4, "CTL_STROKE_M": float(np.float32(0.1778)), "ONLY_HERE": 1.0}
    wanted = {"FF_G1": 0.75, "CTL_SCHEME": 3.0, "CTL_STROKE_M": 0.1778, "ONLY_THERE": 2.0}
    found = params_cli.diff_values(device, wanted)
    assert found == {"changed": {"CTL_SCHEME": {"device": 4, "file": 3}}, "only_device": ["ONLY_HERE"],
                     "only_file": ["ONLY_THERE"]}


def test_values_go_out_as_float32():
    assert _f32(0.1) == float(np.float32(0.1))
    assert _f32(1e40) == math.inf and _f32(-1e40) == -math.inf
    assert math.isnan(_f32(math.nan))


# ---------------------------------------------------------------------------------------- CLI exit 2



def free_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_unreachable_link_exits_2_naming_it():
    url = f"tcp:127.0.0.1:{free_port()}"
    proc = cli("list", "--link", url)
    assert proc.returncode == 2
    assert f"cannot open the MAVLink link {url}" in proc.stderr


@pytest.mark.parametrize("args, reason", [
    (["set", "FF_G1", "fast"], "VALUE: 'fast' is not a number"),
    (["get", "A_NAME_THAT_IS_TOO_LONG"], "is not 1..16 ASCII characters"),
    (["diff", "no/such/file.params"], "not found"),
    (["list", "--timeout", "0"], "argument --timeout: 0 is outside [0.001, 3600]"),
])
def test_bad_input_exits_2_before_the_link_is_opened(args, reason):
    proc = cli(*args, "--link", "tcp:127.0.0.1:1")
    assert proc.returncode == 2, proc.stderr
    assert reason in proc.stderr and "cannot open" not in proc.stderr
