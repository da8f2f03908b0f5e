"""The real Cortex-M4 image in the loop: qemu-system-arm -M netduinoplus2 (an STM32F405 with FPU).

The bench writes the run's parameter set and lookup table as the image of the board's store sector
(flash sector 11, loaded at 0x080E0000 with QEMU's generic loader: what `mrseat flash` would write on a
real board), boots build/stm32f405/mrseat.elf, and reaches USART1 (SLCAN: CAN as ASCII lines) and USART2
(MAVLink) on TCP chardevs on 127.0.0.1 with nodelay=on. The plant node then talks to the image over
`slcan+tcp://127.0.0.1:PORT` in lockstep, exactly as with the other controller nodes.
"""
from __future__ import annotations

import shutil
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

from mrseat.control.lut import Lut
from mrseat.control.params import Params

STORE_ADDRESS = 0x080E0000
QEMU = "qemu-system-arm"
MACHINE = "netduinoplus2"


class QemuUnavailable(RuntimeError):
    pass


def qemu_available() -> tuple[bool, str]:
    if shutil.which(QEMU) is None:
        return False, f"{QEMU} is not installed (apt-get install qemu-system-arm)"
    if shutil.which("arm-none-eabi-gcc") is None:
        return False, "arm-none-eabi-gcc is not installed (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)"
    return True, ""


def image_path() -> Path:
    """build/stm32f405/mrseat.elf, built (make is incremental) before each use."""
    from mrseat.fw import DEFAULT_BUILD, build

    ok, reason = qemu_available()
    if not ok:
        raise QemuUnavailable(reason)
    build("stm32f405", DEFAULT_BUILD)
    return DEFAULT_BUILD / "stm32f405" / "mrseat.elf"


def _free_tcp_ports(n: int) -> list[int]:
    probes = [socket.socket(socket.AF_INET, socket.SOCK_STREAM) for _ in range(n)]
    try:
        for probe in probes:
            probe.bind(("127.0.0.1", 0))
        return [probe.getsockname()[1] for probe in probes]
    finally:
        for probe in probes:
            probe.close()


class QemuNode:
    """The firmware image under QEMU; `url` is the plant's bus to it (slcan+tcp)."""

    def __init__(self, params: Params, lut: Lut, workdir: Path, ready_timeout_s: float = 10.0,
                 image: Path | None = None, store: bytes | None = None, extra_args: tuple[str, ...] = ()):
        from mrseat.link.store import store_image

        workdir.mkdir(parents=True, exist_ok=True)
        self.image = Path(image) if image is not None else image_path()
        self.store_file = workdir / "store.bin"
        self.store_file.write_bytes(store if store is not None else store_image(params, lut))
        self.can_port, self.mavlink_port = _free_tcp_ports(2)
        chardev = "tcp:127.0.0.1:{},server=on,wait=off,nodelay=on"
        self.command = [QEMU, "-M", MACHINE, "-display", "none", "-monitor", "none", "-no-reboot",
                        "-kernel", str(self.image),
                        "-device", f"loader,file={self.store_file},addr={STORE_ADDRESS:#x},force-raw=on",
                        "-serial", chardev.format(self.can_port), "-serial", chardev.format(self.mavlink_port),
                        *extra_args]
        self.result: dict[str, Any] | None = None
        self.ready_timeout_s = ready_timeout_s
        self.proc = subprocess.Popen(self.command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.url = f"slcan+tcp://127.0.0.1:{self.can_port}"

    def open_plant_bus(self):
        """The plant's bus to the image: connects (QEMU's chardev serves one client, so no probe connection
        first), then waits until the image answers SLCAN's version command."""
        from .bus import BusUnavailable, open_bus

        deadline = time.monotonic() + self.ready_timeout_s
        while True:
            if self.proc.poll() is not None:
                raise QemuUnavailable(f"{QEMU} exited with {self.proc.returncode}: {self.stop()['stderr']}")
            try:
                bus = open_bus(self.url, role="plant")
                break
            except BusUnavailable:
                if time.monotonic() > deadline:
                    self.stop()
                    raise QemuUnavailable(f"{QEMU} did not listen on 127.0.0.1:{self.can_port} within "
                                          f"{self.ready_timeout_s:g} s") from None
                time.sleep(0.05)
        version = bus.get_version(timeout=max(0.5, deadline - time.monotonic()))
        if version == (None, None):
            bus.shutdown()
            self.stop()
            raise QemuUnavailable(f"the image under {QEMU} did not answer SLCAN 'V' within {self.ready_timeout_s:g} s")
        return bus

    def service(self) -> None:  # the image steps by itself on each SYNC
        return None

    def stats(self) -> dict[str, Any]:
        return self.stop()

    def stop(self) -> dict[str, Any]:
        if getattr(self, "result", None) is not None:
            return self.result
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            _, err = self.proc.communicate(timeout=5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate(timeout=5.0)
        self.result = {"exit": "stopped", "returncode": self.proc.returncode, "stderr": (err or "")[-500:]}
        return self.result

    def close(self) -> None:
        self.stop()
