"""design/model.py and `mrseat design evaluate`: the terms are the BPM's, bad input exits 2 naming the flag."""
from __future__ import annotations

import json

import numpy as np
import pytest

from mrseat.cli import main
from mrseat.config import load_named
from mrseat.design.model import evaluate, forces, geometry
from mrseat.physics.bpm import bpm_from
from mrseat.units import INCH

BUILT = {"--coils": "5", "--active-length": str(1.2 * INCH), "--coil-length": str(0.4 * INCH), "--gap": "0.0026",
         "--coil-gap": "0.0026", "--bore": str(2.414 * INCH)}


def argv(**changes):
    flags = dict(BUILT, **{k.replace("_", "-"): v for k, v in changes.items()})
    return ["design", "evaluate", *[x for kv in flags.items() for x in kv], "--json"]


def run(capsys, *args):
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse's own range checks
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_evaluate_is_the_bpm_of_the_built_device(capsys):
    """The built device's file and the evaluate verb give the same F_V (plain and modified) and F_MR."""
    code, out, _ = run(capsys, *argv(**{"--turns": "295"}))
    assert code == 0
    record = json.loads(out)
    for key in ("F_V_N", "F_MR_N", "dynamic_range", "current_A", "piston_length_m", "pressure_drops_Pa", "inputs"):
        assert key in record
    section = load_named("absorbers/built.toml").sub("bpm")
    plain, modified = bpm_from(section, False), bpm_from(section, True)
    assert record["F_V_N"] == pytest.approx(float(plain.viscous_force_N(8.0)), rel=1e-12)
    assert record["F_V_modified_N"] == pytest.approx(float(modified.viscous_force_N(8.0)), rel=1e-12)
    assert record["F_MR_N"] == pytest.approx(plain.yield_force_at_stress_N(45e3), rel=1e-12)
    drops = record["pressure_drops_Pa"]["plain"]
    assert drops["total"] == pytest.approx(sum(v for k, v in drops.items() if k != "total"), rel=1e-12)
    assert record["F_V_N"] == pytest.approx(drops["total"] * record["piston_area_m2"], rel=1e-12)
    # the current for 45 kPa through the built device's circuit at its 295 turns
    assert record["current_A"] == pytest.approx(float(plain.circuit.current_for_fluid_field_A(plain.geometry, 200e3)))
    assert record["piston_length_m"] == pytest.approx(5 * 1.6 * INCH)


def test_current_drives_the_yield_through_the_circuit(capsys):
    """--current: F_MR from N I -> H_f -> tau(H); at the operating current it equals the 45 kPa figure."""
    _, out, _ = run(capsys, *argv())
    at_stress = json.loads(out)
    _, out, _ = run(capsys, *argv(**{"--current": repr(at_stress["current_A"])}))
    at_current = json.loads(out)
    assert at_current["F_MR_N"] == pytest.approx(at_stress["F_MR_N"], rel=1e-9)
    _, out, _ = run(capsys, *argv(**{"--current": repr(0.5 * at_stress["current_A"])}))
    assert json.loads(out)["F_MR_N"] < at_stress["F_MR_N"]


def test_vectorised_geometry_equals_one_at_a_time(basis):
    gaps = np.linspace(1e-3, 5e-3, 7)
    many = forces(basis, geometry(4, basis, 0.03, 0.015, gaps, np.full(7, 5e-3), 0.08), 8.0, modified=True)
    for i, gap in enumerate(gaps):
        one = forces(basis, geometry(4, basis, 0.03, 0.015, float(gap), 5e-3, 0.08), 8.0, modified=True)
        assert float(many[0][i]) == pytest.approx(float(one[0]), rel=1e-12)
        assert float(many[1][i]) == pytest.approx(float(one[1]), rel=1e-12)
    record = evaluate(basis, geometry(4, basis, 0.03, 0.015, 3e-3, 5e-3, 0.08), 400, 8.0)
    assert record["pressure_drops_Pa"]["plain"]["stage_minor_losses"] > 0.0  # d < d_c: a real step


@pytest.mark.parametrize("change, flag", [
    ({"--active-length": str(1.3 * INCH)}, "--active-length"),
    ({"--gap": "0.006", "--coil-gap": "0.006"}, "--gap"),
    ({"--gap": "0.004", "--coil-gap": "0.003"}, "--gap"),
    ({"--bore": str(1.9 * INCH)}, "--bore"),
    ({"--turns": "401"}, "--turns"),
    ({"--coils": "6"}, "--coils"),
    ({"--rod": "0.07"}, "--rod"),
    ({"--base-device": "nope"}, "--base-device"),
])
def test_bad_input_exits_2_naming_the_flag(capsys, change, flag):
    code, _, err = run(capsys, *argv(**change))
    assert code == 2
    assert flag in err and "Traceback" not in err
