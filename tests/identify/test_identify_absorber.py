"""Absorber identification: coefficients from 1%-noise synthetic data come back within a few per cent, with
honest intervals; the cyclic law per level; --write-device makes a device every tool accepts."""
from __future__ import annotations

import json
import shutil

import pytest

from mrseat.cli import main
from mrseat.config import REPO_ROOT
from mrseat.identify import absorber, synthetic
from mrseat.physics.absorber import device_names, load_device


def test_empirical_recovery_within_a_few_per_cent():
    result = absorber.fit_empirical(synthetic.empirical_record(noise=0.01, seed=4), 100.0)
    for key, truth in synthetic.TRUTH_EMPIRICAL.items():
        assert result[key] == pytest.approx(truth, rel=0.03), key
        lo, hi = result["ci95"][key]
        assert lo < result[key] < hi and hi - lo < 0.1 * abs(truth)
    assert result["samples_used"] < result["samples"]  # the slow end (tanh < 0.999) is left out
    assert result["speed_threshold_m_s"] == pytest.approx(0.038, abs=1e-3)


def test_empirical_noise_free_is_exact_above_the_threshold():
    result = absorber.fit_empirical(synthetic.empirical_record(noise=0.0), 100.0)
    for key, truth in synthetic.TRUTH_EMPIRICAL.items():
        assert result[key] == pytest.approx(truth, rel=2e-3), key  # tanh >= 0.999 bias only


def test_cyclic_recovery_per_level():
    result = absorber.fit_cyclic(synthetic.cyclic_record(noise=0.01, seed=5))
    assert [lv["current_A"] for lv in result["levels"]] == [0.0, 1.0, 2.0]
    for lv, f0 in zip(result["levels"], (40.0, 2600.0, 5000.0), strict=True):
        assert lv["K_acc_N_per_m"] == pytest.approx(2.0e4, rel=0.05)
        assert lv["C_eq_N_s_per_m"] == pytest.approx(3.0e3, rel=0.05)
        assert lv["F_FR_plus_MR_N"] == pytest.approx(f0, abs=0.01 * 5000.0 + 0.02 * f0)
        assert 0.0 < lv["residual_push_N"] < 0.02 * 5000 * 3 and 0.0 < lv["residual_pull_N"] < 0.02 * 5000 * 3


@pytest.fixture
def config_copy(tmp_path):
    config = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", config)
    return config


def test_cli_contract_and_write_device(tmp_path, config_copy, capsys):
    csv = synthetic.write_csv(tmp_path / "emp.csv", synthetic.empirical_record(noise=0.01, seed=6), "empirical")
    assert main(["identify", "absorber", "--data", str(csv), "--form", "empirical", "--write-device", "fitted",
                 "--config", str(config_copy), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("viscous_quadratic_N_s2_per_m2", "viscous_linear_N_s_per_m", "yield_quadratic_N_per_A2",
                "yield_linear_N_per_A", "ci95", "residual_rms_N"):
        assert key in result
    assert "fitted" in device_names(config_copy)
    device = load_device("fitted", config=config_copy)
    assert device.law.yield_linear == pytest.approx(result["yield_linear_N_per_A"], rel=1e-6)
    assert "data SHA-256" in (config_copy / "absorbers" / "fitted.toml").read_text()
    assert not (REPO_ROOT / "config" / "absorbers" / "fitted.toml").exists()

    cyc = synthetic.write_csv(tmp_path / "cyc.csv", synthetic.cyclic_record(noise=0.01, seed=7), "cyclic")
    assert main(["identify", "absorber", "--data", str(cyc), "--form", "cyclic", "--write-device", "fitted",
                 "--config", str(config_copy), "--json"]) == 0
    levels = json.loads(capsys.readouterr().out)["levels"]
    assert set(levels[0]) >= {"current_A", "K_acc_N_per_m", "C_eq_N_s_per_m", "F_FR_plus_MR_N", "residual_push_N",
                              "residual_pull_N"}
    device = load_device("fitted", config=config_copy)
    assert device.accumulator_stiffness_N_per_m == pytest.approx(2.0e4, rel=0.05)
    assert device.seal_friction_N == pytest.approx(40.0, abs=60.0)
    assert device.law.yield_linear == pytest.approx(result["yield_linear_N_per_A"], rel=1e-6)  # kept


def test_write_device_refuses_a_shipped_device(tmp_path, config_copy, capsys):
    csv = synthetic.write_csv(tmp_path / "emp.csv", synthetic.empirical_record(), "empirical")
    assert main(["identify", "absorber", "--data", str(csv), "--form", "empirical", "--write-device", "built",
                 "--config", str(config_copy)]) == 2
    assert "not written by `mrseat identify`" in capsys.readouterr().err
