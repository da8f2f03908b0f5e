"""A design written as a device file, accepted end to end: design -> device -> curves, TTC table, firmware drop.
Devices are written into a temporary copy of config/ only."""
from __future__ import annotations

import json
import re

import pytest

from mrseat.cli import main
from mrseat.physics.absorber import device_names, load_device


def run(capsys, *args):
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture
def written(capsys, config_copy):
    code, out, err = run(capsys, "design", "pareto", "--coils", "5", "--eps-min", "15000", "--eps-max", "15000",
                         "--starts", "8", "--current-limit", "4.04", "--write-device", "designed5",
                         "--at-eps", "15000", "--config", str(config_copy), "--json")
    assert code == 0, err
    return config_copy, json.loads(out)


def test_written_device_loads_as_designed(written):
    config, record = written
    point = record["fronts"]["5"][0]
    assert "designed5" in device_names(config)
    device = load_device("designed5", None, config)
    assert device.model == "bpm"
    law = device.law
    assert law.geometry.bore_m == pytest.approx(point["bore_m"])
    assert float(law.viscous_force_N(8.0)) == pytest.approx(point["F_V_N"], rel=1e-6)  # the 1 cm/s table
    assert law.max_yield_force_N == pytest.approx(point["F_MR_N"], rel=1e-6)  # current_max = operating current
    assert law.max_current_A == pytest.approx(4.04)
    text = (config / "absorbers" / "designed5.toml").read_text()
    assert "carried over from built" in text


def test_device_refuses_overwrite_and_bad_names(capsys, written):
    config, _ = written
    base = ("design", "pareto", "--coils", "5", "--eps-min", "15000", "--eps-max", "15000", "--starts", "1",
            "--at-eps", "15000", "--config", str(config))
    code, _, err = run(capsys, *base, "--write-device", "designed5")
    assert code == 2 and "--overwrite" in err
    code, _, err = run(capsys, *base, "--write-device", "../evil")
    assert code == 2 and "--write-device" in err


@pytest.mark.slow  # curves, a small TTC table and a firmware drop
def test_written_device_in_every_tool(capsys, written, tmp_path):
    """absorber curves, the TTC table of a scenario on the device, and a firmware-mode drop. The copy's TTC grid is
    cut to the 3 x 2 cells around the drop (the full 19 x 17 solve takes minutes: the mechanism is the same)."""
    config, _ = written
    mode = config / "controller" / "firmware_mode.toml"
    text = mode.read_text()
    for key, value in (("v0_min", '"7 m/s"'), ("n_v", "3"), ("mass_min", '"80 kg"'), ("n_m", "2")):
        text = re.sub(rf"(?m)^{key} = .*$", f"{key} = {value}", text, count=1)
    mode.write_text(text)
    code, out, err = run(capsys, "absorber", "curves", "--device", "designed5", "--config", str(config),
                         "--out", str(tmp_path / "c.png"))
    assert code == 0, err
    code, out, err = run(capsys, "tune", "ttc-table", "--scenario", "sink-rate", "--device", "designed5",
                         "--config", str(config), "--json")
    assert code == 0, err
    table = json.loads(out)
    assert table["cells"] > 0 and table["max_current_A"] <= 4.04 + 1e-9
    code, out, err = run(capsys, "sim", "--scenario", "sink-rate", "--device", "designed5", "--mode", "firmware",
                         "--controller", "cslc", "--v0", "8", "--config", str(config), "--json")
    assert code in (0, 4), err  # 4: the run completed but its outcome is flagged (e.g. an end-stop strike)
    record = json.loads(out)
    assert record["inputs"]["device"] == "designed5"
