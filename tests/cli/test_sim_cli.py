"""The `mrseat sim` and `mrseat tune bingham` contract: JSON keys, exit status 2 on bad input, files written."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from mrseat.cli import main
from mrseat.results import SIM_JSON_KEYS as REQUIRED


def run_cli(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def all_finite(value) -> bool:
    if isinstance(value, dict):
        return all(all_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(all_finite(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


def test_sim_json_contract(capsys, tmp_path):
    plot, csv = tmp_path / "out" / "run.png", tmp_path / "run.csv"
    code, out, _ = run_cli(capsys, "sim", "--scenario", "sink-rate", "--v0", "8", "--controller", "cslc", "--json",
                           "--plot", str(plot), "--csv", str(csv))
    assert code == 0
    record = json.loads(out)
    for key in REQUIRED:
        assert key in record, key
    assert all_finite(record)
    assert record["inputs"]["v0_m_s"] == 8.0 and record["inputs"]["stroke_m"] == pytest.approx(16 * 0.0254)
    assert record["inputs"]["seat_mass_kg"] == 13.5 and record["inputs"]["absorber_model"] == "bpm"
    assert set(record["ais"]) == {"pelvis", "chest", "lumbar", "head"}
    assert plot.stat().st_size > 10_000 and plot.read_bytes()[:4] == b"\x89PNG"
    lines = csv.read_text().splitlines()
    assert lines[0].startswith("t_s,stroke_m") and len(lines) > 100


@pytest.mark.slow
def test_sim_ttc_reports_yield_force(capsys):
    code, out, _ = run_cli(capsys, "sim", "--scenario", "drop-tower", "--controller", "ttc-rc", "--json")
    record = json.loads(out)
    assert code == 0 and record["yield_force_N"] > 0 and record["inputs"]["absorber_model"] == "empirical"
    assert record["stroke_m"] == pytest.approx(7 * 0.0254, rel=0.01)


@pytest.mark.parametrize("argv, flag", [
    (["--scenario", "sink-rate", "--v0", "-3"], "--v0"),
    (["--scenario", "sink-rate", "--v0", "nan"], "--v0"),
    (["--scenario", "sink-rate", "--stroke", "0"], "--stroke"),
    (["--scenario", "sink-rate", "--seat-mass", "0"], "--seat-mass"),
    (["--scenario", "drop-tower", "--payload-mass", "-1"], "--payload-mass"),
    (["--scenario", "drop-tower", "--v0", "5"], "--v0"),
    (["--scenario", "sink-rate", "--pulse-g", "30"], "--pulse-g"),
    (["--scenario", "sink-rate", "--occupant", "50th-male", "--payload-mass", "80"], "--payload-mass"),
    (["--scenario", "sink-rate", "--controller", "cslc", "--current", "2"], "--current"),
    (["--scenario", "sink-rate", "--controller", "fixed-current"], "--current"),
    (["--scenario", "sink-rate", "--controller", "fixed-current", "--current", "9"], "--current"),
    (["--scenario", "sink-rate", "--device", "study", "--absorber-model", "empirical"], "empirical"),
    (["--scenario", "drop-tower", "--drop-height", "0.01"], "--drop-height"),
    (["--scenario", "drop-tower", "--mode", "firmware", "--set", "FF_G1=1000"], "--set"),
    (["--scenario", "drop-tower", "--mode", "firmware", "--set", "NOPE=1"], "--set"),
    (["--scenario", "drop-tower", "--mode", "firmware", "--set", "FF_G1"], "--set"),
    (["--scenario", "drop-tower", "--mode", "firmware", "--controller", "oc-cubic"], "--controller"),
    (["--scenario", "drop-tower", "--controller", "ttc"], "--controller"),
    (["--scenario", "drop-tower", "--impl", "c"], "--impl"),
])
def test_bad_input_exits_2_naming_the_flag(capsys, argv, flag):
    code, out, err = run_cli(capsys, "sim", *argv, "--json")
    assert code == 2
    assert flag in err and out == ""


def test_unknown_choice_exits_2():
    result = subprocess.run([sys.executable, "-m", "mrseat.cli", "sim", "--scenario", "moon"], capture_output=True,
                            text=True)
    assert result.returncode == 2 and "--scenario" in result.stderr


def test_tune_bingham_contract(capsys):
    code, out, _ = run_cli(capsys, "tune", "bingham", "--mass", "80", "--stroke", "0.3", "--damping", "500",
                           "--v0", "7", "--json")
    assert code == 0 and set(json.loads(out)) == {"bingham"}
    code, out, _ = run_cli(capsys, "tune", "bingham", "--mass", "80", "--stroke", "0.3", "--damping", "500",
                           "--v0", "7", "--spring", "20000", "--json")
    assert code == 0 and {"bingham_compression", "bingham_rebound"} <= set(json.loads(out))  # the contract


def test_tune_bingham_impossible_exits_2(capsys):
    code, out, err = run_cli(capsys, "tune", "bingham", "--mass", "80", "--stroke", "5", "--damping", "500",
                             "--v0", "7", "--json")
    assert code == 2 and "stroke" in err and out == ""


def test_absorber_curves(capsys, tmp_path):
    out_file = tmp_path / "curves.png"
    code, out, _ = run_cli(capsys, "absorber", "curves", "--device", "built", "--out", str(out_file))
    assert code == 0 and out_file.stat().st_size > 10_000
    assert "models" in json.loads(out)


def test_bad_config_names_file_and_key(capsys, tmp_path):
    import shutil

    from mrseat.config import config_dir

    shutil.copytree(config_dir(), tmp_path / "config")
    path = tmp_path / "config" / "scenarios" / "base" / "sink-rate.toml"
    path.write_text(path.read_text().replace('seat_mass = "13.5 kg"', 'seat_mass = "-13.5 kg"'))
    code, _, err = run_cli(capsys, "sim", "--scenario", "sink-rate", "--config", str(tmp_path / "config"))
    assert code == 2 and "sink-rate.toml" in err and "seat_mass" in err and "range" in err


def test_a_compiled_plant_that_cannot_be_built_is_a_clear_error(monkeypatch, capsys):
    """No C compiler (or a failing build): exit 1 with the reason, no traceback."""
    from mrseat.cli import main
    from mrseat.physics import native

    def no_compiler(build_dir=None):
        raise native.NativeError("the compiled plant needs a C compiler ('gcc' not found): apt-get install gcc")

    monkeypatch.setattr(native, "_LIB", None)
    monkeypatch.setattr(native, "library_path", no_compiler)
    code = main(["sim", "--scenario", "drop-tower", "--mode", "firmware", "--controller", "ttc", "--json"])
    err = capsys.readouterr().err
    assert code == 1
    assert "needs a C compiler" in err and "Traceback" not in err
