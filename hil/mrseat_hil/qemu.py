"""The real Cortex-M4 image in the loop: qemu-system-arm -M netduinoplus2 (an STM32F405 with FPU).

The bench writes the run's parameter set and lookup table as the image of the board's store sector
(flash sector 11, loaded at 0x080E0000 with QEMU's generic loader: what `mrseat flash` would write on a
real board), boots build/stm32f405/mrseat.elf, and reaches USART1 (SLCAN: CAN as ASCII lines) and USART2
(MAVLink) on TCP chardevs on 127.0.0.1 with nodelay=on, their listening sockets made here and passed to QEMU
as file descriptors (no race for a port between choosing it and QEMU binding it). The plant node talks to it over
`slcan+tcp://127.0.0.1:PORT` in lockstep, exactly as with the other controller nodes.
"""
from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from mrseat.control.lut import Lut
from mrseat.control.params import Params

STORE_ADDRESS = 0x080E0000
QEMU = "qemu-system-arm"
MACHINE = "netduinoplus2"
CPU_HZ = 168e6  # QEMU's netduinoplus2 SYSCLK (fixed: QEMU has no RCC model), SysTick's clock source
PROFILE_SYMBOL = "mrs_step_profile"
PROFILE_MAGIC = 0x4D525046
PROFILE_BINS = 512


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


def _listening_sockets(n: int) -> list[socket.socket]:
    """Bound and listening loopback sockets, handed to QEMU as chardev fds: no window in which another
    process could take a port between choosing it and QEMU binding it."""
    sockets = []
    for _ in range(n):
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(("127.0.0.1", 0))
        sock.listen(1)
        sockets.append(sock)
    return sockets


def _read_until(sock: socket.socket, marker: bytes) -> bytes:
    data = b""
    while marker not in data:
        chunk = sock.recv(65536)
        if not chunk:
            break
        data += chunk
    return data


def symbol_address(elf: Path, name: str) -> int:
    """The address of a symbol of the image (arm-none-eabi-nm)."""
    out = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, check=True).stdout
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2] == name:
            return int(parts[0], 16)
    raise QemuUnavailable(f"{elf} has no symbol {name}")


# ---------------------------------------------------------------- one CPU for the lockstep

CPU_CHOICES = ("auto", "none")  # or a CPU number: --qemu-cpu auto|none|N
DEFAULT_CPU = "auto"
CLAIM_DIR = Path(tempfile.gettempdir()) / "mrseat-cpu-claims"  # cpuN.lock: flock-held by the run pinned there


def check_cpu(choice: str | int | None) -> str | int:
    """--qemu-cpu: "auto", "none" or the number of a CPU this process may run on (its affinity mask)."""
    from mrseat.physics.scenarios import InputError

    if choice is None:
        return DEFAULT_CPU
    text = str(choice).strip().lower()
    if text in CPU_CHOICES:
        return text
    allowed = sorted(os.sched_getaffinity(0))
    try:
        cpu = int(text)
    except ValueError:
        raise InputError("--qemu-cpu", f"{choice!r} is not auto, none or a CPU number (this process may run on "
                         f"{allowed})") from None
    if cpu not in allowed:
        raise InputError("--qemu-cpu", f"CPU {cpu} is not in this process's affinity mask {allowed}")
    return cpu


def _current_cpu() -> int | None:
    """The CPU this thread runs on now (/proc/thread-self/stat, field 39), None where it cannot be read."""
    try:
        return int(Path("/proc/thread-self/stat").read_text().rsplit(")", 1)[1].split()[36])
    except (OSError, IndexError, ValueError):
        return None


# the affinity mask each pinned thread had before its first live pin, and how many pins it holds
_PINS: dict[int, tuple[set[int], int]] = {}
_PINS_LOCK = threading.Lock()


class LockstepCpu:
    """The CPU a QEMU lockstep run (this thread, the plant, and QEMU, started after the pin: its threads inherit
    the mask) runs on, and the claim on it. The plant and QEMU work in turn, so one CPU loses nothing, and a
    wake-up across CPUs (an IPI in a VM) costs more than it saves: docs/QEMU_LINK.md. release() drops the claim and,
    once the thread's last live pin is released, gives it back the affinity it had before the first (idempotent)."""

    def __init__(self, choice: str | int = DEFAULT_CPU):
        self.choice = check_cpu(choice)
        self.cpu: int | None = None  # the CPU of the run (kept after release, for its record)
        self.why = ""
        self._pinned = False
        self._claim: int | None = None  # the fd of cpuN.lock, flock-held while pinned (-1: unclaimable)
        self._tid = threading.get_native_id()
        self._previous = os.sched_getaffinity(0)
        if self.choice == "none":
            self.why = "--qemu-cpu none: the scheduler's choice"
            return
        allowed = sorted(self._previous)
        cpu: int | None
        if isinstance(self.choice, int):
            cpu, self.why = self.choice, f"--qemu-cpu {self.choice}"
            self._claim = self._try_claim(cpu)  # an explicit choice is kept even when another run holds it
        elif len(allowed) == 1:
            cpu, self.why = allowed[0], "the caller's single-CPU affinity mask"
            self._claim = self._try_claim(cpu)
        else:
            here = _current_cpu()
            order = sorted(allowed, key=lambda c: (c != here, c))  # the scheduler's pick first, then in order
            cpu = None
            for candidate in order:
                self._claim = self._try_claim(candidate)
                if self._claim is not None:
                    cpu, self.why = candidate, (f"auto: the first CPU of {allowed} no other lockstep run holds"
                                                if self._claim >= 0 else f"auto: {CLAIM_DIR} unusable, no claims")
                    break
        if cpu is None:
            self.why = f"auto: every CPU of {allowed} is held by another lockstep run; not pinned"
            return
        try:
            os.sched_setaffinity(self._tid, {cpu})
        except BaseException:
            self.release()  # the claim with it
            raise
        with _PINS_LOCK:  # the thread's own mask, kept by its first pin: pins may end in any order
            mask, count = _PINS.get(self._tid, (self._previous, 0))
            _PINS[self._tid] = (mask, count + 1)
        self.cpu, self._pinned = cpu, True

    @staticmethod
    def _try_claim(cpu: int) -> int | None:
        """The fd of cpuN.lock held with a non-blocking flock (dropped by the kernel if this process dies), None
        when another process holds it, -1 when it cannot be made (then pinned all the same: a file per CPU is a
        courtesy between runs, campaign workers, pytest-xdist workers, other users; not a lock on the CPU)."""
        import fcntl

        try:
            if not CLAIM_DIR.is_dir():
                CLAIM_DIR.mkdir(exist_ok=True)
                os.chmod(CLAIM_DIR, 0o1777)  # any user's runs claim here (the umask took the bits off)
            fd = os.open(CLAIM_DIR / f"cpu{cpu}.lock", os.O_RDONLY | os.O_CREAT | os.O_CLOEXEC, 0o666)
        except OSError:
            return -1
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return None
        return fd

    def release(self) -> None:
        if self._pinned:
            with _PINS_LOCK:
                mask, count = _PINS.pop(self._tid)
                if count > 1:  # another pin of this thread is live: it keeps the thread on its CPU
                    _PINS[self._tid] = (mask, count - 1)
            if count == 1:
                try:
                    os.sched_setaffinity(self._tid, mask)
                except OSError:  # the thread is gone: nothing to give back
                    pass
            self._pinned = False
        if self._claim is not None and self._claim >= 0:
            os.close(self._claim)  # closing the file drops its flock
        self._claim = None

    def as_dict(self) -> dict[str, Any]:
        return {"choice": self.choice, "cpu": self.cpu, "why": self.why}


class QemuNode:
    """The firmware image under QEMU; `url` is the plant's bus to it (slcan+tcp)."""

    def __init__(self, params: Params, lut: Lut, workdir: Path, ready_timeout_s: float = 10.0,
                 image: Path | None = None, store: bytes | None = None, extra_args: tuple[str, ...] = (),
                 icount_shift: int | None = None, reboot: bool = False):
        """icount_shift: run with -icount (each instruction advances the virtual clock 2**shift ns) and a
        monitor on TCP, so read_profile() can turn the image's SysTick step timings into instructions.
        reboot: a reset (the monitor's system_reset) reboots the image instead of ending QEMU (-no-reboot)."""
        from mrseat.link.store import store_image

        workdir.mkdir(parents=True, exist_ok=True)
        self.image = Path(image) if image is not None else image_path()
        self.store_file = workdir / "store.bin"
        self.store_file.write_bytes(store if store is not None else store_image(params, lut))
        listeners = _listening_sockets(3)
        self.can_port, self.mavlink_port, self.monitor_port = (sock.getsockname()[1] for sock in listeners)
        chardev = "socket,id={},fd={},server=on,wait=off,nodelay=on"
        self.icount_shift = icount_shift
        timing: list[str] = ["-monitor", "none"]
        if icount_shift is not None:
            timing = ["-icount", f"shift={int(icount_shift)},align=off,sleep=off",
                      "-chardev", chardev.format("mon", listeners[2].fileno()), "-mon", "chardev=mon,mode=readline"]
        self.command = [QEMU, "-M", MACHINE, "-display", "none", *timing, *(() if reboot else ("-no-reboot",)),
                        "-kernel", str(self.image),
                        "-device", f"loader,file={self.store_file},addr={STORE_ADDRESS:#x},force-raw=on",
                        "-chardev", chardev.format("can", listeners[0].fileno()), "-serial", "chardev:can",
                        "-chardev", chardev.format("mav", listeners[1].fileno()), "-serial", "chardev:mav",
                        *extra_args]
        self.result: dict[str, Any] | None = None
        self.ready_timeout_s = ready_timeout_s
        self.cpu_pin: LockstepCpu | None = None  # start_qemu's: released when QEMU stops
        try:
            self.proc = subprocess.Popen(self.command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                         pass_fds=[sock.fileno() for sock in listeners])
        finally:
            for sock in listeners:
                sock.close()  # QEMU holds its own copies
        self.url = f"slcan+tcp://127.0.0.1:{self.can_port}"

    def open_plant_bus(self):
        """The plant's bus to the image, once the image answers SLCAN's version command. QEMU does not take a
        connection that was already waiting when it started, so an unanswered attempt is closed and made again
        (the chardev serves one client at a time) until ready_timeout_s."""
        from .bus import BusUnavailable, open_bus
        from .slcan_tcp import SlcanTcpBus

        deadline = time.monotonic() + self.ready_timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise QemuUnavailable(f"{QEMU} exited with {self.proc.returncode}: {self.stop()['stderr']}")
            try:
                bus = open_bus(self.url, role="plant")
            except BusUnavailable:
                time.sleep(0.05)
                continue
            if not isinstance(bus, SlcanTcpBus):  # what open_bus gives for slcan+tcp://
                bus.shutdown()
                raise QemuUnavailable(f"{self.url} opened a {type(bus).__name__}, not an SLCAN bus")
            if bus.get_version(timeout=min(0.5, max(0.05, deadline - time.monotonic()))) != (None, None):
                return bus
            bus.shutdown()
        self.stop()
        raise QemuUnavailable(f"the image under {QEMU} did not answer SLCAN 'V' within {self.ready_timeout_s:g} s")

    def monitor(self, command: str) -> str:
        """One HMP command through the QEMU monitor (opened with icount_shift); its answer."""
        if self.icount_shift is None:
            raise QemuUnavailable("the monitor is only opened with icount_shift")
        with socket.create_connection(("127.0.0.1", self.monitor_port), timeout=5.0) as mon:
            mon.settimeout(5.0)
            _read_until(mon, b"(qemu) ")  # the banner
            mon.sendall(f"{command}\n".encode())
            return _read_until(mon, b"(qemu) ").decode(errors="replace")

    def read_memory(self, address: int, words: int) -> list[int]:
        """32-bit words of the guest's memory, through the QEMU monitor (HMP `xp`)."""
        text = self.monitor(f"xp /{words}wx {address:#x}")
        values = []
        for line in text.splitlines():
            if ":" in line and line.strip().startswith(("0", "1", "2", "3", "4", "5", "6", "7", "8", "9")):
                values += [int(v, 16) for v in line.split(":", 1)[1].split()]
        if len(values) != words:
            raise QemuUnavailable(f"monitor answered {len(values)} words for {words}: {text[-200:]!r}")
        return values

    def read_profile(self) -> dict[str, Any]:
        """The image's step profile (port/stm32f405/mrs_profile.h) in instructions: exact up to one SysTick
        count, i.e. 1e9 / (CPU_HZ * 2**shift) instructions, since under -icount the virtual clock SysTick
        counts advances 2**shift ns per instruction."""
        address = symbol_address(self.image, PROFILE_SYMBOL)
        header = 7
        words = self.read_memory(address, header + PROFILE_BINS // 2)
        if self.icount_shift is None:  # read_memory refuses first
            raise QemuUnavailable("the monitor is only opened with icount_shift")
        magic, steps, low, high, sum_lo, sum_hi, overflow = words[:header]
        if magic != PROFILE_MAGIC:
            raise QemuUnavailable(f"{PROFILE_SYMBOL} at {address:#x} has magic {magic:#x}, not {PROFILE_MAGIC:#x}")
        bins = []
        for word in words[header:]:
            bins += [word & 0xFFFF, word >> 16]  # little-endian uint16 pairs
        per_count = 1e9 / (CPU_HZ * 2 ** self.icount_shift)
        median_counts = None
        if steps:
            seen = 0
            for counts, n in enumerate(bins):
                seen += n
                if seen * 2 >= steps:
                    median_counts = counts
                    break
        return {"steps": steps, "instructions_per_count": per_count,
                "instructions_min": low * per_count if steps else None,
                "instructions_max": high * per_count if steps else None,
                "instructions_mean": ((sum_hi << 32) | sum_lo) / steps * per_count if steps else None,
                "instructions_median": median_counts * per_count if median_counts is not None else None,
                "resolution_instructions": per_count, "overflow": overflow,
                "method": f"qemu -icount shift={self.icount_shift}: SysTick counts of {CPU_HZ / 1e6:g} MHz read around "
                          "each mrs_node_step"}

    def read_boot(self) -> dict[str, Any]:
        """How the image came up (main.c): RCC_CSR, the STORE/RESET bits it flags, the store status, and its boot
        timed by SysTick from the reset vector (mrs_boot_counts) in instructions: under -icount shift=s one
        SysTick count of CPU_HZ is 1e9 / (CPU_HZ 2**s) instructions, and nothing idles during the boot, so the
        virtual clock advances by instructions only. Phases: clocks, store (load + CRC + checks), bxCAN (under
        QEMU its whole INAK timeout: no controller), main loop; first_step: from the loop to the first COMMAND,
        which includes waiting for the bench's first SYNC (idle time, warped by -icount sleep=off)."""
        image = self.image
        names = ("clocks", "store", "bxcan", "loop", "first_command")
        counts = self.read_memory(symbol_address(image, "mrs_boot_counts"), len(names))
        csr = self.read_memory(symbol_address(image, "mrs_reset_csr"), 1)[0]
        flags = self.read_memory(symbol_address(image, "mrs_boot_faults"), 1)[0]
        status = self.read_memory(symbol_address(image, "mrs_store_status"), 1)[0]
        shift = self.icount_shift if self.icount_shift is not None else 0
        per_count = 1e9 / (CPU_HZ * 2 ** shift)
        return {"reset_csr": csr, "boot_faults": flags, "store_status": status, "counts": dict(zip(names, counts, strict=True)),
                "instructions": {k: c * per_count for k, c in zip(names, counts, strict=True)},
                "instructions_per_count": per_count,
                "method": f"qemu -icount shift={shift}: SysTick ({CPU_HZ / 1e6:g} MHz) started in Reset_Handler"}

    def service(self) -> None:  # the image steps by itself on each SYNC
        return None

    def stats(self) -> dict[str, Any]:
        return self.stop()

    def stop(self) -> dict[str, Any]:
        result = getattr(self, "result", None)  # None too when __init__ failed before setting it
        if result is not None:
            return result
        from .nodes import end_process

        try:
            _, err = end_process(self.proc)
        finally:
            pin = getattr(self, "cpu_pin", None)
            if pin is not None:
                pin.release()  # the caller's affinity back, the CPU's claim dropped
        self.result = {"exit": "stopped", "returncode": self.proc.returncode, "stderr": (err or "")[-500:]}
        return self.result

    def close(self) -> None:
        self.stop()


def boot_and_identify(timeout_s: float = 10.0) -> dict[str, Any]:
    """`mrseat fw run --target stm32f405`: build and boot the image on its default parameter set and table,
    read its build id and status over MAVLink, and compare the build id with the ELF's."""
    import tempfile

    from mrseat.control.impl import resolve_params
    from mrseat.control.lut import Lut
    from mrseat.link.image import check_image
    from mrseat.link.mavlink import ParamLink

    image = image_path()
    info = check_image(image)
    node = QemuNode(resolve_params({}), Lut.from_toml(), Path(tempfile.mkdtemp(prefix="mrseat-run-")),
                    ready_timeout_s=timeout_s, image=image)
    try:
        bus = node.open_plant_bus()  # the image is up when it answers SLCAN
        bus.shutdown()
        with ParamLink(f"tcp:127.0.0.1:{node.mavlink_port}", timeout_s=timeout_s) as link:
            reported = link.build_id().hex()
            status = link.status()
    finally:
        node.stop()
    return {"image": str(image), "build_id": info.build_id, "build_id_reported": reported,
            "build_id_matches": len(reported) >= 16 and info.build_id.startswith(reported),
            "status": status, "size_bytes": info.size_bytes, "crc32": f"0x{info.crc32:08x}"}
