"""The image under QEMU fed through QEMU's gdbstub: a debugger-driven mailbox (issue 17, part 1).

QEMU 7.2's stm32f2xx USART hands the image one received byte per round of QEMU's main loop (55-85 us), and a
lockstep tick carries 55-77 bytes of SLCAN: the SLCAN link runs at about 0.1x real time (docs/QEMU_LINK.md).
Its transmit side is not slow: a write to USARTx_DR goes to the chardev at once. So this link leaves the
image's output where it is (SLCAN lines on USART1, over the TCP chardev) and replaces only the input:

  1. The VM is stopped once a main-loop round: a write watchpoint on `mrs_loop_count` (main.c counts its rounds
     there for a debugger, after the round's work and before USART1's transmit ring is drained), which ARM QEMU
     reports before the store. By then the round has read every byte of USART1's receive ring, and its output
     is in the transmit ring, not yet sent. There the plant
     writes the tick's SLCAN lines (the bytes the USART would have delivered) into `can_link.rx` and sets
     `can_link.rx_head` past them, the rings' indices rewound to 0 (the same empty rings), in one `M` packet:
     what the receive interrupt would have done, byte for byte.
  2. The watched store (`str rT, [rN]`, checked in the disassembly and the registers) is done by the debugger,
     `mrs_loop_count = rT`, and `c ADDR` resumes after it, so the watchpoint is not hit again at once. The
     next round parses the lines (mrs_slcan_feed), steps on SYNC, queues STATUS and COMMAND for USART1 and
     stops at the same store: the stop packet says "command ready".
  3. The plant reads the round's output from the transmit ring `can_link.tx` (two `m` in one write: the rings'
     words, and the ring up to a window past its head), parses it as SLCAN lines and takes it from the ring
     (the next round's write rewinds it), as an RTT host takes its up-buffer: the image never sends it byte
     by byte (under QEMU each status read of USART1 wakes QEMU's main loop: ~44 wake-ups a tick). The SLCAN
     socket is closed after the set-up, so QEMU drops anything else USART1 transmits at no cost. With the VM
     stopped nothing more can come: the plant never waits for an answer that cannot come.
  4. Where the kernel allows it (QEMU is this process's child), the usual round reads and writes those same
     bytes straight in QEMU's memory (GuestRam, /proc/PID/mem: the guest's RAM found and checked both ways at
     attach), so the gdbstub carries only the continue and its stop: one packet and one round trip a tick.

Why a watchpoint and not a breakpoint: QEMU 7.2 flushes all translated code at every breakpoint stop
(gdb_vm_state_change) and translates the breakpoint's page one instruction at a time, which made a tick cost
~3 ms; a watchpoint stop flushes nothing. The packets of steps 1-2 (the ring, the store, the continue) go in one write (QEMU
parses its input in order; a byte that arrives while the VM runs would stop it, so nothing follows the `c`):
one continue/stop cycle a tick. Where the answers' length is known (the OKs and a stop as long as the last one;
the two reads), the plant waits for all of them in one blocking read (GdbRemote.fill): 4 system calls a tick on
the socket (2 with the RAM reached straight). The image is the flashed one: its addresses come from arm-none-eabi-nm and
-objdump at run time, the ring's layout from compiling a probe against port/stm32f405/mrs_usart.h (checked
against the symbol's size). The way SEGGER RTT moves data through a debug probe.
"""
from __future__ import annotations

import binascii
import os
import re
import select
import socket
import struct
import subprocess
import tempfile
import time
import zlib
from collections import deque
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import can

from .qemu import DEFAULT_CPU, LockstepCpu, QemuNode, QemuUnavailable
from .slcan_tcp import SlcanTcpBus, hex_digits_value, slcan_line

LINKS = ("gdb", "slcan")
DEFAULT_LINK = "gdb"  # docs/QEMU_LINK.md: several times the SLCAN link's ticks per second, same ticks
RING_SYMBOL = "can_link"  # main.c: USART1's mrs_usart_t, the SLCAN link
COUNTER_SYMBOL = "mrs_loop_count"  # main.c: written once every main-loop round, before USART1 is drained
FIELDS = ("rx_head", "rx_tail", "tx_head", "tx_tail", "rx_overflows", "tx_overflows", "rx", "tx")
HEADER = FIELDS[:6]  # the words before rx, in this order: written in one packet with the tick's bytes
OUT_WINDOW = 64  # bytes of the transmit ring read with its tail: a tick's STATUS and COMMAND lines (44)
CHECK_EVERY = 64  # rounds between reads of the registers at the stop (the store's place and value checked)
PC = 15  # the program counter's place in a `g` reply (r0-r15 first)


class GdbLinkError(can.CanOperationError):
    """The gdbstub mailbox cannot go on (QEMU gone, a protocol error, the image not as expected)."""


# ---------------------------------------------------------------- where things are in the image

@dataclass(frozen=True)
class MailboxLayout:
    ring_address: int  # can_link
    offsets: dict[str, int]  # of FIELDS in mrs_usart_t
    rx_size: int
    tx_size: int
    counter_address: int  # mrs_loop_count
    disassembly: str = field(repr=False)  # objdump -d of the image: the watched store is checked in it

    def address(self, name: str) -> int:
        return self.ring_address + self.offsets[name]


def _tool(name: str) -> str:
    from shutil import which

    if which(name) is None:
        raise QemuUnavailable(f"{name} is not installed (apt-get install gcc-arm-none-eabi binutils-arm-none-eabi)")
    return name


def symbol_and_size(elf: Path, name: str) -> tuple[int, int]:
    """(address, size) of a data symbol, static ones too (arm-none-eabi-nm -S); exactly one of that name."""
    out = subprocess.run([_tool("arm-none-eabi-nm"), "-S", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    found = [parts for parts in (line.split() for line in out.splitlines()) if len(parts) == 4 and parts[3] == name]
    if len(found) != 1:
        raise QemuUnavailable(f"{elf}: expected one sized symbol {name!r}, found {len(found)}")
    return int(found[0][0], 16), int(found[0][1], 16)


def instruction_at(disassembly: str, address: int) -> tuple[int, str, str]:
    """(size in bytes, mnemonic, operands) of the instruction at address in `objdump -d` text."""
    m = re.search(rf"^\s*{address:x}:\s+([0-9a-f]{{4}}(?: [0-9a-f]{{4}})?)\s+(\S+)\s*([^;@\n]*)", disassembly,
                  re.MULTILINE)
    if m is None:
        raise QemuUnavailable(f"no instruction at {address:#x} in the image's disassembly")
    return len(m.group(1).replace(" ", "")) // 2, m.group(2), m.group(3).strip()


def watched_store(disassembly: str, pc: int, registers: list[int], target: int) -> int:
    """The source register T of the instruction at pc, when it is a 16-bit `str rT, [rN]` (or `[rN, #0]`) with
    rN = target: the one store the debugger can do in the image's place (it writes rT to target, nothing else);
    anything else is refused."""
    size, mnemonic, operands = instruction_at(disassembly, pc)
    m = re.fullmatch(r"r(\d+), \[r(\d+)(?:, #0)?\]", operands)
    if size != 2 or mnemonic != "str" or m is None or int(m.group(2)) > 12 or int(m.group(1)) > 12:
        raise QemuUnavailable(f"the write of {COUNTER_SYMBOL} at {pc:#x} is `{mnemonic} {operands}` ({size} bytes), "
                              "not a 16-bit `str rT, [rN]` the gdb link can do itself; use --qemu-link slcan")
    if registers[int(m.group(2))] != target:
        raise QemuUnavailable(f"the store at {pc:#x} writes {registers[int(m.group(2))]:#x}, not {target:#x}")
    return int(m.group(1))


def ring_offsets(include_dir: Path) -> tuple[dict[str, int], int, int, int]:
    """(offsets of FIELDS, MRS_USART_RX_SIZE, MRS_USART_TX_SIZE, sizeof(mrs_usart_t)) as the cross compiler
    lays out port/stm32f405/mrs_usart.h: a probe compiled to assembly whose comments carry the constants."""
    probe = ["#include <stddef.h>", '#include "mrs_usart.h"', "void mrs_probe(void);", "void mrs_probe(void) {"]
    items = [(f, f"offsetof(mrs_usart_t, {f})") for f in FIELDS] + [
        ("RX_SIZE", "MRS_USART_RX_SIZE"), ("TX_SIZE", "MRS_USART_TX_SIZE"), ("SIZEOF", "sizeof(mrs_usart_t)")]
    probe += [f'    __asm__ volatile("@MRSPROBE {k} %0" :: "i"({expr}));' for k, expr in items] + ["}"]
    proc = subprocess.run([_tool("arm-none-eabi-gcc"), "-mcpu=cortex-m4", "-mthumb", "-std=c99", "-S", "-o", "-",
                           "-I", str(include_dir), "-x", "c", "-"], input="\n".join(probe) + "\n",
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise QemuUnavailable(f"the mrs_usart.h layout probe did not compile: {proc.stderr[-400:]}")
    values = {m.group(1): int(m.group(2)) for m in re.finditer(r"@MRSPROBE (\w+) #?(\d+)", proc.stdout)}
    missing = [k for k, _ in items if k not in values]
    if missing:
        raise QemuUnavailable(f"the layout probe gave no value for {missing}")
    return {f: values[f] for f in FIELDS}, values["RX_SIZE"], values["TX_SIZE"], values["SIZEOF"]


def mailbox_layout(elf: Path, include_dir: Path | None = None) -> MailboxLayout:
    from mrseat.control.cimpl import FIRMWARE_DIR

    include_dir = include_dir if include_dir is not None else FIRMWARE_DIR / "port" / "stm32f405"
    address, size = symbol_and_size(elf, RING_SYMBOL)
    counter, counter_size = symbol_and_size(elf, COUNTER_SYMBOL)
    if counter_size != 4:
        raise QemuUnavailable(f"{elf}: {COUNTER_SYMBOL} is {counter_size} bytes, not 4")
    offsets, rx_size, tx_size, sizeof = ring_offsets(include_dir)
    if size != sizeof:
        raise QemuUnavailable(f"{elf}: {RING_SYMBOL} is {size} bytes, mrs_usart.h says {sizeof}: rebuild the image")
    if [offsets[f] for f in (*HEADER, "rx")] != [offsets["rx_head"] + 4 * i for i in range(len(HEADER) + 1)]:
        raise QemuUnavailable(f"mrs_usart_t is not laid out as {', '.join((*HEADER, 'rx'))}: {offsets}")
    for name, ring in (("RX", rx_size), ("TX", tx_size)):
        if ring <= 0 or ring & (ring - 1):
            raise QemuUnavailable(f"MRS_USART_{name}_SIZE {ring} is not a power of two")
    disassembly = subprocess.run([_tool("arm-none-eabi-objdump"), "-d", str(elf)], capture_output=True, text=True,
                                 check=True).stdout
    return MailboxLayout(address, offsets, rx_size, tx_size, counter, disassembly)


# ---------------------------------------------------------------- the remote protocol

def checksum(data: bytes) -> int:
    """The remote protocol's checksum, sum(data) mod 256. Up to 256 bytes from Adler-32's first sum, which is
    1 + sum(data) mod 65521 and so exactly 1 + sum(data) while that is below 65521 (at most 1 + 255 x 256):
    one call in C where sum() walks the bytes in Python's loop (~10 ns a byte on this machine)."""
    if len(data) <= 256:
        return (zlib.adler32(data) - 1) & 0xFF
    return sum(data) & 0xFF


def frame(payload: str | bytes) -> bytes:
    """One remote-protocol packet: $payload#checksum (payloads here never need escaping)."""
    data = payload.encode("ascii") if isinstance(payload, str) else payload
    return b"$" + data + b"#%02x" % checksum(data)


_framed = lru_cache(maxsize=64)(frame)  # the packets sent every tick unchanged (m, c ADDR, g): framed once
_OK_REPLY = b"+" + frame("OK")  # an M's ack and its answer


def batch(payloads: list[str]) -> bytes:
    """What GdbRemote.send writes for packets: '+' (the ack of the last reply), then each packet framed."""
    return b"+" + b"".join(frame(p) if p[:1] == "M" else _framed(p) for p in payloads)


def reply_bytes(payload: str) -> int:
    """Bytes on the wire of the gdbstub's answer to one packet: its '+' ack, then $payload#cs."""
    return 1 + len(payload) + 4


@dataclass
class GdbStats:
    packets: int = 0  # sent to the gdbstub
    replies: int = 0
    batches: int = 0  # writes of one or more packets
    continues: int = 0
    stops: int = 0  # at the watched store, after a continue
    interrupts: int = 0  # ^C: the image did not come round its loop in time
    ring_bytes: int = 0  # SLCAN bytes written into the receive ring
    out_bytes: int = 0  # SLCAN bytes read from the transmit ring
    stop_wait_s: float = 0.0  # wall time from the write of a batch to its stop packet
    ram_writes: int = 0  # straight into the guest's RAM (GuestRam), not through the gdbstub
    ram_reads: int = 0

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


class GdbRemote:
    """A minimal GDB remote-protocol client over a Unix socket (QEMU's -gdb unix:PATH,server=on,wait=off):
    packets in batches, replies read in order. QEMU 7.2 has no no-ack mode: its '+' acks are skipped, and
    each batch starts with a '+' for its last reply (else a later ^C would be taken for a bad ack)."""

    def __init__(self, path: Path, timeout_s: float):
        self.timeout_s = timeout_s
        self.stats = GdbStats()
        self._buffer = b""
        self._recv_timeout_s = -1.0  # SO_RCVTIMEO as last set (fill's blocking read)
        self._can_fill = True  # False where SO_RCVTIMEO cannot be set (then reply() alone waits, as it can)
        deadline = time.monotonic() + timeout_s
        while True:
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                sock.connect(str(path))
                break
            except OSError as exc:
                sock.close()
                if time.monotonic() > deadline:
                    raise QemuUnavailable(f"QEMU's gdbstub at {path} did not accept a connection: {exc}") from exc
                time.sleep(0.02)
        self.sock = sock

    def send(self, payloads: list[str]) -> None:
        self.send_framed(batch(payloads), len(payloads))

    def send_framed(self, data: bytes, packets: int) -> None:
        """One write of packets already framed (batch(), or the steady round's bytes, the same)."""
        self.stats.packets += packets
        self.stats.batches += 1
        try:
            self.sock.sendall(data)
        except OSError as exc:
            raise GdbLinkError(f"gdbstub: {exc}") from exc

    def fill(self, n: int, timeout_s: float) -> None:
        """Wait in the kernel until n bytes are buffered (or timeout_s passes, or the peer closes): one blocking
        read with MSG_WAITALL for a batch whose answers' length is known, where reply() would wake for each
        answer as it comes (a system call or three and a trip through Python each). Only a wait: reply() parses
        what came, and reads on as before when the answers were not as long as expected (a slower tick, never
        another result). Nothing is read past n bytes."""
        want = n - len(self._buffer)
        if want <= 0 or timeout_s < 1e-3 or not self._can_fill:  # SO_RCVTIMEO 0 is "forever": reply() polls
            return
        if timeout_s != self._recv_timeout_s:
            seconds = int(timeout_s)
            try:  # struct timeval of Linux (two longs)
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO,
                                     struct.pack("ll", seconds, int(1e6 * (timeout_s - seconds))))
            except OSError:
                self._can_fill = False
                return
            self._recv_timeout_s = timeout_s
        try:
            chunk = self.sock.recv(want, socket.MSG_WAITALL)
        except BlockingIOError:  # nothing at all within the timeout
            return
        except OSError as exc:
            raise GdbLinkError(f"gdbstub: {exc}") from exc
        self._buffer += chunk  # b"" when QEMU closed the socket: reply() says so

    def reply(self, timeout_s: float | None = None) -> str | None:
        """The next reply's payload; None when none came within timeout_s (default: the client's)."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            start = self._buffer.find(b"$")
            end = self._buffer.find(b"#", start) if start >= 0 else -1
            if start >= 0 and end >= 0 and len(self._buffer) >= end + 3:
                body, check = self._buffer[start + 1:end], self._buffer[end + 1:end + 3]
                junk = self._buffer[:start].replace(b"+", b"")
                self._buffer = self._buffer[end + 3:]
                if junk:
                    raise GdbLinkError(f"gdbstub: unexpected {junk[:40]!r} before a reply")
                try:
                    good = hex_digits_value(check) == sum(body) & 0xFF
                except ValueError:
                    good = False
                if not good:
                    raise GdbLinkError(f"gdbstub: bad checksum {check!r} on {body[:40]!r}")
                self.stats.replies += 1
                return body.decode("ascii", errors="replace")
            try:
                chunk = self.sock.recv(65536, socket.MSG_DONTWAIT)  # mostly there already: one system call
            except BlockingIOError:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                ready, _, _ = select.select([self.sock], [], [], remaining)
                if not ready:
                    return None
                continue
            except OSError as exc:
                raise GdbLinkError(f"gdbstub: {exc}") from exc
            if not chunk:
                raise GdbLinkError("gdbstub: QEMU closed the connection (did it exit?)")
            self._buffer += chunk

    def take(self, expected: bytes, replies: int) -> bool:
        """Consume `expected`, the acks and replies of a batch byte for byte as an earlier batch's came (so parsed
        and checked then), when the buffer starts with it: what reply() would give for them, without the parse.
        False (nothing consumed) otherwise: reply() then reads them as ever."""
        if self._buffer[:len(expected)] != expected:
            return False
        self._buffer = self._buffer[len(expected):]
        self.stats.replies += replies
        return True

    def fixed(self, lengths: tuple[int, ...]) -> list[str] | None:
        """The payloads of replies of known lengths, each '+$payload#cs' with no '$' or '#' inside and its
        checksum right, consumed from the buffer: what reply() would give for them in one slice each. None
        (nothing consumed) when the buffer is anything else (an error reply, a short answer): reply() then."""
        def text(body: bytes) -> str | None:
            return None if b"$" in body or b"#" in body else body.decode("ascii", errors="replace")

        return self._take_replies(lengths, text)

    def hex_replies(self, lengths: tuple[int, ...]) -> list[bytes] | None:
        """fixed() for `m` replies: each payload as the bytes its hex digits spell (what memory() and words() make
        of fixed()'s text). None, nothing consumed, where fixed() would not take them or a payload is not all hex
        digits: then fixed() and memory()/words() as before (they say what is wrong)."""
        def raw(body: bytes) -> bytes | None:
            try:
                return binascii.unhexlify(body)  # only hex digits: so no '$' or '#' in it either
            except ValueError:
                return None

        return self._take_replies(lengths, raw)

    def _take_replies(self, lengths: tuple[int, ...], decode: Callable[[bytes], Any]) -> list[Any] | None:
        """fixed() and hex_replies(): replies of these payload lengths at the buffer's head, each framed and its
        checksum right, and decode(payload) not None; all consumed, or None and nothing consumed."""
        buf, at, out = self._buffer, 0, []
        for n in lengths:
            end = at + 2 + n
            if len(buf) < end + 3 or buf[at:at + 2] != b"+$" or buf[end] != 0x23:  # '#'
                return None
            body = buf[at + 2:end]
            value = decode(body)
            if value is None:
                return None
            try:
                check = hex_digits_value(buf[end + 1:end + 3])
            except ValueError:
                return None
            if check != checksum(body):
                return None
            out.append(value)
            at = end + 3
        self._buffer = buf[at:]
        self.stats.replies += len(lengths)
        return out

    def expect(self, what: str, timeout_s: float | None = None) -> str:
        wait = self.timeout_s if timeout_s is None else timeout_s
        got = self.reply(wait)
        if got is None:
            raise GdbLinkError(f"gdbstub: no answer to {what} within {wait:g} s")
        if got.startswith("E") and len(got) == 3:
            raise GdbLinkError(f"gdbstub: {what} refused: {got}")
        return got

    def interrupt(self) -> str:
        """Stop the VM (^C); its stop packet."""
        self.stats.interrupts += 1
        try:
            self.sock.sendall(b"+\x03")
        except OSError as exc:
            raise GdbLinkError(f"gdbstub: {exc}") from exc
        while True:
            got = self.expect("an interrupt")
            if got[:1] in ("T", "S"):
                return got
            if got[:1] in ("W", "X"):
                raise GdbLinkError(f"gdbstub: the VM ended ({got})")

    def close(self) -> None:
        self.sock.close()


def hex_word(value: int) -> str:
    return (value & 0xFFFFFFFF).to_bytes(4, "little").hex()


def hex_words(values: tuple[int, ...] | list[int]) -> str:
    """Little-endian 32-bit words as `M` writes them: hex_word of each, joined."""
    return struct.pack(f"<{len(values)}I", *(v & 0xFFFFFFFF for v in values)).hex()


def memory(reply: str, n: int) -> bytes:
    """The n bytes of an `m` reply (an error reply or a short read refused)."""
    try:
        raw = binascii.unhexlify(reply)  # not bytes.fromhex: it skips whitespace, and ' ' would read as no bytes
    except ValueError as exc:
        raise GdbLinkError(f"gdbstub: {reply[:40]!r} is not memory") from exc
    if len(raw) != n:
        raise GdbLinkError(f"gdbstub: read {len(raw)} bytes for {n}")
    return raw


def words(reply: str, n: int) -> list[int]:
    """The first n little-endian 32-bit words of an `m` or `g` reply."""
    try:
        raw = binascii.unhexlify(reply[:8 * n])
    except ValueError as exc:
        raise GdbLinkError(f"gdbstub: {reply[:40]!r} is not memory") from exc
    if len(raw) != 4 * n:
        raise GdbLinkError(f"gdbstub: read {len(raw)} bytes for {4 * n}")
    return list(struct.unpack(f"<{n}I", raw))


# ---------------------------------------------------------------- the guest's RAM, reached directly

NONCE_BYTES = 32  # written through the gdbstub and looked for in QEMU's memory: found once, or not used
# what the kernel answers where it does not let this process into its child's memory (Yama's ptrace_scope 2 or 3,
# a container's seccomp): an environment's refusal, said in the run's record, not a fault of the link
KERNEL_REFUSALS = ("Permission denied", "Operation not permitted")
RAM_MAP_MAX_BYTES = 64 << 20  # QEMU's mappings searched for the guest's RAM: private, writable, not code, <= this


class GuestRam:
    """The guest's RAM as QEMU's process holds it (a private anonymous mapping), read and written through
    /proc/PID/mem while the VM is stopped, as a debugger reads its inferior: the same bytes the gdbstub's `m` and
    `M` move, in one system call on this side and none on QEMU's (no packet, no ack, no hand-off to its main
    loop). QEMU is this process's child, so the kernel allows it (ptrace access: same user, its parent); where
    it does not (a container's seccomp, another user), find() says why and the gdbstub's packets are used.
    Only RAM that holds no code is written (the image runs from flash: no translated block to invalidate)."""

    def __init__(self, fd: int, delta: int, path: str, lo: int, hi: int):
        self.fd, self.delta, self.path = fd, delta, path  # host address = guest address + delta
        self.lo, self.hi = lo, hi  # the guest addresses found and checked: nothing outside them is touched

    @classmethod
    def find(cls, pid: int, gdb: GdbRemote, scratch: int, lo: int, hi: int) -> tuple[GuestRam | None, str]:
        """(the RAM, how it was found) or (None, why not). With the VM stopped: NONCE_BYTES random bytes written
        at guest address `scratch` through the gdbstub are looked for in QEMU's writable private mappings (found
        exactly once, with [lo, hi) inside the same mapping), then other random bytes written there directly are
        read back through the gdbstub; the scratch bytes are put back as they were."""
        path = f"/proc/{pid}/mem"
        try:
            fd = os.open(path, os.O_RDWR | os.O_CLOEXEC)
        except OSError as exc:
            return None, f"{path}: {exc.strerror}"
        try:
            gdb.send([f"m{scratch:x},{NONCE_BYTES:x}"])
            original = memory(gdb.expect("a read of the scratch bytes"), NONCE_BYTES)
            nonce = os.urandom(NONCE_BYTES)
            gdb.send([f"M{scratch:x},{NONCE_BYTES:x}:{nonce.hex()}"])
            if gdb.expect("a write of the scratch bytes") != "OK":
                raise GdbLinkError("gdbstub refused the scratch write")
            found: list[tuple[int, int, int]] = []  # (host address, mapping start, mapping end)
            for start, end in cls._candidates(pid):
                try:
                    data = os.pread(fd, end - start, start)
                except OSError:
                    continue
                at = data.find(nonce)
                while at >= 0:
                    found.append((start + at, start, end))
                    at = data.find(nonce, at + 1)
            why = ""
            if len(found) != 1:
                why = f"the scratch bytes found {len(found)} times in QEMU's memory, not once"
            else:
                host, start, end = found[0]
                delta = host - scratch
                if not (start <= lo + delta and hi + delta <= end):
                    why = f"guest {lo:#x}-{hi:#x} is not in the mapping that holds {scratch:#x}"
                else:
                    check = os.urandom(NONCE_BYTES)
                    os.pwrite(fd, check, scratch + delta)
                    gdb.send([f"m{scratch:x},{NONCE_BYTES:x}"])
                    if memory(gdb.expect("a read of the scratch bytes"), NONCE_BYTES) != check:
                        why = "bytes written to the mapping were not what the gdbstub read back"
            gdb.send([f"M{scratch:x},{NONCE_BYTES:x}:{original.hex()}"])
            if gdb.expect("a write of the scratch bytes") != "OK":
                raise GdbLinkError("gdbstub refused the scratch write")
        except BaseException:
            os.close(fd)
            raise
        if why:
            os.close(fd)
            return None, why
        return cls(fd, delta, path, lo, hi), f"{path} (guest {lo:#x} at host {lo + delta:#x})"

    @staticmethod
    def _candidates(pid: int) -> list[tuple[int, int]]:
        """QEMU's private writable mappings without a file, not executable (its translated code), not its heap,
        at most RAM_MAP_MAX_BYTES: where memory_region_init_ram puts a board's SRAM."""
        out: list[tuple[int, int]] = []
        try:
            lines = Path(f"/proc/{pid}/maps").read_text().splitlines()
        except OSError:
            return out
        for line in lines:
            parts = line.split()
            if len(parts) < 5 or parts[1] != "rw-p" or parts[4] != "0" or len(parts) > 5:
                continue
            start, end = (int(x, 16) for x in parts[0].split("-"))
            if end - start <= RAM_MAP_MAX_BYTES:
                out.append((start, end))
        return out

    def _check(self, address: int, n: int) -> None:
        """A caller's slip must not reach QEMU's own memory: only [lo, hi) of the guest, as found."""
        if not (self.lo <= address and address + n <= self.hi):
            raise GdbLinkError(f"{self.path}: guest {address:#x}+{n} is outside {self.lo:#x}-{self.hi:#x}, the RAM "
                               "found and checked")

    def read(self, address: int, n: int) -> bytes:
        self._check(address, n)
        try:
            data = os.pread(self.fd, n, address + self.delta)
        except OSError as exc:
            raise GdbLinkError(f"{self.path}: {exc.strerror}") from exc
        if len(data) != n:
            raise GdbLinkError(f"{self.path}: read {len(data)} bytes for {n}")
        return data

    def write(self, address: int, data: bytes) -> None:
        self._check(address, len(data))
        try:
            done = os.pwrite(self.fd, data, address + self.delta)
        except OSError as exc:
            raise GdbLinkError(f"{self.path}: {exc.strerror}") from exc
        if done != len(data):
            raise GdbLinkError(f"{self.path}: wrote {done} bytes for {len(data)}")

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


# ---------------------------------------------------------------- the plant's bus

@dataclass
class _State:
    head: int = 0  # can_link.rx_head as this side wrote it last (before the round)
    tx_pos: int = 0  # where the transmit ring was last read to (its head at the store, else its tail): after it is new
    at_store: bool = False  # stopped before the watched store (else: stopped by ^C, anywhere)
    store_pc: int | None = None  # the store's address (learnt at the first stop there)
    store_reg: int = 0  # its source register
    count: int = 0  # the value it stores at the present stop (mrs_loop_count of this round)
    overflows: tuple[int, int] = (0, 0)  # can_link.rx_overflows, tx_overflows at the last read
    rx: tuple[int, int] = (0, 0)  # can_link.rx_head, rx_tail at the last read
    empty: bool = False  # at the last read: rx empty, tx empty or (at the store) read and taken by this side
    stop_bytes: int = 0  # bytes of the continue's ack and the last watch stop: what the next round waits for
    stop_frame: bytes = b""  # the last watch stop as it came ($...#cs): the next round's, when it is the same
    stop_payload: str = ""  # and its payload
    steady: bool = False  # the last round began on rewound rings at the store: it must end with them empty
    rounds: int = 0  # continues since attach


class GdbMailboxBus(can.BusABC):
    """The plant's bus to the image: frames in and out through the gdbstub mailbox (USART1's two rings).
    slcan: the plant's SlcanTcpBus to USART1, opened (C, S8, O) and answered 'V' already: its socket is closed
    once attached (no 'C': the image's SLCAN channel stays open), so QEMU drops what USART1 transmits at no
    cost, and the lines are read from the transmit ring instead; its parser is kept. gdb: the client;
    stop_timeout_s: how long a round of the image's loop may take before the VM is interrupted (the tick's
    COMMAND then counts as lost, as a timeout does on the other links)."""

    lean = True  # the usual round as _steady_round makes it (False: _deliver's general loop, the reference)

    def __init__(self, slcan: SlcanTcpBus, gdb: GdbRemote, layout: MailboxLayout, stop_timeout_s: float,
                 qemu_pid: int | None = None, direct_ram: bool = True, **kwargs):
        """qemu_pid, direct_ram: the lean round reads and writes the rings and the counter in QEMU's memory
        (GuestRam) where it can be found and checked, the gdbstub carrying only the continue and its stop."""
        self.ram: GuestRam | None = None
        self.ram_why = "not asked (direct_ram False)" if not direct_ram else "QEMU's process not known"
        self.slcan = slcan
        self.gdb = gdb
        self.layout = layout
        self.stop_timeout_s = stop_timeout_s
        self.mailbox = _State()
        self._pending = bytearray()
        self._made_once()
        self._replies: list[str] = []
        self.channel_info = f"gdbstub mailbox on {RING_SYMBOL} (was {slcan.channel_info})"
        super().__init__(channel=slcan.channel_info, **kwargs)
        self._attach()
        if direct_ram and qemu_pid is not None:
            layout = self.layout
            self.ram, self.ram_why = GuestRam.find(qemu_pid, self.gdb, layout.address("rx"), min(
                layout.ring_address, layout.counter_address), max(layout.address("tx") + layout.tx_size,
                                                                  layout.counter_address + 4))

    def _made_once(self) -> None:
        """What every round would otherwise make again from the layout."""
        layout = self.layout
        self._reads: dict[tuple[int, bool], tuple[bytes, int]] = {}  # _collect's write, by (place, registers too)
        self._watch_stop = f"watch:{layout.counter_address:x};"  # in a stop packet at the watched store
        self._rx_head_address = layout.address("rx_head")
        self._go: tuple[int | None, bytes, str] = (None, b"", "")  # the store's place, `c` past it framed, as text
        self._labels: dict[int, tuple[str, str, str]] = {}  # the steady round's packets' labels, by bytes written
        self._usual: tuple[tuple[int, bytes], bytes] = ((0, b""), b"")  # _usual_answers' last (key, answers)
        self._tx_offset = layout.address("tx") - layout.address("rx_head")  # in _collect's one read of the ring

    # -- set up
    def _attach(self) -> None:
        gdb, layout, state = self.gdb, self.layout, self.mailbox
        gdb.interrupt()
        gdb.send([f"Z2,{layout.counter_address:x},4"])
        if gdb.expect("the watchpoint") != "OK":
            raise GdbLinkError(f"gdbstub refused a write watchpoint on {COUNTER_SYMBOL}")
        self._run(["c"], gdb.timeout_s)  # from wherever ^C stopped it to the end of a round (1 ms: its SysTick)
        if not state.at_store:
            raise GdbLinkError(f"the image did not come round its main loop within {gdb.timeout_s:g} s")
        self._learn_store(self._registers())
        head, tail, tx_head, tx_tail, *overflows = self._indices()
        state.overflows = (overflows[0], overflows[1])
        if head != tail:
            raise GdbLinkError(f"the image reaches its round's count with USART1's receive ring not empty (rx "
                               f"{head}/{tail})")
        # what the transmit ring holds at the store (the setup's, not yet drained) is not read: the first
        # round's rewind takes it with the rest
        state.head, state.tx_pos = head, tx_head
        state.rx, state.empty = (head, tail), True
        self.slcan.sock.close()  # what the setup's replies left on it is not read: the ring's tail is the start

    def _registers(self) -> list[int]:
        self.gdb.send(["g"])
        return words(self.gdb.expect("a read of the registers"), PC + 1)

    def _learn_store(self, regs: list[int]) -> None:
        """At a watch stop: the store's place, its register and the value it stores (read, not assumed)."""
        state = self.mailbox
        state.store_reg = watched_store(self.layout.disassembly, regs[PC], regs, self.layout.counter_address)
        state.store_pc, state.count = regs[PC], regs[state.store_reg]

    def _indices(self) -> list[int]:
        """The words of HEADER (rx_head ... tx_overflows)."""
        self.gdb.send([f"m{self.layout.address('rx_head'):x},{4 * len(HEADER):x}"])  # lengths are hex
        return words(self.gdb.expect("a read of the rings"), len(HEADER))

    # -- the stopped VM runs one round of its loop
    def _run(self, packets: list[str], timeout_s: float | None = None) -> None:
        """Send packets ending with a continue; their replies; then the stop packet, or ^C after timeout_s
        (default stop_timeout_s)."""
        self._round(batch(packets), [p[:12] for p in packets], timeout_s)

    def _round(self, data: bytes, labels: list[str] | tuple[str, ...], timeout_s: float | None = None,
               writes_then_c: bool | None = None) -> None:
        """_run of packets framed already (data, as batch() makes it); labels: each packet's first 12 characters;
        writes_then_c: whether they are `M`s then a `c` (None: read from the labels)."""
        gdb, state = self.gdb, self.mailbox
        wait_s = self.stop_timeout_s if timeout_s is None else timeout_s
        started = time.perf_counter()
        gdb.send_framed(data, len(labels))
        gdb.stats.continues += 1
        state.rounds += 1
        stop = None
        if writes_then_c is None:
            writes_then_c = labels[-1][:1] == "c" and all(p[:1] == "M" for p in labels[:-1])
        if state.stop_bytes and writes_then_c:
            # the writes' OKs and a stop as long as the last watch stop: one wait in the kernel for all of them
            gdb.fill((len(labels) - 1) * len(_OK_REPLY) + state.stop_bytes, wait_s)
            # the usual round: the OKs and the same stop as the last round's, taken as bytes (parsed then)
            if state.stop_frame and gdb.take(self._usual_answers(len(labels) - 1), len(labels)):
                # the last round's watch stop again, after OKs: nothing to learn from it, nothing refused
                self._replies = ["OK"] * (len(labels) - 1)
                gdb.stats.stop_wait_s += time.perf_counter() - started
                gdb.stats.stops += 1
                state.at_store = True
                return
        if stop is None:
            self._replies = [gdb.expect(p) for p in labels[:-1]]
            stop = gdb.reply(max(0.0, wait_s - (time.perf_counter() - started)) if state.stop_bytes else wait_s)
        gdb.stats.stop_wait_s += time.perf_counter() - started
        if stop is None:
            # the round overran: stopped by ^C, or by the watchpoint when its stop crossed the ^C; either way
            # the place is read again (a hit as the VM resumed on the store stops past it)
            stop = gdb.interrupt()
            state.store_pc = None
        if self._watch_stop in stop:
            gdb.stats.stops += 1
            state.at_store = True  # unless its place, read when store_pc is None, says otherwise
            state.stop_bytes = reply_bytes(stop)  # the continue's '+', then the stop: the next round's as long
            state.stop_frame, state.stop_payload = frame(stop), stop
        elif stop[:1] in ("T", "S"):
            state.at_store = False
            state.stop_bytes, state.stop_frame, state.stop_payload = 0, b"", ""
        elif stop[:1] in ("W", "X"):
            raise GdbLinkError(f"gdbstub: the VM ended ({stop})")
        else:
            raise GdbLinkError(f"gdbstub: {stop!r} where the watchpoint's stop was due")
        if any(r != "OK" for r in self._replies):
            raise GdbLinkError(f"gdbstub refused a write: {self._replies}")

    def _usual_answers(self, writes: int) -> bytes:
        """The acks and answers of `writes` Ms and a `c` in the usual round: OKs, then the last watch stop."""
        key = (writes, self.mailbox.stop_frame)
        if self._usual[0] != key:
            self._usual = (key, _OK_REPLY * writes + b"+" + self.mailbox.stop_frame)
        return self._usual[1]

    def exchange(self, lines: bytes) -> deque[can.Message]:
        """The tick's SLCAN lines into the image and its round run (PlantLink's lean tick: send() of each frame,
        then recv()'s delivery, in one call); the parser's queue of the image's frames, which recv() pops."""
        self._pending += lines
        self._deliver()
        return self.slcan._frames

    def _deliver(self) -> None:
        """The pending lines into the receive ring, one round of the loop for each ring's worth."""
        layout, state = self.layout, self.mailbox
        data = bytes(self._pending)
        self._pending.clear()
        if (self.lean and state.at_store and state.store_pc is not None and state.empty and data
                and len(data) <= layout.rx_size - 1):
            self._steady_round(data)
            return
        mask = layout.rx_size - 1
        while data:
            at_store = state.at_store and state.store_pc is not None
            rewind = at_store and state.empty
            head, tail = state.rx
            used = 0 if rewind else (head - tail) & mask
            room = layout.rx_size - 1 - used
            chunk, data = data[:room], data[room:]
            packets = []
            if rewind:
                # both rings are empty at a round's end: rewound to 0 (the same empty rings), the bytes at rx[0..n):
                # the header and the bytes in one packet (the overflow counts as read at this stop)
                new_head = len(chunk)
                header = (new_head, 0, 0, 0, *state.overflows)
                packets.append(f"M{layout.address('rx_head'):x},{4 * len(HEADER) + len(chunk):x}:"
                               + hex_words(header) + chunk.hex())
                state.tx_pos = 0
            else:  # after a ^C (anywhere) or a round cut short: appended behind what is still unread
                pos = head & mask
                first = min(len(chunk), layout.rx_size - pos)
                if chunk:
                    packets.append(f"M{layout.address('rx') + pos:x},{first:x}:{chunk[:first].hex()}")
                if first < len(chunk):
                    packets.append(f"M{layout.address('rx'):x},{len(chunk) - first:x}:{chunk[first:].hex()}")
                new_head = (head + len(chunk)) & mask
                packets.append(f"M{layout.address('rx_head'):x},4:{hex_word(new_head)}")
            if at_store:
                assert state.store_pc is not None
                if not rewind:  # the output read at this stop taken from the transmit ring (its tail past it)
                    packets.append(f"M{layout.address('tx_tail'):x},4:{hex_word(state.tx_pos)}")
                # the watched store, done here, and on after it; QEMU takes bit 0 of the address as the Thumb bit
                packets.append(f"M{layout.counter_address:x},4:{hex_word(state.count)}")
                packets.append(f"c{(state.store_pc + 2) | 1:x}")
                state.count = (state.count + 1) & 0xFFFFFFFF  # the next round's (checked against rT now and then)
            else:
                packets.append("c")
                state.store_pc = None  # the next stop's place is read again
            state.head, state.steady = new_head, rewind
            self._run(packets)
            self.gdb.stats.ring_bytes += len(chunk)
            self._collect()  # the round's output, the rings as it left them

    def _steady_round(self, chunk: bytes) -> None:
        """_deliver's loop for its usual case, one round: stopped at the store, both rings empty, the bytes fit in
        the ring. The same packets (rewound rings, the bytes, the store, `c` past it), made as bytes at once (the
        ring words are in range: a length below the ring's size, overflow counts read as 32-bit words)."""
        layout, state = self.layout, self.mailbox
        assert state.store_pc is not None
        n = len(chunk)
        words = struct.pack("<6I", n, 0, 0, 0, *state.overflows)
        count = struct.pack("<I", state.count)
        if self._go[0] != state.store_pc:
            go = f"c{(state.store_pc + 2) | 1:x}"
            self._go = (state.store_pc, frame(go), go)
        state.tx_pos = 0
        state.count = (state.count + 1) & 0xFFFFFFFF
        state.head, state.steady = n, True
        if self.ram is not None:  # the same two writes straight into the guest's RAM, then `c` alone
            self.ram.write(self._rx_head_address, words + chunk)
            self.ram.write(layout.counter_address, count)
            self.gdb.stats.ram_writes += 2
            self._round(b"+" + self._go[1], (self._go[2],), None, True)
        else:
            ring = b"M%x,%x:%s%s" % (self._rx_head_address, 4 * len(HEADER) + n, binascii.hexlify(words),
                                     binascii.hexlify(chunk))
            store = b"M%x,4:%s" % (layout.counter_address, binascii.hexlify(count))
            labels = self._labels.get(n)
            if labels is None:
                labels = self._labels[n] = (ring[:12].decode(), store[:12].decode(), self._go[2])
            self._round(b"+" + frame(ring) + frame(store) + self._go[1], labels, None, True)
        self.gdb.stats.ring_bytes += n
        self._collect()

    def _collect(self) -> None:
        """After a round: the rings read (and, in the steady state, checked: a round that began on rewound rings
        ends with both empty, rx where this side left it), the store checked now and then (or learnt), and the
        round's output read from the transmit ring (a window past the last tail; more when it was longer)."""
        gdb, layout, state = self.gdb, self.layout, self.mailbox
        mask = layout.tx_size - 1
        pos = state.tx_pos & mask
        window = min(OUT_WINDOW, layout.tx_size - pos)
        regs_due = state.at_store and (state.store_pc is None or state.rounds % CHECK_EVERY == 0)
        # the header and the transmit window in two `m` packets of one write (the receive ring between them,
        # 512 bytes, is not wanted: reading it cost both sides more than the second packet does); the same
        # bytes every round that starts at the same place (pos 0 after a rewind): framed once
        if self.ram is not None and self.lean and not regs_due:
            self._collect_ram(pos, window)
            return
        reads = self._reads.get((pos, regs_due))
        if reads is None:
            packets = [f"m{layout.address('rx_head'):x},{4 * len(HEADER):x}", f"m{layout.address('tx') + pos:x},{window:x}"]
            reads = self._reads[(pos, regs_due)] = (batch(packets + (["g"] if regs_due else [])), 2 + regs_due)
        gdb.send_framed(*reads)
        # (the stop's timeout as the wait's, so SO_RCVTIMEO is set once: a slower answer is read on by expect)
        gdb.fill(2 * reply_bytes("") + 8 * len(HEADER) + 2 * window, self.stop_timeout_s)
        raw = gdb.hex_replies((8 * len(HEADER), 2 * window))  # the two reads as they come, decoded
        if raw is not None:
            head, tail, tx_head, tx_tail, rx_overflows, tx_overflows = struct.unpack(f"<{len(HEADER)}I", raw[0])
            data = raw[1]
        else:
            got = gdb.fixed((8 * len(HEADER), 2 * window))  # else as text, or one by one
            if got is None:
                got = [gdb.expect("a read of the rings"), gdb.expect("a read of the transmit ring")]
            head, tail, tx_head, tx_tail, rx_overflows, tx_overflows = words(got[0], len(HEADER))
            data = memory(got[1], window)
        state.rx, state.overflows = (head, tail), (rx_overflows, tx_overflows)
        if regs_due:
            regs = words(gdb.expect("a read of the registers"), PC + 1)
            if state.store_pc is None:
                try:
                    self._learn_store(regs)
                except QemuUnavailable:  # not at the store (its form was checked at attach): anywhere
                    state.at_store = False
            elif (regs[PC], regs[state.store_reg]) != (state.store_pc, state.count):
                raise GdbLinkError(f"stopped at {regs[PC]:#x} storing {regs[state.store_reg]}, not at "
                                   f"{state.store_pc:#x} storing {state.count}")
        self._take_output(head, tail, tx_head, tx_tail, data)

    def _take_output(self, head: int, tail: int, tx_head: int, tx_tail: int, data: bytes) -> None:
        """The round's rings judged (a steady round ends with rx where this side left it and the output all read)
        and the transmit ring read from the last read on, of which `data` was read already: the rest read, all
        of it parsed as the image's SLCAN lines. At the store the round's output is still in the transmit ring
        (main.c counts the round before it drains USART1): read up to its head and taken by this side (the next
        round's packets move the tail past it), so the image never sends it byte by byte; stopped anywhere else
        (^C), only what the image has drained itself (up to the tail) is read, the rest is its own to send."""
        gdb, layout, state = self.gdb, self.layout, self.mailbox
        end = tx_head if state.at_store else tx_tail
        state.empty = head == tail and (state.at_store or tx_head == tx_tail)  # once what is read is taken
        if state.steady and state.at_store and not (state.empty and head == state.head):
            raise GdbLinkError(f"can_link after a round: rx {head}/{tail} (this side wrote {state.head}), tx "
                               f"{tx_head}/{tx_tail}: not a finished round, or something else fed USART1")
        mask = layout.tx_size - 1
        n = (end - state.tx_pos) & mask
        while len(data) < n:
            at = (state.tx_pos + len(data)) & mask
            more = min(n - len(data), layout.tx_size - at)
            if self.ram is not None and self.lean:
                data += self.ram.read(layout.address("tx") + at, more)
                gdb.stats.ram_reads += 1
            else:
                gdb.send([f"m{layout.address('tx') + at:x},{more:x}"])
                data += memory(gdb.expect("a read of the transmit ring"), more)
        state.tx_pos = end
        gdb.stats.out_bytes += n
        if n:
            self.slcan.feed(data[:n])

    def _collect_ram(self, pos: int, window: int) -> None:
        """_collect's reads and checks with the rings read straight from the guest's RAM: the ring words and the
        transmit window in one read (the receive ring between them comes along: 512 bytes of a copy)."""
        state, ram = self.mailbox, self.ram
        assert ram is not None
        span = ram.read(self._rx_head_address, self._tx_offset + pos + window)
        self.gdb.stats.ram_reads += 1
        head, tail, tx_head, tx_tail, rx_overflows, tx_overflows = struct.unpack_from(f"<{len(HEADER)}I", span)
        state.rx, state.overflows = (head, tail), (rx_overflows, tx_overflows)
        self._take_output(head, tail, tx_head, tx_tail, span[self._tx_offset + pos:])

    # -- can.BusABC
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._pending += slcan_line(msg)  # delivered when the plant next reads: one round a tick

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """One answer or None, at once (BusABC.recv would call again until the timeout: here nothing can come
        while the VM is stopped, so the plant's wait for a lost COMMAND costs nothing)."""
        return self._recv_internal(timeout)[0]

    def _recv_internal(self, timeout: float | None):
        """A frame of the image's output; None at once when there is none: the VM is stopped, nothing more can
        come (waiting for the timeout would only cost time)."""
        if self._pending:
            self._deliver()
        frames = self.slcan._frames  # the parser's queue, filled by feed()
        return (frames.popleft(), False) if frames else (None, False)

    def link_stats(self) -> dict[str, Any]:
        store = self.mailbox.store_pc
        return {"link": "gdb", **self.gdb.stats.as_dict(),
                "watchpoint": f"{COUNTER_SYMBOL} at {self.layout.counter_address:#x}"
                              + (f", store at {store:#x}" if store is not None else ""),
                "ring": f"{RING_SYMBOL} at {self.layout.ring_address:#x} (rx {self.layout.rx_size}, tx "
                        f"{self.layout.tx_size} bytes)",
                "guest_ram": self.ram_why if self.ram is not None else f"through the gdbstub: {self.ram_why}"}

    def shutdown(self) -> None:
        """Take the watchpoint out and let the VM go (best effort: QEMU may be gone already)."""
        try:
            self.gdb.send([f"z2,{self.layout.counter_address:x},4"])
            self.gdb.reply(0.5)
            self.gdb.send(["D"])
            self.gdb.reply(0.5)
        except can.CanError:
            pass
        if self.ram is not None:
            self.ram.close()
        self.gdb.close()
        self.slcan.sock.close()
        can.BusABC.shutdown(self.slcan)  # its socket is closed: no 'C' to send
        super().shutdown()


# ---------------------------------------------------------------- the node and its bus

def qemu_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of a process so far (/proc/PID/stat), None where it cannot be read."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def check_link(link: str) -> str:
    if link not in LINKS:
        from mrseat.physics.scenarios import InputError

        raise InputError("--qemu-link", f"{link!r} is not one of {list(LINKS)}")
    return link


def start_qemu(params, lut, workdir: Path, ready_timeout_s: float, link: str = DEFAULT_LINK,
               stop_timeout_s: float = 1.0, cpu: str | int = DEFAULT_CPU, direct_ram: bool = True,
               **node_kwargs) -> tuple[QemuNode, can.BusABC]:
    """The image under QEMU and the plant's bus to it: SLCAN both ways (link "slcan") or the gdbstub mailbox in
    and SLCAN out (link "gdb"). The gdbstub listens on a Unix socket in a fresh directory (no port to race for;
    a short path, as sun_path holds 108 bytes), unlinked once connected.
    cpu (--qemu-cpu auto|none|N): the calling thread (the plant) is pinned to one CPU before QEMU starts, so
    QEMU's threads inherit it, until node.stop() gives the caller its affinity back (qemu.LockstepCpu)."""
    check_link(link)
    pin = LockstepCpu(cpu)
    try:
        return _start(params, lut, workdir, ready_timeout_s, link, stop_timeout_s, pin, direct_ram, **node_kwargs)
    except BaseException:
        pin.release()
        raise


def _start(params, lut, workdir: Path, ready_timeout_s: float, link: str, stop_timeout_s: float, pin: LockstepCpu,
           direct_ram: bool = True, **node_kwargs) -> tuple[QemuNode, can.BusABC]:
    if link == "slcan":
        node = QemuNode(params, lut, workdir, ready_timeout_s, **node_kwargs)
        node.cpu_pin = pin
        try:
            return node, node.open_plant_bus()
        except BaseException:
            node.stop()
            raise
    from .qemu import image_path

    image = node_kwargs.pop("image", None)
    elf = Path(image) if image is not None else image_path()
    layout = mailbox_layout(elf)
    sockdir = Path(tempfile.mkdtemp(prefix="mrseat-gdb-"))
    path = sockdir / "gdb.sock"
    extra = (*node_kwargs.pop("extra_args", ()), "-gdb", f"unix:{path},server=on,wait=off")
    node = QemuNode(params, lut, workdir, ready_timeout_s, image=elf, extra_args=extra, **node_kwargs)
    node.cpu_pin = pin
    slcan = gdb = None
    try:
        slcan = node.open_plant_bus()
        gdb = GdbRemote(path, ready_timeout_s)
        return node, GdbMailboxBus(slcan, gdb, layout, stop_timeout_s, qemu_pid=node.proc.pid,
                                   direct_ram=direct_ram)
    except BaseException:
        if gdb is not None:
            gdb.close()
        if slcan is not None:
            slcan.shutdown()
        node.stop()
        raise
    finally:
        path.unlink(missing_ok=True)  # QEMU holds the listening socket; the name is no longer needed
        try:
            sockdir.rmdir()
        except OSError:
            pass


def link_record(node: QemuNode, bus: can.BusABC) -> dict[str, Any]:
    """What a run's record says of the link: which, its gdbstub counts, and the QEMU process's CPU time so far."""
    stats = bus.link_stats() if isinstance(bus, GdbMailboxBus) else {"link": "slcan"}
    pin = node.cpu_pin.as_dict() if node.cpu_pin is not None else {"choice": None, "cpu": None, "why": "not pinned"}
    return {**stats, "qemu_cpu_s": qemu_cpu_s(node.proc.pid), "lockstep_cpu": pin}
