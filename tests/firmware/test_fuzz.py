"""Fuzzing of the board's input paths on the host (libFuzzer, clang from Debian packages).

Garbage bytes, malformed SLCAN lines and oversize frames through the USART codec into the CAN node
(firmware/tests/fuzz/fuzz_slcan.c), arbitrary frame records into the node and the core
(fuzz_node.c), and MAVLink bytes into the parameter endpoint (fuzz_mavlink.c), under AddressSanitizer + UndefinedBehaviorSanitizer, each for a bounded time from the
seed corpora in firmware/tests/fuzz/corpus/: no crash, no hang (-timeout=5), no invariant broken.
`make -C firmware fuzz` builds into a temporary directory here and fuzzes a copy of each corpus there,
so the repository's corpus is never written.
"""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from mrseat import fw

FIRMWARE = fw.FIRMWARE_DIR
CORPUS = FIRMWARE / "tests" / "fuzz" / "corpus"
FUZZ_SECONDS = 15
FUZZERS = ("slcan", "node", "mavlink")


def _snapshot(directory: Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


@pytest.mark.slow  # FUZZ_SECONDS of fuzzing per fuzzer, plus the sanitizer builds
def test_fuzzers_find_no_crash_and_no_hang(tmp_path):
    if shutil.which("make") is None:
        pytest.skip("make is not installed (apt-get install make)")
    if shutil.which("clang") is None:
        pytest.skip("clang is not installed (apt-get install clang)")
    before = _snapshot(CORPUS)
    assert all(any(k.startswith(f"{name}/") for k in before) for name in FUZZERS), sorted(before)

    proc = subprocess.run(
        ["make", "-C", str(FIRMWARE), f"BUILD={tmp_path}", "fuzz", f"FUZZ_SECONDS={FUZZ_SECONDS}"],
        capture_output=True, text=True, timeout=300,
    )
    output = proc.stdout + proc.stderr
    tail = "\n".join(output.splitlines()[-60:])
    assert proc.returncode == 0, tail
    assert "ERROR: libFuzzer" not in output and "runtime error" not in output, tail

    # every fuzzer ran from its seed corpus and executed inputs
    executed = [int(n) for n in re.findall(r"^stat::number_of_executed_units:\s+(\d+)$", output, re.MULTILINE)]
    assert len(executed) == len(FUZZERS), tail
    assert all(n > 1000 for n in executed), executed
    for name in FUZZERS:
        seeds = sum(1 for k in before if k.startswith(f"{name}/"))
        assert re.search(rf"^INFO:\s+{seeds} files found in .*/fuzz/corpus/{name}$", output, re.MULTILINE), tail
        assert (tmp_path / "fuzz" / f"fuzz_{name}").is_file()
    assert not list(tmp_path.glob("fuzz/*-crash-*")) and not list(tmp_path.glob("fuzz/*-timeout-*"))

    assert _snapshot(CORPUS) == before, "the fuzz target wrote into the repository's corpus"
