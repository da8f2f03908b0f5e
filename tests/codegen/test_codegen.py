"""mrseat codegen: staleness of firmware/gen, config validation, and the generated C run against Python.

The C checks build the checked-in firmware/gen (proved current by test_generated_files_are_current)
with the project's warning flags, plus a test program written here into tmp_path whose expected
values all come from Python: float32 defaults and ranges, the CRCs, and cantools' own encoding.
"""
from __future__ import annotations

import math
import re
import shutil
import struct
import subprocess
import zlib
from pathlib import Path

import cantools
import numpy as np
import pytest

from mrseat.cli import main as mrseat_main
from mrseat.codegen import can_crc, lut, lut_seed
from mrseat.codegen.generate import (
    BANNER,
    PARAMS_PY,
    generate,
    load_dbc,
    python_module,
    python_problems,
    render,
    render_python,
)
from mrseat.codegen.params import defaults, load_params, meta_crc, meta_text
from mrseat.config import ConfigError

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config"
GEN = ROOT / "firmware" / "gen"
CORE = ROOT / "firmware" / "core"
# The hand-written C that goes with the generated units (no per-configuration part).
FIXED_C = [ROOT / "firmware" / "core" / "mrs_params.c", ROOT / "firmware" / "port" / "common" / "mrs_can_crc.c"]
CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-Wconversion", "-Wdouble-promotion", "-pedantic"]
ARM_FLAGS = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-Os"]


def f32_bits(x: float) -> int:
    return int(np.array(x, dtype=np.float32).view(np.uint32))


def params_crc(values, params) -> int:
    """mrs_params_crc written out here: zlib CRC-32 over each value as little-endian float32, table order."""
    return zlib.crc32(b"".join(struct.pack("<f", float(np.float32(values[p.name]))) for p in params))


# ---------------------------------------------------------------------------------------- staleness


def test_generated_files_are_current(tmp_path):
    fresh = generate(CONFIG, tmp_path)
    names = sorted(p.name for p in fresh if p.parent == tmp_path)
    assert names == ["mrs_can_crc_gen.c", "mrs_can_crc_gen.h", "mrs_can_gen.c", "mrs_can_gen.h",
                     "mrs_lut_gen.c", "mrs_params_gen.c", "mrs_params_gen.h"]
    # the MAVLink C of config/mavlink/mrseat.xml (mavgen): header-only, in firmware/gen/mavlink/
    mavlink = {p.relative_to(tmp_path).as_posix() for p in fresh if p.parent != tmp_path}
    assert {"mavlink/protocol.h", "mavlink/mrseat/mavlink.h", "mavlink/mrseat/mavlink_msg_mrseat_status.h",
            "mavlink/mrseat/mavlink_msg_param_set.h"} <= mavlink
    assert all(name.startswith("mavlink/") and name.endswith(".h") for name in mavlink)
    assert not any(name.endswith("testsuite.h") for name in mavlink)
    relative = [p.relative_to(tmp_path) for p in fresh]
    stale = [str(r) for r in relative
             if not (GEN / r).is_file() or (GEN / r).read_bytes() != (tmp_path / r).read_bytes()]
    assert not stale, f"firmware/gen is stale ({stale[:5]}...): run `mrseat codegen --out firmware/gen`"
    # the Python side of the same rows, written with the repository's firmware/gen
    assert python_module(GEN) == PARAMS_PY and python_module(tmp_path) is None
    assert python_problems(CONFIG) == [], "host/mrseat/control/params_gen.py is stale: run `mrseat codegen`"


def test_python_module_matches_the_rows():
    """params_gen.py holds exactly the checked rows of params.toml (what the mirror's Params is built on)."""
    from mrseat.control import params_gen

    assert params_gen.META == load_params(CONFIG)
    assert params_gen.FIELDS == tuple((p.field, p.type) for p in load_params(CONFIG))
    text = render_python(CONFIG)
    assert text.startswith(f"# {BANNER}\n# from: config/params.toml\n")
    assert python_problems(CONFIG, PARAMS_PY) == []


def test_python_module_is_written_and_checked_with_the_repository_gen(tmp_path):
    from mrseat.codegen.generate import generate_python

    path = generate_python(CONFIG, tmp_path / "params_gen.py")
    assert python_problems(CONFIG, path) == []
    path.write_text(path.read_text().replace('"CTL_RATE_HZ", "f32", 2000.0', '"CTL_RATE_HZ", "f32", 2001.0'))
    assert python_problems(CONFIG, path) == [f"{path}: differs from a fresh generation"]
    assert python_problems(CONFIG, tmp_path / "none.py") == [f"{tmp_path / 'none.py'}: missing"]


def test_output_is_deterministic_and_bannered():
    first, second = render(CONFIG), render(CONFIG)
    assert first == second
    for name, text in first.items():
        assert text.startswith(f"/* {BANNER}\n * from: config/"), name
        assert not re.search(r"\b(19|20)\d\d\b.*\d\d:\d\d", text.split("*/")[0]), name  # no time stamp


def test_check_flag(tmp_path, capsys):
    out = tmp_path / "gen"
    check = ["codegen", "--config", str(CONFIG), "--out", str(out), "--check"]
    assert mrseat_main(check) == 1 and "missing" in capsys.readouterr().out
    assert mrseat_main(["codegen", "--config", str(CONFIG), "--out", str(out)]) == 0
    assert str(PARAMS_PY) not in capsys.readouterr().out  # another --out leaves the package's module alone
    assert mrseat_main(check) == 0
    (out / "mrs_lut_gen.c").write_text((out / "mrs_lut_gen.c").read_text() + "\n")
    (out / "mrs_old_gen.c").write_text(f"/* {BANNER}\n */\n")
    (out / "notes.txt").write_text("not ours\n")
    capsys.readouterr()
    assert mrseat_main(check) == 1
    listed = capsys.readouterr().out
    assert "mrs_lut_gen.c: differs" in listed and "mrs_old_gen.c: generated file no longer produced" in listed
    assert "notes.txt" not in listed


def test_check_flag_covers_the_mavlink_headers(tmp_path, capsys):
    """A hand edit of a mavgen header, a deleted one, and a bannered header mavgen no longer writes are stale."""
    out = tmp_path / "gen"
    assert mrseat_main(["codegen", "--config", str(CONFIG), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"{out / 'mavlink'}/ (" in printed  # one line for the directory, not 24
    check = ["codegen", "--config", str(CONFIG), "--out", str(out), "--check"]
    assert mrseat_main(check) == 0
    status = out / "mavlink" / "mrseat" / "mavlink_msg_mrseat_status.h"
    status.write_text(status.read_text().replace("MRSEAT_STATUS_LEN 37", "MRSEAT_STATUS_LEN 38"))
    (out / "mavlink" / "mrseat" / "mavlink_msg_param_set.h").unlink()
    (out / "mavlink" / "mrseat" / "mavlink_msg_gone.h").write_text(f"/* {BANNER}\n */\n")
    (out / "mavlink" / "README.txt").write_text("not ours\n")
    capsys.readouterr()
    assert mrseat_main(check) == 1
    listed = capsys.readouterr().out
    assert "mavlink_msg_mrseat_status.h: differs" in listed
    assert "mavlink_msg_param_set.h: missing" in listed
    assert "mavlink_msg_gone.h: generated file no longer produced" in listed
    assert "README.txt" not in listed


def test_mavlink_headers_are_bannered_and_undated():
    files = render(CONFIG)
    version = files["mavlink/mrseat/version.h"]
    assert re.search(r'#define MAVLINK_BUILD_DATE "pymavlink [^"]+"', version)
    assert "from: config/mavlink/mrseat.xml" in files["mavlink/protocol.h"]
    assert "#define MAVLINK_MSG_ID_MRSEAT_STATUS 42100" in files["mavlink/mrseat/mavlink_msg_mrseat_status.h"]


# ------------------------------------------------------------------------------------ params.toml

GOOD = """\
[CTL_RATE_HZ]
type = "f32"
default = 2000.0
min = 500.0
max = 10000.0
unit = "Hz"
doc = "rate"

[IMP_HOLD]
type = "u8"
default = 4
min = 1
max = 50
unit = "ticks"
doc = "hold"
"""


def _write_params(tmp_path: Path, text: str) -> Path:
    (tmp_path / "params.toml").write_text(text)
    return tmp_path


def test_good_params_load(tmp_path):
    params = load_params(_write_params(tmp_path, GOOD))
    assert [p.name for p in params] == ["CTL_RATE_HZ", "IMP_HOLD"]
    assert defaults(params) == {"CTL_RATE_HZ": np.float32(2000.0), "IMP_HOLD": 4}
    assert meta_text(params) == "CTL_RATE_HZ f32 2000.0 500.0 10000.0\nIMP_HOLD u8 4.0 1.0 50.0\n"
    assert meta_crc(params) == zlib.crc32(meta_text(params).encode())


@pytest.mark.parametrize("old, new, key, reason", [
    ("[IMP_HOLD]", "[IMP_HOLD_TICKS_LONG]", "[IMP_HOLD_TICKS_LONG]", "19 characters"),
    ("[IMP_HOLD]", "[Imp_Hold]", "[Imp_Hold]", "upper snake"),
    ("[IMP_HOLD]", "[IMPHOLD]", "[IMPHOLD]", "group prefix"),
    ("[IMP_HOLD]", "[IMP_]", "[IMP_]", "group prefix"),
    ("[IMP_HOLD]", "[_IMP_HOLD]", "[_IMP_HOLD]", "upper snake"),
    ("[IMP_HOLD]", "[IMPULSE_HOLD]", "[IMPULSE_HOLD]", "group prefix"),
    ('doc = "hold"', 'doc = "hold"\nscale = 2', "[IMP_HOLD] scale", "unknown key"),
    ('doc = "hold"', "", "[IMP_HOLD] doc", "missing"),
    ('type = "u8"', 'type = "i32"', "[IMP_HOLD] type", "not one of"),
    ("default = 4", "default = 60", "[IMP_HOLD] default", "outside the allowed range [1, 50]"),
    ("default = 4", "default = 0", "[IMP_HOLD] default", "outside the allowed range"),
    ("default = 2000.0", "default = 20000.0", "[CTL_RATE_HZ] default", "outside the allowed range"),
    ("min = 500.0", "min = 20000.0", "[CTL_RATE_HZ] min", "greater than max"),
    ("default = 4", "default = 4.5", "[IMP_HOLD] default", "not an integer"),
    ("default = 4", "default = 4.0", "[IMP_HOLD] default", "not an integer"),
    ("max = 50", "max = 300", "[IMP_HOLD] max", "outside the u8 range [0, 255]"),
    ("min = 1", "min = -1", "[IMP_HOLD] min", "outside the u8 range"),
    ("default = 4", "default = true", "[IMP_HOLD] default", "expected a number"),
    ("max = 10000.0", "max = inf", "[CTL_RATE_HZ] max", "finite float32"),
    ("max = 10000.0", "max = 1e39", "[CTL_RATE_HZ] max", "finite float32"),
    ("default = 2000.0", "default = nan", "[CTL_RATE_HZ] default", "finite float32"),
])
def test_bad_params_are_refused(tmp_path, old, new, key, reason):
    assert old in GOOD
    path = _write_params(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_params(path)
    assert err.value.file == str(tmp_path / "params.toml")
    assert err.value.key == key
    assert reason in err.value.reason


def test_u16_range(tmp_path):
    text = GOOD.replace('type = "u8"', 'type = "u16"').replace("max = 50", "max = 65535")
    assert load_params(_write_params(tmp_path, text))[1].max == 65535
    with pytest.raises(ConfigError, match=r"u16 range \[0, 65535\]"):
        load_params(_write_params(tmp_path, text.replace("max = 65535", "max = 65536")))


def test_struct_matches_params_toml():
    """mrs_params_t has exactly the params.toml fields, in order, with the matching C types
    (offsetof catches a missing field, this catches order and extra fields)."""
    header = (GEN / "mrs_params_gen.h").read_text()
    body = re.search(r"typedef struct \{(.*?)\} mrs_params_t;", header, re.S).group(1)
    fields = re.findall(r"^\s*(float|uint8_t|uint16_t)\s+(\w+);", body, re.M)
    ctype = {"f32": "float", "u8": "uint8_t", "u16": "uint16_t"}
    assert fields == [(ctype[p.type], p.field) for p in load_params(CONFIG)]


# ------------------------------------------------------------------------------------ TTC table


def _grid_text(n_v=2, n_m=3, rows="[[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]", extra=""):
    return (f"[grid]\nv0_min = 1.0\nv0_step = 0.5\nn_v = {n_v}\nmass_min = 40.0\nmass_step = 10.0\nn_m = {n_m}\n"
            f"{extra}\n[table]\ncurrent_A = {rows}\n")


def _write_table(tmp_path, text) -> Path:
    (tmp_path / "controller").mkdir(exist_ok=True)
    (tmp_path / "controller" / "ttc_table.toml").write_text(text)
    return tmp_path


def test_table_crc_definition(tmp_path):
    table = lut.load_table(_write_table(tmp_path, _grid_text()))
    data = struct.pack("<HH", 2, 3) + struct.pack("<4f", 1.0, 0.5, 40.0, 10.0) \
        + struct.pack("<6f", 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    assert table.crc() == zlib.crc32(data)


@pytest.mark.parametrize("text, key, reason", [
    (_grid_text(n_v=40), "grid.n_v", "[2, 32]"),
    (_grid_text(n_m=1), "grid.n_m", "[2, 32]"),
    (_grid_text(rows="[[0.1, 0.2, 0.3]]"), "table.current_A", "n_v = 2 rows"),
    (_grid_text(rows="[[0.1, 0.2], [0.4, 0.5, 0.6]]"), "table.current_A[0]", "n_m = 3"),
    (_grid_text(rows="[[0.1, 0.2, 0.3], [0.4, 6.5, 0.6]]"), "table.current_A[1][1]", "[0, 6] A"),
    (_grid_text(rows="[[0.1, -0.2, 0.3], [0.4, 0.5, 0.6]]"), "table.current_A[0][1]", "[0, 6] A"),
    (_grid_text(rows="[[0.1, nan, 0.3], [0.4, 0.5, 0.6]]"), "table.current_A[0][1]", "finite"),
    (_grid_text(extra="spacing = 1"), "grid.spacing", "unknown key"),
    (_grid_text().replace("v0_step = 0.5", "v0_step = 0.0"), "grid.v0_step", "outside the allowed range"),
])
def test_bad_tables_are_refused(tmp_path, text, key, reason):
    with pytest.raises(ConfigError) as err:
        lut.load_table(_write_table(tmp_path, text))
    assert err.value.key == key and reason in err.value.reason


def test_seed_table_stops_at_the_stroke():
    """The seed's yield force, integrated in time (not the stroke integral it came from), stops the
    rigid mass at S; the currents grow with v0 and mass; the seed file text is a valid table."""
    from scipy.integrate import solve_ivp

    ab = lut_seed.SeedAbsorber()
    for m, v0 in ((80.0, 4.0), (150.0, 3.0), (60.0, 6.5)):
        force = lut_seed.yield_force_for_stroke_N(m, v0, ab)
        assert ab.yield_force_N(ab.i_max_A) > force > m * ab.g

        def rhs(_t, y, force=force, m=m):  # this iteration's values, bound now
            return [y[1], ab.g - (ab.fv_quad * y[1] ** 2 + ab.fv_lin * y[1] + force) / m]

        stop = lambda _t, y: y[1]  # noqa: E731
        stop.terminal, stop.direction = True, -1
        sol = solve_ivp(rhs, (0.0, 5.0), [0.0, v0], events=stop, rtol=1e-10, atol=1e-12)
        assert sol.y_events[0][0][0] == pytest.approx(ab.stroke_m, rel=1e-6)
    seed = lut_seed.seed_table()
    assert seed.current_A.shape == (19, 17)
    assert np.all(np.diff(seed.current_A, axis=0) >= 0) and np.all(np.diff(seed.current_A, axis=1) >= 0)
    assert 0.0 < seed.current_A.min() and seed.current_A.max() == ab.i_max_A
    table = lut.parse_table(__import__("tomllib").loads(lut_seed.seed_toml(seed)), "seed")
    assert np.allclose(np.array(table.current_A), seed.current_A, atol=5e-5)


# ------------------------------------------------------------------------------------------- CAN


def test_crc8_j1850_vectors():
    import crccheck

    assert can_crc.crc8_j1850(b"123456789") == can_crc.CHECK_VALUE == 0x4B
    rng = np.random.default_rng(7)
    for n in (0, 1, 7, 8, 31):
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert can_crc.crc8_j1850(data) == crccheck.crc.Crc8SaeJ1850.calc(data)
    frame = can_crc.seal(bytes(range(8)))
    assert can_crc.crc_ok(frame) and not can_crc.crc_ok(frame[:7] + bytes([frame[7] ^ 1]))


def _dbc():
    return cantools.database.load_file(str(CONFIG / "can" / "mrseat.dbc"))


def test_dbc_layout_and_round_trip():
    db, placement = load_dbc(CONFIG)
    assert placement == (52, 56)
    assert {m.name: m.frame_id for m in db.messages} == {
        "SYNC": 0x080, "SENSORS": 0x100, "SENSORS_AUX": 0x101, "VEHICLE": 0x110, "COMMAND": 0x200, "STATUS": 0x300}
    rng = np.random.default_rng(3)
    for msg in db.messages:
        for k in range(50):
            values = {s.name: s.scale * int(rng.integers(*_raw_range(s))) + s.offset
                      for s in msg.signals if s.name not in ("counter", "crc")}
            frame = can_crc.encode(msg, values, k)
            assert len(frame) == 8 and can_crc.crc_ok(frame) and can_crc.counter(frame) == k % 16
            decoded = msg.decode(frame, decode_choices=False)
            for name, value in values.items():
                assert decoded[name] == pytest.approx(value, abs=msg.get_signal_by_name(name).scale * 1e-6)


def test_bad_dbc_is_refused(tmp_path):
    text = (CONFIG / "can" / "mrseat.dbc").read_text()
    (tmp_path / "can").mkdir()
    bad = {
        "stroke_m : 17|16@1- (0.0001,0) [-0.5|3]": ("stroke_m : 17|16@1- (0.0001,0) [-0.5|4]", "SENSORS.stroke_m", "does not fit"),
        "counter : 52|4@1+ (1,0) [0|15] \"\" FIRMWARE\n": ("counter : 48|4@1+ (1,0) [0|15] \"\" FIRMWARE\n", "SENSORS.counter",
                                                         "other frames at 48"),
        "BO_ 512 COMMAND: 8 FIRMWARE": ("BO_ 512 COMMAND: 7 FIRMWARE", "<dbc>", "cantools cannot load"),
    }
    for old, (new, key, reason) in bad.items():
        assert old in text
        (tmp_path / "can" / "mrseat.dbc").write_text(text.replace(old, new, 1))
        with pytest.raises(ConfigError) as err:
            load_dbc(tmp_path)
        assert err.value.key == key and reason in err.value.reason, err.value


def _raw_range(sig) -> tuple[int, int]:
    """Raw integers whose physical value lies in [min, max] (upper bound exclusive, for rng.integers)."""
    lo = math.ceil((sig.minimum - sig.offset) / sig.scale - 1e-9)
    hi = math.floor((sig.maximum - sig.offset) / sig.scale + 1e-9)
    return lo, hi + 1


# --------------------------------------------------------------------------------------- C checks


def _compilers():
    return shutil.which("gcc"), shutil.which("arm-none-eabi-gcc")


def test_generated_c_compiles_for_cortex_m4(tmp_path):
    _, arm = _compilers()
    if arm is None:
        pytest.skip("arm-none-eabi-gcc not installed")
    for source in [*sorted(GEN.glob("*.c")), *FIXED_C]:
        subprocess.run([arm, *CFLAGS, *ARM_FLAGS, f"-I{CORE}", f"-I{GEN}", "-c", str(source),
                        "-o", str(tmp_path / (source.stem + ".o"))], check=True, capture_output=True, text=True)


def _c_array(ctype: str, name: str, values, fmt="0x{:08X}u") -> str:
    body = ", ".join(fmt.format(v) for v in values)
    return f"static const {ctype} {name}[] = {{ {body} }};"


def _can_cases(db, per_message: int, seed: int = 11):
    """Per message: a list of (physical values per signal, counter). Values are raw + u with
    |u| <= 0.4 LSB (then float32): both encoders must round them to the same raw integer. (Values at
    exactly half an LSB are ties that float32 C and float64 Python may legitimately round apart.)"""
    rng = np.random.default_rng(seed)
    cases = {}
    for msg in db.messages:
        sigs = [s for s in msg.signals if s.name not in ("counter", "crc")]
        rows = []
        for k in range(per_message):
            values = []
            for s in sigs:
                lo, hi = _raw_range(s)
                raw = (lo, hi - 1, 0 if lo <= 0 < hi else lo)[k] if k < 3 else int(rng.integers(lo, hi))
                u = float(rng.uniform(-0.4, 0.4)) if s.length >= 12 and k >= 3 else 0.0
                value = (raw + u) * s.scale + s.offset
                if not s.minimum <= value <= s.maximum:
                    value = raw * s.scale + s.offset
                values.append(float(np.float32(value)))
            rows.append((values, k % 16))
        cases[msg.name] = (sigs, rows)
    return cases


def _c_program(params, table_crc: int, db, cases) -> str:
    from cantools.database.can.c_source import CodeGenMessage

    n = len(params)
    default_bits = [f32_bits(p.default) for p in params]
    above = [f32_bits(np.nextafter(np.float32(p.max), np.float32(np.inf))) for p in params]
    below = [f32_bits(np.nextafter(np.float32(p.min), np.float32(-np.inf))) for p in params]
    mid_values = {p.name: (np.float32((p.min + p.max) / 2) if p.type == "f32" else (p.min + p.max) // 2) for p in params}
    nonint = [f32_bits(p.min + 0.5) if p.type != "f32" and p.max > p.min else 0 for p in params]
    is_int = [int(p.type != "f32") for p in params]
    corrupt = max(i for i, p in enumerate(params) if p.type == "f32")
    lines = [
        "#include <math.h>", "#include <stdio.h>", "#include <string.h>",
        '#include "mrs_params.h"', '#include "mrs_lut.h"', '#include "mrs_can_gen.h"', '#include "mrs_can_crc_gen.h"',
        "static int failures = 0;",
        '#define CHECK(cond) do { if (!(cond)) { printf("FAIL line %d: %s\\n", __LINE__, #cond); failures++; } } while (0)',
        "static uint32_t bits_of(float x) { uint32_t b; memcpy(&b, &x, sizeof b); return b; }",
        "static float float_of(uint32_t b) { float x; memcpy(&x, &b, sizeof x); return x; }",
        "static uint32_t crc_u16(uint32_t crc, uint16_t v) { const uint8_t b[2] = { (uint8_t)(v & 0xFFu), (uint8_t)(v >> 8) }; return mrs_crc32(crc, b, 2u); }",
        "static uint32_t crc_f32(uint32_t crc, float x) { uint32_t u = bits_of(x); const uint8_t b[4] = { (uint8_t)(u & 0xFFu), (uint8_t)((u >> 8) & 0xFFu), (uint8_t)((u >> 16) & 0xFFu), (uint8_t)(u >> 24) }; return mrs_crc32(crc, b, 4u); }",
        "static void print_frame(const char *name, unsigned k, const uint8_t *buf) { unsigned i; printf(\"%s %u \", name, k); for (i = 0u; i < 8u; i++) { printf(\"%02x\", (unsigned)buf[i]); } }",
        _c_array("uint32_t", "DEF_BITS", default_bits),
        _c_array("uint32_t", "ABOVE_BITS", above),
        _c_array("uint32_t", "BELOW_BITS", below),
        _c_array("uint32_t", "MID_BITS", [f32_bits(float(mid_values[p.name])) for p in params]),
        _c_array("uint32_t", "NONINT_BITS", nonint),
        _c_array("uint8_t", "IS_INT", is_int, "{}u"),
        "static const char *const NAMES[] = { " + ", ".join(f'"{p.name}"' for p in params) + " };",
        "int main(void)\n{",
        "    mrs_params_t p;\n    float v;\n    uint16_t i;\n    uint32_t crc;\n    size_t k;",
        f"    CHECK(MRS_PARAM_COUNT == {n}u);",
        "    mrs_params_defaults(&p);",
        f"    for (i = 0u; i < {n}u; i++) {{",
        "        CHECK(mrs_param_get(&p, i, &v) == 0 && bits_of(v) == DEF_BITS[i]);",
        "        CHECK(bits_of(MRS_PARAM_META[i].def) == DEF_BITS[i]);",
        "        CHECK(strcmp(MRS_PARAM_META[i].name, NAMES[i]) == 0 && mrs_param_find(NAMES[i]) == (int)i);",
        "        CHECK(mrs_param_set(&p, i, float_of(ABOVE_BITS[i])) == -2);",
        "        CHECK(mrs_param_set(&p, i, float_of(BELOW_BITS[i])) == -2);",
        "        CHECK(mrs_param_set(&p, i, NAN) == -2);",
        "        CHECK(mrs_param_set(&p, i, INFINITY) == -2);",
        "        CHECK(mrs_param_set(&p, i, -INFINITY) == -2);",
        "        if (IS_INT[i] != 0u && NONINT_BITS[i] != 0u) { CHECK(mrs_param_set(&p, i, float_of(NONINT_BITS[i])) == -2); }",
        "        CHECK(mrs_param_get(&p, i, &v) == 0 && bits_of(v) == DEF_BITS[i]);",
        "    }",
        "    CHECK(mrs_params_check(&p) == 0u);",
        f"    CHECK(mrs_params_crc(&p) == 0x{params_crc(defaults(params), params):08X}u);",
        f"    CHECK(MRS_PARAM_META_CRC == 0x{meta_crc(params):08X}u);",
        f"    CHECK(mrs_param_set(&p, {n}u, 0.0f) == -1 && mrs_param_get(&p, {n}u, &v) == -1);",
        '    CHECK(mrs_param_find("NO_SUCH_PARAM") == -1 && mrs_param_find("") == -1 && mrs_param_find(NULL) == -1);',
        f"    for (i = 0u; i < {n}u; i++) {{",
        "        CHECK(mrs_param_set(&p, i, float_of(MID_BITS[i])) == 0);",
        "        CHECK(mrs_param_get(&p, i, &v) == 0 && bits_of(v) == MID_BITS[i]);",
        "    }",
        f"    CHECK(mrs_params_crc(&p) == 0x{params_crc(mid_values, params):08X}u);",
        "    mrs_params_defaults(&p);",
        f"    p.{params[corrupt].field} = float_of(ABOVE_BITS[{corrupt}]);",
        f"    CHECK(mrs_params_check(&p) == {corrupt + 1}u);",
        f"    p.{params[corrupt].field} = NAN;",
        f"    CHECK(mrs_params_check(&p) == {corrupt + 1}u);",
        '    CHECK(mrs_crc32(0u, (const uint8_t *)"123456789", 9u) == 0xCBF43926u);',
        '    CHECK(mrs_crc32(mrs_crc32(0u, (const uint8_t *)"1234", 4u), (const uint8_t *)"56789", 5u) == 0xCBF43926u);',
        '    CHECK(mrs_crc8((const uint8_t *)"123456789", 9u) == 0x4Bu);',
        "    crc = crc_u16(0u, MRS_LUT.n_v);\n    crc = crc_u16(crc, MRS_LUT.n_m);",
        "    crc = crc_f32(crc, MRS_LUT.v0_min_m_s);\n    crc = crc_f32(crc, MRS_LUT.v0_step_m_s);",
        "    crc = crc_f32(crc, MRS_LUT.mass_min_kg);\n    crc = crc_f32(crc, MRS_LUT.mass_step_kg);",
        "    for (k = 0u; k < (size_t)MRS_LUT.n_v * (size_t)MRS_LUT.n_m; k++) { crc = crc_f32(crc, MRS_LUT.current_A[k]); }",
        f"    CHECK(crc == MRS_LUT.crc && MRS_LUT.crc == 0x{table_crc:08X}u);",
    ]
    for msg in db.messages:
        cg = CodeGenMessage(msg)
        snake = {s.signal.name: s.snake_name for s in cg.cg_signals}
        sigs, rows = cases[msg.name]
        m = cg.snake_name
        vals = ", ".join("{ " + ", ".join(f"{float(np.float32(x))!r}f" for x in values) + " }" for values, _ in rows)
        lines += [
            "    {",
            f"        static const float IN[{len(rows)}][{len(sigs)}] = {{ {vals} }};",
            "        " + _c_array("uint8_t", "CNT", [c for _, c in rows], "{}u"),
            "        unsigned r;",
            f"        for (r = 0u; r < {len(rows)}u; r++) {{",
            f"            struct mrs_can_{m}_t msg, back;",
            "            uint8_t buf[8];",
            "            memset(&msg, 0, sizeof msg);",
        ]
        for j, s in enumerate(sigs):
            lines.append(f"            msg.{snake[s.name]} = mrs_can_{m}_{snake[s.name]}_encode(IN[r][{j}]);")
        lines += [
            "            msg.counter = CNT[r];\n            msg.crc = 0u;",
            f"            CHECK(mrs_can_{m}_pack(buf, &msg, sizeof buf) == 8);",
            "            mrs_can_seal(buf);",
            "            CHECK(mrs_can_crc_ok(buf) == 1 && mrs_can_counter(buf) == CNT[r]);",
            f"            CHECK(mrs_can_{m}_unpack(&back, buf, sizeof buf) == 0);",
            f'            print_frame("{msg.name}", r, buf);',
        ]
        for s in msg.signals:
            lines.append(f'            printf(" %ld", (long)back.{snake[s.name]});')
        lines += ['            printf("\\n");', "        }", "    }"]
    lines += ['    printf("failures %d\\n", failures);', "    return failures == 0 ? 0 : 1;", "}"]
    return "\n".join(lines) + "\n"


def test_generated_c_against_python(tmp_path):
    gcc, _ = _compilers()
    if gcc is None:
        pytest.skip("gcc not installed")
    params = load_params(CONFIG)
    table = lut.load_table(CONFIG)
    db = _dbc()
    cases = _can_cases(db, per_message=200)
    program = tmp_path / "codegen_check.c"
    program.write_text(_c_program(params, table.crc(), db, cases))
    exe = tmp_path / "codegen_check"
    build = subprocess.run([gcc, *CFLAGS, f"-I{CORE}", f"-I{GEN}", *map(str, sorted(GEN.glob("*.c"))),
                            *map(str, FIXED_C), str(program), "-o", str(exe), "-lm"], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30)
    assert "failures 0" in run.stdout and run.returncode == 0, run.stdout[-3000:]
    lines = [line.split() for line in run.stdout.splitlines() if not line.startswith("failures")]
    assert len(lines) == sum(len(rows) for _, rows in cases.values())
    mismatches = []
    for name, k, hexbytes, *raw in lines:
        msg = db.get_message_by_name(name)
        sigs, rows = cases[name]
        values, count = rows[int(k)]
        expected = can_crc.encode(msg, {s.name: v for s, v in zip(sigs, values, strict=True)}, count)
        if bytes.fromhex(hexbytes) != expected:
            mismatches.append((name, k, hexbytes, expected.hex(), values))
            continue
        decoded = msg.decode(expected, decode_choices=False, scaling=False)
        assert [int(x) for x in raw] == [decoded[s.name] for s in msg.signals]
    assert not mismatches, mismatches[:5]
