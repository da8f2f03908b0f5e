"""DfuSe files (ST UM0391 v1.1a) for `mrseat flash --method dfu`: write one, and parse one back.

A DfuSe file is what dfu-util downloads to the STM32F4 ROM bootloader over USB DFU (AN3156, VID:PID 0483:df11)
when no address is given: the file says where each element goes. Layout, little-endian::

    prefix    11 B   "DfuSe", version 0x01, DFUImageSize (file size without the suffix), bTargets
    target   274 B   "Target", bAlternateSetting, bTargetNamed (u32), szTargetName (255 B), dwTargetSize
                     (the bytes of its elements with their 8-byte headers), dwNbElements
    element    8 B + data   dwElementAddress, dwElementSize, the bytes
    suffix    16 B   bcdDevice, idProduct, idVendor, bcdDFU 0x011A, "UFD", bLength 16, dwCRC

dwCRC is the DFU 1.1 CRC (CRC-32 with initial value 0xFFFFFFFF and no final inversion, i.e. the complement of
zlib.crc32) over every byte before it. mrseat writes exactly one target (alternate setting 0, "Internal Flash") with
one element: the checked image at 0x08000000.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

ST_VENDOR_ID = 0x0483  # STMicroelectronics
ST_DFU_PRODUCT_ID = 0xDF11  # the STM32 system-memory DFU bootloader (AN2606)
BCD_DFUSE = 0x011A  # DfuSe extension of DFU 1.1
PREFIX = struct.Struct("<5sBIB")
TARGET = struct.Struct("<6sBI255sII")
ELEMENT = struct.Struct("<II")
SUFFIX = struct.Struct("<HHHH3sB")  # + dwCRC, which covers these 12 bytes too
SUFFIX_BYTES = SUFFIX.size + 4
TARGET_NAME = b"Internal Flash"  # the name of alternate setting 0 of the F4 ROM bootloader


class DfuseError(ValueError):
    """A file that is not a well-formed DfuSe file: the message says which field."""


@dataclass(frozen=True)
class Element:
    address: int
    data: bytes


@dataclass(frozen=True)
class DfuseFile:
    vendor_id: int
    product_id: int
    device_bcd: int
    alternate_setting: int
    target_name: str
    elements: tuple[Element, ...]
    crc: int


def dfu_crc(data: bytes) -> int:
    """The DFU suffix CRC of `data` (initial 0xFFFFFFFF, reflected, no final XOR)."""
    return ~zlib.crc32(data) & 0xFFFFFFFF


def build(image: bytes, address: int, vendor_id: int = ST_VENDOR_ID, product_id: int = ST_DFU_PRODUCT_ID,
          alternate_setting: int = 0, target_name: bytes = TARGET_NAME, device_bcd: int = 0xFFFF) -> bytes:
    """A DfuSe file with one target holding one element: `image` at `address`."""
    element = ELEMENT.pack(address, len(image)) + image
    target = TARGET.pack(b"Target", alternate_setting, 1, target_name.ljust(255, b"\0"), len(element), 1) + element
    body_size = PREFIX.size + len(target)
    body = PREFIX.pack(b"DfuSe", 0x01, body_size, 1) + target
    suffix = SUFFIX.pack(device_bcd, product_id, vendor_id, BCD_DFUSE, b"UFD", SUFFIX_BYTES)
    unsigned = body + suffix
    return unsigned + struct.pack("<I", dfu_crc(unsigned))


def parse(data: bytes) -> DfuseFile:
    """Read a DfuSe file back, checking every length, signature and the CRC; DfuseError names what is wrong."""
    if len(data) < PREFIX.size + SUFFIX_BYTES:
        raise DfuseError(f"{len(data)} bytes is shorter than a DfuSe prefix and suffix")
    device_bcd, product_id, vendor_id, bcd_dfu, signature, length = SUFFIX.unpack_from(data, len(data) - SUFFIX_BYTES)
    if signature != b"UFD" or length != SUFFIX_BYTES:
        raise DfuseError(f"suffix: signature {signature!r} / bLength {length} is not b'UFD' / {SUFFIX_BYTES}")
    if bcd_dfu != BCD_DFUSE:
        raise DfuseError(f"suffix: bcdDFU 0x{bcd_dfu:04x} is not DfuSe 0x{BCD_DFUSE:04x}")
    stored_crc, = struct.unpack_from("<I", data, len(data) - 4)
    crc = dfu_crc(data[:-4])
    if crc != stored_crc:
        raise DfuseError(f"suffix: CRC 0x{crc:08x} != 0x{stored_crc:08x} stored")
    signature, version, body_size, targets = PREFIX.unpack_from(data, 0)
    if signature != b"DfuSe" or version != 1:
        raise DfuseError(f"prefix: {signature!r} version {version} is not b'DfuSe' version 1")
    if body_size != len(data) - SUFFIX_BYTES:
        raise DfuseError(f"prefix: DFUImageSize {body_size} != {len(data) - SUFFIX_BYTES} bytes before the suffix")
    if targets != 1:
        raise DfuseError(f"prefix: {targets} targets, mrseat writes exactly 1")
    offset = PREFIX.size
    if offset + TARGET.size > body_size:
        raise DfuseError("target prefix runs past the image")
    signature, alt, _named, name, target_size, count = TARGET.unpack_from(data, offset)
    if signature != b"Target":
        raise DfuseError(f"target: signature {signature!r} is not b'Target'")
    offset += TARGET.size
    if offset + target_size != body_size:
        raise DfuseError(f"target: dwTargetSize {target_size} does not end at the suffix")
    elements = []
    for index in range(count):
        if offset + ELEMENT.size > body_size:
            raise DfuseError(f"element {index}: header runs past the target")
        address, size = ELEMENT.unpack_from(data, offset)
        offset += ELEMENT.size
        if offset + size > body_size:
            raise DfuseError(f"element {index}: {size} bytes run past the target")
        elements.append(Element(address, bytes(data[offset:offset + size])))
        offset += size
    if offset != body_size:
        raise DfuseError(f"target: {body_size - offset} bytes after the last element")
    return DfuseFile(vendor_id=vendor_id, product_id=product_id, device_bcd=device_bcd, alternate_setting=alt,
                     target_name=name.rstrip(b"\0").decode("latin-1"), elements=tuple(elements), crc=stored_crc)
