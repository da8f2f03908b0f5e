"""A recording of the gdbstub link's socket and its replay: the plant's side of a QEMU drop run again without
QEMU, its writes checked byte for byte against the recording (tests/hil/test_qemu_lean.py: the lean tick against
the general one; bench/bench_qemu_link.py: the plant side's own cost)."""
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
