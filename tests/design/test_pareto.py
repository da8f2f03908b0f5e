"""The epsilon-constraint front: the published structure, monotone fronts, F_V <= eps, the CLI's outputs."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from mrseat.cli import main
from mrseat.design.model import BOUNDS
from mrseat.design.pareto import Problem, integer_turns, pareto_front, solve
from mrseat.units import INCH

LA_HI, LC_LO = BOUNDS["active_length_m"][1], BOUNDS["coil_length_m"][0]


def run(capsys, *args):
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("limit, gap_mm", [(None, 5.0), (4.04, 3.5)])
def test_published_structure_at_15_kN(basis, limit, gap_mm):
    """L_a and N at their upper bounds, L_c at its lower bound, d = d_c, the bore shrinking from 3 to 5 coils; no
    current limit: d = d_c = 5 mm (the bound); a 4.04 A limit: d = d_c = 3.5 mm, the published gap."""
    points = [solve(Problem(basis, n, 15_000.0, current_limit_A=limit)) for n in (3, 4, 5)]
    for p in points:
        assert p["active_length_m"] == pytest.approx(LA_HI, rel=1e-6)
        assert p["coil_length_m"] == pytest.approx(LC_LO, rel=1e-6)
        assert p["turns"] == 400
        assert p["gap_m"] == pytest.approx(p["coil_gap_m"], rel=1e-4)
        assert p["gap_m"] * 1e3 == pytest.approx(gap_mm, abs=0.02)
        assert p["F_V_N"] <= 15_000.0
        if limit is not None:
            assert p["current_A"] <= limit
    bores = [p["bore_m"] for p in points]
    assert bores[0] > bores[1] > bores[2]
    assert all(2.9 * INCH < b < 4.2 * INCH for b in bores)


def test_fronts_grow_with_eps_and_with_coils(basis):
    eps = [12_000.0, 13_500.0, 15_000.0, 16_500.0, 18_000.0]
    fronts = pareto_front(basis, (3, 4, 5), eps, current_limit_A=4.0, starts=25)
    for points in fronts.values():
        assert [p["eps_N"] for p in points] == eps
        values = [p["F_MR_N"] for p in points]
        assert all(b > a for a, b in zip(values, values[1:], strict=False))
        assert all(p["F_V_N"] <= p["eps_N"] for p in points)
        assert all(p["gap_m"] <= p["coil_gap_m"] for p in points)
    for i in range(len(eps)):
        assert fronts["3"][i]["F_MR_N"] < fronts["4"][i]["F_MR_N"] < fronts["5"][i]["F_MR_N"]


def test_a_current_limit_costs_yield_force(basis):
    free = solve(Problem(basis, 5, 15_000.0))
    limited = solve(Problem(basis, 5, 15_000.0, current_limit_A=4.0))
    assert limited["F_MR_N"] < free["F_MR_N"]
    assert free["current_A"] > 4.0 >= limited["current_A"]


def test_integer_turns_keep_the_current_within_the_limit():
    assert integer_turns(1600.0, None) == 400
    assert integer_turns(1600.0, 4.0) == 400
    with pytest.raises(ValueError, match="--current-limit"):
        integer_turns(1600.0, 3.9)


def test_pareto_cli_json_csv_plot(capsys, tmp_path):
    code, out, err = run(capsys, "design", "pareto", "--coils", "3,5", "--eps-min", "14000", "--eps-max", "15000",
                         "--eps-step", "500", "--starts", "5", "--json", "--csv", str(tmp_path / "f.csv"),
                         "--plot", str(tmp_path / "f.png"))
    assert code == 0, err
    record = json.loads(out)
    assert set(record["fronts"]) == {"3", "5"}
    keys = {"eps_N", "F_MR_N", "F_V_N", "active_length_m", "coil_length_m", "gap_m", "coil_gap_m", "bore_m", "rod_m",
            "turns", "current_A"}
    for points in record["fronts"].values():
        assert [p["eps_N"] for p in points] == [14_000.0, 14_500.0, 15_000.0]
        assert all(keys <= set(p) for p in points)
    rows = list(csv.DictReader((tmp_path / "f.csv").open()))
    assert len(rows) == 6 and {r["coils"] for r in rows} == {"3", "5"}
    assert (tmp_path / "f.png").stat().st_size > 10_000


@pytest.mark.parametrize("args, flag", [
    (("--eps-min", "16000", "--eps-max", "15000"), "--eps-min"),
    (("--coils", "3,6"), "--coils"),
    (("--eps-step", "0"), "--eps-step"),
    (("--write-device", "x", "--coils", "3,4"), "--write-device"),
    (("--at-eps", "15000"), "--at-eps"),
    (("--rod", "0.3"), "--rod"),
    (("--base-device", "nope"), "--base-device"),
    (("--plot", "f.txt"), "--plot"),
])
def test_pareto_bad_input_exits_2(capsys, args, flag):
    code, _, err = run(capsys, "design", "pareto", "--starts", "1", "--eps-min", "15000", "--eps-max", "15000",
                       *args)
    assert code == 2
    assert flag in err and "Traceback" not in err


def test_front_is_the_same_on_one_and_two_workers(basis):
    """Batch work never depends on the worker count: in this process and on a 2-worker LocalCluster the front is
    bit-identical (each task runs on one BLAS thread everywhere: mrseat.batch)."""
    eps = np.array([13000.0, 16000.0])
    one = pareto_front(basis, coils=(4,), eps_N=eps, starts=4, workers=1)
    two = pareto_front(basis, coils=(4,), eps_N=eps, starts=4, workers=2)
    assert one == two
