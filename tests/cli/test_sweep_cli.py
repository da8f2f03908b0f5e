"""`mrseat sweep`: a v0 x mass grid in one batched call; JSON and CSV, the same numbers as sink_rate_sweep, exit 2
on bad input naming the flag."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from mrseat.cli import main
from mrseat.physics.sweep import METRICS, rigid_closed_form_yield_N, sink_rate_sweep


def run_cli(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_sweep_json_and_csv_equal_the_batched_call(capsys, tmp_path):
    table = tmp_path / "out" / "sweep.csv"
    code, out, _ = run_cli(capsys, "sweep", "--v0", "6:9:2", "--mass", "60,90", "--json", "--csv", str(table))
    assert code == 0
    record = json.loads(out)
    assert record["drops"] == 4 and record["scenario"] == "sink-rate"
    assert record["inputs"]["v0_m_s"] == [6.0, 9.0] and record["inputs"]["body_mass_kg"] == [60.0, 90.0]
    assert record["inputs"]["yield"] == "closed-form" and record["inputs"]["target_fraction"] == 0.9
    per_drop = record["per_drop"]
    assert per_drop["v0_m_s"] == [6.0, 6.0, 9.0, 9.0] and per_drop["body_mass_kg"] == [60.0, 90.0, 60.0, 90.0]
    v0, mass = np.array(per_drop["v0_m_s"]), np.array(per_drop["body_mass_kg"])
    expected = sink_rate_sweep(mass, v0, rigid_closed_form_yield_N(mass, v0, target_fraction=0.9))
    for name in METRICS:
        assert np.array_equal(np.array(per_drop[name]), expected[name]), name
        if name != "settled":
            assert record["ranges"][name] == {"min": float(np.min(expected[name])),
                                              "max": float(np.max(expected[name]))}
    assert record["all_settled"] and record["over_stroke_drops"] == 0  # the closed form leaves 10% of the stroke
    rows = list(csv.DictReader(table.open()))
    assert len(rows) == 4 and set(rows[0]) == set(per_drop)
    assert float(rows[3]["stroke_m"]) == pytest.approx(per_drop["stroke_m"][3], rel=1e-8)


def test_a_constant_yield_over_strokes_the_heavy_fast_drop(capsys):
    code, out, _ = run_cli(capsys, "sweep", "--v0", "6,10", "--mass", "101", "--yield", "3000", "--json")
    assert code == 0
    record = json.loads(out)
    assert record["per_drop"]["yield_N"] == [3000.0, 3000.0]
    assert record["over_stroke_drops"] >= 1
    assert record["per_drop"]["stroke_m"][1] > record["per_drop"]["stroke_m"][0]


def test_summary_is_printed_without_json(capsys):
    code, out, _ = run_cli(capsys, "sweep", "--v0", "8", "--mass", "80")
    assert code == 0 and "1 drops" in out and "drops/min" in out and "HIC15" in out


@pytest.mark.parametrize("v0, mass", [("6:10:3", "60:100:3"), ("8", "80")])
def test_plot_maps_the_grid(capsys, tmp_path, v0, mass):
    plot = tmp_path / "maps" / "sweep.png"
    code, _, _ = run_cli(capsys, "sweep", "--v0", v0, "--mass", mass, "--yield", "5000", "--plot", str(plot))
    assert code == 0
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and plot.stat().st_size > 10_000


@pytest.mark.parametrize("argv, flag", [
    (["--v0", "0:5:3"], "--v0"),
    (["--v0", "8,40"], "--v0"),
    (["--v0", "a:b:c"], "--v0"),
    (["--mass", "80:90:0"], "--mass"),
    (["--mass", "80:90:1"], "--mass"),
    (["--v0", "5:10:100000000000"], "--v0"),
    (["--mass", "-5"], "--mass"),
    (["--yield", "-3"], "--yield"),
    (["--yield", "nan"], "--yield"),
    (["--yield", "lots"], "--yield"),
    (["--yield", "5000", "--target-fraction", "0.8"], "--target-fraction"),
    (["--target-fraction", "1.5"], "--target-fraction"),
    (["--stroke", "0"], "--stroke"),
    (["--seat-mass", "-1"], "--seat-mass"),
    (["--workers", "0"], "--workers"),
    (["--occupant", "liu-50th"], "--occupant"),
])
def test_bad_input_exits_2_naming_the_flag(capsys, argv, flag):
    code, out, err = run_cli(capsys, "sweep", "--v0", "8", "--mass", "80", *argv)
    assert code == 2 and out == ""
    assert flag in err
