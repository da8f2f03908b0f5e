"""Transports of the SIL bench: the UDP CAN plugin, the bus URL factory, SLCAN over TCP,
SocketCAN (skipped where the kernel lacks it)."""
from __future__ import annotations

import contextlib
import socket
import struct
import threading
import time

import can
import pytest

from mrseat_hil.bus import (
    ACCEPTED_FORMS,
    BusUnavailable,
    BusUrl,
    BusUrlError,
    open_bus,
    parse_bus_url,
    vcan_available,
)
from mrseat_hil.udp import FRAME_SIZE, UdpCanBus

T = 2.0  # every wait in this file is bounded by this


# -- helpers ---------------------------------------------------------------------------
def free_udp_pair() -> int:
    """A port P such that P and P+1 are both free for UDP on 127.0.0.1 right now."""
    for _ in range(50):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as a:
            a.bind(("127.0.0.1", 0))
            port = a.getsockname()[1]
            if port >= 65535:
                continue
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as b:
                try:
                    b.bind(("127.0.0.1", port + 1))
                except OSError:
                    continue
        return port
    raise RuntimeError("no free pair of UDP ports")


@contextlib.contextmanager
def udp_pair():
    """Two UdpCanBus on ephemeral ports, each the other's peer."""
    a = UdpCanBus("127.0.0.1:0")
    b = UdpCanBus("127.0.0.1:0", peer_port=a.local_port)
    a.peer_port = b.local_port
    try:
        yield a, b
    finally:
        a.shutdown()
        b.shutdown()


@contextlib.contextmanager
def raw_udp():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(T)
    try:
        yield s
    finally:
        s.close()


def same_frame(rx: can.Message, tx: can.Message) -> None:
    assert rx.arbitration_id == tx.arbitration_id
    assert rx.is_extended_id == tx.is_extended_id
    assert rx.is_remote_frame == tx.is_remote_frame
    assert rx.dlc == tx.dlc
    if not tx.is_remote_frame:
        assert bytes(rx.data) == bytes(tx.data)
    assert not rx.is_fd


# -- UdpCanBus -------------------------------------------------------------------------
def test_udp_round_trip_classic_frames():
    frames = [can.Message(arbitration_id=0x100 + n, data=bytes(range(n)), is_extended_id=False)
              for n in range(9)]
    frames += [
        can.Message(arbitration_id=0x000, data=b"", is_extended_id=False),
        can.Message(arbitration_id=0x7FF, data=b"\xff" * 8, is_extended_id=False),
        can.Message(arbitration_id=0x1ABCDEF, data=b"\x01\x02", is_extended_id=True),
        can.Message(arbitration_id=0x1FFFFFFF, data=b"\xaa" * 8, is_extended_id=True),
        can.Message(arbitration_id=0x5, data=b"\x05", is_extended_id=True),  # EFF with a small id
        can.Message(arbitration_id=0x123, is_remote_frame=True, dlc=4, is_extended_id=False),
        can.Message(arbitration_id=0x18FF50E5, is_remote_frame=True, dlc=8, is_extended_id=True),
        can.Message(arbitration_id=0x321, is_remote_frame=True, dlc=0, is_extended_id=False),
    ]
    with udp_pair() as (a, b):
        for tx in frames:
            t0 = time.time()
            a.send(tx)
            rx = b.recv(timeout=T)
            assert rx is not None, tx
            same_frame(rx, tx)
            assert rx.is_rx
            assert t0 - 0.5 <= rx.timestamp <= time.time() + 0.5
        # and the other way
        b.send(frames[3])
        same_frame(a.recv(timeout=T), frames[3])
        assert a.bad_datagrams == b.bad_datagrams == 0
        assert b.recv(timeout=0.05) is None  # nothing else arrived, no echo of own frames


def test_udp_datagram_byte_layout_receive():
    """A struct can_frame built by hand is decoded: u32 LE id+flags, u8 len, 3 pad, 8 data."""
    with UdpCanBus("127.0.0.1:0") as bus, raw_udp() as raw:
        dest = ("127.0.0.1", bus.local_port)
        raw.sendto(struct.pack("<IB3x8s", 0x80000000 | 0x1ABCDE, 3, b"\x11\x22\x33"), dest)
        raw.sendto(struct.pack("<IB3x8s", 0x7E8, 8, bytes(range(1, 9))), dest)
        raw.sendto(struct.pack("<IB3x8s", 0x40000000 | 0x2F0, 6, b""), dest)
        raw.sendto(struct.pack("<IB3x8s", 0xC0000000 | 0x1234567, 2, b""), dest)
        m = bus.recv(timeout=T)
        assert (m.arbitration_id, m.is_extended_id, m.dlc, bytes(m.data)) == (
            0x1ABCDE, True, 3, b"\x11\x22\x33")
        m = bus.recv(timeout=T)
        assert (m.arbitration_id, m.is_extended_id, m.dlc, bytes(m.data)) == (
            0x7E8, False, 8, bytes(range(1, 9)))
        m = bus.recv(timeout=T)
        assert (m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.dlc) == (
            0x2F0, False, True, 6)
        m = bus.recv(timeout=T)
        assert (m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.dlc) == (
            0x1234567, True, True, 2)
        assert bus.bad_datagrams == 0


def test_udp_datagram_byte_layout_send():
    with raw_udp() as raw:
        peer = raw.getsockname()[1]
        with UdpCanBus("127.0.0.1:0", peer_port=peer) as bus:
            bus.send(can.Message(arbitration_id=0x1ABCDE, data=b"\x01\x02\x03", is_extended_id=True))
            assert raw.recvfrom(64) == (
                (b"\xde\xbc\x1a\x80" b"\x03" b"\x00\x00\x00" b"\x01\x02\x03\x00\x00\x00\x00\x00"),
                ("127.0.0.1", bus.local_port))
            bus.send(can.Message(arbitration_id=0x123, data=bytes(range(8)), is_extended_id=False))
            assert raw.recv(64) == b"\x23\x01\x00\x00\x08\x00\x00\x00" + bytes(range(8))
            bus.send(can.Message(arbitration_id=0x7FF, is_remote_frame=True, dlc=5,
                                 is_extended_id=False))
            assert raw.recv(64) == b"\xff\x07\x00\x40\x05\x00\x00\x00" + bytes(8)
            bus.send(can.Message(arbitration_id=0x10, data=b"", is_extended_id=False))
            data = raw.recv(64)
            assert len(data) == FRAME_SIZE == 16
            assert data == b"\x10\x00\x00\x00\x00\x00\x00\x00" + bytes(8)


def test_udp_bad_datagrams_counted_not_raised():
    with UdpCanBus("127.0.0.1:0") as bus, raw_udp() as raw:
        dest = ("127.0.0.1", bus.local_port)
        raw.sendto(b"", dest)                                        # empty
        raw.sendto(b"\x00" * 15, dest)                               # short
        raw.sendto(b"\x00" * 17, dest)                               # long
        raw.sendto(struct.pack("<IB3x64s", 0x123, 12, b""), dest)    # a canfd_frame (72 B)
        raw.sendto(struct.pack("<IB3x8s", 0x123, 9, b""), dest)      # len > 8
        raw.sendto(struct.pack("<IB3x8s", 0x123, 255, b""), dest)    # len > 8
        raw.sendto(struct.pack("<IB3x8s", 0x456, 1, b"\x42"), dest)  # the one good frame
        m = bus.recv(timeout=T)
        assert m is not None and m.arbitration_id == 0x456 and bytes(m.data) == b"\x42"
        assert bus.bad_datagrams == 6
        raw.sendto(b"garbage", dest)
        assert bus.recv(timeout=0.1) is None  # skipped, timed out, no exception
        assert bus.bad_datagrams == 7


def test_udp_send_refuses_non_classic_frames():
    with udp_pair() as (a, b):
        fd = can.Message(arbitration_id=0x123, data=bytes(12), is_fd=True, is_extended_id=False)
        with pytest.raises(can.CanError, match="FD"):
            a.send(fd)
        fd8 = can.Message(arbitration_id=0x123, data=bytes(8), is_fd=True, is_extended_id=False)
        with pytest.raises(can.CanError, match="FD"):
            a.send(fd8)
        long_ = can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False)
        long_.data = bytearray(12)  # Message() itself would refuse >8 bytes for classic CAN
        with pytest.raises(can.CanError, match="len must be <= 8"):
            a.send(long_)
        with pytest.raises(can.CanError, match="11 bits"):
            a.send(can.Message(arbitration_id=0x800, data=b"", is_extended_id=False))
        with pytest.raises(can.CanError, match="29 bits"):
            a.send(can.Message(arbitration_id=0x20000000, data=b"", is_extended_id=True))
        assert b.recv(timeout=0.05) is None  # nothing refused went out


def test_udp_channel_validation_and_ports():
    with pytest.raises(ValueError, match="loopback"):
        UdpCanBus("10.0.0.1:5000")
    with pytest.raises(ValueError, match="loopback"):
        UdpCanBus("0.0.0.0:5000")
    with pytest.raises(ValueError, match="not an integer"):
        UdpCanBus("127.0.0.1:x")
    with pytest.raises(ValueError):
        UdpCanBus("127.0.0.1:70000")
    port = free_udp_pair()
    with UdpCanBus(f"localhost:{port}") as bus:
        assert bus.local_port == port and bus.peer_port == port + 1
        with pytest.raises(can.CanInitializationError, match="in use"):
            UdpCanBus(f"127.0.0.1:{port}")
    with UdpCanBus("127.0.0.1:0") as bus:
        assert bus.local_port > 0 and bus.peer_port is None
        with pytest.raises(can.CanOperationError, match="no peer"):
            bus.send(can.Message(arbitration_id=1, data=b"", is_extended_id=False))


def test_udp_receive_own_messages_and_shutdown():
    with raw_udp() as raw:
        bus = UdpCanBus("127.0.0.1:0", peer_port=raw.getsockname()[1], receive_own_messages=True)
        try:
            bus.send(can.Message(arbitration_id=0x42, data=b"\x01", is_extended_id=False))
            own = bus.recv(timeout=T)
            assert own is not None and own.arbitration_id == 0x42 and not own.is_rx
            assert len(raw.recv(64)) == 16
        finally:
            bus.shutdown()
        bus.shutdown()  # idempotent
        with pytest.raises(can.CanOperationError):
            bus.recv(timeout=0.01)


def test_udp_notifier_uses_fileno():
    with udp_pair() as (a, b):
        assert b.fileno() >= 0
        reader = can.BufferedReader()
        notifier = can.Notifier(b, [reader], timeout=0.1)
        try:
            a.send(can.Message(arbitration_id=0x55, data=b"\x55", is_extended_id=False))
            m = reader.get_message(timeout=T)
            assert m is not None and m.arbitration_id == 0x55
        finally:
            notifier.stop(timeout=T)


def test_plugin_found_through_can_bus():
    assert "mrseat_udp" in can.interfaces.VALID_INTERFACES, (
        "entry point missing: pip install -e . --no-deps to register can.interface mrseat_udp")
    with can.Bus(interface="mrseat_udp", channel="127.0.0.1:0") as a:
        assert isinstance(a, UdpCanBus)
        with can.Bus(interface="mrseat_udp", channel="127.0.0.1:0", peer_port=a.local_port) as b:
            a.peer_port = b.local_port
            b.send(can.Message(arbitration_id=0x7, data=b"\x07", is_extended_id=False))
            m = a.recv(timeout=T)
            assert m is not None and m.arbitration_id == 0x7


def test_udp_request_response_timing():
    """2000 request/response round trips between two buses in two threads."""
    n = 2000
    with udp_pair() as (host, fw):
        errors: list[BaseException] = []

        def responder():
            try:
                for _ in range(n):
                    req = fw.recv(timeout=T)
                    if req is None:
                        raise TimeoutError("responder: no request")
                    fw.send(can.Message(arbitration_id=0x200, data=req.data,
                                        is_extended_id=False))
            except BaseException as exc:  # noqa: BLE001 - reported by the main thread
                errors.append(exc)

        th = threading.Thread(target=responder, daemon=True)
        th.start()
        rtts = []
        try:
            for i in range(n):
                payload = struct.pack("<II", i, ~i & 0xFFFFFFFF)
                t0 = time.perf_counter()
                host.send(can.Message(arbitration_id=0x100, data=payload, is_extended_id=False))
                rsp = host.recv(timeout=T)
                rtts.append(time.perf_counter() - t0)
                assert rsp is not None, f"no response to request {i}: {errors}"
                assert bytes(rsp.data) == payload
        finally:
            th.join(timeout=T)
        assert not th.is_alive() and not errors
        rtts.sort()
        us = [x * 1e6 for x in rtts]
        print(f"\nUDP request/response over loopback, {n} round trips: "
              f"mean {sum(us) / n:.1f} us, median {us[n // 2]:.1f} us, "
              f"p99 {us[int(n * 0.99)]:.1f} us, max {us[-1]:.1f} us")
        assert host.bad_datagrams == fw.bad_datagrams == 0


# -- bus URLs --------------------------------------------------------------------------
def test_parse_bus_url_forms():
    assert parse_bus_url("virtual") == BusUrl("virtual", channel="mrseat")
    assert parse_bus_url("virtual:bench2") == BusUrl("virtual", channel="bench2")
    assert parse_bus_url("socketcan://vcan0") == BusUrl("socketcan", channel="vcan0")
    assert parse_bus_url("socketcan:can1") == BusUrl("socketcan", channel="can1")
    u = parse_bus_url("udp://127.0.0.1:29536")
    assert u == BusUrl("udp", "127.0.0.1", 29536, 29537, "127.0.0.1:29536")
    assert u.ports_for("plant") == (29536, 29537) and u.ports_for("firmware") == (29537, 29536)
    u = parse_bus_url("udp://localhost:4000?peer=4100")
    assert (u.host, u.port, u.peer_port) == ("127.0.0.1", 4000, 4100)
    assert parse_bus_url(u.url) == u
    u = parse_bus_url("slcan+tcp://127.0.0.1:5555")
    assert u == BusUrl("slcan+tcp", "127.0.0.1", 5555, None, "socket://127.0.0.1:5555")
    for text in ("virtual:x", "socketcan://vcan0", "slcan+tcp://127.0.0.1:5555"):
        assert parse_bus_url(text).url == text


@pytest.mark.parametrize(("url", "problem"), [
    ("", "empty"),
    ("tcp://127.0.0.1:5000", "unknown scheme 'tcp'"),
    ("udp_multicast://239.0.0.1:5000", "unknown scheme"),
    ("vcan0", "unknown form"),
    ("udp://127.0.0.1", "missing port"),
    ("udp://127.0.0.1:", "missing port"),
    ("udp://127.0.0.1:abc", "port 'abc' is not a number"),
    ("udp://127.0.0.1:0?peer=5000", "takes no peer"),
    ("udp://127.0.0.1:70000", "outside 0..65535"),
    ("udp://127.0.0.1:65535", "no default peer"),
    ("udp://10.1.2.3:5000", "not loopback"),
    ("udp://0.0.0.0:5000", "not loopback"),
    ("udp://:5000", "not loopback"),
    ("udp://127.0.0.1:5000?peer=x", "peer port 'x' is not a number"),
    ("udp://127.0.0.1:5000?peer=5000", "equals port"),
    ("udp://127.0.0.1:5000?speed=1", "unknown parameter"),
    ("udp://127.0.0.1:5000/path", "unexpected path"),
    ("slcan+tcp://example.com:5555", "not loopback"),
    ("slcan+tcp://127.0.0.1", "missing port"),
    ("socketcan://", "missing interface"),
    ("virtual:a/b", "must not contain"),
])
def test_bus_url_errors(url, problem):
    with pytest.raises(BusUrlError) as info:
        parse_bus_url(url)
    text = str(info.value)
    assert problem in text
    assert repr(url) in text
    for form in ACCEPTED_FORMS:
        assert form in text
    assert isinstance(info.value, ValueError)
    with pytest.raises(BusUrlError):
        open_bus(url)


def test_open_bus_bad_role():
    with pytest.raises(ValueError, match="plant, firmware"):
        open_bus("virtual", role="controller")


def test_open_bus_virtual_pair():
    with open_bus("virtual:test_bus_pair") as a, open_bus("virtual:test_bus_pair") as b, \
            open_bus("virtual:other_channel") as c:
        a.send(can.Message(arbitration_id=0x10, data=b"\x01\x02", is_extended_id=False))
        m = b.recv(timeout=T)
        assert m is not None and m.arbitration_id == 0x10 and bytes(m.data) == b"\x01\x02"
        assert a.recv(timeout=0.05) is None  # no own messages
        assert c.recv(timeout=0.05) is None  # other channel is isolated
        b.send(can.Message(arbitration_id=0x11, data=b"", is_extended_id=False))
        assert a.recv(timeout=T).arbitration_id == 0x11


def test_open_bus_udp_roles_from_one_url():
    port = free_udp_pair()
    url = f"udp://127.0.0.1:{port}"
    with open_bus(url, role="plant") as plant, open_bus(url, role="firmware") as fw:
        assert isinstance(plant, UdpCanBus) and isinstance(fw, UdpCanBus)
        assert (plant.local_port, plant.peer_port) == (port, port + 1)
        assert (fw.local_port, fw.peer_port) == (port + 1, port)
        plant.send(can.Message(arbitration_id=0x101, data=b"\xa1", is_extended_id=False))
        m = fw.recv(timeout=T)
        assert m is not None and (m.arbitration_id, bytes(m.data)) == (0x101, b"\xa1")
        fw.send(can.Message(arbitration_id=0x18FF0001, data=b"\xb2\xb3", is_extended_id=True))
        m = plant.recv(timeout=T)
        assert m is not None and (m.arbitration_id, m.is_extended_id) == (0x18FF0001, True)


def test_open_bus_udp_explicit_peer():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s1, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s2:
        s1.bind(("127.0.0.1", 0))
        s2.bind(("127.0.0.1", 0))
        p1, p2 = s1.getsockname()[1], s2.getsockname()[1]
    url = f"udp://127.0.0.1:{p1}?peer={p2}"
    with open_bus(url) as plant, open_bus(url, role="firmware") as fw:
        assert (plant.local_port, fw.local_port) == (p1, p2)
        fw.send(can.Message(arbitration_id=0x3, data=b"\x03", is_extended_id=False))
        assert plant.recv(timeout=T).arbitration_id == 0x3


class SlcanServer:
    """A tiny SLCAN device on a TCP port: answers every command line with CR, records the
    lines, and after the first open command ('O') sends the frame lines once."""

    def __init__(self, frame_line: bytes):
        self.frame_line = frame_line
        self.lines: list[str] = []
        self.sent = False
        self.error: BaseException | None = None
        self.closed_by_client = threading.Event()
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.bind(("127.0.0.1", 0))
        self._srv.listen(1)
        self._srv.settimeout(T)
        self.port = self._srv.getsockname()[1]
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        try:
            conn, _ = self._srv.accept()
            with conn:
                conn.settimeout(T)
                buf = b""
                while True:
                    chunk = conn.recv(256)
                    if not chunk:
                        self.closed_by_client.set()
                        return
                    buf += chunk
                    while b"\r" in buf:
                        line, buf = buf.split(b"\r", 1)
                        self.lines.append(line.decode())
                        conn.sendall(b"\r")  # OK
                        if line == b"O" and not self.sent:
                            self.sent = True
                            conn.sendall(self.frame_line)
        except (ConnectionResetError, BrokenPipeError):
            # the client closed with our CR answers still unread: Linux resets, no FIN
            self.closed_by_client.set()
        except BaseException as exc:  # noqa: BLE001 - checked by the test
            self.error = exc

    def wait_for_line(self, line: str) -> bool:
        deadline = time.monotonic() + T
        while time.monotonic() < deadline:
            if line in self.lines:
                return True
            time.sleep(0.005)
        return False

    def close(self):
        self._thread.join(timeout=T)
        self._srv.close()
        assert not self._thread.is_alive()


@pytest.mark.parametrize("python_can", [False, True], ids=["bulk", "python-can"])
def test_open_bus_slcan_tcp(python_can):
    server = SlcanServer(b"t1008DEADBEEF01020304\rT01ABCDEF2CAFE\r")
    try:
        extra = {"python_can_slcan": True, "bitrate": 500000} if python_can else {}
        bus = open_bus(f"slcan+tcp://127.0.0.1:{server.port}", **extra)
        try:
            m = bus.recv(timeout=T)
            assert m is not None
            assert (m.arbitration_id, m.is_extended_id, m.dlc) == (0x100, False, 8)
            assert bytes(m.data) == bytes.fromhex("DEADBEEF01020304")
            m = bus.recv(timeout=T)
            assert m is not None
            assert (m.arbitration_id, m.is_extended_id, bytes(m.data)) == (
                0x1ABCDEF, True, b"\xca\xfe")
            bus.send(can.Message(arbitration_id=0x123, data=b"\x01\x02\x0a", is_extended_id=False))
            bus.send(can.Message(arbitration_id=0x18FF50E5, data=b"\xff", is_extended_id=True))
            assert server.wait_for_line("T18FF50E51FF")
        finally:
            bus.shutdown()
        assert server.closed_by_client.wait(T)
    finally:
        server.close()
    assert server.error is None
    if python_can:
        # python-can 4.6 slcan at open with a bitrate: close, speed S6, an empty data-bitrate
        # line, open (set_bitrate), open again (__init__); then the two frames; at shutdown: close
        assert server.lines == ["C", "S6", "", "O", "O", "t123301020A", "T18FF50E51FF", "C"]
    else:  # the bulk parser (hil/mrseat_hil/slcan_tcp.py): close, 1 Mbit/s, open; frames; close
        assert server.lines == ["C", "S8", "O", "t123301020A", "T18FF50E51FF", "C"]


def test_open_bus_slcan_tcp_nothing_listening():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again: nothing listens there
    with pytest.raises(BusUnavailable, match="listening"):
        open_bus(f"slcan+tcp://127.0.0.1:{port}")


# -- SocketCAN -------------------------------------------------------------------------
def test_vcan_available_reports_reason():
    ok, reason = vcan_available("vcan0")
    assert isinstance(ok, bool) and isinstance(reason, str)
    assert (reason == "") == ok
    ok, reason = vcan_available("nosuchcan9")
    assert not ok and reason


def test_socketcan_unavailable_message():
    ok, _ = vcan_available("nosuchcan9")
    assert not ok
    with pytest.raises(BusUnavailable) as info:
        open_bus("socketcan://nosuchcan9")
    assert "vcan-up.sh" in str(info.value)


def test_socketcan_round_trip_vcan0():
    ok, reason = vcan_available("vcan0")
    if not ok:
        pytest.skip(reason)
    with open_bus("socketcan://vcan0") as a, open_bus("socketcan://vcan0") as b:
        a.send(can.Message(arbitration_id=0x1ABCDEF, data=b"\x01\x02\x03", is_extended_id=True))
        deadline = time.monotonic() + T
        m = None
        while time.monotonic() < deadline:  # vcan0 may carry other traffic
            m = b.recv(timeout=max(0.0, deadline - time.monotonic()))
            if m is None or m.arbitration_id == 0x1ABCDEF:
                break
        assert m is not None and bytes(m.data) == b"\x01\x02\x03" and m.is_extended_id


def test_port_zero_resolves_to_two_free_ports():
    from mrseat_hil.bus import with_free_ports

    url = with_free_ports("udp://127.0.0.1:0")
    parsed = parse_bus_url(url)
    assert parsed.port > 0 and parsed.peer_port > 0 and parsed.port != parsed.peer_port
    assert with_free_ports("virtual") == "virtual"
