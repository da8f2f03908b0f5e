"""Bingham-number TTC (mrseat.tuning.bingham): closed forms against numerical integration,
the optima against the physics they promise (the spring mount's two strokes run in sequence,
SPEC §4), scaling laws, and clear errors for impossible or out-of-range inputs."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

from mrseat.tuning import bingham as bh
from mrseat.units import G

RTOL_ODE, ATOL_ODE = 1e-11, 1e-13  # solve_ivp tolerances
REL_CLOSED_FORM = 1e-8  # closed form vs ODE
REL_OPTIMUM = 1e-6  # the optima land where they should


def _stop_event(direction: float):
    """Terminal event at zdot = 0, crossing in the given direction (+1: from below)."""

    def event(t, y):
        return y[1]

    event.terminal = True
    event.direction = direction
    return event


def _integrate(rhs, y0, t_end, direction, t_eval=None):
    return solve_ivp(
        rhs, (0.0, t_end), y0, method="DOP853", rtol=RTOL_ODE, atol=ATOL_ODE,
        events=_stop_event(direction), t_eval=t_eval,
    )


# --------------------------------------------------------------------------- payload with gravity


def _drop_rhs(m, c, f_y, g):
    # valid while zdot < 0: damper force on the mass is -c zdot + f_y
    return lambda t, y: [y[1], (-c * y[1] + f_y) / m - g]


DROP_STOPPING = [  # (mass kg, damping N*s/m, yield N, v0 m/s, g)
    (80.0, 500.0, 5000.0, 7.0, G),  # typical seat
    (80.0, 2000.0, 1000.0, 7.0, G),  # viscous-dominated, f_y just above the weight
    (80.0, 20.0, 20000.0, 9.0, G),  # yield-dominated (tiny x = v0 c/F: series branch)
    (1.0, 3.0, 0.5, 2.0, 0.0),  # no gravity
]


@pytest.mark.parametrize("m, c, f_y, v0, g", DROP_STOPPING)
def test_drop_closed_form_matches_ode_until_stop(m, c, f_y, v0, g):
    t_stop = bh.drop_stop_time(m, c, f_y, v0, g)
    t_eval = np.linspace(0.0, t_stop, 41)[:-1]
    sol = _integrate(_drop_rhs(m, c, f_y, g), [0.0, -v0], 2.0 * t_stop, +1, t_eval)
    assert sol.status == 1  # ended on the zdot = 0 event
    t_ode, (z_ode, _) = sol.t_events[0][0], sol.y_events[0][0]
    stroke = bh.drop_stroke(m, c, f_y, v0, g)
    assert abs(t_ode - t_stop) <= REL_CLOSED_FORM * t_stop
    assert abs(-z_ode - stroke) <= REL_CLOSED_FORM * stroke
    z, zdot = bh.drop_trajectory(sol.t, m, c, f_y, v0, g)
    assert np.max(np.abs(z - sol.y[0])) <= REL_CLOSED_FORM * stroke
    assert np.max(np.abs(zdot - sol.y[1])) <= REL_CLOSED_FORM * v0


def test_drop_sticks_after_stop_because_yield_exceeds_weight():
    m, c, f_y, v0 = 80.0, 500.0, 5000.0, 7.0
    t_stop = bh.drop_stop_time(m, c, f_y, v0)
    z, zdot = bh.drop_trajectory(np.array([t_stop, 2 * t_stop, 10.0]), m, c, f_y, v0)
    assert np.all(zdot == 0.0)
    assert np.allclose(z, -bh.drop_stroke(m, c, f_y, v0), rtol=1e-15, atol=0.0)
    assert isinstance(bh.drop_trajectory(0.0, m, c, f_y, v0)[0], float)  # scalar in, float out


@pytest.mark.parametrize("f_y", [0.0, 300.0, 80.0 * G])
def test_drop_never_stops_when_gravity_wins(f_y):
    """f_y <= m g: no stop, zdot tends to the terminal velocity (f_y - m g)/c."""
    m, c, v0 = 80.0, 500.0, 7.0
    assert bh.drop_stop_time(m, c, f_y, v0) == math.inf
    t_eval = np.linspace(0.0, 2.0, 41)
    sol = _integrate(_drop_rhs(m, c, f_y, G), [0.0, -v0], 2.0, +1, t_eval)
    assert sol.status == 0 and sol.t_events[0].size == 0
    z, zdot = bh.drop_trajectory(t_eval, m, c, f_y, v0)
    assert np.max(np.abs(z - sol.y[0])) <= REL_CLOSED_FORM * np.max(np.abs(sol.y[0]))
    assert np.max(np.abs(zdot - sol.y[1])) <= REL_CLOSED_FORM * v0
    v_terminal = (f_y - m * G) / c
    assert abs(bh.drop_trajectory(100.0, m, c, f_y, v0)[1] - v_terminal) <= 1e-9 * v0
    if f_y < m * G:
        assert bh.drop_stroke(m, c, f_y, v0) == math.inf
    else:  # balanced: creeps toward m v0 / c, the supremum of finite-time strokes
        assert bh.drop_stroke(m, c, f_y, v0) == pytest.approx(m * v0 / c, rel=1e-15)


@pytest.mark.parametrize("m, S, c, v0", [(80.0, 0.3, 500.0, 7.0), (80.0, 0.05, 500.0, 7.0), (10.0, 1.0, 30.0, 4.0)])
def test_payload_soft_landing_stops_at_end_of_stroke(m, S, c, v0):
    bi = bh.bingham_payload(m, S, c, v0)
    f_y = bi * c * v0
    assert f_y > m * G  # only a yield force above the weight stops the mass
    t_stop = bh.drop_stop_time(m, c, f_y, v0)
    sol = _integrate(_drop_rhs(m, c, f_y, G), [0.0, -v0], 2.0 * t_stop, +1)
    z_end, zdot_end = sol.y_events[0][0]
    assert sol.status == 1 and abs(zdot_end) <= 1e-10 * v0
    assert abs(z_end + S) <= REL_CLOSED_FORM * S
    z, zdot = bh.drop_trajectory(t_stop * (1 - 1e-15), m, c, f_y, v0)
    assert z == pytest.approx(-S, rel=1e-12) and abs(zdot) <= 1e-9 * v0


def test_payload_no_soft_landing_when_stroke_too_long():
    m, c, v0 = 80.0, 500.0, 7.0
    with pytest.raises(ValueError, match=r"m\*v0/c = 1\.12 m.*Bi in \(0\.224"):
        bh.bingham_payload(m, m * v0 / c, c, v0)  # only reachable as t -> inf with f_y = m g
    with pytest.raises(ValueError, match="never stops"):
        bh.bingham_payload(m, 5.0, c, v0)


seat_mass = st.floats(5.0, 150.0)
seat_damping = st.floats(50.0, 5000.0)
fill = st.floats(0.05, 0.95)  # stroke as a fraction of the largest usable stroke


@settings(max_examples=60, deadline=None)
@given(m=seat_mass, c=seat_damping, v0=st.floats(0.5, 15.0), dv=st.floats(0.01, 5.0), frac=fill)
def test_payload_yield_force_rises_with_v0(m, c, v0, dv, frac):
    """Fixed stroke, mass, damping, larger v0: more energy in the same stroke, so the yield force
    rises, and so does the excess Bingham number (f_y - m g)/(c v0) = 1/x with x = v0 c/(f_y - m g)
    (the stroke fraction S c/(m v0) = 1 - ln(1+x)/x falls).  Bi itself need not rise, because its
    weight share m g/(c v0) falls (see the next test)."""
    S = frac * m * v0 / c  # feasible for v0 and for any larger v0
    bi_lo, bi_hi = bh.bingham_payload(m, S, c, v0), bh.bingham_payload(m, S, c, v0 + dv)
    assert bi_hi * c * (v0 + dv) > bi_lo * c * v0
    excess = lambda bi, v: bi - m * G / (c * v)  # noqa: E731
    assert excess(bi_hi, v0 + dv) > excess(bi_lo, v0)
    # without gravity Bi is the excess number, so Bi itself rises with v0
    assert bh.bingham_payload(m, S, c, v0 + dv, g=0.0) > bh.bingham_payload(m, S, c, v0, g=0.0)


def test_payload_bi_is_not_monotone_in_v0_with_gravity():
    """Small v0: the weight term m g/(c v0) dominates and Bi falls; large v0: Bi rises."""
    m, S, c = 80.0, 0.3, 500.0
    bi = [bh.bingham_payload(m, S, c, v0) for v0 in (1.9, 2.4, 7.0)]
    assert bi[1] < bi[0] and bi[1] < bi[2]


@settings(max_examples=60, deadline=None)
@given(m=seat_mass, c=seat_damping, v0=st.floats(0.5, 15.0), frac=st.floats(0.05, 0.9), grow=st.floats(1.01, 1.1))
def test_payload_bi_falls_with_longer_stroke(m, c, v0, frac, grow):
    S = frac * m * v0 / c
    assert bh.bingham_payload(m, grow * S, c, v0) < bh.bingham_payload(m, S, c, v0)


# --------------------------------------------------------------------------- spring mount


def _mount_rhs(m, c, k, f_phase):
    # f_phase = +f_y in compression (zdot < 0), -f_y in rebound (zdot > 0)
    return lambda t, y: [y[1], (-c * y[1] - k * y[0] + f_phase) / m]


MOUNTS = [  # (mass kg, damping N*s/m, spring N/m, yield N, v0 m/s)
    (80.0, 500.0, 20000.0, 0.0, 7.0),  # under-damped, zeta ~ 0.2, no yield
    (80.0, 500.0, 20000.0, 3000.0, 7.0),  # under-damped with yield
    (80.0, 2400.0, 20000.0, 1500.0, 7.0),  # zeta ~ 0.95, near critical from below
    (2.0, 8.0, 8.0, 1.0, 3.0),  # critically damped exactly (sigma = omega = 2)
    (80.0, 2600.0, 20000.0, 1500.0, 7.0),  # zeta ~ 1.03, near critical from above
    (80.0, 40000.0, 20000.0, 100.0, 7.0),  # heavily over-damped, zeta ~ 16 (still rebounds)
]


@pytest.mark.parametrize("m, c, k, f_y, v0", MOUNTS)
def test_mount_compression_closed_form_matches_ode(m, c, k, f_y, v0):
    t_stop, z_stop = bh.mount_compression_stop(m, c, f_y, k, v0)
    t_eval = np.linspace(0.0, t_stop, 41)[:-1]
    sol = _integrate(_mount_rhs(m, c, k, +f_y), [0.0, -v0], 2.0 * t_stop + 1.0, +1, t_eval)
    assert sol.status == 1
    assert abs(sol.t_events[0][0] - t_stop) <= REL_CLOSED_FORM * t_stop
    assert abs(sol.y_events[0][0][0] - z_stop) <= REL_CLOSED_FORM * abs(z_stop)
    z, zdot = bh.mount_compression_trajectory(sol.t, m, c, f_y, k, v0)
    assert np.max(np.abs(z - sol.y[0])) <= REL_CLOSED_FORM * abs(z_stop)
    assert np.max(np.abs(zdot - sol.y[1])) <= REL_CLOSED_FORM * v0
    with pytest.raises(ValueError, match="compression phase"):
        bh.mount_compression_trajectory(1.01 * t_stop, m, c, f_y, k, v0)


@pytest.mark.parametrize("m, c, k, f_y, v0", MOUNTS)
def test_mount_rebound_closed_form_matches_ode(m, c, k, f_y, v0):
    _, z_stop = bh.mount_compression_stop(m, c, f_y, k, v0)
    t_end, z_end = bh.mount_rebound_stop(m, c, f_y, k, z_stop)
    assert k * -z_stop > f_y  # these cases all move back
    rhs = _mount_rhs(m, c, k, -f_y)
    if math.isfinite(t_end):  # under-damped: ends after half a damped period
        t_eval = np.linspace(0.0, t_end, 41)[1:-1]
        sol = _integrate(rhs, [z_stop, 0.0], 2.0 * t_end, -1, t_eval)
        assert sol.status == 1
        assert abs(sol.t_events[0][0] - t_end) <= REL_CLOSED_FORM * t_end
        assert abs(sol.y_events[0][0][0] - z_end) <= REL_CLOSED_FORM * abs(z_stop)
    else:  # critically / over-damped: creeps toward -f_y/k without stopping
        assert z_end == -f_y / k
        t_eval = np.linspace(0.0, 1.0, 41)[1:]
        sol = _integrate(rhs, [z_stop, 0.0], 1.0, -1, t_eval)
        assert sol.status == 0 and np.all(sol.y[1] > 0.0)
    z, zdot = bh.mount_rebound_trajectory(sol.t, m, c, f_y, k, z_stop)
    assert np.max(np.abs(z - sol.y[0])) <= REL_CLOSED_FORM * abs(z_stop)
    assert np.max(np.abs(zdot - sol.y[1])) <= REL_CLOSED_FORM * v0


def test_mount_no_rebound_when_spring_cannot_beat_yield():
    m, c, k = 80.0, 500.0, 20000.0
    assert bh.mount_rebound_stop(m, c, 3000.0, k, -0.1) == (0.0, -0.1)  # k|z| = 2000 N < 3000 N
    z, zdot = bh.mount_rebound_trajectory(np.array([0.0, 1.0]), m, c, 3000.0, k, -0.1)
    assert np.all(z == -0.1) and np.all(zdot == 0.0)


def _depth_rhs(m, c, k, f_y):
    # the compression in depth coordinates x = -z (no f_y/k offset): an independent reference
    return lambda t, y: [y[1], -(c * y[1] + f_y + k * y[0]) / m]


YIELD_DOMINATED = [  # (mass kg, damping N*s/m, spring N/m, yield N, v0 m/s): k |z_stop| << f_y
    (80.0, 500.0, 20000.0, 1e9, 7.0),  # f_y/(k |z_stop|) ~ 2e10: the offset form lost ~5e-6
    (80.0, 500.0, 1e-3, 1e4, 7.0),  # nearly no spring, under-damped
    (1.0, 1e3, 1e-3, 10.0, 1.0),  # nearly no spring, heavily over-damped
    (2.0, 8.0, 8.0, 1e8, 3.0),  # critically damped, stiff yield
]


@pytest.mark.parametrize("m, c, k, f_y, v0", YIELD_DOMINATED)
def test_mount_compression_depth_keeps_precision_when_yield_dominates(m, c, k, f_y, v0):
    t_stop, z_stop = bh.mount_compression_stop(m, c, f_y, k, v0)
    assert k * -z_stop < 1e-3 * f_y
    sol = solve_ivp(_depth_rhs(m, c, k, f_y), (0.0, 2.0 * t_stop), [0.0, v0], method="DOP853",
                    rtol=1e-13, atol=1e-30, events=_stop_event(-1))
    assert sol.status == 1
    assert abs(sol.t_events[0][0] - t_stop) <= REL_CLOSED_FORM * t_stop
    assert abs(sol.y_events[0][0][0] + z_stop) <= 1e-10 * -z_stop
    t_eval = np.linspace(0.0, t_stop, 21)
    z, _ = bh.mount_compression_trajectory(t_eval, m, c, f_y, k, v0)
    ref = solve_ivp(_depth_rhs(m, c, k, f_y), (0.0, t_stop), [0.0, v0], method="DOP853",
                    rtol=1e-13, atol=1e-30, t_eval=t_eval)
    assert np.max(np.abs(z + ref.y[0])) <= 1e-10 * -z_stop


@pytest.mark.parametrize("sigma", [0.0, 0.3, 0.999, 1.0, 1.0000001, 1.3, 50.0, 1e6])  # omega = 1 rad/s
@pytest.mark.parametrize("x", [1e-8, 0.1, 0.5, 0.5000001, 0.6, 1.0, 3.0, 10.0])  # (sigma + omega) t
def test_es_integral_is_accurate_on_every_branch(sigma, x):
    """J = integral of ES over [0, t], the heart of the offset-free compression depth: series,
    over-damped and direct branches (and their seams at x = 0.5, 2 beta t = 0.5) against quad."""
    t = x / (sigma + 1.0)
    ec, es = bh._unit_responses(np.array([t]), sigma, 1.0)
    j = float(bh._es_integral(np.array([t]), sigma, 1.0, ec, es)[0])
    ref, _ = quad(lambda s: float(bh._unit_responses(np.array([s]), sigma, 1.0)[1][0]), 0.0, t,
                  epsabs=0.0, epsrel=1e-13, limit=200)
    assert j == pytest.approx(ref, rel=1e-12)


# --------------------------------------------------------------------------- the two optima (SPEC §4)

MOUNT_OPTIMA = [  # (mass kg, stroke m, damping N*s/m, spring N/m, v0 m/s)
    (30.0, 0.1, 500.0, 20000.0, 5.0),  # the case the source analyses, zeta ~ 0.32
    (80.0, 0.3, 500.0, 20000.0, 7.0),  # zeta ~ 0.2
    (80.0, 0.25, 500.0, 20000.0, 7.0),  # refused under the old single-number reading
    (80.0, 0.22, 200.0, 50000.0, 7.0),  # zeta ~ 0.05, lively mount
    (5.0, 0.024, 60.0, 4000.0, 1.0),  # zeta ~ 0.21, small isolator
    (80.0, 0.1, 2000.0, 20000.0, 7.0),  # zeta ~ 0.79
]


def _two_phase_run(m, S, c, k, v0, f_c, f_r):
    """Compression at f_c from (0, -v0) to its stop, then the rebound at f_r from that stop."""
    t_max = 50.0 * math.pi * math.sqrt(m / k)
    comp = _integrate(_mount_rhs(m, c, k, +f_c), [0.0, -v0], t_max, +1)
    assert comp.status == 1  # compression ended on zdot = 0
    z_land, zdot_land = comp.y_events[0][0]
    reb = _integrate(_mount_rhs(m, c, k, -f_r), [z_land, zdot_land], t_max, -1)
    assert reb.status == 1  # rebound ended on zdot = 0 (not still moving)
    return comp, reb


def _decrement(zeta):
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))


@pytest.mark.parametrize("m, S, c, k, v0", MOUNT_OPTIMA)
def test_mount_optima_by_integrating_both_phases(m, S, c, k, v0):
    bi_c, bi_r = bh.bingham_mount(m, S, c, k, v0)
    f_c, f_r = bi_c * c * v0, bi_r * c * v0
    assert bi_c > 0.0 and bi_r > 0.0 and abs(bi_c - bi_r) > 1e-3 * bi_r  # two different numbers
    comp, reb = _two_phase_run(m, S, c, k, v0, f_c, f_r)
    assert abs(comp.y_events[0][0][0] + S) <= REL_OPTIMUM * S  # soft landing at -S
    z_end, zdot_end = reb.y_events[0][0]
    omega = math.sqrt(k / m)
    assert abs(z_end) <= REL_OPTIMUM * S and abs(zdot_end) <= REL_OPTIMUM * S * omega  # at rest at 0
    assert k * abs(z_end) < f_r  # and it stays there: the spring cannot beat the yield force
    zeta = bh.damping_ratio(m, c, k)
    assert reb.t_events[0][0] == pytest.approx(math.pi / (omega * math.sqrt(1 - zeta**2)), rel=1e-8)
    # the closed forms agree: from exactly (-S, 0) the rebound ends at 0
    t_r, z_r = bh.mount_rebound_stop(m, c, f_r, k, -S)
    assert abs(z_r) <= 1e-12 * S and t_r == pytest.approx(reb.t_events[0][0], rel=1e-8)
    D = _decrement(zeta)
    assert f_r == pytest.approx(k * S * D / (1.0 + D), rel=1e-12)


@pytest.mark.parametrize("m, S, c, k, v0", MOUNT_OPTIMA)
def test_mount_rebound_closed_form_equals_brentq_root(m, S, c, k, v0):
    """z_end(f_y,r) from -S is linear, so the closed form must equal brentq's root of it."""
    f_root = brentq(lambda f: bh.mount_rebound_stop(m, c, f, k, -S)[1], 0.0, k * S, xtol=1e-300, rtol=1e-15)
    assert bh.bingham_mount_rebound(m, S, c, k, v0) * c * v0 == pytest.approx(f_root, rel=1e-12)


def test_mount_summary_is_what_the_cli_prints():
    m, S, c, k, v0 = MOUNT_OPTIMA[0]
    s = bh.mount_summary(m, S, c, k, v0)
    assert set(s) == {"bingham_compression", "bingham_rebound", "yield_force_compression_N", "yield_force_rebound_N",
                      "damping_ratio", "compression_time_s", "rebound_time_s"}
    assert (s["bingham_compression"], s["bingham_rebound"]) == bh.bingham_mount(m, S, c, k, v0)
    assert s["yield_force_compression_N"] == pytest.approx(s["bingham_compression"] * c * v0, rel=1e-15)
    assert s["yield_force_rebound_N"] == pytest.approx(s["bingham_rebound"] * c * v0, rel=1e-15)
    assert s["damping_ratio"] == bh.damping_ratio(m, c, k)
    comp, reb = _two_phase_run(m, S, c, k, v0, s["yield_force_compression_N"], s["yield_force_rebound_N"])
    assert s["compression_time_s"] == pytest.approx(comp.t_events[0][0], rel=1e-8)
    assert s["rebound_time_s"] == pytest.approx(reb.t_events[0][0], rel=1e-8)


def test_spring_mount_help_names_the_definition():
    text = bh.SPRING_MOUNT_HELP
    for phrase in ("in sequence", "z = -S", "own yield force f_y,r", "Bi_r = f_y,r/(c*v0)",
                   "comes to rest exactly at z = 0", "dead-beat"):
        assert phrase in text
    assert "%" not in text  # argparse formats help strings with %


underdamped_zeta = st.floats(0.02, 0.95)
stroke_fill = st.floats(0.1, 0.95)  # stroke as a fraction of the linear depth A0


def _mount_case(m, k, zeta, v0, frac):
    c = 2.0 * zeta * math.sqrt(k * m)
    return c, frac * -bh.mount_compression_stop(m, c, 0.0, k, v0)[1]


@settings(max_examples=25, deadline=None)
@given(m=seat_mass, k=st.floats(1e3, 1e6), zeta=underdamped_zeta, v0=st.floats(0.5, 15.0), frac=stroke_fill)
def test_mount_two_phase_run_always_ends_at_rest_at_zero(m, k, zeta, v0, frac):
    c, S = _mount_case(m, k, zeta, v0, frac)
    s = bh.mount_summary(m, S, c, k, v0)
    comp, reb = _two_phase_run(m, S, c, k, v0, s["yield_force_compression_N"], s["yield_force_rebound_N"])
    assert abs(comp.y_events[0][0][0] + S) <= REL_OPTIMUM * S
    assert abs(reb.y_events[0][0][0]) <= REL_OPTIMUM * S
    assert abs(reb.y_events[0][0][1]) <= REL_OPTIMUM * S * math.sqrt(k / m)


@settings(max_examples=80, deadline=None)
@given(m=seat_mass, k=st.floats(1e3, 1e6), zeta=st.floats(1e-6, 0.999), v0=st.floats(0.5, 15.0), frac=stroke_fill)
def test_mount_rebound_yield_force_never_exceeds_half_k_s(m, k, zeta, v0, frac):
    """f_y,r/(k S) = D/(1 + D) < 1/2 < 1: the spring always beats the rebound yield at -S."""
    c, S = _mount_case(m, k, zeta, v0, frac)
    f_r = bh.bingham_mount_rebound(m, S, c, k, v0) * c * v0
    assert 0.0 < f_r <= 0.5 * k * S < k * S
    assert bh.mount_rebound_stop(m, c, f_r, k, -S)[0] > 0.0  # it does move back


@settings(max_examples=60, deadline=None)
@given(m=seat_mass, k=st.floats(1e3, 1e6), zeta=underdamped_zeta, v0=st.floats(0.5, 15.0), frac=stroke_fill,
       mass_factor=st.floats(0.1, 10.0), spring_factor=st.floats(0.1, 10.0), speed_factor=st.floats(0.1, 10.0))
def test_mount_bingham_numbers_depend_on_zeta_and_stroke_number_only(m, k, zeta, v0, frac, mass_factor,
                                                                     spring_factor, speed_factor):
    """The ODE in time*omega_n and z*omega_n/v0 has parameters zeta, Bi and S*omega_n/v0 only, so
    another mount with the same zeta and the same S*omega_n/v0 has the same Bi_c and Bi_r; and
    Bi_r = (S omega_n/v0) D/(2 zeta (1 + D)) exactly (see bingham_mount_rebound)."""
    c, S = _mount_case(m, k, zeta, v0, frac)
    bi_c, bi_r = bh.bingham_mount(m, S, c, k, v0)
    m2, k2, v2 = mass_factor * m, spring_factor * k, speed_factor * v0
    c2 = 2.0 * zeta * math.sqrt(k2 * m2)
    S2 = S * math.sqrt(k / m) / v0 * v2 / math.sqrt(k2 / m2)  # same S omega_n/v0
    bi_c2, bi_r2 = bh.bingham_mount(m2, S2, c2, k2, v2)
    assert bi_c2 == pytest.approx(bi_c, rel=1e-8, abs=1e-12) and bi_r2 == pytest.approx(bi_r, rel=1e-9)
    D = _decrement(zeta)
    assert bi_r == pytest.approx(S * math.sqrt(k / m) / v0 * D / (2.0 * zeta * (1.0 + D)), rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(m=seat_mass, k=st.floats(1e3, 1e6), zeta=underdamped_zeta, v0=st.floats(0.5, 15.0), frac=stroke_fill,
       grow=st.floats(1.01, 3.0), shrink=st.floats(0.2, 0.99))
def test_mount_rebound_yield_ignores_v0_and_scales_with_stroke(m, k, zeta, v0, frac, grow, shrink):
    """f_y,r = k S D/(1 + D): not a function of v0 (the rebound starts from rest at -S whatever the
    impact), proportional to S; so Bi_r ~ S/v0.  A0 grows with v0, so S stays reachable."""
    c, S = _mount_case(m, k, zeta, v0, frac)
    bi_r = bh.bingham_mount_rebound(m, S, c, k, v0)
    assert bh.bingham_mount_rebound(m, S, c, k, grow * v0) * grow == pytest.approx(bi_r, rel=1e-12)
    assert bh.bingham_mount_rebound(m, shrink * S, c, k, v0) == pytest.approx(shrink * bi_r, rel=1e-12)
    # Bi_c does depend on v0: more energy in the same stroke needs a larger Bi_c
    assert bh.bingham_mount_compression(m, S, c, k, grow * v0) > bh.bingham_mount_compression(m, S, c, k, v0)


@settings(max_examples=60, deadline=None)
@given(m=seat_mass, k=st.floats(1e3, 1e6), zeta=st.floats(0.02, 0.9), v0=st.floats(0.5, 15.0), frac=stroke_fill,
       more=st.floats(1.01, 1.1))
def test_mount_bi_r_falls_as_damping_grows(m, k, zeta, v0, frac, more):
    """D/zeta falls with zeta: a more damped mount loses more on the way up by itself."""
    c_hi, S = _mount_case(m, k, more * zeta, v0, frac)  # reachable for the larger damping, so also the smaller
    c_lo = c_hi / more
    assert bh.bingham_mount_rebound(m, S, c_hi, k, v0) < bh.bingham_mount_rebound(m, S, c_lo, k, v0)


def test_mount_optimum_missing_raises_with_reason():
    m, c, k, v0 = 80.0, 500.0, 20000.0, 7.0
    depth_m = -bh.mount_compression_stop(m, c, 0.0, k, v0)[1]  # ~0.336 m
    for solve in (bh.bingham_mount, bh.bingham_mount_compression, bh.bingham_mount_rebound, bh.mount_summary):
        with pytest.raises(ValueError, match=r"no soft landing in compression.*0 < stroke <= 0\.3357"):
            solve(m, 1.01 * depth_m, c, k, v0)  # the compression cannot reach -S: no rebound start either
    assert bh.bingham_mount_compression(m, depth_m, c, k, v0) == 0.0  # the boundary: no yield needed
    assert bh.bingham_mount_rebound(m, depth_m, c, k, v0) > 0.0  # and the rebound from there exists
    for solve in (bh.bingham_mount, bh.bingham_mount_rebound, bh.mount_summary):
        with pytest.raises(ValueError, match=r"no dead-beat return: .*zeta = c/\(2\*sqrt\(k\*m\)\) = 1\.25 >= 1"):
            solve(m, 0.1, 2.5 * math.sqrt(k * m), k, v0)
        with pytest.raises(ValueError, match=r"zeta = c/\(2\*sqrt\(k\*m\)\) = 1 >= 1"):
            solve(2.0, 0.01, 8.0, 8.0, 3.0)  # critically damped exactly: creeps, never stops
    # the over-damped compression still has its soft landing
    assert bh.bingham_mount_compression(2.0, 0.01, 8.0, 8.0, 3.0) > 0.0


# --------------------------------------------------------------------------- input checks

GOOD = {"mass": 80.0, "stroke": 0.3, "damping": 500.0, "spring": 20000.0, "v0": 7.0}
BAD = [0.0, -1.0, 1e-9, 1e-300, 1e300, 1.0000001e12, math.inf, -math.inf, math.nan]
MOUNT_SOLVERS = [bh.bingham_mount, bh.bingham_mount_compression, bh.bingham_mount_rebound, bh.mount_summary]


def _range_error(name):
    return rf"^{name} must be finite and in \(1e-09, 1e\+12\] "


@pytest.mark.parametrize("name", ["mass", "stroke", "damping", "v0"])
@pytest.mark.parametrize("bad", BAD)
def test_payload_rejects_bad_inputs(name, bad):
    args = {n: GOOD[n] for n in ("mass", "stroke", "damping", "v0")} | {name: bad}
    with pytest.raises(ValueError, match=_range_error(name)):
        bh.bingham_payload(**args)


@pytest.mark.parametrize("solve", MOUNT_SOLVERS)
@pytest.mark.parametrize("name", ["mass", "stroke", "damping", "spring", "v0"])
@pytest.mark.parametrize("bad", BAD)
def test_mount_rejects_bad_inputs(solve, name, bad):
    args = dict(GOOD) | {name: bad}
    with pytest.raises(ValueError, match=_range_error(name)):
        solve(**args)


@pytest.mark.parametrize("name", ["mass", "stroke", "damping", "spring", "v0"])
def test_mount_rejects_non_numbers(name):
    for bad in ("seven", None):
        with pytest.raises(ValueError, match=rf"^{name} must be a number in \(1e-09, 1e\+12\]"):
            bh.bingham_mount(**(dict(GOOD) | {name: bad}))


def test_trajectories_reject_bad_inputs():
    with pytest.raises(ValueError, match=r"^yield_force must be finite and in \[0, 1e\+45\] N"):
        bh.drop_trajectory(0.1, 80.0, 500.0, -1.0, 7.0)
    with pytest.raises(ValueError, match=r"^g must be finite and in \[0, 1e\+12\]"):
        bh.drop_trajectory(0.1, 80.0, 500.0, 1.0, 7.0, g=1e300)
    with pytest.raises(ValueError, match="^t must be finite and >= 0"):
        bh.drop_trajectory([-0.1, 0.0], 80.0, 500.0, 5000.0, 7.0)
    with pytest.raises(ValueError, match="^spring must be finite and in"):
        bh.mount_compression_trajectory(0.0, 80.0, 500.0, 0.0, 0.0, 7.0)
    with pytest.raises(ValueError, match="^z_start must be finite and <= 0"):
        bh.mount_rebound_stop(80.0, 500.0, 0.0, 20000.0, 0.1)
    with pytest.raises(ValueError, match=r"^z_start must be finite and <= 0 m .*\[-1e\+12, 0\]"):
        bh.mount_rebound_stop(80.0, 500.0, 0.0, 20000.0, -1e300)


decade = st.floats(-8.99, 12.0)  # log10 of an input anywhere in its allowed range (1e-9, 1e12]


@settings(max_examples=400, deadline=None)
@given(lm=decade, ls=decade, lc=decade, lk=decade, lv=decade)
def test_mount_anywhere_in_range_gives_finite_numbers_or_a_reason(lm, ls, lc, lk, lv):
    """Across the whole allowed box: no OverflowError, no NaN, no solver failure; either both
    optima (finite, meeting the energy bound and f_y,r < k S) or a ValueError saying which is missing."""
    m, S, c, k, v0 = 10.0**lm, 10.0**ls, 10.0**lc, 10.0**lk, 10.0**lv
    try:
        s = bh.mount_summary(m, S, c, k, v0)
    except ValueError as exc:
        assert str(exc).startswith(("no soft landing in compression", "no dead-beat return")), str(exc)
        return
    assert all(math.isfinite(v) and v >= 0.0 for v in s.values())
    f_c, f_r = s["yield_force_compression_N"], s["yield_force_rebound_N"]
    # energy: (1/2) m v0^2 = f_y,c S + (1/2) k S^2 + viscous work >= f_y,c S + (1/2) k S^2
    assert f_c * S + 0.5 * k * S * S <= 0.5 * m * v0 * v0 * (1.0 + 1e-9)
    assert f_r <= 0.5 * k * S
    z_land = bh.mount_compression_stop(m, c, f_c, k, v0)[1]
    assert z_land == pytest.approx(-S, rel=1e-9)


@settings(max_examples=300, deadline=None)
@given(lm=decade, ls=decade, lc=decade, lv=decade)
def test_payload_anywhere_in_range_gives_a_finite_number_or_a_reason(lm, ls, lc, lv):
    m, S, c, v0 = 10.0**lm, 10.0**ls, 10.0**lc, 10.0**lv
    try:
        bi = bh.bingham_payload(m, S, c, v0)
    except ValueError as exc:
        assert str(exc).startswith("no soft landing"), str(exc)
        return
    f_y = bi * c * v0
    assert math.isfinite(bi) and f_y >= m * G * (1.0 - 1e-15)  # = m g only when S is within ulps of m v0/c
    # energy: (1/2) m v0^2 + m g S = f_y S + viscous work
    assert f_y * S <= (0.5 * m * v0 * v0 + m * G * S) * (1.0 + 1e-9)


@pytest.mark.parametrize("name", ["mass", "stroke", "damping", "spring", "v0"])
@pytest.mark.parametrize("edge", [1.0000001e-9, 1e12])
def test_mount_accepts_the_edges_of_the_range(name, edge):
    args = dict(GOOD) | {name: edge}
    try:
        s = bh.mount_summary(**args)
    except ValueError as exc:
        assert str(exc).startswith(("no soft landing in compression", "no dead-beat return")), str(exc)
    else:
        assert all(math.isfinite(v) for v in s.values())
