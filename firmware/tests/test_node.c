/* Unit tests of the CAN node (firmware/port/common/mrs_node.c): frame checks (CRC, length, id), the
 * rolling-counter gaps and the exact missed-step counts, the "not available" codes, SYNC, the COMMAND/STATUS
 * schedule, the driver latch across a restart, NULL safety.
 * Built and run by `make -C firmware host-tests` under AddressSanitizer + UndefinedBehaviorSanitizer. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "mrs_can_crc_gen.h"
#include "mrs_can_gen.h"
#include "mrs_core.h"
#include "mrs_node.h"
#include "mrs_test.h"

#define REST_LOAD_N 1068.0f

/* ------------------------------------------------------------------ helpers */

static mrs_node_t node;      /* static: mrs_node_t holds the whole core state */
static mrs_node_t reference; /* a second node fed the same frames */

static void init_node(mrs_node_t *n)
{
    mrs_params_t p;
    mrs_params_defaults(&p);
    mrs_node_init(n, &p, mrs_params_crc(&p), &MRS_LUT);
}

static mrs_frame_t sensors_raw(int32_t load_raw, int16_t stroke_raw, int16_t accel_raw, uint8_t counter)
{
    struct mrs_can_sensors_t m;
    mrs_frame_t f;
    memset(&m, 0, sizeof m);
    memset(&f, 0, sizeof f);
    m.load_n = load_raw;
    m.stroke_m = stroke_raw;
    m.seat_accel_ms2 = accel_raw;
    m.counter = counter;
    f.id = MRS_CAN_SENSORS_FRAME_ID;
    f.len = 8u;
    (void)mrs_can_sensors_pack(f.data, &m, sizeof f.data);
    mrs_can_seal(f.data);
    return f;
}

/* The seat at rest: 1068 N, no stroke, +1 g. */
static mrs_frame_t sensors_rest(uint8_t counter)
{
    return sensors_raw(mrs_can_sensors_load_n_encode(REST_LOAD_N), 0, mrs_can_sensors_seat_accel_ms2_encode(MRS_G_MS2),
                       counter);
}

#define VBUS_RAW_NOMINAL 1400u /* 70 V at 0.05 V per bit */

static mrs_frame_t aux_raw_vbus(int16_t current_raw, uint16_t vbus_raw, uint8_t counter)
{
    struct mrs_can_sensors_aux_t m;
    mrs_frame_t f;
    memset(&m, 0, sizeof m);
    memset(&f, 0, sizeof f);
    m.coil_current_a = current_raw;
    m.bus_voltage_v = vbus_raw;
    m.status = 0x3Fu;
    m.counter = counter;
    f.id = MRS_CAN_SENSORS_AUX_FRAME_ID;
    f.len = 8u;
    (void)mrs_can_sensors_aux_pack(f.data, &m, sizeof f.data);
    mrs_can_seal(f.data);
    return f;
}

static mrs_frame_t aux_raw(int16_t current_raw, uint8_t counter)
{
    return aux_raw_vbus(current_raw, VBUS_RAW_NOMINAL, counter);
}

static mrs_frame_t vehicle_raw(int16_t sink_raw, uint16_t mass_raw, uint8_t sink_valid, uint8_t mass_valid,
                               uint8_t counter)
{
    struct mrs_can_vehicle_t m;
    mrs_frame_t f;
    memset(&m, 0, sizeof m);
    memset(&f, 0, sizeof f);
    m.sink_rate_m_s = sink_raw;
    m.occupant_mass_kg = mass_raw;
    m.sink_valid = sink_valid;
    m.mass_valid = mass_valid;
    m.counter = counter;
    f.id = MRS_CAN_VEHICLE_FRAME_ID;
    f.len = 8u;
    (void)mrs_can_vehicle_pack(f.data, &m, sizeof f.data);
    mrs_can_seal(f.data);
    return f;
}

static mrs_frame_t sync_frame(uint16_t tick, uint8_t counter)
{
    struct mrs_can_sync_t m;
    mrs_frame_t f;
    memset(&m, 0, sizeof m);
    memset(&f, 0, sizeof f);
    m.tick = tick;
    m.counter = counter;
    f.id = MRS_CAN_SYNC_FRAME_ID;
    f.len = 8u;
    (void)mrs_can_sync_pack(f.data, &m, sizeof f.data);
    mrs_can_seal(f.data);
    return f;
}

static mrs_node_stats_t stats_of(const mrs_node_t *n)
{
    mrs_node_stats_t s;
    memset(&s, 0xA5, sizeof s);
    mrs_node_stats(n, &s);
    return s;
}

/* One lockstep tick at rest: AUX, SENSORS, SYNC (counters k mod 16), then the step. */
static uint32_t rest_tick(mrs_node_t *n, uint32_t k, mrs_frame_t *out, uint32_t max_out)
{
    const uint8_t c = (uint8_t)(k & 0xFu);
    mrs_frame_t f = aux_raw(0, c);
    (void)mrs_node_receive(n, &f);
    f = sensors_rest(c);
    (void)mrs_node_receive(n, &f);
    f = sync_frame((uint16_t)k, c);
    CHECK(mrs_node_receive(n, &f) == 1);
    return mrs_node_step(n, out, max_out);
}

static int is_nan(float x)
{
    return !(x == x);
}

/* ------------------------------------------------------------------ tests */

static void test_init(void)
{
    mrs_node_stats_t s;
    init_node(&node);
    s = stats_of(&node);
    CHECK_EQ_U(s.rx_frames, 0u);
    CHECK_EQ_U(s.steps, 0u);
    CHECK_EQ_U(s.tx_command, 0u);
    CHECK_EQ_U(node.inputs.fresh, 0u);
    CHECK(node.inputs.load_N == 0.0f && node.inputs.vehicle_mass_kg == 0.0f);
    CHECK_EQ_U(node.status_period_ticks, 20u); /* 2000 Hz default: every 10 ms */
    CHECK_EQ_U(node.core.mode, MRS_MODE_BOOT);
    CHECK_EQ_U(node.core.faults, 0u);
}

static void test_status_period_from_rate(void)
{
    mrs_params_t p;
    mrs_params_defaults(&p);
    p.ctl_rate_hz = 1000.0f;
    mrs_node_init(&node, &p, mrs_params_crc(&p), &MRS_LUT);
    CHECK_EQ_U(node.status_period_ticks, 10u);
    p.ctl_rate_hz = 30.0f; /* out of range: the core faults, STATUS still every 0.3 + 0.5 -> 1 tick */
    mrs_node_init(&node, &p, mrs_params_crc(&p), &MRS_LUT);
    CHECK_EQ_U(node.status_period_ticks, 1u);
    CHECK(node.core.faults & MRS_FAULT_PARAM);
    p.ctl_rate_hz = NAN; /* no cast of NaN (UBSan float-cast-overflow would abort) */
    mrs_node_init(&node, &p, mrs_params_crc(&p), &MRS_LUT);
    CHECK_EQ_U(node.status_period_ticks, 1u);
    p.ctl_rate_hz = 1e30f;
    mrs_node_init(&node, &p, mrs_params_crc(&p), &MRS_LUT);
    CHECK_EQ_U(node.status_period_ticks, 0xFFFFFFFFu);
}

static void test_crc_error_is_counted_and_dropped(void)
{
    mrs_frame_t f;
    mrs_node_stats_t s;
    init_node(&node);
    f = sensors_rest(0u);
    f.data[7] = (uint8_t)(f.data[7] ^ 0x01u);
    CHECK(mrs_node_receive(&node, &f) == 0);
    f = sensors_rest(1u);
    f.data[0] = (uint8_t)(f.data[0] ^ 0x80u); /* a flipped payload bit */
    CHECK(mrs_node_receive(&node, &f) == 0);
    f = sync_frame(1u, 0u);
    f.data[7] = (uint8_t)(f.data[7] + 1u);
    CHECK(mrs_node_receive(&node, &f) == 0); /* a corrupted SYNC does not step */
    s = stats_of(&node);
    CHECK_EQ_U(s.rx_frames, 3u);
    CHECK_EQ_U(s.rx_crc_errors, 3u);
    CHECK_EQ_U(s.rx_lost, 0u);
    CHECK_EQ_U(node.inputs.fresh, 0u);
    CHECK(node.inputs.load_N == 0.0f);
    CHECK_EQ_U(node.rx_seen[MRS_NODE_RX_SENSORS], 0u); /* a dropped frame does not count for the counter check */
}

static void test_bad_length_and_flags(void)
{
    mrs_frame_t f;
    mrs_node_stats_t s;
    init_node(&node);
    f = sensors_rest(0u);
    f.len = 7u;
    CHECK(mrs_node_receive(&node, &f) == 0);
    f.len = 9u;
    CHECK(mrs_node_receive(&node, &f) == 0);
    f.len = 8u;
    f.id = MRS_CAN_SENSORS_FRAME_ID | 0x80000000u; /* CAN_EFF_FLAG: an extended id */
    CHECK(mrs_node_receive(&node, &f) == 0);
    f.id = MRS_CAN_SENSORS_FRAME_ID | 0x40000000u; /* CAN_RTR_FLAG */
    CHECK(mrs_node_receive(&node, &f) == 0);
    f.id = 0x800u;
    CHECK(mrs_node_receive(&node, &f) == 0);
    s = stats_of(&node);
    CHECK_EQ_U(s.rx_frames, 5u);
    CHECK_EQ_U(s.rx_bad_length, 5u);
    CHECK_EQ_U(s.rx_crc_errors, 0u);
    CHECK_EQ_U(node.inputs.fresh, 0u);
}

static void test_unknown_id_is_ignored(void)
{
    mrs_frame_t f;
    mrs_node_stats_t s;
    init_node(&node);
    f = sensors_rest(0u);
    f.id = 0x123u;
    CHECK(mrs_node_receive(&node, &f) == 0);
    f.id = MRS_CAN_COMMAND_FRAME_ID; /* our own traffic */
    CHECK(mrs_node_receive(&node, &f) == 0);
    f.id = MRS_CAN_STATUS_FRAME_ID;
    CHECK(mrs_node_receive(&node, &f) == 0);
    f.id = 0x7FFu;
    f.data[7] = (uint8_t)(f.data[7] ^ 0xFFu); /* the id is looked at before the CRC */
    CHECK(mrs_node_receive(&node, &f) == 0);
    s = stats_of(&node);
    CHECK_EQ_U(s.rx_frames, 4u);
    CHECK_EQ_U(s.rx_ignored, 4u);
    CHECK_EQ_U(s.rx_crc_errors, 0u);
    CHECK_EQ_U(node.inputs.fresh, 0u);
}

static void test_counter_gaps(void)
{
    static const uint8_t counters[] = {14u, 15u, 0u, 3u, 7u, 8u};
    static const uint32_t lost_after[] = {0u, 0u, 0u, 2u, 5u, 5u};
    mrs_frame_t f;
    size_t k;
    init_node(&node);
    for (k = 0u; k < sizeof counters; k++) {
        f = sensors_rest(counters[k]);
        CHECK(mrs_node_receive(&node, &f) == 0);
        CHECK_EQ_U(stats_of(&node).rx_lost, lost_after[k]);
    }
    /* 15 -> 0 wraps without loss; 0 -> 3 lost 1, 2; 3 -> 7 lost 4, 5, 6 */
    /* each message has its own tracker: the first SYNC, AUX and VEHICLE frames lose nothing */
    f = sync_frame(0u, 9u);
    CHECK(mrs_node_receive(&node, &f) == 1);
    f = aux_raw(0, 2u);
    (void)mrs_node_receive(&node, &f);
    f = vehicle_raw(0, 4000u, 0u, 1u, 5u);
    (void)mrs_node_receive(&node, &f);
    CHECK_EQ_U(stats_of(&node).rx_lost, 5u);
    f = sync_frame(1u, 9u); /* the same counter again: 15 frames lost (mod 16) */
    CHECK(mrs_node_receive(&node, &f) == 1);
    CHECK_EQ_U(stats_of(&node).rx_lost, 20u);
    f = aux_raw(0, 3u);
    (void)mrs_node_receive(&node, &f);
    f = vehicle_raw(0, 4000u, 0u, 1u, 4u); /* 5 -> 4: 14 lost */
    (void)mrs_node_receive(&node, &f);
    CHECK_EQ_U(stats_of(&node).rx_lost, 34u);
    CHECK_EQ_U(stats_of(&node).rx_frames, 12u);
}

static void test_decode_and_fresh(void)
{
    mrs_frame_t f;
    init_node(&node);
    f = sensors_raw(-1234, 1500, 400, 0u);
    CHECK(mrs_node_receive(&node, &f) == 0);
    CHECK(node.inputs.load_N == mrs_can_sensors_load_n_decode(-1234));
    CHECK(node.inputs.stroke_m == mrs_can_sensors_stroke_m_decode(1500));
    CHECK(node.inputs.seat_accel_ms2 == mrs_can_sensors_seat_accel_ms2_decode(400));
    CHECK_EQ_U(node.inputs.fresh, MRS_FRESH_SENSORS);
    f = aux_raw(-2500, 0u);
    CHECK(mrs_node_receive(&node, &f) == 0);
    CHECK(node.inputs.coil_current_A == mrs_can_sensors_aux_coil_current_a_decode(-2500));
    CHECK_EQ_U(node.inputs.fresh, MRS_FRESH_SENSORS | MRS_FRESH_AUX);
    f = vehicle_raw(2500, 4000u, 1u, 0u, 0u);
    CHECK(mrs_node_receive(&node, &f) == 0);
    CHECK(node.inputs.sink_rate_m_s == mrs_can_vehicle_sink_rate_m_s_decode(2500));
    CHECK(node.inputs.vehicle_mass_kg == mrs_can_vehicle_occupant_mass_kg_decode(4000u));
    CHECK_EQ_U(node.inputs.vehicle_flags, MRS_VEH_SINK_VALID);
    CHECK_EQ_U(node.inputs.fresh, MRS_FRESH_SENSORS | MRS_FRESH_AUX | MRS_FRESH_VEHICLE);
    f = vehicle_raw(2500, 4000u, 0u, 1u, 1u);
    (void)mrs_node_receive(&node, &f);
    CHECK_EQ_U(node.inputs.vehicle_flags, MRS_VEH_MASS_VALID);
    f = vehicle_raw(2500, 4000u, 1u, 1u, 2u);
    (void)mrs_node_receive(&node, &f);
    CHECK_EQ_U(node.inputs.vehicle_flags, MRS_VEH_SINK_VALID | MRS_VEH_MASS_VALID);
    /* a step clears fresh and keeps the values until a later frame overwrites them */
    {
        mrs_frame_t out[2];
        (void)mrs_node_step(&node, out, 2u);
    }
    CHECK_EQ_U(node.inputs.fresh, 0u);
    CHECK(node.inputs.load_N == -1234.0f);
    CHECK(node.inputs.coil_current_A == mrs_can_sensors_aux_coil_current_a_decode(-2500));
}

static void test_not_available_decodes_to_nan_and_faults(void)
{
    mrs_frame_t f;
    mrs_frame_t out[2];
    const int16_t accel = mrs_can_sensors_seat_accel_ms2_encode(MRS_G_MS2);
    const int32_t load = mrs_can_sensors_load_n_encode(REST_LOAD_N);

    init_node(&node);
    f = sensors_raw(-65536, 0, accel, 0u);
    (void)mrs_node_receive(&node, &f);
    CHECK(is_nan(node.inputs.load_N));
    CHECK(!is_nan(node.inputs.stroke_m) && !is_nan(node.inputs.seat_accel_ms2));
    (void)mrs_node_step(&node, out, 2u);
    CHECK_EQ_U(node.core.faults & MRS_FAULT_LOAD, MRS_FAULT_LOAD);
    CHECK_EQ_U(node.core.mode, MRS_MODE_FAULT);
    f = sensors_raw(-65535, 0, accel, 1u); /* one above: a (very negative) reading, not NaN */
    (void)mrs_node_receive(&node, &f);
    CHECK(node.inputs.load_N == -65535.0f);

    init_node(&node);
    f = sensors_raw(load, -32768, accel, 0u);
    (void)mrs_node_receive(&node, &f);
    CHECK(is_nan(node.inputs.stroke_m));
    (void)mrs_node_step(&node, out, 2u);
    CHECK_EQ_U(node.core.faults, MRS_FAULT_STROKE);
    CHECK_EQ_U(node.core.mode, MRS_MODE_FAULT);

    init_node(&node);
    f = sensors_raw(load, 0, -32768, 0u);
    (void)mrs_node_receive(&node, &f);
    CHECK(is_nan(node.inputs.seat_accel_ms2));
    (void)mrs_node_step(&node, out, 2u);
    CHECK_EQ_U(node.core.faults, MRS_FAULT_ACCEL);

    init_node(&node);
    f = sensors_rest(0u);
    (void)mrs_node_receive(&node, &f);
    f = aux_raw(-32768, 0u);
    (void)mrs_node_receive(&node, &f);
    CHECK(is_nan(node.inputs.coil_current_A));
    (void)mrs_node_step(&node, out, 2u);
    CHECK_EQ_U(node.core.faults, MRS_FAULT_CURRENT);
    CHECK_EQ_U(node.core.mode, MRS_MODE_FAULT);

    /* VEHICLE: NaN with its valid bit is a VEHICLE fault (data ignored, the device keeps working) */
    init_node(&node);
    f = sensors_rest(0u);
    (void)mrs_node_receive(&node, &f);
    f = aux_raw(0, 0u);
    (void)mrs_node_receive(&node, &f);
    f = vehicle_raw(-32768, 4000u, 1u, 1u, 0u);
    (void)mrs_node_receive(&node, &f);
    CHECK(is_nan(node.inputs.sink_rate_m_s));
    CHECK(!is_nan(node.inputs.vehicle_mass_kg));
    (void)mrs_node_step(&node, out, 2u);
    CHECK_EQ_U(node.core.faults, MRS_FAULT_VEHICLE);
    CHECK_EQ_U(node.core.mode, MRS_MODE_ARMED);

    init_node(&node);
    f = sensors_rest(0u);
    (void)mrs_node_receive(&node, &f);
    f = aux_raw(0, 0u);
    (void)mrs_node_receive(&node, &f);
    f = vehicle_raw(1000, 65535u, 1u, 1u, 0u);
    (void)mrs_node_receive(&node, &f);
    CHECK(is_nan(node.inputs.vehicle_mass_kg));
    CHECK(!is_nan(node.inputs.sink_rate_m_s));
    (void)mrs_node_step(&node, out, 2u);
    CHECK_EQ_U(node.core.faults, MRS_FAULT_VEHICLE);
    f = vehicle_raw(1000, 65534u, 0u, 0u, 1u); /* one below is a value (out of the core's range) */
    (void)mrs_node_receive(&node, &f);
    CHECK(node.inputs.vehicle_mass_kg == mrs_can_vehicle_occupant_mass_kg_decode(65534u));

    /* bus voltage: raw 4095 is not available (NaN): SUPPLY, not critical; 1400 is 70 V exactly; 4094 a value */
    init_node(&node);
    f = sensors_rest(0u);
    (void)mrs_node_receive(&node, &f);
    f = aux_raw_vbus(0, 4095u, 0u);
    (void)mrs_node_receive(&node, &f);
    CHECK(is_nan(node.inputs.bus_voltage_V));
    (void)mrs_node_step(&node, out, 2u);
    CHECK_EQ_U(node.core.faults, MRS_FAULT_SUPPLY);
    CHECK_EQ_U(node.core.mode, MRS_MODE_ARMED);
    f = aux_raw_vbus(0, VBUS_RAW_NOMINAL, 1u);
    (void)mrs_node_receive(&node, &f);
    CHECK(node.inputs.bus_voltage_V == 70.0f);
    f = aux_raw_vbus(0, 4094u, 2u);
    (void)mrs_node_receive(&node, &f);
    CHECK(node.inputs.bus_voltage_V == mrs_can_sensors_aux_bus_voltage_v_decode(4094u));
}

static void test_sync_returns_one(void)
{
    mrs_frame_t f;
    init_node(&node);
    f = sync_frame(0xBEEFu, 0u);
    CHECK(mrs_node_receive(&node, &f) == 1);
    CHECK_EQ_U(node.inputs.fresh, 0u); /* SYNC is not an input */
    f = sensors_rest(0u);
    CHECK(mrs_node_receive(&node, &f) == 0);
    f = aux_raw(0, 0u);
    CHECK(mrs_node_receive(&node, &f) == 0);
    f = vehicle_raw(0, 4000u, 0u, 0u, 0u);
    CHECK(mrs_node_receive(&node, &f) == 0);
    CHECK_EQ_U(node.core.mode, MRS_MODE_BOOT); /* receiving never steps */
    CHECK_EQ_U(stats_of(&node).steps, 0u);
}

/* COMMAND: valid CRC, counter +1 mod 16, fields = the core's outputs through the encoder. */
static void test_step_writes_command(void)
{
    mrs_frame_t out[2];
    mrs_params_t p;
    mrs_state_t core;
    mrs_inputs_t in;
    mrs_outputs_t o;
    uint32_t k;
    init_node(&node);
    mrs_params_defaults(&p);
    mrs_init(&core, &p, mrs_params_crc(&p), &MRS_LUT);
    memset(&in, 0, sizeof in);
    in.load_N = mrs_can_sensors_load_n_decode(mrs_can_sensors_load_n_encode(REST_LOAD_N));
    in.seat_accel_ms2 = mrs_can_sensors_seat_accel_ms2_decode(mrs_can_sensors_seat_accel_ms2_encode(MRS_G_MS2));
    in.coil_current_A = 0.0f;
    in.bus_voltage_V = mrs_can_sensors_aux_bus_voltage_v_decode(VBUS_RAW_NOMINAL);
    for (k = 0u; k < 40u; k++) {
        struct mrs_can_command_t cmd;
        const uint32_t count = rest_tick(&node, k, out, 2u);
        in.fresh = (uint8_t)(MRS_FRESH_SENSORS | MRS_FRESH_AUX);
        mrs_step(&core, &in, &o);
        CHECK(count >= 1u);
        CHECK_EQ_U(out[count - 1u].id, MRS_CAN_COMMAND_FRAME_ID); /* COMMAND is the last frame */
        CHECK_EQ_U(out[count - 1u].len, 8u);
        CHECK(mrs_can_crc_ok(out[count - 1u].data) == 1);
        CHECK_EQ_U(mrs_can_counter(out[count - 1u].data), k & 0xFu);
        CHECK(mrs_can_command_unpack(&cmd, out[count - 1u].data, 8u) == 0);
        CHECK_EQ_U(cmd.mode, o.mode);
        CHECK(cmd.duty == mrs_can_command_duty_encode(o.duty));
        CHECK(cmd.current_cmd_a == mrs_can_command_current_cmd_a_encode(o.current_cmd_A));
        CHECK_EQ_U(cmd.yield_cmd_n, mrs_can_command_yield_cmd_n_encode(o.yield_cmd_N));
        CHECK_EQ_U(cmd.counter, k & 0xFu);
    }
    CHECK_EQ_U(node.core.mode, MRS_MODE_ARMED);
    CHECK_EQ_U(stats_of(&node).tx_command, 40u);
    CHECK_EQ_U(stats_of(&node).steps, 40u);
    CHECK(memcmp(&node.core, &core, sizeof core) == 0); /* the node's core saw exactly the decoded inputs */
}

/* STATUS: on the first step, on any change of its fields, and every status_period_ticks. */
static void test_status_schedule(void)
{
    mrs_frame_t out[2];
    mrs_frame_t f;
    struct mrs_can_status_t st;
    uint32_t k;
    uint32_t count;
    uint32_t status_count = 0u;
    init_node(&node);
    count = rest_tick(&node, 0u, out, 2u);
    CHECK_EQ_U(count, 2u);
    CHECK_EQ_U(out[0].id, MRS_CAN_STATUS_FRAME_ID); /* STATUS first, COMMAND last */
    CHECK_EQ_U(out[1].id, MRS_CAN_COMMAND_FRAME_ID);
    CHECK_EQ_U(out[0].len, 8u);
    CHECK(mrs_can_crc_ok(out[0].data) == 1);
    CHECK(mrs_can_status_unpack(&st, out[0].data, 8u) == 0);
    CHECK_EQ_U(st.mode, MRS_MODE_ARMED);
    CHECK_EQ_U(st.scheme, node.core.scheme);
    CHECK_EQ_U(st.faults, 0u);
    CHECK_EQ_U(st.counter, 0u);
    /* steady: the next at step 1 + 20, 41, ... */
    for (k = 1u; k < 61u; k++) {
        count = rest_tick(&node, k, out, 2u);
        if (k == 20u || k == 40u || k == 60u) {
            CHECK_EQ_U(count, 2u);
            CHECK_EQ_U(out[0].id, MRS_CAN_STATUS_FRAME_ID);
            CHECK(mrs_can_crc_ok(out[0].data) == 1);
            status_count++;
            CHECK_EQ_U(mrs_can_counter(out[0].data), status_count);
        } else {
            CHECK_EQ_U(count, 1u);
        }
    }
    CHECK_EQ_U(stats_of(&node).tx_status, 4u);
    /* a change (a sensor fault: mode and faults) is sent at once, and the period restarts from there */
    for (k = 61u; k < 61u + 21u; k++) {
        const uint8_t c = (uint8_t)(k & 0xFu);
        f = aux_raw(2000, c); /* the coil carries the 2 A fallback (reading 0 A under it would be an open coil) */
        (void)mrs_node_receive(&node, &f);
        f = sensors_raw(-65536, 0, 0, c); /* load not available, every tick */
        (void)mrs_node_receive(&node, &f);
        count = mrs_node_step(&node, out, 2u);
        if (k == 61u) {
            CHECK_EQ_U(count, 2u);
            CHECK(mrs_can_status_unpack(&st, out[0].data, 8u) == 0);
            CHECK_EQ_U(st.mode, MRS_MODE_FAULT);
            CHECK_EQ_U(st.faults, MRS_FAULT_LOAD);
        } else {
            CHECK_EQ_U(count, (k == 81u) ? 2u : 1u);
        }
    }
    CHECK_EQ_U(stats_of(&node).tx_status, 6u);
}

static void test_max_out_defers_status(void)
{
    mrs_frame_t out[2];
    uint32_t k;
    init_node(&node);
    memset(out, 0, sizeof out);
    CHECK_EQ_U(rest_tick(&node, 0u, out, 1u), 1u); /* STATUS due (first step) but no room */
    CHECK_EQ_U(out[0].id, MRS_CAN_COMMAND_FRAME_ID);
    CHECK_EQ_U(out[1].id, 0u); /* nothing written past max_out */
    CHECK_EQ_U(stats_of(&node).tx_status, 0u);
    CHECK_EQ_U(rest_tick(&node, 1u, out, 1u), 1u);
    CHECK_EQ_U(rest_tick(&node, 2u, out, 2u), 2u); /* still due: sent with the next room */
    CHECK_EQ_U(out[0].id, MRS_CAN_STATUS_FRAME_ID);
    CHECK_EQ_U(mrs_can_counter(out[0].data), 0u);
    CHECK_EQ_U(out[1].id, MRS_CAN_COMMAND_FRAME_ID);
    CHECK_EQ_U(stats_of(&node).tx_status, 1u);
    CHECK_EQ_U(rest_tick(&node, 3u, out, 2u), 1u); /* not due again until step 3 + 20 */
    /* max_out 0: the core steps, nothing is written, the COMMAND counter does not advance */
    CHECK_EQ_U(rest_tick(&node, 4u, out, 0u), 0u);
    CHECK_EQ_U(stats_of(&node).steps, 5u);
    CHECK_EQ_U(stats_of(&node).tx_command, 4u);
    CHECK_EQ_U(rest_tick(&node, 5u, out, 2u), 1u);
    CHECK_EQ_U(mrs_can_counter(out[0].data), 4u);
    /* a period STATUS deferred stays due */
    for (k = 6u; k < 22u; k++) {
        (void)rest_tick(&node, k, out, 2u);
    }
    CHECK_EQ_U(rest_tick(&node, 22u, out, 1u), 1u); /* step 23 = 3 + 20: due, no room */
    CHECK_EQ_U(rest_tick(&node, 23u, out, 2u), 2u);
    CHECK_EQ_U(stats_of(&node).tx_status, 2u);
}

/* The encoders at the clamp bounds: the top of each STATUS field, without wrap. */
static void test_encoder_bounds(void)
{
    CHECK_EQ_U(mrs_can_status_v0_est_m_s_encode(60.0f), 30000u); /* the node clamps to the DBC range */
    CHECK_EQ_U(mrs_can_status_mass_est_kg_encode(800.0f), 8000u);
    CHECK(mrs_can_command_duty_encode(1.0f) == 10000);
    CHECK(mrs_can_command_duty_encode(-1.0f) == -10000);
    CHECK(mrs_can_command_current_cmd_a_encode(-10.0f) == -10000);
    CHECK_EQ_U(mrs_can_command_yield_cmd_n_encode(131071.0f), 131071u);
}

/* Two nodes fed the same frames stay identical, byte for byte (no hidden state). */
static void test_repeatable(void)
{
    mrs_frame_t a[2];
    mrs_frame_t b[2];
    uint32_t k;
    init_node(&node);
    init_node(&reference);
    for (k = 0u; k < 100u; k++) {
        const uint32_t na = rest_tick(&node, k, a, 2u);
        const uint32_t nb = rest_tick(&reference, k, b, 2u);
        CHECK_EQ_U(na, nb);
        CHECK(memcmp(a, b, sizeof(mrs_frame_t) * na) == 0);
    }
    CHECK(memcmp(&node, &reference, sizeof node) == 0);
}

/* The exact loss: sensors_missed / aux_missed count the steps without the message once it has come, where the
 * 4-bit counters see a 40-frame gap as 8. */
static void test_missed_counts_are_exact(void)
{
    mrs_frame_t out[2];
    mrs_frame_t f;
    mrs_node_stats_t s;
    uint32_t k;
    init_node(&node);
    for (k = 0u; k < 3u; k++) { /* SYNC alone before any SENSORS: nothing has come, nothing is missed */
        f = sync_frame((uint16_t)k, (uint8_t)k);
        CHECK(mrs_node_receive(&node, &f) == 1);
        (void)mrs_node_step(&node, out, 2u);
    }
    s = stats_of(&node);
    CHECK_EQ_U(s.sensors_missed, 0u);
    CHECK_EQ_U(s.aux_missed, 0u);
    for (k = 3u; k < 43u; k++) { /* every tick complete */
        (void)rest_tick(&node, k, out, 2u);
    }
    s = stats_of(&node);
    CHECK_EQ_U(s.sensors_missed, 0u);
    CHECK_EQ_U(s.aux_missed, 0u);
    for (k = 43u; k < 83u; k++) { /* 40 ticks of SYNC only: the sensor frames lost on the bus */
        f = sync_frame((uint16_t)k, (uint8_t)(k & 0xFu));
        CHECK(mrs_node_receive(&node, &f) == 1);
        (void)mrs_node_step(&node, out, 2u);
    }
    (void)rest_tick(&node, 83u, out, 2u);
    s = stats_of(&node);
    CHECK_EQ_U(s.sensors_missed, 40u);
    CHECK_EQ_U(s.aux_missed, 40u);
    CHECK_EQ_U(s.rx_lost, 16u); /* 40 mod 16 = 8 for SENSORS and for SENSORS_AUX: why the exact count exists */
    CHECK_EQ_U(s.steps, 84u);
    /* SENSORS_AUX alone missing: only aux_missed counts */
    f = sensors_rest(4u);
    (void)mrs_node_receive(&node, &f);
    f = sync_frame(84u, 4u);
    CHECK(mrs_node_receive(&node, &f) == 1);
    (void)mrs_node_step(&node, out, 2u);
    s = stats_of(&node);
    CHECK_EQ_U(s.sensors_missed, 40u);
    CHECK_EQ_U(s.aux_missed, 41u);
    init_node(&node); /* a re-init starts them again */
    CHECK_EQ_U(stats_of(&node).sensors_missed, 0u);
}

/* A driver fault survives mrs_node_restart (a PARAM_SET or reload in FAULT); STORE / RESET are flagged on top;
 * other latched faults (a stale link) are the node's and start clean. */
static void test_restart_keeps_the_driver_latch(void)
{
    mrs_params_t p;
    mrs_frame_t out[2];
    mrs_frame_t f;
    uint32_t k;
    mrs_params_defaults(&p);
    memset(&node, 0, sizeof node); /* as a port's static node before its first init */
    mrs_node_restart(&node, &p, mrs_params_crc(&p), &MRS_LUT, (uint16_t)MRS_FAULT_RESET);
    CHECK_EQ_U(node.core.faults, MRS_FAULT_RESET);
    for (k = 0u; k < 5u; k++) {
        (void)rest_tick(&node, k, out, 2u);
    }
    f = aux_raw(mrs_can_sensors_aux_coil_current_a_encode(p.fs_oc_a + 0.5f), 5u); /* a short reads high */
    (void)mrs_node_receive(&node, &f);
    f = sensors_rest(5u);
    (void)mrs_node_receive(&node, &f);
    f = sync_frame(5u, 5u);
    CHECK(mrs_node_receive(&node, &f) == 1);
    (void)mrs_node_step(&node, out, 2u);
    CHECK((node.core.faults & MRS_FAULT_OVERCURRENT) != 0u);
    node.core.faults |= MRS_FAULT_STALE;
    /* the ground station changes a parameter: the port re-initialises the node */
    p.ff_g1 = p.ff_g1 * 0.5f;
    mrs_node_restart(&node, &p, mrs_params_crc(&p), &MRS_LUT, (uint16_t)MRS_FAULT_STORE);
    CHECK_EQ_U(node.core.faults, MRS_FAULT_OVERCURRENT | MRS_FAULT_STORE);
    CHECK_EQ_U(node.stats.steps, 0u); /* otherwise a fresh node */
    for (k = 0u; k < 20u; k++) {      /* good readings again: the bridge stays off, the mode FAULT */
        (void)rest_tick(&node, k, out, 2u);
        CHECK(node.duty == 0.0f);
    }
    CHECK_EQ_U(node.core.mode, MRS_MODE_FAULT);
    /* an open coil too; a plain mrs_node_init is the power-cycle that clears it */
    node.core.faults |= MRS_FAULT_COIL_OPEN;
    mrs_node_restart(&node, &p, mrs_params_crc(&p), &MRS_LUT, 0u);
    CHECK_EQ_U(node.core.faults, MRS_FAULT_OVERCURRENT | MRS_FAULT_COIL_OPEN);
    mrs_node_init(&node, &p, mrs_params_crc(&p), &MRS_LUT);
    CHECK_EQ_U(node.core.faults, 0u);
    /* NULL arguments: nothing is done */
    node.core.faults = MRS_FAULT_OVERCURRENT;
    node.stats.steps = 7u;
    mrs_node_restart(NULL, &p, 0u, &MRS_LUT, 0u);
    mrs_node_restart(&node, NULL, 0u, &MRS_LUT, 0u);
    mrs_node_restart(&node, &p, 0u, NULL, 0u);
    CHECK_EQ_U(node.stats.steps, 7u);
}

static void test_null_safety(void)
{
    mrs_params_t p;
    mrs_frame_t f;
    mrs_frame_t out[2];
    mrs_node_stats_t s;
    mrs_params_defaults(&p);
    mrs_node_init(NULL, &p, 0u, &MRS_LUT);
    memset(&node, 0x5A, sizeof node);
    mrs_node_init(&node, NULL, 0u, &MRS_LUT);
    mrs_node_init(&node, &p, 0u, NULL);
    CHECK_EQ_U(node.stats.steps, 0x5A5A5A5Au); /* untouched */
    init_node(&node);
    f = sync_frame(0u, 0u);
    CHECK(mrs_node_receive(NULL, &f) == 0);
    CHECK(mrs_node_receive(&node, NULL) == 0);
    CHECK_EQ_U(stats_of(&node).rx_frames, 0u);
    CHECK_EQ_U(mrs_node_step(NULL, out, 2u), 0u);
    CHECK_EQ_U(mrs_node_step(&node, NULL, 2u), 0u);
    CHECK_EQ_U(stats_of(&node).steps, 0u);
    mrs_node_stats(NULL, &s);
    mrs_node_stats(&node, NULL);
}

int main(void)
{
    RUN(test_init);
    RUN(test_status_period_from_rate);
    RUN(test_crc_error_is_counted_and_dropped);
    RUN(test_bad_length_and_flags);
    RUN(test_unknown_id_is_ignored);
    RUN(test_counter_gaps);
    RUN(test_decode_and_fresh);
    RUN(test_not_available_decodes_to_nan_and_faults);
    RUN(test_sync_returns_one);
    RUN(test_step_writes_command);
    RUN(test_status_schedule);
    RUN(test_max_out_defers_status);
    RUN(test_encoder_bounds);
    RUN(test_repeatable);
    RUN(test_missed_counts_are_exact);
    RUN(test_restart_keeps_the_driver_latch);
    RUN(test_null_safety);
    return mrs_test_summary();
}
