"""Shared fixtures: the step settings and scenario builders used across the suite."""
from __future__ import annotations

import pytest
from hypothesis import settings as hypothesis_settings

from mrseat.physics.integrate import load_step_settings

# No per-example deadline anywhere: a wall-clock limit is a timed assertion, and on a shared 2-core machine the
# first examples (imports, library loads) or a busy moment would fail it. Examples stay bounded by max_examples.
hypothesis_settings.register_profile("mrseat", deadline=None)
hypothesis_settings.load_profile("mrseat")


@pytest.fixture(scope="session")
def settings():
    return load_step_settings()
