"""Shared fixtures: the step settings, and the host firmware build that every C-side test loads.

The suite runs on pytest-xdist workers (pyproject.toml: -n auto). A session fixture runs once per worker, so what
must be built once for the whole run (host_build) is built under a file lock into a directory that all workers of
the run share, and the first worker to get the lock builds it; the others read the same files and make's recorded
output.
"""
from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings as hypothesis_settings

from mrseat import fw
from mrseat.physics.integrate import load_step_settings

# No per-example deadline and no too-slow health check anywhere: both are wall-clock limits, i.e. timed assertions,
# and on a shared 2-core machine the first examples (imports, library loads) or a busy moment would fail them.
# Examples stay bounded by max_examples.
hypothesis_settings.register_profile("mrseat", deadline=None, suppress_health_check=[HealthCheck.too_slow])
# A deeper search before a release or after a change to a parser: `pytest -m hypothesis --hypothesis-profile deep`
# (the property tests alone, 20x the examples); the test command keeps the default profile.
hypothesis_settings.register_profile("deep", hypothesis_settings.get_profile("mrseat"), max_examples=2000)
hypothesis_settings.load_profile("mrseat")


@pytest.fixture(scope="session")
def settings():
    return load_step_settings()


# ---------------------------------------------------------------------------------------- builds shared by the run

def run_shared_dir(tmp_path_factory) -> Path:
    """A directory of this run that every xdist worker sees: a worker's basetemp is <run>/popen-gwN."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    shared = base / "shared"
    shared.mkdir(exist_ok=True)
    return shared


@contextmanager
def exclusive(lock_path: Path):
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        yield


@dataclass(frozen=True)
class HostBuild:
    """`make -C firmware host` into a temporary directory (never firmware/build), once per run."""
    build_dir: Path
    proc: subprocess.CompletedProcess  # make's run that compiled it: its output is checked for warnings

    @property
    def library(self) -> Path:
        return self.build_dir / "host" / "libmrseat.so"

    @property
    def node(self) -> Path:
        return self.build_dir / "host" / "mrseat-node"


@pytest.fixture(scope="session")
def host_build(tmp_path_factory) -> HostBuild:
    """The host library and node executable of the C tests (test_build, test_cnode, test_store, test_mavlink_host),
    built once for all of them and all workers. Skips naming the apt package when make or gcc is missing; a failed
    build fails every test that uses it, with make's output."""
    for tool in ("make", "gcc"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} is not installed (apt-get install {tool})")
    shared = run_shared_dir(tmp_path_factory)
    build_dir, record = shared / "fw-host", shared / "fw-host.json"
    with exclusive(shared / "fw-host.lock"):
        if not record.is_file():  # the first worker here builds; make's output is kept for the others
            proc = fw.make("host", build_dir)
            record.write_text(json.dumps({"args": proc.args, "returncode": proc.returncode, "stdout": proc.stdout,
                                          "stderr": proc.stderr}))
        made = json.loads(record.read_text())
    proc = subprocess.CompletedProcess(made["args"], made["returncode"], made["stdout"], made["stderr"])
    if proc.returncode != 0:
        pytest.fail(f"make -C {fw.FIRMWARE_DIR} BUILD={build_dir} host failed:\n{proc.stdout}{proc.stderr}")
    return HostBuild(build_dir, proc)
