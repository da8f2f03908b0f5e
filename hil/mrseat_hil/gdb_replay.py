"""A recording of the gdbstub link's socket and its replay: the plant's side of a QEMU drop run again without
QEMU, its writes checked byte for byte against the recording (tests/hil/test_qemu_lean.py: the lean tick against
the general one; bench/bench_qemu_link.py: the plant side's own cost), and of the guest's RAM where the lean round
reaches it straight (RamRecorder, RamReplayer)."""
from __future__ import annotations

from typing import Any


class ReplayMismatch(AssertionError):
    """The replayed plant wrote what the recorded one did not: the two paths differ."""


class Recorder:
    """The gdbstub's socket; each write and the answers read after it kept (batches: [written, answers])."""

    def __init__(self, sock: Any):
        self.sock = sock
        self.batches: list[list[bytes]] = []

    def sendall(self, data: bytes) -> None:
        self.batches.append([bytes(data), b""])
        self.sock.sendall(data)

    def recv(self, n: int, flags: int = 0) -> bytes:
        data = self.sock.recv(n, flags)
        self.batches[-1][1] += data
        return data

    def __getattr__(self, name: str) -> Any:
        return getattr(self.sock, name)


class Replayer:
    """A socket giving the recorded answers, each write's once the same bytes are written again."""

    def __init__(self, batches: list[list[bytes]]):
        self.batches, self.i, self.ready = batches, 0, b""

    def sendall(self, data: bytes) -> None:
        if self.i >= len(self.batches):
            raise ReplayMismatch(f"write {self.i}: one more than the recording has: {bytes(data)[:80]!r}")
        sent, answer = self.batches[self.i]
        if bytes(data) != sent:
            raise ReplayMismatch(f"write {self.i}: {bytes(data)[:80]!r} where the recording has {sent[:80]!r}")
        self.i += 1
        self.ready += answer

    def recv(self, n: int, flags: int = 0) -> bytes:
        if not self.ready:
            raise BlockingIOError  # what a non-blocking socket with nothing to read raises
        data, self.ready = self.ready[:n], self.ready[n:]
        return data

    def setsockopt(self, *args: Any) -> None:
        return None

    def close(self) -> None:
        return None


class RamRecorder:
    """The guest's RAM reached straight (qemu_gdb.GuestRam): each read and write kept in order (ops: ("r", address,
    bytes read) or ("w", address, bytes written)), so the lean round's RAM traffic can be replayed with the
    gdbstub's."""

    def __init__(self, ram: Any):
        self.ram = ram
        self.ops: list[tuple[str, int, bytes]] = []

    def read(self, address: int, n: int) -> bytes:
        data = self.ram.read(address, n)
        self.ops.append(("r", address, data))
        return data

    def write(self, address: int, data: bytes) -> None:
        self.ops.append(("w", address, bytes(data)))
        self.ram.write(address, data)

    def close(self) -> None:
        self.ram.close()


class RamReplayer:
    """A RAM giving the recorded reads, each in its turn, once every write before it was made again the same."""

    def __init__(self, ops: list[tuple[str, int, bytes]]):
        self.ops, self.i = ops, 0

    def _next(self, kind: str, address: int) -> bytes:
        if self.i >= len(self.ops):
            raise ReplayMismatch(f"RAM op {self.i}: one more than the recording has ({kind} at {address:#x})")
        got_kind, got_address, data = self.ops[self.i]
        if (got_kind, got_address) != (kind, address):
            raise ReplayMismatch(f"RAM op {self.i}: {kind} at {address:#x} where the recording has {got_kind} at "
                                 f"{got_address:#x}")
        self.i += 1
        return data

    def read(self, address: int, n: int) -> bytes:
        data = self._next("r", address)
        if len(data) != n:
            raise ReplayMismatch(f"RAM op {self.i - 1}: a read of {n} bytes where the recording has {len(data)}")
        return data

    def write(self, address: int, data: bytes) -> None:
        if bytes(data) != self._next("w", address):
            raise ReplayMismatch(f"RAM op {self.i - 1}: wrote {bytes(data)[:40]!r}, not the recording's")

    def close(self) -> None:
        return None
