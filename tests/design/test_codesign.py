"""Co-design over a small crash envelope: every design gets TTC-cc and CSLC results, a rank and a reason."""
from __future__ import annotations

import json

import pytest

from mrseat.cli import main
from mrseat.design.pareto import pareto_front


@pytest.mark.slow  # two designs x (a TTC-cc bisection + a CSLC run): about a minute on 2 shared cores
def test_codesign_ranks_designs_and_says_why(capsys, basis, tmp_path):
    fronts = pareto_front(basis, (3, 5), [15_000.0], current_limit_A=4.0, starts=5)
    front_file = tmp_path / "front.json"
    front_file.write_text(json.dumps({"fronts": fronts, "inputs": {"current_limit_A": 4.0, "model": "bpm"}}))
    code = main(["design", "codesign", "--front", str(front_file), "--envelope", "54.4,101.2/6,12", "--every", "1",
                 "--json", "--plot", str(tmp_path / "c.png")])
    out = capsys.readouterr()
    assert code == 0, out.err
    record = json.loads(out.out)
    assert len(record["designs"]) == 2
    assert [d["rank"] for d in record["designs"]] == [1, 2]
    for d in record["designs"]:
        for controller in ("ttc-cc", "cslc"):
            c = d["by_controller"][controller]
            assert c["worst_lumbar_N"] > 0.0 and 0.0 <= c["end_stop_fraction"] <= 1.0
        assert d["worst_lumbar_N"] == max(d["by_controller"][c]["worst_lumbar_N"] for c in ("ttc-cc", "cslc"))
    assert record["why"].startswith("build ")
    assert (tmp_path / "c.png").stat().st_size > 10_000


def test_codesign_refuses_a_foreign_front(capsys, tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text(json.dumps({"fronts": {"3": [{"eps_N": 1}]}}))
    code = main(["design", "codesign", "--front", str(bad), "--json"])
    assert code == 2 and "--front" in capsys.readouterr().err
