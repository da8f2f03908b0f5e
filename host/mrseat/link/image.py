"""Check an STM32F405 firmware image before it is flashed (`mrseat fw check`, `mrseat flash`).

An image is build/stm32f405/mrseat.bin (the bytes written at 0x08000000) or mrseat.elf (its loadable segments,
placed at their load addresses, gaps zero-filled as objcopy -O binary does: the same bytes). It starts with the
98-entry vector table and, right after it at offset 0x188, the image header of
firmware/port/stm32f405/mrs_image.h (keep the two in step; tests/link/test_flash.py compares them)::

    offset  size
    0       4     magic b"MRSI"
    4       2     header version (HEADER_VERSION)
    6       2     board id (BOARD_STM32F405 = 0x0405)
    8       4     image size in bytes                                   } sealed after linking by
    12      4     zlib.crc32 of the image with this field read as zero  } firmware/tools/seal_image.py
    16      4     flash address of the GNU build-id note

check_image runs, in order: size (at most the 896 KB code region, flash sectors 0-10: sector 11 at 0x080E0000 is
the parameter store, never part of an image), header magic and version, board id, size field against the image
size, CRC, vector table (initial SP in SRAM and 8-byte aligned, reset handler and every other non-reserved vector a
Thumb address inside the image), and the GNU build id (a 20-byte SHA-1 note). The first failure raises ImageError
naming the file and the check.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

FLASH_BASE = 0x08000000
CODE_REGION_BYTES = 896 * 1024  # FLASH of stm32f405.ld: sectors 0-10
STORE_ADDRESS = FLASH_BASE + CODE_REGION_BYTES  # sector 11, mrseat.link.store.SECTOR_ADDR
SRAM_START = 0x20000000
SRAM_END = 0x20020000  # 128 KB (SRAM1 + SRAM2); the initial SP is usually exactly this
MAGIC = b"MRSI"  # MRS_IMAGE_MAGIC
HEADER_VERSION = 1  # MRS_IMAGE_HEADER_VERSION
BOARD_STM32F405 = 0x0405  # MRS_IMAGE_BOARD_STM32F405
BOARDS = {BOARD_STM32F405: "STM32F405"}
HEADER_OFFSET = 0x188  # MRS_IMAGE_HEADER_OFFSET: right after the vector table
HEADER = struct.Struct("<4sHHIII")
CRC_FIELD = HEADER_OFFSET + 12
VECTOR_COUNT = HEADER_OFFSET // 4  # 16 Cortex-M exceptions + 82 STM32F405 interrupts
RESERVED_VECTORS = frozenset({7, 8, 9, 10, 13})  # reserved by ARMv7-M: 0 or anything
BUILD_ID_BYTES = 20  # --build-id=sha1
NT_GNU_BUILD_ID = 3
_EXCEPTION_NAMES = ("initial SP", "Reset", "NMI", "HardFault", "MemManage", "BusFault", "UsageFault", None, None,
                    None, None, "SVCall", "DebugMonitor", None, "PendSV", "SysTick")


class ImageError(ValueError):
    """An image that must not be flashed: `check` names the failed check, the message the file too."""

    def __init__(self, path: Path | str, check: str, detail: str):
        self.path, self.check, self.detail = Path(path), check, detail
        super().__init__(f"{path}: {check}: {detail}")


@dataclass(frozen=True)
class ImageInfo:
    path: Path
    format: str  # "bin" or "elf"
    size_bytes: int
    crc32: int
    board_id: int
    header_version: int
    build_id: str  # hex
    initial_sp: int
    reset_handler: int
    load_address: int = FLASH_BASE

    @property
    def board(self) -> str:
        return BOARDS.get(self.board_id, f"unknown board 0x{self.board_id:04x}")

    def to_dict(self) -> dict[str, Any]:
        return {"path": str(self.path), "format": self.format, "board": self.board,
                "board_id": f"0x{self.board_id:04x}", "header_version": self.header_version,
                "size_bytes": self.size_bytes, "code_region_bytes": CODE_REGION_BYTES,
                "crc32": f"0x{self.crc32:08x}", "build_id": self.build_id,
                "load_address": f"0x{self.load_address:08x}", "initial_sp": f"0x{self.initial_sp:08x}",
                "reset_handler": f"0x{self.reset_handler:08x}"}

    def summary(self) -> str:
        return (f"{self.path}: {self.board} image (header v{self.header_version}, {self.format}), "
                f"{self.size_bytes} bytes at 0x{self.load_address:08x} "
                f"({100.0 * self.size_bytes / CODE_REGION_BYTES:.1f}% of {CODE_REGION_BYTES // 1024} KB), "
                f"CRC 0x{self.crc32:08x}, build id {self.build_id}, "
                f"reset 0x{self.reset_handler:08x}, SP 0x{self.initial_sp:08x}")


def vector_name(index: int) -> str:
    if index < len(_EXCEPTION_NAMES):
        return _EXCEPTION_NAMES[index] or "reserved"
    return f"IRQ {index - 16}"


def image_crc(image: bytes) -> int:
    """zlib.crc32 of the image with the header's CRC field read as zero (= seal_image.image_crc)."""
    crc = zlib.crc32(image[:CRC_FIELD])
    crc = zlib.crc32(b"\0\0\0\0", crc)
    return zlib.crc32(image[CRC_FIELD + 4:], crc)


def _elf_flash_bytes(path: Path, data: bytes) -> bytes:
    """The flash image of an ELF32 ARM executable: its PT_LOAD segments at their physical (load) addresses."""
    def fail(detail: str) -> ImageError:
        return ImageError(path, "ELF", detail)

    if len(data) < 52 or data[4] != 1 or data[5] != 1:
        raise fail("not a little-endian 32-bit ELF file")
    e_type, e_machine = struct.unpack_from("<HH", data, 16)
    if e_machine != 40:
        raise fail(f"machine {e_machine} is not ARM (40)")
    if e_type != 2:
        raise fail(f"type {e_type} is not an executable (2)")
    e_phoff = struct.unpack_from("<I", data, 28)[0]
    e_phentsize, e_phnum = struct.unpack_from("<HH", data, 42)
    if e_phnum == 0 or e_phentsize < 32 or e_phoff + e_phnum * e_phentsize > len(data):
        raise fail("no readable program headers")
    pieces: list[tuple[int, bytes]] = []
    for i in range(e_phnum):
        p_type, p_offset, _vaddr, p_paddr, p_filesz = struct.unpack_from("<IIIII", data, e_phoff + i * e_phentsize)
        if p_type != 1 or p_filesz == 0:  # PT_LOAD with bytes in the file (.bss has none)
            continue
        if p_offset + p_filesz > len(data):
            raise fail(f"segment {i} runs past the end of the file")
        if not (FLASH_BASE <= p_paddr and p_paddr + p_filesz <= STORE_ADDRESS):
            raise ImageError(path, "size", f"loadable segment {i} at 0x{p_paddr:08x} ({p_filesz} bytes) is outside "
                                           f"the code region 0x{FLASH_BASE:08x}..0x{STORE_ADDRESS:08x}")
        pieces.append((p_paddr - FLASH_BASE, data[p_offset:p_offset + p_filesz]))
    if not pieces:
        raise fail("no loadable segment")
    image = bytearray(max(offset + len(chunk) for offset, chunk in pieces))
    covered = bytearray(len(image))
    for offset, chunk in pieces:
        if any(covered[offset:offset + len(chunk)]):
            raise fail(f"loadable segments overlap at 0x{FLASH_BASE + offset:08x}")
        image[offset:offset + len(chunk)] = chunk
        covered[offset:offset + len(chunk)] = b"\1" * len(chunk)
    return bytes(image)


def read_image(path: Path | str) -> tuple[bytes, str]:
    """The bytes an image puts in flash from 0x08000000, and its format ("bin" or "elf")."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ImageError(path, "file", exc.strerror or str(exc)) from None
    if data[:4] == b"\x7fELF":
        return _elf_flash_bytes(path, data), "elf"
    return data, "bin"


def check_bytes(image: bytes, path: Path | str = "<image>", fmt: str = "bin") -> ImageInfo:
    """check_image on bytes already read (the flash image)."""
    n = len(image)
    needed = HEADER_OFFSET + HEADER.size
    if n < needed:
        raise ImageError(path, "size", f"{n} bytes is shorter than the vector table and image header "
                                       f"({needed} bytes)")
    if n > CODE_REGION_BYTES:
        raise ImageError(path, "size", f"{n} bytes is more than the {CODE_REGION_BYTES}-byte code region "
                                       f"(flash sectors 0-10; sector 11 at 0x{STORE_ADDRESS:08x} is the parameter "
                                       f"store)")
    magic, version, board_id, size_field, stored_crc, note_address = HEADER.unpack_from(image, HEADER_OFFSET)
    if magic != MAGIC:
        raise ImageError(path, "header", f"magic {magic!r} at offset 0x{HEADER_OFFSET:x} is not {MAGIC!r} "
                                         "(not an mrseat image, or built before image headers)")
    if version != HEADER_VERSION:
        raise ImageError(path, "header", f"header version {version} is not {HEADER_VERSION}")
    if board_id != BOARD_STM32F405:
        raise ImageError(path, "board", f"board id 0x{board_id:04x} is not STM32F405 (0x{BOARD_STM32F405:04x})")
    if size_field != n:
        raise ImageError(path, "size", f"the header says {size_field} bytes, the image has {n} "
                                       f"({'truncated' if n < size_field else 'padded or appended to'}"
                                       f"{'' if size_field else '; never sealed'})")
    crc = image_crc(image)
    if crc != stored_crc:
        raise ImageError(path, "CRC", f"CRC 0x{crc:08x} != 0x{stored_crc:08x} stored")
    vectors = struct.unpack_from(f"<{VECTOR_COUNT}I", image, 0)
    _check_vectors(path, vectors, n)
    return ImageInfo(path=Path(path), format=fmt, size_bytes=n, crc32=crc, board_id=board_id,
                     header_version=version, build_id=_build_id(path, image, note_address),
                     initial_sp=vectors[0], reset_handler=vectors[1])


def check_image(path: Path | str) -> ImageInfo:
    """Check a .bin or .elf image; its ImageInfo, or ImageError naming the file and the failed check."""
    image, fmt = read_image(path)
    return check_bytes(image, path, fmt)


def _check_vectors(path: Path | str, vectors: tuple[int, ...], size: int) -> None:
    end = FLASH_BASE + size

    def fail(detail: str) -> ImageError:
        return ImageError(path, "vector table", detail)

    sp = vectors[0]
    if not SRAM_START < sp <= SRAM_END:
        raise fail(f"initial SP 0x{sp:08x} is outside SRAM 0x{SRAM_START:08x}..0x{SRAM_END:08x}")
    if sp % 8:
        raise fail(f"initial SP 0x{sp:08x} is not 8-byte aligned (the AAPCS stack alignment at Reset_Handler)")
    for index in range(1, len(vectors)):
        value = vectors[index]
        if index in RESERVED_VECTORS and value == 0:
            continue
        name = "reset handler" if index == 1 else f"vector {index} ({vector_name(index)})"
        if value % 2 == 0:
            raise fail(f"{name} 0x{value:08x} is not a Thumb address")
        if not FLASH_BASE <= value - 1 < end:
            raise fail(f"{name} 0x{value:08x} is outside the image 0x{FLASH_BASE:08x}..0x{end:08x}")


def _build_id(path: Path | str, image: bytes, note_address: int) -> str:
    offset = note_address - FLASH_BASE
    if not 0 <= offset <= len(image) - 12:
        raise ImageError(path, "build id", f"note address 0x{note_address:08x} is outside the image")
    namesz, descsz, note_type = struct.unpack_from("<III", image, offset)
    name = image[offset + 12:offset + 12 + namesz]
    desc_at = offset + 12 + ((namesz + 3) & ~3)
    if (note_type, name) != (NT_GNU_BUILD_ID, b"GNU\0"):
        raise ImageError(path, "build id", f"no GNU build-id note at 0x{note_address:08x}")
    if descsz != BUILD_ID_BYTES or desc_at + descsz > len(image):
        raise ImageError(path, "build id", f"build id of {descsz} bytes, expected {BUILD_ID_BYTES} (--build-id=sha1)")
    return image[desc_at:desc_at + descsz].hex()
