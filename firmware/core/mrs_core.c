/* mrseat controller core (SPEC.md §4). See mrs_core.h. Every operation is float32 and written in the
 * order the Python mirror (host/mrseat/control/core.py) repeats; builds use -ffp-contract=off so no
 * multiply-add is fused on either target. */
#include "mrs_core.h"

#include <math.h>
#include <string.h>

/* NaN goes to lo: a NaN can never reach the coil. */
static float clampf(float x, float lo, float hi)
{
    if (!(x >= lo)) {
        return lo;
    }
    if (x > hi) {
        return hi;
    }
    return x;
}

/* NaN fails x == x; +-inf fails x - x == 0. */
static int is_finite(float x)
{
    return (x == x) && ((x - x) == 0.0f);
}

static uint16_t age_step(uint16_t age)
{
    return (age < 0xFFFFu) ? (uint16_t)(age + 1u) : age;
}

float mrs_viscous_force_N(const mrs_params_t *p, float speed_m_s)
{
    const float v = fabsf(speed_m_s);
    return (p->mr_fv_quad * v + p->mr_fv_lin) * v;
}

static float yield_force_N(const mrs_params_t *p, float current_A)
{
    const float i = clampf(current_A, 0.0f, p->cur_max_a);
    return (p->mr_fmr_quad * i + p->mr_fmr_lin) * i;
}

/* Inverse of F_MR(I) = c I^2 + d I on [0, I_max], c <= 0: the root on the rising branch, in the
 * cancellation-free form I = 2F / (d + sqrt(d^2 + 4 c F)). */
float mrs_current_for_yield_A(const mrs_params_t *p, float yield_N)
{
    const float max_yield = yield_force_N(p, p->cur_max_a);
    const float force = clampf(yield_N, 0.0f, max_yield);
    const float d = p->mr_fmr_lin;
    float disc = d * d + 4.0f * p->mr_fmr_quad * force;
    if (disc < 0.0f) {
        disc = 0.0f;
    }
    return clampf((2.0f * force) / (d + sqrtf(disc)), 0.0f, p->cur_max_a);
}

static uint32_t crc_float(uint32_t crc, float value)
{
    uint32_t bits;
    uint8_t bytes[4];
    memcpy(&bits, &value, sizeof bits);
    bytes[0] = (uint8_t)(bits & 0xFFu);
    bytes[1] = (uint8_t)((bits >> 8) & 0xFFu);
    bytes[2] = (uint8_t)((bits >> 16) & 0xFFu);
    bytes[3] = (uint8_t)((bits >> 24) & 0xFFu);
    return mrs_crc32(crc, bytes, sizeof bytes);
}

static uint32_t crc_u16(uint32_t crc, uint16_t value)
{
    uint8_t bytes[2];
    bytes[0] = (uint8_t)(value & 0xFFu);
    bytes[1] = (uint8_t)((value >> 8) & 0xFFu);
    return mrs_crc32(crc, bytes, sizeof bytes);
}

int mrs_lut_valid(const mrs_lut_t *lut)
{
    uint32_t crc = 0u;
    uint32_t k;
    uint32_t n;
    if (lut == NULL || lut->n_v < 2u || lut->n_v > MRS_LUT_MAX_V || lut->n_m < 2u || lut->n_m > MRS_LUT_MAX_M) {
        return 0;
    }
    if (!is_finite(lut->v0_min_m_s) || !is_finite(lut->mass_min_kg) || !(lut->v0_step_m_s > 0.0f) ||
        !(lut->mass_step_kg > 0.0f) || !is_finite(lut->v0_step_m_s) || !is_finite(lut->mass_step_kg)) {
        return 0;
    }
    n = (uint32_t)lut->n_v * (uint32_t)lut->n_m;
    for (k = 0u; k < n; k++) {
        const float c = lut->current_A[k];
        if (!is_finite(c) || c < 0.0f || c > 6.0f) {
            return 0;
        }
    }
    crc = crc_u16(crc, lut->n_v);
    crc = crc_u16(crc, lut->n_m);
    crc = crc_float(crc, lut->v0_min_m_s);
    crc = crc_float(crc, lut->v0_step_m_s);
    crc = crc_float(crc, lut->mass_min_kg);
    crc = crc_float(crc, lut->mass_step_kg);
    for (k = 0u; k < n; k++) {
        crc = crc_float(crc, lut->current_A[k]);
    }
    return crc == lut->crc;
}

/* Position on one uniform axis: index of the lower node and the fraction towards the next. */
static void axis_locate(float x, float x_min, float step, uint16_t n, uint16_t *index, float *fraction)
{
    const float top = (float)(n - 1u);
    const float f = clampf((x - x_min) / step, 0.0f, top);
    uint16_t i = (uint16_t)f; /* f >= 0: truncation is floor */
    if (i >= (uint16_t)(n - 1u)) {
        i = (uint16_t)(n - 2u);
    }
    *index = i;
    *fraction = f - (float)i;
}

float mrs_lut_current_A(const mrs_lut_t *lut, float v0_m_s, float mass_kg)
{
    uint16_t iv;
    uint16_t im;
    float tv;
    float tm;
    uint32_t k;
    float c00;
    float c01;
    float c10;
    float c11;
    float c0;
    float c1;
    axis_locate(v0_m_s, lut->v0_min_m_s, lut->v0_step_m_s, lut->n_v, &iv, &tv);
    axis_locate(mass_kg, lut->mass_min_kg, lut->mass_step_kg, lut->n_m, &im, &tm);
    k = (uint32_t)iv * (uint32_t)lut->n_m + (uint32_t)im;
    c00 = lut->current_A[k];
    c01 = lut->current_A[k + 1u];
    c10 = lut->current_A[k + lut->n_m];
    c11 = lut->current_A[k + lut->n_m + 1u];
    c0 = c00 + (c01 - c00) * tm;
    c1 = c10 + (c11 - c10) * tm;
    return c0 + (c1 - c0) * tv;
}

void mrs_init(mrs_state_t *s, const mrs_params_t *params, uint32_t params_crc, const mrs_lut_t *lut)
{
    memset(s, 0, sizeof *s);
    s->p = *params;
    s->lut = lut;
    s->mode = (uint8_t)MRS_MODE_BOOT;
    /* F_MR(I) must rise up to I_max so it can be inverted: dF/dI = 2 c I_max + d >= 0; the over-current limit lies
     * above what the loop may command and at or below the sensor's range (every out-of-range reading is then an
     * over-current too: the bridge is switched off, never driven open loop into a short); the nominal supply lies
     * inside the bus-voltage sense range */
    if (mrs_params_check(params) != 0u || mrs_params_crc(params) != params_crc ||
        !(2.0f * params->mr_fmr_quad * params->cur_max_a + params->mr_fmr_lin >= 0.0f) ||
        !(params->fs_oc_a > params->cur_max_a && params->fs_oc_a <= params->sns_cur_max_a) ||
        !(params->cur_vbus_v >= params->sns_vbus_min_v && params->cur_vbus_v <= params->sns_vbus_max_v)) {
        s->faults |= MRS_FAULT_PARAM;
        mrs_params_defaults(&s->p); /* never run on an unchecked set: the defaults are known good */
    }
    if (!mrs_lut_valid(lut)) {
        s->faults |= MRS_FAULT_LUT;
    }
    s->dt_s = 1.0f / s->p.ctl_rate_hz;
    s->scheme = s->p.ctl_scheme;
    s->vbus_use_V = s->p.cur_vbus_v;
    s->i_reach_A = s->p.cur_max_a;
    if (s->faults != 0u) {
        s->mode = (uint8_t)MRS_MODE_FAULT;
    }
}

/* Input checks: range and finiteness, and staleness of each message. */
static void supervise(mrs_state_t *s, const mrs_inputs_t *in)
{
    const mrs_params_t *p = &s->p;
    s->sensors_age = (in->fresh & MRS_FRESH_SENSORS) ? 0u : age_step(s->sensors_age);
    s->aux_age = (in->fresh & MRS_FRESH_AUX) ? 0u : age_step(s->aux_age);
    s->vehicle_age = age_step(s->vehicle_age);
    if (s->sensors_age > p->fs_stale_ticks) {
        s->faults |= MRS_FAULT_STALE;
    }
    if (s->aux_age > p->fs_stale_ticks) {
        s->faults |= MRS_FAULT_STALE_AUX;
    }
    if (in->fresh & MRS_FRESH_SENSORS) {
        if (!is_finite(in->load_N) || fabsf(in->load_N) > p->sns_load_max_n) {
            s->faults |= MRS_FAULT_LOAD;
        }
        if (!is_finite(in->stroke_m) || in->stroke_m < -0.01f || in->stroke_m > p->sns_stroke_max_m) {
            s->faults |= MRS_FAULT_STROKE;
        }
        if (!is_finite(in->seat_accel_ms2) || fabsf(in->seat_accel_ms2) > p->sns_acc_max_ms2) {
            s->faults |= MRS_FAULT_ACCEL;
        }
    }
    if (in->fresh & MRS_FRESH_AUX) {
        const float v = in->bus_voltage_V;
        if (!is_finite(in->coil_current_A) || fabsf(in->coil_current_A) > p->sns_cur_max_a) {
            s->faults |= MRS_FAULT_CURRENT;
        }
        /* a short (coil, lead or bridge) reads high: also beyond the sensor's range, where CURRENT is set too */
        if (is_finite(in->coil_current_A) && fabsf(in->coil_current_A) > p->fs_oc_a) {
            s->faults |= MRS_FAULT_OVERCURRENT;
        }
        s->vbus_ok = (uint8_t)(is_finite(v) && v >= p->sns_vbus_min_v && v <= p->sns_vbus_max_v);
        if (s->vbus_ok) {
            s->vbus_use_V = v;
            if (v < p->fs_vbus_low * p->cur_vbus_v) {
                s->faults |= MRS_FAULT_SUPPLY;
            }
        } else {
            /* no usable reading (not available, a broken sense line at 0 V): the last valid one (or CUR_VBUS_V)
             * stands, so a lost reading never starves the coil */
            s->faults |= MRS_FAULT_SUPPLY;
        }
    }
    if (in->fresh & MRS_FRESH_VEHICLE) {
        const int sink = (in->vehicle_flags & MRS_VEH_SINK_VALID) != 0u;
        const int mass = (in->vehicle_flags & MRS_VEH_MASS_VALID) != 0u;
        int ok = 1;
        if (sink &&
            (!is_finite(in->sink_rate_m_s) || in->sink_rate_m_s < 0.0f || in->sink_rate_m_s > p->veh_sink_max_ms)) {
            ok = 0;
        }
        if (mass && (!is_finite(in->vehicle_mass_kg) || in->vehicle_mass_kg < 10.0f || in->vehicle_mass_kg > 500.0f)) {
            ok = 0;
        }
        if (!ok) {
            s->faults |= MRS_FAULT_VEHICLE; /* its data is ignored; the configured values stand */
        } else if (s->mode <= (uint8_t)MRS_MODE_ARMED) {
            if (sink) {
                s->vehicle_sink_m_s = in->sink_rate_m_s;
                s->have_vehicle_sink = 1u;
                s->vehicle_age = 0u;
            }
            if (mass) {
                s->vehicle_mass_kg = in->vehicle_mass_kg;
                s->have_vehicle_mass = 1u;
            }
        }
    }
}

/* Stroke rate, free-fall time, frozen-sensor detection (on fresh, valid SENSORS only). */
static void estimate(mrs_state_t *s, const mrs_inputs_t *in)
{
    const mrs_params_t *p = &s->p;
    if (s->have_prev) {
        const float raw_rate = (in->stroke_m - s->prev_stroke_m) / s->dt_s;
        s->rate_m_s = s->rate_m_s + p->est_rate_alpha * (raw_rate - s->rate_m_s);
    }
    s->have_prev = 1u;
    s->prev_stroke_m = in->stroke_m;
    if (s->mode == (uint8_t)MRS_MODE_STROKING) {
        /* a live load cell never repeats bit for bit; a stroke may stand still, but not under a load
         * well above what holds it at rest */
        s->load_frozen_count = (in->load_N == s->last_load_N) ? age_step(s->load_frozen_count) : 0u;
        s->stroke_frozen_count = (in->stroke_m == s->last_stroke_m && in->load_N > p->mr_preload_n + p->fs_moving_n)
                                     ? age_step(s->stroke_frozen_count)
                                     : 0u;
        if (s->load_frozen_count >= p->fs_frozen_ticks || s->stroke_frozen_count >= p->fs_frozen_ticks) {
            s->faults |= MRS_FAULT_FROZEN;
        }
    }
    s->last_load_N = in->load_N;
    s->last_stroke_m = in->stroke_m;
    if (s->mode <= (uint8_t)MRS_MODE_ARMED) {
        /* a free fall ends only when the reading stays above the level for IMP_HOLD ticks, so
         * accelerometer noise does not cut it into pieces */
        if (in->seat_accel_ms2 < p->est_ff_ms2) {
            s->free_fall_run_s = s->free_fall_run_s + s->dt_s;
            s->above_count = 0u;
        } else if (s->free_fall_run_s > 0.0f) {
            /* counted as falling until the reading has stayed up IMP_HOLD ticks; those ticks come off */
            s->free_fall_run_s = s->free_fall_run_s + s->dt_s;
            s->above_count = (uint8_t)((s->above_count < 0xFFu) ? s->above_count + 1u : 0xFFu);
            if (s->above_count >= p->imp_hold) {
                s->free_fall_s = s->free_fall_run_s - (float)s->above_count * s->dt_s; /* the fall ended */
                s->free_fall_run_s = 0.0f;
                s->free_fall_age = 0u;
            }
        }
        s->free_fall_age = age_step(s->free_fall_age);
    }
}

/* The table's current for the latched drop, scaled by TTC_SCALE (x 1.0f is exact: the table as it is). */
static float table_current_A(const mrs_state_t *s)
{
    return mrs_lut_current_A(s->lut, s->v0_m_s, s->mass_kg) * s->p.ttc_scale;
}

/* The drop velocity and mass are latched at impact. */
static void latch_impact(mrs_state_t *s)
{
    const mrs_params_t *p = &s->p;
    s->mass_kg = (s->have_vehicle_mass ? s->vehicle_mass_kg : p->est_mass_kg) + p->ctl_seat_mass_kg;
    if (s->have_vehicle_sink && s->vehicle_age <= p->veh_timeout) {
        s->v0_m_s = s->vehicle_sink_m_s;
        s->v0_source = (uint8_t)MRS_V0_VEHICLE;
    } else if ((s->free_fall_run_s > 0.0f ? s->free_fall_run_s - (float)s->above_count * s->dt_s : s->free_fall_s) >=
                   p->est_ff_min_s &&
               (s->free_fall_run_s > 0.0f || s->free_fall_age <= (uint16_t)(2u * p->imp_hold + 2u))) {
        /* a fall still running at the trigger, or one that just ended: the speed at its end, less what
         * a crush pad took first (drop-tower fixture) */
        const float fall_s =
            (s->free_fall_run_s > 0.0f) ? s->free_fall_run_s - (float)s->above_count * s->dt_s : s->free_fall_s;
        const float fall = p->est_ff_gain * MRS_G_MS2 * fall_s;
        float squared = fall * fall - 2.0f * p->est_ff_hc_j / s->mass_kg;
        if (squared < 0.0f) {
            squared = 0.0f;
        }
        s->v0_m_s = sqrtf(squared);
        s->v0_source = (uint8_t)MRS_V0_FREE_FALL;
    } else {
        s->v0_m_s = p->est_onset_gain * s->rate_m_s;
        s->v0_source = (uint8_t)MRS_V0_ONSET;
    }
    s->integral_kN_s = 0.0f;
    s->mass_meas_kg = s->mass_kg;
    s->ttc_yield_N = yield_force_N(p, table_current_A(s));
    /* the table plans the whole stroke from its start: with much of it used (a restart mid-stroke) the closed-loop
     * law stops the seat on what is left */
    s->ttc_closed = (uint8_t)(s->stroke_ok_m > p->ttc_replan_m);
    s->settle_count = 0u;
    s->settle_ref_m = s->stroke_ok_m;
}

/* Open coil: on each fresh, valid current reading, the drive of the last tick (its duty on the bus voltage, over
 * the coil resistance) would have pushed >= 4 FS_OPEN_A while the reading stays below FS_OPEN_A. A healthy coil
 * driven so passes FS_OPEN_A within L/R ln(4/3) (2.4 ms); FS_OPEN_READS such readings in a row cannot be one. */
static void watch_coil(mrs_state_t *s)
{
    const mrs_params_t *p = &s->p;
    const float drive_A = s->prev_duty * s->vbus_use_V / p->cur_r_ohm;
    if (!s->vbus_ok) {
        return; /* the drive is not known (a dead supply reads as no voltage): no verdict, the count holds */
    }
    if (drive_A >= 4.0f * p->fs_open_a && fabsf(s->current_ok_A) < p->fs_open_a) {
        s->open_count = age_step(s->open_count);
        if (s->open_count >= p->fs_open_reads) {
            s->faults |= MRS_FAULT_COIL_OPEN;
        }
    } else {
        s->open_count = 0u;
    }
}

static void advance_mode(mrs_state_t *s, const mrs_inputs_t *in, int sensors_ok)
{
    const mrs_params_t *p = &s->p;
    if ((s->faults & MRS_FAULTS_CRITICAL) != 0u) {
        s->mode = (uint8_t)MRS_MODE_FAULT;
        return;
    }
    switch (s->mode) {
    case MRS_MODE_BOOT:
        if (sensors_ok) {
            s->mode = (uint8_t)MRS_MODE_ARMED;
        }
        break;
    case MRS_MODE_ARMED: {
        const int trigger = sensors_ok && (in->seat_accel_ms2 > p->imp_accel_ms2 || s->rate_m_s > p->imp_rate_ms);
        s->trigger_count = trigger ? (uint8_t)((s->trigger_count < 0xFFu) ? s->trigger_count + 1u : 0xFFu) : 0u;
        if (s->trigger_count >= p->imp_hold) {
            s->mode = (uint8_t)MRS_MODE_STROKING;
            latch_impact(s);
        }
        break;
    }
    case MRS_MODE_STROKING:
        /* settled when the stroke has moved less than SET_RATE_MS x SET_TICKS ticks since the count began:
         * a window on the stroke itself, which a quantised sensor's rate estimate would keep resetting */
        if (fabsf(s->stroke_ok_m - s->settle_ref_m) < p->set_rate_ms * (float)p->set_ticks * s->dt_s) {
            s->settle_count = age_step(s->settle_count);
        } else {
            s->settle_ref_m = s->stroke_ok_m;
            s->settle_count = 0u;
        }
        if (s->settle_count >= p->set_ticks) {
            s->mode = (uint8_t)MRS_MODE_SETTLED;
        }
        break;
    default:
        break;
    }
}

/* Force feedback (CSLC, OC): feedforward through the inverse yield model, PI on the load error in kN,
 * integration stopped while the output is clamped and the error would push it further. */
static float force_feedback_A(mrs_state_t *s, float target_N, mrs_outputs_t *out)
{
    const mrs_params_t *p = &s->p;
    const float yield_ff = target_N - mrs_viscous_force_N(p, s->rate_m_s) - p->mr_preload_n;
    const float pre = mrs_current_for_yield_A(p, yield_ff);
    const float error_kN = (target_N - s->load_ok_N) * 0.001f;
    const float raw = pre + p->ff_g1 * error_kN + p->ff_g2 * s->integral_kN_s;
    const float current = clampf(raw, 0.0f, s->i_reach_A);
    if (raw == current || (raw > current && error_kN < 0.0f) || (raw < current && error_kN > 0.0f)) {
        s->integral_kN_s = s->integral_kN_s + error_kN * s->dt_s;
    }
    out->force_target_N = target_N;
    out->yield_cmd_N = yield_ff;
    return current;
}

/* Closed-loop TTC: the constant yield force that stops the seat, moving at the measured rate, in the
 * stroke that is left, for a rigid mass with the quadratic viscous model (mean viscous force over a
 * constant-deceleration stop: a v^2/2 + 2 b v/3) and the accumulator pre-charge, rate limited; at most
 * the yield of the current the supply can reach. */
static float closed_loop_ttc_A(mrs_state_t *s, mrs_outputs_t *out)
{
    const mrs_params_t *p = &s->p;
    const float max_yield = yield_force_N(p, s->i_reach_A);
    float left = p->ctl_stroke_m - s->stroke_ok_m;
    float v = s->rate_m_s;
    float need;
    float step;
    if (left < p->ttc_min_left_m) {
        left = p->ttc_min_left_m;
    }
    if (v < 0.0f) {
        v = 0.0f;
    }
    if (p->ttc_mass_meas != 0u && s->accel_ok_ms2 > 0.5f * MRS_G_MS2 && s->load_ok_N > 0.0f) {
        /* one body on the absorber: its mass is the load over the specific force the seat feels */
        s->mass_meas_kg = s->mass_meas_kg + p->est_rate_alpha * (s->load_ok_N / s->accel_ok_ms2 - s->mass_meas_kg);
    }
    need = (p->ttc_mass_meas != 0u ? s->mass_meas_kg : s->mass_kg) * (v * v / (2.0f * left) + MRS_G_MS2) -
           (p->mr_fv_quad * v * v * 0.5f + p->mr_fv_lin * v * (2.0f / 3.0f)) - p->mr_preload_n;
    need = clampf(need, 0.0f, max_yield);
    step = p->ttc_rate_n_s * s->dt_s;
    if (v > p->set_rate_ms) {
        s->ttc_yield_N = s->ttc_yield_N + clampf(need - s->ttc_yield_N, -step, step);
    } else {
        /* (nearly) stopped: hold the seat where it is against its weight and the accumulator, with a margin */
        const float hold = clampf(1.5f * fabsf(s->mass_kg * MRS_G_MS2 - p->mr_preload_n), 0.0f, max_yield);
        if (s->ttc_yield_N < hold) {
            s->ttc_yield_N = hold;
        }
    }
    out->yield_cmd_N = s->ttc_yield_N;
    return mrs_current_for_yield_A(p, s->ttc_yield_N);
}

static float fallback_A(const mrs_state_t *s)
{
    if (s->p.fs_mode == 1u && s->v0_source != (uint8_t)MRS_V0_NONE && (s->faults & MRS_FAULT_LUT) == 0u) {
        return table_current_A(s);
    }
    return s->p.fs_fallback_a;
}

static float scheme_current_A(mrs_state_t *s, mrs_outputs_t *out)
{
    const mrs_params_t *p = &s->p;
    switch (s->mode) {
    case MRS_MODE_ARMED:
    case MRS_MODE_SETTLED:
        return p->ctl_armed_a; /* the standby current holds the seat before and after the stroke */
    case MRS_MODE_FAULT:
        return fallback_A(s);
    case MRS_MODE_STROKING:
        break;
    default:
        return 0.0f; /* BOOT */
    }
    switch (s->scheme) {
    case MRS_SCHEME_FIXED:
        return p->ctl_fixed_a;
    case MRS_SCHEME_CSLC:
        return force_feedback_A(s, p->ff_limit_n, out);
    case MRS_SCHEME_OC: {
        const float m = s->mass_kg;
        const float target = (0.5f * m * s->v0_m_s * s->v0_m_s + m * MRS_G_MS2 * p->ctl_stroke_m) / p->ctl_stroke_m;
        return force_feedback_A(s, target, out);
    }
    case MRS_SCHEME_TTC: {
        const float current = table_current_A(s);
        if ((s->faults & MRS_FAULT_SUPPLY) != 0u && current > s->i_reach_A) {
            s->ttc_closed = 1u; /* the table's current is out of reach: re-plan on the stroke left, for good */
        }
        if (s->ttc_closed) {
            return closed_loop_ttc_A(s, out);
        }
        out->yield_cmd_N = yield_force_N(p, current);
        return current;
    }
    case MRS_SCHEME_TTC_CLOSED:
        return closed_loop_ttc_A(s, out);
    default:
        return 0.0f; /* passive */
    }
}

/* Coil current loop: slew-limited command up to the reachable current, feedforward R I / V_bus on the
 * measured bus voltage plus PI on the current error; open loop on the feedforward alone when the current
 * sensor cannot be trusted. */
static float current_loop_duty(mrs_state_t *s, float target_A)
{
    const mrs_params_t *p = &s->p;
    const float step = p->cur_slew_a_s * s->dt_s;
    const float target = clampf(target_A, 0.0f, s->i_reach_A);
    float feedforward = 0.0f; /* a dead bus (0 V) moves no current whatever the duty */
    s->current_cmd_A = s->current_cmd_A + clampf(target - s->current_cmd_A, -step, step);
    if (s->vbus_use_V > 0.0f) {
        feedforward = p->cur_r_ohm * s->current_cmd_A / s->vbus_use_V;
    }
    if ((s->faults & (MRS_FAULT_CURRENT | MRS_FAULT_STALE_AUX)) == 0u) {
        const float error = s->current_cmd_A - s->current_ok_A;
        const float raw = feedforward + p->cur_kp * error + p->cur_ki * s->current_integral;
        const float duty = clampf(raw, -1.0f, 1.0f);
        if (raw == duty || (raw > duty && error < 0.0f) || (raw < duty && error > 0.0f)) {
            s->current_integral = s->current_integral + error * s->dt_s;
        }
        return duty;
    }
    return clampf(feedforward, -1.0f, 1.0f);
}

void mrs_step(mrs_state_t *s, const mrs_inputs_t *in, mrs_outputs_t *out)
{
    int sensors_ok;
    float reach_A;
    supervise(s, in);
    reach_A = s->vbus_use_V / s->p.cur_r_ohm;
    s->i_reach_A = (reach_A < s->p.cur_max_a) ? reach_A : s->p.cur_max_a;
    sensors_ok = (in->fresh & MRS_FRESH_SENSORS) != 0u &&
                 (s->faults & (MRS_FAULT_LOAD | MRS_FAULT_STROKE | MRS_FAULT_ACCEL)) == 0u;
    if (sensors_ok) {
        s->load_ok_N = in->load_N;
        s->stroke_ok_m = in->stroke_m;
        s->accel_ok_ms2 = in->seat_accel_ms2;
        estimate(s, in);
    }
    if ((in->fresh & MRS_FRESH_AUX) != 0u && (s->faults & MRS_FAULT_CURRENT) == 0u) {
        s->current_ok_A = in->coil_current_A;
        watch_coil(s);
    }
    advance_mode(s, in, sensors_ok);
    out->force_target_N = 0.0f;
    out->yield_cmd_N = 0.0f;
    if ((s->faults & (MRS_FAULT_COIL_OPEN | MRS_FAULT_OVERCURRENT)) != 0u) {
        /* the driver's safe state: H-bridge off (an open coil takes no current, a short must get none) */
        s->current_cmd_A = 0.0f;
        s->current_integral = 0.0f;
        out->duty = 0.0f;
    } else {
        out->duty = current_loop_duty(s, scheme_current_A(s, out));
    }
    s->prev_duty = out->duty;
    out->current_cmd_A = s->current_cmd_A;
    out->v0_est_m_s = s->v0_m_s;
    out->mass_est_kg = s->mass_kg;
    out->faults = s->faults;
    out->mode = s->mode;
    out->v0_source = s->v0_source;
    out->scheme = s->scheme;
}

void mrs_flag_faults(mrs_state_t *s, uint16_t bits)
{
    s->faults = (uint16_t)(s->faults | bits);
}
