#!/usr/bin/env python3
"""Seal the STM32F405 image: fill the image size and CRC-32 of its header after linking.

The Makefile's post-link step (target stm32f405)::

    python3 tools/seal_image.py --objcopy arm-none-eabi-objcopy --bin build/stm32f405/mrseat.bin mrseat.elf.tmp

1. ``objcopy -O binary`` the linked ELF (the bytes written to flash at 0x08000000);
2. find the header (section .mrs_image_header, port/stm32f405/mrs_image.h) in it, check its magic and version,
   set the size field to the length of the binary and the CRC field to zlib.crc32 of the binary with the CRC
   field read as zero (the size field is covered by the CRC);
3. write the 20 header bytes into the ELF with ``objcopy --update-section``, so the ELF that QEMU boots and the
   .bin that is flashed hold the same header;
4. regenerate the .bin from the sealed ELF, check it is exactly the sealed bytes, and put it in place.

Standard library only: make runs it with the project's virtualenv python or the system python3. The functions
(seal_bytes, image_crc, header_offset) are also what the tests use to re-seal a modified image.
"""
from __future__ import annotations

import argparse
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib
from pathlib import Path

HEADER_SECTION = ".mrs_image_header"
MAGIC = b"MRSI"
HEADER_VERSION = 1
# magic, header version, board id, image size, image CRC, address of the build-id note (mrs_image_header_t)
HEADER = struct.Struct("<4sHHIII")
BOARD_OFFSET = 6
SIZE_OFFSET = 8
CRC_OFFSET = 12
OBJCOPY_TIMEOUT_S = 60.0


class SealError(Exception):
    """The image cannot be sealed: the message says why."""


def image_crc(image: bytes, header_offset: int) -> int:
    """zlib.crc32 of the image with the CRC field of its header read as zero."""
    crc_at = header_offset + CRC_OFFSET
    crc = zlib.crc32(image[:crc_at])
    crc = zlib.crc32(b"\0\0\0\0", crc)
    return zlib.crc32(image[crc_at + 4:], crc)


def seal_bytes(image: bytes, header_offset: int, board_id: int | None = None) -> bytes:
    """The image with its header's size and CRC filled in (and its board id replaced, when given)."""
    if len(image) < header_offset + HEADER.size:
        raise SealError(f"image of {len(image)} bytes is too short for a header at offset {header_offset:#x}")
    magic, version, board, _size, _crc, _note = HEADER.unpack_from(image, header_offset)
    if magic != MAGIC:
        raise SealError(f"no image header at offset {header_offset:#x}: magic {magic!r}, expected {MAGIC!r}")
    if version != HEADER_VERSION:
        raise SealError(f"image header version {version}, this script seals version {HEADER_VERSION}")
    out = bytearray(image)
    if board_id is not None:
        struct.pack_into("<H", out, header_offset + BOARD_OFFSET, board_id)
    struct.pack_into("<II", out, header_offset + SIZE_OFFSET, len(out), 0)
    struct.pack_into("<I", out, header_offset + CRC_OFFSET, image_crc(bytes(out), header_offset))
    return bytes(out)


def _elf32(data: bytes) -> tuple[list[tuple[int, int, int, int]], dict[str, tuple[int, int, int]]]:
    """Program headers (type, offset, paddr, filesz) and sections by name (addr, size, offset) of an ELF32 (LE)."""
    if data[:4] != b"\x7fELF" or data[4] != 1 or data[5] != 1:
        raise SealError("not a little-endian 32-bit ELF file")
    (e_phoff, e_shoff) = struct.unpack_from("<II", data, 28)
    (e_phentsize, e_phnum, e_shentsize, e_shnum, e_shstrndx) = struct.unpack_from("<HHHHH", data, 42)
    segments = []
    for i in range(e_phnum):
        p_type, p_offset, _vaddr, p_paddr, p_filesz = struct.unpack_from("<IIIII", data, e_phoff + i * e_phentsize)
        segments.append((p_type, p_offset, p_paddr, p_filesz))
    headers = [struct.unpack_from("<IIIIII", data, e_shoff + i * e_shentsize) for i in range(e_shnum)]
    strtab_offset = headers[e_shstrndx][4] if e_shstrndx < len(headers) else 0
    sections = {}
    for sh_name, _type, _flags, sh_addr, sh_offset, sh_size in headers:
        end = data.index(b"\0", strtab_offset + sh_name)
        sections[data[strtab_offset + sh_name:end].decode("ascii", "replace")] = (sh_addr, sh_size, sh_offset)
    return segments, sections


def header_offset(elf: bytes) -> int:
    """Offset of the image header in the ELF's binary image (objcopy -O binary starts at the lowest load address)."""
    segments, sections = _elf32(elf)
    if HEADER_SECTION not in sections:
        raise SealError(f"the ELF has no {HEADER_SECTION} section (startup_stm32f405.c, stm32f405.ld)")
    _addr, size, offset = sections[HEADER_SECTION]
    if size != HEADER.size:
        raise SealError(f"{HEADER_SECTION} is {size} bytes, mrs_image_header_t is {HEADER.size}")
    loaded = [(p_offset, p_paddr, p_filesz) for p_type, p_offset, p_paddr, p_filesz in segments
              if p_type == 1 and p_filesz > 0]  # PT_LOAD
    if not loaded:
        raise SealError("the ELF has no loadable segment")
    base = min(p_paddr for _off, p_paddr, _size in loaded)
    for p_offset, p_paddr, p_filesz in loaded:
        if p_offset <= offset and offset + size <= p_offset + p_filesz:
            return p_paddr + (offset - p_offset) - base
    raise SealError(f"{HEADER_SECTION} is in no loadable segment")


def _objcopy(objcopy: str, *args: str) -> None:
    try:
        proc = subprocess.run([objcopy, *args], capture_output=True, text=True, timeout=OBJCOPY_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise SealError(f"{objcopy} {' '.join(args)} did not finish within {OBJCOPY_TIMEOUT_S:g} s") from None
    except OSError as exc:
        raise SealError(f"cannot run {objcopy}: {exc}") from None
    if proc.returncode != 0:
        raise SealError(f"{objcopy} {' '.join(args)} failed ({proc.returncode}):\n{proc.stdout}{proc.stderr}")


def seal_elf(elf: Path, bin_out: Path, objcopy: str = "arm-none-eabi-objcopy", board_id: int | None = None) -> bytes:
    """Seal the ELF in place and write the sealed binary to bin_out; the sealed binary."""
    elf, bin_out = Path(elf), Path(bin_out)
    bin_out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".seal-", dir=bin_out.parent))
    try:
        _objcopy(objcopy, "-O", "binary", str(elf), str(work / "unsealed.bin"))
        offset = header_offset(elf.read_bytes())
        sealed = seal_bytes((work / "unsealed.bin").read_bytes(), offset, board_id)
        (work / "header.bin").write_bytes(sealed[offset:offset + HEADER.size])
        _objcopy(objcopy, "--update-section", f"{HEADER_SECTION}={work / 'header.bin'}", str(elf))
        _objcopy(objcopy, "-O", "binary", str(elf), str(work / "sealed.bin"))
        if (work / "sealed.bin").read_bytes() != sealed:
            raise SealError(f"the binary of the sealed {elf.name} differs from the sealed bytes")
        os.replace(work / "sealed.bin", bin_out)
        return sealed
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("elf", type=Path, help="the linked image, sealed in place")
    parser.add_argument("--bin", type=Path, required=True, help="where to write the sealed binary")
    parser.add_argument("--objcopy", default="arm-none-eabi-objcopy")
    parser.add_argument("--board-id", type=lambda text: int(text, 0), help="replace the board id (tests only)")
    args = parser.parse_args(argv)
    try:
        sealed = seal_elf(args.elf, args.bin, args.objcopy, args.board_id)
    except (SealError, OSError) as exc:
        print(f"seal_image: {args.elf}: {exc}", file=sys.stderr)
        return 1
    offset = header_offset(args.elf.read_bytes())
    print(f"sealed {args.bin.name}: {len(sealed)} bytes, CRC {struct.unpack_from('<I', sealed, offset + CRC_OFFSET)[0]:#010x}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
