/* Firmware in the loop, natively (`mrseat sim --mode firmware --impl native`, issue 16): one call runs a whole
 * drop of analysis/firmware.py run_loop with the C core behind the CAN node, in C.
 *
 * Per control tick, as run_loop does with `--impl c`:
 *   the plant's record row at the present state (physics/native/plant.c: mrs_plant_outputs, or the end row of
 *   the last tick) -> the true sensor values -> plus the noise numpy drew for this tick -> the raw CAN codes as
 *   the plant encodes them (canmsg.SignalCodec.raw_of, float64; SENSORS_AUX also carries the H-bridge bus voltage,
 *   without noise) -> SENSORS / SENSORS_AUX / VEHICLE frames packed
 *   with the generated codec (firmware/gen/mrs_can_gen.c), counted and sealed -> mrs_node_receive, which checks
 *   and decodes them as on the board -> mrs_node_step (the core) -> COMMAND (and STATUS when due) decoded as the
 *   plant decodes them (canmsg.SignalCodec.value_of, float64) -> the duty held over the tick (mrs_plant_tick).
 * The phases (free fall, the impact's velocity change), the schedule, the VEHICLE messages before the impact,
 * the sensor faults of a campaign (per-tick masks) and the stop rule are those of run_loop. Everything a run
 * depends on comes in through mrs_fil_setup_t; analysis/native_loop.py fills it and checks the results equal
 * run_loop's (tests/analysis/test_native_loop.py).
 *
 * Host code: the plant side in double (plant.c is built with its own flags), the firmware's values as the
 * node decodes them (float32); no heap, fixed sizes, every buffer sized by the caller. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "mrs_can_crc_gen.h"
#include "mrs_can_gen.h"
#include "mrs_core.h"
#include "mrs_node.h"

/* physics/native/plant.c, linked in: the plant struct is opaque here (native.pack fills it) */
int32_t mrs_plant_outputs(const void *p, double t, const double *y, double *row);
int32_t mrs_plant_tick(const void *p, double *t, double *y, int32_t substeps, double dt, double duty,
                       int32_t record_every, double *records, int32_t max_records, int32_t *n_records, double *end_row);
int32_t mrs_plant_substeps(const void *p, const double *y, double duty, double tick_s, double record_interval_s,
                           double max_substep_s, int32_t *substeps, double *dt, int32_t *record_every,
                           double *yield_bound_N);

#define FIL_OK 0
#define FIL_BEYOND_TABLE 1 /* plant.c: a piston speed past the viscous table */
#define FIL_BAD_ARGUMENT 2
#define FIL_FULL 3 /* the caller's buffers hold fewer ticks or records than the run needs */

#define FIL_SIGNALS 4       /* load, stroke, seat acceleration, coil current (analysis/sensors.SENSOR_KEYS) */
#define FIL_RECORD_FIXED 10 /* plant.c MRS_RECORD_FIXED: the record columns before the body accelerations */
#define FIL_MAX_STATE 32    /* >= plant.c MRS_MAX_STATE (2 x 8 bodies + 2 floor + 5 energy + 2 coil) */
#define FIL_MAX_WIDTH (FIL_RECORD_FIXED + 8)

/* Per-tick fault masks (bit i: signal i, or the message) */
#define FIL_LOST_SENSORS 0x01u /* the frame is not sent (lost-frames): the core sees the message stale */
#define FIL_LOST_AUX 0x02u
#define FIL_LOST_VEHICLE 0x04u

/* The columns of a tick row (FirmwareTrace.ticks, in run_loop's order) */
enum {
    ROW_LOAD = 0,
    ROW_STROKE,
    ROW_ACCEL,
    ROW_CURRENT,
    ROW_DUTY,
    ROW_CURRENT_CMD,
    ROW_YIELD_CMD,
    ROW_MODE,
    ROW_FAULTS,
    ROW_V0_EST,
    ROW_V0_SOURCE,
    ROW_MASS_EST,
    ROW_FIELD,
    ROW_WIDTH
};

/* A signal as the plant encodes it (raw_of) or decodes it (value_of): float64 scale and offset, the raw codes
 * a finite value may take, and the "not available" code (or no_na = 1: none). */
typedef struct {
    double scale;
    double offset;
    int32_t lo;
    int32_t hi;
    int32_t na;
    int32_t no_na;
} mrs_fil_signal_t;

typedef struct {
    /* the plant: before the impact and from it (the same pointer when the system does not change) */
    const void *plant[2];
    double max_substep_s[2]; /* the configured substep (ActuatedPlant.max_substep_s): each tick caps it */
    double record_interval_s;
    int32_t n_bodies;
    int32_t n_state; /* the seat system's state, without the two coil states */
    double true_gravity_ms2;
    double tick_s;
    /* the impact: at this tick the system may change and velocities be set (a drop's contact) */
    int32_t impact_tick;
    int32_t impact_changes; /* 1: the record row is computed afresh at the impact */
    int32_t set_body_velocity;
    double body_velocity_m_s;
    int32_t set_floor_velocity;
    double floor_velocity_m_s;
    /* the stop rule (run_loop): quiet ticks, after the pulse, or max_after_s after the impact */
    double stopped_speed_m_s;
    int32_t quiet_ticks;
    double pulse_end_s;
    double max_after_s;
    /* the bus */
    int32_t sensors_every;
    int32_t aux_every;
    int32_t send_vehicle;
    int32_t vehicle_every;
    int32_t vehicle_sink_raw;
    int32_t vehicle_mass_raw;
    int32_t vehicle_flags; /* MRS_VEH_* */
    mrs_fil_signal_t sensor[FIL_SIGNALS];
    mrs_fil_signal_t duty, current_cmd, yield_cmd, v0_est, mass_est;
    double noise_scale[FIL_SIGNALS];
    mrs_fil_signal_t bus_voltage;
    double bus_voltage_V; /* the coil's bus voltage the plant sends in SENSORS_AUX (unless ticks give one per tick) */
} mrs_fil_setup_t;

/* Per-tick inputs and faults of a run (arrays of max_ticks; a NULL fault array: no such fault). */
typedef struct {
    const double *noise;     /* max_ticks x 4 standard normals, SensorReader's order */
    const uint8_t *stuck;    /* bit i: signal i held at its raw code of the last tick outside the mask */
    const uint8_t *nan;      /* bit i: signal i sent "not available" */
    const uint8_t *lost;     /* FIL_LOST_*: the frame is not sent */
    const uint8_t *corrupt;  /* FIL_LOST_* bits: the frame is sent with a broken CRC (the node drops it) */
    const uint8_t *sink_set; /* 1: a VEHICLE frame of this tick carries sink_raw[k] instead */
    const int32_t *sink_raw;
    const double *bus_voltage_V; /* the bus voltage of each tick (NULL: setup's bus_voltage_V throughout) */
} mrs_fil_ticks_t;

typedef struct {
    int32_t n_ticks;
    int32_t n_records;
    int32_t status;
    uint32_t rx_frames, rx_crc_errors, rx_lost, tx_command, tx_status;
} mrs_fil_result_t;

int32_t mrs_fil_setup_sizeof(void)
{
    return (int32_t)sizeof(mrs_fil_setup_t);
}
int32_t mrs_fil_ticks_sizeof(void)
{
    return (int32_t)sizeof(mrs_fil_ticks_t);
}
int32_t mrs_fil_result_sizeof(void)
{
    return (int32_t)sizeof(mrs_fil_result_t);
}
int32_t mrs_fil_row_width(void)
{
    return (int32_t)ROW_WIDTH;
}
uint32_t mrs_fil_node_sizeof(void)
{
    return (uint32_t)sizeof(mrs_node_t);
}

/* canmsg.SignalCodec.raw_of: round half to even in float64 (rint), saturated; non-finite -> not available */
static int32_t raw_of(const mrs_fil_signal_t *s, double value)
{
    if (!isfinite(value)) {
        if (!s->no_na) {
            return s->na;
        }
        return isnan(value) ? 0 : (value > 0.0 ? s->hi : s->lo);
    }
    const double scaled = (value - s->offset) / s->scale;
    if (!isfinite(scaled)) {
        return scaled > 0.0 ? s->hi : s->lo;
    }
    double r = rint(scaled);
    if (r < (double)s->lo) {
        r = (double)s->lo;
    }
    if (r > (double)s->hi) {
        r = (double)s->hi;
    }
    return (int32_t)r;
}

/* canmsg.SignalCodec.value_of: raw x scale + offset in float64 */
static double value_of(const mrs_fil_signal_t *s, int64_t raw)
{
    if (!s->no_na && raw == (int64_t)s->na) {
        return NAN;
    }
    return (double)raw * s->scale + s->offset;
}

/* What the firmware decodes from a sensor's raw code (mrs_node.c decode_sensors/decode_aux), for the tick row. */
static double firmware_reading(int32_t i, int32_t raw, const mrs_fil_signal_t *s)
{
    if (raw == s->na) {
        return NAN;
    }
    switch (i) {
    case 0:
        return (double)mrs_can_sensors_load_n_decode(raw);
    case 1:
        return (double)mrs_can_sensors_stroke_m_decode((int16_t)raw);
    case 2:
        return (double)mrs_can_sensors_seat_accel_ms2_decode((int16_t)raw);
    default:
        return (double)mrs_can_sensors_aux_coil_current_a_decode((int16_t)raw);
    }
}

static void finish_frame(mrs_frame_t *f, uint32_t id, uint8_t *counter, int corrupt)
{
    f->id = id;
    f->len = (uint8_t)MRS_CAN_FRAME_LENGTH;
    mrs_can_seal(f->data);
    if (corrupt) {
        f->data[MRS_CAN_CRC_BYTE] ^= 0x5Au; /* as the bench's Wire corrupts it */
    }
    *counter = (uint8_t)((*counter + 1u) & 0xFu);
}

static void send_sensors(mrs_node_t *node, const int32_t *raw, uint8_t *counter, int corrupt)
{
    struct mrs_can_sensors_t m;
    mrs_frame_t f;
    memset(&m, 0, sizeof m);
    memset(&f, 0, sizeof f);
    m.load_n = raw[0];
    m.stroke_m = (int16_t)raw[1];
    m.seat_accel_ms2 = (int16_t)raw[2];
    m.counter = *counter;
    (void)mrs_can_sensors_pack(f.data, &m, sizeof f.data);
    finish_frame(&f, MRS_CAN_SENSORS_FRAME_ID, counter, corrupt);
    (void)mrs_node_receive(node, &f);
}

static void send_aux(mrs_node_t *node, int32_t raw_current, int32_t raw_bus_voltage, uint8_t *counter, int corrupt)
{
    struct mrs_can_sensors_aux_t m;
    mrs_frame_t f;
    memset(&m, 0, sizeof m);
    memset(&f, 0, sizeof f);
    m.coil_current_a = (int16_t)raw_current;
    m.bus_voltage_v = (uint16_t)raw_bus_voltage;
    m.counter = *counter;
    (void)mrs_can_sensors_aux_pack(f.data, &m, sizeof f.data);
    finish_frame(&f, MRS_CAN_SENSORS_AUX_FRAME_ID, counter, corrupt);
    (void)mrs_node_receive(node, &f);
}

static void send_vehicle(mrs_node_t *node, int32_t sink_raw, int32_t mass_raw, int32_t flags, uint8_t *counter,
                         int corrupt)
{
    struct mrs_can_vehicle_t m;
    mrs_frame_t f;
    memset(&m, 0, sizeof m);
    memset(&f, 0, sizeof f);
    m.sink_rate_m_s = (int16_t)sink_raw;
    m.occupant_mass_kg = (uint16_t)mass_raw;
    m.sink_valid = (uint8_t)((flags & (int32_t)MRS_VEH_SINK_VALID) != 0);
    m.mass_valid = (uint8_t)((flags & (int32_t)MRS_VEH_MASS_VALID) != 0);
    m.counter = *counter;
    (void)mrs_can_vehicle_pack(f.data, &m, sizeof f.data);
    finish_frame(&f, MRS_CAN_VEHICLE_FRAME_ID, counter, corrupt);
    (void)mrs_node_receive(node, &f);
}

static int valid_signal(const mrs_fil_signal_t *s)
{
    return s->scale > 0.0 && isfinite(s->scale) && isfinite(s->offset) && s->lo <= s->hi;
}

static int valid_setup(const mrs_fil_setup_t *s)
{
    if (s->plant[0] == NULL || s->plant[1] == NULL || s->n_bodies < 1 || s->n_bodies > 8 || s->n_state < 1 ||
        s->n_state + 2 > FIL_MAX_STATE || !(s->tick_s > 0.0) || s->impact_tick < 0 || s->quiet_ticks < 0 ||
        s->sensors_every < 1 || s->aux_every < 1 || s->vehicle_every < 1) {
        return 0;
    }
    for (int32_t p = 0; p < 2; p++) {
        if (!(s->max_substep_s[p] > 0.0)) {
            return 0;
        }
    }
    if (!(s->record_interval_s > 0.0)) {
        return 0;
    }
    for (int32_t i = 0; i < FIL_SIGNALS; i++) {
        if (!valid_signal(&s->sensor[i]) || s->sensor[i].no_na) {
            return 0;
        }
    }
    return valid_signal(&s->duty) && valid_signal(&s->current_cmd) && valid_signal(&s->yield_cmd) &&
           valid_signal(&s->v0_est) && valid_signal(&s->mass_est) && valid_signal(&s->bus_voltage) &&
           !s->bus_voltage.no_na && s->bus_voltage.lo >= 0;
}

/* One drop. y: the plant's initial state (n_state + 2: seat system, coil current, field), the final state out.
 * records: max_records x (10 + n_bodies) record rows; rows: max_ticks x ROW_WIDTH tick rows. */
int32_t mrs_fil_run(const mrs_fil_setup_t *s, const mrs_params_t *params, uint32_t params_crc, const mrs_lut_t *lut,
                    const mrs_fil_ticks_t *in, double *y, int32_t max_ticks, double *records, int32_t max_records,
                    double *rows, mrs_fil_result_t *result)
{
    if (s == NULL || params == NULL || lut == NULL || in == NULL || in->noise == NULL || y == NULL || records == NULL ||
        rows == NULL || result == NULL || max_ticks < 1 || max_records < 1 ||
        (in->sink_set != NULL && in->sink_raw == NULL) || !valid_setup(s)) {
        return FIL_BAD_ARGUMENT;
    }
    memset(result, 0, sizeof *result);
    mrs_node_t node;
    mrs_node_init(&node, params, params_crc, lut);
    const int32_t nb = s->n_bodies;
    const int32_t n = s->n_state; /* y[n]: coil current, y[n + 1]: field-equivalent current */
    const int32_t width = FIL_RECORD_FIXED + nb;
    double row[FIL_MAX_WIDTH];
    double t = 0.0;
    int32_t phase = 0;
    int32_t status = mrs_plant_outputs(s->plant[0], t, y, row);
    int32_t held[FIL_SIGNALS] = {0, 0, 0, 0};
    int32_t have_held[FIL_SIGNALS] = {0, 0, 0, 0};
    uint8_t counter_sensors = 0u, counter_aux = 0u, counter_vehicle = 0u;
    /* STATUS as the plant last received it (it is sent on every change, so it is this step's) */
    int32_t status_faults = 0, status_v0_source = 0;
    int64_t status_v0_raw = 0, status_mass_raw = 0;
    int32_t quiet = 0;
    int32_t k = 0;
    for (;;) {
        if (status != FIL_OK) {
            break;
        }
        if (k >= max_ticks) {
            status = FIL_FULL;
            break;
        }
        if (k == s->impact_tick) {
            phase = 1;
            if (s->set_body_velocity) {
                for (int32_t i = nb; i < 2 * nb; i++) {
                    y[i] = s->body_velocity_m_s;
                }
            }
            if (s->set_floor_velocity) {
                y[2 * nb + 1] = s->floor_velocity_m_s;
            }
            if (s->impact_changes) {
                status = mrs_plant_outputs(s->plant[1], t, y, row);
            }
        }
        /* the sensors: true value (ActuatedPlant.sensed), the noise, the raw codes (SensorReader.read) */
        const double truth[FIL_SIGNALS] = {row[3] + row[4] + row[5], row[1],
                                           row[FIL_RECORD_FIXED] + s->true_gravity_ms2, row[9]};
        int32_t raw[FIL_SIGNALS];
        int32_t tx[FIL_SIGNALS];
        double *out = rows + (size_t)k * (size_t)ROW_WIDTH;
        for (int32_t i = 0; i < FIL_SIGNALS; i++) {
            raw[i] =
                raw_of(&s->sensor[i], truth[i] + s->noise_scale[i] * in->noise[(size_t)k * FIL_SIGNALS + (size_t)i]);
            out[i] = firmware_reading(i, raw[i], &s->sensor[i]);
            tx[i] = raw[i];
            const uint32_t bit = 1u << (uint32_t)i;
            if (in->stuck != NULL && (in->stuck[k] & bit) != 0u) {
                if (have_held[i]) {
                    tx[i] = held[i];
                }
            } else {
                held[i] = raw[i];
                have_held[i] = 1;
            }
            if (in->nan != NULL && (in->nan[k] & bit) != 0u) {
                tx[i] = s->sensor[i].na;
            }
        }
        const uint32_t lost = in->lost != NULL ? in->lost[k] : 0u;
        const uint32_t corrupt = in->corrupt != NULL ? in->corrupt[k] : 0u;
        if (k % s->sensors_every == 0 && (lost & FIL_LOST_SENSORS) == 0u) {
            send_sensors(&node, tx, &counter_sensors, (corrupt & FIL_LOST_SENSORS) != 0u);
        }
        if (k % s->aux_every == 0 && (lost & FIL_LOST_AUX) == 0u) {
            const double bus_V = in->bus_voltage_V != NULL ? in->bus_voltage_V[k] : s->bus_voltage_V;
            send_aux(&node, tx[3], raw_of(&s->bus_voltage, bus_V), &counter_aux, (corrupt & FIL_LOST_AUX) != 0u);
        }
        if (s->send_vehicle && k < s->impact_tick && k % s->vehicle_every == 0 && (lost & FIL_LOST_VEHICLE) == 0u) {
            const int32_t sink =
                (in->sink_set != NULL && in->sink_set[k] != 0u) ? in->sink_raw[k] : s->vehicle_sink_raw;
            send_vehicle(&node, sink, s->vehicle_mass_raw, s->vehicle_flags, &counter_vehicle,
                         (corrupt & FIL_LOST_VEHICLE) != 0u);
        }
        /* the controller step, and what the plant reads of it */
        mrs_frame_t frames[MRS_NODE_MAX_OUT];
        const uint32_t written = mrs_node_step(&node, frames, MRS_NODE_MAX_OUT);
        int64_t duty_raw = 0, current_raw = 0, yield_raw = 0;
        int32_t mode = 0;
        for (uint32_t f = 0u; f < written; f++) {
            if (frames[f].id == MRS_CAN_STATUS_FRAME_ID) {
                struct mrs_can_status_t st;
                (void)mrs_can_status_unpack(&st, frames[f].data, MRS_CAN_FRAME_LENGTH);
                status_faults = (int32_t)st.faults;
                status_v0_source = (int32_t)st.v0_source;
                status_v0_raw = (int64_t)st.v0_est_m_s;
                status_mass_raw = (int64_t)st.mass_est_kg;
                result->tx_status++;
            } else if (frames[f].id == MRS_CAN_COMMAND_FRAME_ID) {
                struct mrs_can_command_t cmd;
                (void)mrs_can_command_unpack(&cmd, frames[f].data, MRS_CAN_FRAME_LENGTH);
                duty_raw = (int64_t)cmd.duty;
                current_raw = (int64_t)cmd.current_cmd_a;
                yield_raw = (int64_t)cmd.yield_cmd_n;
                mode = (int32_t)cmd.mode;
                result->tx_command++;
            }
        }
        const double duty = value_of(&s->duty, duty_raw);
        out[ROW_DUTY] = duty;
        out[ROW_CURRENT_CMD] = value_of(&s->current_cmd, current_raw);
        out[ROW_YIELD_CMD] = value_of(&s->yield_cmd, yield_raw);
        out[ROW_MODE] = (double)mode;
        out[ROW_FAULTS] = (double)status_faults;
        out[ROW_V0_EST] = value_of(&s->v0_est, status_v0_raw);
        out[ROW_V0_SOURCE] = (double)status_v0_source;
        out[ROW_MASS_EST] = value_of(&s->mass_est, status_mass_raw);
        out[ROW_FIELD] = y[n + 1];
        /* one tick of the plant with the duty held (ActuatedPlant.tick: NaN coasts, clipped to [-1, 1]), its
         * substep chosen for this tick as ActuatedPlant.tick chooses it (mrs_plant_control_tick's two calls) */
        const double held_duty = (duty == duty) ? (duty < -1.0 ? -1.0 : (duty > 1.0 ? 1.0 : duty)) : 0.0;
        int32_t substeps = 0, every = 0;
        double dt = 0.0;
        status = mrs_plant_substeps(s->plant[phase], y, held_duty, s->tick_s, s->record_interval_s,
                                    s->max_substep_s[phase], &substeps, &dt, &every, NULL);
        if (status != FIL_OK) {
            break;
        }
        const int32_t need = (substeps + every - 1) / every;
        if (result->n_records + need > max_records) {
            status = FIL_FULL;
            break;
        }
        int32_t written_rows = 0;
        status = mrs_plant_tick(s->plant[phase], &t, y, substeps, dt, held_duty, every,
                                records + (size_t)result->n_records * (size_t)width, need, &written_rows, row);
        result->n_records += written_rows;
        k++;
        result->n_ticks = k;
        if (k > s->impact_tick) {
            const double v_rel = y[nb] - y[2 * nb + 1];
            quiet = fabs(v_rel) < s->stopped_speed_m_s ? quiet + 1 : 0;
            const double after = (double)(k - s->impact_tick) * s->tick_s;
            if ((quiet >= s->quiet_ticks && after > s->pulse_end_s) || after >= s->max_after_s) {
                break;
            }
        }
    }
    mrs_node_stats_t stats;
    mrs_node_stats(&node, &stats);
    result->rx_frames = stats.rx_frames;
    result->rx_crc_errors = stats.rx_crc_errors;
    result->rx_lost = stats.rx_lost;
    result->status = status;
    return status;
}
