"""Flashing (issue 5 item 4): the sealed image header, check_image, `mrseat fw check` and `mrseat flash`.

The image is built into a temporary directory with mrseat.fw.build. `mrseat flash` runs the real stm32loader (as a
program) against a fake AN3155 bootloader on a pseudo-terminal (an3155_fake.py). A pty is a byte pipe without the
line settings of a UART: stm32loader drives RTS/DTR (BOOT0/RESET) and sets even parity, which a pty refuses
(ENOTTY for the modem ioctls; EINVAL for PARENB on this kernel). The stm32loader process therefore starts with a
sitecustomize that makes exactly those calls succeed without effect, as they do on a USB-UART whose modem lines are
not wired; stm32loader and pyserial themselves run unchanged. Every wait is bounded (stm32loader runs are capped at
10 s each), the fake's thread is joined and its descriptors closed.
"""
from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from an3155_fake import OLD_BYTE, SECTOR_SIZES, FakeBootloader

from mrseat import cli, fw
from mrseat.link import flashing as flash_cli, image
from mrseat.link.image import ImageError, check_bytes, check_image, read_image

FIRMWARE = fw.FIRMWARE_DIR
ARM_APT = "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi"
STEP_CAP_S = 10.0


def _load_seal():
    spec = importlib.util.spec_from_file_location("seal_image", FIRMWARE / "tools" / "seal_image.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


seal = _load_seal()


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[Path, Path, Path]:
    """(build dir, mrseat.elf, mrseat.bin) of a fresh STM32F405 build."""
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip(f"arm-none-eabi-gcc is not installed ({ARM_APT})")
    build_dir = tmp_path_factory.mktemp("flash-build")
    try:
        elf, bin_ = fw.build("stm32f405", build_dir)
    except fw.ToolchainMissing as exc:
        pytest.skip(str(exc))
    return build_dir, elf, bin_


def _variant(tmp_path: Path, data: bytes, name: str = "variant.bin") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def _resealed(data: bytes, board_id: int | None = None) -> bytes:
    return seal.seal_bytes(data, image.HEADER_OFFSET, board_id)


# ---------------------------------------------------------------------------------------------- header and checks
def test_header_constants_agree_with_mrs_image_h():
    text = (FIRMWARE / "port" / "stm32f405" / "mrs_image.h").read_text()
    defines = dict(re.findall(r"^#define (MRS_IMAGE_\w+) (\S+)", text, re.MULTILINE))
    assert defines["MRS_IMAGE_MAGIC"] == '"MRSI"' and image.MAGIC == seal.MAGIC == b"MRSI"
    assert int(defines["MRS_IMAGE_HEADER_VERSION"].rstrip("u"), 0) == image.HEADER_VERSION == seal.HEADER_VERSION
    assert int(defines["MRS_IMAGE_BOARD_STM32F405"].rstrip("u"), 0) == image.BOARD_STM32F405 == 0x0405
    assert int(defines["MRS_IMAGE_HEADER_OFFSET"].rstrip("u"), 0) == image.HEADER_OFFSET == 4 * (16 + 82)
    assert image.HEADER.format == seal.HEADER.format and image.HEADER.size == 20
    ld = (FIRMWARE / "port" / "stm32f405" / "stm32f405.ld").read_text()
    assert "ORIGIN(FLASH) + 0x188" in ld and "LENGTH = 896K" in ld


def test_check_image_passes_on_the_built_image(built):
    _, elf, bin_ = built
    data = bin_.read_bytes()
    info = check_image(bin_)
    assert (info.format, info.board, info.board_id, info.header_version) == ("bin", "STM32F405", 0x0405, 1)
    assert info.size_bytes == len(data) <= image.CODE_REGION_BYTES
    magic, _version, _board, size_field, crc_field, note = struct.unpack_from("<4sHHIII", data, image.HEADER_OFFSET)
    assert (magic, size_field, crc_field) == (b"MRSI", len(data), info.crc32)
    assert info.crc32 == seal.image_crc(data, image.HEADER_OFFSET)
    assert info.initial_sp == image.SRAM_END and info.reset_handler % 2 == 1
    notes = subprocess.run(["arm-none-eabi-readelf", "-n", str(elf)], capture_output=True, text=True, timeout=30,
                           check=True).stdout
    assert re.search(r"Build ID: ([0-9a-f]{40})", notes).group(1) == info.build_id
    symbols = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, timeout=30,
                             check=True).stdout
    build_id_symbol = next(line.split() for line in symbols.splitlines() if line.endswith(" _mrs_build_id"))
    assert int(build_id_symbol[0], 16) == note  # the header points at the build-id note
    # the ELF QEMU boots carries the same sealed bytes as the .bin that is flashed
    assert read_image(elf) == (data, "elf")
    assert dataclasses.replace(check_image(elf), path=bin_, format="bin") == info


def test_the_stm32f405_build_stays_incremental(built):
    build_dir, elf, bin_ = built
    sealed = bin_.read_bytes()
    again = fw.make("stm32f405", build_dir)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout, again.stdout + again.stderr
    bin_.unlink()  # regenerated from the sealed ELF, not re-sealed
    proc = fw.make("stm32f405", build_dir)
    assert proc.returncode == 0 and "seal_image" not in proc.stdout and bin_.read_bytes() == sealed
    assert not list(elf.parent.glob("*.tmp")) and not list(elf.parent.glob(".seal-*"))


def _flip(data: bytes) -> bytes:
    out = bytearray(data)
    out[len(out) // 2] ^= 0x01  # in .text
    return bytes(out)


def _even_reset(data: bytes) -> bytes:
    out = bytearray(data)
    struct.pack_into("<I", out, 4, struct.unpack_from("<I", out, 4)[0] & ~1)
    return _resealed(bytes(out))


def _vector(index: int, value: int):
    def change(data: bytes) -> bytes:
        out = bytearray(data)
        struct.pack_into("<I", out, 4 * index, value)
        return _resealed(bytes(out))
    return change


CORRUPTIONS = {
    "flipped byte": (_flip, "CRC", r"CRC 0x[0-9a-f]{8} != 0x[0-9a-f]{8} stored"),
    "other board": (lambda d: _resealed(d, 0x0407), "board", r"board id 0x0407 is not STM32F405 \(0x0405\)"),
    "reset vector even": (_even_reset, "vector table", r"reset handler 0x0800[0-9a-f]{4} is not a Thumb address"),
    "reset vector outside": (_vector(1, 0x080C0001), "vector table", r"reset handler 0x080c0001 is outside the image"),
    "IRQ handler even": (_vector(16 + 20, 0x08000200), "vector table", r"vector 36 \(IRQ 20\) 0x08000200 is not a Thumb"),
    "SP in flash": (_vector(0, 0x08001000), "vector table", r"initial SP 0x08001000 is outside SRAM"),
    "SP misaligned": (_vector(0, 0x2001FFFC), "vector table", r"initial SP 0x2001fffc is not 8-byte aligned"),
    "oversize": (lambda d: d + bytes(image.CODE_REGION_BYTES + 4 - len(d)), "size", r"more than the 917504-byte"),
    "oversize sealed": (lambda d: _resealed(d + bytes(image.CODE_REGION_BYTES + 1 - len(d))), "size", r"917504"),
    "truncated": (lambda d: d[:-100], "size", r"the header says \d+ bytes, the image has \d+ \(truncated"),
    "truncated to the vectors": (lambda d: d[:0x100], "size", r"256 bytes is shorter than"),
    "empty": (lambda d: b"", "size", r"0 bytes is shorter than"),
    "appended": (lambda d: d + b"\xff" * 16, "size", r"padded or appended"),
    "never sealed": (lambda d: d[:0x190] + bytes(8) + d[0x198:], "size", r"the header says 0 bytes.*never sealed"),
    "no header": (lambda d: d[:0x188] + b"XXXX" + d[0x18C:], "header", r"magic b'XXXX' at offset 0x188 is not"),
    "header version": (lambda d: d[:0x18C] + b"\x02\x00" + d[0x18E:], "header", r"header version 2 is not 1"),
}


@pytest.mark.parametrize("case", CORRUPTIONS)
def test_check_image_refuses_a_corrupted_copy(built, tmp_path, case):
    _, _, bin_ = built
    corrupt, check, pattern = CORRUPTIONS[case]
    path = _variant(tmp_path, corrupt(bin_.read_bytes()))
    with pytest.raises(ImageError) as caught:
        check_image(path)
    assert caught.value.check == check, str(caught.value)
    assert str(caught.value).startswith(f"{path}: {check}: ")
    assert re.search(pattern, str(caught.value)), str(caught.value)


def test_an_image_resealed_unchanged_still_passes(built):
    data = built[2].read_bytes()
    assert _resealed(data) == data
    assert check_bytes(_resealed(data, 0x0405)).crc32 == check_image(built[2]).crc32


def test_check_image_refuses_what_is_not_an_arm_image(tmp_path):
    host_elf = Path(os.path.realpath(sys.executable))
    with pytest.raises(ImageError) as caught:
        check_image(host_elf)
    assert caught.value.check == "ELF"
    with pytest.raises(ImageError) as caught:
        check_image(tmp_path / "missing.bin")
    assert caught.value.check == "file"


# ---------------------------------------------------------------------------------------------- the command line
def test_fw_check_prints_the_image_information(built, tmp_path, capsys):
    _, elf, bin_ = built
    assert cli.main(["fw", "check", str(bin_), "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    info = check_image(bin_)
    assert record["board"] == "STM32F405" and record["board_id"] == "0x0405"
    assert record["size_bytes"] == info.size_bytes and record["crc32"] == f"0x{info.crc32:08x}"
    assert record["build_id"] == info.build_id and len(bytes.fromhex(record["build_id"])) == 20
    assert cli.main(["fw", "check", str(elf)]) == 0
    out = capsys.readouterr().out
    assert "STM32F405 image" in out and info.build_id in out and f"CRC 0x{info.crc32:08x}" in out
    bad = _variant(tmp_path, _flip(bin_.read_bytes()))
    assert cli.main(["fw", "check", str(bad)]) == 2
    assert "CRC" in capsys.readouterr().err


def test_flash_dry_run_prints_the_exact_commands(built, capsys):
    _, _, bin_ = built
    assert cli.main(["flash", "--port", "/dev/ttyUSB7", str(bin_), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    sectors = flash_cli.sectors_for(bin_.stat().st_size)
    assert len(lines) == 2
    assert lines[0].endswith(f"--port /dev/ttyUSB7 --baud 115200 --no-progress --erase --address 0x0 "
                             f"--length 0x{sectors * 1024:x}")
    assert lines[1].endswith(f"--port /dev/ttyUSB7 --baud 115200 --no-progress --write --verify --address 0x08000000 "
                             f"--go-address 0x08000000 {bin_}")
    assert cli.main(["flash", "--port", "/dev/ttyUSB7", str(bin_), "--dry-run", "--json", "--baud", "57600",
                     "--no-go"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["dry_run"] is True and "--go-address" not in record["commands"][1]
    assert record["commands"][0][record["commands"][0].index("--baud") + 1] == "57600"


def test_sectors_for_follows_the_f405_sector_map():
    assert [flash_cli.sectors_for(n) for n in (1, 0x4000, 0x4001, 0x10000, 0x10001, 0x20001, 0xE0000)] == \
        [1, 1, 2, 4, 5, 6, 11]
    with pytest.raises(ValueError):
        flash_cli.sectors_for(0xE0001)  # sector 11 is the store


def test_flash_without_stm32loader_exits_2(built, monkeypatch, capsys):
    monkeypatch.setattr(flash_cli, "find_stm32loader", lambda: None)
    assert cli.main(["flash", "--port", "/dev/null", str(built[2])]) == 2
    assert "pip install" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------- through a bootloader
PTY_SHIM = '''\
"""Test shim (tests/link/test_flash.py): a pseudo-terminal has no modem lines and no parity."""
import errno
import fcntl
import termios

_ioctl, _tcsetattr = fcntl.ioctl, termios.tcsetattr
_MODEM = {termios.TIOCMBIS, termios.TIOCMBIC, termios.TIOCMSET}


def ioctl(fd, request, *args):
    try:
        return _ioctl(fd, request, *args)
    except OSError as exc:
        if request in _MODEM and exc.errno in (errno.ENOTTY, errno.EINVAL):
            return args[0] if args else 0
        raise


def tcsetattr(fd, when, attributes):
    try:
        return _tcsetattr(fd, when, attributes)
    except termios.error as exc:
        if exc.args[0] != errno.EINVAL or not attributes[2] & termios.PARENB:
            raise
        attributes = list(attributes)
        attributes[2] &= ~termios.PARENB
        return _tcsetattr(fd, when, attributes)


fcntl.ioctl, termios.tcsetattr = ioctl, tcsetattr
'''


@pytest.fixture
def loader_env(tmp_path, monkeypatch):
    """stm32loader installed, its runs capped at STEP_CAP_S, and the pty shim on its PYTHONPATH."""
    if flash_cli.find_stm32loader() is None:
        pytest.skip("stm32loader is not installed (pip install -e '.[flash]')")
    shim = tmp_path / "pty-shim"
    shim.mkdir()
    (shim / "sitecustomize.py").write_text(PTY_SHIM)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(shim), os.environ.get("PYTHONPATH")])))
    steps = flash_cli.loader_steps
    monkeypatch.setattr(flash_cli, "loader_steps", lambda *a, **k: [
        dataclasses.replace(s, timeout_s=min(s.timeout_s, STEP_CAP_S)) for s in steps(*a, **k)])


@pytest.mark.parametrize("extended_erase", [True, False], ids=["extended-erase", "erase"])
def test_flash_writes_and_verifies_through_the_bootloader(built, loader_env, capsys, extended_erase):
    _, elf, bin_ = built
    data = bin_.read_bytes()
    sectors = flash_cli.sectors_for(len(data))
    with FakeBootloader(extended_erase=extended_erase) as fake:
        started = time.monotonic()
        status = cli.main(["flash", "--port", fake.port, str(elf if extended_erase else bin_), "--json"])
        elapsed = time.monotonic() - started
        captured = capsys.readouterr()
        assert fake.error is None, repr(fake.error)
    assert status == 0, captured.err
    record = json.loads(captured.out)
    assert record["verified"] is True and record["chip_id"] == "0x413"
    assert record["sectors_erased"] == list(range(sectors)) == fake.erased
    assert fake.flash_at(0x08000000, len(data)) == data
    erased_end = sum(SECTOR_SIZES[:sectors])
    assert fake.flash_at(0x08000000 + len(data), erased_end - len(data)) == b"\xff" * (erased_end - len(data))
    assert set(fake.flash_at(0x080E0000, 0x20000)) == {OLD_BYTE}  # the parameter store is kept
    assert fake.writes[0][0] == 0x08000000 and sum(len(d) for _, d in fake.writes) >= len(data)
    assert fake.go_address == 0x08000000
    assert fake.syncs == 1  # the second run finds the bootloader synchronised (0x7F -> silence, NACK)
    print(f"flashed {len(data)} bytes in {elapsed:.1f} s ({[s['seconds'] for s in record['steps']]} s per run)")


def test_a_refused_image_never_opens_the_port(built, loader_env, tmp_path, capsys):
    bad = _variant(tmp_path, _resealed(built[2].read_bytes(), 0x0407))
    with FakeBootloader() as fake:
        assert cli.main(["flash", "--port", fake.port, str(bad)]) == 2
        time.sleep(0.2)
        assert bytes(fake.received) == b"" and fake.syncs == 0
    err = capsys.readouterr().err
    assert "refused" in err and "board id 0x0407 is not STM32F405 (0x0405)" in err


def test_another_chip_is_erased_but_never_written(built, loader_env, capsys):
    with FakeBootloader(chip_id=0x419) as fake:
        assert cli.main(["flash", "--port", fake.port, str(built[2])]) == 1
        assert fake.writes == [] and fake.go_address is None
    assert "chip id 0x419, not STM32F405 (0x413): nothing written" in capsys.readouterr().err


def test_a_failing_stm32loader_exits_1_with_its_stderr(built, loader_env, capsys):
    with FakeBootloader(nack=frozenset({0x44})) as fake:
        assert cli.main(["flash", "--port", fake.port, str(built[2])]) == 1
        assert fake.erased == [] and fake.writes == []
    err = capsys.readouterr().err
    assert "stm32loader (erase) failed with status 1" in err and "Erase failed" in err
