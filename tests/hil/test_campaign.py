"""Campaigns over CAN (issue 4): the files, the records, the report, replay, fault outcomes, bad input."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from mrseat.cli import main
from mrseat.config import ConfigError
from mrseat.results import SIM_JSON_KEYS
from mrseat_hil.campaign import load_campaign, run_campaign

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "config" / "scenarios"
RUN_KEYS = ("name", "scheme", "impl", "bus", "frames_sent", "frames_lost", "frames_corrupt", "fault_codes")

SMALL = """
[campaign]
name = "small"
description = "two short drops"
scenario = "drop-tower"

[defaults]
payload_mass = "340 lb"
drop_height = "35 in"

[matrix]
controller = ["ttc", "cslc"]

[expect]
final_mode = "SETTLED"
"""


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    root = tmp_path_factory.mktemp("campaign")
    path = root / "small.toml"
    path.write_text(SMALL)
    out = root / "out"
    code = main(["campaign", "run", str(path), "--impl", "python", "--out", str(out)])
    return code, out


def test_campaign_writes_results_records_logs_plots_and_report(small):
    code, out = small
    assert code == 0
    results = json.loads((out / "results.json").read_text())
    assert results["campaign"]["name"] == "small" and len(results["runs"]) == 2
    for rec in results["runs"]:
        for key in SIM_JSON_KEYS + RUN_KEYS:
            assert key in rec, key
        assert rec["expected_outcome_met"] is True
        assert rec["frames_lost"] == 0 and rec["frames_corrupt"] == 0 and rec["frames_sent"] > 1000
        run = out / rec["name"]
        for name in ("trace.csv", "ticks.csv", "can.blf", "plot.png", "record.json", "can.setup.json"):
            assert (run / name).stat().st_size > 0, name
    report = (out / "report.md").read_text()
    assert "| ttc | ttc |" in report and "ttc/plot.png" in report


def test_replay_reproduces_logged_commands_with_the_c_node(small, capsys):
    _, out = small
    capsys.readouterr()
    assert main(["campaign", "replay", str(out / "ttc" / "can.blf"), "--impl", "c", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["first_mismatch"] is None
    assert result["commands_matched"] == result["commands_logged"] > 1000
    assert result["frames"] > result["commands_logged"]


def test_replay_with_another_parameter_set_finds_the_first_mismatch(small, tmp_path, capsys):
    _, out = small
    setup = json.loads((out / "ttc" / "can.setup.json").read_text())
    setup["params"]["CUR_KP"] = setup["params"]["CUR_KP"] * 0.5
    changed = tmp_path / "setup.json"
    changed.write_text(json.dumps(setup))
    capsys.readouterr()
    code = main(["campaign", "replay", str(out / "ttc" / "can.blf"), "--impl", "python", "--setup", str(changed),
                 "--json"])
    result = json.loads(capsys.readouterr().out)
    assert code == 1 and result["first_mismatch"] is not None
    assert result["commands_matched"] < result["commands_logged"]


@pytest.mark.slow
def test_drop_tower_campaign_shows_spec_trends(tmp_path):
    """The README's main job: TTC and OC use 5.5-7.3 in with no end-stop impact, CSLC far less at low energy."""
    results = run_campaign(SCENARIOS / "drop_tower.toml", "c", "virtual", tmp_path, workers=2, progress=False)
    head = results["campaign"]
    assert head["errors"] == 0 and head["checks_passed"], head["checks"]
    assert head["expected_outcomes_met"] == head["expected_outcomes"] == 12
    for rec in results["runs"]:
        if rec["scheme"] in ("ttc", "oc"):
            assert 5.5 <= rec["stroke_m"] / 0.0254 <= 7.3 and not rec["end_stop_impact"]


@pytest.mark.slow
def test_fault_campaign_meets_every_expected_outcome(tmp_path):
    results = run_campaign(SCENARIOS / "faults.toml", "c", "virtual", tmp_path, workers=2, progress=False)
    failed = {r["name"]: r.get("outcome", r.get("error")) for r in results["runs"]
              if r.get("expected_outcome_met") is not True}
    assert not failed
    by_name = {r["name"]: r for r in results["runs"]}
    assert by_name["corrupt-sensors-crc"]["frames_corrupt"] > 0
    assert by_name["lost-sensors-burst"]["frames_lost"] > 0
    # issue 18: the hardware cases, each against the fault-free run of its scheme, and their tables in the report
    babble = by_name["babbling-node"]
    assert babble["controller_node"]["rx_ignored"] == babble["wire"]["babbled"] > 0
    assert by_name["coil-open"]["against_baseline"]["baseline"] == "baseline"
    assert by_name["coil-open"]["against_baseline"]["difference"]["stroke_m"] > 0.05  # the passive stroke
    assert by_name["load-cell-drift-oc"]["against_baseline"]["baseline"] == "baseline-oc"
    assert by_name["load-cell-drift-oc"]["sensor_error"]["load_N"] == pytest.approx(1800.0)
    report = (tmp_path / "report.md").read_text()
    assert "## Faults: detection, safe state, consequence" in report and "## Sensor drift" in report


@pytest.mark.parametrize("name", ["sled.toml", pytest.param("sink_rate.toml", marks=pytest.mark.slow)])
def test_other_campaigns_run_clean(name, tmp_path):
    """The sled and sink-rate campaigns (4-DOF occupants of three sizes): every run ends in a record, none is
    an error, and their checks pass (marked slow until the compiled plant made them ~10 s each)."""
    results = run_campaign(SCENARIOS / name, "c", "virtual", tmp_path, workers=2, progress=False)
    assert results["campaign"]["errors"] == 0
    assert results["campaign"]["checks_passed"] is not False
    assert all(math.isfinite(r["stroke_m"]) for r in results["runs"])


def test_every_shipped_campaign_loads():
    for path in sorted(SCENARIOS.glob("*.toml")):
        campaign = load_campaign(path)
        assert campaign.runs, path


def test_unknown_key_names_file_and_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(SMALL.replace('drop_height = "35 in"', 'drop_hieght = "35 in"'))
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    assert str(path) in str(err.value) and "drop_hieght" in str(err.value)


def test_input_out_of_range_names_the_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(SMALL.replace('"340 lb"', '"-3 lb"'))
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    assert "payload_mass" in str(err.value)


def test_cli_refuses_c_process_on_the_virtual_bus(tmp_path, capsys):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    assert main(["campaign", "run", str(path), "--impl", "c-process", "--out", str(tmp_path / "o")]) == 2
    assert "virtual bus" in capsys.readouterr().err


def test_cli_refuses_a_bad_bus_url(tmp_path, capsys):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    assert main(["campaign", "run", str(path), "--bus", "udp_multicast://239.0.0.1:5000"]) == 2
    assert "Accepted forms" in capsys.readouterr().err


def test_busload_default_schedule(capsys):
    assert main(["can", "busload", "--json"]) == 0
    load = json.loads(capsys.readouterr().out)
    assert load["frames_per_s"] == pytest.approx(5200.0)
    assert load["bus_load"] == pytest.approx(5200 * 135 / 1e6)
    assert load["bus_load"] <= 0.8


def test_busload_refuses_a_schedule_above_80_percent(tmp_path, capsys):
    path = tmp_path / "bus.toml"
    text = (REPO / "config" / "can" / "bus.toml").read_text().replace("SENSORS_AUX = 2", "SENSORS_AUX = 1")
    path.write_text(text)
    assert main(["can", "busload", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert "83.7%" in err and "80%" in err


def test_console_script_campaign_help():
    proc = subprocess.run([sys.executable, "-m", "mrseat.cli", "campaign", "run", "--help"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0 and "--workers" in proc.stdout
