"""The gdbstub mailbox to the image under QEMU (issue 17, part 1): the same ticks as the host C build and as
--impl c over the campaign, faults included; the pieces it rests on (the remote protocol's framing, the ring's
layout as the cross compiler sees it, the watched store) checked on their own."""
from __future__ import annotations

import socket
import threading

import can
import numpy as np
import pytest
from hypothesis import given, strategies as st

from mrseat.physics.scenarios import InputError
from mrseat_hil import qemu_gdb
from mrseat_hil.qemu import qemu_available

ok, reason = qemu_available()
needs_qemu = pytest.mark.skipif(not ok, reason=reason)


# ---- pieces without QEMU ----------------------------------------------------------------------------------------

def test_frame_checksum_is_the_byte_sum_mod_256():
    assert qemu_gdb.frame("OK") == b"$OK#9a"  # 'O' 0x4f + 'K' 0x4b = 0x9a
    assert qemu_gdb.frame("m2000003c,4") == b"$m2000003c,4#" + b"%02x" % (sum(b"m2000003c,4") & 0xFF)


def test_words_are_little_endian_and_short_reads_refused():
    assert qemu_gdb.words("0b0000000a000000", 2) == [11, 10]
    assert qemu_gdb.hex_word(0x12345678) == "78563412"
    with pytest.raises(qemu_gdb.GdbLinkError):
        qemu_gdb.words("0b00", 1)
    with pytest.raises(qemu_gdb.GdbLinkError):
        qemu_gdb.words("E14", 1)


def test_remote_client_skips_acks_and_refuses_a_bad_checksum(tmp_path):
    path = tmp_path / "gdb.sock"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(str(path))
    server.listen(1)
    got = []

    def serve():
        conn, _ = server.accept()
        got.append(conn.recv(100))
        conn.sendall(b"+$OK#9a+$T05thread:01;#07$OK#00")
        conn.recv(100)
        conn.close()

    thread = threading.Thread(target=serve)
    thread.start()
    client = qemu_gdb.GdbRemote(path, 2.0)
    client.send(["M20000000,1:00"])
    assert client.reply() == "OK" and client.reply() == "T05thread:01;"
    with pytest.raises(qemu_gdb.GdbLinkError, match="checksum"):
        client.reply()
    client.close()
    thread.join()
    server.close()
    assert got[0] == b"+" + qemu_gdb.frame("M20000000,1:00")


def test_fill_waits_for_the_bytes_asked_and_reads_none_past_them(tmp_path):
    """fill(n): one blocking read until n bytes are buffered, never more; what is short (a reply not as long as
    expected) is parsed as it stands and the rest read on by reply(); the acks and replies are those of QEMU."""
    path = tmp_path / "gdb.sock"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(str(path))
    server.listen(1)
    release = threading.Event()

    def serve():
        conn, _ = server.accept()
        conn.sendall(b"+$OK#9a+")
        conn.sendall(b"$T05watch:2000003c;#" + b"%02x" % (sum(b"T05watch:2000003c;") & 0xFF) + b"+$OK#9a")
        release.wait(5.0)
        conn.sendall(b"+$E14#aa")
        conn.recv(100)
        conn.close()

    thread = threading.Thread(target=serve)
    thread.start()
    client = qemu_gdb.GdbRemote(path, 2.0)
    stop = "T05watch:2000003c;"
    n = qemu_gdb.reply_bytes("OK") + qemu_gdb.reply_bytes(stop)
    client.fill(n, 2.0)
    # the trailing +$OK#9a stays in the socket
    assert len(client._buffer) == n  # noqa: SLF001
    assert client.reply(0.0) == "OK" and client.reply(0.0) == stop and client.reply(1.0) == "OK"
    client.fill(100, 0.05)  # nothing comes within the timeout: a wait, not an error
    assert client._buffer == b""  # noqa: SLF001
    release.set()
    client.fill(100, 0.3)  # shorter than asked: what came, after the timeout
    with pytest.raises(qemu_gdb.GdbLinkError, match="E14"):
        client.expect("a write")
    client.close()
    thread.join()
    server.close()


def _client_with(buffer: bytes) -> qemu_gdb.GdbRemote:
    """A client whose socket never answers (every reply is in the buffer already)."""
    a, b = socket.socketpair()
    b.close()
    client = qemu_gdb.GdbRemote.__new__(qemu_gdb.GdbRemote)
    client.timeout_s, client.stats, client._buffer, client.sock = 0.0, qemu_gdb.GdbStats(), buffer, a  # noqa: SLF001
    client._recv_timeout_s, client._can_fill = -1.0, True  # noqa: SLF001
    return client


@given(payloads=st.lists(st.one_of(st.just("OK"), st.just("E14"), st.text("0123456789abcdef", max_size=40),
                                   st.text("0123456789abcdef$#T:;", max_size=12)), min_size=1, max_size=3),
       bad_check=st.booleans(), cut=st.integers(0, 6))
def test_the_quick_reads_give_what_reply_gives_or_leave_it_to_reply(payloads, bad_check, cut):
    """take() (a batch byte for byte as one before) and fixed() (replies of known lengths) consume exactly what
    reply() would parse, with the same payloads, or nothing: any other bytes (an error reply, a '#' or '$'
    inside, a bad checksum, a short buffer) are left for reply() to read or refuse as before."""
    wire = b"".join(b"+" + qemu_gdb.frame(p) for p in payloads)
    if bad_check:
        wire = wire[:-1] + (b"0" if wire[-1:] != b"0" else b"1")
    wire = wire[:len(wire) - cut]
    lengths = tuple(len(p) for p in payloads)

    def by_reply(buffer: bytes) -> list[str] | None:
        client = _client_with(buffer)
        try:
            return [client.reply(0.0) for _ in payloads]
        except (qemu_gdb.GdbLinkError, OSError, ValueError):  # refused (or, for a '#' in a payload, unparsed)
            return None

    expected = by_reply(wire)
    quick = _client_with(wire)
    got = quick.fixed(lengths)
    if got is not None:
        assert got == expected == payloads and quick._buffer == b"" and quick.stats.replies == len(payloads)  # noqa: SLF001
    else:
        assert quick._buffer == wire and quick.stats.replies == 0  # noqa: SLF001
    whole = b"".join(b"+" + qemu_gdb.frame(p) for p in payloads)
    taker = _client_with(wire)
    assert taker.take(whole, len(payloads)) == (wire == whole)
    assert taker._buffer == (b"" if wire == whole else wire)  # noqa: SLF001


@given(frame_id=st.integers(0, 0x7FF), data=st.binary(max_size=8))
def test_slcan_line_of_a_standard_frame_is_the_general_form(frame_id, data):
    msg = can.Message(arbitration_id=frame_id, data=data, is_extended_id=False)
    assert qemu_gdb.slcan_line(msg) == f"t{frame_id:03X}{len(data)}{data.hex().upper()}\r".encode("ascii")


def test_slcan_line_is_what_the_slcan_bus_writes():
    from mrseat_hil.slcan_tcp import SlcanTcpBus

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    bus = SlcanTcpBus(f"127.0.0.1:{server.getsockname()[1]}")
    conn, _ = server.accept()
    conn.settimeout(2.0)
    msgs = [can.Message(arbitration_id=0x123, data=bytes(range(8)), is_extended_id=False),
            can.Message(arbitration_id=0x1ABCDE, data=b"\x01", is_extended_id=True),
            can.Message(arbitration_id=0x10, is_remote_frame=True, dlc=2, is_extended_id=False)]
    expected = b"C\rS8\rO\r" + b"".join(qemu_gdb.slcan_line(m) for m in msgs)
    for m in msgs:
        bus.send(m)
    seen = b""
    while len(seen) < len(expected):
        seen += conn.recv(1000)
    bus.shutdown()
    conn.close()
    server.close()
    assert seen[:len(expected)] == expected


def test_watched_store_accepts_only_a_plain_16_bit_str():
    text = (" 80005fa:\t6813      \tldr\tr3, [r2, #0]\n 80005fc:\t3301      \tadds\tr3, #1\n"
            " 80005fe:\t6013      \tstr\tr3, [r2, #0]\n 8000600:\tb672      \tcpsid\ti\n"
            " 8000602:\tf8c2 3004 \tstr.w\tr3, [r2, #4]\n")
    regs = [0] * 16
    regs[2] = 0x2000003C
    assert qemu_gdb.watched_store(text, 0x80005FE, regs, 0x2000003C) == 3
    with pytest.raises(qemu_gdb.QemuUnavailable, match="16-bit"):
        qemu_gdb.watched_store(text, 0x8000602, regs, 0x2000003C)
    with pytest.raises(qemu_gdb.QemuUnavailable, match="not 0x20000040"):
        qemu_gdb.watched_store(text, 0x80005FE, regs, 0x20000040)
    with pytest.raises(qemu_gdb.QemuUnavailable, match="no instruction"):
        qemu_gdb.watched_store(text, 0x8000700, regs, 0x2000003C)


def test_unknown_link_is_refused_naming_the_flag():
    with pytest.raises(InputError, match="--qemu-link"):
        qemu_gdb.check_link("dma")




@needs_qemu
def test_ring_layout_matches_the_image():
    """The probe's offsets against the header's declaration order and the symbol's size in the built image."""
    from mrseat_hil.qemu import image_path

    layout = qemu_gdb.mailbox_layout(image_path())
    offsets = layout.offsets
    assert offsets["rx_head"] + 4 == offsets["rx_tail"] and offsets["tx_tail"] == offsets["rx_head"] + 12
    assert offsets["tx"] == offsets["rx"] + layout.rx_size
    assert layout.ring_address % 4 == 0 and layout.counter_address % 4 == 0


@needs_qemu
def test_no_code_of_the_image_runs_from_ram():
    """GuestRam writes the guest's RAM behind QEMU's back, which is sound only where no translated code comes from
    it (nothing would invalidate it): every CODE section of the image is in flash, none in SRAM or CCM."""
    import subprocess

    from mrseat_hil.qemu import image_path

    out = subprocess.run(["arm-none-eabi-objdump", "-h", str(image_path())], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    code = [(line.split()[1], int(line.split()[3], 16)) for line, flags in zip(out, out[1:], strict=False)
            if line.split()[:1] and line.split()[0].isdigit() and "CODE" in flags]
    assert code and all(0x08000000 <= vma < 0x08100000 for _, vma in code), code  # the F405's 1 MB of flash


# ---- the image under QEMU ---------------------------------------------------------------------------------------

@needs_qemu
@pytest.mark.parametrize("direct_ram", [True, False], ids=["ram-direct", "ram-through-gdbstub"])
def test_gdb_link_reproduces_the_host_c_tick_for_tick(direct_ram, pil_drop, settings, tmp_path, skip_without_guest_ram):
    """Both ways of reaching the rings: straight in QEMU's memory (the default, a continue and its stop the only
    packets of a usual round) and through the gdbstub's `M` and `m` (where the first is not allowed)."""
    from mrseat.analysis.firmware import run_loop
    from mrseat.control.impl import make_controller
    from mrseat_hil.link import PlantLink

    fw, params, lut, tick_s = pil_drop
    host = run_loop(fw, make_controller("c", params, lut), settings, tick_s, 0.03)
    node, bus = qemu_gdb.start_qemu(params, lut, tmp_path, 10.0, "gdb", direct_ram=direct_ram)
    try:
        skip_without_guest_ram(bus)
        link = PlantLink(bus, tick_s, 1.0, None)
        image = run_loop(fw, link, settings, tick_s, 0.03)
        stats = qemu_gdb.link_record(node, bus)
    finally:
        node.stop()
        bus.shutdown()
    assert len(image.tick_t_s) == len(host.tick_t_s) > 200
    for key in host.ticks:
        np.testing.assert_array_equal(image.ticks[key], host.ticks[key], err_msg=key)
    assert link.stats.frames_lost == 0 and link.stats.frames_late == 0
    ticks = len(image.tick_t_s)
    assert stats["link"] == "gdb" and stats["stops"] >= ticks and stats["interrupts"] == 1  # the attach's ^C only
    assert stats["ring_bytes"] >= 22 * 2 * ticks  # SENSORS and SYNC lines every tick
    assert stats["out_bytes"] >= 22 * ticks  # a COMMAND line every tick, taken from the transmit ring
    if direct_ram:
        assert stats["guest_ram"].startswith("/proc/") and stats["ram_writes"] >= 2 * (ticks - 2)
        assert stats["packets"] < 2 * ticks  # the continue, and the registers every CHECK_EVERY rounds
    else:
        assert stats["guest_ram"].startswith("through the gdbstub") and stats["ram_writes"] == 0
        assert stats["packets"] >= 5 * ticks


@needs_qemu
def test_the_guest_ram_found_is_the_images_both_ways(pil_drop, tmp_path, skip_without_guest_ram):
    """What is written straight into QEMU's memory the gdbstub reads back at the same guest address, and what the
    gdbstub writes is read there straight: the whole ring (receive and transmit halves) and the counter."""
    import os

    _, params, lut, _ = pil_drop
    node, bus = qemu_gdb.start_qemu(params, lut, tmp_path, 10.0, "gdb")
    try:
        ram, layout, gdb = bus.ram, bus.layout, bus.gdb
        skip_without_guest_ram(bus)
        assert ram is not None, bus.ram_why
        for address, n in ((layout.address("rx") + layout.rx_size - 16, 16), (layout.address("tx"), 32),
                           (layout.address("tx") + layout.tx_size - 8, 8)):
            gdb.send([f"m{address:x},{n:x}"])
            before = qemu_gdb.memory(gdb.expect("a read"), n)
            assert ram.read(address, n) == before
            mine = os.urandom(n)
            ram.write(address, mine)
            gdb.send([f"m{address:x},{n:x}"])
            assert qemu_gdb.memory(gdb.expect("a read"), n) == mine
            theirs = os.urandom(n)
            gdb.send([f"M{address:x},{n:x}:{theirs.hex()}"])
            assert gdb.expect("a write") == "OK"
            assert ram.read(address, n) == theirs
            ram.write(address, before)
        gdb.send([f"m{layout.counter_address:x},4"])
        assert ram.read(layout.counter_address, 4) == qemu_gdb.memory(gdb.expect("a read"), 4)
    finally:
        node.stop()
        bus.shutdown()


def test_guest_ram_not_reachable_says_why_and_touches_nothing():
    """No such process: no /proc/PID/mem, so (None, the reason) before any packet is sent (gdb is not used)."""
    ram, why = qemu_gdb.GuestRam.find(2 ** 31 - 1, None, 0x20000000, 0x20000000, 0x20000400)
    assert ram is None and "/proc/2147483647/mem" in why


def _spec(text: str, tmp_path, name: str):
    from mrseat_hil.campaign import load_campaign

    path = tmp_path / f"{name}.toml"
    path.write_text('[campaign]\nname = "one"\ndescription = "one"\nscenario = "drop-tower"\n' + text)
    return load_campaign(path).runs[0]


@needs_qemu
@pytest.mark.parametrize("fault", [
    "",  # a whole drop, impact to settled
    'fault = { kind = "lost-frames", message = "SENSORS", start = "10 ms", duration = "20 ms" }\n',
    'fault = { kind = "corrupt-crc", message = "SYNC", start = "5 ms", duration = "3 ms" }\n',
], ids=["whole-drop", "lost-sensors-burst", "corrupt-sync"])
def test_campaign_run_over_gdb_equals_impl_c(fault, tmp_path):
    """A campaign run with --impl qemu over the gdb link has the records and ticks of --impl c: a whole drop, a
    burst of lost SENSORS (stale ticks, then FAULT) and corrupt SYNCs (no step: the plant holds its command)."""
    from mrseat_hil.campaign import run_traced

    spec = _spec('[[runs]]\nname = "r"\npayload_mass = "240 lb"\ndrop_height = "60 in"\ncontroller = "ttc"\n'
                 + fault, tmp_path, "r")
    rec_c, trace_c = run_traced(spec, "c", "virtual", None, write_files=False)
    rec_q, trace_q = run_traced(spec, "qemu", "virtual", tmp_path / "q", write_files=False, qemu_link="gdb")
    assert rec_q["ticks"] == rec_c["ticks"] > 400
    for key in trace_c.ticks:
        np.testing.assert_array_equal(trace_q.ticks[key], trace_c.ticks[key], err_msg=key)
    for key in ("stroke_m", "peak_stroking_load_N", "final_mode", "fault_codes", "frames_lost", "commands_held",
                "end_stop_impact"):
        assert rec_q[key] == rec_c[key], key
    assert rec_q["qemu_link"]["link"] == "gdb" and rec_q["qemu_link"]["qemu_cpu_s"] > 0
    if fault:
        assert rec_q["fault_codes"] != 0 or rec_q["commands_held"] > 0  # the fault did something


@needs_qemu
def test_a_round_that_overruns_its_time_is_interrupted_and_the_run_goes_on(pil_drop, settings, tmp_path):
    """With no time for a round (stop timeout 0) the VM is stopped by ^C wherever it is: the tick's COMMAND may
    be lost or late, as on a slow bus, but the link goes on from there (the rings read again, the watched store
    learnt again) and the image keeps answering."""
    from mrseat.analysis.firmware import run_loop
    from mrseat_hil.link import PlantLink

    fw, params, lut, tick_s = pil_drop
    node, bus = qemu_gdb.start_qemu(params, lut, tmp_path, 10.0, "gdb", stop_timeout_s=0.0)
    try:
        link = PlantLink(bus, tick_s, 1.0, None)
        image = run_loop(fw, link, settings, tick_s, 0.005)
        stats = qemu_gdb.link_record(node, bus)
    finally:
        node.stop()
        bus.shutdown()
    ticks = len(image.tick_t_s)
    assert ticks > 900  # the whole run, to 5 ms after the impact
    assert stats["interrupts"] > 10  # the attach's, and rounds cut short
    assert link.stats.frames_received > 0.9 * ticks  # the image still answers, in time or late
    # how many rounds the ^C cuts short is the machine's timing (20-55 % of the ticks held on this one): only
    # that commands still arrive in their tick is asserted, not how often
    assert link.stats.commands_held < ticks


def test_guest_ram_touches_nothing_outside_what_was_found(tmp_path):
    """A read or write past [lo, hi) of the guest (a caller's slip) is a GdbLinkError, never a write into QEMU's
    own memory; inside, the bytes go to guest address + delta (here a file stands for QEMU's memory)."""
    import os

    backing = tmp_path / "mem"
    backing.write_bytes(bytes(256))
    fd = os.open(backing, os.O_RDWR)
    ram = qemu_gdb.GuestRam(fd, delta=-0x20000000 + 64, path=str(backing), lo=0x20000000, hi=0x20000080)
    try:
        ram.write(0x20000010, b"\x01\x02")
        assert ram.read(0x2000000F, 4) == b"\x00\x01\x02\x00" and backing.read_bytes()[64 + 16:64 + 18] == b"\x01\x02"
        ram.read(0x2000007C, 4)  # the last word inside
        for address, n in ((0x1FFFFFFF, 1), (0x2000007D, 4), (0x20000080, 1)):
            with pytest.raises(qemu_gdb.GdbLinkError, match="outside"):
                ram.read(address, n)
            with pytest.raises(qemu_gdb.GdbLinkError, match="outside"):
                ram.write(address, bytes(n))
        assert backing.read_bytes()[:64] == bytes(64) and backing.read_bytes()[64 + 128:] == bytes(64)
    finally:
        ram.close()
