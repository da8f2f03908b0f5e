"""One CPU for a QEMU lockstep run (--qemu-cpu auto|none|N, qemu.LockstepCpu): the plant's thread and QEMU on
one CPU, the CPU claimed so that parallel runs (campaign workers, pytest-xdist workers) take different ones, the
caller's own single-CPU mask respected, its affinity given back after; bad choices refused naming the flag."""
from __future__ import annotations

import fcntl
import os
import threading

import pytest

import mrseat_hil.campaign  # noqa: F401  (imported here, not first under capsys: its Progress binds sys.stderr)
from mrseat.cli import main
from mrseat.physics.scenarios import InputError
from mrseat_hil import qemu
from mrseat_hil.qemu import LockstepCpu, check_cpu, qemu_available

ok, reason = qemu_available()
needs_qemu = pytest.mark.skipif(not ok, reason=reason)
CPUS = sorted(os.sched_getaffinity(0))
needs_two = pytest.mark.skipif(len(CPUS) < 2, reason="needs an affinity mask of two CPUs or more")


@pytest.fixture(autouse=True)
def claims(tmp_path, monkeypatch):
    """Claims in a directory of this test's own: the real runs' claims (other workers, other users) are not
    touched and do not change what these tests see. The test's mask is given back whatever happens."""
    monkeypatch.setattr(qemu, "CLAIM_DIR", tmp_path / "claims")
    mask = os.sched_getaffinity(0)
    yield tmp_path / "claims"
    os.sched_setaffinity(0, mask)


def hold(claim_dir, cpu: int) -> int:
    """Claim cpu as another run would (its own open file: flock conflicts across open files)."""
    claim_dir.mkdir(exist_ok=True)
    fd = os.open(claim_dir / f"cpu{cpu}.lock", os.O_RDONLY | os.O_CREAT, 0o666)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


@needs_two
def test_auto_pins_the_thread_to_one_cpu_and_gives_the_mask_back():
    before = os.sched_getaffinity(0)
    pin = LockstepCpu("auto")
    try:
        assert pin.cpu in CPUS and os.sched_getaffinity(0) == {pin.cpu}
        assert pin.as_dict() == {"choice": "auto", "cpu": pin.cpu, "why": pin.why} and "auto" in pin.why
    finally:
        pin.release()
    assert os.sched_getaffinity(0) == before
    pin.release()  # twice: nothing more
    assert os.sched_getaffinity(0) == before and pin.cpu is not None  # the record keeps the run's CPU


@needs_two
def test_auto_takes_a_cpu_no_other_run_holds(claims):
    for held in CPUS[:2]:
        fd = hold(claims, held)
        try:
            pin = LockstepCpu("auto")
            try:
                assert pin.cpu is not None and pin.cpu != held
            finally:
                pin.release()
        finally:
            os.close(fd)


@needs_two
def test_two_runs_at_once_get_two_cpus():
    """Two lockstep runs in two threads (as two campaign workers or two pytest-xdist workers would be): each
    pinned, on different CPUs, while both hold their claims."""
    got: dict[str, int | None] = {}
    barrier = threading.Barrier(2)

    def run(name):
        pin = LockstepCpu("auto")
        got[name] = pin.cpu
        assert os.sched_getaffinity(0) == {pin.cpu}
        barrier.wait()  # both pinned at once
        pin.release()

    threads = [threading.Thread(target=run, args=(n,)) for n in ("a", "b")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert got["a"] is not None and got["b"] is not None and got["a"] != got["b"]


@needs_two
def test_when_every_cpu_is_held_auto_does_not_pin(claims):
    fds = [hold(claims, c) for c in CPUS]
    try:
        before = os.sched_getaffinity(0)
        pin = LockstepCpu("auto")
        assert pin.cpu is None and "not pinned" in pin.why and os.sched_getaffinity(0) == before
        pin.release()
        assert os.sched_getaffinity(0) == before
    finally:
        for fd in fds:
            os.close(fd)


def test_a_single_cpu_mask_of_the_caller_is_kept_even_when_held(claims):
    mine = CPUS[-1]
    os.sched_setaffinity(0, {mine})
    fd = hold(claims, mine)
    try:
        pin = LockstepCpu("auto")
        assert pin.cpu == mine and "single-CPU" in pin.why
        pin.release()
        assert os.sched_getaffinity(0) == {mine}
    finally:
        os.close(fd)


def test_an_explicit_cpu_is_used_and_none_leaves_the_mask_alone():
    before = os.sched_getaffinity(0)
    pin = LockstepCpu(str(CPUS[0]))
    assert pin.cpu == CPUS[0] and os.sched_getaffinity(0) == {CPUS[0]}
    pin.release()
    assert os.sched_getaffinity(0) == before
    pin = LockstepCpu("none")
    assert pin.cpu is None and os.sched_getaffinity(0) == before
    pin.release()


def test_bad_choices_are_refused_naming_the_flag():
    assert check_cpu(None) == "auto" and check_cpu("AUTO") == "auto" and check_cpu(" none ") == "none"
    assert check_cpu(str(CPUS[0])) == CPUS[0]
    for bad in ("fast", "1.5", "", str(max(CPUS) + 1), "-1", "4096"):
        with pytest.raises(InputError, match="--qemu-cpu"):
            check_cpu(bad)


def test_cli_refuses_qemu_cpu_without_impl_qemu_and_a_cpu_outside_the_mask(tmp_path, capsys):
    from pathlib import Path

    drop = Path(__file__).resolve().parents[2] / "config" / "scenarios" / "drop_tower.toml"
    assert main(["campaign", "run", str(drop), "--impl", "c", "--qemu-cpu", "0", "--out", str(tmp_path / "o")]) == 2
    assert "--qemu-cpu" in capsys.readouterr().err
    assert main(["campaign", "run", str(drop), "--impl", "qemu", "--qemu-cpu", "99", "--out",
                 str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert "--qemu-cpu" in err and "affinity mask" in err


@needs_qemu
def test_start_qemu_runs_qemu_and_the_plant_on_one_cpu_until_it_stops(tmp_path):
    """Every thread of QEMU (started after the pin: they inherit it) and the plant's thread on the run's CPU;
    after node.stop() the caller has its mask back; the run's record says which CPU and why."""
    from mrseat.control.lut import Lut
    from mrseat.control.params import load_defaults
    from mrseat_hil import qemu_gdb

    before = os.sched_getaffinity(0)
    node, bus = qemu_gdb.start_qemu(load_defaults(), Lut.from_toml(), tmp_path, 10.0, "gdb", cpu="auto")
    try:
        record = qemu_gdb.link_record(node, bus)["lockstep_cpu"]
        cpu = record["cpu"]
        assert record["choice"] == "auto"
        if cpu is not None:  # None only when every CPU is held by other runs (other workers): then not pinned
            assert os.sched_getaffinity(0) == {cpu}
            tasks = os.listdir(f"/proc/{node.proc.pid}/task")
            assert len(tasks) >= 2  # the main loop and the vCPU thread at least
            assert all(os.sched_getaffinity(int(t)) == {cpu} for t in tasks)
    finally:
        node.stop()
        bus.shutdown()
    assert os.sched_getaffinity(0) == before
