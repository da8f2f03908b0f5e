"""tune robust: the baseline is a candidate, the Pareto set and the chosen point come back, --write edits the
params.toml of a TEMP --config (never the repository's) and prints the diff."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from mrseat.cli import main

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_robust_tuning_on_a_tiny_envelope_writes_a_temp_config(small_envelope, tmp_path, capsys):
    config = tmp_path / "config"
    shutil.copytree(REPO / "config", config)
    before_repo = (REPO / "config/params.toml").read_text()
    status = main(["tune", "robust", "--envelope", str(small_envelope(1)), "--samples", "1", "--generations", "1",
                   "--population", "3", "--config", str(config), "--write", "--plot", str(tmp_path / "p.png"),
                   "--json"])
    captured = capsys.readouterr()
    assert status == 0
    result = json.loads(captured.out)
    assert result["baseline"]["params"]["FF_G1"] == 0.75  # the drop-tower profile's G1
    assert result["baseline"]["params"]["TTC_SCALE"] == 1.0  # controller ttc: the table's scale is tuned too
    assert result["evaluated"] == 3 and result["pareto"]
    for point in result["pareto"]:
        assert set(point["objectives"]) == {"worst_lumbar_N", "worst_pelvis_g", "p_end_stop", "mean_stroke_margin_m"}
    assert result["chosen"] in [{"params": p["params"], "objectives": p["objectives"]} for p in result["pareto"]]
    assert (tmp_path / "p.png").is_file()
    written = (config / "params.toml").read_text()
    assert (REPO / "config/params.toml").read_text() == before_repo
    assert "--- " in captured.err and "+default" in captured.err
    chosen = result["chosen"]["params"]
    from mrseat.paramschema import load_params
    defaults = {p.name: p.default for p in load_params(config)}
    for name, value in chosen.items():
        assert defaults[name] == pytest.approx(value, rel=1e-6), name
    assert written != before_repo or chosen == result["baseline"]["params"]
    # the drop-tower profile sets FF_G1/FF_G2, which would hide the new defaults in simulation: written there too
    from mrseat.config import load_named
    profile = load_named("controller/profiles.toml", config).sub("drop-tower")
    for name in ("FF_G1", "FF_G2"):
        assert profile.number(name) == pytest.approx(chosen[name], rel=1e-6), name
