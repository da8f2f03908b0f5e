/* libFuzzer target: arbitrary CAN frames into the node (firmware/port/common/mrs_node.c) and the core.
 *
 * The input is a sequence of 11-byte records (a shorter tail is ignored):
 *   bytes 0..1  id, little endian (0..0xFFFF: ids above 0x7FF are dropped by the node)
 *   byte  2     len; bit 7 set: the 8 data bytes are sealed first (mrs_can_seal: counter kept, CRC written,
 *               so the fuzzer reaches the decoders), the frame's len is then len & 0x7F
 *   bytes 3..10 data
 * Id 0xFFFF is not a frame but a step with max_out = len % 3 (0, 1 or 2 output frames); a valid SYNC steps
 * with max_out 2. Invariants: the receive/step counters add up, every output frame is COMMAND or STATUS with
 * a valid CRC and consecutive rolling counters, COMMAND last, its duty decoded within [-1, 1] (and the other
 * signals within their DBC ranges). An invariant that does not hold is a crash (__builtin_trap).
 * Built and run by `make -C firmware fuzz` (clang -fsanitize=fuzzer,address,undefined). */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "mrs_can_crc_gen.h"
#include "mrs_can_gen.h"
#include "mrs_core.h"
#include "mrs_node.h"

#define REQUIRE(cond)         \
    do {                      \
        if (!(cond)) {        \
            __builtin_trap(); \
        }                     \
    } while (0)

#define RECORD_SIZE 11u
#define STEP_ID 0xFFFFu
#define SEAL_BIT 0x80u

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static mrs_node_t node_template; /* mrs_node_init once with the generated defaults, copied per input */
static mrs_node_t node;
static int node_ready;

static void setup(void)
{
    mrs_params_t p;
    mrs_params_defaults(&p);
    mrs_node_init(&node_template, &p, mrs_params_crc(&p), &MRS_LUT);
    node_ready = 1;
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    setup();
    return 0;
}

typedef struct {
    uint32_t steps;
    uint32_t commands;
    uint32_t statuses;
    uint32_t accepted; /* frames that passed the id, length and CRC checks (ours to read) */
    uint8_t command_counter;
    uint8_t status_counter;
} expect_t;

static void check_command(const mrs_frame_t *f, expect_t *e)
{
    struct mrs_can_command_t cmd;
    float duty;
    float current;
    float yield;
    memset(&cmd, 0, sizeof cmd);
    REQUIRE(mrs_can_command_unpack(&cmd, f->data, f->len) == 0);
    REQUIRE(cmd.counter == e->command_counter);
    e->command_counter = (uint8_t)((e->command_counter + 1u) & 0xFu);
    duty = mrs_can_command_duty_decode(cmd.duty);
    REQUIRE(duty >= -1.0f && duty <= 1.0f);
    REQUIRE(mrs_can_command_duty_is_in_range(cmd.duty));
    REQUIRE(mrs_can_command_current_cmd_a_is_in_range(cmd.current_cmd_a));
    REQUIRE(mrs_can_command_yield_cmd_n_is_in_range(cmd.yield_cmd_n));
    current = mrs_can_command_current_cmd_a_decode(cmd.current_cmd_a);
    REQUIRE(current >= -10.0f && current <= 10.0f);
    yield = mrs_can_command_yield_cmd_n_decode(cmd.yield_cmd_n);
    REQUIRE(yield >= 0.0f && yield <= 131071.0f);
    REQUIRE(cmd.mode <= (uint8_t)MRS_MODE_FAULT);
    e->commands++;
}

static void check_status(const mrs_frame_t *f, expect_t *e)
{
    struct mrs_can_status_t st;
    memset(&st, 0, sizeof st);
    REQUIRE(mrs_can_status_unpack(&st, f->data, f->len) == 0);
    REQUIRE(st.counter == e->status_counter);
    e->status_counter = (uint8_t)((e->status_counter + 1u) & 0xFu);
    REQUIRE(st.mode <= (uint8_t)MRS_MODE_FAULT);
    REQUIRE(mrs_can_status_v0_est_m_s_is_in_range(st.v0_est_m_s));
    REQUIRE(mrs_can_status_mass_est_kg_is_in_range(st.mass_est_kg));
    e->statuses++;
}

static void step(uint32_t max_out, expect_t *e)
{
    mrs_frame_t out[MRS_NODE_MAX_OUT + 1u];
    uint32_t n;
    uint32_t k;
    memset(out, 0xA5, sizeof out);
    n = mrs_node_step(&node, out, max_out);
    e->steps++;
    REQUIRE(node.stats.steps == e->steps);
    REQUIRE(n <= max_out);
    REQUIRE((max_out == 0u) == (n == 0u)); /* a step always writes COMMAND when it can */
    if (n > 0u) {
        REQUIRE(out[n - 1u].id == MRS_CAN_COMMAND_FRAME_ID);
    }
    for (k = 0u; k < n; k++) {
        REQUIRE(out[k].len == 8u);
        REQUIRE(mrs_can_crc_ok(out[k].data) != 0);
        if (out[k].id == MRS_CAN_COMMAND_FRAME_ID) {
            check_command(&out[k], e);
        } else {
            REQUIRE(out[k].id == MRS_CAN_STATUS_FRAME_ID);
            REQUIRE(k == 0u && n == 2u); /* STATUS only before COMMAND, only with room for both */
            check_status(&out[k], e);
        }
    }
    /* nothing written past what was returned */
    REQUIRE(out[max_out < MRS_NODE_MAX_OUT ? max_out : MRS_NODE_MAX_OUT].id == 0xA5A5A5A5u);
    REQUIRE(node.stats.tx_command == e->commands && node.stats.tx_status == e->statuses);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    expect_t e;
    uint32_t records = 0u;
    size_t at;
    if (node_ready == 0) {
        setup();
    }
    node = node_template;
    memset(&e, 0, sizeof e);
    for (at = 0u; at + RECORD_SIZE <= size; at += RECORD_SIZE) {
        const uint8_t *r = &data[at];
        const uint32_t id = (uint32_t)r[0] | ((uint32_t)r[1] << 8);
        mrs_frame_t f;
        mrs_node_stats_t before;
        int sync;
        if (id == STEP_ID) {
            step((uint32_t)r[2] % 3u, &e);
            continue;
        }
        memset(&f, 0, sizeof f);
        f.id = id;
        f.len = (uint8_t)(r[2] & (uint8_t)~SEAL_BIT);
        memcpy(f.data, &r[3], 8u);
        if ((r[2] & SEAL_BIT) != 0u) {
            mrs_can_seal(f.data);
        }
        before = node.stats;
        sync = mrs_node_receive(&node, &f);
        records++;
        REQUIRE(sync == 0 || sync == 1);
        REQUIRE(node.stats.rx_frames == records);
        if (node.stats.rx_bad_length == before.rx_bad_length + 1u) {
            REQUIRE(f.id > 0x7FFu || f.len != 8u);
        } else if (node.stats.rx_ignored == before.rx_ignored + 1u) {
            REQUIRE(f.id <= 0x7FFu && f.len == 8u);
        } else if (node.stats.rx_crc_errors == before.rx_crc_errors + 1u) {
            REQUIRE(mrs_can_crc_ok(f.data) == 0);
        } else {
            REQUIRE(f.id <= 0x7FFu && f.len == 8u && mrs_can_crc_ok(f.data) != 0);
            REQUIRE(f.id == MRS_CAN_SYNC_FRAME_ID || f.id == MRS_CAN_SENSORS_FRAME_ID ||
                    f.id == MRS_CAN_SENSORS_AUX_FRAME_ID || f.id == MRS_CAN_VEHICLE_FRAME_ID);
            e.accepted++;
        }
        REQUIRE(sync == (f.id == MRS_CAN_SYNC_FRAME_ID && f.len == 8u && mrs_can_crc_ok(f.data) != 0));
        REQUIRE(node.stats.rx_bad_length + node.stats.rx_ignored + node.stats.rx_crc_errors + e.accepted == records);
        REQUIRE(node.stats.rx_lost <= 15u * e.accepted);
        if (sync != 0) {
            step(MRS_NODE_MAX_OUT, &e);
        }
    }
    return 0;
}
