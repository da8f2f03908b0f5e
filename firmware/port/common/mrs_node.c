/* The CAN side of every port: frame checks, the generated codec, the core step and the transmit schedule
 * (see mrs_node.h). C99, float32 only, no heap, no recursion; host/mrseat/control/node.py mirrors it. */
#include "mrs_node.h"

#include <math.h>
#include <string.h>

#include "mrs_can_crc_gen.h"
#include "mrs_can_gen.h"

#define MRS_NODE_STD_ID_MAX 0x7FFu

/* "Not available" raw codes (DBC comments): the lowest raw value of a signed sensor signal, the highest of the
 * unsigned occupant mass and bus voltage. They decode to NaN, which the core faults on (or ignores, for
 * VEHICLE). */
#define MRS_NA_LOAD (-65536)
#define MRS_NA_I16 (-32768)
#define MRS_NA_MASS 65535u
#define MRS_NA_VBUS 4095u

/* Transmit ranges: the DBC design range of each signal (config/can/mrseat.dbc). */
#define MRS_DUTY_MAX 1.0f
#define MRS_CURRENT_CMD_MAX_A 10.0f
#define MRS_YIELD_CMD_MAX_N 131071.0f
#define MRS_V0_EST_MAX_M_S 60.0f
#define MRS_MASS_EST_MAX_KG 800.0f

/* NaN first (it fails every comparison and the codec would cast it: undefined), then lower, then upper. */
static float clamp_or_zero(float x, float lo, float hi)
{
    float v = x;
    if (!(v == v)) {
        v = 0.0f;
    }
    if (v < lo) {
        v = lo;
    }
    if (v > hi) {
        v = hi;
    }
    return v;
}

/* max(1, (uint32_t)(rate * 0.01 + 0.5)), with NaN, negative and huge rates kept out of the cast. */
static uint32_t status_period(float ctl_rate_hz)
{
    const float ticks = ctl_rate_hz * 0.01f + 0.5f;
    if (!(ticks >= 1.0f)) {
        return 1u;
    }
    if (ticks >= 4294967296.0f) {
        return 0xFFFFFFFFu;
    }
    return (uint32_t)ticks;
}

void mrs_node_init(mrs_node_t *n, const mrs_params_t *params, uint32_t params_crc, const mrs_lut_t *lut)
{
    if (n == NULL || params == NULL || lut == NULL) {
        return;
    }
    memset(n, 0, sizeof *n);
    mrs_init(&n->core, params, params_crc, lut);
    n->status_period_ticks = status_period(params->ctl_rate_hz);
}

static void decode_sensors(mrs_node_t *n, const uint8_t *data)
{
    struct mrs_can_sensors_t raw;
    memset(&raw, 0, sizeof raw);
    (void)mrs_can_sensors_unpack(&raw, data, MRS_CAN_FRAME_LENGTH);
    n->inputs.load_N = (raw.load_n == MRS_NA_LOAD) ? NAN : mrs_can_sensors_load_n_decode(raw.load_n);
    n->inputs.stroke_m = (raw.stroke_m == MRS_NA_I16) ? NAN : mrs_can_sensors_stroke_m_decode(raw.stroke_m);
    n->inputs.seat_accel_ms2 =
        (raw.seat_accel_ms2 == MRS_NA_I16) ? NAN : mrs_can_sensors_seat_accel_ms2_decode(raw.seat_accel_ms2);
    n->inputs.fresh = (uint8_t)(n->inputs.fresh | MRS_FRESH_SENSORS);
}

/* floor_accel_ms2 and status are not read by the core. */
static void decode_aux(mrs_node_t *n, const uint8_t *data)
{
    struct mrs_can_sensors_aux_t raw;
    memset(&raw, 0, sizeof raw);
    (void)mrs_can_sensors_aux_unpack(&raw, data, MRS_CAN_FRAME_LENGTH);
    n->inputs.coil_current_A =
        (raw.coil_current_a == MRS_NA_I16) ? NAN : mrs_can_sensors_aux_coil_current_a_decode(raw.coil_current_a);
    n->inputs.bus_voltage_V =
        (raw.bus_voltage_v == MRS_NA_VBUS) ? NAN : mrs_can_sensors_aux_bus_voltage_v_decode(raw.bus_voltage_v);
    n->inputs.fresh = (uint8_t)(n->inputs.fresh | MRS_FRESH_AUX);
}

/* arm_request is not read by the core (BOOT leaves for ARMED on valid sensors). */
static void decode_vehicle(mrs_node_t *n, const uint8_t *data)
{
    struct mrs_can_vehicle_t raw;
    memset(&raw, 0, sizeof raw);
    (void)mrs_can_vehicle_unpack(&raw, data, MRS_CAN_FRAME_LENGTH);
    n->inputs.sink_rate_m_s =
        (raw.sink_rate_m_s == MRS_NA_I16) ? NAN : mrs_can_vehicle_sink_rate_m_s_decode(raw.sink_rate_m_s);
    n->inputs.vehicle_mass_kg =
        (raw.occupant_mass_kg == MRS_NA_MASS) ? NAN : mrs_can_vehicle_occupant_mass_kg_decode(raw.occupant_mass_kg);
    n->inputs.vehicle_flags = (uint8_t)(((raw.sink_valid != 0u) ? MRS_VEH_SINK_VALID : 0u) |
                                        ((raw.mass_valid != 0u) ? MRS_VEH_MASS_VALID : 0u));
    n->inputs.fresh = (uint8_t)(n->inputs.fresh | MRS_FRESH_VEHICLE);
}

int mrs_node_receive(mrs_node_t *n, const mrs_frame_t *f)
{
    uint32_t tracker;
    uint8_t count;
    if (n == NULL || f == NULL) {
        return 0;
    }
    n->stats.rx_frames++;
    if (f->id > MRS_NODE_STD_ID_MAX || f->len != MRS_CAN_FRAME_LENGTH) {
        n->stats.rx_bad_length++;
        return 0;
    }
    switch (f->id) {
    case MRS_CAN_SYNC_FRAME_ID:
        tracker = MRS_NODE_RX_SYNC;
        break;
    case MRS_CAN_SENSORS_FRAME_ID:
        tracker = MRS_NODE_RX_SENSORS;
        break;
    case MRS_CAN_SENSORS_AUX_FRAME_ID:
        tracker = MRS_NODE_RX_AUX;
        break;
    case MRS_CAN_VEHICLE_FRAME_ID:
        tracker = MRS_NODE_RX_VEHICLE;
        break;
    default:
        /* other traffic of a shared bus, and our own COMMAND/STATUS */
        n->stats.rx_ignored++;
        return 0;
    }
    if (mrs_can_crc_ok(f->data) == 0) {
        n->stats.rx_crc_errors++;
        return 0;
    }
    /* a gap in the rolling counter is frames lost in between (mod 16: a burst of 16 goes unseen) */
    count = mrs_can_counter(f->data);
    if (n->rx_seen[tracker] != 0u) {
        n->stats.rx_lost += ((uint32_t)count - (uint32_t)n->rx_last[tracker] - 1u) & 0xFu;
    }
    n->rx_last[tracker] = count;
    n->rx_seen[tracker] = 1u;
    switch (tracker) {
    case MRS_NODE_RX_SENSORS:
        decode_sensors(n, f->data);
        break;
    case MRS_NODE_RX_AUX:
        decode_aux(n, f->data);
        break;
    case MRS_NODE_RX_VEHICLE:
        decode_vehicle(n, f->data);
        break;
    default:
        /* SYNC: its tick number is not used, only its arrival */
        return 1;
    }
    return 0;
}

static void write_command(mrs_node_t *n, const mrs_outputs_t *o, mrs_frame_t *frame)
{
    struct mrs_can_command_t cmd;
    memset(&cmd, 0, sizeof cmd);
    cmd.duty = mrs_can_command_duty_encode(clamp_or_zero(o->duty, -MRS_DUTY_MAX, MRS_DUTY_MAX));
    cmd.current_cmd_a = mrs_can_command_current_cmd_a_encode(
        clamp_or_zero(o->current_cmd_A, -MRS_CURRENT_CMD_MAX_A, MRS_CURRENT_CMD_MAX_A));
    cmd.mode = o->mode;
    cmd.yield_cmd_n = mrs_can_command_yield_cmd_n_encode(clamp_or_zero(o->yield_cmd_N, 0.0f, MRS_YIELD_CMD_MAX_N));
    cmd.counter = n->tx_command_counter;
    n->tx_command_counter = (uint8_t)((n->tx_command_counter + 1u) & 0xFu);
    memset(frame, 0, sizeof *frame);
    frame->id = MRS_CAN_COMMAND_FRAME_ID;
    frame->len = (uint8_t)MRS_CAN_COMMAND_LENGTH;
    (void)mrs_can_command_pack(frame->data, &cmd, sizeof frame->data);
    mrs_can_seal(frame->data);
    n->stats.tx_command++;
}

uint32_t mrs_node_step(mrs_node_t *n, mrs_frame_t *out, uint32_t max_out)
{
    mrs_outputs_t o;
    uint32_t written = 0u;
    uint16_t v0_raw;
    uint16_t mass_raw;
    int due;
    if (n == NULL || out == NULL) {
        return 0u;
    }
    memset(&o, 0, sizeof o);
    mrs_step(&n->core, &n->inputs, &o);
    n->duty = o.duty;
    /* the exact loss: a step without the message, once it has come (rx_seen: a valid frame was taken) */
    if (n->rx_seen[MRS_NODE_RX_SENSORS] != 0u && (n->inputs.fresh & MRS_FRESH_SENSORS) == 0u) {
        n->stats.sensors_missed++;
    }
    if (n->rx_seen[MRS_NODE_RX_AUX] != 0u && (n->inputs.fresh & MRS_FRESH_AUX) == 0u) {
        n->stats.aux_missed++;
    }
    n->inputs.fresh = 0u;
    n->stats.steps++;

    /* STATUS: first step, any change of what it carries, and at least every status_period_ticks */
    v0_raw = mrs_can_status_v0_est_m_s_encode(clamp_or_zero(o.v0_est_m_s, 0.0f, MRS_V0_EST_MAX_M_S));
    mass_raw = mrs_can_status_mass_est_kg_encode(clamp_or_zero(o.mass_est_kg, 0.0f, MRS_MASS_EST_MAX_KG));
    due = n->status_sent == 0u || o.mode != n->status_mode || o.scheme != n->status_scheme ||
          o.v0_source != n->status_v0_source || o.faults != n->status_faults || v0_raw != n->status_v0_raw ||
          mass_raw != n->status_mass_raw || (n->stats.steps - n->status_step) >= n->status_period_ticks;
    /* STATUS goes first, so COMMAND, the last frame of a step, tells the bench the step is complete */
    if (due && max_out >= 2u) {
        struct mrs_can_status_t st;
        mrs_frame_t *frame = &out[written];
        memset(&st, 0, sizeof st);
        st.mode = o.mode;
        st.scheme = o.scheme;
        st.v0_source = o.v0_source;
        st.faults = o.faults;
        st.v0_est_m_s = v0_raw;
        st.mass_est_kg = mass_raw;
        st.counter = n->tx_status_counter;
        n->tx_status_counter = (uint8_t)((n->tx_status_counter + 1u) & 0xFu);
        memset(frame, 0, sizeof *frame);
        frame->id = MRS_CAN_STATUS_FRAME_ID;
        frame->len = (uint8_t)MRS_CAN_STATUS_LENGTH;
        (void)mrs_can_status_pack(frame->data, &st, sizeof frame->data);
        mrs_can_seal(frame->data);
        n->stats.tx_status++;
        n->status_sent = 1u;
        n->status_mode = o.mode;
        n->status_scheme = o.scheme;
        n->status_v0_source = o.v0_source;
        n->status_faults = o.faults;
        n->status_v0_raw = v0_raw;
        n->status_mass_raw = mass_raw;
        n->status_step = n->stats.steps;
        written++;
    }
    if (written < max_out) {
        write_command(n, &o, &out[written]);
        written++;
    }
    return written;
}

void mrs_node_stats(const mrs_node_t *n, mrs_node_stats_t *stats)
{
    if (n == NULL || stats == NULL) {
        return;
    }
    *stats = n->stats;
}

void mrs_node_restart(mrs_node_t *n, const mrs_params_t *params, uint32_t params_crc, const mrs_lut_t *lut,
                      uint16_t bits)
{
    uint16_t latched;
    if (n == NULL || params == NULL || lut == NULL) {
        return;
    }
    latched = (uint16_t)(n->core.faults & MRS_NODE_DRIVER_LATCH);
    mrs_node_init(n, params, params_crc, lut);
    if ((latched | bits) != 0u) {
        mrs_flag_faults(&n->core, (uint16_t)(latched | bits));
    }
}
