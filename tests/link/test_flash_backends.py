"""`mrseat flash --method dfu|swd` (issue 17 part 2): the DfuSe file, the dfu-util and OpenOCD runs, the refusals.

No USB device or SWD probe can be attached here, so: the DfuSe file is checked by dfu-util's own dfu-suffix and
dfu-prefix and parsed back; the generated OpenOCD config is loaded by the real openocd (configs only, then shutdown);
the real dfu-util and openocd are run against no device and must fail as exit 1 with their own message; and a fake
dfu-util / openocd placed first on PATH records every call, to prove a refused image never runs a program and that
an accepted one runs exactly the printed command on exactly the checked bytes.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import zlib
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st
from test_flash import _flip, _resealed, _variant  # the image corruptions of the serial tests

from mrseat import cli, fw
from mrseat.link import dfuse, flashing, image

ARM_APT = "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi"
TOOL_CAP_S = 20.0

FAKE_TOOL = '''#!{python}
"""Fake {name} (tests/link/test_flash_backends.py): records its argv and the files it was given, then answers."""
import json, os, shutil, sys
record = os.environ["FAKE_RECORD_DIR"]
n = len([f for f in os.listdir(record) if f.endswith(".json")])
files = {{}}
for i, arg in enumerate(sys.argv):
    if os.path.isfile(arg):
        files[arg] = os.path.join(record, f"{{n}}-{{i}}-" + os.path.basename(arg))
        shutil.copyfile(arg, files[arg])
    for word in arg.split():
        if os.path.isfile(word):
            files[word] = os.path.join(record, f"{{n}}-{{i}}w-" + os.path.basename(word))
            shutil.copyfile(word, files[word])
with open(os.path.join(record, f"{{n}}.json"), "w") as out:
    json.dump({{"argv": sys.argv, "files": files}}, out)
print(os.environ.get("FAKE_OUTPUT", ""))
sys.exit(int(os.environ.get("FAKE_STATUS", "0")))
'''


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[Path, Path]:
    """(mrseat.elf, mrseat.bin) of a fresh STM32F405 build."""
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip(f"arm-none-eabi-gcc is not installed ({ARM_APT})")
    try:
        return fw.build("stm32f405", tmp_path_factory.mktemp("backends-build"))
    except fw.ToolchainMissing as exc:
        pytest.skip(str(exc))


def need(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        pytest.skip(f"{tool} is not installed (apt-get install {'openocd' if tool == 'openocd' else 'dfu-util'})")
    return path


@pytest.fixture
def fake_tools(tmp_path, monkeypatch):
    """A fake dfu-util and openocd first on PATH; returns the list of their recorded calls (read lazily)."""
    bin_dir, record = tmp_path / "fake-bin", tmp_path / "fake-calls"
    bin_dir.mkdir()
    record.mkdir()
    for name in ("dfu-util", "openocd"):
        path = bin_dir / name
        path.write_text(FAKE_TOOL.format(python=sys.executable, name=name))
        path.chmod(0o755)
    monkeypatch.setenv("PATH", os.pathsep.join([str(bin_dir), os.environ.get("PATH", "")]))
    monkeypatch.setenv("FAKE_RECORD_DIR", str(record))

    def calls() -> list[dict]:
        return [json.loads((record / f"{k}.json").read_text()) for k in range(len(list(record.glob("*.json"))))]
    return calls


@pytest.fixture
def capped(monkeypatch):
    """Real tool runs capped at TOOL_CAP_S each (they fail at once without a device; the cap bounds a hang)."""
    for name in ("dfu_steps", "swd_steps"):
        steps = getattr(flashing, name)
        monkeypatch.setattr(flashing, name, lambda *a, _steps=steps, **k: [
            flashing.Step(s.name, s.argv, min(s.timeout_s, TOOL_CAP_S)) for s in _steps(*a, **k)])


# ---------------------------------------------------------------------------------------------- the DfuSe file
def test_dfuse_file_of_the_image_parses_back_and_passes_dfu_suffix(built, tmp_path, capsys):
    elf, bin_ = built
    data = bin_.read_bytes()
    out = tmp_path / "out" / "mrseat.dfu"  # the directory is made
    assert cli.main(["flash", "--method", "dfu", str(elf), "--dry-run", "--dfu-out", str(out)]) == 0
    assert f"{out}: DfuSe file written" in capsys.readouterr().out
    written = out.read_bytes()
    parsed = dfuse.parse(written)
    assert (parsed.vendor_id, parsed.product_id, parsed.alternate_setting) == (0x0483, 0xDF11, 0)
    assert parsed.target_name == "Internal Flash"
    assert [(e.address, e.data) for e in parsed.elements] == [(0x08000000, data)]  # the ELF's flash bytes
    assert len(written) == 11 + 274 + 8 + len(data) + 16
    assert parsed.crc == (~zlib.crc32(written[:-4])) & 0xFFFFFFFF
    suffix = subprocess.run([need("dfu-suffix"), "--check", str(out)], capture_output=True, text=True, timeout=30)
    assert suffix.returncode == 0, suffix.stderr
    fields = dict(re.findall(r"^([A-Za-z ]+):\s+(0x[0-9A-F]+|\d+)$", suffix.stdout, re.MULTILINE))
    assert fields == {"BCD device": "0xFFFF", "Product ID": "0xDF11", "Vendor ID": "0x0483", "BCD DFU": "0x011A",
                      "Length": "16", "CRC": f"0x{parsed.crc:08X}"}
    # dfu-prefix knows the TI Stellaris and NXP LPC prefixes: a DfuSe file carries neither, only the suffix
    prefix = subprocess.run([need("dfu-prefix"), "--check", str(out)], capture_output=True, text=True, timeout=30)
    assert prefix.returncode == 0 and "Product ID:\t0xDF11" in prefix.stdout
    assert "prefix with the following" not in prefix.stdout
    # the same file from the .bin
    again = tmp_path / "again.dfu"
    assert cli.main(["flash", "--method", "dfu", str(bin_), "--dry-run", "--dfu-out", str(again)]) == 0
    assert again.read_bytes() == written


def test_a_damaged_dfuse_file_is_caught_by_dfu_suffix_and_by_parse(built, tmp_path):
    good = dfuse.build(built[1].read_bytes(), 0x08000000)
    damaged = bytearray(good)
    damaged[11 + 274 + 8 + 0x200] ^= 0x10  # in the image
    path = _variant(tmp_path, bytes(damaged), "damaged.dfu")
    suffix = subprocess.run([need("dfu-suffix"), "--check", str(path)], capture_output=True, text=True, timeout=30)
    assert "DFU suffix CRC does not match" in suffix.stderr
    with pytest.raises(dfuse.DfuseError, match=r"suffix: CRC 0x[0-9a-f]{8} != 0x[0-9a-f]{8} stored"):
        dfuse.parse(bytes(damaged))
    with pytest.raises(dfuse.DfuseError, match="DFUImageSize"):
        body = good[:-16] + b"\0"  # one byte more before the suffix, CRC made right
        unsigned = body + good[-16:-4]
        dfuse.parse(unsigned + dfuse.dfu_crc(unsigned).to_bytes(4, "little"))
    with pytest.raises(dfuse.DfuseError, match="shorter"):
        dfuse.parse(b"DfuSe")


@settings(max_examples=40, deadline=None)
@given(payload=st.binary(min_size=0, max_size=600), address=st.integers(0, 0xFFFFFFFF), alt=st.integers(0, 255))
def test_dfuse_build_and_parse_are_inverse(payload, address, alt):
    parsed = dfuse.parse(dfuse.build(payload, address, alternate_setting=alt))
    assert parsed.elements == (dfuse.Element(address, payload),) and parsed.alternate_setting == alt


# ---------------------------------------------------------------------------------------------- the commands
def test_dfu_dry_run_prints_the_dfu_util_command(built, capsys):
    _, bin_ = built
    assert cli.main(["flash", "--method", "dfu", str(bin_), "--dry-run", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["commands"][0][1:] == ["-d", "0483:df11", "-a", "0", "-s", ":leave", "-D", "TMPDIR/mrseat.dfu"]
    assert Path(record["commands"][0][0]).name == "dfu-util" and record["dfu_file"] is None
    assert 0 < record["timeouts_s"][0] < 600


def test_swd_dry_run_prints_the_openocd_command_and_config(built, capsys):
    _, bin_ = built
    info = image.check_image(bin_)
    sectors = flashing.sectors_for(info.size_bytes)
    assert cli.main(["flash", "--method", "swd", str(bin_), "--dry-run", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["commands"][0][1:] == ["-f", "TMPDIR/mrseat-stm32f405.cfg", "-c",
                                         "program TMPDIR/mrseat.bin 0x08000000 verify reset exit"]
    config = record["config"]
    assert "source [find interface/stlink.cfg]\nsource [find target/stm32f4x.cfg]\n" in config
    assert f"sectors it writes: 0-{sectors - 1}" in config and "sector 11, the parameter store, is kept" in config
    assert f"CRC 0x{info.crc32:08x}" in config
    assert cli.main(["flash", "--method", "swd", str(bin_), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert text.splitlines()[0].endswith("-c 'program TMPDIR/mrseat.bin 0x08000000 verify reset exit'")


def test_the_generated_openocd_config_loads_in_openocd(built, tmp_path):
    """openocd reads the config (the interface and target scripts of its Debian package) and stops before init."""
    config = tmp_path / "mrseat-stm32f405.cfg"
    config.write_text(flashing.openocd_config(image.check_image(built[1])))
    proc = subprocess.run([need("openocd"), "-f", str(config), "-c", "echo [flash list]; shutdown"], capture_output=True,
                          text=True, timeout=30, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    assert "stm32f2x" in proc.stdout + proc.stderr  # the F4 flash bank the target script declares
    assert "shutdown command invoked" in proc.stderr


@pytest.mark.parametrize("method,package", [("dfu", "dfu-util"), ("swd", "openocd")])
def test_a_missing_tool_is_a_named_error(built, tmp_path, monkeypatch, capsys, method, package):
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty directory: no dfu-util, no openocd
    assert cli.main(["flash", "--method", method, str(built[1])]) == 2
    err = capsys.readouterr().err
    assert f"apt-get install {package}" in err and "Traceback" not in err


@pytest.mark.parametrize("argv,message", [
    (["--method", "serial"], "--port DEV is required with --method serial"),
    ([], "--port DEV is required"),
    (["--method", "dfu", "--port", "/dev/ttyUSB0"], "--port is only for --method serial"),
    (["--method", "swd", "--no-go"], "--no-go is only for --method serial"),
    (["--method", "swd", "--baud", "57600"], "--baud is only for --method serial"),
    (["--method", "swd", "--dfu-out", "x.dfu"], "--dfu-out is only for --method dfu"),
    (["--method", "dfu", "--dfu-out", "x.bin"], "unsupported file type '.bin'"),
])
def test_wrong_flag_combinations_exit_2(built, fake_tools, capsys, argv, message):
    assert cli.main(["flash", str(built[1]), *argv]) == 2
    assert message in capsys.readouterr().err
    assert fake_tools() == []


# ---------------------------------------------------------------------------------------------- refusals first
REFUSALS = {
    "other board": (lambda d: _resealed(d, 0x0407), "board id 0x0407 is not STM32F405 (0x0405)"),
    "too big": (lambda d: _resealed(d + bytes(image.CODE_REGION_BYTES + 1 - len(d))), "917504-byte code region"),
    "bad CRC": (_flip, "stored"),
}


@pytest.mark.parametrize("method", ["dfu", "swd"])
@pytest.mark.parametrize("case", REFUSALS)
def test_a_refused_image_never_runs_the_tool(built, tmp_path, fake_tools, capsys, method, case):
    corrupt, message = REFUSALS[case]
    bad = _variant(tmp_path, corrupt(built[1].read_bytes()))
    out = tmp_path / "never.dfu"
    extra = ["--dfu-out", str(out)] if method == "dfu" else []
    assert cli.main(["flash", "--method", method, str(bad), *extra]) == 2
    err = capsys.readouterr().err
    assert "refused" in err and message in err
    assert fake_tools() == [] and not out.exists()


# ---------------------------------------------------------------------------------------------- the runs
def test_dfu_runs_dfu_util_once_on_the_checked_bytes(built, fake_tools, capsys, monkeypatch):
    elf, bin_ = built
    monkeypatch.setenv("FAKE_OUTPUT", "Download done.\nFile downloaded successfully")
    assert cli.main(["flash", "--method", "dfu", str(elf), "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    [call] = fake_tools()
    assert call["argv"][1:-1] == ["-d", "0483:df11", "-a", "0", "-s", ":leave", "-D"]
    assert record["commands"] == [[shutil.which("dfu-util"), *call["argv"][1:]]]
    sent = dfuse.parse(Path(call["files"][call["argv"][-1]]).read_bytes())
    assert sent.elements == (dfuse.Element(0x08000000, bin_.read_bytes()),)
    assert record["method"] == "dfu" and record["verified"] is False and record["started"] is True
    assert record["sectors_erased"] == list(range(flashing.sectors_for(bin_.stat().st_size)))
    assert not Path(call["argv"][-1]).exists()  # the temporary DfuSe file is removed


def test_swd_runs_openocd_once_with_the_config_and_the_checked_bytes(built, fake_tools, capsys, monkeypatch):
    elf, bin_ = built
    monkeypatch.setenv("FAKE_OUTPUT", "** Programming Finished **\n** Verify Started **\n** Verified OK **")
    assert cli.main(["flash", "--method", "swd", str(elf)]) == 0
    assert "over SWD (openocd), verified" in capsys.readouterr().out
    [call] = fake_tools()
    argv = call["argv"]
    assert argv[1] == "-f" and argv[3] == "-c" and len(argv) == 5
    config, image_bin = argv[2], argv[4].split()[1]
    assert argv[4] == f"program {image_bin} 0x08000000 verify reset exit"
    assert Path(call["files"][config]).read_text() == flashing.openocd_config(image.check_image(elf))
    assert Path(call["files"][image_bin]).read_bytes() == bin_.read_bytes()


def test_openocd_without_a_verification_is_a_failure(built, fake_tools, capsys, monkeypatch):
    monkeypatch.setenv("FAKE_OUTPUT", "** Programming Finished **")
    assert cli.main(["flash", "--method", "swd", str(built[1])]) == 1
    assert "openocd (program) did not report a verification" in capsys.readouterr().err


@pytest.mark.parametrize("method,tool", [("dfu", "dfu-util"), ("swd", "openocd")])
def test_a_failing_tool_exits_1_with_its_output(built, fake_tools, capsys, monkeypatch, method, tool):
    monkeypatch.setenv("FAKE_STATUS", "74")
    monkeypatch.setenv("FAKE_OUTPUT", "the fake's last words")
    assert cli.main(["flash", "--method", method, str(built[1])]) == 1
    err = capsys.readouterr().err
    assert f"{tool} (" in err and "failed with status 74" in err and "the fake's last words" in err


@pytest.mark.parametrize("method,tool,message", [
    ("dfu", "dfu-util", "No DFU capable USB device available"),
    ("swd", "openocd", "open failed"),
])
def test_the_real_tool_without_a_device_exits_1(built, capped, capsys, method, tool, message):
    need(tool)
    assert cli.main(["flash", "--method", method, str(built[1])]) == 1
    err = capsys.readouterr().err
    assert f"{tool} (" in err and message in err, err
