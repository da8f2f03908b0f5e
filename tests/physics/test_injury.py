"""Injury metrics against analytic solutions, independent solvers and constructed signals."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st
from scipy import integrate, optimize, signal

from mrseat.config import ConfigError
from mrseat.physics import injury
from mrseat.units import G

OMEGA, ZETA = 52.9, 0.224


def half_sine(amplitude, duration_s, dt, total_s, start_s=0.0):
    t = np.arange(round(total_s / dt) + 1) * dt
    phase = (t - start_s) / duration_s
    return t, np.where((phase >= 0) & (phase <= 1), amplitude * np.sin(np.pi * phase), 0.0)


def square(level, duration_s, dt=1e-4, total_s=0.1, start_s=0.01):
    """A record of total_s with `level` held for exactly duration_s (a whole number of samples)."""
    n = round(total_s / dt)
    x = np.zeros(n)
    first = round(start_s / dt)
    x[first:first + round(duration_s / dt)] = level
    return np.arange(n) * dt, x


# --------------------------------------------------------------------------------------------
# HIC


def test_hic_of_a_short_half_sine_matches_the_analytic_optimum():
    amplitude_g, duration_s = 100.0, 0.003
    # Symmetric window of width w, x = pi w / (2T): HIC = (2 T x / pi) A^2.5 (sin x / x)^2.5,
    # greatest where d/dx [x^-1.5 sin^2.5 x] = 0, i.e. tan x = 5 x / 3.
    x = optimize.brentq(lambda x: math.tan(x) - 5 * x / 3, 0.5, 1.5)
    width_s = 2 * duration_s * x / math.pi
    expected = width_s * (amplitude_g * math.sin(x) / x) ** 2.5
    _, a = half_sine(amplitude_g, duration_s, 1e-5, 0.03, start_s=0.005)
    value, t1, t2 = injury.hic(a, 1e-5)
    assert value == pytest.approx(expected, rel=0.005)
    assert t2 - t1 == pytest.approx(width_s, abs=2e-5)
    assert (t1 + t2) / 2 == pytest.approx(0.005 + duration_s / 2, abs=1e-5)


def test_hic_of_a_long_half_sine_uses_the_centred_15_ms_window():
    amplitude_g, duration_s, window_s = 60.0, 0.036, 0.015
    mean_g = 2 * amplitude_g * duration_s / (math.pi * window_s) * math.sin(math.pi * window_s / (2 * duration_s))
    expected = window_s * mean_g ** 2.5
    _, a = half_sine(amplitude_g, duration_s, 1e-5, 0.036)
    value, t1, t2 = injury.hic(a, 1e-5, window_s)
    assert value == pytest.approx(expected, rel=0.005)
    assert (t1, t2) == pytest.approx((0.0105, 0.0255), abs=2e-5)


def test_hic_matches_a_brute_force_search_over_every_pair():
    rng = np.random.default_rng(7)
    dt, window_s = 1e-3, 0.015
    for _ in range(5):
        a = rng.normal(20.0, 30.0, size=60)
        v = integrate.cumulative_trapezoid(a, dx=dt, initial=0.0)
        best = 0.0
        for i in range(a.size):
            for j in range(i + 1, a.size):
                if (j - i) * dt <= window_s + 1e-12 and v[j] > v[i]:
                    best = max(best, (j - i) * dt * ((v[j] - v[i]) / ((j - i) * dt)) ** 2.5)
        assert injury.hic(a, dt, window_s)[0] == pytest.approx(best, rel=1e-12)


def test_hic_of_negative_or_zero_signals_is_zero():
    assert injury.hic(np.zeros(500), 1e-4) == (0.0, 0.0, 0.0)
    assert injury.hic(-np.abs(np.sin(np.arange(500) / 30.0)) * 80, 1e-4) == (0.0, 0.0, 0.0)


def test_hic_batched_equals_per_row():
    rng = np.random.default_rng(3)
    runs = rng.normal(10.0, 40.0, size=(4, 300))
    values, t1, t2 = injury.hic(runs, 1e-4)
    for k, row in enumerate(runs):
        assert (values[k], t1[k], t2[k]) == injury.hic(row, 1e-4)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-200, 200), min_size=2, max_size=80), st.floats(0.1, 20.0))
@example([-84.0, 0.0, 1e-6], 3.0)
def test_hic_is_non_negative_and_scales_as_amplitude_to_the_2_5(samples, scale):
    a = np.array(samples)
    value, t1, t2 = injury.hic(a, 5e-4)
    assert value >= 0.0 and 0.0 <= t1 <= t2
    scaled, s1, s2 = injury.hic(scale * a, 5e-4)
    # the window averages come from a cumulative integral, exact to ~eps x the signal's largest magnitude: so the
    # tolerance is relative to the HIC that magnitude would give, not to a HIC that cancellation made tiny
    # (hypothesis found [-84, 0, 1e-6]: a 1e-6 average after a -84 sample, off by 2e-8 of itself)
    floor = 1e-9 * 0.015 * (scale * float(np.max(np.abs(a))) / injury.G) ** 2.5
    assert scaled == pytest.approx(scale ** 2.5 * value, rel=1e-9, abs=max(floor, 1e-300))
    if value > 0:
        assert t2 - t1 <= 0.015 + 1e-12


# --------------------------------------------------------------------------------------------
# DRI


def test_dri_of_a_step_is_the_overshoot_formula():
    a0 = 15 * G
    expected = (a0 / G) * (1 + math.exp(-ZETA * math.pi / math.sqrt(1 - ZETA ** 2)))
    assert injury.dri(np.full(2000, a0), 1e-4) == pytest.approx(expected, rel=1e-5)


def test_dri_of_a_half_sine_matches_solve_ivp():
    amplitude, duration_s = 20 * G, 0.05
    t, a = half_sine(amplitude, duration_s, 1e-4, 0.3)

    def spine(time, state):
        accel = amplitude * math.sin(math.pi * time / duration_s) if time <= duration_s else 0.0
        return [state[1], accel - 2 * ZETA * OMEGA * state[1] - OMEGA ** 2 * state[0]]

    solution = integrate.solve_ivp(spine, (0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-10, atol=1e-13,
                                   max_step=1e-4)
    expected = OMEGA ** 2 * solution.y[0].max() / G
    assert injury.dri(a, 1e-4) == pytest.approx(expected, rel=1e-4)


@pytest.mark.parametrize("dt", [2e-4, 1e-5])
def test_spine_response_is_the_exact_piecewise_linear_solution(dt):
    """scipy.signal.lsim (linear interpolation) solves the same ODE exactly, one run at a time.

    At 100 kHz the poles sit within 5e-4 of z = 1; a second-order polynomial filter would be
    off by ~1e-6 there, so this also checks the recursion stays accurate at high rates.
    """
    rng = np.random.default_rng(11)
    t = np.arange(round(0.16 / dt)) * dt
    a = np.interp(t, np.arange(801) * 2e-4, np.cumsum(rng.normal(size=801)) * 5.0 + 30.0)  # a[0] != 0
    _, expected, _ = signal.lsim(([1.0], [1.0, 2 * ZETA * OMEGA, OMEGA ** 2]), a, t, interp=True)
    assert np.allclose(injury.spine_compression_m(a, dt), expected, rtol=0, atol=1e-10 * np.abs(expected).max())


def test_dri_batched_equals_per_row_and_ignores_downward_only_pulses():
    rng = np.random.default_rng(5)
    runs = rng.normal(0.0, 50.0, size=(3, 500))
    assert np.allclose(injury.dri(runs, 1e-4), [injury.dri(row, 1e-4) for row in runs], rtol=1e-12)
    _, down = half_sine(-10 * G, 0.02, 1e-4, 0.02)  # compression never goes positive
    assert injury.dri(down, 1e-4) == pytest.approx(0.0, abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-500, 500), min_size=2, max_size=200), st.floats(0.01, 100.0))
def test_dri_is_linear_in_amplitude(samples, scale):
    a = np.array(samples)
    assert injury.dri(scale * a, 1e-3) == pytest.approx(scale * injury.dri(a, 1e-3), rel=1e-9, abs=1e-12)


# --------------------------------------------------------------------------------------------
# Time above a level


def test_time_above_separates_contiguous_and_cumulative():
    x = np.zeros(100)
    x[10:20] = 5.0  # 10 samples
    x[30:50] = 5.0  # 20 samples
    x[60:65] = 1.0  # not above 2
    assert injury.time_above(x, 2.0, 1e-3) == pytest.approx((0.020, 0.030))
    assert injury.time_above(x, 5.0, 1e-3) == (0.0, 0.0)  # strictly above
    square_wave = np.where((np.arange(1000) // 50) % 2 == 0, 1.0, -1.0)  # 50 on, 50 off
    assert injury.time_above(square_wave, 0.0, 1e-4) == pytest.approx((0.005, 0.05))
    longest, total = injury.time_above(np.stack([x, -x]), 2.0, 1e-3)
    assert longest.tolist() == pytest.approx([0.020, 0.0]) and total.tolist() == pytest.approx([0.030, 0.0])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=1, max_size=200), st.floats(-10, 10), st.floats(0, 5))
def test_time_above_is_monotone_in_level(samples, level, step_up):
    x = np.array(samples)
    low_longest, low_total = injury.time_above(x, level, 1e-3)
    high_longest, high_total = injury.time_above(x, level + step_up, 1e-3)
    assert high_longest <= low_longest and high_total <= low_total and low_longest <= low_total


# --------------------------------------------------------------------------------------------
# Criteria and AIS


def test_criteria_file_holds_the_spec_thresholds():
    c = injury.load_criteria()
    assert c.time_above_method == "longest-contiguous"
    assert np.allclose([c.pelvis_minor_peak_ms2, c.pelvis_moderate_peak_ms2, c.pelvis_severe_level_ms2],
                       [15 * G, 18 * G, 23 * G])
    assert (c.pelvis_severe_duration_s, c.chest_low_duration_s, c.chest_high_duration_s) == (0.007, 0.007, 0.003)
    assert np.allclose([c.chest_low_level_ms2, c.chest_high_level_ms2], [40 * G, 60 * G])
    assert (c.lumbar_sustained_level_N, c.lumbar_sustained_duration_s, c.lumbar_peak_N) == (3800.0, 0.03, 6670.0)
    assert (c.hic_window_s, c.hic_moderate, c.hic_severe) == (0.015, 700.0, 1000.0)
    assert (c.dri_omega_rad_s, c.dri_zeta) == (OMEGA, ZETA)


def write_criteria(tmp_path, edit):
    """A config directory holding the shipped injury.toml changed by edit(text)."""
    shipped = Path(injury.load_criteria().source).read_text()
    (tmp_path / "criteria").mkdir()
    (tmp_path / "criteria" / "injury.toml").write_text(edit(shipped))
    return tmp_path


@pytest.mark.parametrize(("edit", "message"), [
    (lambda s: s.replace('severe_level = "23 g"', 'severe_level = "23 m"'),
     r"pelvis\.severe_level: .*acceleration"),
    (lambda s: s.replace('high_level = "60 g"\n', ''), r"chest\.high_level: missing"),
    (lambda s: s.replace('peak = "6.67 kN"', 'peak = "6.67 kN"\npeek = 1'), r"lumbar\.peek: unknown key"),
    (lambda s: s.replace('hic_severe = 1000', 'hic_severe = 500'), r"head\.hic_severe: must not be below"),
    (lambda s: s.replace('"longest-contiguous"   #', '"longest"   #'), r"time_above_method: 'longest'"),
])
def test_bad_criteria_name_the_file_and_key(tmp_path, edit, message):
    config = write_criteria(tmp_path, edit)
    with pytest.raises(ConfigError, match=message) as error:
        injury.load_criteria(config)
    assert str(config / "criteria" / "injury.toml") in str(error.value)


def quiet(total_s=0.1, dt=1e-4):
    return np.zeros(round(total_s / dt))


def assess(pelvis=None, chest=None, head=None, lumbar=None, seat=None, criteria=None):
    """assess() on a 100 ms, 10 kHz record; channels not given are zero."""
    channels = [quiet() if x is None else x for x in (pelvis, chest, head, lumbar, seat)]
    return injury.assess(np.arange(quiet().size) * 1e-4, *channels, criteria=criteria)


@pytest.mark.parametrize(("level_g", "duration_s", "ais"), [
    (14.0, 0.02, 0), (16.0, 0.001, 1), (18.0, 0.001, 2), (20.0, 0.001, 2), (25.0, 0.006, 2),
    (25.0, 0.007, 2), (25.0, 0.0071, 4), (25.0, 0.008, 4)])  # exactly 7 ms is not more than 7 ms
def test_pelvis_ais(level_g, duration_s, ais):
    result = assess(pelvis=square(level_g * G, duration_s)[1])
    assert result["ais"]["pelvis"] == ais
    assert result["pelvis_peak_g"] == pytest.approx(level_g)
    assert result["pelvis_time_above_23g_s"] == pytest.approx(duration_s if level_g > 23 else 0.0)


@pytest.mark.parametrize(("level_g", "duration_s", "ais", "tripped"), [
    (45.0, 0.007, 0, []), (45.0, 0.008, 4, ["above 40 g for more than 7 ms"]),
    (65.0, 0.002, 0, []), (65.0, 0.004, 4, ["above 60 g for more than 3 ms"])])
def test_chest_ais(level_g, duration_s, ais, tripped):
    result = assess(chest=square(level_g * G, duration_s)[1])
    assert result["ais"]["chest"] == ais and result["ais_detail"]["chest"] == tripped


def test_lumbar_ais_for_sustained_and_peak_loads():
    assert assess(lumbar=square(4000.0, 0.025)[1])["ais"]["lumbar"] == 0
    sustained = assess(lumbar=square(4000.0, 0.035)[1])
    assert sustained["ais"]["lumbar"] == 4 and sustained["lumbar_time_above_3800N_s"] == pytest.approx(0.035)
    peak = assess(lumbar=square(7000.0, 0.001)[1])
    assert peak["ais"]["lumbar"] == 4 and peak["ais_detail"]["lumbar"] == ["peak >= 6670 N"]


def test_head_ais_from_hic15():
    def head_for(target_hic):  # a 10 ms half-sine: HIC scales as amplitude^2.5
        pulse = half_sine(1.0, 0.01, 1e-4, 0.1 - 1e-4, start_s=0.02)[1]
        return pulse * (target_hic / injury.hic(pulse, 1e-4)[0]) ** 0.4 * G
    for target, ais in ((500, 0), (800, 2), (1200, 4)):
        result = assess(head=head_for(target))
        assert result["hic15"] == pytest.approx(target, rel=1e-9) and result["ais"]["head"] == ais
        assert 0.02 <= result["hic15_t1_s"] < result["hic15_t2_s"] <= 0.03


def test_contiguous_versus_cumulative_is_a_reported_choice():
    chest = square(45 * G, 0.005)[1] + square(45 * G, 0.005, start_s=0.05)[1]  # two 5 ms plateaus
    contiguous = assess(chest=chest)
    assert contiguous["time_above_method"] == "longest-contiguous" and contiguous["ais"]["chest"] == 0
    assert contiguous["chest_time_above_40g_s"] == pytest.approx(0.005)
    assert contiguous["chest_time_above_40g_cumulative_s"] == pytest.approx(0.010)
    cumulative = dataclasses.replace(injury.load_criteria(), time_above_method="cumulative")
    result = assess(chest=chest, criteria=cumulative)
    assert result["time_above_method"] == "cumulative" and result["ais"]["chest"] == 4


def test_assess_reports_every_key_as_a_finite_plain_number():
    t, seat = half_sine(12 * G, 0.05, 1e-4, 0.1 - 1e-4)
    result = injury.assess(t + 1.0, seat * 1.5, seat * 2, seat, seat * 300, seat)
    numbers = {k: v for k, v in result.items() if k not in ("ais", "ais_detail", "time_above_method")}
    assert set(numbers) == {
        "pelvis_peak_g", "pelvis_time_above_23g_s", "pelvis_time_above_23g_cumulative_s",
        "chest_peak_g", "chest_time_above_40g_s", "chest_time_above_40g_cumulative_s",
        "chest_time_above_60g_s", "chest_time_above_60g_cumulative_s",
        "lumbar_peak_N", "lumbar_time_above_3800N_s", "lumbar_time_above_3800N_cumulative_s",
        "hic15", "hic15_t1_s", "hic15_t2_s", "dri"}
    assert all(type(v) is float and math.isfinite(v) for v in numbers.values())
    assert all(type(v) is int for v in result["ais"].values())
    assert 1.0 <= result["hic15_t1_s"] < result["hic15_t2_s"] <= 1.1  # absolute times of t_s
    assert result["dri"] == pytest.approx(injury.dri(seat, 1e-4))


def test_assess_batched_equals_per_run():
    t, base = half_sine(1.0, 0.05, 1e-4, 0.1 - 1e-4)
    scales = np.array([[10.0], [25.0], [45.0]]) * G
    runs = base * scales
    batch = injury.assess(t, runs, runs * 1.2, runs * 3, runs * 20, runs * 0.5)
    for k in range(3):
        one = injury.assess(t, runs[k], runs[k] * 1.2, runs[k] * 3, runs[k] * 20, runs[k] * 0.5)
        for key, value in one.items():
            if key == "ais":
                assert {r: int(batch["ais"][r][k]) for r in value} == value
            elif key == "ais_detail":
                assert batch["ais_detail"][k] == value
            elif key == "time_above_method":
                assert batch[key] == value
            else:
                assert batch[key][k] == pytest.approx(value, rel=1e-12, abs=1e-15), key


def test_assess_rejects_bad_input():
    t = np.arange(100) * 1e-4
    with pytest.raises(ValueError, match="uniformly"):
        injury.assess(t ** 2, *[np.zeros(100)] * 5)
    with pytest.raises(ValueError, match="NaN"):
        injury.assess(t, np.full(100, np.nan), *[np.zeros(100)] * 4)
    with pytest.raises(ValueError, match="same shape"):
        injury.assess(t, np.zeros(100), np.zeros((2, 100)), *[np.zeros(100)] * 3)
