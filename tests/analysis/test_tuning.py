"""Tuning tools: the TTC lookup table and the force-feedback gains."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mrseat.analysis import gains
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import build
from mrseat.tuning.ttc_table import Grid, load_grid, read_table, solve_table, stored_table_path, table_key


@pytest.mark.parametrize("scenario", ["drop-tower", "sink-rate", "sled"])
def test_stored_ttc_tables_are_not_stale(scenario):
    """config/controller/ttc/<scenario>.toml was solved for today's device, stroke, grid and timing."""
    case = build(scenario)
    settings = load_step_settings()
    _, key = read_table(stored_table_path(scenario))
    assert key == table_key(case.system, case.stroke_m, settings, "rigid", 0.0, load_grid()), \
        f"run `mrseat tune ttc-table --scenario {scenario} --write` (and `mrseat codegen` for drop-tower)"


def test_product_table_is_the_drop_tower_table():
    from mrseat.config import config_dir

    product, _ = read_table(config_dir() / "controller" / "ttc_table.toml")
    drop_tower, _ = read_table(stored_table_path("drop-tower"))
    np.testing.assert_array_equal(product.current_A, drop_tower.current_A)


@pytest.mark.slow
def test_table_cells_land_at_the_end_of_the_stroke():
    """A small table: every feasible cell that needs a yield force reaches the stroke, and the current
    grows with the drop velocity and the mass."""
    case = build("drop-tower")
    grid = Grid(v0_min_m_s=2.0, v0_step_m_s=1.0, n_v=3, mass_min_kg=80.0, mass_step_kg=40.0, n_m=3)
    # The search reads only each candidate's largest stroke, and every candidate of these cells reaches it by
    # 0.28 s (the passive 2 m/s, 80 kg drop); the light-yield cells then rebound on the accumulator and never
    # settle, so 12 of the 15 runs went on to max_duration (1.0 s). Cut at 0.4 s the table is bit for bit the
    # same (checked 2026-12-17) in 37 % of the time; a cut before some peak would lower a reached stroke and fail
    # the rtol below: it cannot pass a wrong table.
    settings = replace(load_step_settings(), max_duration_s=0.4)
    table = solve_table(case.system, case.stroke_m, settings, grid)
    working = table.feasible & (table.yield_N > 0)
    assert working.any()
    np.testing.assert_allclose(table.stroke_m[working], case.stroke_m, rtol=2e-3)
    assert np.all(np.diff(table.current_A, axis=0) >= -1e-9) and np.all(np.diff(table.current_A, axis=1) >= -1e-9)


def test_gain_objective_prefers_the_flat_load():
    flat = gains.drop_objective(np.linspace(0, 0.05, 501), np.full(501, 9000.0), 9000.0, 0.05, False)
    wavy_load = 9000.0 * (1 + 0.1 * np.sin(np.linspace(0, 0.05, 501) * 2 * np.pi * 200))
    wavy = gains.drop_objective(np.linspace(0, 0.05, 501), wavy_load, 9000.0, 0.05, False)
    assert flat[0] == pytest.approx(0.0) and wavy[0] > 0.1 and wavy[3] > 1.0


def test_tune_gains_ranks_the_grid():
    settings = load_step_settings()
    cases = [("drop-tower", {"payload_mass": 154.22, "drop_height": 1.524})]
    best, table = gains.tune(cases, settings, g1_grid=(0.75,), g2_grid=(1.5, 100.0))
    assert len(table) == 2 and best.objective == min(s.objective for s in table)
    assert all(np.isfinite(s.objective) for s in table)
