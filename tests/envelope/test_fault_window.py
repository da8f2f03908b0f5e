"""An envelope's fault must be able to act in every drop: a [faults.NAME] start, or any fault_start its axis can
draw, at or past max_duration after the impact (config/plant.toml: no run lasts longer) is a ConfigError naming the
file, the key and the allowed range (exit 2 from `mrseat envelope run`, before any drop), with the bound of the
config tree the envelope runs on. The same validator refuses the same start from `mrseat sim --fault`."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from mrseat.cli import main
from mrseat.config import ConfigError
from mrseat.envelope.spec import load_envelope

REPO = Path(__file__).resolve().parents[2]
HEAD = ('[envelope]\nname = "f"\nscenario = "drop-tower"\ncontroller = "ttc"\nsampling = "monte-carlo"\n'
        'samples = 4\nseed = 1\n')
OPEN = '[faults.open]\nkind = "coil-open"\n'
AXIS = '[vary]\nfault = { dist = "list", values = ["none", "open"] }\n'


@pytest.mark.parametrize("body, key, words", [
    (HEAD + OPEN + 'start = "5 s"\n' + AXIS, "faults.open.start", "5 s is at or past the end of every run"),
    (HEAD + OPEN + 'start = "1 s"\n' + AXIS, "faults.open.start", "1 s is at or past the end of every run"),
    (HEAD + OPEN + AXIS + 'fault_start = { dist = "uniform", low = "0 ms", high = "2 s" }\n', "vary.fault_start",
     "its largest draw (its high, the axis limit unless given): 2 s is at or past"),
    (HEAD + OPEN + AXIS + 'fault_start = { dist = "normal", mean = "10 ms", sd = "5 ms" }\n', "vary.fault_start",
     "its largest draw (its high, the axis limit unless given): 10 s is at or past"),  # untruncated: the axis' limit, 10 s, is a draw it may make
    (HEAD + OPEN + AXIS + 'fault_start = { dist = "list", values = ["5 ms", "1.5 s"] }\n', "vary.fault_start",
     "1.5 s is at or past"),
    (HEAD + OPEN + AXIS + 'fault_start = "3 s"\n', "vary.fault_start", "3 s is at or past"),
])
def test_a_start_no_run_reaches_exits_2_naming_file_key_and_range(tmp_path, capsys, body, key, words):
    path = tmp_path / "late.toml"
    path.write_text(body)
    with pytest.raises(ConfigError) as caught:
        load_envelope(path)
    assert caught.value.key == key and words in caught.value.reason
    status = main(["envelope", "run", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2 and "Traceback" not in err
    assert str(path) in err and key in err and words in err, err
    assert "allowed [-10, 1) s from the impact" in err and "max_duration = 1 s" in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("body", [
    HEAD + OPEN + 'start = "0.9 s"\n' + AXIS,
    HEAD + OPEN + 'start = "-2 s"\n' + AXIS,  # from the run's first tick (faults.toml's idiom)
    HEAD + OPEN + AXIS + 'fault_start = { dist = "uniform", low = "-3 ms", high = "0.5 s" }\n',
    HEAD + OPEN + AXIS + 'fault_start = { dist = "normal", mean = "10 ms", sd = "5 ms", high = "50 ms" }\n',
])
def test_a_start_inside_the_run_is_accepted(tmp_path, body):
    path = tmp_path / "ok.toml"
    path.write_text(body)
    assert load_envelope(path).faults["open"].run_end_s == 1.0


def test_the_bound_is_the_plant_toml_of_the_config_the_envelope_runs_on(tmp_path):
    tree = tmp_path / "cfg"
    shutil.copytree(REPO / "config", tree)
    plant = tree / "plant.toml"
    shipped = plant.read_text()
    path = tmp_path / "env.toml"
    path.write_text(HEAD + OPEN + 'start = "1.5 s"\n' + AXIS)
    plant.write_text(shipped.replace('max_duration = "1.0 s"', 'max_duration = "2 s"'))
    assert load_envelope(path, tree).faults["open"].start_s == 1.5
    with pytest.raises(ConfigError, match=r"allowed \[-10, 1\) s"):
        load_envelope(path)  # the shipped config: 1 s
    plant.write_text(shipped.replace('max_duration = "1.0 s"', 'max_duration = "0.2 s"'))
    path.write_text(HEAD + OPEN + AXIS + 'fault_start = { dist = "uniform", low = "0 ms", high = "0.3 s" }\n')
    with pytest.raises(ConfigError) as caught:
        load_envelope(path, tree)
    assert caught.value.key == "vary.fault_start" and "allowed [-10, 0.2) s" in caught.value.reason
    assert str(plant) in caught.value.reason
