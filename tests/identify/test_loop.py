"""The loop closes: synthetic drop-test data from known coefficients -> `identify absorber --write-device` ->
`tune ttc-table --device` -> `codegen` -> a firmware-mode drop with the new table uses 90-100% of the usable
stroke without an end-stop impact. All in a temporary copy of config/ (never the repository's).

The TTC grid of the copy is cut to the 3 x 2 cells around the drop-tower case (the full 19 x 17 solve takes
~2.5 min here); the firmware-mode drop reads the same stored table that codegen renders into the C table."""
from __future__ import annotations

import json
import re
import shutil

import pytest

from mrseat.cli import main
from mrseat.config import REPO_ROOT
from mrseat.identify import synthetic
from mrseat.tuning.ttc_table import read_table


@pytest.mark.slow
def test_identified_device_flows_to_the_firmware_table(tmp_path, capsys):
    config = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", config)
    mode = config / "controller" / "firmware_mode.toml"
    text = mode.read_text()
    for key, value in (("v0_min", '"2 m/s"'), ("n_v", "3"), ("mass_min", '"100 kg"'), ("n_m", "2")):
        text = re.sub(rf"(?m)^{key} = .*$", f"{key} = {value}", text, count=1)
    mode.write_text(text)
    csv = synthetic.write_csv(tmp_path / "drops.csv", synthetic.empirical_record(noise=0.01, seed=8), "empirical")
    assert main(["identify", "absorber", "--data", str(csv), "--form", "empirical", "--write-device", "identified",
                 "--config", str(config)]) == 0
    # The table search reads only each candidate's largest stroke, reached by 0.25 s in every run of these cells;
    # the light-yield cells then rebound on the accumulator and never settle, so 14 of its 15 runs went on to
    # max_duration (1.0 s). Solved with 0.4 s the table is bit for bit the same (checked 2026-12-17; only its
    # provenance key, a digest of the settings, differs) and the test takes half the time: keep the cut above
    # the latest peak. codegen and the drop run on the plant.toml as shipped.
    plant = config / "plant.toml"
    shipped = plant.read_text()
    cut, found = re.subn(r'(?m)^max_duration = .*$', 'max_duration = "0.4 s"', shipped, count=1)
    assert found == 1, "config/plant.toml has no max_duration line"
    plant.write_text(cut)
    assert main(["tune", "ttc-table", "--scenario", "drop-tower", "--device", "identified", "--write",
                 "--config", str(config), "--json"]) == 0
    plant.write_text(shipped)
    capsys.readouterr()
    table, _ = read_table(config / "controller" / "ttc_table.toml")
    assert table.provenance["device"] == "identified" and table.current_A.shape == (3, 2)
    gen = tmp_path / "gen"
    assert main(["codegen", "--config", str(config), "--out", str(gen)]) == 0
    capsys.readouterr()
    generated = "\n".join(p.read_text() for p in gen.glob("*lut*"))
    assert f"{table.current_A.max():.6g}"[:5] in generated  # the new table is in the firmware's C
    assert main(["sim", "--scenario", "drop-tower", "--mode", "firmware", "--controller", "ttc", "--device",
                 "identified", "--config", str(config), "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert 0.90 <= record["stroke_fraction"] <= 1.0, record["stroke_fraction"]
    assert record["end_stop_impact"] is False
    assert not (REPO_ROOT / "config" / "absorbers" / "identified.toml").exists()
