"""Bingham-number TTC for a linear viscous damper with a yield force (SPEC.md section 4).

Damper force f_d = c*zdot + f_y*sgn(zdot), Bingham number Bi = f_y / (c*v0).
z is positive up; every event starts at z = 0 with velocity -v0 (v0 > 0, moving down).

Two problems, each with a closed-form response:

* Payload with gravity, no spring:  m z'' = -c z' - f_y sgn(z') - m g.
  While z' < 0 the net constant force is F = f_y - m g and the velocity relaxes exponentially
  (time constant tau = m/c) toward the terminal velocity v_inf = F/c.  The mass stops only if
  F > 0; then it sticks (the yield force can hold more than its weight).  If F <= 0 it never stops.
  `bingham_payload` finds the Bi that stops it exactly at the end of stroke z = -S.

* Spring mount without gravity (shock isolation mount), two strokes in sequence, each with its
  own yield force.  SPEC section 4: "the compression stroke runs at Bi_c, chosen for a soft
  landing (at rest exactly at z = -S); the rebound stroke then starts from that state (z = -S,
  zdot = 0) with its own yield force f_y,r opposing the upward motion,
  m*z'' = -c*zdot - f_y,r - k*z, and Bi_r = f_y,r/(c*v0) is the value for which the rebound
  comes to rest exactly at z = 0 (dead-beat: no overshoot, the stroke fully recovered).  Bi_r is
  not a single Bingham number for the whole cycle."
  Compression:  m z'' = -c z' + f_y,c - k z  from (0, -v0), a damped oscillation about +f_y,c/k.
  Rebound:      m z'' = -c z' - f_y,r - k z  from (-S, 0), a damped oscillation about -f_y,r/k.
  `bingham_mount` returns (Bi_c, Bi_r); `mount_summary` adds the yield forces and times.
  Both numbers depend only on the damping ratio zeta and the stroke number S*omega_n/v0.

Units are SI: m [kg], c [N*s/m], f_y [N], k [N/m], v0 [m/s], S [m], t [s], g [m/s^2].
Inputs outside INPUT_RANGES (chosen so that m*v0^2/S, c*v0, k*S and the rates stay finite and
normal in float64) raise ValueError naming the input and its range.
"""
from __future__ import annotations

import math

import numpy as np

from mrseat.units import G

__all__ = [
    "INPUT_RANGES",
    "SPRING_MOUNT_HELP",
    "drop_trajectory",
    "drop_stop_time",
    "drop_stroke",
    "bingham_payload",
    "damping_ratio",
    "mount_compression_trajectory",
    "mount_compression_stop",
    "mount_rebound_trajectory",
    "mount_rebound_stop",
    "bingham_mount_compression",
    "bingham_mount_rebound",
    "bingham_mount",
    "mount_summary",
]

# for `mrseat tune bingham --spring` (argparse help: no percent signs)
SPRING_MOUNT_HELP = (
    "Two Bingham numbers used in sequence (SPEC §4), not one for the whole cycle: Bi_c, the compression "
    "stroke's, lands the mount softly at rest exactly at z = -S; the rebound stroke then starts from that "
    "state (z = -S, zdot = 0) with its own yield force f_y,r opposing the upward motion, and "
    "Bi_r = f_y,r/(c*v0) is the value for which the rebound comes to rest exactly at z = 0 (dead-beat: no "
    "overshoot, the stroke fully recovered). Bi_r needs an under-damped mount, c < 2*sqrt(k*m)."
)

# name -> (low, high, unit, low end open).  Far enough from float's edges that m*v0^2/S, c*v0, k*S,
# k/m, (c/2m)^2 stay finite and normal; the same band as the `mrseat tune bingham` flags.  The yield
# force may be as large as the optima of in-range inputs get (f_y,c <= m v0^2/(2 S) <= 5e44 N), so
# any optimum can be fed back to the trajectories.
INPUT_RANGES: dict[str, tuple[float, float, str, bool]] = {
    "mass": (1e-9, 1e12, "kg", True),
    "stroke": (1e-9, 1e12, "m", True),
    "damping": (1e-9, 1e12, "N*s/m", True),
    "spring": (1e-9, 1e12, "N/m", True),
    "v0": (1e-9, 1e12, "m/s", True),
    "yield_force": (0.0, 1e45, "N", False),
    "g": (0.0, 1e12, "m/s^2", False),
    "z_start": (-1e12, 0.0, "m", False),
}

# brentq on the yield force [N]: relative precision ~1e-15 even for tiny roots (Bi_c -> 0 as
# S -> the linear depth), so the absolute tolerance is negligible
_BRENTQ_RTOL = 4.0 * np.finfo(float).eps
_BRENTQ_XTOL_N = 1e-300
_BRENTQ_MAXITER = 300


# --------------------------------------------------------------------------- input checks


def _checked(name: str, value: float) -> float:
    """A finite number inside INPUT_RANGES[name], else ValueError naming it and its range."""
    lo, hi, unit, lo_open = INPUT_RANGES[name]
    allowed = f"{'(' if lo_open else '['}{lo:g}, {hi:g}] {unit}"
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in {allowed}, got {value!r}") from None
    below = x <= lo if lo_open else x < lo
    if not math.isfinite(x) or below or x > hi:
        raise ValueError(f"{name} must be finite and in {allowed}, got {value!r}")
    return x


def _times(t) -> np.ndarray:
    t_s = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t_s)) or np.any(t_s < 0.0):
        raise ValueError("t must be finite and >= 0 s (time since the impact)")
    return t_s


def _out(z: np.ndarray, zdot: np.ndarray):
    """Return floats for scalar t, arrays otherwise."""
    if z.ndim == 0:
        return float(z), float(zdot)
    return z, zdot


# --------------------------------------------------------------------------- numerics helpers


def _x_minus_log1p(x: float) -> float:
    """x - ln(1 + x) for x >= 0 without cancellation at small x (series below 1e-2)."""
    if x < 1e-2:
        return sum((-1.0) ** n * x**n / n for n in range(2, 10))
    return x - math.log1p(x)


def _s_plus_expm1_neg(s: np.ndarray) -> np.ndarray:
    """s - (1 - exp(-s)) for s >= 0 without cancellation at small s (series below 1e-2)."""
    small = s < 1e-2
    ss = np.where(small, s, 0.0)
    series = sum((-1.0) ** n * ss**n / math.factorial(n) for n in range(2, 10))
    return np.where(small, series, s + np.expm1(-s))


# --------------------------------------------------------------------------- payload with gravity


def _drop_args(mass, damping, yield_force, v0, g):
    return (
        _checked("mass", mass),
        _checked("damping", damping),
        _checked("yield_force", yield_force),
        _checked("v0", v0),
        _checked("g", g),
    )


def _drop_stop_time(m: float, c: float, F: float, v0: float) -> float:
    """Stop time for net constant force F = f_y - m g; inf if the mass never stops (F <= 0)."""
    if F <= 0.0:
        return math.inf
    tau_s = m / c
    v_inf = F / c  # m/s, positive: the velocity the exponential relaxes to
    return tau_s * math.log1p(v0 / v_inf)


def _drop_stroke(m: float, c: float, F: float, v0: float) -> float:
    """|z| at the stop for net force F = f_y - m g.

    F > 0: S = tau*v_inf*(x - ln(1+x)), x = v0/v_inf.  F = 0: the limit m*v0/c, reached only
    as t -> inf.  F < 0: the mass reaches a terminal velocity and never stops -> inf.
    """
    tau_s = m / c
    if F < 0.0:
        return math.inf
    if F == 0.0:
        return tau_s * v0
    v_inf = F / c
    return tau_s * v_inf * _x_minus_log1p(v0 / v_inf)


def drop_trajectory(t, mass, damping, yield_force, v0, g=G):
    """Closed-form payload drop z(t), zdot(t) for m z'' = -c z' - f_y sgn(z') - m g.

    Starts at z(0) = 0, zdot(0) = -v0.  While zdot < 0 the damper pushes up with c*|zdot| + f_y,
    so with tau = m/c and v_inf = (f_y - m g)/c:

        zdot(t) = v_inf - (v0 + v_inf) exp(-t/tau)
        z(t)    = v_inf t - (v0 + v_inf) tau (1 - exp(-t/tau))

    If f_y > m g the mass stops at t_stop (see `drop_stop_time`) and then stays there, because
    the yield force can hold more than its weight; for t >= t_stop this returns (-stroke, 0).
    If f_y <= m g it never stops (zdot -> v_inf <= 0) and the formula holds for all t.

    t [s] is a scalar or an array (>= 0); returns (z [m], zdot [m/s]) of the same shape.
    """
    m, c, f_y, v0, g = _drop_args(mass, damping, yield_force, v0, g)
    t_s = _times(t)
    F = f_y - m * g
    tau_s = m / c
    v_inf = F / c
    t_stop = _drop_stop_time(m, c, F, v0)
    s = np.minimum(t_s, t_stop) / tau_s  # hold the stopped state after t_stop
    decay = np.exp(-s)
    zdot = v_inf - (v0 + v_inf) * decay
    # z = -v0 tau (1 - e^-s) + v_inf tau (s - (1 - e^-s)), written to avoid cancellation
    z = -v0 * tau_s * (-np.expm1(-s)) + v_inf * tau_s * _s_plus_expm1_neg(s)
    zdot = np.where(t_s >= t_stop, 0.0, zdot)
    if math.isfinite(t_stop):
        z = np.where(t_s >= t_stop, -_drop_stroke(m, c, F, v0), z)
    return _out(z, zdot)


def drop_stop_time(mass, damping, yield_force, v0, g=G) -> float:
    """Time [s] when zdot reaches 0: t_stop = (m/c) ln(1 + v0/v_inf), v_inf = (f_y - m g)/c.

    Returns math.inf when f_y <= m g (gravity wins or balances: the mass never stops).
    """
    m, c, f_y, v0, g = _drop_args(mass, damping, yield_force, v0, g)
    return _drop_stop_time(m, c, f_y - m * g, v0)


def drop_stroke(mass, damping, yield_force, v0, g=G) -> float:
    """Stroke used [m], |z(t_stop)| = (m/c) [v0 - v_inf ln(1 + v0/v_inf)].

    Strictly decreasing in f_y; tends to m v0/c as f_y -> m g from above (the largest stroke a
    finite-time stop can use).  Returns m v0/c for f_y = m g (reached only as t -> inf) and
    math.inf for f_y < m g (terminal velocity, never stops).
    """
    m, c, f_y, v0, g = _drop_args(mass, damping, yield_force, v0, g)
    return _drop_stroke(m, c, f_y - m * g, v0)


def bingham_payload(mass, stroke, damping, v0, g=G) -> float:
    """Bi = f_y/(c v0) that stops the payload exactly at the end of stroke (z = -S, zdot = 0).

    How: the stroke used, S(f_y), is continuous and strictly decreasing for f_y >= m g, from
    m v0/c (at f_y = m g) to 0 (f_y -> inf), so brentq finds the unique root in the net force
    F = f_y - m g (solved for F, so it keeps its digits when F << m g) on [0, m v0^2/S]; at the
    upper end the net force alone (no viscous help) would stop the mass within S/2.

    Exists iff 0 < S < m v0/c.  Then Bi lies in (m g/(c v0), inf).  Any f_y <= m g never stops
    the mass (with f_y < m g it reaches the terminal velocity (f_y - m g)/c < 0; with f_y = m g
    it creeps toward -m v0/c forever), so Bi = 0 is never an option with gravity; and a stroke
    S >= m v0/c cannot be used up by a finite stop: ValueError.
    """
    m = _checked("mass", mass)
    S = _checked("stroke", stroke)
    c = _checked("damping", damping)
    v0 = _checked("v0", v0)
    g = _checked("g", g)
    weight_N = m * g
    stroke_max_m = _drop_stroke(m, c, 0.0, v0)  # m v0/c, rounded as brentq's bracket end sees it
    if S >= stroke_max_m:
        raise ValueError(
            f"no soft landing: stroke {S:.6g} m >= m*v0/c = {stroke_max_m:.6g} m. Stops are possible "
            f"only for 0 < stroke < m*v0/c, with Bi in ({weight_N / (c * v0):.6g}, inf) "
            f"(f_y > m*g = {weight_N:.6g} N); with f_y <= m*g gravity wins and the mass never stops"
        )
    from scipy.optimize import brentq  # here, not at import: `mrseat tune --help` must not wait for scipy

    def excess_stroke(net_N: float) -> float:
        return _drop_stroke(m, c, net_N, v0) - S

    net_N = brentq(excess_stroke, 0.0, m * v0**2 / S, xtol=_BRENTQ_XTOL_N, rtol=_BRENTQ_RTOL,
                   maxiter=_BRENTQ_MAXITER)
    return (weight_N + net_N) / (c * v0)


# --------------------------------------------------------------------------- spring mount, no gravity


def _mount_args(mass, damping, yield_force, spring):
    return (
        _checked("mass", mass),
        _checked("damping", damping),
        _checked("yield_force", yield_force),
        _checked("spring", spring),
    )


def damping_ratio(mass, damping, spring) -> float:
    """zeta = c / (2 sqrt(k m)); < 1 under-, = 1 critically, > 1 over-damped."""
    m, c, k = _checked("mass", mass), _checked("damping", damping), _checked("spring", spring)
    return c / (2.0 * math.sqrt(k * m))


def _unit_responses(t_s: np.ndarray, sigma: float, omega2: float):
    """(EC, ES) of m u'' + c u' + k u = 0, sigma = c/(2m), omega2 = k/m.

    EC = e^(-sigma t) cos(wd t) | 1 | cosh(beta t) and ES = e^(-sigma t) sin(wd t)/wd | t |
    sinh(beta t)/beta for under-, critically- and over-damped; ES is the response to a unit
    initial velocity.  These forms stay accurate near zeta = 1 and do not overflow when heavily
    over-damped (e^(-sigma t) cosh/sinh via the slow root r1 = -omega^2/(sigma + beta)).
    """
    omega = math.sqrt(omega2)
    if sigma < omega:  # under-damped
        wd = math.sqrt((omega - sigma) * (omega + sigma))
        decay = np.exp(-sigma * t_s)
        return decay * np.cos(wd * t_s), decay * np.sin(wd * t_s) / wd
    if sigma == omega:  # critically damped
        decay = np.exp(-sigma * t_s)
        return decay, decay * t_s
    beta = math.sqrt((sigma - omega) * (sigma + omega))
    slow = np.exp(-omega2 / (sigma + beta) * t_s)
    return 0.5 * slow * (1.0 + np.exp(-2.0 * beta * t_s)), slow * (-np.expm1(-2.0 * beta * t_s)) / (2.0 * beta)


_SERIES_TERMS = 24  # (sigma + omega) t <= 0.5: the terms fall at least like 0.5^n / (n + 1)!


def _es_integral(t_s: np.ndarray, sigma: float, omega2: float, ec: np.ndarray, es: np.ndarray) -> np.ndarray:
    """J(t) = integral of ES from 0 to t = (1 - EC - sigma ES)/omega^2, accurate to a few ulp.

    The compression depth is v0 ES - (f_y/m) J (see `mount_compression_trajectory`); written
    with (1 - ...)/omega^2 it would lose all digits when the spring barely acts during the stop
    (omega t << 1, a yield-dominated stop).  So:
    * (sigma + omega) t <= 0.5: Taylor series J = t^2 sum_n e_n/(n+1)!, e_1 = 1, e_2 = -2 sigma t,
      e_(n+2) = -2 sigma t e_(n+1) - omega^2 t^2 e_n (the ODE's recursion for ES's derivatives);
    * over-damped with 2 beta t >= 0.5: J = (t (e^(r1 t) - 1)/(r1 t) - ES)/(sigma + beta), no
      cancellation worse than a factor 5;
    * otherwise (1 - EC - sigma ES)/omega^2, where 1 - EC - sigma ES >= ~0.016 on the compression
      (its derivative omega^2 ES > 0 before the stop), so the direct form is accurate.
    """
    omega = math.sqrt(omega2)
    t_s = np.asarray(t_s, dtype=float)
    direct = (1.0 - ec - sigma * es) / omega2
    j = direct
    if sigma > omega:
        beta = math.sqrt((sigma - omega) * (sigma + omega))
        r1_t = -omega2 / (sigma + beta) * t_s
        safe = np.where(r1_t == 0.0, -1.0, r1_t)
        phi1 = np.where(r1_t == 0.0, 1.0, np.expm1(safe) / safe)
        j = np.where(2.0 * beta * t_s >= 0.5, (t_s * phi1 - es) / (sigma + beta), direct)
    small = (sigma + omega) * t_s <= 0.5
    if np.any(small):
        a = np.where(small, sigma * t_s, 0.0)
        b = np.where(small, omega2 * t_s * t_s, 0.0)
        e_prev, e_n = np.zeros_like(a), np.ones_like(a)  # e_0, e_1
        total, fact = np.zeros_like(a), 1.0
        for n in range(1, _SERIES_TERMS + 1):
            fact *= n + 1
            total = total + e_n / fact
            e_prev, e_n = e_n, -2.0 * a * e_n - b * e_prev
        j = np.where(small, t_s * t_s * total, j)
    return j


def _free_response(t_s: np.ndarray, u0: float, w0: float, m: float, c: float, k: float):
    """u, u' for m u'' + c u' + k u = 0, u(0) = u0, u'(0) = w0 (u = z - equilibrium):
    u = EC*u0 + ES*(w0 + sigma u0), u' = EC*w0 - ES*(sigma w0 + omega^2 u0)."""
    sigma, omega2 = c / (2.0 * m), k / m
    ec, es = _unit_responses(t_s, sigma, omega2)
    return ec * u0 + es * (w0 + sigma * u0), ec * w0 - es * (sigma * w0 + omega2 * u0)


def _compression_stop_time(m: float, c: float, f_y: float, k: float, v0: float) -> float:
    """First t > 0 with zdot = 0 in compression (u0 = -f_y/k, w0 = -v0): always finite.

    From u' = 0: tan(wd t) = v0 wd / Q (under), t = v0/Q (critical), tanh(beta t) = beta v0/Q
    (over), with Q = sigma v0 + f_y/m > 0.  Over-damped as t = ln(1 + 2 beta v0/(Q - beta v0))/(2 beta)
    with Q - beta v0 = v0 omega^2/(sigma + beta) + f_y/m, because beta v0/Q rounds to 1 when
    zeta >> 1.
    """
    omega2 = k / m
    omega = math.sqrt(omega2)
    sigma = c / (2.0 * m)
    q = sigma * v0 + f_y / m
    if sigma < omega:
        wd = math.sqrt((omega - sigma) * (omega + sigma))
        return math.atan2(v0 * wd, q) / wd
    if sigma == omega:
        return v0 / q
    beta = math.sqrt((sigma - omega) * (sigma + omega))
    q_minus = v0 * omega2 / (sigma + beta) + f_y / m
    return math.log1p(2.0 * beta * v0 / q_minus) / (2.0 * beta)


def _compression_state(t_s: np.ndarray, m: float, c: float, f_y: float, k: float, v0: float):
    """(z, zdot) in compression, written without the offset f_y/k (see `_es_integral`)."""
    sigma, omega2 = c / (2.0 * m), k / m
    ec, es = _unit_responses(t_s, sigma, omega2)
    depth = v0 * es - (f_y / m) * _es_integral(t_s, sigma, omega2, ec, es)
    depth_rate = v0 * ec - (sigma * v0 + f_y / m) * es
    return -depth, -depth_rate


def _compression_stop(m, c, f_y, k, v0):
    t_stop = _compression_stop_time(m, c, f_y, k, v0)
    z, _ = _compression_state(np.asarray(t_stop), m, c, f_y, k, v0)
    return t_stop, float(z)


def mount_compression_trajectory(t, mass, damping, yield_force, spring, v0):
    """Closed-form compression phase of m z'' = -c z' - f_y sgn(z') - k z, z(0)=0, z'(0)=-v0.

    While z' < 0 the yield force is +f_y (= f_y,c), so the mass oscillates (under-damped), or
    relaxes (critically / over-damped), about z_eq = +f_y/k:

        -z(t) = v0 ES(t) - (f_y/m) J(t),   -z'(t) = v0 EC(t) - (sigma v0 + f_y/m) ES(t)

    with EC, ES the unit free responses and J = integral of ES (`_es_integral`); this form keeps
    full relative precision when the yield force dominates the spring.  The phase always ends in
    finite time at t_stop (`mount_compression_stop`); t beyond t_stop raises ValueError (what
    follows is the rebound, `mount_rebound_trajectory`, started at the compression stop).

    Returns (z [m], zdot [m/s]), floats for scalar t, arrays for array t.
    """
    m, c, f_y, k = _mount_args(mass, damping, yield_force, spring)
    v0 = _checked("v0", v0)
    t_s = _times(t)
    t_stop = _compression_stop_time(m, c, f_y, k, v0)
    if np.any(t_s > t_stop * (1.0 + 1e-12)):
        raise ValueError(f"t must lie in [0, {t_stop:.6g}] s, the compression phase (it ends when zdot = 0)")
    return _out(*_compression_state(t_s, m, c, f_y, k, v0))


def mount_compression_stop(mass, damping, yield_force, spring, v0) -> tuple[float, float]:
    """(t_stop [s], z_stop [m]) at the end of compression (zdot = 0); z_stop < 0."""
    m, c, f_y, k = _mount_args(mass, damping, yield_force, spring)
    v0 = _checked("v0", v0)
    return _compression_stop(m, c, f_y, k, v0)


def _rebound_args(mass, damping, yield_force, spring, z_start):
    m, c, f_y, k = _mount_args(mass, damping, yield_force, spring)
    lo, _, unit, _ = INPUT_RANGES["z_start"]
    try:
        z0 = float(z_start)
    except (TypeError, ValueError):
        z0 = math.nan  # reported below
    if not (math.isfinite(z0) and lo <= z0 <= 0.0):
        raise ValueError(f"z_start must be finite and <= 0 m (the compression stop), in [{lo:g}, 0] {unit}, "
                         f"got {z_start!r}")
    return m, c, f_y, k, z0


def _rebound_decrement(m: float, c: float, k: float) -> float:
    """D = exp(-pi zeta/sqrt(1 - zeta^2)) = exp(-sigma pi/wd), the rebound's amplitude ratio over
    half a damped period (under-damped only)."""
    omega = math.sqrt(k / m)
    sigma = c / (2.0 * m)
    wd = math.sqrt((omega - sigma) * (omega + sigma))
    return math.exp(-sigma * math.pi / wd)


def _rebound_stop(m, c, f_y, k, z0):
    """(t_stop, z_end) of the rebound from rest at z0 <= 0 (see `mount_rebound_stop`)."""
    if k * -z0 <= f_y:  # spring cannot overcome the yield force: static friction holds the mass
        return 0.0, z0
    omega = math.sqrt(k / m)
    sigma = c / (2.0 * m)
    if sigma >= omega:  # creeps toward -f_y/k, zdot > 0 for all t: stops only as t -> inf
        return math.inf, -f_y / k
    wd = math.sqrt((omega - sigma) * (omega + sigma))
    # from rest, u' = -(omega^2/wd) u0 e^(-sigma t) sin(wd t): first zero at half a damped period,
    # where u = -u0 D; z_end = -f_y/k + (|z0| - f_y/k) D
    decrement = _rebound_decrement(m, c, k)
    return math.pi / wd, -z0 * decrement - (f_y / k) * (1.0 + decrement)


def mount_rebound_trajectory(t, mass, damping, yield_force, spring, z_start):
    """Closed-form rebound stroke from rest at z_start <= 0, t from the start of the rebound.

    yield_force is the rebound's own yield force f_y,r; while z' > 0 it opposes the upward motion,
    m z'' = -c z' - f_y,r - k z, so the motion is about z_eq = -f_y,r/k (below the rest position):
    u = z + f_y,r/k starts at u0 = z_start + f_y,r/k with u' = 0 (`_free_response`).  If
    k |z_start| <= f_y,r the spring cannot beat the yield force and the mass stays (returns
    (z_start, 0)).  Under-damped, the rebound ends after half a damped period; critically /
    over-damped it never ends (the mass creeps toward -f_y,r/k).  t beyond the rebound stop
    raises ValueError.  After the soft landing z_start = -S (see `bingham_mount_rebound`).
    """
    m, c, f_y, k, z0 = _rebound_args(mass, damping, yield_force, spring, z_start)
    t_s = _times(t)
    t_stop, _ = _rebound_stop(m, c, f_y, k, z0)
    if t_stop == 0.0:
        return _out(np.full_like(t_s, z0), np.zeros_like(t_s))
    if np.any(t_s > t_stop * (1.0 + 1e-12)):
        raise ValueError(f"t must lie in [0, {t_stop:.6g}] s, the rebound phase (it ends when zdot = 0)")
    u, w = _free_response(t_s, z0 + f_y / k, 0.0, m, c, k)
    return _out(-f_y / k + u, w)


def mount_rebound_stop(mass, damping, yield_force, spring, z_start) -> tuple[float, float]:
    """(t_stop [s], z_end [m]) of the rebound from rest at z_start <= 0 with yield force f_y,r.

    * k |z_start| <= f_y,r: no rebound, (0, z_start).
    * under-damped: t_stop = pi/wd, z_end = -f_y,r/k + (|z_start| - f_y,r/k) D,
      D = exp(-pi zeta/sqrt(1 - zeta^2)): the oscillation about -f_y,r/k keeps the fraction D of
      its amplitude |z_start| - f_y,r/k over half a damped period.
    * critically / over-damped: (inf, -f_y,r/k), the limit approached as t -> inf.
    """
    return _rebound_stop(*_rebound_args(mass, damping, yield_force, spring, z_start))


def _mount_inputs(mass, stroke, damping, spring, v0):
    return (_checked("mass", mass), _checked("stroke", stroke), _checked("damping", damping),
            _checked("spring", spring), _checked("v0", v0))


def _require_soft_landing(m: float, S: float, c: float, k: float, v0: float) -> None:
    """The compression can end at rest at z = -S iff S <= A0, the depth of the linear mount."""
    depth_linear_m = -_compression_stop(m, c, 0.0, k, v0)[1]
    if S > depth_linear_m:
        raise ValueError(
            f"no soft landing in compression: even with no yield force (Bi = 0) the mount stops "
            f"at {depth_linear_m:.6g} m, short of the stroke {S:.6g} m; reachable strokes are "
            f"0 < stroke <= {depth_linear_m:.6g} m (and the rebound, which starts at z = -stroke, "
            f"has no start)"
        )


def _require_underdamped(m: float, c: float, k: float) -> None:
    zeta = c / (2.0 * math.sqrt(k * m))
    if zeta >= 1.0:
        raise ValueError(
            f"no dead-beat return: damping ratio zeta = c/(2*sqrt(k*m)) = {zeta:.6g} >= 1; the "
            f"rebound from rest at z = -stroke then never stops in finite time (it creeps toward "
            f"-f_y,r/k). Needs 0 < zeta < 1, i.e. damping < {2.0 * math.sqrt(k * m):.6g} N*s/m"
        )


def _compression_yield(m: float, S: float, c: float, k: float, v0: float) -> float:
    """f_y,c [N] of the soft landing; the stroke must be reachable (`_require_soft_landing`)."""
    # at f_y = m v0^2/S the yield work alone would stop the mass within S/2, so the depth is < S
    f_hi_N = m * v0**2 / S
    from scipy.optimize import brentq  # here, not at import (see bingham_payload)

    def excess_depth(f_y_N: float) -> float:
        return -_compression_stop(m, c, f_y_N, k, v0)[1] - S

    return brentq(excess_depth, 0.0, f_hi_N, xtol=_BRENTQ_XTOL_N, rtol=_BRENTQ_RTOL, maxiter=_BRENTQ_MAXITER)


def _rebound_yield(m: float, S: float, c: float, k: float) -> float:
    """f_y,r [N] = k S D/(1 + D) of the dead-beat return from rest at -S (under-damped only)."""
    decrement = _rebound_decrement(m, c, k)
    return k * S * (decrement / (1.0 + decrement))


def bingham_mount_compression(mass, stroke, damping, spring, v0) -> float:
    """Bi_c = f_y,c/(c v0): soft landing in compression, zdot = 0 exactly when z = -S.

    How: the compression depth |z_stop|(f_y) decreases strictly from A0 (f_y = 0, linear
    mount) toward 0, so brentq on |z_stop|(f_y) - S over [0, m v0^2/S] (yield work alone would
    stop it within S/2 there) gives the unique root.  Exists iff 0 < S <= A0 (any damping ratio);
    a stroke S > A0 is never reached, even without yield force: ValueError.
    """
    m, S, c, k, v0 = _mount_inputs(mass, stroke, damping, spring, v0)
    _require_soft_landing(m, S, c, k, v0)
    return _compression_yield(m, S, c, k, v0) / (c * v0)


def bingham_mount_rebound(mass, stroke, damping, spring, v0) -> float:
    """Bi_r = f_y,r/(c v0): the rebound from the soft landing (z = -S, zdot = 0) comes to rest
    exactly at z = 0 (dead-beat: no overshoot, the stroke fully recovered).  SPEC section 4.

    Derivation.  While zdot > 0 the rebound yield force opposes the upward motion,
    m z'' = -c z' - f_y,r - k z, a damped oscillation about z_eq = -f_y,r/k.  With
    u = z + f_y,r/k it starts from rest at u0 = -S + f_y,r/k, so
    u'(t) = -(omega_n^2/wd) u0 e^(-sigma t) sin(wd t): zdot > 0 (if u0 < 0) until the first zero
    at t_r = pi/wd, half a damped period, where u = -u0 D with D = exp(-pi zeta/sqrt(1 - zeta^2)):

        z_end = -f_y,r/k + (S - f_y,r/k) D.

    z_end falls linearly with f_y,r, from S D > 0 (overshoot) at f_y,r = 0 to -S at f_y,r = k S,
    so z_end = 0 has exactly one root, in closed form (no iteration needed):

        f_y,r = k S D/(1 + D),   Bi_r = (S omega_n/v0) D / (2 zeta (1 + D)).

    Consequences, all tested:
    * f_y,r/(k S) = D/(1 + D) lies in (0, 1/2): the rebound yield force never exceeds k S/2, so
      the spring always beats it at -S (k S > f_y,r: the rebound does start), whatever zeta.  As
      zeta -> 0, f_y,r -> k S/2, the Coulomb oscillator's half-cycle loss 2 f/k = S.
    * f_y,r depends on k, S and zeta only; not on v0, nor on the compression (Bi_c).  Bi_r is a
      function of zeta and the stroke number S omega_n/v0 only, proportional to S/v0 at fixed
      mass, damping and spring, and it falls strictly as zeta grows (D/zeta does).
    * The end state z = 0, zdot = 0 is an equilibrium: the spring force is 0 there, so any yield
      force >= 0 holds it; nothing more is needed after t_r.
    * Near zeta = 1, D -> 0 (2.6e-10 at zeta = 0.99; 0.0 in float within ~9e-6 of 1) and Bi_r -> 0.

    Exists iff (1) the compression can land at -S, S <= A0 (`bingham_mount_compression`: the
    rebound's start state exists), and (2) the mount is under-damped, zeta = c/(2 sqrt(k m)) < 1:
    for zeta >= 1 the rebound from rest never stops in finite time (it creeps toward -f_y,r/k,
    reaching 0 only as t -> inf with f_y,r = 0).  Otherwise ValueError with the reason.
    """
    m, S, c, k, v0 = _mount_inputs(mass, stroke, damping, spring, v0)
    _require_soft_landing(m, S, c, k, v0)
    _require_underdamped(m, c, k)
    return _rebound_yield(m, S, c, k) / (c * v0)


def bingham_mount(mass, stroke, damping, spring, v0) -> tuple[float, float]:
    """(Bi_c, Bi_r) for the spring mount, no gravity: two optima used in sequence (SPEC section 4).

    Bi_c: the compression stroke's, soft landing at rest at z = -S (`bingham_mount_compression`);
    exists iff S <= A0, the depth of the linear mount without yield force.
    Bi_r: the rebound stroke's own, from (-S, 0) to rest exactly at z = 0
    (`bingham_mount_rebound`); exists iff also zeta < 1.  ValueError, with the reason, if either
    is missing.  Bi_c and Bi_r are not ordered in general.
    """
    s = mount_summary(mass, stroke, damping, spring, v0)
    return s["bingham_compression"], s["bingham_rebound"]


def mount_summary(mass, stroke, damping, spring, v0) -> dict[str, float]:
    """What `mrseat tune bingham --spring` prints: both Bingham numbers (the contract keys
    bingham_compression, bingham_rebound) and, with units in the names, the yield forces of the
    two strokes, the damping ratio and the duration of each stroke.

    compression_time_s: from the impact to the soft landing at -S; rebound_time_s: pi/wd, half
    a damped period, from -S back to rest at 0.
    """
    m, S, c, k, v0 = _mount_inputs(mass, stroke, damping, spring, v0)
    _require_soft_landing(m, S, c, k, v0)
    _require_underdamped(m, c, k)
    f_c_N = _compression_yield(m, S, c, k, v0)
    f_r_N = _rebound_yield(m, S, c, k)
    omega = math.sqrt(k / m)
    sigma = c / (2.0 * m)
    return {
        "bingham_compression": f_c_N / (c * v0),
        "bingham_rebound": f_r_N / (c * v0),
        "yield_force_compression_N": f_c_N,
        "yield_force_rebound_N": f_r_N,
        "damping_ratio": c / (2.0 * math.sqrt(k * m)),
        "compression_time_s": _compression_stop_time(m, c, f_c_N, k, v0),
        "rebound_time_s": math.pi / math.sqrt((omega - sigma) * (omega + sigma)),
    }
