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

/* np.interp on a strictly increasing table (held at the ends); `step` > 0 is a uniform spacing to guess from. */
static double interp(double x, const double *xp, const double *fp, int32_t n, double step)
{
    if (!(x > xp[0])) {
        return fp[0];
    }
    if (!(x < xp[n - 1])) {
        return fp[n - 1];
    }
    int32_t j = 0;
    if (step > 0.0) {
        double guess = x / step;
        j = guess < (double)(n - 2) ? (int32_t)guess : n - 2;
        while (j > 0 && xp[j] > x) {
            j--;
        }
        while (j < n - 2 && xp[j + 1] <= x) {
            j++;
        }
    } else { /* bisection: xp[lo] <= x < xp[hi] */
        int32_t lo = 0;
        int32_t hi = n - 1;
        while (hi - lo > 1) {
            const int32_t mid = lo + (hi - lo) / 2;
            if (xp[mid] <= x) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        j = lo;
    }
    double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    return slope * (x - xp[j]) + fp[j];
}

static double viscous_force_N(const mrs_plant *p, double velocity_m_s, int32_t *status)
{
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
        return interp(speed, p->viscous_speed, p->viscous_force, p->viscous_n, p->viscous_step);
    }
}

/* F_MR of a (field-equivalent) current, as the ForceLaw's yield_force_N. */
static double yield_of_current_N(const mrs_plant *p, double current_A)
{
    double current = clip(current_A, 0.0, p->max_current_A);
    switch (p->yield_kind) {
    case YIELD_QUADRATIC:
        return (p->yield_quadratic * current + p->yield_linear) * current;
    case YIELD_LINEAR:
        return current * p->max_yield_N / p->max_current_A;
    default: {
        double field = p->fluid_turns * current / p->fluid_length_m;
        return p->yield_per_stress_m2 * interp(field, p->fluid_field, p->fluid_stress, p->fluid_n, 0.0);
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
static void link_forces(const mrs_plant *p, int32_t l, double delta, double rate, double upper_mass, double *elastic,
                        double *damping)
{
    const double *q = p->link_param[l];
    switch (p->link_law[l]) {
    case LAW_PROPOSED: /* alpha, beta, gamma, phi, chi, psi */
        *elastic = (q[0] + q[1] * pow(fabs(delta), q[2])) * delta;
        *damping = (q[3] + q[4] * pow(fabs(rate), q[5])) * rate;
        break;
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
static void rates(const mrs_plant *p, double t, const double *y, double yield_cmd_N, double *dy, mrs_outputs *out,
                  int32_t *status)
{
    const int32_t nb = p->n_bodies;
    const double *z = y;
    const double *zdot = y + nb;
    const double v_floor = y[2 * nb + 1];
    const double stroke = y[2 * nb] - z[0];
    const double v_rel = zdot[0] - v_floor;
    const double yield_N = fmin(fmax(yield_cmd_N, 0.0), p->max_yield_N);
    const double smooth_sign = tanh(p->tanh_sharpness_s_per_m * v_rel);
    const double damper = (viscous_force_N(p, v_rel, status) + yield_N + p->seal_friction_N) * smooth_sign;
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

    double body_force[MRS_MAX_BODIES] = {0.0};
    for (int32_t i = 0; i < nb; i++) {
        body_force[i] = -(p->mass_kg[i] * p->gravity_ms2);
    }
    body_force[0] += seat_force;
    double link_total[MRS_MAX_BODIES] = {0.0};
    double link_dissipation = 0.0;
    double lumbar = 0.0;
    for (int32_t l = 0; l < p->n_links; l++) {
        const int32_t upper = p->link_upper[l];
        const int32_t lower = p->link_lower[l];
        const double rate = zdot[upper] - zdot[lower];
        double elastic, damping;
        link_forces(p, l, z[upper] - z[lower], rate, p->mass_kg[upper], &elastic, &damping);
        const double force = elastic + damping;
        link_total[upper] -= force;
        link_total[lower] += force;
        link_dissipation += damping * rate;
        if (l == p->lumbar_link) {
            lumbar = -force;
        }
    }
    double accel[MRS_MAX_BODIES] = {0.0};
    for (int32_t i = 0; i < nb; i++) {
        if (p->n_links > 0) { /* as plant.py: body_force += incidence @ link_force */
            body_force[i] += link_total[i];
        }
        accel[i] = body_force[i] * (1.0 / p->mass_kg[i]);
    }
    const double floor_accel = floor_accel_ms2(p, t);
    if (p->pulse_kind == PULSE_BASE_TABLE) {
        accel[0] = floor_accel; /* the seat pan rides the measured base motion (stroke stays 0) */
    }
    if (p->lumbar_mass >= 0) {
        lumbar = p->mass_kg[p->lumbar_mass] * accel[p->lumbar_mass];
    }

    memcpy(dy, zdot, (size_t)nb * sizeof(double));
    memcpy(dy + nb, accel, (size_t)nb * sizeof(double));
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
static void actuated_rates(const mrs_plant *p, double t, const double *y, double duty, double *dy, mrs_outputs *out,
                           int32_t *status)
{
    const int32_t n = 2 * p->n_bodies + 2 + MRS_N_ENERGY;
    const double current = y[n];
    const double field = y[n + 1];
    rates(p, t, y, yield_of_current_N(p, field), dy, out, status);
    dy[n] = (clip(duty, -1.0, 1.0) * p->coil_bus_voltage_V - p->coil_resistance_ohm * current) / p->coil_inductance_H;
    dy[n + 1] = (fabs(current) - field) / p->field_lag_s;
}

typedef void (*rates_fn)(const mrs_plant *, double, const double *, double, double *, mrs_outputs *, int32_t *);

/* One classical RK4 step of n states, as integrate.rk4_step: y + (dt/6) (k1 + 2 k2 + 2 k3 + k4). */
static void rk4_step(rates_fn f, const mrs_plant *p, double t, double *y, int32_t n, double dt, double u,
                     mrs_outputs *out, int32_t *status)
{
    double k1[MRS_MAX_STATE], k2[MRS_MAX_STATE], k3[MRS_MAX_STATE], k4[MRS_MAX_STATE], stage[MRS_MAX_STATE];
    const double half = 0.5 * dt;
    f(p, t, y, u, k1, out, status);
    for (int32_t i = 0; i < n; i++) {
        stage[i] = y[i] + half * k1[i];
    }
    f(p, t + half, stage, u, k2, NULL, status);
    for (int32_t i = 0; i < n; i++) {
        stage[i] = y[i] + half * k2[i];
    }
    f(p, t + half, stage, u, k3, NULL, status);
    for (int32_t i = 0; i < n; i++) {
        stage[i] = y[i] + dt * k3[i];
    }
    f(p, t + dt, stage, u, k4, NULL, status);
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
    actuated_rates(p, t, y, 0.0, dy, &out, &status);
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
    *n_records = 0;
    for (int32_t k = 0; k < substeps; k++) {
        mrs_outputs out;
        const double current = y[n - 2];
        rk4_step(actuated_rates, p, *t, y, n, dt, held, &out, &status);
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
        actuated_rates(p, *t, y, 0.0, dy, &out, &status);
        write_record(end_row, *t, &out, y[n - 2], nb);
    }
    return status;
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
    for (int32_t k = 0; k <= n_max; k++) {
        const double t = (double)k * dt;
        mrs_outputs out;
        memcpy(next, y, (size_t)n * sizeof(double));
        rk4_step(rates, p, t, next, n, dt, yield_N, &out, &status);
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
