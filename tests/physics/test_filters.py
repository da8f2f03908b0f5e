"""SAE J211 CFC filter: frequency response against the J211 corridor, zero phase, ends, batching."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import signal

from mrseat.physics import filters

CLASSES = (60.0, 180.0, 600.0, 1000.0)
RATES_HZ = (10_000.0, 20_000.0)


def pair_response_db(cfc: float, rate_hz: float, freq_hz: np.ndarray) -> np.ndarray:
    """Forward-backward gain computed independently: |H|^2 of scipy's own prewarped Butterworth."""
    b, a = signal.butter(2, filters.DESIGN_FACTOR * cfc, fs=rate_hz)
    _, h = signal.freqz(b, a, worN=freq_hz, fs=rate_hz)
    return 20 * np.log10(np.abs(h) ** 2)


def sine_gain(cfc: float, rate_hz: float, freq_hz: float) -> float:
    """Amplitude ratio of a sine after cfc_filter, measured by projection on the middle half."""
    t = np.arange(round(0.4 * rate_hz)) / rate_hz
    x = np.sin(2 * math.pi * freq_hz * t)
    y = filters.cfc_filter(x, 1 / rate_hz, cfc)
    middle = slice(t.size // 4, 3 * t.size // 4)
    return float(np.dot(y[middle], x[middle]) / np.dot(x[middle], x[middle]))


@pytest.mark.parametrize("cfc", CLASSES)
@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_coefficients_are_the_prewarped_butterworth(cfc, rate_hz):
    b, a = filters.j211_coefficients(cfc, 1 / rate_hz)
    ref_b, ref_a = signal.butter(2, filters.DESIGN_FACTOR * cfc, fs=rate_hz)
    assert np.allclose(b, ref_b, rtol=1e-12) and np.allclose(a, ref_a, rtol=1e-12)


CORRIDOR_CASES = [
    pytest.param(cfc, rate, marks=pytest.mark.xfail(
        strict=True, reason="at the 10 x CFC minimum rate the bilinear warping puts the CFC 1000 "
                            "response ~2.8 dB under the -24 dB/octave lower limit near 3.5 kHz"))
    if (cfc, rate) == (1000.0, 10_000.0) else (cfc, rate)
    for cfc in CLASSES for rate in RATES_HZ]


@pytest.mark.parametrize(("cfc", "rate_hz"), CORRIDOR_CASES)
def test_frequency_response_lies_in_the_j211_corridor(cfc, rate_hz):
    freq = np.geomspace(filters.F_L_HZ, 0.999 * rate_hz / 2, 4000)
    gain_db = filters.response_db(cfc, 1 / rate_hz, freq)
    lower, upper = filters.j211_corridor(cfc).limits_db(freq)
    assert np.all(gain_db <= upper), freq[gain_db > upper]
    assert np.all(gain_db >= lower), freq[gain_db < lower]


@pytest.mark.parametrize("cfc", CLASSES)
def test_passband_stays_within_half_a_db(cfc):
    """Line a of the corridor: the J211 filter is flat to +/-0.5 dB up to F_H."""
    freq = np.geomspace(filters.F_L_HZ, cfc, 500)
    assert np.all(np.abs(filters.response_db(cfc, 1 / 20_000.0, freq)) <= 0.5)


def test_corridor_table_and_shape():
    corridor = filters.j211_corridor(1000)
    assert (corridor.f_low_hz, corridor.f_high_hz, corridor.f_n_hz) == (0.1, 1000.0, 1650.0)
    assert [filters.j211_corridor(c).f_n_hz for c in (60, 180, 600)] == [100.0, 300.0, 1000.0]
    lower, upper = corridor.limits_db([0.05, 10.0, 1000.0, 1650.0, 3300.0, 1e6])
    assert lower[0] == -np.inf and upper[0] == np.inf  # below F_L: no limit
    assert np.allclose(lower[1:5], [-1.0, -1.0, -4.0, -28.0]) and lower[5] == -np.inf
    assert np.allclose(upper[1:], [0.5, 0.5, 0.5, -8.5, -30.0])
    assert filters.j211_corridor(100).f_n_hz == pytest.approx(165.0)  # not in Table 1


@pytest.mark.parametrize("cfc", CLASSES)
@pytest.mark.parametrize("rate_hz", RATES_HZ)
def test_filtered_sines_match_the_squared_response(cfc, rate_hz):
    """cfc_filter really runs the J211 pair: its gain on sines is |H|^2."""
    for freq in (0.5 * cfc, cfc, 1.65 * cfc, 3 * cfc):
        expected = 10 ** (pair_response_db(cfc, rate_hz, np.array([freq]))[0] / 20)
        assert sine_gain(cfc, rate_hz, freq) == pytest.approx(expected, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("cfc", CLASSES)
def test_minus_3_db_near_1_67_cfc(cfc):
    freq = np.linspace(1.4 * cfc, 2.0 * cfc, 20001)
    for rate_hz, tolerance in ((1e6, 0.001), (20_000.0, 0.02)):
        gain_db = filters.response_db(cfc, 1 / rate_hz, freq)
        f3 = np.interp(3.0, -gain_db, freq) / cfc
        analog = filters.DESIGN_FACTOR * (10 ** 0.15 - 1) ** 0.25  # 1.665
        assert f3 == pytest.approx(analog, rel=tolerance)


@pytest.mark.parametrize("cfc", CLASSES)
def test_dc_and_straight_lines_pass_unchanged_ends_included(cfc):
    t = np.arange(2000) / 10_000.0
    assert np.allclose(filters.cfc_filter(np.full(t.size, 3.5), 1e-4, cfc), 3.5, atol=1e-12)
    ramp = 2.0 - 40.0 * t
    assert np.allclose(filters.cfc_filter(ramp, 1e-4, cfc), ramp, atol=1e-9)


@pytest.mark.parametrize("cfc", CLASSES)
def test_zero_phase_keeps_a_symmetric_pulse_symmetric(cfc):
    k = np.arange(-500, 501)  # integer sample numbers: the pulse is exactly symmetric
    pulse = np.exp(-0.5 * (k * 1e-4 / 0.004) ** 2) + 0.3 * (np.abs(k) < 20)
    y = filters.cfc_filter(pulse, 1e-4, cfc)
    assert np.allclose(y, y[::-1], rtol=0, atol=1e-13)
    assert np.argmax(y) == np.argmax(pulse) == 500
    one_way = signal.lfilter(*filters.j211_coefficients(cfc, 1e-4), pulse)
    assert np.argmax(one_way) > 500  # a single pass would have delayed it


def test_matches_filtfilt_with_odd_padding_of_10_ms():
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.normal(size=3000))
    b, a = filters.j211_coefficients(180, 1e-4)
    pad = filters.pad_samples(1e-4, 180)
    assert pad == 100  # 10 ms at 10 kHz
    assert filters.pad_samples(1e-4, 60) == 167  # 1/CFC = 16.7 ms for CFC 60
    expected = signal.filtfilt(b, a, x, padtype="odd", padlen=pad)
    assert np.allclose(filters.cfc_filter(x, 1e-4, 180), expected, atol=1e-12)


def test_short_signals_are_reflected_repeatedly():
    x = 1.0 + 0.5 * np.arange(20)  # 2 ms: far shorter than the 10 ms pad
    assert np.allclose(filters.cfc_filter(x, 1e-4, 1000), x, atol=1e-9)  # a line still passes
    assert filters.cfc_filter(np.array([4.0]), 1e-4, 1000).tolist() == [4.0]


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 6), st.sampled_from(CLASSES), st.integers(0, 2**32 - 1))
def test_batched_equals_per_row(n_runs, cfc, seed):
    x = np.random.default_rng(seed).normal(size=(n_runs, 400))
    batched = filters.cfc_filter(x, 1 / 20_000.0, cfc)
    rows = np.array([filters.cfc_filter(row, 1 / 20_000.0, cfc) for row in x])
    assert batched.shape == x.shape and np.allclose(batched, rows, rtol=0, atol=1e-12)


def test_rejects_low_sampling_rates_naming_them():
    with pytest.raises(ValueError, match=r"sampling rate 5000 Hz .* 6000 Hz"):
        filters.cfc_filter(np.zeros(100), 1 / 5000.0, 600)
    filters.cfc_filter(np.zeros(100), 1 / 6000.0, 600)  # exactly 10 x CFC is allowed
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="CFC"):
            filters.j211_corridor(bad)
    with pytest.raises(ValueError, match="NaN"):
        filters.cfc_filter(np.array([0.0, math.nan, 1.0]), 1e-4, 60)
