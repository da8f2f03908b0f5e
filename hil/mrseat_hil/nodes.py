"""Controller nodes on the bus: the firmware's CAN side in three forms.

  python      the Python mirror (mrseat.control.node.Node) in this process
  c           the C node (firmware/port/common/mrs_node.c in libmrseat.so, through ctypes) in this process
  c-process   the host firmware executable build/host/mrseat-node (the same C) in its own process, on
              UDP loopback or SocketCAN
  qemu        the Cortex-M4 image build/stm32f405/mrseat.elf under qemu-system-arm, CAN as SLCAN on its
              USART1 (hil/mrseat_hil/qemu.py)

An in-process node is serviced by the plant link after each tick's frames (lockstep in one thread); the
process steps by itself on each SYNC.
"""
from __future__ import annotations

import json
import os
import select
import subprocess
import time
from pathlib import Path
from typing import Any

import can

from mrseat.control.cimpl import DEFAULT_BUILD_DIR, FIRMWARE_DIR, BuildError
from mrseat.control.lut import Lut
from mrseat.control.params import Params
from mrseat.link import store

from .bus import parse_bus_url, with_free_ports

IMPLS = ("python", "c", "c-process", "qemu")
NODE_NAME = "mrseat-node"


class InProcessNode:
    """A node object (Node or CNode: receive(id, data) -> bool, step() -> frames) serviced on a bus."""

    def __init__(self, node: Any, bus: can.BusABC, wait_s: float = 0.0):
        self.node = node
        self.bus = bus
        self.wait_s = wait_s  # 0 on the virtual bus (delivery is immediate); > 0 on sockets

    def service(self) -> None:
        """Take every frame waiting; step on SYNC and send the answer. Stops after a step, or when the
        bus is quiet for wait_s."""
        deadline = time.perf_counter() + self.wait_s
        while True:
            msg = self.bus.recv(timeout=max(0.0, deadline - time.perf_counter()))
            if msg is None:
                return
            if msg.is_error_frame or msg.is_remote_frame:
                continue
            if self._deliver(msg):
                return

    def _deliver(self, msg: can.Message) -> bool:
        """Hand one frame to the node; on SYNC it steps and its answer goes out (True)."""
        if not self.node.receive(msg.arbitration_id | (0x80000000 if msg.is_extended_id else 0), bytes(msg.data)):
            return False
        for frame_id, data in self.node.step():
            self.bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
        return True

    def stats(self) -> dict[str, int]:
        return self.node.stats()

    def close(self) -> None:
        self.bus.shutdown()


class ResettingNode(InProcessNode):
    """An in-process node that resets mid-run (the `controller-reset` fault): from the tick `first_tick` it is
    silent for `dead_ticks` ticks (what reaches it is lost, it sends nothing: the plant holds the last COMMAND,
    then coasts), then it starts again as a board does after a watchdog reset: a fresh node from its store
    (`restart()`: the store image of the run's set and table read back by the firmware's reader mirror, so the
    same parameters and table), with MRS_FAULT_RESET flagged after init. Ticks are counted by the SYNCs that
    reach it (one per tick, the last frame of the tick)."""

    def __init__(self, node: Any, bus: can.BusABC, wait_s: float, first_tick: int, dead_ticks: int, restart):
        super().__init__(node, bus, wait_s)
        self.first_tick = int(first_tick)
        self.end_tick = int(first_tick) + max(1, int(dead_ticks))
        self.restart = restart
        self.tick = 0  # the tick whose frames arrive now (SYNCs seen so far)
        self.restarted_at: int | None = None
        self.frames_lost_in_reset = 0

    def service(self) -> None:
        from mrseat.canmsg import SYNC
        from mrseat.control.core import FAULT_RESET

        deadline = time.perf_counter() + self.wait_s
        while True:
            msg = self.bus.recv(timeout=max(0.0, deadline - time.perf_counter()))
            if msg is None:
                return
            if msg.is_error_frame or msg.is_remote_frame:
                continue
            is_sync = msg.arbitration_id == SYNC and not msg.is_extended_id
            if self.first_tick <= self.tick < self.end_tick:
                self.frames_lost_in_reset += 1  # the controller is rebooting: nobody reads the bus
                if is_sync:
                    self.tick += 1
                    return
                continue
            if self.tick >= self.end_tick and self.restarted_at is None:
                self.node = self.restart()  # booted: mrs_init from the store, then the port's RESET bit
                self.node.flag_faults(FAULT_RESET)
                self.restarted_at = self.tick
            stepped = self._deliver(msg)
            if is_sync:
                self.tick += 1
            if stepped:
                return

    def stats(self) -> dict[str, Any]:
        return {**self.node.stats(), "reset_at_tick": self.first_tick, "restarted_at_tick": self.restarted_at,
                "frames_lost_in_reset": self.frames_lost_in_reset}


def restart_from_store(impl: str, params: Params, lut: Lut, config: Path | None = None):
    """A factory of fresh nodes as a board boots them: the run's set and table written as the store image and
    read back by the reader mirror (mrseat.link.store). A refusal runs the defaults and the generated table with
    FAULT_STORE flagged after init, as the board does (main.c); the caller flags RESET on top."""
    from mrseat.control.core import FAULT_STORE

    image = store.store_image(params, lut, config)

    def restart():
        loaded = store.load_store_image(image, config)
        node = make_node(impl, loaded.params, loaded.lut, config)
        if loaded.refused:
            node.flag_faults(FAULT_STORE)
        return node

    return restart


def make_node(impl: str, params: Params, lut: Lut, config: Path | None = None):
    """The node object of an in-process implementation."""
    if impl == "python":
        from mrseat.control.node import Node

        return Node(params, lut, config)
    if impl == "c":
        from mrseat.control.cnode import CNode

        return CNode({k.upper(): v for k, v in params.as_dict().items()}, lut)
    raise ValueError(f"impl {impl!r} is not an in-process node; one of {list(IMPLS)}")


# ---------------------------------------------------------------- the separate process

def _node_sources() -> list[Path]:
    files = [FIRMWARE_DIR / "Makefile"]
    for folder in ("core", "gen", "port/common", "port/host"):
        files.extend(sorted((FIRMWARE_DIR / folder).glob("*.[ch]")))
    return files


def node_executable(build_dir: Path | None = None) -> Path:
    """build/host/mrseat-node, built with `make -C firmware host-node` when missing or stale.
    MRSEAT_NODE names a prebuilt executable to use as it is."""
    override = os.environ.get("MRSEAT_NODE")
    if override:
        return Path(override)
    build_dir = Path(build_dir) if build_dir is not None else DEFAULT_BUILD_DIR
    exe = build_dir / "host" / NODE_NAME
    if exe.is_file() and all(src.stat().st_mtime <= exe.stat().st_mtime for src in _node_sources()):
        return exe
    import fcntl

    build_dir.mkdir(parents=True, exist_ok=True)
    with open(build_dir / ".host-build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        proc = subprocess.run(["make", "-C", str(FIRMWARE_DIR), f"BUILD={build_dir}", "host-node"],
                              capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"make -C {FIRMWARE_DIR} host-node failed:\n{proc.stdout}{proc.stderr}")
    return exe


def write_store_file(path: Path, params: Params, lut: Lut) -> Path:
    """The executable's --store: the store image of params and lut (mrseat.link.store, the format the board keeps
    in flash and mrs_store_load reads)."""
    return store.write_store_file(path, params, lut)


def end_process(proc: subprocess.Popen, grace_s: float = 5.0) -> tuple[str, str]:
    """Terminate (then kill, after grace_s) a child; its remaining (stdout, stderr)."""
    if proc.poll() is None:
        proc.terminate()
    try:
        return proc.communicate(timeout=grace_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate(timeout=grace_s)


class ProcessNode:
    """mrseat-node in its own process. bus_arg: `udp:LOCAL:PEER` or `socketcan:IFACE`."""

    def __init__(self, bus_arg: str, params: Params, lut: Lut, workdir: Path, ready_timeout_s: float,
                 idle_timeout_s: float = 5.0):
        workdir.mkdir(parents=True, exist_ok=True)
        self.store_file = write_store_file(workdir / "store.bin", params, lut)
        exe = node_executable()
        self.command = [str(exe), "--bus", bus_arg, "--store", str(self.store_file), "--idle-timeout",
                        f"{idle_timeout_s:g}"]
        self.proc = subprocess.Popen(self.command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self._wait_ready(ready_timeout_s)
        self.result: dict[str, Any] | None = None

    def _wait_ready(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        seen = ""
        stderr = self.proc.stderr
        assert stderr is not None  # started with stderr=PIPE
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"{NODE_NAME} exited with {self.proc.returncode}: {stderr.read()}")
            ready, _, _ = select.select([stderr], [], [], max(0.0, deadline - time.monotonic()))
            if ready:
                line = stderr.readline()
                seen += line
                if "ready" in line:
                    return
        self.stop()
        raise RuntimeError(f"{NODE_NAME} did not say it was ready within {timeout_s:g} s: {seen!r}")

    def service(self) -> None:  # steps by itself
        return None

    def stats(self) -> dict[str, Any]:
        return self.stop()

    def stop(self) -> dict[str, Any]:
        if self.result is not None:
            return self.result
        out, _ = end_process(self.proc)
        lines = [line for line in (out or "").splitlines() if line.startswith("{")]
        self.result = json.loads(lines[-1]) if lines else {"exit": f"no stats (return code {self.proc.returncode})"}
        return self.result

    def close(self) -> None:
        self.stop()


def bus_arg_for_process(url: str) -> tuple[str, str]:
    """(the plant's bus URL, the executable's --bus) for a separate process on `url`."""
    parsed = parse_bus_url(with_free_ports(url))
    if parsed.scheme == "udp":
        plant_port, node_port = parsed.ports_for("plant")
        return parsed.url, f"udp:{node_port}:{plant_port}"
    if parsed.scheme == "socketcan":
        return url, f"socketcan:{parsed.channel}"
    raise ValueError(f"--impl c-process needs --bus udp://127.0.0.1:PORT or socketcan://IFACE, not {url!r} "
                     "(the virtual bus lives inside one process)")
