"""envelope run: the digest is the same in-process, on a 2-worker LocalCluster, through a scheduler on loopback
started here, and after one of its workers is killed mid-run; the worst drops replay with `mrseat sim`."""
from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mrseat.cli import main
from mrseat.envelope.run import run
from mrseat.envelope.spec import load_envelope

VENV = Path(sys.executable).parent
DASK = VENV / "dask"


@pytest.fixture
def reference(small_envelope, tmp_path):
    """The in-process run of the small envelope (3 drops, chunks of 1)."""
    env = load_envelope(small_envelope(3))
    return env, run(env, tmp_path / "ref", chunk=1, report=False)


def test_in_process_run_writes_results_table_and_report(small_envelope, tmp_path, capsys):
    status = main(["envelope", "run", str(small_envelope(2)), "--out", str(tmp_path / "o"), "--json"])
    assert status == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((tmp_path / "o" / "results.json").read_text())
    assert printed["digest"] == saved["digest"] and saved["drops"] == 2 and saved["failed"] == 0
    for key in ("envelope", "p_ais2", "p_ais4", "p_end_stop", "worst", "drops_per_min", "workers"):
        assert key in saved
    assert set(saved["p_ais2"]) == {"pelvis", "chest", "lumbar", "head"}
    assert saved["p_ais2"]["lumbar"] is None  # a rigid payload has no spine
    lines = (tmp_path / "o" / "drops.csv").read_text().splitlines()
    assert len(lines) == 3 and lines[0].startswith("index,")
    report = (tmp_path / "o" / "report.md").read_text()
    assert "mrseat sim" in report and (tmp_path / "o" / "histograms.png").is_file()


def test_worst_drop_replays_exactly_with_mrseat_sim(reference, tmp_path, capsys):
    _, summary = reference
    worst = summary["worst"][0]
    assert worst["replay_exact"]
    argv = shlex.split(worst["replay"])[1:]
    assert main(argv) in (0, 4)
    record = json.loads(capsys.readouterr().out)
    for key in ("stroke_m", "pelvis_peak_g", "peak_stroking_load_N", "end_stop_impact"):
        assert record[key] == worst["metrics"][key], key


def test_a_drop_that_cannot_be_simulated_is_counted_not_fatal(small_envelope, tmp_path):
    env = load_envelope(small_envelope(2))
    from dataclasses import replace
    # a fixed current above the device's range: the firmware scheme refuses it at set-up, for every drop
    env = replace(env, controller="fixed-current", current_A=99.0)
    summary = run(env, tmp_path / "f", report=False)
    assert summary["failed"] == 2 and len(summary["failures"]) == 2
    assert "CTL_FIXED_A" in summary["failures"][0]["error"] or "current" in summary["failures"][0]["error"]


@pytest.mark.slow
def test_digest_equal_on_a_two_worker_local_cluster(reference, tmp_path):
    env, ref = reference
    two = run(env, tmp_path / "two", workers=2, chunk=2, report=False)
    assert two["workers"] == 2
    assert two["digest"] == ref["digest"]


def _start(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen([str(DASK), *args], stdout=log.open("w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _wait_for(predicate, what: str, limit_s: float = 60.0):
    deadline = time.monotonic() + limit_s  # a bound on waiting for a process, not an assertion on speed
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise RuntimeError(f"gave up waiting for {what}")


@pytest.mark.slow
def test_digest_equal_through_a_scheduler_and_after_a_worker_is_killed(reference, tmp_path):
    env, ref = reference
    file = tmp_path / "scheduler.json"
    procs = [_start(["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
                     str(file)], tmp_path / "scheduler.log")]
    try:
        _wait_for(file.exists, "the scheduler file")
        address = json.loads(file.read_text())["address"]
        for k in range(2):
            procs.append(_start(["worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                                 "--host", "127.0.0.1", "--name", f"w{k}"], tmp_path / f"worker{k}.log"))
        from dask.distributed import Client

        with Client(address, timeout="30s") as client:
            _wait_for(lambda: len(client.scheduler_info()["workers"]) == 2, "two workers")
        through = run(env, tmp_path / "sched", scheduler=address, chunk=1, report=False)
        assert through["digest"] == ref["digest"]

        killed = []

        def kill_one(done: int) -> None:  # after the first chunk: one worker dies with chunks still to run
            if not killed:
                os.killpg(procs[1].pid, 9)  # the worker and its nanny
                killed.append(done)

        more = env.with_samples(6)
        ref6 = run(more, tmp_path / "ref6", chunk=1, report=False)
        after = run(more, tmp_path / "killed", scheduler=address, chunk=1, on_chunk=kill_one, report=False)
        assert killed == [1]
        assert after["drops"] == 6 and after["failed"] == 0
        assert after["digest"] == ref6["digest"]
        with Client(address, timeout="30s") as client:
            _wait_for(lambda: len(client.scheduler_info()["workers"]) == 1, "the scheduler to drop the dead worker")
    finally:
        for proc in procs:
            if proc.poll() is None:
                os.killpg(proc.pid, 9)
            proc.wait(timeout=30)
