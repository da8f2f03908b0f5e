"""Occupant identification: the base-motion pulse in the compiled plant against the numpy kernel (1e-12), the
recovery of a known occupant from 1%-noise data (responses near the noise-free truth, far below the stock
model's), the CLI's contract and the occupant file every tool accepts."""
from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from mrseat.cli import main
from mrseat.config import REPO_ROOT
from mrseat.identify import occupant as oc, synthetic
from mrseat.physics import native
from mrseat.physics.integrate import rk4_step
from mrseat.physics.occupant import load_occupant
from mrseat.physics.pulse import BaseMotion

START = load_occupant("50th-male")
TRUTH = synthetic.perturbed(START)


@pytest.mark.parametrize("name", ["50th-male", "patil-50th", "liu-50th"])
def test_base_motion_in_the_compiled_plant_equals_numpy(name):
    _, clean = synthetic.occupant_record(TRUTH, duration_s=0.03, step_s=1e-4)
    problem = oc.problem_for(clean, START)
    rng = np.random.default_rng(3)
    table = problem.system.pulse.accel_table_ms2 + rng.standard_normal(problem.n) * 5.0
    system = replace(problem.system, occupant=load_occupant(name), pulse=BaseMotion(table, 1e-4))
    n, dt = system.n_state, 3.3e-5  # off the table's grid: the interpolation is exercised
    state = np.zeros((n + native.COIL_STATES, 1))
    kernel = system.kernel()
    y = state.copy()
    for k in range(60):
        y, _ = rk4_step(lambda t, Y: (np.vstack([kernel.rates(t, Y[:n], 0.0)[0], np.zeros((2, 1))]), None),
                        k * dt, y, dt)
    mine = state.copy()
    native.tick(native.pack(system), 0.0, native.ActuatedState(mine, n), 60, dt, 0.0, 1)
    np.testing.assert_allclose(mine[:n], y[:n], rtol=1e-12, atol=1e-12 * np.max(np.abs(y[:n])))
    nb = system.n_bodies
    assert mine[0, 0] == mine[2 * nb, 0] and mine[nb, 0] == mine[2 * nb + 1, 0]  # the seat rides the base


def test_the_fast_objective_equals_simulating_the_occupant():
    noisy, _ = synthetic.occupant_record(TRUTH, duration_s=0.05, noise=0.01, seed=2)
    problem = oc.problem_for(noisy, START)
    x = problem.vector(TRUTH)
    assert problem(x) == pytest.approx(float(np.sum(problem.errors(problem.simulate(TRUTH)))), rel=1e-12)
    occupant = problem.occupant_of(x, "again")
    np.testing.assert_allclose(problem.simulate(occupant), problem.simulate(TRUTH), rtol=1e-12, atol=1e-9)


@pytest.mark.slow  # a small differential evolution, ~12 s
def test_recovery_from_one_per_cent_noise():
    noisy, clean = synthetic.occupant_record(TRUTH, duration_s=0.15, noise=0.01, seed=1)
    problem = oc.problem_for(noisy, START)
    fit = oc.fit(problem, seed=1, maxiter=10, popsize=5, polish_evaluations=2000)
    truth_problem = oc.problem_for(clean, START)
    fitted = oc.table(truth_problem, fit.responses)  # against the noise-free truth
    stock = oc.table(truth_problem, truth_problem.simulate(START))
    for key in oc.CHANNELS:
        assert fitted[key] < 0.015, (key, fitted)  # ~1% of the peak, RMS
        assert fitted[key] < 0.1 * stock[key], (key, fitted, stock)
    lo, hi = np.array(problem.bounds).T
    assert np.all(fit.x >= lo - 1e-12) and np.all(fit.x <= hi + 1e-12)


def test_cli_contract_writes_an_occupant_every_tool_accepts(tmp_path, capsys):
    config = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", config)
    noisy, _ = synthetic.occupant_record(TRUTH, duration_s=0.06, step_s=2e-4, noise=0.01, seed=3)
    csv = synthetic.write_csv(tmp_path / "dummy.csv", noisy, "occupant")
    out = config / "occupants" / "fitted.toml"
    plot = tmp_path / "fit.png"
    assert main(["identify", "occupant", "--data", str(csv), "--seed", "2", "--maxiter", "2", "--popsize", "2",
                 "--polish", "50", "--out", str(out), "--plot", str(plot), "--config", str(config), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["error"]) == {"pelvis", "lumbar", "chest", "head"}
    assert set(result["stock"]) == {"50th-male", "liu-50th", "patil-50th"}
    assert result["objective"] > 0.0 and len(result["masses_kg"]) == 4 and plot.stat().st_size > 0
    text = out.read_text()
    for item in ("data SHA-256", str(csv), "objective", "seed: 2"):
        assert item in text
    loaded = load_occupant("fitted", config)
    np.testing.assert_allclose(loaded.masses_kg, result["masses_kg"], rtol=1e-5)
    assert main(["sim", "--scenario", "sink-rate", "--occupant", "fitted", "--config", str(config), "--json"]) == 0
