/* The seat system's derivative and its fixed-step RK4, compiled (mrseat.physics.native).
 *
 * A line-for-line mirror of physics/plant.py Kernel.rates (and the coil of physics/actuated.py) for one drop,
 * so a sweep of thousands of drops and the SIL bench's plant run at C speed instead of numpy's per-call cost.
 * The arithmetic follows the Python expressions term by term in double precision (built with
 * -ffp-contract=off: no fused multiply-add), and the tests hold the two to 1e-12 relative; the numpy kernel
 * stays the reference and the only implementation of everything not here (analysis-mode yield laws).
 *
 * State of one drop (n_state doubles): positions (nb), velocities (nb), floor position, floor velocity, the
 * five energy integrals of plant.py, and for the actuated plant the coil current and field-equivalent current.
 * Host code, not firmware: double precision, no heap, no recursion, fixed maximum sizes.
 *
 * Speed (issue 16: a 4-DOF firmware-in-the-loop drop makes ~34 000 derivative calls): what does not change within
 * a call of the API (reciprocal masses, weights, how each link exponent is raised) is prepared once in an mrs_run;
 * the proposed law's |x|^q, ten a derivative, is power_of() below, not libm's pow (~85 instructions inline against
 * pow's ~140 and a call): exact for the exponents 1 and 2, sqrt for 0.5, otherwise 2^(q log2 x) from short tables,
 * within 1e-13 relative of pow, a link's two in one SSE2 register (power_pair); tanh is inline (within 3 ulp); the
 * table look-ups start from the last segment. tests/physics/test_native_power.py holds each against what it
 * replaces, test_native.py the plant to numpy.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#define MRS_PI 3.141592653589793 /* numpy.pi */

#define MRS_MAX_BODIES 8
#define MRS_MAX_LINKS 16
#define MRS_LINK_PARAMS 7
#define MRS_MAX_FLUID_POINTS 32
#define MRS_N_ENERGY 5
#define MRS_MAX_STATE (2 * MRS_MAX_BODIES + 2 + MRS_N_ENERGY + 2)

enum { LAW_PROPOSED = 0, LAW_LINEAR, LAW_CUBIC, LAW_LINEAR_ZETA, LAW_LIU_SEAT, LAW_LIU_SPINE };
enum { VISCOUS_QUADRATIC = 0, VISCOUS_LINEAR, VISCOUS_TABLE };
enum { YIELD_QUADRATIC = 0, YIELD_LINEAR, YIELD_FLUID_TABLE };
enum { PULSE_NONE = 0, PULSE_CONSTANT, PULSE_HALF_SINE, PULSE_TRIANGLE, PULSE_BASE_TABLE };

/* Return codes */
#define MRS_OK 0
#define MRS_BEYOND_TABLE 1 /* a speed past the viscous table (the binding raises: no silent clamp) */
#define MRS_BAD_ARGUMENT 2

/* One record row: t, stroke, v_rel, damper (positive compressing), accumulator, end stop, yield, lumbar,
 * floor acceleration, coil current, then the nb body accelerations. */
#define MRS_RECORD_FIXED 10

typedef struct {
    int32_t n_bodies;
    int32_t n_links;
    int32_t link_upper[MRS_MAX_LINKS];
    int32_t link_lower[MRS_MAX_LINKS];
    int32_t link_law[MRS_MAX_LINKS];
    double link_param[MRS_MAX_LINKS][MRS_LINK_PARAMS]; /* in the order of occupant.LAWS[law].params */
    double mass_kg[MRS_MAX_BODIES];
    double gravity_ms2;
    int32_t lumbar_link; /* link index whose force (negated) is the lumbar load, or -1 */
    int32_t lumbar_mass; /* body whose mass x acceleration is the lumbar load, or -1 */
    /* absorber */
    int32_t viscous_kind;
    double viscous_quadratic; /* N/(m/s)^2, or the linear damping (VISCOUS_LINEAR) in viscous_linear */
    double viscous_linear;
    const double *viscous_speed; /* VISCOUS_TABLE: speeds from 0 with a uniform step, and the forces */
    const double *viscous_force;
    int32_t viscous_n;
    double viscous_step;
    int32_t yield_kind;
    double yield_quadratic; /* YIELD_QUADRATIC: c I^2 + d I (YIELD_LINEAR: I max_yield / max_current) */
    double yield_linear;
    double max_current_A;
    double max_yield_N;
    double fluid_turns; /* YIELD_FLUID_TABLE: H_f = N I / L_eff, tau = interp(H_f), F = k tau */
    double fluid_length_m;
    double yield_per_stress_m2;
    double fluid_field[MRS_MAX_FLUID_POINTS];
    double fluid_stress[MRS_MAX_FLUID_POINTS];
    int32_t fluid_n;
    double tanh_sharpness_s_per_m;
    double seal_friction_N;
    double end_stiffness_N_per_m;
    double end_damping_N_s_per_m;
    double stroke_limit_m;
    double accumulator_preload_N; /* precharge x rod area */
    double accumulator_stiffness_N_per_m;
    /* floor */
    int32_t pulse_kind;
    double pulse_peak_ms2; /* PULSE_CONSTANT: the constant acceleration */
    double pulse_duration_s;
    double pulse_rise_s;
    double pulse_fall_s;
    double pulse_start_s;
    /* coil (the actuated plant) */
    double coil_resistance_ohm;
    double coil_inductance_H;
    double coil_bus_voltage_V;
    double field_lag_s;
    /* PULSE_BASE_TABLE (pulse.BaseMotion): the floor's acceleration sampled every base_step_s from t = 0, and the
     * seat pan held to the floor (occupant identification on a measured seat-pan acceleration) */
    const double *base_accel_ms2;
    int32_t base_n;
    double base_step_s;
} mrs_plant;

typedef struct {
    double stroke_m, rel_velocity_m_s, damper_N, accumulator_N, end_stop_N, yield_N, lumbar_N, floor_accel_ms2;
    double accel_ms2[MRS_MAX_BODIES];
} mrs_outputs;

typedef struct {
    int32_t n_records;   /* records written (the record grid from t = 0) */
    int32_t stop_record; /* first record, after stroking started, that no longer strokes; -1 if never */
    int32_t settled;     /* 1: quiet for settle_s (run()'s stopping rule), 0: max steps reached */
    int32_t status;
    double peak_stroke_m, peak_load_N, peak_pelvis_ms2, peak_chest_ms2, peak_lumbar_N;
} mrs_drop_result;

int32_t mrs_plant_sizeof(void)
{
    return (int32_t)sizeof(mrs_plant);
}
int32_t mrs_drop_result_sizeof(void)
{
    return (int32_t)sizeof(mrs_drop_result);
}
int32_t mrs_plant_max_bodies(void)
{
    return MRS_MAX_BODIES;
}
int32_t mrs_plant_max_links(void)
{
    return MRS_MAX_LINKS;
}

static double clip(double x, double lo, double hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

/* ---- |x|^q of the proposed law ------------------------------------------------------------------------------------
 * x^q = 2^(q log2 x). log2 x = k + log2(c_i) + log1p(r)/ln 2 with m = x / 2^k in [1, 2), c_i the centre of m's 32nd
 * of [1, 2) and r = m / c_i - 1 (|r| <= 1/64, a degree-8 series); 2^y = 2^(n >> 5) 2^((n & 31) / 32) e^t with
 * n = round(32 y), t = (y - n / 32) ln 2 (|t| <= ln2 / 64, a degree-6 series). The error is mostly that of rounding
 * y = q log2 x: 2.2e-16 (|y| + 8) relative at most over 2e7 samples of x in [1e-12, 10], q in [0.1, 10] (so < 1e-13
 * there; pow is ~1e-16). Anything not a positive normal x, or |y| >= 1000, goes to pow. The tables: LOG_INVERSE[i]
 * the double nearest 1 / (1 + (i + 1/2) / 32), LOG2_OF_CENTRE[i] = -log2(LOG_INVERSE[i]), EXP2_FRACTION[j] =
 * 2^(j / 32), each correctly rounded, and EXP2_TAIL[j] = 2^(j / 32) - EXP2_FRACTION[j] rounded (saturating_tanh's
 * e^u - 1; tests/physics/test_native_power.py recomputes them with decimal). */
static const double LOG_INVERSE[32] = {
    0x1.f81f81f81f820p-1, 0x1.e9131abf0b767p-1, 0x1.dae6076b981dbp-1, 0x1.cd85689039b0bp-1, 0x1.c0e070381c0e0p-1,
    0x1.b4e81b4e81b4fp-1, 0x1.a98ef606a63bep-1, 0x1.9ec8e951033d9p-1, 0x1.948b0fcd6e9e0p-1, 0x1.8acb90f6bf3aap-1,
    0x1.8181818181818p-1, 0x1.78a4c8178a4c8p-1, 0x1.702e05c0b8170p-1, 0x1.6816816816817p-1, 0x1.6058160581606p-1,
    0x1.58ed2308158edp-1, 0x1.51d07eae2f815p-1, 0x1.4afd6a052bf5bp-1, 0x1.446f86562d9fbp-1, 0x1.3e22cbce4a902p-1,
    0x1.3813813813814p-1, 0x1.323e34a2b10bfp-1, 0x1.2c9fb4d812ca0p-1, 0x1.27350b8812735p-1, 0x1.21fb78121fb78p-1,
    0x1.1cf06ada2811dp-1, 0x1.1811811811812p-1, 0x1.135c81135c811p-1, 0x1.0ecf56be69c90p-1, 0x1.0a6810a6810a7p-1,
    0x1.0624dd2f1a9fcp-1, 0x1.0204081020408p-1,
};
static const double LOG2_OF_CENTRE[32] = {
    0x1.6e79685c2d212p-6, 0x1.0eb389fa29f9dp-4, 0x1.bc84240adabb9p-4, 0x1.32ae9e278ae19p-3, 0x1.84c2bd02f03b6p-3,
    0x1.d49ee4c32596cp-3, 0x1.11307dad30b74p-2, 0x1.37124cea4cdedp-2, 0x1.5c01a39fbd689p-2, 0x1.800a563161c53p-2,
    0x1.a33760a7f6051p-2, 0x1.c592fad295b57p-2, 0x1.e726aa1e754d3p-2, 0x1.03fda8b97997ep-1, 0x1.140c9faa1e543p-1,
    0x1.23c41d42727c8p-1, 0x1.3327c6ab49ca7p-1, 0x1.423b07e986aa8p-1, 0x1.510118708a8f9p-1, 0x1.5f7cff41e09b0p-1,
    0x1.6db196a761949p-1, 0x1.7ba18f93502e5p-1, 0x1.894f74b06ef8bp-1, 0x1.96bdad2acb5f6p-1, 0x1.a3ee7f38e181fp-1,
    0x1.b0e4126bcc86cp-1, 0x1.bda071cc67e6cp-1, 0x1.ca258dca93317p-1, 0x1.d6753e032ea0fp-1, 0x1.e29142e0e013fp-1,
    0x1.ee7b471b3a950p-1, 0x1.fa34e1177c234p-1,
};
static const double EXP2_FRACTION[32] = {
    0x1.0000000000000p+0, 0x1.059b0d3158574p+0, 0x1.0b5586cf9890fp+0, 0x1.11301d0125b51p+0, 0x1.172b83c7d517bp+0,
    0x1.1d4873168b9aap+0, 0x1.2387a6e756238p+0, 0x1.29e9df51fdee1p+0, 0x1.306fe0a31b715p+0, 0x1.371a7373aa9cbp+0,
    0x1.3dea64c123422p+0, 0x1.44e086061892dp+0, 0x1.4bfdad5362a27p+0, 0x1.5342b569d4f82p+0, 0x1.5ab07dd485429p+0,
    0x1.6247eb03a5585p+0, 0x1.6a09e667f3bcdp+0, 0x1.71f75e8ec5f74p+0, 0x1.7a11473eb0187p+0, 0x1.82589994cce13p+0,
    0x1.8ace5422aa0dbp+0, 0x1.93737b0cdc5e5p+0, 0x1.9c49182a3f090p+0, 0x1.a5503b23e255dp+0, 0x1.ae89f995ad3adp+0,
    0x1.b7f76f2fb5e47p+0, 0x1.c199bdd85529cp+0, 0x1.cb720dcef9069p+0, 0x1.d5818dcfba487p+0, 0x1.dfc97337b9b5fp+0,
    0x1.ea4afa2a490dap+0, 0x1.f50765b6e4540p+0,
};

static const double EXP2_TAIL[32] = {
    0x0.0p+0,
    0x1.d73e2a475b465p-55,
    0x1.8a62e4adc610bp-54,
    -0x1.6c51039449b3ap-54,
    -0x1.19041b9d78a76p-55,
    0x1.e016e00a2643cp-54,
    0x1.9b07eb6c70573p-54,
    0x1.612e8afad1255p-55,
    0x1.6f46ad23182e4p-55,
    -0x1.63aeabf42eae2p-54,
    0x1.ada0911f09ebcp-55,
    0x1.89b7a04ef80d0p-59,
    0x1.d4397afec42e2p-56,
    -0x1.07abe1db13cadp-55,
    0x1.6324c054647adp-54,
    -0x1.383c17e40b497p-54,
    -0x1.bdd3413b26456p-54,
    -0x1.16e4786887a99p-55,
    -0x1.41577ee04992fp-55,
    -0x1.d4c1dd41532d8p-54,
    0x1.6e9f156864b27p-54,
    -0x1.75fc781b57ebcp-57,
    0x1.c7c46b071f2bep-56,
    -0x1.d2f6edb8d41e1p-54,
    0x1.7a1cd345dcc81p-54,
    -0x1.5584f7e54ac3bp-56,
    0x1.11065895048ddp-55,
    0x1.503cbd1e949dbp-56,
    0x1.2ed02d75b3707p-55,
    -0x1.1a5cd4f184b5cp-54,
    -0x1.e9c23179c2893p-54,
    0x1.9d3e12dd8a18bp-54,
};
#define MRS_LOG2E 0x1.71547652b82fep0        /* 1 / ln 2 */
#define MRS_32_LOG2E 0x1.71547652b82fep+5    /* 32 / ln 2 */
#define MRS_LN2_32_HI 0x1.62e42ff000000p-6   /* ln 2 / 32 in 32 bits (n x it is exact) */
#define MRS_LN2_32_LO -0x1.718432a1b0e26p-40 /* the rest of ln 2 / 32 */
#define MRS_LN2 0x1.62e42fefa39efp-1

static double power_general(double x, double q)
{
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    if (bits - 0x0010000000000000ULL >= 0x7fe0000000000000ULL) {
        return pow(x, q); /* zero, subnormal, negative, inf or NaN */
    }
    const int64_t k = (int64_t)(bits >> 52) - 1023;
    const uint32_t i = (uint32_t)(bits >> 47) & 31u;
    const uint64_t mantissa_bits = (bits & 0x000fffffffffffffULL) | 0x3ff0000000000000ULL;
    double m;
    memcpy(&m, &mantissa_bits, sizeof m);
    const double r = m * LOG_INVERSE[i] - 1.0;
    const double r2 = r * r;
    const double r4 = r2 * r2;
    /* log1p(r) = r - r^2/2 + r^3/3 - ... - r^8/8, Estrin's scheme (short dependency chains) */
    const double low = r + r2 * (-0.5 + r * (1.0 / 3.0));
    const double high = (-0.25 + r * 0.2) + r2 * (-1.0 / 6.0 + r * (1.0 / 7.0));
    const double log1p_r = low + r4 * (high + r4 * -0.125);
    const double y = q * (((double)k + LOG2_OF_CENTRE[i]) + log1p_r * MRS_LOG2E);
    if (!(fabs(y) < 1000.0)) {
        return pow(x, q); /* near or past the ends of the normal range (or a NaN exponent) */
    }
    const double shifter = 0x1.8p47; /* its ulp is 1/32: y + shifter rounds y to a 32nd */
    const double shifted = y + shifter;
    uint64_t shifted_bits, shifter_bits;
    memcpy(&shifted_bits, &shifted, sizeof shifted_bits);
    memcpy(&shifter_bits, &shifter, sizeof shifter_bits);
    const int64_t n = (int64_t)(shifted_bits - shifter_bits); /* round(32 y) */
    const double t = (y - (shifted - shifter)) * MRS_LN2;     /* |t| <= ln2 / 64 */
    const double t2 = t * t;
    const double t4 = t2 * t2;
    const double exp_t =
        ((1.0 + t) + t2 * (0.5 + t * (1.0 / 6.0))) + t4 * ((1.0 / 24.0 + t * (1.0 / 120.0)) + t2 * (1.0 / 720.0));
    const uint64_t scale_bits = (uint64_t)((n >> 5) + 1023) << 52; /* 2^floor(y) */
    double scale;
    memcpy(&scale, &scale_bits, sizeof scale);
    return (EXP2_FRACTION[n & 31] * exp_t) * scale;
}

/* Two power_general at once (a link's |delta|^gamma and |rate|^psi) in one SSE2 register: the same IEEE operations
 * lane by lane, so the same bits as power_general; a lane the fast path does not cover is redone by it. */
typedef double mrs_v2d __attribute__((vector_size(16)));
typedef uint64_t mrs_v2u __attribute__((vector_size(16)));

static void power_pair(double x0, double q0, double x1, double q1, double *y0, double *y1)
{
    uint64_t b0, b1;
    memcpy(&b0, &x0, sizeof b0);
    memcpy(&b1, &x1, sizeof b1);
    if (b0 - 0x0010000000000000ULL >= 0x7fe0000000000000ULL || b1 - 0x0010000000000000ULL >= 0x7fe0000000000000ULL) {
        *y0 = power_general(x0, q0);
        *y1 = power_general(x1, q1);
        return;
    }
    const uint32_t i0 = (uint32_t)(b0 >> 47) & 31u;
    const uint32_t i1 = (uint32_t)(b1 >> 47) & 31u;
    const mrs_v2u bits = {b0, b1};
    const mrs_v2u mantissa_bits = (bits & 0x000fffffffffffffULL) | 0x3ff0000000000000ULL;
    const mrs_v2u exponent_bits = (bits >> 52) | 0x4330000000000000ULL; /* 2^52 + biased exponent, exactly */
    mrs_v2d m, exponent;
    memcpy(&m, &mantissa_bits, sizeof m);
    memcpy(&exponent, &exponent_bits, sizeof exponent);
    const mrs_v2d k = exponent - (0x1p52 + 1023.0);
    const mrs_v2d q = {q0, q1};
    const mrs_v2d inverse = {LOG_INVERSE[i0], LOG_INVERSE[i1]};
    const mrs_v2d centre = {LOG2_OF_CENTRE[i0], LOG2_OF_CENTRE[i1]};
    const mrs_v2d r = m * inverse - 1.0;
    const mrs_v2d r2 = r * r;
    const mrs_v2d r4 = r2 * r2;
    const mrs_v2d low = r + r2 * (-0.5 + r * (1.0 / 3.0));
    const mrs_v2d high = (-0.25 + r * 0.2) + r2 * (-1.0 / 6.0 + r * (1.0 / 7.0));
    const mrs_v2d log1p_r = low + r4 * (high + r4 * -0.125);
    const mrs_v2d y = q * ((k + centre) + log1p_r * MRS_LOG2E);
    if (!(fabs(y[0]) < 1000.0) || !(fabs(y[1]) < 1000.0)) {
        *y0 = power_general(x0, q0);
        *y1 = power_general(x1, q1);
        return;
    }
    const double shifter = 0x1.8p47;
    const mrs_v2d shifted = y + shifter;
    mrs_v2u shifted_bits;
    memcpy(&shifted_bits, &shifted, sizeof shifted_bits);
    uint64_t shifter_bits;
    memcpy(&shifter_bits, &shifter, sizeof shifter_bits);
    const mrs_v2u n_biased = shifted_bits - shifter_bits + (uint64_t)(1023 * 32); /* round(32 y) + 1023 * 32 > 0 */
    const mrs_v2d t = (y - (shifted - shifter)) * MRS_LN2;
    const mrs_v2d t2 = t * t;
    const mrs_v2d t4 = t2 * t2;
    const mrs_v2d exp_t =
        ((1.0 + t) + t2 * (0.5 + t * (1.0 / 6.0))) + t4 * ((1.0 / 24.0 + t * (1.0 / 120.0)) + t2 * (1.0 / 720.0));
    const mrs_v2u scale_bits = (n_biased >> 5) << 52;
    mrs_v2d scale;
    memcpy(&scale, &scale_bits, sizeof scale);
    const mrs_v2d fraction = {EXP2_FRACTION[n_biased[0] & 31u], EXP2_FRACTION[n_biased[1] & 31u]};
    const mrs_v2d result = (fraction * exp_t) * scale;
    *y0 = result[0];
    *y1 = result[1];
}

/* How a link exponent is applied, chosen once per API call: the exponents with an exact or correctly rounded
 * form, and the rest. */
enum { POWER_ONE = 0, POWER_TWO, POWER_HALF, POWER_GENERAL };

static int32_t power_kind(double q)
{
    return q == 1.0 ? POWER_ONE : (q == 2.0 ? POWER_TWO : (q == 0.5 ? POWER_HALF : POWER_GENERAL));
}

/* x^q for x = |...| >= 0, as pow(x, q) to 1e-13 relative. POWER_ONE is pow's answer exactly; x * x and sqrt are
 * correctly rounded and pow is within 0.52 ulp, so POWER_TWO and POWER_HALF differ from it in a last bit at most. */
static double power_of(double x, double q, int32_t kind)
{
    switch (kind) {
    case POWER_ONE:
        return x;
    case POWER_TWO:
        return x * x;
    case POWER_HALF:
        return sqrt(x);
    default:
        return power_general(x, q);
    }
}

/* tanh, with its saturation inline: libm returns +-1 exactly for |x| >= 22 (and so does any correctly rounded
 * tanh: 1 - tanh(22) < 2^-63), which is most of a stroke at 100 s/m. Below that (44 % of a 4-DOF drop's records:
 * before the impact and once the stroke ends) libm's tanh and its expm1 took ~7 % of the drop; this is ~35 % faster,
 * within 3 ulp of it (0.26 ulp on average; tests/physics/test_native_power.py). |x| < 1/16: the odd series to
 * x^13 (the next term is below 2^-60 relative). Otherwise tanh = m / (m + 2) with m = e^u - 1, u = 2|x|:
 * u = n ln2/32 + r (Cody-Waite, |r| <= ln2/64), e^u = 2^(n/32) e^r, and m = (S - 1) + (S p + S_tail (1 + p)) with
 * S = 2^(n/32) from EXP2_FRACTION, S_tail its rounding error (EXP2_TAIL) and p = e^r - 1 (degree 6), so m keeps
 * its relative accuracy as u falls. */
static double saturating_tanh(double x)
{
    const double a = fabs(x);
    if (!(a < 22.0)) {
        return a >= 22.0 ? copysign(1.0, x) : x; /* +-1, or the NaN */
    }
    double z;
    if (a < 0.0625) {
        const double s = a * a;
        const double s2 = s * s;
        const double s4 = s2 * s2;
        /* tanh(a) / a - 1 = -s/3 + 2 s^2/15 - 17 s^3/315 + 62 s^4/2835 - 1382 s^5/155925 + 21844 s^6/6081075 */
        const double series = s * ((-1.0 / 3.0 + s * (2.0 / 15.0)) + s2 * (-17.0 / 315.0 + s * (62.0 / 2835.0)) +
                                   s4 * (-1382.0 / 155925.0 + s * (21844.0 / 6081075.0)));
        z = a + a * series;
    } else {
        const double u = 2.0 * a;
        const double shifter = 0x1.8p52; /* its ulp is 1: u 32 / ln2 + shifter rounds to an integer */
        const double shifted = u * MRS_32_LOG2E + shifter;
        const double n_real = shifted - shifter;
        uint64_t shifted_bits, shifter_bits;
        memcpy(&shifted_bits, &shifted, sizeof shifted_bits);
        memcpy(&shifter_bits, &shifter, sizeof shifter_bits);
        const int64_t n = (int64_t)(shifted_bits - shifter_bits); /* 0 <= n < 2032 */
        const double r = (u - n_real * MRS_LN2_32_HI) - n_real * MRS_LN2_32_LO;
        const double r2 = r * r;
        const double r4 = r2 * r2;
        const double p =
            (r + r2 * (0.5 + r * (1.0 / 6.0))) + r4 * ((1.0 / 24.0 + r * (1.0 / 120.0)) + r2 * (1.0 / 720.0));
        const uint64_t scale_bits = (uint64_t)((n >> 5) + 1023) << 52;
        double scale;
        memcpy(&scale, &scale_bits, sizeof scale);
        const double big = EXP2_FRACTION[n & 31] * scale;
        const double small = EXP2_TAIL[n & 31] * scale;
        const double m = (big - 1.0) + (big * p + small * (1.0 + p));
        z = m / (m + 2.0);
    }
    return copysign(z, x);
}

/* What one API call computes once, not every derivative (the plant is constant over the call), and the segments
 * the table look-ups found last (where the next search starts: the answer does not depend on it). */
typedef struct {
    const mrs_plant *p;
    double inverse_mass[MRS_MAX_BODIES];  /* 1 / m, as plant.py's inverse_masses */
    double weight_N[MRS_MAX_BODIES];      /* m g, as plant.py's weights */
    int32_t elastic_power[MRS_MAX_LINKS]; /* LAW_PROPOSED: power_kind(gamma), power_kind(psi) */
    int32_t damping_power[MRS_MAX_LINKS];
    int32_t viscous_segment;
    int32_t fluid_segment;
} mrs_run;

static void prepare(mrs_run *run, const mrs_plant *p)
{
    run->p = p;
    for (int32_t i = 0; i < p->n_bodies; i++) {
        run->inverse_mass[i] = 1.0 / p->mass_kg[i];
        run->weight_N[i] = p->mass_kg[i] * p->gravity_ms2;
    }
    for (int32_t l = 0; l < p->n_links; l++) {
        run->elastic_power[l] = power_kind(p->link_param[l][2]);
        run->damping_power[l] = power_kind(p->link_param[l][5]);
    }
    run->viscous_segment = -1;
    run->fluid_segment = -1;
}

/* np.interp on a strictly increasing table (held at the ends). *segment: where the search starts, the segment found
 * on return (-1: none yet; `step` > 0 is then a uniform spacing to guess from). The segment is the one j with
 * xp[j] <= x < xp[j + 1] whatever the start, so the value does not depend on it: the hint only saves the search
 * (a state moves a segment or less between derivative calls). */
static double interp(double x, const double *xp, const double *fp, int32_t n, double step, int32_t *segment)
{
    if (!(x > xp[0])) {
        return fp[0];
    }
    if (!(x < xp[n - 1])) {
        return fp[n - 1];
    }
    int32_t j = *segment;
    if (j < 0 || j > n - 2) {
        j = 0;
        if (step > 0.0) {
            double guess = x / step;
            j = guess < (double)(n - 2) ? (int32_t)guess : n - 2;
        }
    }
    while (j > 0 && xp[j] > x) {
        j--;
    }
    while (j < n - 2 && xp[j + 1] <= x) {
        j++;
    }
    *segment = j;
    double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    return slope * (x - xp[j]) + fp[j];
}

static double viscous_force_N(mrs_run *run, double velocity_m_s, int32_t *status)
{
    const mrs_plant *p = run->p;
    double speed = fabs(velocity_m_s);
    switch (p->viscous_kind) {
    case VISCOUS_QUADRATIC:
        return (p->viscous_quadratic * speed + p->viscous_linear) * speed;
    case VISCOUS_LINEAR:
        return p->viscous_linear * speed;
    default:
        if (speed > p->viscous_speed[p->viscous_n - 1]) {
            *status = MRS_BEYOND_TABLE;
        }
        return interp(speed, p->viscous_speed, p->viscous_force, p->viscous_n, p->viscous_step, &run->viscous_segment);
    }
}

/* F_MR of a (field-equivalent) current, as the ForceLaw's yield_force_N. */
static double yield_of_current_N(mrs_run *run, double current_A)
{
    const mrs_plant *p = run->p;
    double current = clip(current_A, 0.0, p->max_current_A);
    switch (p->yield_kind) {
    case YIELD_QUADRATIC:
        return (p->yield_quadratic * current + p->yield_linear) * current;
    case YIELD_LINEAR:
        return current * p->max_yield_N / p->max_current_A;
    default: {
        double field = p->fluid_turns * current / p->fluid_length_m;
        return p->yield_per_stress_m2 *
               interp(field, p->fluid_field, p->fluid_stress, p->fluid_n, 0.0, &run->fluid_segment);
    }
    }
}

static double floor_accel_ms2(const mrs_plant *p, double t_s)
{
    double t = t_s - p->pulse_start_s;
    switch (p->pulse_kind) {
    case PULSE_CONSTANT:
        return p->pulse_peak_ms2;
    case PULSE_HALF_SINE: {
        double T = p->pulse_duration_s;
        if (t >= 0.0 && t <= T) {
            return p->pulse_peak_ms2 * sin(MRS_PI * clip(t, 0.0, T) / T);
        }
        return 0.0;
    }
    case PULSE_TRIANGLE:
        if (t >= 0.0 && t <= p->pulse_rise_s) {
            return p->pulse_peak_ms2 * t / p->pulse_rise_s;
        }
        if (t > p->pulse_rise_s && t <= p->pulse_duration_s) {
            return p->pulse_peak_ms2 * (p->pulse_duration_s - t) / p->pulse_fall_s;
        }
        return 0.0;
    case PULSE_BASE_TABLE: { /* as pulse.BaseMotion.accel_ms2: linear, held at the ends */
        const double *a = p->base_accel_ms2;
        const double x = t / p->base_step_s;
        if (!(x > 0.0)) {
            return a[0];
        }
        if (!(x < (double)(p->base_n - 1))) {
            return a[p->base_n - 1];
        }
        const int32_t j = x < (double)(p->base_n - 2) ? (int32_t)x : p->base_n - 2;
        return a[j] + (x - (double)j) * (a[j + 1] - a[j]);
    }
    default:
        return 0.0;
    }
}

/* Elastic and damping force of link l (occupant.py's laws); delta = z_upper - z_lower. */
static void link_forces(const mrs_run *run, int32_t l, double delta, double rate, double upper_mass, double *elastic,
                        double *damping)
{
    const mrs_plant *p = run->p;
    const double *q = p->link_param[l];
    switch (p->link_law[l]) {
    case LAW_PROPOSED: { /* alpha, beta, gamma, phi, chi, psi */
        double delta_power, rate_power;
        if (run->elastic_power[l] == POWER_GENERAL && run->damping_power[l] == POWER_GENERAL) {
            power_pair(fabs(delta), q[2], fabs(rate), q[5], &delta_power, &rate_power);
        } else {
            delta_power = power_of(fabs(delta), q[2], run->elastic_power[l]);
            rate_power = power_of(fabs(rate), q[5], run->damping_power[l]);
        }
        *elastic = (q[0] + q[1] * delta_power) * delta;
        *damping = (q[3] + q[4] * rate_power) * rate;
        break;
    }
    case LAW_LINEAR: /* k, c */
        *elastic = q[0] * delta;
        *damping = q[1] * rate;
        break;
    case LAW_CUBIC: /* k, c */
        *elastic = q[0] * (delta + delta * delta * delta);
        *damping = q[1] * (rate + rate * rate * rate);
        break;
    case LAW_LINEAR_ZETA: /* k, zeta */
        *elastic = q[0] * delta;
        *damping = 2.0 * q[1] * sqrt(upper_mass * q[0]) * rate;
        break;
    case LAW_LIU_SEAT: { /* coefficient, zeta */
        double stiffness = delta < 0.0 ? q[0] * (delta * delta) : 0.0;
        *elastic = stiffness * delta;
        *damping = 2.0 * q[1] * sqrt(upper_mass * stiffness) * rate;
        break;
    }
    default: { /* LAW_LIU_SPINE: k_extension, k0, k1, k2, delta_break, k_beyond, zeta */
        double compression = -delta;
        double quadratic = q[1] + q[2] * compression + q[3] * (compression * compression);
        double stiffness = compression < 0.0 ? q[0] : (compression <= q[4] ? quadratic : q[5]);
        *elastic = stiffness * delta;
        *damping = 2.0 * q[6] * sqrt(upper_mass * stiffness) * rate;
        break;
    }
    }
}

/* dy/dt of the seat system (n_state = 2 nb + 2 + 5) at (t, y) for a commanded yield force; outputs optional. */
static void rates(mrs_run *run, double t, const double *y, double yield_cmd_N, double *dy, mrs_outputs *out,
                  int32_t *status)
{
    const mrs_plant *p = run->p;
    const int32_t nb = p->n_bodies;
    const double *z = y;
    const double *zdot = y + nb;
    const double v_floor = y[2 * nb + 1];
    const double stroke = y[2 * nb] - z[0];
    const double v_rel = zdot[0] - v_floor;
    const double yield_N = fmin(fmax(yield_cmd_N, 0.0), p->max_yield_N);
    const double smooth_sign = saturating_tanh(p->tanh_sharpness_s_per_m * v_rel);
    const double damper = (viscous_force_N(run, v_rel, status) + yield_N + p->seal_friction_N) * smooth_sign;
    const double accumulator =
        stroke > 0.0 ? p->accumulator_preload_N + p->accumulator_stiffness_N_per_m * stroke : 0.0;
    const double end_damping = p->end_damping_N_s_per_m * -v_rel;
    const double bottom = stroke - p->stroke_limit_m;
    double end_stop = 0.0;
    if (bottom > 0.0) {
        end_stop += fmax(p->end_stiffness_N_per_m * bottom + end_damping, 0.0);
    }
    if (stroke < 0.0) {
        end_stop += fmin(p->end_stiffness_N_per_m * stroke + end_damping, 0.0);
    }
    const double seat_force = end_stop + accumulator - damper;

    double body_force[MRS_MAX_BODIES];
    double link_total[MRS_MAX_BODIES];
    for (int32_t i = 0; i < nb; i++) {
        body_force[i] = -run->weight_N[i];
        link_total[i] = 0.0;
    }
    body_force[0] += seat_force;
    double link_dissipation = 0.0;
    double lumbar = 0.0;
    for (int32_t l = 0; l < p->n_links; l++) {
        const int32_t upper = p->link_upper[l];
        const int32_t lower = p->link_lower[l];
        const double rate = zdot[upper] - zdot[lower];
        double elastic, damping;
        link_forces(run, l, z[upper] - z[lower], rate, p->mass_kg[upper], &elastic, &damping);
        const double force = elastic + damping;
        link_total[upper] -= force;
        link_total[lower] += force;
        link_dissipation += damping * rate;
        if (l == p->lumbar_link) {
            lumbar = -force;
        }
    }
    double *accel = dy + nb; /* written in place: dy[nb .. 2 nb) */
    for (int32_t i = 0; i < nb; i++) {
        if (p->n_links > 0) { /* as plant.py: body_force += incidence @ link_force */
            body_force[i] += link_total[i];
        }
        accel[i] = body_force[i] * run->inverse_mass[i];
    }
    const double floor_accel = floor_accel_ms2(p, t);
    if (p->pulse_kind == PULSE_BASE_TABLE) {
        accel[0] = floor_accel; /* the seat pan rides the measured base motion (stroke stays 0) */
    }
    if (p->lumbar_mass >= 0) {
        lumbar = p->mass_kg[p->lumbar_mass] * accel[p->lumbar_mass];
    }

    for (int32_t i = 0; i < nb; i++) {
        dy[i] = zdot[i];
    }
    dy[2 * nb] = v_floor;
    dy[2 * nb + 1] = floor_accel;
    double *e = dy + 2 * nb + 2;
    e[0] = damper * v_rel;
    e[1] = link_dissipation;
    e[2] = -end_stop * v_rel;
    e[3] = -accumulator * v_rel;
    e[4] = seat_force * v_floor;
    if (out != NULL) {
        out->stroke_m = stroke;
        out->rel_velocity_m_s = v_rel;
        out->damper_N = -damper;
        out->accumulator_N = accumulator;
        out->end_stop_N = end_stop;
        out->yield_N = yield_N;
        out->lumbar_N = lumbar;
        out->floor_accel_ms2 = floor_accel;
        memcpy(out->accel_ms2, accel, (size_t)nb * sizeof(double));
    }
}

/* The actuated plant's rates: the seat system plus the coil (duty held) and the field lag. */
static void actuated_rates(mrs_run *run, double t, const double *y, double duty, double *dy, mrs_outputs *out,
                           int32_t *status)
{
    const mrs_plant *p = run->p;
    const int32_t n = 2 * p->n_bodies + 2 + MRS_N_ENERGY;
    const double current = y[n];
    const double field = y[n + 1];
    rates(run, t, y, yield_of_current_N(run, field), dy, out, status);
    dy[n] = (clip(duty, -1.0, 1.0) * p->coil_bus_voltage_V - p->coil_resistance_ohm * current) / p->coil_inductance_H;
    dy[n + 1] = (fabs(current) - field) / p->field_lag_s;
}

/* dy/dt of the seat system alone (u: the yield force) or of the actuated plant (u: the duty). */
static void derivative(mrs_run *run, int32_t actuated, double t, const double *y, double u, double *dy,
                       mrs_outputs *out, int32_t *status)
{
    if (actuated) {
        actuated_rates(run, t, y, u, dy, out, status);
    } else {
        rates(run, t, y, u, dy, out, status);
    }
}

/* One classical RK4 step of n states, as integrate.rk4_step: y + (dt/6) (k1 + 2 k2 + 2 k3 + k4). */
static void rk4_step(mrs_run *run, int32_t actuated, double t, double *y, int32_t n, double dt, double u,
                     mrs_outputs *out, int32_t *status)
{
    double k1[MRS_MAX_STATE], k2[MRS_MAX_STATE], k3[MRS_MAX_STATE], k4[MRS_MAX_STATE];
    double stage[MRS_MAX_STATE] = {0.0}; /* set to n below; zeroed so the compiler can see it is never read unset */
    const double half = 0.5 * dt;
    derivative(run, actuated, t, y, u, k1, out, status);
    for (int32_t i = 0; i < n; i++) {
        stage[i] = y[i] + half * k1[i];
    }
    derivative(run, actuated, t + half, stage, u, k2, NULL, status);
    for (int32_t i = 0; i < n; i++) {
        stage[i] = y[i] + half * k2[i];
    }
    derivative(run, actuated, t + half, stage, u, k3, NULL, status);
    for (int32_t i = 0; i < n; i++) {
        stage[i] = y[i] + dt * k3[i];
    }
    derivative(run, actuated, t + dt, stage, u, k4, NULL, status);
    const double sixth = dt / 6.0;
    for (int32_t i = 0; i < n; i++) {
        y[i] = y[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

static int32_t valid(const mrs_plant *p)
{
    if (p == NULL || p->n_bodies < 1 || p->n_bodies > MRS_MAX_BODIES || p->n_links < 0 || p->n_links > MRS_MAX_LINKS ||
        p->lumbar_link >= p->n_links || p->lumbar_mass >= p->n_bodies) {
        return 0;
    }
    for (int32_t l = 0; l < p->n_links; l++) {
        if (p->link_upper[l] < 0 || p->link_upper[l] >= p->n_bodies || p->link_lower[l] < 0 ||
            p->link_lower[l] >= p->n_bodies || p->link_law[l] < LAW_PROPOSED || p->link_law[l] > LAW_LIU_SPINE) {
            return 0;
        }
    }
    if (p->viscous_kind == VISCOUS_TABLE &&
        (p->viscous_speed == NULL || p->viscous_force == NULL || p->viscous_n < 2)) {
        return 0;
    }
    if (p->yield_kind == YIELD_FLUID_TABLE && (p->fluid_n < 2 || p->fluid_n > MRS_MAX_FLUID_POINTS)) {
        return 0;
    }
    if (p->pulse_kind == PULSE_BASE_TABLE && (p->base_accel_ms2 == NULL || p->base_n < 2 || !(p->base_step_s > 0.0))) {
        return 0;
    }
    return 1;
}

static void write_record(double *row, double t, const mrs_outputs *o, double coil_current_A, int32_t nb)
{
    row[0] = t;
    row[1] = o->stroke_m;
    row[2] = o->rel_velocity_m_s;
    row[3] = o->damper_N;
    row[4] = o->accumulator_N;
    row[5] = o->end_stop_N;
    row[6] = o->yield_N;
    row[7] = o->lumbar_N;
    row[8] = o->floor_accel_ms2;
    row[9] = coil_current_A;
    memcpy(row + MRS_RECORD_FIXED, o->accel_ms2, (size_t)nb * sizeof(double));
}

/* The outputs of the actuated plant at its state (one record row, coil current included). */
int32_t mrs_plant_outputs(const mrs_plant *p, double t, const double *y, double *row)
{
    if (!valid(p) || y == NULL || row == NULL) {
        return MRS_BAD_ARGUMENT;
    }
    double dy[MRS_MAX_STATE];
    mrs_outputs out;
    int32_t status = MRS_OK;
    mrs_run run;
    prepare(&run, p);
    actuated_rates(&run, t, y, 0.0, dy, &out, &status);
    write_record(row, t, &out, y[2 * p->n_bodies + 2 + MRS_N_ENERGY], p->n_bodies);
    return status;
}

/* One control tick of the actuated plant (ActuatedPlant.tick): `substeps` RK4 steps of dt with the duty held,
 * a record row (outputs at the start of the substep) every `record_every` substeps. *t advances by dt a step.
 * end_row (optional): the record row at the final state, what the next tick's sensors read. */
int32_t mrs_plant_tick(const mrs_plant *p, double *t, double *y, int32_t substeps, double dt, double duty,
                       int32_t record_every, double *records, int32_t max_records, int32_t *n_records, double *end_row)
{
    if (!valid(p) || t == NULL || y == NULL || n_records == NULL || substeps < 1 || record_every < 1 || !(dt > 0.0) ||
        (records == NULL && max_records > 0)) {
        return MRS_BAD_ARGUMENT;
    }
    const int32_t nb = p->n_bodies;
    const int32_t n = 2 * nb + 2 + MRS_N_ENERGY + 2;
    const int32_t width = MRS_RECORD_FIXED + nb;
    const double held = clip(duty, -1.0, 1.0);
    int32_t status = MRS_OK;
    mrs_run run;
    prepare(&run, p);
    *n_records = 0;
    for (int32_t k = 0; k < substeps; k++) {
        mrs_outputs out;
        const double current = y[n - 2];
        rk4_step(&run, 1, *t, y, n, dt, held, &out, &status);
        if (k % record_every == 0) {
            if (*n_records >= max_records) {
                return MRS_BAD_ARGUMENT;
            }
            write_record(records + (size_t)(*n_records) * (size_t)width, *t, &out, current, nb);
            (*n_records)++;
        }
        *t += dt;
    }
    if (end_row != NULL) {
        double dy[MRS_MAX_STATE];
        mrs_outputs out;
        actuated_rates(&run, *t, y, 0.0, dy, &out, &status);
        write_record(end_row, *t, &out, y[n - 2], nb);
    }
    return status;
}

/* ---- the substep of a control tick -----------------------------------------------------------------------------
 * RK4's real-axis stability ends at 2.785 / rate; the stiffest term is the tanh of the absorber once the seat sticks,
 * d/dv of (F_MR + F_FR) tanh(psi v) over the seat's mass: rate = psi (F_MR + F_FR) / M_seat (integrate.substep_for).
 * substep_for takes F_MR = the device's largest yield, which bounds any firmware run; within a tick the duty is held,
 * so the field-equivalent current, and with it F_MR, is bounded from the tick's start state:
 *   the coil, i' = (duty V - R i) / L, is first order toward i_inf = duty V / R. Every RK4 stage value of it (step h,
 *   h <= L / R) lies between i0 and i_far = i_inf + (i0 - i_inf) e^{-(T - h) R / L} (1 - h R / L): a stage of a step
 *   from i_k leaves at least (1 - h R / L) of the step's distance to i_inf, the step itself e^{-h R / L} or more
 *   (RK4's factor exceeds e^{-z}), and the bound only grows with h, so the largest substep allowed is taken for h;
 *   the field, f' = (|i| - f) / lag, follows |i| <= max(|i0|, |i_far|) first order, so it stays below
 *   max(f0, |i0|, |i_far|) up to what its stages overshoot when |i| moves within a step (below (h / lag)
 *   (h R / L) |i_inf - i0|, added), and a margin of 1 % and 1 mA for rounding. This needs h well inside both time
 *   constants (h <= L / R / 10, lag / 10; else F_MR,max is taken, as before).
 * F_MR over the tick is then at most the largest yield at or below that current, and the step is chosen as
 * substep_for and ActuatedPlant chose it from F_MR,max: min(configured, 2 / rate) shortened to a whole fraction of
 * the record interval, then to a whole number of steps a tick, records every round(record_interval / dt) steps. */
#define MRS_BOUND_SHARE 0.01   /* relative margin of the current bound */
#define MRS_BOUND_FLOOR_A 1e-3 /* absolute margin of the current bound */
#define MRS_BOUND_STEPS 10.0   /* the bound is used when the substep is at most 1/10 of L / R and of the field lag */
#define MRS_MAX_SUBSTEPS 10000000.0

/* The largest yield F_MR(I) over 0 <= I <= current_A, as rates() clips it: the fit's c I^2 + d I may turn over
 * before I_max, a fluid's table may dip (its running maximum over the knots below, and the value at the current). */
static double max_yield_up_to_N(const mrs_plant *p, double current_A)
{
    const double current = clip(current_A, 0.0, p->max_current_A);
    double largest;
    switch (p->yield_kind) {
    case YIELD_QUADRATIC: {
        const double c = p->yield_quadratic;
        const double d = p->yield_linear;
        largest = fmax((c * current + d) * current, 0.0);
        if (c < 0.0) {
            const double vertex = -d / (2.0 * c);
            if (vertex > 0.0 && vertex < current) {
                largest = fmax(largest, (c * vertex + d) * vertex);
            }
        }
        break;
    }
    case YIELD_LINEAR:
        largest = current * p->max_yield_N / p->max_current_A;
        break;
    default: {
        const double field = p->fluid_turns * current / p->fluid_length_m;
        int32_t segment = -1;
        double stress = interp(field, p->fluid_field, p->fluid_stress, p->fluid_n, 0.0, &segment);
        for (int32_t j = 0; j < p->fluid_n && (j == 0 || p->fluid_field[j] <= field); j++) {
            stress = fmax(stress, p->fluid_stress[j]);
        }
        largest = p->yield_per_stress_m2 * stress;
        break;
    }
    }
    return fmin(fmax(largest, 0.0), p->max_yield_N);
}

/* The upper bound of F_MR over a tick of tick_s from the actuated state y with the duty held (see above). */
static double tick_yield_bound_N(const mrs_plant *p, const double *y, double duty, double tick_s, double max_substep_s)
{
    const int32_t n = 2 * p->n_bodies + 2 + MRS_N_ENERGY;
    const double tau = p->coil_inductance_H / p->coil_resistance_ohm;
    const double lag = p->field_lag_s;
    const double h = fmin(max_substep_s, tick_s); /* no substep is longer */
    const double i0 = y[n];
    const double f0 = y[n + 1];
    if (!(h * MRS_BOUND_STEPS <= tau && h * MRS_BOUND_STEPS <= lag) || !isfinite(i0) || !isfinite(f0) ||
        !isfinite(tau)) {
        return p->max_yield_N;
    }
    const double target = clip(duty, -1.0, 1.0) * p->coil_bus_voltage_V / p->coil_resistance_ohm;
    const double remaining = exp(-(tick_s - h) / tau) * (1.0 - h / tau);
    const double far = target + (i0 - target) * remaining;
    if (!isfinite(far)) {
        return p->max_yield_N; /* a NaN duty: no bound */
    }
    const double peak = fmax(f0, fmax(fabs(i0), fabs(far)));
    const double overshoot = (h / lag) * (h / tau) * fabs(target - i0);
    return max_yield_up_to_N(p, peak * (1.0 + MRS_BOUND_SHARE) + overshoot + MRS_BOUND_FLOOR_A);
}

/* The substeps of the next control tick (ActuatedPlant.tick, native_loop.c): `substeps` RK4 steps of dt, a record
 * every `record_every` of them, from the actuated state y with the duty held; max_substep_s: the configured substep
 * (config/plant.toml, the occupant's kind). yield_bound_N (optional): the F_MR bound taken. */
int32_t mrs_plant_substeps(const mrs_plant *p, const double *y, double duty, double tick_s, double record_interval_s,
                           double max_substep_s, int32_t *substeps, double *dt, int32_t *record_every,
                           double *yield_bound_N)
{
    if (!valid(p) || y == NULL || substeps == NULL || dt == NULL || record_every == NULL || !(tick_s > 0.0) ||
        !(record_interval_s > 0.0) || !(max_substep_s > 0.0) || !(p->mass_kg[0] > 0.0)) {
        return MRS_BAD_ARGUMENT;
    }
    const double bound_N = tick_yield_bound_N(p, y, duty, tick_s, max_substep_s);
    const double rate = p->tanh_sharpness_s_per_m * (bound_N + p->seal_friction_N) / p->mass_kg[0];
    const double stable_s = rate > 0.0 ? 2.0 / rate : INFINITY;
    const double every = ceil(record_interval_s / fmin(max_substep_s, stable_s) - 1e-9);
    const double steps = ceil(tick_s / (record_interval_s / every) - 1e-9);
    if (!(steps >= 1.0 && steps <= MRS_MAX_SUBSTEPS)) {
        return MRS_BAD_ARGUMENT;
    }
    *substeps = (int32_t)steps;
    *dt = tick_s / steps;
    const double records = rint(record_interval_s / *dt);
    *record_every = records > 1.0 ? (int32_t)records : 1;
    if (yield_bound_N != NULL) {
        *yield_bound_N = bound_N;
    }
    return MRS_OK;
}

/* One control tick with its own substep (mrs_plant_substeps, then mrs_plant_tick): ActuatedPlant.tick's one call.
 * substeps, dt (optional): what the tick took. */
int32_t mrs_plant_control_tick(const mrs_plant *p, double *t, double *y, double tick_s, double record_interval_s,
                               double max_substep_s, double duty, double *records, int32_t max_records,
                               int32_t *n_records, double *end_row, int32_t *substeps, double *dt)
{
    int32_t steps = 0, every = 0;
    double step_s = 0.0;
    const int32_t status =
        mrs_plant_substeps(p, y, duty, tick_s, record_interval_s, max_substep_s, &steps, &step_s, &every, NULL);
    if (status != MRS_OK) {
        return status;
    }
    if (substeps != NULL) {
        *substeps = steps;
    }
    if (dt != NULL) {
        *dt = step_s;
    }
    return mrs_plant_tick(p, t, y, steps, step_s, duty, every, records, max_records, n_records, end_row);
}

/* ---- an occupant's static equilibrium (analysis/firmware.py static_equilibrium) ---------------------------------
 * The segment positions, seat held at z = 0 and everything at rest, where the links carry the weights: Newton's
 * method on the segments' accelerations (rates(), the absorber and the floor act on the seat only), the Jacobian by
 * central differences, the step halved until the largest residual falls. It stops when the residual stops falling
 * (rounding level) or after max_iterations; the caller judges the result by its residual. */
#define MRS_NOT_CONVERGED 3

static double segment_residual(mrs_run *run, const double *z, double *r)
{
    const int32_t nb = run->p->n_bodies;
    double y[MRS_MAX_STATE] = {0.0};
    double dy[MRS_MAX_STATE];
    int32_t status = MRS_OK;
    memcpy(y, z, (size_t)nb * sizeof(double));
    rates(run, 0.0, y, 0.0, dy, NULL, &status);
    double worst = 0.0;
    for (int32_t i = 1; i < nb; i++) {
        r[i - 1] = dy[nb + i];
        worst = fmax(worst, fabs(r[i - 1]));
    }
    return isfinite(worst) ? worst : INFINITY;
}

/* a x = b in place (m <= MRS_MAX_BODIES), partial pivoting; 0 if singular */
static int32_t solve_dense(double a[MRS_MAX_BODIES][MRS_MAX_BODIES], double *b, int32_t m)
{
    for (int32_t c = 0; c < m; c++) {
        int32_t pivot = c;
        for (int32_t r = c + 1; r < m; r++) {
            if (fabs(a[r][c]) > fabs(a[pivot][c])) {
                pivot = r;
            }
        }
        if (!(fabs(a[pivot][c]) > 0.0)) {
            return 0;
        }
        if (pivot != c) {
            for (int32_t k = 0; k < m; k++) {
                const double swap = a[c][k];
                a[c][k] = a[pivot][k];
                a[pivot][k] = swap;
            }
            const double swap = b[c];
            b[c] = b[pivot];
            b[pivot] = swap;
        }
        for (int32_t r = c + 1; r < m; r++) {
            const double factor = a[r][c] / a[c][c];
            for (int32_t k = c; k < m; k++) {
                a[r][k] -= factor * a[c][k];
            }
            b[r] -= factor * b[c];
        }
    }
    for (int32_t c = m - 1; c >= 0; c--) {
        double sum = b[c];
        for (int32_t k = c + 1; k < m; k++) {
            sum -= a[c][k] * b[k];
        }
        b[c] = sum / a[c][c];
    }
    return 1;
}

/* z: nb positions, z[0] (the seat) held, z[1..] the guess in and the solution out; *residual_ms2: the largest
 * segment acceleration left. */
int32_t mrs_plant_equilibrium(const mrs_plant *p, double *z, int32_t max_iterations, double *residual_ms2)
{
    if (!valid(p) || z == NULL || residual_ms2 == NULL || max_iterations < 1) {
        return MRS_BAD_ARGUMENT;
    }
    const int32_t nb = p->n_bodies;
    const int32_t m = nb - 1;
    mrs_run run;
    prepare(&run, p);
    double r[MRS_MAX_BODIES];
    double worst = segment_residual(&run, z, r);
    for (int32_t iteration = 0; iteration < max_iterations && m > 0 && worst > 0.0; iteration++) {
        double jacobian[MRS_MAX_BODIES][MRS_MAX_BODIES];
        double trial[MRS_MAX_BODIES];
        double r_plus[MRS_MAX_BODIES], r_minus[MRS_MAX_BODIES];
        memcpy(trial, z, (size_t)nb * sizeof(double));
        for (int32_t j = 0; j < m; j++) {
            const double h = 1e-7 * fmax(fabs(z[j + 1]), 1e-3);
            trial[j + 1] = z[j + 1] + h;
            (void)segment_residual(&run, trial, r_plus);
            trial[j + 1] = z[j + 1] - h;
            (void)segment_residual(&run, trial, r_minus);
            trial[j + 1] = z[j + 1];
            for (int32_t i = 0; i < m; i++) {
                jacobian[i][j] = (r_plus[i] - r_minus[i]) / (2.0 * h);
            }
        }
        double step[MRS_MAX_BODIES];
        for (int32_t i = 0; i < m; i++) {
            step[i] = -r[i];
        }
        if (!solve_dense(jacobian, step, m)) {
            break;
        }
        double scale = 1.0;
        double r_trial[MRS_MAX_BODIES];
        double worst_trial = INFINITY;
        for (int32_t halving = 0; halving < 30; halving++) {
            for (int32_t i = 0; i < m; i++) {
                trial[i + 1] = z[i + 1] + scale * step[i];
            }
            worst_trial = segment_residual(&run, trial, r_trial);
            if (worst_trial < worst) {
                break;
            }
            scale *= 0.5;
        }
        if (!(worst_trial < worst)) {
            break; /* no step lowers the residual: rounding level (or a dead end the caller sees) */
        }
        memcpy(z + 1, trial + 1, (size_t)m * sizeof(double));
        memcpy(r, r_trial, (size_t)m * sizeof(double));
        worst = worst_trial;
    }
    *residual_ms2 = worst;
    return isfinite(worst) ? MRS_OK : MRS_NOT_CONVERGED;
}

/* One drop at a constant yield force until it has stopped and settled (integrate.run's rule) or n_max steps;
 * the head and seat accelerations on the record grid, the peaks and the stop record for the sweep's metrics.
 * y: the initial state in, the final state out (the state at the stopping record, or after the last step). */
int32_t mrs_plant_drop(const mrs_plant *p, double *y, double yield_N, double dt, int32_t record_every, int32_t n_max,
                       double stopped_speed_m_s, double settle_s, double pulse_end_s, int32_t pelvis, int32_t chest,
                       int32_t head, double *head_ms2, double *seat_ms2, int32_t capacity, mrs_drop_result *result)
{
    if (!valid(p) || y == NULL || result == NULL || head_ms2 == NULL || seat_ms2 == NULL || !(dt > 0.0) ||
        record_every < 1 || n_max < 0 || pelvis < 0 || pelvis >= p->n_bodies || chest < 0 || chest >= p->n_bodies ||
        head < 0 || head >= p->n_bodies) {
        return MRS_BAD_ARGUMENT;
    }
    const int32_t n = 2 * p->n_bodies + 2 + MRS_N_ENERGY;
    double next[MRS_MAX_STATE];
    double quiet_since = INFINITY;
    int32_t started = 0;
    memset(result, 0, sizeof(*result));
    result->stop_record = -1;
    result->peak_stroke_m = result->peak_load_N = result->peak_pelvis_ms2 = -INFINITY;
    result->peak_chest_ms2 = result->peak_lumbar_N = -INFINITY;
    int32_t status = MRS_OK;
    mrs_run run;
    prepare(&run, p);
    for (int32_t k = 0; k <= n_max; k++) {
        const double t = (double)k * dt;
        mrs_outputs out;
        memcpy(next, y, (size_t)n * sizeof(double));
        rk4_step(&run, 0, t, next, n, dt, yield_N, &out, &status);
        if (k % record_every == 0) {
            const int32_t r = result->n_records;
            if (r >= capacity) {
                return MRS_BAD_ARGUMENT;
            }
            head_ms2[r] = out.accel_ms2[head];
            seat_ms2[r] = out.accel_ms2[0];
            result->peak_stroke_m = fmax(result->peak_stroke_m, out.stroke_m);
            result->peak_load_N = fmax(result->peak_load_N, out.damper_N + out.accumulator_N);
            result->peak_pelvis_ms2 = fmax(result->peak_pelvis_ms2, out.accel_ms2[pelvis]);
            result->peak_chest_ms2 = fmax(result->peak_chest_ms2, out.accel_ms2[chest]);
            result->peak_lumbar_N = fmax(result->peak_lumbar_N, out.lumbar_N);
            const int32_t moving = out.rel_velocity_m_s < -stopped_speed_m_s;
            if (started && result->stop_record < 0 && !moving) {
                result->stop_record = r;
            }
            started |= moving;
            result->n_records = r + 1;
            const int32_t quiet = fabs(out.rel_velocity_m_s) < stopped_speed_m_s && t >= pulse_end_s && k > 0;
            quiet_since = quiet ? fmin(quiet_since, t) : INFINITY;
            if (t - quiet_since >= settle_s) {
                result->settled = 1;
                result->status = status;
                return status; /* y: the state at this record, as run() leaves it */
            }
        }
        memcpy(y, next, (size_t)n * sizeof(double));
    }
    result->status = status;
    return status;
}
