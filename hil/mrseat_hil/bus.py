"""Bus factory: open a python-can bus from a URL.

URL grammar (host is always loopback: ``127.0.0.1`` or ``localhost``)::

    virtual                          python-can in-process bus, channel "mrseat"
    virtual:NAME                     python-can in-process bus, channel NAME
    socketcan://IFACE                Linux SocketCAN (also socketcan:IFACE), e.g. vcan0
    udp://127.0.0.1:PORT             UdpCanBus, plant binds PORT, firmware binds PORT+1
    udp://127.0.0.1:PORT?peer=PORT2  UdpCanBus, plant binds PORT, firmware binds PORT2
    slcan+tcp://127.0.0.1:PORT       SLCAN over TCP, parsed in bulk (slcan_tcp.py), e.g.
                                     QEMU -serial tcp:127.0.0.1:PORT,server=on,wait=off,nodelay=on

For ``udp`` the *role* picks the side, so both processes can be given the same URL:
role ``"plant"`` binds PORT and sends to the peer port, role ``"firmware"`` binds the
peer port and sends to PORT. The other schemes ignore the role.

:func:`parse_bus_url` gives the parsed :class:`BusUrl` (e.g. to hand the ports to a
separate firmware process); :func:`vcan_available` tells whether a SocketCAN interface
can be used on this machine, and why not.
"""
from __future__ import annotations

import errno
import socket
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs, urlsplit

import can

from mrseat_hil.udp import UdpCanBus

__all__ = [
    "ACCEPTED_FORMS",
    "ROLES",
    "BusUnavailable",
    "BusUrl",
    "BusUrlError",
    "open_bus",
    "parse_bus_url",
    "vcan_available",
]

ROLES = ("plant", "firmware")
DEFAULT_VIRTUAL_CHANNEL = "mrseat"
LOOPBACK = "127.0.0.1"
_LOOPBACK_NAMES = ("127.0.0.1", "localhost")
VCAN_SCRIPT = "hil/vcan-up.sh"

ACCEPTED_FORMS = (
    "virtual",
    "virtual:NAME",
    "socketcan://IFACE",
    "udp://127.0.0.1:PORT[?peer=PORT2]",
    "slcan+tcp://127.0.0.1:PORT",
)


class BusUrlError(ValueError):
    """A bus URL that does not match the grammar; the message names it and lists the forms."""

    def __init__(self, url: str, problem: str) -> None:
        self.url = url
        self.problem = problem
        super().__init__(
            f"bad bus URL {url!r}: {problem}. Accepted forms: " + ", ".join(ACCEPTED_FORMS)
            + " (host: 127.0.0.1 or localhost only)"
        )


class BusUnavailable(can.CanInitializationError):
    """The URL is well formed but the transport cannot be opened on this machine."""


@dataclass(frozen=True)
class BusUrl:
    """A parsed bus URL.

    scheme: ``virtual``, ``socketcan``, ``udp`` or ``slcan+tcp``;
    host: ``"127.0.0.1"`` for udp / slcan+tcp, else None;
    port: the plant's port (udp) or the TCP port (slcan+tcp), else None;
    peer_port: the firmware's port (udp), else None;
    channel: what python-can gets as channel (virtual name, interface, ``socket://...``,
    or the plant's ``127.0.0.1:PORT`` for udp).
    """

    scheme: str
    host: str | None = None
    port: int | None = None
    peer_port: int | None = None
    channel: str | None = None

    def ports_for(self, role: str) -> tuple[int, int]:
        """udp only: (local port to bind, remote port to send to) for *role*."""
        _check_role(role)
        if self.scheme != "udp" or self.port is None or self.peer_port is None:
            raise ValueError(f"ports_for() needs a udp:// URL, not {self.url}")
        return (self.port, self.peer_port) if role == "plant" else (self.peer_port, self.port)

    @property
    def url(self) -> str:
        """The canonical URL string (parse_bus_url(u.url) == u)."""
        if self.scheme == "virtual":
            return f"virtual:{self.channel}"
        if self.scheme == "socketcan":
            return f"socketcan://{self.channel}"
        if self.scheme == "udp":
            return f"udp://{self.host}:{self.port}?peer={self.peer_port}"
        return f"{self.scheme}://{self.host}:{self.port}"

    def __str__(self) -> str:
        return self.url


def _check_role(role: str) -> None:
    if role not in ROLES:
        raise ValueError(f"bus role {role!r}: expected one of {', '.join(ROLES)}")


def _port(url: str, text: str | None, what: str, zero_ok: bool = False) -> int:
    if text is None or text == "":
        raise BusUrlError(url, f"missing {what}")
    if not text.isdigit():
        raise BusUrlError(url, f"{what} {text!r} is not a number")
    port = int(text)
    if not (0 if zero_ok else 1) <= port <= 65535:
        raise BusUrlError(url, f"{what} {port} outside {0 if zero_ok else 1}..65535")
    return port


def _host_port(url: str, netloc: str, zero_ok: bool = False) -> tuple[str, int]:
    if not netloc:
        raise BusUrlError(url, "missing host:port")
    port_s: str | None
    host, sep, port_s = netloc.rpartition(":")
    if not sep:
        host, port_s = netloc, None
    if "@" in host:
        raise BusUrlError(url, "user info is not accepted")
    if host.lower() not in _LOOPBACK_NAMES:
        raise BusUrlError(
            url, f"host {host or '(empty)'!r} is not loopback; these transports carry raw, "
            "unauthenticated frames and only listen on 127.0.0.1"
        )
    return LOOPBACK, _port(url, port_s, "port", zero_ok)


def parse_bus_url(url: str) -> BusUrl:
    """Parse a bus URL into a :class:`BusUrl`; raise :class:`BusUrlError` if it is not one."""
    if not isinstance(url, str):
        raise BusUrlError(repr(url), "a bus URL must be a string")
    raw = url
    url = url.strip()
    if not url:
        raise BusUrlError(raw, "empty URL")

    # virtual / virtual:NAME (virtual://NAME accepted too)
    if url == "virtual" or url.startswith("virtual:"):
        name = url[len("virtual:"):]
        name = name.removeprefix("//")
        name = name or DEFAULT_VIRTUAL_CHANNEL
        if any(c in name for c in "/?#:") or name != name.strip():
            raise BusUrlError(raw, f"virtual channel name {name!r} must not contain / ? # : or blanks")
        return BusUrl("virtual", channel=name)

    # socketcan://IFACE (socketcan:IFACE accepted too)
    if url.startswith("socketcan:"):
        iface = url[len("socketcan:"):]
        iface = iface.removeprefix("//")
        if not iface:
            raise BusUrlError(raw, "missing interface name (e.g. socketcan://vcan0)")
        if len(iface) > 15 or any(c in iface for c in "/?#:@ \t"):
            raise BusUrlError(raw, f"{iface!r} is not a network interface name")
        return BusUrl("socketcan", channel=iface)

    if "://" not in url:
        raise BusUrlError(raw, "unknown form")
    scheme = url.split("://", 1)[0].lower()
    if scheme not in ("udp", "slcan+tcp"):
        raise BusUrlError(raw, f"unknown scheme {url.split('://', 1)[0]!r}")
    parts = urlsplit(url)
    if parts.fragment:
        raise BusUrlError(raw, "a fragment (#...) is not accepted")
    if parts.path not in ("", "/"):
        raise BusUrlError(raw, f"unexpected path {parts.path!r}")

    if scheme == "udp":
        host, port = _host_port(raw, parts.netloc, zero_ok=True)
        try:
            query = parse_qs(parts.query, keep_blank_values=True, strict_parsing=bool(parts.query))
        except ValueError:
            raise BusUrlError(raw, f"malformed query {parts.query!r}") from None
        if port == 0:  # udp://127.0.0.1:0: free ports, chosen when the bus is resolved (with_free_ports)
            if parts.query:
                raise BusUrlError(raw, "port 0 (free ports) takes no peer=")
            return BusUrl("udp", host=host, port=0, peer_port=0, channel=f"{host}:0")
        unknown = sorted(set(query) - {"peer"})
        if unknown:
            raise BusUrlError(raw, f"unknown parameter(s) {', '.join(unknown)} (only peer=PORT)")
        if "peer" in query:
            if len(query["peer"]) != 1:
                raise BusUrlError(raw, "peer given more than once")
            peer = _port(raw, query["peer"][0], "peer port")
        else:
            if port >= 65535:
                raise BusUrlError(raw, "port 65535 leaves no default peer port (PORT+1); add ?peer=")
            peer = port + 1
        if peer == port:
            raise BusUrlError(raw, "peer port equals port")
        return BusUrl("udp", host=host, port=port, peer_port=peer, channel=f"{host}:{port}")

    if scheme == "slcan+tcp":
        host, port = _host_port(raw, parts.netloc)
        if parts.query:
            raise BusUrlError(raw, f"unexpected query {parts.query!r}")
        return BusUrl("slcan+tcp", host=host, port=port, channel=f"socket://{host}:{port}")

    raise AssertionError(f"unhandled scheme {scheme}")  # unreachable: checked above


def with_free_ports(url: str) -> str:
    """udp://127.0.0.1:0 -> udp://127.0.0.1:P?peer=Q with two free loopback ports; other URLs unchanged."""
    parsed = parse_bus_url(url)
    if parsed.scheme != "udp" or parsed.port != 0:
        return url
    probes = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    try:
        for probe in probes:
            probe.bind((LOOPBACK, 0))
        plant, peer = (probe.getsockname()[1] for probe in probes)
    finally:
        for probe in probes:
            probe.close()
    return f"udp://{LOOPBACK}:{plant}?peer={peer}"


def vcan_available(iface: str = "vcan0") -> tuple[bool, str]:
    """Can a raw CAN socket be bound on *iface* here? (True, "") or (False, reason)."""
    if not hasattr(socket, "AF_CAN") or not hasattr(socket, "CAN_RAW"):
        return False, "this Python has no socket.AF_CAN (SocketCAN needs Linux)"
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError as exc:
        return False, (
            f"the kernel lacks SocketCAN (socket(AF_CAN, SOCK_RAW, CAN_RAW) failed: "
            f"{exc.strerror or exc}); vcan cannot be used on this machine, use udp:// instead"
        )
    try:
        try:
            sock.bind((iface,))
        except OSError as exc:
            if exc.errno == errno.ENODEV:
                return False, (
                    f"no CAN interface {iface!r} (create it with {VCAN_SCRIPT}, as root)"
                )
            return False, f"cannot bind a raw CAN socket on {iface!r}: {exc.strerror or exc}"
    finally:
        sock.close()
    try:
        with open(f"/sys/class/net/{iface}/flags") as f:
            flags = int(f.read().strip(), 16)
        if not flags & 0x1:  # IFF_UP
            return False, f"CAN interface {iface!r} is down (ip link set up {iface}, or {VCAN_SCRIPT})"
    except (OSError, ValueError):
        pass  # no sysfs: the bind succeeded, assume usable
    return True, ""


def _set_tcp_nodelay(bus: can.BusABC) -> None:
    """pyserial's socket:// does not set TCP_NODELAY; small SLCAN lines would wait on Nagle."""
    sock = getattr(getattr(bus, "serialPortOrig", None), "_socket", None)
    if sock is not None:
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            pass


def open_bus(url: str, *, role: str = "plant", **kwargs: Any) -> can.BusABC:
    """Open the python-can bus a URL names (grammar in the module docstring).

    *role* (``"plant"`` or ``"firmware"``) picks the side of a ``udp://`` link.
    *kwargs* go to the bus constructor (e.g. ``can_filters``; ``receive_own_messages``
    for virtual/udp; ``bitrate`` for slcan, which defaults to ``sleep_after_open=0``).

    Raises BusUrlError for a malformed URL, BusUnavailable if the transport cannot be
    opened here (no SocketCAN, no such interface, nothing listening on the TCP port).
    """
    _check_role(role)
    u = parse_bus_url(url)

    if u.scheme == "virtual":
        kwargs.setdefault("receive_own_messages", False)
        return can.Bus(interface="virtual", channel=u.channel, **kwargs)

    if u.scheme == "socketcan":
        if u.channel is None:  # parse_bus_url always names the interface
            raise BusUrlError(u.url, "missing interface name (e.g. socketcan://vcan0)")
        ok, reason = vcan_available(u.channel)
        if not ok:
            raise BusUnavailable(
                f"{u.url} unavailable: {reason}. On a real Linux machine run {VCAN_SCRIPT} "
                "(as root) to create vcan0; on a kernel without SocketCAN use "
                "udp://127.0.0.1:PORT instead"
            )
        try:
            return can.Bus(interface="socketcan", channel=u.channel, **kwargs)
        except (OSError, can.CanError) as exc:
            raise BusUnavailable(f"{u.url} unavailable: {exc}. See {VCAN_SCRIPT}") from exc

    if u.scheme == "udp":
        local, remote = u.ports_for(role)
        return UdpCanBus(channel=f"{u.host}:{local}", peer_port=remote, **kwargs)

    if u.scheme == "slcan+tcp":
        if kwargs.pop("python_can_slcan", False):  # python-can's own slcan (one byte per read)
            kwargs.setdefault("sleep_after_open", 0)
            try:
                bus = can.Bus(interface="slcan", channel=u.channel, **kwargs)
            except can.CanInitializationError as exc:
                raise BusUnavailable(f"{u.url} unavailable: {exc}") from exc
            _set_tcp_nodelay(bus)
            return bus
        from .slcan_tcp import SlcanTcpBus

        try:
            return SlcanTcpBus(channel=f"{u.host}:{u.port}", **kwargs)
        except can.CanInitializationError as exc:
            raise BusUnavailable(
                f"{u.url} unavailable: {exc} (is anything listening on {u.host}:{u.port}? "
                "e.g. QEMU -serial tcp:127.0.0.1:PORT,server=on,wait=off,nodelay=on)"
            ) from exc

    raise AssertionError(f"unhandled scheme {u.scheme}")  # parse_bus_url guards this
