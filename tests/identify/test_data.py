"""Readers and refusals of identification data: CSV (unit suffixes), ISO-MME (codes, units, J211 signs), a SIL
trace.csv; bad data exits 2 naming the file, the column and why."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mrseat.cli import main
from mrseat.identify import data, synthetic
from mrseat.physics.occupant import load_occupant
from mrseat.units import G

FIXTURE = Path(__file__).parent / "fixtures" / "isomme" / "SYNTH01.mme"
HEADER = "t_s,velocity_m_s,current_A,force_N"


def _rows(n: int = 20) -> list[str]:
    return [f"{i * 1e-3},{1.0 + 0.1 * i},{i % 3},{1000.0 + i}" for i in range(n)]


def _write(tmp_path: Path, lines: list[str], name: str = "d.csv") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def test_iso_mme_fixture_is_read_with_units_and_signs():
    truth = synthetic.perturbed(load_occupant("50th-male"))
    _, clean = synthetic.occupant_record(truth, duration_s=0.08, step_s=1e-3)
    record = data.read(FIXTURE, "occupant")
    assert record.source == "iso-mme" and record.n == clean.n
    np.testing.assert_allclose(record.t_s, clean.t_s, atol=1e-12)
    for name in data.KINDS["occupant"]:  # g -> m/s^2, kN -> N, J211 +Z down -> up positive
        np.testing.assert_allclose(record[name], clean[name], rtol=1e-7, atol=1e-7 * np.max(np.abs(clean[name])))
    assert np.max(record["seat_accel_m_s2"]) == pytest.approx(15.0 * G, rel=1e-3)  # up positive


def test_iso_mme_missing_channel_is_named(tmp_path):
    import shutil

    copy = tmp_path / "mme"
    shutil.copytree(FIXTURE.parent, copy)
    (copy / "Channel" / "SYNTH01.005").unlink()
    with pytest.raises(data.DataError, match="lumbar_N.*LUSP"):
        data.read(copy / "SYNTH01.mme", "occupant")


def test_unit_suffixes_are_converted(tmp_path):
    path = _write(tmp_path, ["t_ms,velocity_mm_s,current_A,force_kN,extra"] +
                  [f"{i},{1000.0 + i},{i % 3},{1.5},{7}" for i in range(20)])
    record = data.read(path, "empirical")
    assert record.t_s[1] == pytest.approx(1e-3)
    assert record["velocity_m_s"][0] == pytest.approx(1.0)
    assert record["force_N"][0] == pytest.approx(1500.0)


def test_trace_csv_of_a_sil_campaign_is_read(tmp_path):
    from mrseat.results import TRACE_COLUMNS, write_csv

    t = np.arange(100) * 1e-4
    signals = {name: np.sin(t * 50 + k) + 2.0 for k, name in enumerate(TRACE_COLUMNS)}
    path = write_csv(tmp_path / "trace.csv", t, signals)
    emp = data.read(path, "empirical")
    assert emp.source == "trace.csv"
    np.testing.assert_allclose(emp["velocity_m_s"], -signals["rel_velocity_m_s"], rtol=1e-5)
    occ = data.read(path, "occupant")
    np.testing.assert_allclose(occ["head_accel_m_s2"], signals["head_accel_ms2"], rtol=1e-5)
    cyc = data.read(path, "cyclic")
    np.testing.assert_allclose(cyc["force_N"], signals["damper_N"] + signals["accumulator_N"], rtol=1e-5)


BAD = {
    "missing column": ([HEADER.replace(",force_N", "")] + [r.rsplit(",", 1)[0] for r in _rows()], "force_N",
                       "missing"),
    "misnamed column": ([HEADER.replace("force_N", "force_lbs")] + _rows(), "force_N", "unit suffix"),
    "NaN": ([HEADER] + _rows()[:5] + ["0.0051,1.0,1,nan"] + _rows()[6:], "force_N", "non-finite"),
    "inf": ([HEADER] + _rows()[:5] + ["0.0051,inf,1,1000"] + _rows()[6:], "velocity_m_s", "non-finite"),
    "non-monotonic time": ([HEADER] + _rows()[:5] + ["0.001,1.0,1,1000"] + _rows()[6:], "t_s", "does not increase"),
    "all-zero channel": ([HEADER] + [f"{i * 1e-3},{1.0 + i},0,{1.0}" for i in range(20)], "current_A", "all zero"),
    "too few samples": ([HEADER] + _rows(4), "t_s", "needs at least"),
    "not a number": ([HEADER] + _rows()[:3] + ["0.0031,fast,1,1000"] + _rows()[4:], "velocity_m_s", "not a number"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_data_exits_2_with_file_column_and_why(case, tmp_path, capsys):
    lines, column, why = BAD[case]
    path = _write(tmp_path, lines)
    assert main(["identify", "absorber", "--data", str(path), "--form", "empirical"]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and repr(column) in err and why in err and "Traceback" not in err


def _occupant_csv(tmp_path: Path, seat: np.ndarray, name: str = "o.csv") -> Path:
    t = np.arange(seat.size) * 1e-4
    lines = ["t_s," + ",".join(data.KINDS["occupant"])]
    lines += [f"{t[i]},{seat[i]},1,2,3,4" for i in range(seat.size)]
    return _write(tmp_path, lines, name)


def test_a_seat_channel_whose_integral_makes_no_sense_is_refused(tmp_path, capsys):
    # 15 g given as a constant 147 m/s^2 for 0.3 s: 44 m/s, no seat test
    path = _occupant_csv(tmp_path, np.full(3000, 147.0))
    out = tmp_path / "x.toml"
    assert main(["identify", "occupant", "--data", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "'seat_accel_m_s2'" in err and "m/s" in err and "unit" in err
    assert not out.exists()


def test_a_start_model_that_is_not_the_proposed_one_is_refused(tmp_path, capsys):
    path = _occupant_csv(tmp_path, np.sin(np.arange(600) * 0.01))
    assert main(["identify", "occupant", "--data", str(path), "--start", "liu-50th",
                 "--out", str(tmp_path / "x.toml")]) == 2
    assert "--start liu-50th" in capsys.readouterr().err
