"""Frame integrity of the mrseat CAN set (config/can/mrseat.dbc): CRC-8 SAE J1850 and the counter.

Every 8-byte frame ends with a CRC-8 SAE J1850 (polynomial 0x1D, init 0xFF, xorout 0xFF, not
reflected; check value of b"123456789" is 0x4B) over bytes 0..6, in byte 7. The 4-bit rolling counter
is the high nibble of byte 6 (signal `counter`, bits 52..55), +1 per frame mod 16. The C side is
mrs_crc8 / mrs_can_seal / mrs_can_crc_ok in firmware/gen/mrs_can_crc_gen.c.
"""
from __future__ import annotations

from ..canmsg import CHECK_VALUE, COUNTER_BYTE, COUNTER_SHIFT, CRC_BYTE, counter, crc8_j1850, crc_ok, seal

__all__ = ["CHECK_VALUE", "COUNTER_BYTE", "COUNTER_SHIFT", "CRC_BYTE", "counter", "crc8_j1850", "crc_ok", "encode",
           "seal"]


def encode(message, values: dict, count: int) -> bytes:
    """Encode a cantools Message with the rolling counter `count` (mod 16) and the CRC filled in."""
    data = message.encode({**values, "counter": count & 0xF, "crc": 0}, strict=True)
    return seal(data)
