"""plant.c's fast paths against what they replace (issue 16: the 4-DOF firmware-in-the-loop drop's cost).

power_of (the proposed law's |x|^q without libm's pow) against pow itself (numpy's power on float64 is libm's pow):
exact for the exponents 1 and 2, within 1e-13 relative at any other exponent of the occupant laws' range, pow's own
answer where the fast path does not apply; its tables the correctly rounded values their comment names; a link's
two powers at once (power_pair) the same bits as one at a time;
saturating_tanh within 3 ulp of libm's tanh; the interpolation's segment hint changes no bit; and a 4-DOF drop's first 20 ms in the compiled
plant stay with the numpy kernel. The static functions are reached through a wrapper that includes plant.c.
"""
from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
from decimal import Decimal, getcontext

import numpy as np
import pytest
from test_native import numpy_tick  # the numpy reference of native.tick

from mrseat.physics import native
from mrseat.physics.integrate import substep_for
from mrseat.physics.occupant import LAWS, load_occupant
from mrseat.physics.scenarios import build

PLANT_C = native.SOURCES[0]
WRAPPER = """
#include "{plant}"
double test_power_of(double x, double q) {{ return power_of(x, q, power_kind(q)); }}
double test_power_general(double x, double q) {{ return power_general(x, q); }}
double test_tanh(double x) {{ return saturating_tanh(x); }}
void test_power_pair(double x0, double q0, double x1, double q1, double *y)
{{
    power_pair(x0, q0, x1, q1, &y[0], &y[1]);
}}
double test_interp(double x, const double *xp, const double *fp, int32_t n, double step, int32_t *segment)
{{
    return interp(x, xp, fp, n, step, segment);
}}
"""


@pytest.fixture(scope="module")
def lib(tmp_path_factory) -> ctypes.CDLL:
    compiler = shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler (apt-get install gcc)")
    directory = tmp_path_factory.mktemp("plant_wrapper")
    source = directory / "wrapper.c"
    source.write_text(WRAPPER.format(plant=PLANT_C))
    path = directory / "libwrapper.so"
    # -Wno-unused-function: the wrapper uses some of plant.c's statics, not all
    proc = subprocess.run([compiler, *native.CFLAGS, "-Wno-unused-function", str(source), "-o", str(path), "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    library = ctypes.CDLL(str(path))
    for name in ("test_power_of", "test_power_general"):
        getattr(library, name).argtypes = [ctypes.c_double, ctypes.c_double]
        getattr(library, name).restype = ctypes.c_double
    library.test_power_pair.argtypes = [ctypes.c_double] * 4 + [ctypes.c_void_p]
    library.test_power_pair.restype = None
    library.test_tanh.argtypes = [ctypes.c_double]
    library.test_tanh.restype = ctypes.c_double
    library.test_interp.argtypes = [ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int32, ctypes.c_double,
                                    ctypes.POINTER(ctypes.c_int32)]
    library.test_interp.restype = ctypes.c_double
    return library


def _occupant_exponents() -> list[float]:
    exponents = set()
    for name in ("50th-male", "5th-female", "95th-male"):
        for group in load_occupant(name).groups:
            if group.law == "proposed":
                for key in ("gamma", "psi"):
                    exponents.update(np.ravel(group.params[key]).tolist())
    return sorted(exponents)


def test_tables_are_the_correctly_rounded_values():
    getcontext().prec = 60
    text = PLANT_C.read_text()

    def table(name: str) -> list[float]:
        body = re.search(rf"static const double {name}\[32\] = \{{(.*?)\}};", text, re.S)
        assert body, f"table {name} not found in {PLANT_C}"
        return [float.fromhex(v) for v in re.findall(r"-?0x[0-9a-fA-Fp.+-]+", body.group(1))]

    inverse, centre, fraction = table("LOG_INVERSE"), table("LOG2_OF_CENTRE"), table("EXP2_FRACTION")
    tail = table("EXP2_TAIL")
    assert len(inverse) == len(centre) == len(fraction) == len(tail) == 32
    ln2 = Decimal(2).ln()
    for i in range(32):
        assert inverse[i] == 1.0 / (1.0 + (i + 0.5) / 32.0)  # the double nearest 1 / centre (one rounding)
        assert centre[i] == float(-Decimal(inverse[i]).ln() / ln2)
        assert fraction[i] == float((ln2 * i / 32).exp())
        assert tail[i] == float((ln2 * i / 32).exp() - Decimal(fraction[i]))  # what rounding the fraction left
    # saturating_tanh's ln 2 / 32 in two parts: a 32-bit head (n times it is exact for n < 2^21) and the rest
    constants = {name: float.fromhex(value) for name, value in
                 re.findall(r"#define (MRS_LN2_32_HI|MRS_LN2_32_LO|MRS_32_LOG2E) (-?0x[0-9a-fA-Fp.+-]+)", text)}
    head, rest = constants["MRS_LN2_32_HI"], constants["MRS_LN2_32_LO"]
    mantissa = math.frexp(head)[0] * 2.0 ** 32
    assert mantissa == int(mantissa)  # 32 significant bits
    assert abs(Decimal(head) + Decimal(rest) - ln2 / 32) <= Decimal(math.ulp(rest)) / 2  # the rest, rounded once
    assert constants["MRS_32_LOG2E"] == float(32 / ln2)


def test_power_is_pow_within_1e_13(lib):
    """Over the occupant laws' exponent range (occupant.py, 0.1-10) and the config's own exponents, bases from
    1e-12 (a link at rest) to 10 (far beyond any deflection in m or rate in m/s)."""
    low, high = LAWS["proposed"].ranges["gamma"]
    rng = np.random.default_rng(16)
    exponents = np.concatenate([_occupant_exponents(), rng.uniform(low, high, 40), [low, high, 1.5, 3.0]])
    bases = np.concatenate([np.geomspace(1e-12, 10.0, 400), rng.uniform(0.0, 1.0, 200) ** 4])
    worst = 0.0
    for q in exponents:
        fast = np.array([lib.test_power_of(float(x), float(q)) for x in bases])
        exact = np.power(bases, q)
        tiny = exact < 1e-300  # 2^-1000 and below goes to pow: compared exactly below
        relative = np.abs(fast[~tiny] - exact[~tiny]) / exact[~tiny]
        worst = max(worst, float(np.max(relative)))
        np.testing.assert_array_equal(fast[tiny], exact[tiny])
    assert worst < 1e-13, worst
    assert worst > 0.0  # the fast path ran (this is not pow itself)


def test_exact_exponents_and_special_bases_are_pow(lib):
    bases = [0.0, 5e-324, 2.2e-308, 1e-200, 0.3, 1.0, 7.0, 1e200, np.inf, np.nan]
    with np.errstate(over="ignore"):  # 1e200^2: inf, as pow says
        for q in (1.0, 2.0):
            for x in bases:
                np.testing.assert_array_equal(lib.test_power_of(x, q), np.power(x, q), err_msg=f"{x}^{q}")
    for q in (0.0, 0.816, 2.034, 5.592, np.nan, np.inf):
        for x in (0.0, 5e-324, 1e-310, np.inf, np.nan):  # not a positive normal: pow's answer
            np.testing.assert_array_equal(lib.test_power_general(x, q), np.power(x, q), err_msg=f"{x}^{q}")
    assert lib.test_power_general(1e-300, 10.0) == np.power(1e-300, 10.0)  # a result below the normal range


def test_a_pair_is_two_single_powers_bit_for_bit(lib):
    """power_pair (a link's two powers in one vector register) is power_general lane by lane, its fall-backs too."""
    rng = np.random.default_rng(5)
    bases = np.concatenate([np.geomspace(1e-12, 10.0, 300), [0.0, 5e-324, 1e-300, np.inf, np.nan, 1.0]])
    out = np.empty(2)
    for _ in range(3000):
        x0, x1 = rng.choice(bases, 2)
        q0, q1 = rng.uniform(0.1, 10.0, 2)
        lib.test_power_pair(x0, q0, x1, q1, out.ctypes.data)
        np.testing.assert_array_equal(out, [lib.test_power_general(x0, q0), lib.test_power_general(x1, q1)])


def test_saturating_tanh_is_tanh_within_3_ulp(lib):
    """plant.c's tanh (issue 16: libm's tanh and expm1 were ~7 % of a 4-DOF drop) against libm's (math.tanh,
    within half an ulp of the exact value): at most 3 ulp apart over |x| < 22 (densely, both branches and the
    switch between them at 1/16), +-1 exactly beyond, odd, signed zeros and NaN kept."""
    rng = np.random.default_rng(16)
    x = np.concatenate([np.geomspace(1e-300, 22.0, 40001), rng.uniform(0.0, 22.0, 40000),
                        np.nextafter(0.0625, [0.0, 1.0]), [0.0625, 2.0 ** -28, 1e-8, 0.1015, 21.999999999]])
    worst = 0.0
    for value in x:
        got, want = lib.test_tanh(float(value)), math.tanh(float(value))
        ulp = math.ulp(want)
        worst = max(worst, abs(got - want) / ulp)
        assert lib.test_tanh(-float(value)) == -got
    assert worst <= 3.0, worst
    for value in (22.0, 23.5, 1e300, math.inf):
        assert lib.test_tanh(value) == 1.0 and lib.test_tanh(-value) == -1.0
    assert math.copysign(1.0, lib.test_tanh(-0.0)) == -1.0 and lib.test_tanh(0.0) == 0.0
    assert math.isnan(lib.test_tanh(float("nan")))


@pytest.mark.parametrize("step", [0.0, 0.1])
def test_interp_segment_hint_changes_no_value(lib, step):
    """The value from any starting segment equals the value of a fresh search (and np.interp)."""
    xp = np.arange(0.0, 6.05, 0.1) if step else np.array([0.0, 10.0, 35.0, 80.0, 150.0, 260.0, 400.0])
    fp = np.sqrt(xp) * 1e3 + 5.0 * xp
    n = xp.size
    rng = np.random.default_rng(3)
    for x in np.concatenate([rng.uniform(-1.0, xp[-1] + 1.0, 300), xp, [xp[-1] + 1.0]]):
        fresh = ctypes.c_int32(-1)
        reference = lib.test_interp(float(x), xp.ctypes.data, fp.ctypes.data, n, step, ctypes.byref(fresh))
        assert reference == pytest.approx(np.interp(x, xp, fp), rel=1e-15, abs=1e-12)
        for start in (0, n // 2, n - 2, int(rng.integers(0, n - 1))):
            hint = ctypes.c_int32(start)
            assert lib.test_interp(float(x), xp.ctypes.data, fp.ctypes.data, n, step, ctypes.byref(hint)) == reference


def test_a_4dof_drop_stays_with_the_numpy_kernel(settings):
    """20 ms of a 4-DOF sink-rate stroke (40 control ticks of 20 substeps: 3200 derivative calls) in the compiled
    plant and in the numpy kernel, from the impact, the coil driven: the states and rows agree to 1e-13 of their
    largest values (6e-16 measured: the fast |x|^q moves nothing a drop shows)."""
    system = build("sink-rate", {"v0": 7.5, "occupant": "50th-male"}).system
    tick_s = 5e-4
    substeps = int(np.ceil(tick_s / substep_for(system, settings) - 1e-9))
    dt = tick_s / substeps
    y0 = system.initial_state(7.5, 1)
    y0[2 * system.n_bodies + 1] = 0.0
    state = np.ascontiguousarray(np.vstack([y0, [[0.0], [0.0]]]))
    packed = native.pack(system)
    y_c, y_np, t_c, t_np = state.copy(), state.copy(), 0.0, 0.0
    rows_c, rows_np = [], []
    for k in range(40):
        duty = 0.8 if k < 6 else 0.3 + 0.02 * (k % 7)  # a current rise, then a varying hold
        t_c, rows, _ = native.tick(packed, t_c, native.ActuatedState(y_c, system.n_state), substeps, dt, duty, 1)
        rows_c.append(rows)
        t_np, y_np, rows = numpy_tick(system, t_np, y_np, substeps, dt, duty)
        rows_np.append(rows)
    rows_c, rows_np = np.vstack(rows_c), np.vstack(rows_np)
    assert np.max(rows_np[:, 1]) > 0.05  # it stroked
    np.testing.assert_allclose(y_c, y_np, rtol=1e-13, atol=1e-13 * np.max(np.abs(y_np)))
    scale = np.max(np.abs(rows_np), axis=0)
    np.testing.assert_allclose(rows_c, rows_np, rtol=1e-13, atol=1e-13 * np.max(scale))
