"""The gdb link's lean tick (PlantLink._step_lean, GdbMailboxBus.exchange and its steady round), the deferred
BLF log and the pieces they rest on, each against the general path it shortcuts: the same bytes to the gdbstub,
the same ticks, the same counts, the same log file; the guest's RAM written straight against the gdbstub's `M`
packets; plus campaign.Progress writing to the stderr of the moment
and run_loop's command view of a link's answer (issue 17, part 1; docs/QEMU_LINK.md)."""
from __future__ import annotations

import copy
import io
import math
import sys

import can
import numpy as np
import pytest
from hypothesis import example, given, strategies as st

from mrseat import canmsg
from mrseat.analysis.firmware import plant_view, run_loop
from mrseat.canmsg import CommandView
from mrseat_hil import qemu_gdb
from mrseat_hil.faults import Fault, Wire, window_of
from mrseat_hil.gdb_replay import Recorder, Replayer
from mrseat_hil.link import PlantLink
from mrseat_hil.qemu import qemu_available

ok, reason = qemu_available()
needs_qemu = pytest.mark.skipif(not ok, reason=reason)


# ---- pieces without QEMU ----------------------------------------------------------------------------------------

@given(st.binary(max_size=700))
def test_checksum_is_the_byte_sum_mod_256(data):
    assert qemu_gdb.checksum(data) == sum(data) & 0xFF


def test_checksum_at_the_edge_of_adler_32s_exact_range():
    for n in (255, 256, 257, 600):
        data = b"\xff" * n
        assert qemu_gdb.checksum(data) == sum(data) & 0xFF
        assert qemu_gdb.frame(data) == b"$" + data + b"#%02x" % (sum(data) & 0xFF)


def _client_with(buffer: bytes) -> qemu_gdb.GdbRemote:
    """A client with every reply in its buffer already (its socket is never read)."""
    client = qemu_gdb.GdbRemote.__new__(qemu_gdb.GdbRemote)
    client.timeout_s, client.stats, client._buffer, client.sock = 0.0, qemu_gdb.GdbStats(), buffer, None  # noqa: SLF001
    client._recv_timeout_s, client._can_fill = -1.0, True  # noqa: SLF001
    return client


@given(payloads=st.lists(st.one_of(st.text("0123456789abcdef", min_size=2, max_size=48).filter(lambda t: len(t) % 2 == 0),
                                   st.text("0123456789abcdefABCDEF", max_size=16), st.just("E14"),
                                   st.text("0123456789abcdef$# Tg", max_size=12)), min_size=1, max_size=2),
       bad_check=st.booleans(), cut=st.integers(0, 4))
@example(payloads=[" "], bad_check=False, cut=0)  # bytes.fromhex reads ' ' as no bytes: memory() must refuse it
@example(payloads=["12 34"], bad_check=False, cut=0)
def test_hex_replies_decode_what_fixed_then_memory_decode(payloads, bad_check, cut):
    """hex_replies() gives, and consumes, what fixed() and then memory() give for `m` replies, or nothing: then
    fixed() and memory() read (or refuse) them as before."""
    wire = b"".join(b"+" + qemu_gdb.frame(p) for p in payloads)
    if bad_check:
        wire = wire[:-1] + (b"0" if wire[-1:] != b"0" else b"1")
    wire = wire[:len(wire) - cut]
    lengths = tuple(len(p) for p in payloads)
    quick = _client_with(wire)
    got = quick.hex_replies(lengths)
    general = _client_with(wire)
    texts = general.fixed(lengths)
    if got is not None:
        assert texts is not None
        assert got == [qemu_gdb.memory(t, len(t) // 2) for t in texts]
        assert (quick._buffer, quick.stats.replies) == (general._buffer, general.stats.replies)  # noqa: SLF001
    else:
        assert quick._buffer == wire and quick.stats.replies == 0  # noqa: SLF001
        if texts is not None:  # fixed() takes them, but one is not memory: memory() refuses it
            with pytest.raises(qemu_gdb.GdbLinkError):
                for t in texts:
                    qemu_gdb.memory(t, len(t) // 2)


def _slcan_parser():
    from collections import deque

    from mrseat_hil.slcan_tcp import SlcanTcpBus

    bus = SlcanTcpBus.__new__(SlcanTcpBus)
    bus._buffer, bus._frames, bus._replies, bus.bad_lines = b"", deque(), deque(), 0  # noqa: SLF001
    bus.channel_info = "slcan over tcp 127.0.0.1:1"
    return bus


LINE = st.one_of(
    st.builds(lambda i, d: b"t%03X8%s" % (i, d.hex().upper().encode()), st.integers(0, 0xFFF), st.binary(min_size=8, max_size=8)),
    st.builds(lambda i, d: b"t%03x8%s" % (i, d.hex().encode()), st.integers(0, 0xFFF), st.binary(min_size=8, max_size=8)),
    st.builds(lambda mid, tail: b"t" + mid + b"8" + tail, st.binary(min_size=3, max_size=3),
              st.binary(min_size=16, max_size=16)),
    st.builds(lambda mid, tail: b"t" + mid + b"8" + tail, st.text("0123456789abcdefABCDEF +-_xg", min_size=3,
                                                                      max_size=3).map(str.encode),
              st.text("0123456789abcdefABCDEF +-_xg", min_size=16, max_size=16).map(str.encode)),
    st.binary(max_size=24))


@given(lines=st.lists(LINE, max_size=4))
@example(lines=[b"t 128" + b"00" * 8, b"t1_28" + b"00" * 8, b"t+128" + b"00" * 8, b"t1238" + b"00 " * 5 + b"0"])
def test_slcan_parse_of_a_usual_frame_is_the_general_parse(lines):
    """_parse's quick form for 'tIII8' and 16 hex digits gives the frames (and bad lines, replies) of the general
    parse, field for field (the receive time apart)."""
    quick, general = _slcan_parser(), _slcan_parser()
    for line in lines:
        quick._parse(line)  # noqa: SLF001
        general._parse_general(line)  # noqa: SLF001

    def fields(bus):
        return [(m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.dlc, bytes(m.data), m.channel, m.is_rx,
                 m.is_error_frame, m.is_fd) for m in bus._frames], list(bus._replies), bus.bad_lines  # noqa: SLF001

    assert fields(quick) == fields(general)


@pytest.mark.parametrize("line", [b"t8008" + b"00" * 8, b"T200000001" + b"00", b"t1231" + b"00" + b"x",
                                  b"t1231" + b"00" + b"12345", b"t1231" + b"00" + b"12 4", b"r1232" + b"zz",
                                  b"t 128" + b"00" * 8, b"t1_28" + b"00" * 8, b"t+1a8" + b"00" * 8,
                                  b"t1238" + b"00 " * 5 + b"0", b"T 0000001" + b"1" + b"00", b"t1232 0ff"])
def test_slcan_line_with_what_is_not_a_hex_digit_is_a_bad_line(line):
    """int(x, 16) and bytes.fromhex take spaces, signs and '_': a damaged line would read as a frame. Both parses
    count it as a bad line instead."""
    for parse in ("_parse", "_parse_general"):
        bus = _slcan_parser()
        getattr(bus, parse)(line)
        assert (list(bus._frames), bus.bad_lines) == ([], 1), parse  # noqa: SLF001


def test_slcan_line_with_a_timestamp_or_the_largest_identifiers_is_a_frame():
    """Lawicel's optional 4-hex-digit timestamp (Z1) after the data is read, and 0x7FF / 0x1FFFFFFF are
    identifiers; one past them, or any other trailing characters, are bad lines (the test above)."""
    for line, frame_id, extended, data in ((b"t7FF8" + b"01" * 8, 0x7FF, False, b"\x01" * 8),
                                           (b"t1231AB" + b"1f2e", 0x123, False, b"\xab"),
                                           (b"T1FFFFFFF0", 0x1FFFFFFF, True, b""), (b"r0000", 0, False, b"")):
        for parse in ("_parse", "_parse_general"):
            bus = _slcan_parser()
            getattr(bus, parse)(line)
            assert bus.bad_lines == 0 and len(bus._frames) == 1, (line, parse)  # noqa: SLF001
            msg = bus._frames[0]  # noqa: SLF001
            assert (msg.arbitration_id, msg.is_extended_id, bytes(msg.data)) == (frame_id, extended, data), line


def test_memory_reply_with_what_is_not_a_hex_digit_is_refused():
    for reply, n in ((" ", 0), ("12 34", 2), ("+1", 1), ("1_2", 1)):
        with pytest.raises(qemu_gdb.GdbLinkError):
            qemu_gdb.memory(reply, n)
    with pytest.raises(qemu_gdb.GdbLinkError):
        qemu_gdb.words("0000 000", 1)


@pytest.mark.parametrize("check", [b"zz", b" a", b"+a", b"_a"])
def test_reply_with_a_checksum_that_is_not_two_hex_digits_is_refused(check):
    """A damaged checksum is a GdbLinkError naming it, not a ValueError out of int(); the quick path leaves it."""
    client = _client_with(b"+$9a#" + check)
    assert client.hex_replies((2,)) is None and client.fixed((2,)) is None
    with pytest.raises(qemu_gdb.GdbLinkError, match="bad checksum"):
        client.reply()


class _ExchangeBus(can.BusABC):
    """A bus with `exchange` whose lean tick is refused: the general path's send/recv are used instead."""

    def __init__(self):
        super().__init__(channel="none")
        self.sent: list[can.Message] = []

    def exchange(self, lines):
        raise AssertionError("the lean tick was taken")

    def send(self, msg, timeout=None):
        self.sent.append(msg)

    def _recv_internal(self, timeout):
        return None, False


def _one_tick(link):
    from mrseat.control import core

    link.step(core.Inputs(100.0, 0.01, 0.0, 0.5, 0.0, 0.0, core.FRESH_SENSORS, 0, bus_voltage_V=28.0))


def test_the_lean_tick_only_without_a_wire_fault_and_without_an_immediate_log(tmp_path):
    fault = Fault(kind="lost-frames", start_s=1.0, duration_s=0.01)  # not active yet: the wire still has a fault
    for link in (PlantLink(_ExchangeBus(), 5e-4, 0.0, None, Wire(fault, window_of(fault, 0, 5e-4))),
                 PlantLink(_ExchangeBus(), 5e-4, 0.0, None, log=can.Printer(str(tmp_path / "log.txt"))),
                 PlantLink(_ExchangeBus(), 5e-4, 0.0, None, lean=False),
                 PlantLink(_ExchangeBus(), 5e-4, 0.0, lambda: None)):  # an in-process node's pump
        _one_tick(link)  # the general path: no AssertionError
        assert [m.arbitration_id for m in link.bus.sent] == [canmsg.SENSORS, canmsg.SYNC]
        link.bus.shutdown()
    for link in (PlantLink(_ExchangeBus(), 5e-4, 0.0, None),
                 PlantLink(_ExchangeBus(), 5e-4, 0.0, None, log=can.Printer(str(tmp_path / "log2.txt")),
                           defer_log=True)):
        with pytest.raises(AssertionError, match="lean tick"):
            _one_tick(link)
        link.bus.shutdown()


def _in_process_drop(pil_drop, settings, log, defer):
    from mrseat_hil.bus import open_bus
    from mrseat_hil.nodes import InProcessNode, make_node

    fw, params, lut, tick_s = pil_drop
    url = "virtual:mrseat-lean-log"
    plant = open_bus(url, role="plant")
    node = InProcessNode(make_node("c", params, lut), open_bus(url, role="firmware"), wait_s=0.0)
    try:
        link = PlantLink(plant, tick_s, 0.5, node.service, log=log, defer_log=defer)
        trace = run_loop(fw, link, settings, tick_s, 0.01)
        link.flush_log()
    finally:
        node.close()
        plant.shutdown()
        log.stop()
    return trace


def test_a_deferred_log_is_the_same_file(pil_drop, settings, tmp_path):
    """The BLF written at the end of the run (defer_log, as the campaign writes it) is, byte for byte, the one
    written frame by frame during the run."""
    now = _in_process_drop(pil_drop, settings, can.BLFWriter(str(tmp_path / "now.blf")), False)
    later = _in_process_drop(pil_drop, settings, can.BLFWriter(str(tmp_path / "later.blf")), True)
    assert len(now.tick_t_s) == len(later.tick_t_s) > 100
    data = (tmp_path / "now.blf").read_bytes()
    assert data == (tmp_path / "later.blf").read_bytes()
    assert len(list(can.BLFReader(str(tmp_path / "now.blf")))) > 3 * len(now.tick_t_s)


def test_progress_writes_to_the_stderr_of_the_moment(monkeypatch):
    """pytest's capture swaps sys.stderr and closes the old one: a bar writes to the one there is when it writes."""
    from mrseat_hil.campaign import Progress

    first = io.StringIO()
    monkeypatch.setattr(sys, "stderr", first)
    bar = Progress(2)
    first.close()
    second = io.StringIO()
    monkeypatch.setattr(sys, "stderr", second)
    bar.update("one")
    assert "1/2" in second.getvalue() and "one" in second.getvalue()
    given_stream = io.StringIO()
    Progress(1, given_stream).update("two")  # a stream given is kept
    assert "1/1" in given_stream.getvalue()


COMMAND_AND_STATUS = [("COMMAND", "duty"), ("COMMAND", "current_cmd_A"), ("COMMAND", "yield_cmd_N"),
                      ("STATUS", "v0_est_m_s"), ("STATUS", "mass_est_kg")]


@pytest.mark.parametrize("message, name", COMMAND_AND_STATUS)
def test_command_view_of_a_decoded_command_is_itself_only_in_the_firmwares_range(message, name):
    """run_loop's plant_view quantises a step's outputs as COMMAND and STATUS carry them; a link's answer (a dict
    decoded off the wire) is passed through as it is. Quantising a decoded value again is the identity for every raw
    value the firmware can send (its encode clamps to the DBC range), not over the field's whole raw range: so
    the link's answer is not quantised again, and the pass-through is not a shortcut that could change a tick."""
    sig = canmsg.message_set()[message].signals[name]
    lo, hi = sig._finite_range  # noqa: SLF001
    sendable = range(max(lo, sig.fw_raw(sig.minimum)), min(hi, sig.fw_raw(sig.maximum)) + 1)
    for raw in sendable:
        value = sig.value_of(raw)
        assert sig.wire(value) == value, raw
    outside = [raw for raw in (lo, hi) if raw not in sendable]
    for raw in outside:  # a raw value the firmware never sends: quantised again, it would move
        assert sig.wire(sig.value_of(raw)) != sig.value_of(raw)
    answer = {"duty": 0.5, "current_cmd_A": 1.0, "yield_cmd_N": 2000.0, "mode": 2, "faults": 0, "v0_est_m_s": 6.0,
              "v0_source": 2, "mass_est_kg": 150.0}
    assert plant_view(answer, view=CommandView()) is answer


# ---- the image under QEMU: the lean tick against the general one, byte for byte -------------------------------



@needs_qemu
def test_the_lean_tick_writes_what_the_general_tick_writes(pil_drop, settings, tmp_path):
    """A drop over the gdb link on the general path (PlantLink and GdbMailboxBus with lean=False), its gdbstub
    traffic recorded; the same drop on the lean path against the recording: every write to the gdbstub the same bytes, every tick, every count of
    the link and of the gdbstub the same, and the lean tick taken at every tick."""
    fw, params, lut, tick_s = pil_drop
    node, bus = qemu_gdb.start_qemu(params, lut, tmp_path, 10.0, "gdb")
    try:
        start = copy.deepcopy((bus.mailbox, bus.slcan._buffer, bus.gdb._buffer))  # noqa: SLF001
        recorder = Recorder(bus.gdb.sock)
        bus.gdb.sock = recorder
        stats0 = copy.copy(bus.gdb.stats)
        general = PlantLink(bus, tick_s, 1.0, None, lean=False)
        bus.lean = False  # and _deliver's general loop for every round
        recorded = run_loop(fw, general, settings, tick_s, 0.03)
        general_gdb = bus.gdb.stats.as_dict()
    finally:
        bus.gdb.sock = recorder.sock
        node.stop()
        bus.shutdown()
    gdb = copy.copy(bus.gdb)
    gdb.stats = stats0
    gdb.sock = Replayer(recorder.batches)
    mailbox, slcan_buffer, gdb._buffer = copy.deepcopy(start)  # noqa: SLF001
    replay = copy.copy(bus)
    replay.gdb, replay.mailbox, replay._pending, replay.lean = gdb, mailbox, bytearray(), True  # noqa: SLF001
    replay.ram = None  # no QEMU to reach: the lean round's RAM through the gdbstub, as the recording has it
    replay._made_once()  # noqa: SLF001
    replay.slcan = copy.copy(bus.slcan)
    replay.slcan._buffer, replay.slcan._frames = slcan_buffer, type(bus.slcan._frames)()  # noqa: SLF001
    lean = PlantLink(replay, tick_s, 1.0, None)
    taken = []
    step_lean = lean._step_lean  # noqa: SLF001
    lean._step_lean = lambda inputs: (taken.append(1), step_lean(inputs))[1]  # noqa: SLF001
    trace = run_loop(fw, lean, settings, tick_s, 0.03)
    assert gdb.sock.i == len(recorder.batches)  # every write made, none more
    assert len(trace.tick_t_s) == len(recorded.tick_t_s) == len(taken) > 200
    for key in recorded.ticks:
        np.testing.assert_array_equal(trace.ticks[key], recorded.ticks[key], err_msg=key)
    assert {k: v for k, v in lean.stats.as_dict().items() if k != "wall_s"} == \
        {k: v for k, v in general.stats.as_dict().items() if k != "wall_s"}
    lean_gdb = gdb.stats.as_dict()
    assert {k: v for k, v in lean_gdb.items() if k != "stop_wait_s"} == \
        {k: v for k, v in general_gdb.items() if k != "stop_wait_s"}
    assert (lean.tick, lean.steps_asked, lean.tx_counter, lean.command, lean.status) == \
        (general.tick, general.steps_asked, general.tx_counter, general.command, general.status)
    assert not math.isnan(trace.ticks["duty"][-1])


def _m_writes(batches):
    """(address, bytes) of every `M` packet written to the gdbstub, in order, and the `c` packets' text."""
    import re

    writes, continues = [], []
    for sent, _ in batches:
        for body in re.findall(rb"\$([^#$]*)#[0-9a-f]{2}", sent):
            if body[:1] == b"M":
                head, data = body[1:].split(b":", 1)
                address, length = (int(x, 16) for x in head.split(b","))
                assert len(data) == 2 * length
                writes.append((address, bytes.fromhex(data.decode())))
            elif body[:1] == b"c":
                continues.append(body)
    return writes, continues


@needs_qemu
def test_the_ram_written_straight_is_what_the_gdbstub_packets_write(pil_drop, settings, tmp_path, skip_without_guest_ram):
    """The same drop twice: its rings through the gdbstub (direct_ram=False), then straight in QEMU's memory.
    Every write straight into the guest's RAM is, in order, an `M` packet of the first drop (same address, same
    bytes), the continues are the same, and the ticks are the same: only the way to the memory differs."""
    from mrseat_hil.gdb_replay import RamRecorder

    fw, params, lut, tick_s = pil_drop
    runs = {}
    for direct in (False, True):
        node, bus = qemu_gdb.start_qemu(params, lut, tmp_path / str(direct), 10.0, "gdb", direct_ram=direct)
        try:
            skip_without_guest_ram(bus)
            assert (bus.ram is not None) == direct, bus.ram_why
            recorder = Recorder(bus.gdb.sock)
            bus.gdb.sock = recorder
            if direct:
                bus.ram = RamRecorder(bus.ram)
            trace = run_loop(fw, PlantLink(bus, tick_s, 1.0, None), settings, tick_s, 0.03)
            ram_ops = bus.ram.ops if direct else []
        finally:
            bus.gdb.sock = recorder.sock
            node.stop()
            bus.shutdown()
        runs[direct] = (trace, recorder.batches, ram_ops)
    (packets_trace, packets, _), (ram_trace, ram_batches, ops) = runs[False], runs[True]
    packet_writes, packet_continues = _m_writes(packets)
    straight_writes = [(address, data) for kind, address, data in ops if kind == "w"]
    assert len(ram_trace.tick_t_s) == len(packets_trace.tick_t_s) > 200
    assert len(straight_writes) == len(packet_writes) >= 2 * len(ram_trace.tick_t_s)
    # mrs_loop_count: each run's own count since boot (the attach comes when it comes), then one more a round
    counter = bus.layout.counter_address

    def counts(writes):
        return [int.from_bytes(data, "little") for address, data in writes if address == counter]

    for run in (packet_writes, straight_writes):
        seen = counts(run)
        assert seen == list(range(seen[0], seen[0] + len(seen)))
    assert len(counts(straight_writes)) == len(counts(packet_writes))
    assert [w for w in straight_writes if w[0] != counter] == [w for w in packet_writes if w[0] != counter]
    ram_packet_writes, ram_continues = _m_writes(ram_batches)
    assert ram_packet_writes == [] and ram_continues == packet_continues
    assert sum(kind == "r" for kind, _, _ in ops) > 0.9 * len(ram_trace.tick_t_s)
    for key in packets_trace.ticks:
        np.testing.assert_array_equal(ram_trace.ticks[key], packets_trace.ticks[key], err_msg=key)


def _spec(tmp_path):
    from mrseat_hil.campaign import load_campaign

    path = tmp_path / "one.toml"
    path.write_text('[campaign]\nname = "one"\ndescription = "one"\nscenario = "drop-tower"\n[[runs]]\nname = "r"\n'
                    'payload_mass = "240 lb"\ndrop_height = "60 in"\ncontroller = "ttc"\nmax_after_impact = "20 ms"\n')
    return load_campaign(path).runs[0]


@needs_qemu
def test_the_campaigns_log_over_the_lean_tick_is_impl_cs_log(tmp_path):
    """A campaign run with --impl qemu (the lean tick, the log deferred) writes the can.blf of --impl c (the
    general path, an in-process node), byte for byte: the same frames, both ways, at the same ticks."""
    from mrseat_hil.campaign import run_traced

    spec = _spec(tmp_path)
    rec_c, _ = run_traced(spec, "c", "virtual", tmp_path / "c")
    rec_q, _ = run_traced(spec, "qemu", "virtual", tmp_path / "q", qemu_link="gdb")
    assert rec_q["ticks"] == rec_c["ticks"] > 400
    blf_c = (tmp_path / "c" / "r" / "can.blf").read_bytes()
    assert blf_c == (tmp_path / "q" / "r" / "can.blf").read_bytes()
    assert len(list(can.BLFReader(str(tmp_path / "q" / "r" / "can.blf")))) > 3 * rec_q["ticks"]


# ---- the lean tick's packer ------------------------------------------------------------------------------------

def _raw_values(name):
    """A strategy of raw-value dicts for message `name`: every signal over its whole raw range and past it, now
    and then a float, a bool or a signal left out (what codec.pack handles through cantools or as 0)."""
    codec = canmsg.message_set()[name]
    fields = {}
    for sig_name, _start, _mask, lo, hi, _sign in codec._layout:  # noqa: SLF001
        if sig_name in ("counter", "crc"):
            continue
        fields[sig_name] = st.one_of(st.integers(lo, hi), st.integers(lo - 3, hi + 3), st.just(lo), st.just(hi),
                                     st.floats(lo, hi, allow_nan=False), st.booleans())
    return st.fixed_dictionaries({}, optional=fields)


@pytest.mark.parametrize("name", ["SENSORS", "SENSORS_AUX", "VEHICLE", "SYNC", "COMMAND", "STATUS"])
@given(data=st.data(), count=st.integers(0, 40))
def test_the_lean_packer_is_codec_pack(name, data, count):
    from mrseat_hil.link import lean_packer

    codec = canmsg.message_set()[name]
    raw = data.draw(_raw_values(name))
    try:
        want = codec.pack(raw, count)
    except Exception as exc:  # cantools refuses it: so must the lean packer, the same way
        with pytest.raises(type(exc)):
            lean_packer(codec)(raw, count)
        return
    assert lean_packer(codec)(raw, count) == want
