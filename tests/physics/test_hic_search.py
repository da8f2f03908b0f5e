"""injury.hic (the largest mean of each window length raised to the power) against the search of every score
it replaced, bit for bit: the value and the window."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import integrate

from mrseat.physics import injury


def per_lag_hic(accel_g: np.ndarray, dt: float, max_window_s: float) -> tuple[float, float, float]:
    """The reference: for every window length, the score of every start, the first largest kept; a longer
    window wins only with a strictly larger score."""
    velocity = integrate.cumulative_trapezoid(accel_g, dx=dt, initial=0.0)
    max_lag = min(math.floor(max_window_s / dt + 1e-9), accel_g.size - 1)
    best, start, lag_best = 0.0, 0, 0
    for lag in range(1, max_lag + 1):
        width_s = lag * dt
        score = width_s * np.maximum((velocity[lag:] - velocity[:-lag]) / width_s, 0.0) ** 2.5
        i = int(np.argmax(score))
        if score[i] > best:
            best, start, lag_best = float(score[i]), i, lag
    return best, start * dt, (start + lag_best) * dt


@settings(max_examples=150, deadline=None, derandomize=True)
@given(n=st.integers(1, 2500), seed=st.integers(0, 2**32 - 1), noise=st.floats(0.0, 50.0),
       peak=st.floats(-20.0, 80.0), width=st.floats(1.0, 500.0), decimals=st.sampled_from([None, 0, 1]),
       dt=st.sampled_from([1e-4, 5e-5, 1e-3]), window_s=st.sampled_from([0.015, 0.036, 0.0003]))
def test_block_search_equals_the_per_lag_search(n, seed, noise, peak, width, decimals, dt, window_s):
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    a = noise * rng.normal(size=n) + peak * np.exp(-(((k - rng.uniform(0, n)) / width) ** 2))
    if decimals is not None:
        a = np.round(a, decimals)  # plateaus: ties of means and windows
    assert injury.hic(a, dt, window_s) == per_lag_hic(a, dt, window_s)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_records_shorter_than_a_window(n):
    a = np.full(n, 30.0)
    assert injury.hic(a, 1e-4) == per_lag_hic(a, 1e-4, 0.015)


def test_a_mean_a_rounding_below_the_largest_with_the_same_score_keeps_the_earlier_window():
    """Two windows of one length whose means differ in the last place but score the same: the earlier wins."""
    a = np.array([52.58091038610753, 52.58091038610753, 52.58091038610755, 52.58091038610754])
    assert injury.hic(a, 1e-4, 1e-4) == per_lag_hic(a, 1e-4, 1e-4)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(level=st.floats(1.0, 200.0), steps=st.lists(st.integers(-3, 3), min_size=2, max_size=40),
       window_s=st.sampled_from([1e-4, 3e-4, 0.0015]))
def test_plateaus_a_few_ulps_apart(level, steps, window_s):
    """Signals on one level, each sample a few units in the last place off it: the ties of rounding."""
    a = np.array([level + s * np.spacing(level) for s in steps])
    assert injury.hic(a, 1e-4, window_s) == per_lag_hic(a, 1e-4, window_s)
