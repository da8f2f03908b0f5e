"""Shared fixtures of the design tests: the basis of the built device and a scratch copy of config/."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from mrseat.config import REPO_ROOT
from mrseat.design.model import load_basis


@pytest.fixture(scope="session")
def basis():
    return load_basis()


@pytest.fixture
def config_copy(tmp_path) -> Path:
    """A temporary copy of config/: devices are written there, never into the repository's config/."""
    target = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", target)
    return target
