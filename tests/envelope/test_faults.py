"""Hardware faults as envelope axes: bad [faults.NAME] tables and fault axes exit 2 naming the file and the key; a
tiny fault envelope shows what each fault must (coil open: COIL_OPEN, supply sag: SUPPLY), its drops' windows are
the campaign's, --impl native is refused up front, a worst drop's printed replay (`mrseat sim ... --fault`) gives
that drop's metrics bit for bit, and the digest does not depend on the worker count."""
from __future__ import annotations

import csv
import json
import math
import shlex
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mrseat.analysis.hardware import FaultDef
from mrseat.cli import main
from mrseat.cli.sim import fault_option
from mrseat.control.core import FAULT_BITS
from mrseat.envelope import drop
from mrseat.envelope.run import drop_specs, run
from mrseat.envelope.spec import drop_inputs, load_envelope

REPO = Path(__file__).resolve().parents[2]

HEAD = ('[envelope]\nname = "f"\nscenario = "drop-tower"\ncontroller = "ttc"\nsampling = "monte-carlo"\n'
        'samples = 4\nseed = 1\n')
SAG = '[faults.sag]\nkind = "supply-sag"\nto = 0.4\n'
AXIS = '[vary]\nfault = { dist = "list", values = ["none", "sag"] }\n'

# the tiny fault envelope: one drop per fault (a grid over the fault axis), low and fast
TINY = """
[envelope]
name = "hw-tiny"
scenario = "drop-tower"
controller = "ttc"
sampling = "grid"
seed = 3

[faults.open]
kind = "coil-open"
start = "10 ms"

[faults.sag]
kind = "supply-sag"
to = 0.4
ramp = "5 ms"
start = "5 ms"

[faults.drift]
kind = "sensor-drift"
signal = "load_N"
offset = 0.03
reference = "60 kN"
start = "-2 s"

[vary]
payload_mass = "240 lb"
drop_height = "30 in"
fault = { dist = "list", values = ["none", "open", "sag", "drift"] }
"""


@pytest.mark.parametrize("body, key, words", [
    (HEAD + '[faults.x]\nkind = "lost-frames"\n' + AXIS.replace("sag", "x"), "faults.x.kind",
     "is not a hardware fault"),
    (HEAD + '[faults.x]\nkind = "coil-open"\nto = 0.5\n' + AXIS.replace("sag", "x"), "faults.x.to",
     "belongs to a supply-sag fault"),
    (HEAD + '[faults.sag]\nkind = "supply-sag"\nto = 1.5\n' + AXIS, "faults.sag.to", "[0, 1]"),
    (HEAD + '[faults.sag]\nkind = "supply-sag"\n' + AXIS, "faults.sag.to", "missing"),
    (HEAD + SAG + 'ramp = "20 s"\n' + AXIS, "faults.sag.ramp", "[0, 10]"),
    (HEAD + SAG + 'colour = 1\n' + AXIS, "faults.sag.colour", "unknown key"),
    (HEAD + '[faults.d]\nkind = "sensor-drift"\n' + AXIS.replace("sag", "d"), "faults.d.scale",
     "needs a scale error"),
    (HEAD + '[faults.d]\nkind = "sensor-drift"\noffset = 0.03\n' + AXIS.replace("sag", "d"), "faults.d.reference",
     "a nonzero offset is a load-cell drift"),
    (HEAD + '[faults.d]\nkind = "sensor-drift"\nsignal = "accel"\nscale = 0.1\n' + AXIS.replace("sag", "d"),
     "faults.d.signal", "is not one of"),
    (HEAD + '[faults.none]\nkind = "coil-open"\n' + AXIS, "faults.none", "value for no fault"),
    (HEAD + SAG + '[vary]\nfault = "none"\n', "faults.sag", "is not a value of the fault axis"),
    (HEAD + SAG + '[vary]\nfault = { dist = "list", values = ["none", "sap"] }\n', "vary.fault.values",
     "'sap' is not one of ['none', 'sag']"),
    (HEAD + SAG + '[vary]\nfault = { dist = "uniform", low = 0, high = 1 }\n', "vary.fault.dist",
     "faults are named"),
    (HEAD + SAG + AXIS + 'sag_to = { dist = "uniform", low = 0.1, high = 1.5 }\n', "vary.sag_to.high",
     "[0, 1]"),
    (HEAD + SAG + AXIS + 'fault_start = { dist = "uniform", low = "0 ms", high = "20 s" }\n',
     "vary.fault_start.high", "[-10, 10] s"),
    (HEAD + '[faults.o]\nkind = "coil-open"\n' + AXIS.replace("sag", "o") + 'sag_to = 0.5\n', "vary.sag_to",
     "acts on supply-sag faults"),
    (HEAD + '[vary]\nfault_start = "5 ms"\n', "vary.fault_start", "no fault axis"),
])
def test_bad_fault_tables_exit_2_naming_file_and_key(tmp_path, capsys, body, key, words):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    status = main(["envelope", "run", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2
    assert str(path) in err and key in err and words in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "out" / "results.json").exists()


def test_native_refuses_a_fault_axis_before_any_drop(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    status = main(["envelope", "run", str(path), "--impl", "native", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2
    assert "--impl" in err and "axis 'fault'" in err and "--impl c" in err and str(path) in err, err
    assert not (tmp_path / "out").exists()


def test_fault_axes_reach_each_drop_with_the_campaigns_window(tmp_path):
    path = tmp_path / "axes.toml"
    path.write_text(HEAD.replace("samples = 4", "samples = 64")
                    + '[faults.sag]\nkind = "supply-sag"\nramp = "5 ms"\n'
                    '[faults.drift]\nkind = "sensor-drift"\nsignal = "stroke_m"\nscale = 0.05\n'
                    '[vary]\nfault = { dist = "list", values = ["none", "sag", "drift"] }\n'
                    'fault_start = { dist = "uniform", low = "0 ms", high = "20 ms" }\n'
                    'sag_to = { dist = "uniform", low = 0.1, high = 1.0 }\n')
    env = load_envelope(path)
    specs = drop_specs(env, "c")
    assert {s.inputs["fault"] for s in specs} == {"none", "sag", "drift"}
    for spec in specs:
        if spec.inputs["fault"] == "none":
            assert spec.fault is None
            continue
        assert spec.fault is not None and spec.fault.start_s == spec.inputs["fault_start"]
        assert 0.0 <= spec.fault.start_s <= 0.02
        if spec.fault.kind == "supply-sag":
            assert spec.fault.to == spec.inputs["sag_to"] and 0.1 <= spec.fault.to <= 1.0
            assert spec.fault.ramp_s == 0.005
        else:  # sag_to does not act on a drift
            assert spec.fault.to == 1.0 and spec.fault.scale == 0.05
        # the window as the campaign's window_of puts it: the onset rounded to a control tick after the impact
        hw = spec.fault.hardware(1000, 5e-4)
        assert hw.first_tick == 1000 + round(spec.fault.start_s / 5e-4) and math.isinf(hw.end_tick)
        # the replay carries the drop's own fault (its axes applied), read back by sim's --fault to the same floats
        command, exact, missing = drop.replay_command(spec, None)
        assert exact and missing == []
        argv = shlex.split(command)
        assert replace(fault_option(argv[argv.index("--fault") + 1]), name=spec.fault.name) == spec.fault


def test_a_load_cell_offset_is_a_share_of_its_reference(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    specs = {s.inputs["fault"]: s for s in drop_specs(load_envelope(path), "c")}
    drift = specs["drift"].fault
    assert drift is not None
    hw = drift.hardware(2000, 5e-4)
    assert hw.drift_offset == pytest.approx(1800.0) and hw.first_tick == 0  # -2 s: from the first tick
    assert specs["sag"].fault is not None and specs["sag"].fault.hardware(2000, 5e-4).first_tick == 2010


def test_a_drift_of_neither_offset_nor_scale_still_replays():
    """Both drift axes may draw 0: the replay's table then says scale = 0.0, which --fault accepts."""
    fault = FaultDef("d", "sensor-drift", start_s=0.0123, signal="load_N", reference_N=6e4)
    back = fault_option(fault.campaign_table())
    assert back.kind == "sensor-drift" and back.scale == 0.0 and back.offset == 0.0 and back.start_s == 0.0123


def test_a_tiny_fault_envelope_shows_what_each_fault_must(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    out = tmp_path / "o"
    assert main(["envelope", "run", str(path), "--out", str(out), "--impl", "c", "--workers", "1", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["drops"] == 4 and summary["failed"] == 0
    with (out / "drops.csv").open() as handle:
        rows = {r["fault"]: r for r in csv.DictReader(handle)}
    assert set(rows) == {"none", "open", "sag", "drift"}
    codes = {name: int(r["fault_codes"]) for name, r in rows.items()}
    assert codes["none"] == 0 and rows["none"]["final_mode"] == "SETTLED"
    assert codes["open"] & FAULT_BITS["COIL_OPEN"] and rows["open"]["final_mode"] == "FAULT"
    assert codes["sag"] & FAULT_BITS["SUPPLY"] and not codes["sag"] & FAULT_BITS["COIL_OPEN"]
    assert codes["drift"] == 0  # a drift inside the load cell's range is no fault (faults.toml's expectation)
    groups = summary["by_fault"]
    assert list(groups) == ["none", "open", "sag", "drift"]
    assert groups["open"]["faults"] == {"COIL_OPEN": 1.0} and groups["none"]["faults"] == {}
    assert groups["sag"]["kind"] == "supply-sag" and groups["sag"]["drops"] == 1
    for g in groups.values():
        assert g["worst_pelvis_g"] > 0 and g["p_end_stop"] in (0.0, 1.0) and g["p_ais2_any"] in (0.0, 1.0)
    assert summary["envelope"]["faults"]["sag"] == {"kind": "supply-sag", "start_s": 0.005, "duration_s": None,
                                                    "to": 0.4, "ramp_s": 0.005}
    for worst in summary["worst"]:
        assert worst["replay_exact"] and worst["replay_missing"] == []
        if worst["inputs"]["fault"] == "none":
            assert "fault" not in worst and "--fault" not in worst["replay"]
        else:
            assert worst["fault"]["campaign_table"].startswith("{ kind = ")
            assert shlex.quote(worst["fault"]["campaign_table"]) in worst["replay"]
    report = (out / "report.md").read_text()
    assert "## Results by fault" in report and "| open | coil-open | 1 | 0 |" in report and "COIL_OPEN 1.00" in report
    # every faulted worst drop's printed replay, run through the CLI in this process: that drop's metrics, bit
    # for bit (the fault read back by --fault, placed from the replay's own impact tick)
    faulted = [w for w in summary["worst"] if w["inputs"]["fault"] != "none"]
    assert {w["inputs"]["fault"] for w in faulted} == {"open", "sag", "drift"}
    for worst in faulted:
        argv = shlex.split(worst["replay"])
        assert argv[:2] == ["mrseat", "sim"] and "--fault" in argv
        assert main(argv[1:]) in (0, 4)
        record = json.loads(capsys.readouterr().out)
        assert drop.row(None, record) == worst["metrics"], worst["inputs"]["fault"]  # type: ignore[arg-type]
        assert record["fault"]["kind"] == worst["fault"]["kind"]
        assert record["fault"]["start_s"] == worst["fault"]["start_s"]


def test_a_drop_whose_fault_the_axes_shaped_replays_bit_for_bit(tmp_path, capsys):
    """Sampled onsets, sag depth and short resistance (repr floats through the printed command and --fault), the
    drop height and the sensor noise (the replay's config tree): the replay gives the drop's metrics exactly."""
    path = tmp_path / "shaped.toml"
    path.write_text(HEAD.replace("monte-carlo", "latin-hypercube").replace("samples = 4", "samples = 2")
                    + '[faults.sag]\nkind = "supply-sag"\nramp = "5 ms"\n[faults.short]\nkind = "coil-short"\n'
                    '[vary]\npayload_mass = "240 lb"\n'
                    'drop_height = { dist = "uniform", low = "28 in", high = "34 in" }\n'
                    'load_noise = { dist = "uniform", low = "10 N", high = "30 N" }\n'
                    'fault = { dist = "list", values = ["sag", "short"] }\n'
                    'fault_start = { dist = "uniform", low = "-3 ms", high = "20 ms" }\n'
                    'sag_to = { dist = "uniform", low = 0.05, high = 0.5 }\n'
                    'short_resistance = { dist = "uniform", low = "0.2 ohm", high = "2 ohm" }\n')
    summary = run(load_envelope(path), tmp_path / "o", workers=1, report=False)
    assert summary["failed"] == 0 and {w["inputs"]["fault"] for w in summary["worst"]} == {"sag", "short"}
    for worst in summary["worst"]:
        assert worst["replay_exact"] and worst["replay_missing"] == []
        argv = shlex.split(worst["replay"])
        assert main(argv[1:]) in (0, 4)
        record = json.loads(capsys.readouterr().out)
        assert drop.row(None, record) == worst["metrics"]  # type: ignore[arg-type]
        start = worst["inputs"]["fault_start"]
        assert record["fault"]["start_s"] == start == worst["fault"]["start_s"]
        key = {"sag": "to", "short": "r_short_ohm"}[worst["inputs"]["fault"]]
        axis = {"sag": "sag_to", "short": "short_resistance"}[worst["inputs"]["fault"]]
        assert record["fault"][key] == worst["inputs"][axis]


def test_the_shipped_hardware_envelope_puts_a_quarter_of_the_drops_on_each_fault():
    env = load_envelope(REPO / "config/envelopes/drop_tower_hardware.toml")
    assert env.samples == 256 and env.controller == "ttc" and env.scenario == "drop-tower"
    inputs = drop_inputs(env)
    counts = {v: sum(d["fault"] == v for d in inputs) for v in env.fault_values()}
    assert counts == {"none": 64, "coil-open": 64, "supply-sag": 64, "load-cell-drift": 64}
    start = np.array([d["fault_start"] for d in inputs])
    to = np.array([d["sag_to"] for d in inputs])
    assert start.min() >= 0.0 and start.max() <= 0.02 and to.min() >= 0.1 and to.max() <= 1.0
    assert abs(inputs[0]["payload_mass"] - 240 * 0.45359237) < 1e-9
    specs = drop_specs(env, "c")
    assert all((s.fault is None) == (s.inputs["fault"] == "none") for s in specs)


@pytest.mark.slow
def test_fault_envelope_digest_equal_on_one_and_two_workers(tmp_path):
    path = tmp_path / "mc.toml"
    # latin hypercube: 6 drops stratified in sixths, so each of the three faults has two
    path.write_text(HEAD.replace("monte-carlo", "latin-hypercube").replace("samples = 4", "samples = 6") + SAG + '[faults.open]\nkind = "coil-open"\n'
                    '[vary]\npayload_mass = "240 lb"\n'
                    'drop_height = { dist = "uniform", low = "28 in", high = "34 in" }\n'
                    'fault = { dist = "list", values = ["none", "sag", "open"] }\n'
                    'fault_start = { dist = "uniform", low = "0 ms", high = "20 ms" }\n')
    env = load_envelope(path)
    assert sorted(d["fault"] for d in drop_inputs(env)) == ["none", "none", "open", "open", "sag", "sag"]
    one = run(env, tmp_path / "one", workers=1, chunk=1, report=False)
    two = run(env, tmp_path / "two", workers=2, chunk=1, report=False)
    assert one["failed"] == 0 and two["workers"] == 2
    assert two["digest"] == one["digest"]
    assert one["by_fault"] == two["by_fault"]
