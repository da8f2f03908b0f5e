"""UDP-on-loopback CAN transport: a python-can interface plugin (``interface="mrseat_udp"``).

Each CAN frame travels as one UDP datagram holding the 16 bytes of the Linux SocketCAN
``struct can_frame`` (the same bytes a raw ``AF_CAN`` socket reads and writes on x86/ARM),
so the host firmware executable can run as a separate process on a machine whose kernel
has no SocketCAN, with an unchanged frame layout::

    offset  size  field
    0       4     can_id   u32 little-endian; bit 31 CAN_EFF_FLAG (29-bit id),
                           bit 30 CAN_RTR_FLAG (remote), bit 29 CAN_ERR_FLAG (error frame),
                           bits 0..28 the id (0..10 for a standard id)
    4       1     len      0..8 (payload length; for a remote frame the requested DLC)
    5       3     padding  zero on send, ignored on receive
    8       8     data     payload, zero-filled past ``len``

Classic CAN only: FD frames and payloads longer than 8 bytes are refused on send, and
datagrams that are not 16 bytes long or carry ``len > 8`` are counted in
:attr:`UdpCanBus.bad_datagrams` and skipped on receive (never raised).

Loopback only: the bus binds ``127.0.0.1:LOCAL_PORT`` and sends to ``127.0.0.1:peer_port``.
It carries raw frames with no authentication, so any other host is refused.

Usage::

    plant = can.Bus(interface="mrseat_udp", channel="127.0.0.1:29536")   # peer 29537
    fw = can.Bus(interface="mrseat_udp", channel="127.0.0.1:29537", peer_port=29536)

The interface is registered through the ``can.interface`` entry point of this project
(``mrseat_udp = "mrseat_hil.udp:UdpCanBus"`` in pyproject.toml).
"""
from __future__ import annotations

import errno
import select
import socket
import struct
import time
from typing import Any

import can
from can import BusABC, CanProtocol, Message

__all__ = [
    "CAN_EFF_FLAG",
    "CAN_ERR_FLAG",
    "CAN_RTR_FLAG",
    "FRAME_SIZE",
    "UdpCanBus",
    "decode_frame",
    "encode_frame",
    "parse_channel",
]

CAN_EFF_FLAG = 0x80000000
CAN_RTR_FLAG = 0x40000000
CAN_ERR_FLAG = 0x20000000
CAN_SFF_MASK = 0x000007FF
CAN_EFF_MASK = 0x1FFFFFFF
CAN_ERR_MASK = 0x1FFFFFFF

#: struct can_frame: u32 can_id, u8 len, 3 pad bytes, u8 data[8] (little-endian)
_FRAME = struct.Struct("<IB3x8s")
FRAME_SIZE = _FRAME.size  # 16
assert FRAME_SIZE == 16

LOOPBACK = "127.0.0.1"
_LOOPBACK_NAMES = ("127.0.0.1", "localhost")

#: bound on a send that finds the socket buffer full when the caller passed timeout=None
SEND_TIMEOUT_DEFAULT = 1.0
#: longest single select() slice; recv(timeout=None) re-checks for shutdown this often
_SELECT_SLICE = 0.25
#: receive buffer requested from the kernel (capped by net.core.rmem_max)
_RCVBUF = 1 << 22
#: recv size: larger than a frame, so oversize datagrams (e.g. a 72-byte canfd_frame)
#: are seen whole and rejected rather than silently truncated to 16 bytes
_RECV_SIZE = 2048


def parse_channel(channel: Any) -> tuple[str, int]:
    """``"127.0.0.1:PORT"`` / ``"localhost:PORT"`` / ``PORT`` -> (``"127.0.0.1"``, PORT).

    Raises ValueError for a non-loopback host or a port outside 0..65535.
    """
    if isinstance(channel, int) and not isinstance(channel, bool):
        host, port_s = LOOPBACK, str(channel)
    elif isinstance(channel, str):
        host, sep, port_s = channel.strip().rpartition(":")
        if not sep:
            raise ValueError(
                f"UdpCanBus channel {channel!r}: expected '127.0.0.1:PORT' "
                "(PORT 0 = ephemeral)"
            )
        host = host.strip("[]") or LOOPBACK
    else:
        raise TypeError(
            f"UdpCanBus channel {channel!r}: expected a string '127.0.0.1:PORT' or an int port"
        )
    if host.lower() not in _LOOPBACK_NAMES:
        raise ValueError(
            f"UdpCanBus channel {channel!r}: host {host!r} refused; this transport carries "
            "raw, unauthenticated CAN frames and only listens and sends on loopback "
            "(use 127.0.0.1 or localhost)"
        )
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"UdpCanBus channel {channel!r}: port {port_s!r} is not an integer") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"UdpCanBus channel {channel!r}: port {port} outside 0..65535")
    return LOOPBACK, port


def _check_peer_port(peer_port: Any) -> int:
    try:
        port = int(peer_port)
    except (TypeError, ValueError):
        raise ValueError(f"UdpCanBus peer_port {peer_port!r} is not an integer") from None
    if not 1 <= port <= 65535:
        raise ValueError(f"UdpCanBus peer_port {port} outside 1..65535")
    return port


def encode_frame(msg: Message) -> bytes:
    """Message -> the 16 bytes of ``struct can_frame``; raises can.CanError if not classic CAN."""
    if msg.is_fd:
        raise can.CanError(
            f"UdpCanBus carries classic CAN only: refusing CAN FD frame id=0x{msg.arbitration_id:X}"
        )
    if msg.is_remote_frame:
        length = msg.dlc
        data = b""
    else:
        data = bytes(msg.data or b"")
        length = len(data)
    if length > 8:
        raise can.CanError(
            f"UdpCanBus carries classic CAN only: refusing frame id=0x{msg.arbitration_id:X} "
            f"with {length} bytes (len must be <= 8)"
        )
    arb = msg.arbitration_id
    if msg.is_error_frame:
        if not 0 <= arb <= CAN_ERR_MASK:
            raise can.CanError(f"UdpCanBus: error-frame class 0x{arb:X} exceeds 29 bits")
        can_id = CAN_ERR_FLAG | arb
    elif msg.is_extended_id:
        if not 0 <= arb <= CAN_EFF_MASK:
            raise can.CanError(f"UdpCanBus: extended id 0x{arb:X} exceeds 29 bits")
        can_id = CAN_EFF_FLAG | arb
    else:
        if not 0 <= arb <= CAN_SFF_MASK:
            raise can.CanError(
                f"UdpCanBus: standard id 0x{arb:X} exceeds 11 bits (set is_extended_id=True?)"
            )
        can_id = arb
    if msg.is_remote_frame:
        can_id |= CAN_RTR_FLAG
    return _FRAME.pack(can_id, length, data)


def decode_frame(buf: bytes, *, timestamp: float | None = None, channel: Any = None,
                 is_rx: bool = True) -> Message | None:
    """16 bytes of ``struct can_frame`` -> Message, or None if not a valid classic frame
    (wrong size or len > 8). Ids are masked as the Linux kernel does (11 bits without
    CAN_EFF_FLAG, 29 bits with it)."""
    if len(buf) != FRAME_SIZE:
        return None
    can_id, length, data = _FRAME.unpack(buf)
    if length > 8:
        return None
    is_error = bool(can_id & CAN_ERR_FLAG)
    is_remote = bool(can_id & CAN_RTR_FLAG) and not is_error
    is_extended = bool(can_id & CAN_EFF_FLAG)
    if is_error:
        arb = can_id & CAN_ERR_MASK
    elif is_extended:
        arb = can_id & CAN_EFF_MASK
    else:
        arb = can_id & CAN_SFF_MASK
    return Message(
        timestamp=time.time() if timestamp is None else timestamp,
        arbitration_id=arb,
        is_extended_id=is_extended,
        is_remote_frame=is_remote,
        is_error_frame=is_error,
        dlc=length,
        data=None if is_remote else data[:length],
        channel=channel,
        is_rx=is_rx,
    )


class UdpCanBus(BusABC):
    """Classic CAN over UDP datagrams on 127.0.0.1 (one ``struct can_frame`` per datagram).

    :param channel: ``"127.0.0.1:LOCAL_PORT"`` (or ``localhost``, or an int port) to bind;
        LOCAL_PORT 0 binds an ephemeral port, see :attr:`local_port`.
    :param peer_port: port on 127.0.0.1 that :meth:`send` targets; default LOCAL_PORT + 1.
        With LOCAL_PORT 0 there is no default: set :attr:`peer_port` before sending.
    :param receive_own_messages: if True, every sent frame is also delivered to this bus's
        own :meth:`recv` (as a datagram to itself, with ``is_rx=False``).
    :param kwargs: passed to :class:`can.BusABC` (e.g. ``can_filters``); others ignored.

    Datagrams from any loopback sender are accepted, not only from the peer.
    """

    def __init__(
        self,
        channel: Any = "127.0.0.1:0",
        peer_port: int | str | None = None,
        receive_own_messages: bool = False,
        **kwargs: Any,
    ) -> None:
        host, port = parse_channel(channel)
        if peer_port is None:
            self._peer_port: int | None = port + 1 if 0 < port < 65535 else None
        else:
            self._peer_port = _check_peer_port(peer_port)
        self.receive_own_messages = bool(receive_own_messages)
        self.bad_datagrams = 0
        self._can_protocol = CanProtocol.CAN_20

        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RCVBUF)
            except OSError:
                pass
            sock.bind((host, port))
            sock.setblocking(False)
        except OSError as exc:
            sock.close()
            raise can.CanInitializationError(
                f"UdpCanBus: cannot bind {host}:{port}: {exc.strerror or exc}"
                + (" (port already in use)" if exc.errno == errno.EADDRINUSE else ""),
                error_code=exc.errno,
            ) from exc
        self._sock = sock
        self._host = host
        self._own_addr = sock.getsockname()
        self.local_port: int = self._own_addr[1]
        self.channel = f"{host}:{self.local_port}"
        self._update_channel_info()
        super().__init__(channel=self.channel, **kwargs)

    # -- configuration -------------------------------------------------------------
    @property
    def peer_port(self) -> int | None:
        """Port on 127.0.0.1 that :meth:`send` targets (settable)."""
        return self._peer_port

    @peer_port.setter
    def peer_port(self, value: int | None) -> None:
        self._peer_port = None if value is None else _check_peer_port(value)
        self._update_channel_info()

    def _update_channel_info(self) -> None:
        peer = "?" if self._peer_port is None else str(self._peer_port)
        self.channel_info = f"UDP CAN {self._host}:{self.local_port} -> {self._host}:{peer}"

    # -- python-can interface ------------------------------------------------------
    def send(self, msg: Message, timeout: float | None = None) -> None:
        """Send one classic frame to the peer.

        Raises can.CanError for FD frames, len > 8 or an id out of range;
        can.CanOperationError if no peer port is set, the bus is shut down, or the socket
        buffer stays full for ``timeout`` seconds (``None``: SEND_TIMEOUT_DEFAULT).
        """
        buf = encode_frame(msg)
        if self._is_shutdown:
            raise can.CanOperationError("UdpCanBus: send on a bus that is shut down")
        if self._peer_port is None:
            raise can.CanOperationError(
                f"UdpCanBus {self.channel}: no peer port (bound an ephemeral port without "
                "peer_port); set bus.peer_port first"
            )
        self._sendto(buf, (self._host, self._peer_port), timeout)
        if self.receive_own_messages:
            self._sendto(buf, self._own_addr, timeout)

    def _sendto(self, buf: bytes, addr: tuple[str, int], timeout: float | None) -> None:
        limit = SEND_TIMEOUT_DEFAULT if timeout is None else max(0.0, float(timeout))
        deadline = time.monotonic() + limit
        refused = 0
        while True:
            try:
                self._sock.sendto(buf, addr)
                return
            except BlockingIOError:
                pass
            except ConnectionRefusedError:
                # a pending ICMP "port unreachable" from an earlier datagram (nobody listened);
                # reporting it cleared it, so the retry goes through
                refused += 1
                if refused <= 3:
                    continue
                raise can.CanOperationError(
                    f"UdpCanBus {self.channel}: send to {addr[0]}:{addr[1]} refused"
                ) from None
            except OSError as exc:
                raise can.CanOperationError(
                    f"UdpCanBus {self.channel}: send to {addr[0]}:{addr[1]} failed: {exc}",
                    error_code=exc.errno,
                ) from exc
            left = deadline - time.monotonic()
            if left <= 0:
                raise can.CanOperationError(
                    f"UdpCanBus {self.channel}: send timed out after {limit:g} s "
                    "(socket buffer full)"
                )
            select.select([], [self._sock], [], min(left, _SELECT_SLICE))

    def _recv_internal(self, timeout: float | None) -> tuple[Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + max(0.0, timeout)
        sock = self._sock
        while True:
            if self._is_shutdown:
                raise can.CanOperationError("UdpCanBus: recv on a bus that is shut down")
            try:
                buf, addr = sock.recvfrom(_RECV_SIZE)
            except BlockingIOError:
                pass
            except ConnectionRefusedError:
                continue  # stale ICMP error from an earlier send: not a frame, not fatal
            except OSError as exc:
                if self._is_shutdown:
                    raise can.CanOperationError(
                        "UdpCanBus: recv on a bus that is shut down"
                    ) from exc
                raise can.CanOperationError(
                    f"UdpCanBus {self.channel}: recv failed: {exc}", error_code=exc.errno
                ) from exc
            else:
                msg = decode_frame(
                    buf, timestamp=time.time(), channel=self.channel,
                    is_rx=addr != self._own_addr,
                )
                if msg is None:
                    self.bad_datagrams += 1
                    continue
                return msg, False
            # nothing queued: wait, bounded by the caller's timeout
            if deadline is None:
                wait = _SELECT_SLICE
            else:
                wait = deadline - time.monotonic()
                if wait <= 0:
                    return None, False
                wait = min(wait, _SELECT_SLICE)
            try:
                select.select([sock], [], [], wait)
            except (OSError, ValueError):
                if self._is_shutdown:
                    raise can.CanOperationError("UdpCanBus: recv on a bus that is shut down") from None
                raise

    def fileno(self) -> int:
        return self._sock.fileno()

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        self._sock.close()
