"""ctypes binding of the firmware's CAN side, firmware/port/common/mrs_node.c, in build/host/libmrseat.so.

CNode takes received frames and answers each step with the frames the firmware sends (COMMAND, then STATUS
when due), exactly as every port does; mrseat.control.node is its Python mirror. The node (mrs_node_t: the
core state, the decoded inputs, counters and schedule) is an opaque, 8-byte aligned buffer of
mrs_node_size() bytes. Parameters, lookup table and library are handled as by cimpl.CController, whose
loader also checks mrs_frame_t and mrs_node_stats_t against the compiled layout.
"""
from __future__ import annotations

import ctypes
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .cimpl import NODE_STATS, MrsFrame, MrsNodeStats, configured, load_library

MAX_OUT = 2  # MRS_NODE_MAX_OUT: STATUS and COMMAND
FRAME_DATA = 8


class CNode:
    """receive(frame_id, data) -> True when a step is due (a valid SYNC); step() -> [(frame_id, data)].

    params_values: parameter name (either case) -> value, over the generated defaults; None = the
    defaults (written as they are: an out-of-range value makes the core start in FAULT). lut: a Lut (or
    MrsLut); None = the generated MRS_LUT. params_crc: the CRC the set is stored with; None = mrs_params_crc
    of it. library: path of a libmrseat.so; None = cimpl.library_path().
    """

    def __init__(self, params_values: Mapping[str, Any] | None = None, lut: Any = None, *,
                 params_crc: int | None = None, library: str | Path | None = None):
        self._lib = lib = load_library(library)
        self.params, self.lut, self._lut_ptr, self.params_crc = configured(lib, params_values, lut, params_crc)
        size = int(lib.mrs_node_size())
        self._node = (ctypes.c_uint64 * ((size + 7) // 8))()  # 8-byte aligned: the core state holds a pointer
        self._frame = MrsFrame()
        self._frame_p = ctypes.pointer(self._frame)
        self._out = (MrsFrame * MAX_OUT)()
        self.reset()

    def reset(self) -> None:
        """mrs_node_init again: a fresh node (core, inputs, counters) with the same parameters and table."""
        self._lib.mrs_node_init(self._node, ctypes.byref(self.params), self.params_crc, self._lut_ptr)

    def receive(self, frame_id: int, data: bytes) -> bool:
        """One received frame (standard id; flags in the upper bits, as in struct can_frame, make it invalid).
        data: the payload; its length is the frame's len (only 8 is valid; the first 8 bytes are copied)."""
        frame_id = int(frame_id)
        if not 0 <= frame_id <= 0xFFFFFFFF:
            raise ValueError(f"frame id {frame_id:#x} does not fit 32 bits")
        payload = bytes(data)
        f = self._frame
        f.id = frame_id
        f.len = min(len(payload), 0xFF)
        ctypes.memset(f.data, 0, FRAME_DATA)
        ctypes.memmove(f.data, payload, min(len(payload), FRAME_DATA))
        return bool(self._lib.mrs_node_receive(self._node, self._frame_p))

    def step(self, max_out: int = MAX_OUT) -> list[tuple[int, bytes]]:
        """One control step: the frames mrs_node_step wrote (COMMAND, then STATUS when due), as
        (frame_id, data of length len). max_out < 2 keeps a due STATUS for a later step (0: no frame)."""
        if max_out < 0:
            raise ValueError("max_out must be >= 0")
        count = int(self._lib.mrs_node_step(self._node, self._out, min(int(max_out), MAX_OUT)))
        return [(int(f.id), bytes(f.data[: f.len])) for f in self._out[:count]]

    def flag_faults(self, bits: int) -> None:
        """mrs_flag_faults(&node->core, bits): the port's STORE / RESET bits after init. core is the first member
        of mrs_node_t, so the node's address is the core's (C99 6.7.2.1: no padding before the first member)."""
        self._lib.mrs_flag_faults(self._node, int(bits) & 0xFFFF)

    def stats(self) -> dict[str, int]:
        """mrs_node_stats: rx_frames, rx_crc_errors, rx_bad_length, rx_ignored, rx_lost (by the 4-bit counters),
        steps, tx_command, tx_status, sensors_missed and aux_missed (steps without a fresh SENSORS / SENSORS_AUX
        since the first one: the exact loss)."""
        stats = MrsNodeStats()
        self._lib.mrs_node_stats(self._node, ctypes.byref(stats))
        return {name: int(getattr(stats, name)) for name in NODE_STATS}

    def node_bytes(self) -> bytes:
        """The raw mrs_node_t (for debugging and bit-repeatability checks)."""
        return bytes(self._node)[: int(self._lib.mrs_node_size())]
