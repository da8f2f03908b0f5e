/* Unit tests of the controller core (firmware/core): current inverse, lookup table (bilinear, validity),
 * mode machine on synthetic drops, every fault bit, VEHICLE range handling, duty bounds.
 * Built and run by `make -C firmware host-tests` under AddressSanitizer + UndefinedBehaviorSanitizer. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "mrs_core.h"
#include "mrs_test.h"

#define DT_S (1.0f / 2000.0f)
#define OCCUPANT_LOAD_N 1068.0f /* 108.9 kg at rest */
#define NOMINAL_VBUS_V 70.0f    /* the H-bridge supply (CUR_VBUS_V default) */

/* ------------------------------------------------------------------ helpers */

static mrs_params_t defaults(void)
{
    mrs_params_t p;
    mrs_params_defaults(&p);
    return p;
}

/* mrs_init with the CRC the set would be stored with. */
static void init_with(mrs_state_t *s, const mrs_params_t *p, const mrs_lut_t *lut)
{
    mrs_init(s, p, mrs_params_crc(p), lut);
}

static uint32_t crc_bytes_u16(uint32_t crc, uint16_t v)
{
    uint8_t b[2];
    b[0] = (uint8_t)(v & 0xFFu);
    b[1] = (uint8_t)(v >> 8);
    return mrs_crc32(crc, b, sizeof b);
}

static uint32_t crc_bytes_f32(uint32_t crc, float v)
{
    uint32_t bits;
    uint8_t b[4];
    memcpy(&bits, &v, sizeof bits);
    b[0] = (uint8_t)(bits & 0xFFu);
    b[1] = (uint8_t)((bits >> 8) & 0xFFu);
    b[2] = (uint8_t)((bits >> 16) & 0xFFu);
    b[3] = (uint8_t)(bits >> 24);
    return mrs_crc32(crc, b, sizeof b);
}

/* The table CRC as mrs_lut.h defines it: n_v, n_m (u16 LE), the four axis floats, the entries (f32 LE). */
static uint32_t lut_crc(const mrs_lut_t *lut)
{
    uint32_t crc = 0u;
    uint32_t k;
    const uint32_t n = (uint32_t)lut->n_v * (uint32_t)lut->n_m;
    crc = crc_bytes_u16(crc, lut->n_v);
    crc = crc_bytes_u16(crc, lut->n_m);
    crc = crc_bytes_f32(crc, lut->v0_min_m_s);
    crc = crc_bytes_f32(crc, lut->v0_step_m_s);
    crc = crc_bytes_f32(crc, lut->mass_min_kg);
    crc = crc_bytes_f32(crc, lut->mass_step_kg);
    for (k = 0u; k < n; k++) {
        crc = crc_bytes_f32(crc, lut->current_A[k]);
    }
    return crc;
}

/* current = 0.5 + 0.2 v0 + 0.01 m: bilinear interpolation reproduces it up to rounding. */
static float linear_current(float v0, float m)
{
    return 0.5f + 0.2f * v0 + 0.01f * m;
}

static void make_linear_lut(mrs_lut_t *lut)
{
    uint16_t iv;
    uint16_t im;
    memset(lut, 0, sizeof *lut);
    lut->n_v = 9u;
    lut->n_m = 6u;
    lut->v0_min_m_s = 2.0f;
    lut->v0_step_m_s = 1.5f;
    lut->mass_min_kg = 50.0f;
    lut->mass_step_kg = 40.0f;
    for (iv = 0u; iv < lut->n_v; iv++) {
        for (im = 0u; im < lut->n_m; im++) {
            const float v0 = lut->v0_min_m_s + (float)iv * lut->v0_step_m_s;
            const float m = lut->mass_min_kg + (float)im * lut->mass_step_kg;
            lut->current_A[(uint32_t)iv * lut->n_m + im] = linear_current(v0, m);
        }
    }
    lut->crc = lut_crc(lut);
}

static mrs_inputs_t rest_input(void)
{
    mrs_inputs_t in;
    memset(&in, 0, sizeof in);
    in.load_N = OCCUPANT_LOAD_N;
    in.stroke_m = 0.0f;
    in.seat_accel_ms2 = MRS_G_MS2;
    in.coil_current_A = 0.0f;
    in.bus_voltage_V = NOMINAL_VBUS_V;
    in.fresh = (uint8_t)(MRS_FRESH_SENSORS | MRS_FRESH_AUX);
    return in;
}

static void step_n(mrs_state_t *s, const mrs_inputs_t *in, mrs_outputs_t *out, int n)
{
    int k;
    for (k = 0; k < n; k++) {
        mrs_step(s, in, out);
    }
}

/* A healthy coil (L = 0.1 H, R = 12 ohm: tau = 8.3 ms) on the nominal bus, driven by the duty of each tick; the
 * current sensor reads what it carries (a fallback current in FAULT must not look like an open coil). */
#define COIL_L_H 0.1f
#define COIL_R_OHM 12.0f

static float coil_next_A(float current_A, float duty, float bus_V)
{
    const float steady = duty * bus_V / COIL_R_OHM;
    return steady + (current_A - steady) * expf(-DT_S * COIL_R_OHM / COIL_L_H);
}

static void step_coil(mrs_state_t *s, const mrs_inputs_t *in, mrs_outputs_t *out, int n, float *coil_A)
{
    int k;
    for (k = 0; k < n; k++) {
        mrs_inputs_t now = *in;
        now.coil_current_A = *coil_A;
        mrs_step(s, &now, out);
        *coil_A = coil_next_A(*coil_A, out->duty, in->bus_voltage_V);
    }
}

/* A rigid-seat drop: after free fall the seat strokes at a constant deceleration until it stops. The
 * coil current sensor follows the command exactly. Returns the number of ticks of the stroking phase. */
typedef struct {
    float v_m_s; /* stroke rate */
    float stroke_m;
    float decel_ms2;
    int stopped_ticks;
    int ticks;
} drop_t;

static mrs_inputs_t stroking_input(drop_t *d, const mrs_outputs_t *prev)
{
    mrs_inputs_t in = rest_input();
    /* a live load cell never reads the same value twice in a row: +-1 N of noise */
    d->ticks++;
    {
        const float noise = ((d->ticks & 1) != 0) ? 1.0f : -1.0f;
        if (d->v_m_s > 0.0f) {
            d->stroke_m = d->stroke_m + d->v_m_s * DT_S;
            d->v_m_s = d->v_m_s - d->decel_ms2 * DT_S;
            in.seat_accel_ms2 = MRS_G_MS2 + d->decel_ms2;
            in.load_N = 108.9f * (MRS_G_MS2 + d->decel_ms2) + noise;
        } else {
            d->stopped_ticks++;
            in.load_N = OCCUPANT_LOAD_N + noise; /* a stopped seat, resting on the absorber */
        }
    }
    in.stroke_m = d->stroke_m;
    in.coil_current_A = prev->current_cmd_A;
    return in;
}

static int duty_ok(const mrs_outputs_t *out)
{
    return out->duty == out->duty && out->duty >= -1.0f && out->duty <= 1.0f;
}

/* ------------------------------------------------------------------ generated units sanity */

static void test_generated_defaults_valid(void)
{
    const mrs_params_t p = defaults();
    CHECK_EQ_U(mrs_params_check(&p), 0u);
    CHECK(mrs_lut_valid(&MRS_LUT));
}

/* ------------------------------------------------------------------ current inverse */

static void test_current_inverse_round_trip(void)
{
    const mrs_params_t p = defaults();
    int k;
    float previous = -1.0f;
    for (k = 0; k <= 550; k++) {
        const float current = (float)k * 0.01f;
        const float yield = (p.mr_fmr_quad * current + p.mr_fmr_lin) * current; /* F_MR(I) */
        const float back = mrs_current_for_yield_A(&p, yield);
        CHECK_NEAR(back, current, 1e-5 + 1e-5 * (double)current);
        CHECK(back >= previous); /* monotonic */
        previous = back;
    }
}

static void test_current_inverse_clamps(void)
{
    mrs_params_t p = defaults();
    CHECK(mrs_current_for_yield_A(&p, -100.0f) == 0.0f);
    CHECK(mrs_current_for_yield_A(&p, 0.0f) == 0.0f);
    CHECK_NEAR(mrs_current_for_yield_A(&p, 1.0e6f), p.cur_max_a, 1e-6);
    /* linear model (no saturation term): I = F / d */
    p.mr_fmr_quad = 0.0f;
    CHECK_NEAR(mrs_current_for_yield_A(&p, 2856.1f), 1.0f, 1e-6);
    CHECK_NEAR(mrs_current_for_yield_A(&p, 0.5f * 2856.1f), 0.5f, 1e-6);
}

static void test_viscous_force_symmetric(void)
{
    const mrs_params_t p = defaults();
    const float f = mrs_viscous_force_N(&p, 2.0f);
    CHECK_NEAR(f, (176.9f * 2.0f + 429.6f) * 2.0f, 1e-3);
    CHECK(mrs_viscous_force_N(&p, -2.0f) == f);
    CHECK(mrs_viscous_force_N(&p, 0.0f) == 0.0f);
}

/* ------------------------------------------------------------------ lookup table */

static void test_lut_bilinear_nodes_and_cells(void)
{
    static mrs_lut_t lut;
    int iv;
    int im;
    make_linear_lut(&lut);
    CHECK(mrs_lut_valid(&lut));
    for (iv = 0; iv < (int)lut.n_v; iv++) {
        for (im = 0; im < (int)lut.n_m; im++) {
            const float v0 = lut.v0_min_m_s + (float)iv * lut.v0_step_m_s;
            const float m = lut.mass_min_kg + (float)im * lut.mass_step_kg;
            CHECK_NEAR(mrs_lut_current_A(&lut, v0, m), lut.current_A[(uint32_t)iv * lut.n_m + (uint32_t)im], 1e-6);
        }
    }
    /* inside cells: a bilinear interpolant of a bilinear function is exact (to rounding) */
    for (iv = 0; iv < 40; iv++) {
        for (im = 0; im < 25; im++) {
            const float v0 = 2.0f + (float)iv * 0.29f;
            const float m = 50.0f + (float)im * 7.9f;
            CHECK_NEAR(mrs_lut_current_A(&lut, v0, m), linear_current(v0, m), 1e-5);
        }
    }
    /* mid-cell: the mean of the four corners */
    {
        const float c = mrs_lut_current_A(&lut, 2.0f + 0.75f, 50.0f + 20.0f);
        const float mean = 0.25f * (lut.current_A[0] + lut.current_A[1] + lut.current_A[6] + lut.current_A[7]);
        CHECK_NEAR(c, mean, 1e-6);
    }
}

static void test_lut_clamps_outside_grid(void)
{
    static mrs_lut_t lut;
    make_linear_lut(&lut);
    /* v0 2..14 m/s, mass 50..250 kg */
    CHECK_NEAR(mrs_lut_current_A(&lut, -5.0f, 100.0f), linear_current(2.0f, 100.0f), 1e-5);
    CHECK_NEAR(mrs_lut_current_A(&lut, 40.0f, 100.0f), linear_current(14.0f, 100.0f), 1e-5);
    CHECK_NEAR(mrs_lut_current_A(&lut, 5.0f, 0.0f), linear_current(5.0f, 50.0f), 1e-5);
    CHECK_NEAR(mrs_lut_current_A(&lut, 5.0f, 1000.0f), linear_current(5.0f, 250.0f), 1e-5);
    CHECK_NEAR(mrs_lut_current_A(&lut, 14.0f, 250.0f), lut.current_A[9u * 6u - 1u], 1e-6);
}

static void test_lut_validity(void)
{
    static mrs_lut_t lut;
    static mrs_lut_t bad;
    make_linear_lut(&lut);
    CHECK(mrs_lut_valid(&lut));
    CHECK(!mrs_lut_valid(NULL));

    bad = lut; /* corrupted CRC */
    bad.crc ^= 0x00010000u;
    CHECK(!mrs_lut_valid(&bad));

    bad = lut; /* a flipped entry under the old CRC */
    bad.current_A[7] = bad.current_A[7] + 0.001f;
    CHECK(!mrs_lut_valid(&bad));

    bad = lut; /* sizes out of range, CRC recomputed so only the size is wrong */
    bad.n_v = 1u;
    bad.crc = lut_crc(&bad);
    CHECK(!mrs_lut_valid(&bad));
    bad = lut;
    bad.n_m = (uint16_t)(MRS_LUT_MAX_M + 1u);
    bad.crc = lut_crc(&bad);
    CHECK(!mrs_lut_valid(&bad));

    bad = lut; /* a non-finite entry */
    bad.current_A[3] = nanf("");
    bad.crc = lut_crc(&bad);
    CHECK(!mrs_lut_valid(&bad));
    bad = lut; /* an entry above 6 A */
    bad.current_A[3] = 6.5f;
    bad.crc = lut_crc(&bad);
    CHECK(!mrs_lut_valid(&bad));
    bad = lut; /* a negative entry */
    bad.current_A[3] = -0.1f;
    bad.crc = lut_crc(&bad);
    CHECK(!mrs_lut_valid(&bad));
    bad = lut; /* a zero step */
    bad.v0_step_m_s = 0.0f;
    bad.crc = lut_crc(&bad);
    CHECK(!mrs_lut_valid(&bad));
    bad = lut; /* an infinite origin */
    bad.mass_min_kg = INFINITY;
    bad.crc = lut_crc(&bad);
    CHECK(!mrs_lut_valid(&bad));

    /* the generated table carries the CRC the core computes */
    CHECK_EQ_U(lut_crc(&MRS_LUT), MRS_LUT.crc);
}

/* ------------------------------------------------------------------ mode machine */

static void test_boot_to_armed(void)
{
    const mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    init_with(&s, &p, &MRS_LUT);
    in.fresh = 0u; /* nothing received yet: stays in BOOT */
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.mode, MRS_MODE_BOOT);
    CHECK(out.current_cmd_A == 0.0f);
    in = rest_input();
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.mode, MRS_MODE_ARMED);
    step_n(&s, &in, &out, 100);
    CHECK_EQ_U(out.mode, MRS_MODE_ARMED);
    CHECK_EQ_U(out.faults, 0u);
    CHECK_EQ_U(out.v0_source, MRS_V0_NONE);
    CHECK_EQ_U(out.scheme, p.ctl_scheme);
}

static void test_drop_free_fall_estimate(void)
{
    mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    drop_t d;
    int k;
    int impact_tick = -1;
    int settled_tick = -1;
    float expected_current;
    p.ctl_scheme = (uint8_t)MRS_SCHEME_TTC;
    p.est_ff_gain = 0.9f; /* drop-tower carriage friction */
    p.est_ff_hc_j = 0.0f;
    init_with(&s, &p, &MRS_LUT);
    step_n(&s, &in, &out, 20);
    CHECK_EQ_U(out.mode, MRS_MODE_ARMED);
    /* 0.3 s of free fall: the accelerometer reads 0 */
    in.seat_accel_ms2 = 0.0f;
    step_n(&s, &in, &out, 600);
    CHECK_EQ_U(out.mode, MRS_MODE_ARMED);
    d.v_m_s = MRS_G_MS2 * 0.3f;
    d.stroke_m = 0.0f;
    d.decel_ms2 = 10.0f * MRS_G_MS2;
    d.stopped_ticks = 0;
    d.ticks = 0;
    for (k = 0; k < 600; k++) {
        in = stroking_input(&d, &out);
        mrs_step(&s, &in, &out);
        CHECK(duty_ok(&out));
        if (impact_tick < 0 && out.mode == (uint8_t)MRS_MODE_STROKING) {
            impact_tick = k;
        }
        if (settled_tick < 0 && out.mode == (uint8_t)MRS_MODE_SETTLED) {
            settled_tick = k;
        }
    }
    /* the trigger holds IMP_HOLD samples above the threshold */
    CHECK(impact_tick == (int)p.imp_hold - 1);
    CHECK(settled_tick > 0);
    CHECK_EQ_U(out.mode, MRS_MODE_SETTLED);
    CHECK_EQ_U(out.faults, 0u);
    CHECK_EQ_U(out.v0_source, MRS_V0_FREE_FALL);
    CHECK_NEAR(out.v0_est_m_s, 0.9 * 9.81 * 0.3, 1e-3);
    CHECK_NEAR(out.mass_est_kg, p.est_mass_kg + p.ctl_seat_mass_kg, 1e-4);
    /* SETTLED: the standby current (CTL_ARMED_A, 0 by default) */
    CHECK(out.current_cmd_A == 0.0f);
    /* during the stroke the TTC current is the table value at the estimate */
    expected_current = mrs_lut_current_A(&MRS_LUT, out.v0_est_m_s, out.mass_est_kg);
    {
        mrs_state_t s2;
        drop_t d2 = {MRS_G_MS2 * 0.3f, 0.0f, 10.0f * MRS_G_MS2, 0, 0};
        init_with(&s2, &p, &MRS_LUT);
        in = rest_input();
        step_n(&s2, &in, &out, 20);
        in.seat_accel_ms2 = 0.0f;
        step_n(&s2, &in, &out, 600);
        for (k = 0; k < 30; k++) {
            in = stroking_input(&d2, &out);
            mrs_step(&s2, &in, &out);
        }
        CHECK_EQ_U(out.mode, MRS_MODE_STROKING);
        CHECK_NEAR(out.current_cmd_A, expected_current, 1e-5);
        CHECK_NEAR(out.yield_cmd_N, (p.mr_fmr_quad * expected_current + p.mr_fmr_lin) * expected_current, 0.05);
    }
}

/* A crush pad takes EST_FF_HC_J before the absorber strokes: v0 = sqrt(v_ff^2 - 2 E / m), 0 when E is larger. */
static void test_drop_free_fall_crush_pad(void)
{
    mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in;
    int c;
    for (c = 0; c < 2; c++) {
        drop_t d = {MRS_G_MS2 * 0.3f, 0.0f, 10.0f * MRS_G_MS2, 0, 0};
        const double v_ff = 1.0 * 9.81 * 0.3;
        const double m = 108.9;
        int k;
        p.est_ff_gain = 1.0f;
        p.est_ff_hc_j = (c == 0) ? 150.0f : 1000.0f;
        init_with(&s, &p, &MRS_LUT);
        in = rest_input();
        step_n(&s, &in, &out, 20);
        in.seat_accel_ms2 = 0.0f;
        step_n(&s, &in, &out, 600);
        for (k = 0; k < 10; k++) {
            in = stroking_input(&d, &out);
            mrs_step(&s, &in, &out);
        }
        CHECK_EQ_U(out.mode, MRS_MODE_STROKING);
        CHECK_EQ_U(out.v0_source, MRS_V0_FREE_FALL);
        if (c == 0) {
            CHECK_NEAR(out.v0_est_m_s, sqrt(v_ff * v_ff - 2.0 * 150.0 / m), 1e-3);
        } else {
            CHECK(out.v0_est_m_s == 0.0f); /* the pad took it all */
        }
    }
}

static void test_drop_vehicle_sink_rate(void)
{
    const mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    drop_t d = {6.0f, 0.0f, 15.0f * MRS_G_MS2, 0, 0};
    int k;
    init_with(&s, &p, &MRS_LUT);
    step_n(&s, &in, &out, 5);
    in.fresh = (uint8_t)(MRS_FRESH_SENSORS | MRS_FRESH_AUX | MRS_FRESH_VEHICLE);
    in.vehicle_flags = (uint8_t)(MRS_VEH_SINK_VALID | MRS_VEH_MASS_VALID);
    in.sink_rate_m_s = 6.0f;
    in.vehicle_mass_kg = 90.0f;
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.faults, 0u);
    for (k = 0; k < 10; k++) {
        in = stroking_input(&d, &out);
        mrs_step(&s, &in, &out);
    }
    CHECK_EQ_U(out.mode, MRS_MODE_STROKING);
    CHECK_EQ_U(out.v0_source, MRS_V0_VEHICLE);
    CHECK(out.v0_est_m_s == 6.0f);
    CHECK_NEAR(out.mass_est_kg, 90.0f + p.ctl_seat_mass_kg, 1e-5);
}

static void test_drop_vehicle_timeout_falls_back_to_onset(void)
{
    const mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    drop_t d = {4.0f, 0.0f, 15.0f * MRS_G_MS2, 0, 0};
    int k;
    init_with(&s, &p, &MRS_LUT);
    in.fresh = (uint8_t)(MRS_FRESH_SENSORS | MRS_FRESH_AUX | MRS_FRESH_VEHICLE);
    in.vehicle_flags = (uint8_t)MRS_VEH_SINK_VALID;
    in.sink_rate_m_s = 6.0f;
    mrs_step(&s, &in, &out);
    in = rest_input();
    step_n(&s, &in, &out, (int)p.veh_timeout + 5); /* the sink rate ages out */
    for (k = 0; k < 10; k++) {
        in = stroking_input(&d, &out);
        mrs_step(&s, &in, &out);
    }
    CHECK_EQ_U(out.mode, MRS_MODE_STROKING);
    CHECK_EQ_U(out.v0_source, MRS_V0_ONSET);
    CHECK(out.v0_est_m_s > 0.3f && out.v0_est_m_s < 4.5f);
    CHECK_NEAR(out.mass_est_kg, p.est_mass_kg + p.ctl_seat_mass_kg, 1e-4);
}

static void test_schemes_targets(void)
{
    mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in;
    uint8_t scheme;
    for (scheme = 0u; scheme <= 5u; scheme++) {
        drop_t d = {5.0f, 0.0f, 12.0f * MRS_G_MS2, 0, 0};
        int k;
        p.ctl_scheme = scheme;
        init_with(&s, &p, &MRS_LUT);
        in = rest_input();
        step_n(&s, &in, &out, 5);
        for (k = 0; k < 40; k++) {
            in = stroking_input(&d, &out);
            mrs_step(&s, &in, &out);
            CHECK(duty_ok(&out));
            CHECK(out.current_cmd_A >= 0.0f && out.current_cmd_A <= p.cur_max_a);
        }
        CHECK_EQ_U(out.mode, MRS_MODE_STROKING);
        CHECK_EQ_U(out.scheme, scheme);
        if (scheme == (uint8_t)MRS_SCHEME_PASSIVE) {
            CHECK(out.current_cmd_A == 0.0f);
        }
        if (scheme == (uint8_t)MRS_SCHEME_CSLC) {
            CHECK(out.force_target_N == p.ff_limit_n);
        }
        if (scheme == (uint8_t)MRS_SCHEME_OC) {
            const float m = out.mass_est_kg;
            const float v0 = out.v0_est_m_s;
            CHECK_NEAR(out.force_target_N, (0.5f * m * v0 * v0 + m * MRS_G_MS2 * p.ctl_stroke_m) / p.ctl_stroke_m,
                       0.05);
        }
        if (scheme == (uint8_t)MRS_SCHEME_TTC_CLOSED) {
            CHECK(out.yield_cmd_N > 0.0f);
        }
    }
}

/* ------------------------------------------------------------------ faults */

/* Run `ticks` ticks of `in` from ARMED and check FAULT, the bit, and the fallback current. */
static void expect_fault(const mrs_params_t *p, const mrs_inputs_t *bad, int ticks, uint16_t bit, const char *what)
{
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    int k;
    float coil_A = 0.0f;
    const int failures_before = mrs_test_current_failures;
    init_with(&s, p, &MRS_LUT);
    step_n(&s, &in, &out, 5);
    CHECK_EQ_U(out.mode, MRS_MODE_ARMED);
    for (k = 0; k < ticks; k++) {
        mrs_step(&s, bad, &out);
        CHECK(duty_ok(&out));
    }
    CHECK_EQ_U(out.mode, MRS_MODE_FAULT);
    CHECK_EQ_U(out.faults & bit, bit);
    /* latched: good data again does not clear it; the current settles at the fallback */
    step_coil(&s, &in, &out, 20, &coil_A);
    CHECK_EQ_U(out.mode, MRS_MODE_FAULT);
    CHECK_EQ_U(out.faults & bit, bit);
    CHECK_NEAR(out.current_cmd_A, p->fs_fallback_a, 1e-6);
    CHECK(duty_ok(&out));
    if (mrs_test_current_failures != failures_before) {
        printf("  (fault case: %s)\n", what);
    }
}

static void test_fault_nan_inputs(void)
{
    mrs_params_t p = defaults();
    mrs_inputs_t bad;
    p.fs_fallback_a = 2.5f;
    bad = rest_input();
    bad.load_N = nanf("");
    expect_fault(&p, &bad, 1, MRS_FAULT_LOAD, "NaN load");
    bad = rest_input();
    bad.stroke_m = nanf("");
    expect_fault(&p, &bad, 1, MRS_FAULT_STROKE, "NaN stroke");
    bad = rest_input();
    bad.seat_accel_ms2 = nanf("");
    expect_fault(&p, &bad, 1, MRS_FAULT_ACCEL, "NaN acceleration");
    bad = rest_input();
    bad.coil_current_A = nanf("");
    expect_fault(&p, &bad, 1, MRS_FAULT_CURRENT, "NaN coil current");
    bad = rest_input();
    bad.load_N = -INFINITY;
    expect_fault(&p, &bad, 1, MRS_FAULT_LOAD, "infinite load");
}

static void test_fault_out_of_range_inputs(void)
{
    mrs_params_t p = defaults();
    mrs_inputs_t bad;
    p.fs_fallback_a = 1.5f;
    bad = rest_input();
    bad.load_N = p.sns_load_max_n * 1.01f;
    expect_fault(&p, &bad, 1, MRS_FAULT_LOAD, "load above range");
    bad = rest_input();
    bad.stroke_m = p.sns_stroke_max_m + 0.01f;
    expect_fault(&p, &bad, 1, MRS_FAULT_STROKE, "stroke above range");
    bad = rest_input();
    bad.stroke_m = -0.02f;
    expect_fault(&p, &bad, 1, MRS_FAULT_STROKE, "stroke below range");
    bad = rest_input();
    bad.seat_accel_ms2 = -p.sns_acc_max_ms2 * 1.01f;
    expect_fault(&p, &bad, 1, MRS_FAULT_ACCEL, "acceleration out of range");
    {
        /* a reading above the sensor's range is an over-current too (FS_OC_A <= SNS_CUR_MAX_A, checked at init):
         * the bridge is switched off, never driven open loop into what may be a short */
        mrs_state_t s;
        mrs_outputs_t out;
        mrs_inputs_t in = rest_input();
        init_with(&s, &p, &MRS_LUT);
        step_n(&s, &in, &out, 5);
        bad = rest_input();
        bad.coil_current_A = p.sns_cur_max_a + 0.5f;
        mrs_step(&s, &bad, &out);
        CHECK_EQ_U(out.faults, MRS_FAULT_CURRENT | MRS_FAULT_OVERCURRENT);
        CHECK_EQ_U(out.mode, MRS_MODE_FAULT);
        CHECK(out.duty == 0.0f && out.current_cmd_A == 0.0f);
    }
}

static void test_fault_stale(void)
{
    const mrs_params_t p = defaults();
    mrs_inputs_t bad = rest_input();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    bad.fresh = (uint8_t)MRS_FRESH_AUX; /* SENSORS lost */
    expect_fault(&p, &bad, (int)p.fs_stale_ticks + 1, MRS_FAULT_STALE, "SENSORS stale");
    bad.fresh = (uint8_t)MRS_FRESH_SENSORS; /* SENSORS_AUX lost */
    expect_fault(&p, &bad, (int)p.fs_stale_ticks + 1, MRS_FAULT_STALE_AUX, "SENSORS_AUX stale");
    /* exactly FS_STALE_TICKS missing ticks are tolerated */
    init_with(&s, &p, &MRS_LUT);
    step_n(&s, &in, &out, 5);
    bad.fresh = (uint8_t)MRS_FRESH_AUX;
    step_n(&s, &bad, &out, (int)p.fs_stale_ticks);
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.faults, 0u);
    CHECK_EQ_U(out.mode, MRS_MODE_ARMED);
}

/* Mid-stroke, one sensor stops changing for FS_FROZEN_TICKS ticks. case 0: the load cell repeats bit for bit
 * while the stroke moves; case 1: the stroke stands still under a load above MR_PRELOAD_N + FS_MOVING_N;
 * case 2: the stroke stands still under a light load (the seat has stopped): not a fault. */
static void frozen_case(int c)
{
    mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    drop_t d = {5.0f, 0.0f, 12.0f * MRS_G_MS2, 0, 0};
    int k;
    p.fs_mode = 0u;      /* fallback current, not the table */
    p.set_ticks = 1000u; /* keep SETTLED out of the way */
    init_with(&s, &p, &MRS_LUT);
    step_n(&s, &in, &out, 5);
    for (k = 0; k < 10; k++) {
        in = stroking_input(&d, &out);
        mrs_step(&s, &in, &out);
    }
    CHECK_EQ_U(out.mode, MRS_MODE_STROKING);
    CHECK_EQ_U(out.faults, 0u);
    for (k = 0; k < (int)p.fs_frozen_ticks; k++) {
        const float held_load = in.load_N;
        const float held_stroke = in.stroke_m;
        in = stroking_input(&d, &out);
        if (c == 0) {
            in.load_N = held_load;
        } else {
            in.stroke_m = held_stroke;
            in.load_N = ((c == 1) ? p.mr_preload_n + p.fs_moving_n + 500.0f : 0.5f * (p.mr_preload_n + p.fs_moving_n)) +
                        (((k & 1) != 0) ? 1.0f : -1.0f);
        }
        mrs_step(&s, &in, &out);
        if (k < (int)p.fs_frozen_ticks - 1) {
            CHECK_EQ_U(out.faults, 0u);
        }
    }
    if (c == 2) {
        CHECK_EQ_U(out.mode, MRS_MODE_STROKING);
        CHECK_EQ_U(out.faults, 0u);
        return;
    }
    CHECK_EQ_U(out.mode, MRS_MODE_FAULT);
    CHECK_EQ_U(out.faults, MRS_FAULT_FROZEN);
    step_n(&s, &in, &out, 20);
    CHECK_NEAR(out.current_cmd_A, p.fs_fallback_a, 1e-6);
}

static void test_fault_frozen_load(void)
{
    frozen_case(0);
}

static void test_fault_frozen_stroke_under_load(void)
{
    frozen_case(1);
}

static void test_stroke_standing_still_under_light_load_is_not_frozen(void)
{
    frozen_case(2);
}

static void test_fault_after_impact_uses_table_when_configured(void)
{
    mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    drop_t d = {5.0f, 0.0f, 12.0f * MRS_G_MS2, 0, 0};
    int k;
    float expected;
    float coil_A;
    p.fs_mode = 1u; /* TTC from the last good estimate */
    p.ctl_scheme = (uint8_t)MRS_SCHEME_CSLC;
    init_with(&s, &p, &MRS_LUT);
    step_n(&s, &in, &out, 5);
    for (k = 0; k < 10; k++) {
        in = stroking_input(&d, &out);
        mrs_step(&s, &in, &out);
    }
    CHECK_EQ_U(out.mode, MRS_MODE_STROKING);
    in.load_N = nanf("");
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.mode, MRS_MODE_FAULT);
    CHECK_EQ_U(out.faults, MRS_FAULT_LOAD);
    in.load_N = 1000.0f;
    coil_A = in.coil_current_A;
    step_coil(&s, &in, &out, 20, &coil_A);
    expected = mrs_lut_current_A(&MRS_LUT, out.v0_est_m_s, out.mass_est_kg);
    CHECK_NEAR(out.current_cmd_A, expected, 1e-5);
}

static void test_fault_param_crc_mismatch(void)
{
    mrs_params_t p = defaults();
    const mrs_params_t def = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    float coil_A = 0.0f;
    p.fs_fallback_a = 3.0f;
    mrs_init(&s, &p, mrs_params_crc(&p) ^ 1u, &MRS_LUT);
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.mode, MRS_MODE_FAULT);
    CHECK_EQ_U(out.faults, MRS_FAULT_PARAM);
    step_coil(&s, &in, &out, 20, &coil_A);
    /* the unverified set is not used: the fallback is the default one */
    CHECK_NEAR(out.current_cmd_A, def.fs_fallback_a, 1e-6);
    CHECK(duty_ok(&out));
}

static void test_fault_param_out_of_range(void)
{
    mrs_params_t p = defaults();
    const mrs_params_t def = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    float coil_A = 0.0f;
    p.ctl_rate_hz = 1.0e6f;
    init_with(&s, &p, &MRS_LUT); /* CRC matches, range does not */
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.mode, MRS_MODE_FAULT);
    CHECK_EQ_U(out.faults, MRS_FAULT_PARAM);
    step_coil(&s, &in, &out, 20, &coil_A);
    CHECK_NEAR(out.current_cmd_A, def.fs_fallback_a, 1e-6);
    p = defaults();
    p.mr_fmr_lin = nanf("");
    init_with(&s, &p, &MRS_LUT);
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.faults, MRS_FAULT_PARAM);
    CHECK(duty_ok(&out));
}

/* F_MR(I) must rise up to I_max (dF/dI = 2 c I_max + d >= 0) to be invertible: a set where it does not is
 * refused even with every value inside its own range. */
static void test_fault_param_yield_model_not_invertible(void)
{
    mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    p.mr_fmr_quad = -2000.0f;
    p.mr_fmr_lin = 1000.0f;
    p.cur_max_a = 5.5f;
    CHECK_EQ_U(mrs_params_check(&p), 0u);
    init_with(&s, &p, &MRS_LUT);
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.mode, MRS_MODE_FAULT);
    CHECK_EQ_U(out.faults, MRS_FAULT_PARAM);
}

static void test_fault_bad_lut(void)
{
    static mrs_lut_t lut;
    const mrs_params_t p = defaults(); /* FS_MODE 1: the table would be used if it were valid */
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    float coil_A = 0.0f;
    lut = MRS_LUT;
    lut.crc ^= 0x80000000u;
    init_with(&s, &p, &lut);
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.mode, MRS_MODE_FAULT);
    CHECK_EQ_U(out.faults, MRS_FAULT_LUT);
    step_coil(&s, &in, &out, 20, &coil_A);
    CHECK_NEAR(out.current_cmd_A, p.fs_fallback_a, 1e-6);
    init_with(&s, &p, NULL);
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.faults, MRS_FAULT_LUT);
    CHECK_EQ_U(out.mode, MRS_MODE_FAULT);
}

static void test_fault_open_loop_when_current_sensor_bad(void)
{
    const mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    init_with(&s, &p, &MRS_LUT);
    step_n(&s, &in, &out, 5);
    in.coil_current_A = nanf(""); /* no reading (50 A would be an over-current: the bridge goes off) */
    step_n(&s, &in, &out, 30);
    CHECK_EQ_U(out.faults, MRS_FAULT_CURRENT);
    /* duty = R I / V_bus: feedforward only */
    CHECK_NEAR(out.duty, p.cur_r_ohm * p.fs_fallback_a / p.cur_vbus_v, 1e-6);
}

/* ------------------------------------------------------------------ VEHICLE range */

static void test_vehicle_out_of_range_only_sets_vehicle_bit(void)
{
    const mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in;
    drop_t d = {4.0f, 0.0f, 15.0f * MRS_G_MS2, 0, 0};
    int k;
    int c;
    for (c = 0; c < 4; c++) {
        init_with(&s, &p, &MRS_LUT);
        in = rest_input();
        step_n(&s, &in, &out, 5);
        in.fresh = (uint8_t)(MRS_FRESH_SENSORS | MRS_FRESH_AUX | MRS_FRESH_VEHICLE);
        in.vehicle_flags = (uint8_t)(MRS_VEH_SINK_VALID | MRS_VEH_MASS_VALID);
        in.sink_rate_m_s = 6.0f;
        in.vehicle_mass_kg = 90.0f;
        switch (c) {
        case 0:
            in.sink_rate_m_s = p.veh_sink_max_ms + 1.0f;
            break;
        case 1:
            in.sink_rate_m_s = nanf("");
            break;
        case 2:
            in.vehicle_mass_kg = 5.0f;
            break;
        default:
            in.sink_rate_m_s = -1.0f;
            break;
        }
        mrs_step(&s, &in, &out);
        CHECK_EQ_U(out.faults, MRS_FAULT_VEHICLE);
        CHECK_EQ_U(out.mode, MRS_MODE_ARMED);
        /* its data is ignored: the drop runs normally on the onset estimate and the configured mass */
        for (k = 0; k < 20; k++) {
            in = stroking_input(&d, &out);
            mrs_step(&s, &in, &out);
        }
        CHECK_EQ_U(out.mode, MRS_MODE_STROKING);
        CHECK_EQ_U(out.faults, MRS_FAULT_VEHICLE);
        CHECK_EQ_U(out.v0_source, MRS_V0_ONSET);
        CHECK_NEAR(out.mass_est_kg, p.est_mass_kg + p.ctl_seat_mass_kg, 1e-4);
    }
}

/* ------------------------------------------------------------------ duty bounds */

static uint32_t lcg_state = 12345u;

static float uniform(float lo, float hi)
{
    lcg_state = lcg_state * 1664525u + 1013904223u;
    return lo + (hi - lo) * ((float)(lcg_state >> 8) * (1.0f / 16777216.0f));
}

static void test_duty_always_bounded(void)
{
    mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in;
    uint8_t scheme;
    int run;
    int k;
    int bad = 0;
    static const float specials[] = {0.0f, -0.0f, 1.0e30f, -1.0e30f, INFINITY, -INFINITY};
    /* aggressive gains so the loops saturate */
    p.cur_kp = 50.0f;
    p.cur_ki = 100000.0f;
    p.ff_g1 = 20.0f;
    p.ff_g2 = 1000.0f;
    p.ctl_armed_a = 1.0f;
    p.cur_slew_a_s = 100000.0f;
    for (scheme = 0u; scheme <= 5u; scheme++) {
        p.ctl_scheme = scheme;
        for (run = 0; run < 9; run++) {
            init_with(&s, &p, &MRS_LUT);
            memset(&in, 0, sizeof in);
            for (k = 0; k < 2000; k++) {
                /* runs 0-5, what the port delivers: a message's fields change only when it arrives
                 * (fresh); between arrivals the port holds the last received values. Runs 3-8 put NaN and
                 * infinities in now and then; runs 6-8 hold nothing. */
                mrs_inputs_t rx;
                rx.load_N = uniform(-1000.0f, 35000.0f);
                rx.stroke_m = uniform(0.0f, 0.25f);
                rx.seat_accel_ms2 = uniform(-50.0f, 400.0f);
                rx.coil_current_A = uniform(-7.0f, 7.0f);
                rx.sink_rate_m_s = uniform(0.0f, 25.0f);
                rx.vehicle_mass_kg = uniform(20.0f, 300.0f);
                rx.fresh = (uint8_t)((lcg_state >> 4) & 7u);
                rx.vehicle_flags = (uint8_t)((lcg_state >> 9) & 3u);
                if (run >= 3 && ((lcg_state >> 12) & 63u) == 0u) { /* sometimes, garbage */
                    const float g = ((lcg_state >> 20) & 1u) ? nanf("") : specials[(lcg_state >> 21) % 6u];
                    switch ((lcg_state >> 24) & 3u) {
                    case 0u:
                        rx.load_N = g;
                        break;
                    case 1u:
                        rx.stroke_m = g;
                        break;
                    case 2u:
                        rx.seat_accel_ms2 = g;
                        break;
                    default:
                        rx.coil_current_A = g;
                        break;
                    }
                }
                if (run < 3) {
                    rx.fresh = (uint8_t)(rx.fresh | MRS_FRESH_SENSORS | MRS_FRESH_AUX);
                }
                if (run >= 6) {
                    /* no hold: the fields of a message that did not arrive hold garbage, which the core must
                     * not read */
                    const float g = ((k & 1) != 0) ? nanf("") : specials[(unsigned)k % 6u];
                    in = rx;
                    if (!(rx.fresh & MRS_FRESH_SENSORS)) {
                        in.load_N = g;
                        in.stroke_m = g;
                        in.seat_accel_ms2 = g;
                    }
                    if (!(rx.fresh & MRS_FRESH_AUX)) {
                        in.coil_current_A = g;
                    }
                    if (!(rx.fresh & MRS_FRESH_VEHICLE)) {
                        in.sink_rate_m_s = g;
                        in.vehicle_mass_kg = g;
                    }
                } else if (rx.fresh & MRS_FRESH_SENSORS) {
                    in.load_N = rx.load_N;
                    in.stroke_m = rx.stroke_m;
                    in.seat_accel_ms2 = rx.seat_accel_ms2;
                }
                if (run < 6 && (rx.fresh & MRS_FRESH_AUX)) {
                    in.coil_current_A = rx.coil_current_A;
                }
                if (run < 6 && (rx.fresh & MRS_FRESH_VEHICLE)) {
                    in.sink_rate_m_s = rx.sink_rate_m_s;
                    in.vehicle_mass_kg = rx.vehicle_mass_kg;
                    in.vehicle_flags = rx.vehicle_flags;
                }
                in.fresh = rx.fresh;
                mrs_step(&s, &in, &out);
                if (!duty_ok(&out) || !(out.current_cmd_A >= 0.0f && out.current_cmd_A <= p.cur_max_a)) {
                    if (bad < 5) {
                        printf("  scheme %u run %d tick %d: duty %g current %g mode %u faults 0x%x\n", (unsigned)scheme,
                               run, k, (double)out.duty, (double)out.current_cmd_A, (unsigned)out.mode,
                               (unsigned)out.faults);
                    }
                    bad++;
                }
            }
        }
    }
    CHECK(bad == 0);
}

/* ------------------------------------------------------------------ hardware faults (issue 18) */

/* ARMED on a standby current through a healthy coil until it has settled; returns the coil current. */
static float settle_on_standby(mrs_state_t *s, mrs_params_t *p, mrs_outputs_t *out, float standby_A)
{
    mrs_inputs_t in = rest_input();
    float coil_A = 0.0f;
    p->ctl_armed_a = standby_A;
    init_with(s, p, &MRS_LUT);
    step_coil(s, &in, out, 400, &coil_A);
    return coil_A;
}

/* The H-bridge's safe state: nothing driven, nothing commanded, nothing integrated; FAULT without fallback. */
static void check_bridge_off(const mrs_state_t *s, const mrs_outputs_t *out)
{
    CHECK_EQ_U(out->mode, MRS_MODE_FAULT);
    CHECK(out->duty == 0.0f);
    CHECK(out->current_cmd_A == 0.0f);
    CHECK(s->current_integral == 0.0f);
}

static void test_open_coil_after_fs_open_reads_and_not_before(void)
{
    mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t open = rest_input();
    int k;
    (void)settle_on_standby(&s, &p, &out, 2.0f); /* drive 2 A >= 4 FS_OPEN_A */
    CHECK_EQ_U(out.faults, 0u);
    CHECK_EQ_U(out.mode, MRS_MODE_ARMED);
    open.coil_current_A = 0.0f; /* the lead is cut: the sense reads nothing */
    for (k = 1; k < (int)p.fs_open_reads; k++) {
        mrs_step(&s, &open, &out);
        CHECK_EQ_U(out.faults, 0u);
        CHECK_EQ_U(out.mode, MRS_MODE_ARMED);
        CHECK(out.duty > 0.0f);
    }
    mrs_step(&s, &open, &out); /* the FS_OPEN_READS-th reading */
    CHECK_EQ_U(out.faults, MRS_FAULT_COIL_OPEN);
    check_bridge_off(&s, &out);
    step_n(&s, &open, &out, 50); /* latched, and the fallback current of FAULT does not apply */
    CHECK_EQ_U(out.faults, MRS_FAULT_COIL_OPEN);
    check_bridge_off(&s, &out);
    /* one reading above FS_OPEN_A restarts the count; a stale AUX tick neither counts nor restarts it */
    (void)settle_on_standby(&s, &p, &out, 2.0f);
    for (k = 0; k < 3 * (int)p.fs_open_reads; k++) {
        mrs_inputs_t in = open;
        if (k % 5 == 4) {
            in.coil_current_A = 2.0f * p.fs_open_a;
        }
        mrs_step(&s, &in, &out);
    }
    CHECK_EQ_U(out.faults, 0u);
    (void)settle_on_standby(&s, &p, &out, 2.0f);
    for (k = 0; k < 2 * (int)p.fs_open_reads - 2; k++) {
        mrs_inputs_t in = open;
        if (k % 2 == 1) {
            in.fresh = (uint8_t)MRS_FRESH_SENSORS;
        }
        mrs_step(&s, &in, &out);
    }
    CHECK_EQ_U(out.faults, 0u);
    mrs_step(&s, &open, &out);
    CHECK_EQ_U(out.faults, MRS_FAULT_COIL_OPEN);
    /* a drive below 4 FS_OPEN_A is no evidence: on the feedforward alone (no PI to push harder), a standby
     * current of 2 FS_OPEN_A on an open coil goes unflagged */
    p.cur_kp = 0.0f;
    p.cur_ki = 0.0f;
    (void)settle_on_standby(&s, &p, &out, 2.0f * p.fs_open_a);
    step_n(&s, &open, &out, 200);
    CHECK_EQ_U(out.faults, 0u);
}

/* A healthy coil never looks open: standby and fixed currents over their range, current steps up and down, fast
 * and slow slew, on supplies from low to high. */
static void test_healthy_coil_never_trips_open(void)
{
    static const float currents_A[] = {0.05f, 0.2f, 0.8f, 1.0f, 2.0f, 3.5f, 5.5f, 6.0f};
    static const float buses_V[] = {25.0f, 59.0f, 70.0f, 100.0f, 150.0f};
    static const float slews[] = {100.0f, 2000.0f, 100000.0f};
    uint32_t a;
    uint32_t b;
    uint32_t c;
    for (a = 0u; a < sizeof currents_A / sizeof currents_A[0]; a++) {
        for (b = 0u; b < sizeof buses_V / sizeof buses_V[0]; b++) {
            for (c = 0u; c < sizeof slews / sizeof slews[0]; c++) {
                mrs_params_t p = defaults();
                mrs_state_t s;
                mrs_outputs_t out;
                mrs_inputs_t in = rest_input();
                float coil_A = 0.0f;
                int k;
                p.ctl_armed_a = currents_A[a];
                p.cur_slew_a_s = slews[c];
                in.bus_voltage_V = buses_V[b];
                init_with(&s, &p, &MRS_LUT);
                for (k = 0; k < 600; k++) {
                    /* the standby current switched off and on again every 100 ticks: steps from 0 A */
                    s.p.ctl_armed_a = ((k / 100) % 2 == 0) ? currents_A[a] : 0.0f;
                    step_coil(&s, &in, &out, 1, &coil_A);
                }
                CHECK_EQ_U(out.faults & (MRS_FAULT_COIL_OPEN | MRS_FAULT_OVERCURRENT), 0u);
                CHECK(out.mode == MRS_MODE_ARMED);
            }
        }
    }
}

static void test_overcurrent_on_one_reading(void)
{
    mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    float coil_A = settle_on_standby(&s, &p, &out, 2.0f);
    /* just below the limit: nothing */
    in.coil_current_A = p.fs_oc_a * 0.99f;
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.faults, 0u);
    in.coil_current_A = -p.fs_oc_a * 0.99f;
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.faults, 0u);
    step_coil(&s, &in, &out, 20, &coil_A);
    /* one reading above it, inside the sensor's range: OVERCURRENT alone, the bridge off from that tick */
    in.coil_current_A = p.fs_oc_a + 0.1f;
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.faults, MRS_FAULT_OVERCURRENT);
    check_bridge_off(&s, &out);
    in.coil_current_A = 0.0f;
    step_n(&s, &in, &out, 30);
    CHECK_EQ_U(out.faults, MRS_FAULT_OVERCURRENT);
    check_bridge_off(&s, &out);
    /* beyond the sensor's range (negative as well): CURRENT as before, and OVERCURRENT */
    (void)settle_on_standby(&s, &p, &out, 2.0f);
    in.coil_current_A = -(p.sns_cur_max_a + 1.0f);
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.faults, MRS_FAULT_CURRENT | MRS_FAULT_OVERCURRENT);
    check_bridge_off(&s, &out);
    /* no reading (NaN) is a sensor fault, not an over-current: the fallback runs open loop */
    (void)settle_on_standby(&s, &p, &out, 2.0f);
    in.coil_current_A = nanf("");
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.faults, MRS_FAULT_CURRENT);
    CHECK(out.duty > 0.0f);
    /* a reading in a stale AUX slot is not read */
    (void)settle_on_standby(&s, &p, &out, 2.0f);
    in.coil_current_A = 2.0f * p.fs_oc_a;
    in.fresh = (uint8_t)MRS_FRESH_SENSORS;
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.faults, 0u);
}

static void test_supply_low_nan_and_range(void)
{
    const mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    const float low_V = p.fs_vbus_low * p.cur_vbus_v;
    /* the nominal supply, and just above the threshold: no fault */
    init_with(&s, &p, &MRS_LUT);
    step_n(&s, &in, &out, 20);
    CHECK_EQ_U(out.faults, 0u);
    in.bus_voltage_V = low_V * 1.001f;
    step_n(&s, &in, &out, 20);
    CHECK_EQ_U(out.faults, 0u);
    CHECK(s.vbus_use_V == in.bus_voltage_V);
    /* below it: SUPPLY, latched, not critical */
    in.bus_voltage_V = low_V * 0.999f;
    mrs_step(&s, &in, &out);
    CHECK_EQ_U(out.faults, MRS_FAULT_SUPPLY);
    CHECK_EQ_U(out.mode, MRS_MODE_ARMED);
    in.bus_voltage_V = p.cur_vbus_v;
    step_n(&s, &in, &out, 5);
    CHECK_EQ_U(out.faults, MRS_FAULT_SUPPLY);
    /* not available (NaN), negative, above the sense range: SUPPLY; the last valid reading stands */
    {
        const float bad_V[] = {nanf(""), INFINITY, -0.5f, p.sns_vbus_max_v * 1.01f};
        uint32_t k;
        for (k = 0u; k < sizeof bad_V / sizeof bad_V[0]; k++) {
            in = rest_input();
            init_with(&s, &p, &MRS_LUT);
            in.bus_voltage_V = 60.0f;
            step_n(&s, &in, &out, 5);
            CHECK_EQ_U(out.faults, 0u);
            in.bus_voltage_V = bad_V[k];
            mrs_step(&s, &in, &out);
            CHECK_EQ_U(out.faults, MRS_FAULT_SUPPLY);
            CHECK_EQ_U(out.mode, MRS_MODE_ARMED);
            CHECK(s.vbus_use_V == 60.0f);
        }
    }
    /* never a reading at all: CUR_VBUS_V is assumed */
    in = rest_input();
    in.bus_voltage_V = nanf("");
    init_with(&s, &p, &MRS_LUT);
    step_n(&s, &in, &out, 5);
    CHECK_EQ_U(out.faults, MRS_FAULT_SUPPLY);
    CHECK(s.vbus_use_V == p.cur_vbus_v);
    CHECK(s.i_reach_A == p.cur_max_a);
}

/* The feedforward divides by the measured bus voltage, and the reachable current clamps the target. */
static void test_feedforward_and_reach_follow_the_bus(void)
{
    mrs_params_t p = defaults();
    mrs_state_t s;
    mrs_outputs_t out;
    mrs_inputs_t in = rest_input();
    p.fs_fallback_a = 5.0f; /* the current sensor fault below puts it in FAULT: 5 A asked for */
    init_with(&s, &p, &MRS_LUT);
    in.coil_current_A = nanf(""); /* open loop: the duty is the feedforward alone */
    in.bus_voltage_V = 35.0f;
    step_n(&s, &in, &out, 20);
    CHECK_EQ_U(out.faults, MRS_FAULT_CURRENT | MRS_FAULT_SUPPLY);
    CHECK(s.i_reach_A == 35.0f / p.cur_r_ohm);
    CHECK(out.current_cmd_A == 35.0f / p.cur_r_ohm); /* 2.92 A, not the 5 A asked for */
    CHECK_NEAR(out.duty, p.cur_r_ohm * out.current_cmd_A / 35.0f, 1e-6);
    /* a broken sense line (0 V, below SNS_VBUS_MIN_V): the last valid reading stands, the coil is not starved */
    in.bus_voltage_V = 0.0f;
    step_n(&s, &in, &out, 20);
    CHECK(s.vbus_use_V == 35.0f);
    CHECK(s.i_reach_A == 35.0f / p.cur_r_ohm);
    CHECK(out.current_cmd_A == 35.0f / p.cur_r_ohm);
    /* a supply just above the floor: what it can drive is all there is */
    in.bus_voltage_V = 6.0f;
    step_n(&s, &in, &out, 20);
    CHECK(s.i_reach_A == 6.0f / p.cur_r_ohm);
    CHECK(out.current_cmd_A == 6.0f / p.cur_r_ohm);
}

/* The cross-checks of mrs_init: an over-current limit at or below CUR_MAX_A or above the sensor's range, and a
 * nominal supply outside the bus-voltage sense range, are refused (PARAM, the defaults run). */
static void test_param_cross_checks(void)
{
    const float oc_A[3] = {5.5f, 4.0f, 9.0f};
    const float vbus_V[2] = {4.0f, 160.0f};
    unsigned k;
    for (k = 0u; k < 3u; k++) {
        mrs_params_t p = defaults();
        mrs_state_t s;
        p.cur_max_a = 5.5f;
        p.sns_cur_max_a = 8.0f;
        p.fs_oc_a = oc_A[k];
        init_with(&s, &p, &MRS_LUT);
        CHECK_EQ_U(s.faults, MRS_FAULT_PARAM);
        CHECK(s.p.fs_oc_a == defaults().fs_oc_a);
    }
    for (k = 0u; k < 2u; k++) {
        mrs_params_t p = defaults();
        mrs_state_t s;
        p.cur_vbus_v = vbus_V[k];
        init_with(&s, &p, &MRS_LUT);
        CHECK_EQ_U(s.faults, MRS_FAULT_PARAM);
    }
    {
        mrs_params_t p = defaults();
        mrs_state_t s;
        p.fs_oc_a = p.sns_cur_max_a; /* at the sensor's range: allowed */
        init_with(&s, &p, &MRS_LUT);
        CHECK_EQ_U(s.faults, 0u);
    }
}

/* A drop on a sagged supply. Deep (6 V: 0.5 A reachable, below the table's current): TTC re-plans with the
 * closed-loop law within the reachable current, so it commands exactly what closed-loop TTC commands on the same
 * inputs. Mild (40 V: SUPPLY, but the table's current is reachable) and healthy: the table, no re-plan. */
static void test_supply_replans_ttc_on_the_closed_loop_law(void)
{
    const float bus_V[3] = {70.0f, 40.0f, 6.0f};
    int c;
    for (c = 0; c < 3; c++) {
        mrs_params_t p_ttc = defaults();
        mrs_params_t p_closed = defaults();
        mrs_state_t s_ttc;
        mrs_state_t s_closed;
        mrs_outputs_t o_ttc;
        mrs_outputs_t o_closed;
        mrs_inputs_t in = rest_input();
        drop_t d = {6.0f, 0.0f, 10.0f * MRS_G_MS2, 0, 0};
        const float reach_A = bus_V[c] / p_ttc.cur_r_ohm;
        int k;
        int differ = 0;
        int stroking = 0;
        p_ttc.ctl_scheme = (uint8_t)MRS_SCHEME_TTC;
        p_closed.ctl_scheme = (uint8_t)MRS_SCHEME_TTC_CLOSED;
        init_with(&s_ttc, &p_ttc, &MRS_LUT);
        init_with(&s_closed, &p_closed, &MRS_LUT);
        in.bus_voltage_V = bus_V[c];
        step_n(&s_ttc, &in, &o_ttc, 5);
        step_n(&s_closed, &in, &o_closed, 5);
        for (k = 0; k < 400; k++) {
            in = stroking_input(&d, &o_ttc);
            in.bus_voltage_V = bus_V[c];
            mrs_step(&s_ttc, &in, &o_ttc);
            mrs_step(&s_closed, &in, &o_closed);
            stroking += o_ttc.mode == MRS_MODE_STROKING;
            differ += o_ttc.duty != o_closed.duty || o_ttc.current_cmd_A != o_closed.current_cmd_A ||
                      o_ttc.yield_cmd_N != o_closed.yield_cmd_N;
            CHECK(o_ttc.current_cmd_A <= (reach_A < p_ttc.cur_max_a ? reach_A : p_ttc.cur_max_a));
            CHECK(duty_ok(&o_ttc));
        }
        CHECK(stroking > 50);
        CHECK_EQ_U(o_ttc.faults, c > 0 ? MRS_FAULT_SUPPLY : 0u);
        CHECK_EQ_U(o_ttc.scheme, MRS_SCHEME_TTC); /* the configured scheme is still reported */
        CHECK_EQ_U(s_ttc.ttc_closed, c == 2 ? 1u : 0u);
        if (c == 2) {
            CHECK(mrs_lut_current_A(&MRS_LUT, s_ttc.v0_m_s, s_ttc.mass_kg) > reach_A);
            CHECK(differ == 0);
        } else {
            CHECK(differ > 0);
        }
    }
}

/* An impact latched with more than TTC_REPLAN_M of stroke used (a controller restarted mid-stroke): the table,
 * which plans the whole stroke from its start, is not used; the closed-loop law stops the seat on what is left. */
static void test_late_latch_hands_ttc_to_the_closed_loop_law(void)
{
    const float used_m[2] = {0.0f, 0.06f};
    int c;
    for (c = 0; c < 2; c++) {
        mrs_params_t p = defaults();
        mrs_state_t s;
        mrs_outputs_t out;
        mrs_inputs_t in = rest_input();
        drop_t d = {3.0f, used_m[c], 10.0f * MRS_G_MS2, 0, 0};
        int k;
        p.ctl_scheme = (uint8_t)MRS_SCHEME_TTC;
        init_with(&s, &p, &MRS_LUT);
        in.stroke_m = used_m[c];
        step_n(&s, &in, &out, 5);
        for (k = 0; k < 40; k++) {
            in = stroking_input(&d, &out);
            mrs_step(&s, &in, &out);
        }
        CHECK_EQ_U(out.mode, MRS_MODE_STROKING);
        CHECK_EQ_U(s.ttc_closed, c == 1 ? 1u : 0u);
        if (c == 1) {
            CHECK(out.yield_cmd_N == s.ttc_yield_N); /* the closed-loop law's yield */
        } else {
            const float i = mrs_lut_current_A(&MRS_LUT, s.v0_m_s, s.mass_kg); /* within [0, I_max] */
            CHECK(out.yield_cmd_N == (p.mr_fmr_quad * i + p.mr_fmr_lin) * i); /* the table's yield */
        }
    }
}

/* TTC_SCALE scales the table's current wherever the table is read: the same drop commands scale x the table's
 * current while stroking (within the float32 rounding of the product), exactly the table at 1. */
static void test_ttc_scale_scales_the_table_current(void)
{
    const float scales[3] = {1.0f, 1.2f, 0.8f};
    float base_A = 0.0f;
    int i;
    for (i = 0; i < 3; i++) {
        mrs_params_t p = defaults();
        mrs_state_t s;
        mrs_outputs_t out;
        mrs_inputs_t in = rest_input();
        drop_t d = {6.0f, 0.0f, 10.0f * MRS_G_MS2, 0, 0};
        int k;
        p.ctl_scheme = (uint8_t)MRS_SCHEME_TTC;
        p.cur_slew_a_s = 1e5f; /* its maximum: the command reaches the target in one tick (50 A per tick) */
        p.ttc_scale = scales[i];
        init_with(&s, &p, &MRS_LUT);
        step_n(&s, &in, &out, 5);
        for (k = 0; k < 40; k++) {
            in = stroking_input(&d, &out);
            mrs_step(&s, &in, &out);
        }
        CHECK_EQ_U(out.faults, 0u);
        CHECK_EQ_U(out.mode, MRS_MODE_STROKING);
        if (i == 0) {
            base_A = mrs_lut_current_A(&MRS_LUT, s.v0_m_s, s.mass_kg);
            CHECK(out.current_cmd_A == base_A);
        } else {
            CHECK(out.current_cmd_A == base_A * scales[i]);
        }
    }
}

/* The port's STORE and RESET bits are reported and change nothing else: the device arms, strokes and settles
 * exactly as without them. A critical bit flagged by the port puts it in FAULT at the next step. */
static void test_port_bits_do_not_change_the_mode(void)
{
    const mrs_params_t p = defaults();
    mrs_state_t plain;
    mrs_state_t flagged;
    mrs_outputs_t o_plain;
    mrs_outputs_t o_flagged;
    mrs_inputs_t in = rest_input();
    drop_t d = {4.0f, 0.0f, 15.0f * MRS_G_MS2, 0, 0};
    int k;
    int same = 1;
    int settled = 0;
    init_with(&plain, &p, &MRS_LUT);
    init_with(&flagged, &p, &MRS_LUT);
    mrs_flag_faults(&flagged, (uint16_t)(MRS_FAULT_STORE | MRS_FAULT_RESET));
    CHECK_EQ_U(flagged.mode, MRS_MODE_BOOT);
    step_n(&plain, &in, &o_plain, 5);
    step_n(&flagged, &in, &o_flagged, 5);
    CHECK_EQ_U(o_flagged.mode, MRS_MODE_ARMED);
    CHECK_EQ_U(o_flagged.faults, MRS_FAULT_STORE | MRS_FAULT_RESET);
    for (k = 0; k < 600; k++) {
        in = stroking_input(&d, &o_plain);
        mrs_step(&plain, &in, &o_plain);
        mrs_step(&flagged, &in, &o_flagged);
        same = same && o_plain.mode == o_flagged.mode && o_plain.duty == o_flagged.duty &&
               o_plain.current_cmd_A == o_flagged.current_cmd_A;
        settled = settled || o_flagged.mode == MRS_MODE_SETTLED;
    }
    CHECK(same);
    CHECK(settled);
    CHECK_EQ_U(o_flagged.faults, MRS_FAULT_STORE | MRS_FAULT_RESET);
    CHECK_EQ_U(MRS_FAULTS_CRITICAL & (MRS_FAULT_STORE | MRS_FAULT_RESET | MRS_FAULT_SUPPLY | MRS_FAULT_VEHICLE), 0u);
    CHECK_EQ_U(MRS_FAULTS_CRITICAL & (MRS_FAULT_COIL_OPEN | MRS_FAULT_OVERCURRENT),
               MRS_FAULT_COIL_OPEN | MRS_FAULT_OVERCURRENT);
    mrs_flag_faults(&plain, MRS_FAULT_LOAD);
    CHECK_EQ_U(plain.mode, MRS_MODE_SETTLED); /* flagging alone does not step */
    in = rest_input();
    mrs_step(&plain, &in, &o_plain);
    CHECK_EQ_U(o_plain.mode, MRS_MODE_FAULT);
}

int main(void)
{
    RUN(test_generated_defaults_valid);
    RUN(test_current_inverse_round_trip);
    RUN(test_current_inverse_clamps);
    RUN(test_viscous_force_symmetric);
    RUN(test_lut_bilinear_nodes_and_cells);
    RUN(test_lut_clamps_outside_grid);
    RUN(test_lut_validity);
    RUN(test_boot_to_armed);
    RUN(test_drop_free_fall_estimate);
    RUN(test_drop_free_fall_crush_pad);
    RUN(test_drop_vehicle_sink_rate);
    RUN(test_drop_vehicle_timeout_falls_back_to_onset);
    RUN(test_schemes_targets);
    RUN(test_fault_nan_inputs);
    RUN(test_fault_out_of_range_inputs);
    RUN(test_fault_stale);
    RUN(test_fault_frozen_load);
    RUN(test_fault_frozen_stroke_under_load);
    RUN(test_stroke_standing_still_under_light_load_is_not_frozen);
    RUN(test_fault_after_impact_uses_table_when_configured);
    RUN(test_fault_param_crc_mismatch);
    RUN(test_fault_param_out_of_range);
    RUN(test_fault_param_yield_model_not_invertible);
    RUN(test_fault_bad_lut);
    RUN(test_fault_open_loop_when_current_sensor_bad);
    RUN(test_vehicle_out_of_range_only_sets_vehicle_bit);
    RUN(test_duty_always_bounded);
    RUN(test_open_coil_after_fs_open_reads_and_not_before);
    RUN(test_healthy_coil_never_trips_open);
    RUN(test_overcurrent_on_one_reading);
    RUN(test_supply_low_nan_and_range);
    RUN(test_feedforward_and_reach_follow_the_bus);
    RUN(test_supply_replans_ttc_on_the_closed_loop_law);
    RUN(test_ttc_scale_scales_the_table_current);
    RUN(test_param_cross_checks);
    RUN(test_late_latch_hands_ttc_to_the_closed_loop_law);
    RUN(test_port_bits_do_not_change_the_mode);
    return mrs_test_summary();
}
