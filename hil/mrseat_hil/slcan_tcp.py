"""SLCAN (Lawicel ASCII) over a TCP socket, parsed in bulk: the plant's bus to the image under QEMU.

python-can's `slcan` interface reads one byte per call through pyserial and tops out near 5 000 frames/s
(ARCHITECTURE.md); a lockstep tick carries 3-5 frames, so it holds the bench to a fraction of real time.
This bus reads whatever the socket has (up to 64 KB per call), splits it at '\\r' and decodes every frame
line, with the same line grammar as python-can (t/T/r/R frames; other lines are replies and are skipped).
"""
from __future__ import annotations

import binascii
import select
import socket
import time
from collections import deque

import can

STANDARD_ID_MAX, EXTENDED_ID_MAX = 0x7FF, 0x1FFFFFFF  # 11- and 29-bit CAN identifiers
HEX_DIGITS = frozenset("0123456789abcdefABCDEF")


class SlcanTcpBus(can.BusABC):
    """channel: 'HOST:PORT' (127.0.0.1 only). Opens the channel ('C', 'S8', 'O') once connected."""

    def __init__(self, channel: str, connect_timeout_s: float = 1.0, **kwargs):
        host, _, port = str(channel).rpartition(":")
        if host not in ("127.0.0.1", "localhost"):
            raise ValueError(f"SLCAN over TCP is loopback only, not {host!r}")
        try:
            self.sock = socket.create_connection(("127.0.0.1", int(port)), timeout=connect_timeout_s)
        except OSError as exc:
            raise can.CanInitializationError(f"cannot connect to 127.0.0.1:{port}: {exc}") from exc
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.setblocking(False)
        self.channel_info = f"slcan over tcp 127.0.0.1:{port}"
        self._buffer = b""
        self._frames: deque[can.Message] = deque()
        self._replies: deque[bytes] = deque()
        self.bad_lines = 0
        super().__init__(channel=channel, **kwargs)
        self._write(b"C\rS8\rO\r")  # close, 1 Mbit/s, open: as an adapter is opened

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        deadline = time.monotonic() + 1.0
        while view:
            try:
                sent = self.sock.send(view)
                view = view[sent:]
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise can.CanOperationError("SLCAN socket stayed full for 1 s") from None
                select.select([], [self.sock], [], 0.1)
            except OSError as exc:
                raise can.CanOperationError(f"SLCAN socket: {exc}") from exc

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._write(slcan_line(msg))

    def _parse(self, line: bytes) -> None:
        if len(line) == 21 and line[0] == 0x74 and line[4] == 0x38:  # 'tIII8' + 16 hex digits: every frame here
            try:  # the general parse's strict reading of the same characters
                frame_id = hex_digits_value(line[1:4])
                payload = binascii.unhexlify(line[5:])
            except ValueError:
                pass  # the general parse says what is wrong with it
            else:
                if frame_id > STANDARD_ID_MAX:
                    self.bad_lines += 1  # as the general parse counts it
                    return
                self._frames.append(can.Message(timestamp=time.time(), arbitration_id=frame_id, is_extended_id=False,
                                                is_remote_frame=False, dlc=8, data=payload,
                                                channel=self.channel_info))
                return
        self._parse_general(line)

    def _parse_general(self, line: bytes) -> None:
        try:
            text = line.decode("ascii")
            kind = text[:1]
            if kind in ("t", "r", "T", "R"):
                width = 3 if kind in ("t", "r") else 8
                frame_id = hex_digits_value(text[1:1 + width].encode("ascii"))
                dlc = int(text[1 + width], 10)
                remote = kind in ("r", "R")
                end = 2 + width + (0 if remote else 2 * dlc)
                payload = b"" if remote else binascii.unhexlify(text[2 + width:end])
                if dlc > 8 or (not remote and len(payload) != dlc):
                    raise ValueError("length")
                if frame_id > (EXTENDED_ID_MAX if width == 8 else STANDARD_ID_MAX):
                    raise ValueError("identifier out of range")
                rest = text[end:]  # nothing, or Lawicel's 4-hex-digit timestamp (Z1): anything else is damage
                if rest and (len(rest) != 4 or not all(c in HEX_DIGITS for c in rest)):
                    raise ValueError("trailing characters")
                self._frames.append(can.Message(timestamp=time.time(), arbitration_id=frame_id,
                                                is_extended_id=kind in ("T", "R"), is_remote_frame=remote,
                                                dlc=dlc, data=payload, channel=self.channel_info))
            else:
                self._replies.append(line)
        except (ValueError, IndexError, UnicodeDecodeError):
            self.bad_lines += 1

    def _fill(self, timeout: float | None) -> None:
        ready, _, _ = select.select([self.sock], [], [], timeout)
        if not ready:
            return
        try:
            chunk = self.sock.recv(65536)
        except BlockingIOError:
            return
        except OSError as exc:
            raise can.CanOperationError(f"SLCAN socket: {exc}") from exc
        if not chunk:
            raise can.CanOperationError("the SLCAN peer closed the connection")
        self.feed(chunk)

    def feed(self, chunk: bytes) -> None:
        """Bytes of the peer got another way (qemu_gdb reads them from the image's transmit ring): parsed into frames and
        replies."""
        lines = (self._buffer + chunk).replace(b"\a", b"\r").split(b"\r")
        self._buffer = lines.pop()
        for line in lines:
            if line:
                self._parse(line.strip(b"\n"))

    def _recv_internal(self, timeout: float | None):
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._frames:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            self._fill(remaining)
            if deadline is not None and time.monotonic() >= deadline and not self._frames:
                break
        return (self._frames.popleft(), False) if self._frames else (None, False)

    def get_version(self, timeout: float) -> tuple[int | None, int | None]:
        """SLCAN 'V': (hardware, software) version, or (None, None) without an answer in time."""
        self._write(b"V\r")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            while self._replies:
                reply = self._replies.popleft()
                if reply.startswith(b"V") and len(reply) >= 5:
                    return int(reply[1:3]), int(reply[3:5])
            self._fill(max(0.0, deadline - time.monotonic()))
        return None, None

    def fileno(self) -> int:
        return self.sock.fileno()

    def shutdown(self) -> None:
        try:
            self._write(b"C\r")
        except can.CanError:
            pass
        self.sock.close()
        super().shutdown()


def hex_digits_value(digits: bytes) -> int:
    """The number these hex digits spell; ValueError unless they are all hex digits (int(x, 16) would also take
    spaces, a sign, '_' or '0x', and read a damaged line as a frame)."""
    if not digits:
        raise ValueError("no digits")
    return int.from_bytes(binascii.unhexlify(digits if len(digits) % 2 == 0 else b"0" + digits), "big")


def slcan_line(msg: can.Message) -> bytes:
    """The SLCAN line of a frame (Lawicel: t/T/r/R, id, dlc, data in hex, CR): what SlcanTcpBus.send writes and
    the gdbstub link puts in the image's receive ring."""
    dlc = msg.dlc
    if not (msg.is_extended_id or msg.is_remote_frame or msg.is_fd) and dlc <= 8:  # every plant frame: one format
        return b"t%03X%d%s\r" % (msg.arbitration_id, dlc, bytes(msg.data[:dlc]).hex().upper().encode("ascii"))
    if msg.is_fd or msg.dlc > 8:
        raise can.CanError("SLCAN carries classic frames of at most 8 bytes")
    if msg.is_extended_id:
        head = ("R" if msg.is_remote_frame else "T") + f"{msg.arbitration_id:08X}"
    else:
        head = ("r" if msg.is_remote_frame else "t") + f"{msg.arbitration_id:03X}"
    data = "" if msg.is_remote_frame else bytes(msg.data[:msg.dlc]).hex().upper()
    return f"{head}{msg.dlc}{data}\r".encode("ascii")
