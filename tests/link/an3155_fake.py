"""A fake STM32F405 system bootloader (ST AN3155, USART protocol) on the master side of a pseudo-terminal.

stm32loader is given the slave's path. The fake answers what stm32loader 0.7 sends: the 0x7F synchronisation
(ACK once; when already synchronised a 0x7F is the first byte of a command, as on the chip, so a second session's
0x7F gets no answer until the next byte makes a bad complement and a NACK), GET, GET VERSION, GET ID, READ MEMORY,
WRITE MEMORY, ERASE (0x43, when built as a pre-3.0 bootloader) or EXTENDED ERASE (0x44), and GO, each with its
complement byte and XOR checksums. Erase codes are STM32F4 sector numbers (RM0090 table 5). Flash starts filled
with OLD_BYTE ("the previous image") so only erased sectors read 0xFF, and programming ANDs as real flash does.

Use it as a context manager: the thread and both descriptors are closed on exit; every wait is bounded.
"""
from __future__ import annotations

import os
import select
import struct
import threading
import tty
from functools import reduce

ACK, NACK = 0x79, 0x1F
FLASH_BASE = 0x08000000
FLASH_BYTES = 0x100000
SECTOR_SIZES = (0x4000,) * 4 + (0x10000,) + (0x20000,) * 7
SECTOR_STARTS = tuple(sum(SECTOR_SIZES[:i]) for i in range(len(SECTOR_SIZES)))
OLD_BYTE = 0x5A
GET, GET_VERSION, GET_ID, READ, GO, WRITE, ERASE, EXTENDED_ERASE = 0x00, 0x01, 0x02, 0x11, 0x21, 0x31, 0x43, 0x44


class _Stopped(Exception):
    pass


def _xor(data: bytes, start: int = 0) -> int:
    return reduce(lambda a, b: a ^ b, data, start)


class FakeBootloader:
    def __init__(self, chip_id: int = 0x413, extended_erase: bool = True, nack: frozenset[int] = frozenset()):
        self.chip_id = chip_id
        self.version = 0x31 if extended_erase else 0x22
        self.commands = bytes([GET, GET_VERSION, GET_ID, READ, GO, WRITE, EXTENDED_ERASE if extended_erase else ERASE,
                               0x63, 0x73, 0x82, 0x92])
        self.nack = nack  # commands answered with NACK after their complement (a protected or broken device)
        self.flash = bytearray([OLD_BYTE]) * FLASH_BYTES
        self.received = bytearray()  # every byte from the host
        self.syncs = 0  # sessions started (0x7F answered with ACK)
        self.erased: list[int] = []  # sector numbers, in order
        self.writes: list[tuple[int, bytes]] = []
        self.go_address: int | None = None
        self.error: BaseException | None = None
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line discipline, until stm32loader's pyserial configures it
        self.port = os.ttyname(self.slave)
        self._buf = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="fake-an3155", daemon=True)

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> FakeBootloader:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        for fd in (self.master, self.slave):
            os.close(fd)
        assert not self._thread.is_alive(), "the fake bootloader thread did not stop"

    def flash_at(self, address: int, length: int) -> bytes:
        return bytes(self.flash[address - FLASH_BASE:address - FLASH_BASE + length])

    # ------------------------------------------------------------------ wire
    def _read(self, n: int) -> bytes:
        while len(self._buf) < n:
            if self._stop.is_set():
                raise _Stopped
            ready, _, _ = select.select([self.master], [], [], 0.05)
            if not ready:
                continue
            try:
                data = os.read(self.master, 4096)
            except OSError:  # no slave open at this instant
                continue
            self.received += data
            self._buf += data
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def _send(self, *parts: int | bytes) -> None:
        data = b"".join(bytes([p]) if isinstance(p, int) else p for p in parts)
        os.write(self.master, data)

    def _address(self) -> int | None:
        raw = self._read(5)
        if _xor(raw[:4]) != raw[4]:
            self._send(NACK)
            return None
        return struct.unpack(">I", raw[:4])[0]

    # ------------------------------------------------------------------ protocol
    def _serve(self) -> None:
        try:
            synced = running = False
            while True:
                byte = self._read(1)[0]
                if running:
                    continue  # GO: the application runs, nobody answers
                if not synced:
                    if byte == 0x7F:
                        synced = True
                        self.syncs += 1
                        self._send(ACK)
                    continue
                if self._read(1)[0] != byte ^ 0xFF:
                    self._send(NACK)
                    continue
                handler = {GET: self._get, GET_VERSION: self._get_version, GET_ID: self._get_id, READ: self._read_memory,
                           GO: self._go, WRITE: self._write_memory, ERASE: self._erase,
                           EXTENDED_ERASE: self._extended_erase}.get(byte)
                if handler is None or byte not in self.commands or byte in self.nack:
                    self._send(NACK)
                    continue
                self._send(ACK)
                if handler():
                    running = True
        except _Stopped:
            return
        except BaseException as exc:  # surfaced by the test
            self.error = exc

    def _get(self) -> bool:
        self._send(len(self.commands), self.version, self.commands, ACK)  # N: the bytes after it (version + commands) - 1
        return False

    def _get_version(self) -> bool:
        self._send(self.version, 0x00, 0x00, ACK)
        return False

    def _get_id(self) -> bool:
        self._send(1, self.chip_id >> 8, self.chip_id & 0xFF, ACK)
        return False

    def _read_memory(self) -> bool:
        address = self._address()
        if address is None:
            return False
        offset = address - FLASH_BASE
        if not 0 <= offset < FLASH_BYTES:
            self._send(NACK)
            return False
        self._send(ACK)
        n, check = self._read(2)
        if check != n ^ 0xFF or offset + n + 1 > FLASH_BYTES:
            self._send(NACK)
            return False
        self._send(ACK, bytes(self.flash[offset:offset + n + 1]))
        return False

    def _write_memory(self) -> bool:
        address = self._address()
        if address is None:
            return False
        offset = address - FLASH_BASE
        if not 0 <= offset < FLASH_BYTES or address % 4:
            self._send(NACK)
            return False
        self._send(ACK)
        n = self._read(1)[0]
        data = self._read(n + 1)
        if self._read(1)[0] != _xor(data, n) or offset + len(data) > FLASH_BYTES:
            self._send(NACK)
            return False
        for i, value in enumerate(data):  # programming only clears bits
            self.flash[offset + i] &= value
        self.writes.append((address, data))
        self._send(ACK)
        return False

    def _erase_sectors(self, sectors: list[int]) -> None:
        for sector in sectors:
            start = SECTOR_STARTS[sector]
            self.flash[start:start + SECTOR_SIZES[sector]] = b"\xff" * SECTOR_SIZES[sector]
            self.erased.append(sector)

    def _erase(self) -> bool:
        n = self._read(1)[0]
        if n == 0xFF:  # global erase
            if self._read(1)[0] != 0x00:
                self._send(NACK)
                return False
            self._erase_sectors(list(range(len(SECTOR_SIZES))))
            self._send(ACK)
            return False
        codes = self._read(n + 1)
        if self._read(1)[0] != _xor(codes, n) or any(c >= len(SECTOR_SIZES) for c in codes):
            self._send(NACK)
            return False
        self._erase_sectors(list(codes))
        self._send(ACK)
        return False

    def _extended_erase(self) -> bool:
        head = self._read(2)
        n = struct.unpack(">H", head)[0]
        if n >= 0xFFFD:  # mass erase (0xFFFF), bank 1 (0xFFFE), bank 2 (0xFFFD): the F405 has one bank
            if self._read(1)[0] != _xor(head):
                self._send(NACK)
                return False
            self._erase_sectors(list(range(len(SECTOR_SIZES))))
            self._send(ACK)
            return False
        raw = self._read(2 * (n + 1))
        codes = list(struct.unpack(f">{n + 1}H", raw))
        if self._read(1)[0] != _xor(raw, _xor(head)) or any(c >= len(SECTOR_SIZES) for c in codes):
            self._send(NACK)
            return False
        self._erase_sectors(codes)
        self._send(ACK)
        return False

    def _go(self) -> bool:
        address = self._address()
        if address is None:
            return False
        self._send(ACK)
        self.go_address = address
        return True
