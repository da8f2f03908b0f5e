"""Small envelopes for the envelope tests: rigid drop-tower payloads from low heights are the fastest drops."""
from __future__ import annotations

from pathlib import Path

import pytest

SMALL = """
[envelope]
name = "dt-small"
scenario = "drop-tower"
controller = "ttc"
sampling = "monte-carlo"
samples = {samples}
seed = 7

[vary]
payload_mass = {{ dist = "uniform", low = "240 lb", high = "340 lb" }}
drop_height = {{ dist = "uniform", low = "28 in", high = "34 in" }}
load_noise = {{ dist = "normal", mean = "20 N", sd = "5 N" }}
coil_resistance = {{ dist = "uniform", low = "10 ohm", high = "14 ohm" }}
"""


@pytest.fixture
def small_envelope(tmp_path: Path):
    def make(samples: int = 3, text: str = SMALL) -> Path:
        path = tmp_path / f"small-{samples}.toml"
        path.write_text(text.format(samples=samples))
        return path
    return make
