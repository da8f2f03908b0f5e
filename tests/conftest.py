"""Shared fixtures: the step settings and scenario builders used across the suite."""
from __future__ import annotations

import pytest
from hypothesis import HealthCheck, settings as hypothesis_settings

from mrseat.physics.integrate import load_step_settings

# No per-example deadline and no too-slow health check anywhere: both are wall-clock limits, i.e. timed assertions,
# and on a shared 2-core machine the first examples (imports, library loads) or a busy moment would fail them.
# Examples stay bounded by max_examples.
hypothesis_settings.register_profile("mrseat", deadline=None, suppress_health_check=[HealthCheck.too_slow])
hypothesis_settings.load_profile("mrseat")


@pytest.fixture(scope="session")
def settings():
    return load_step_settings()
