/* libFuzzer target: bytes of the MAVLink USART (firmware/port/common/mrs_mavlink.c).
 *
 * The input's first byte configures the run: bit 0 the controller is STROKING, bits 1-3 the output size class
 * of the polls (0 .. 300 bytes), bits 4-7 how many bytes are fed between two polls (1 .. 16). The second byte's
 * bit 0 chooses what the rest is:
 *   0  the byte stream of the USART, fed as it is (framing, checksums, garbage);
 *   1  records [message selector][length][payload], each sealed here into a MAVLink 2 frame with a valid
 *      checksum (mavlink_finalize_message_buffer) before it is fed: arbitrary payloads reach the handlers,
 *      which random bytes behind a CRC-16 almost never do. The selector picks one of SEALED_IDS (modulo).
 * Every byte goes to mrs_mav_feed; the endpoint is polled first (as the port does: the mode of the last poll
 * judges what is fed) and then on a clock that advances 7 ms per poll, and
 * the port's side is played (save/load requests answered, params_changed taken). Invariants, each a crash
 * (__builtin_trap) when broken, as is anything ASan/UBSan reports:
 *   - a poll never writes more than its size, nor past it (guard bytes), and writes whole frames only: parsed
 *     again they all pass their checksum and come from system 1, component 1;
 *   - the live parameter set is always in range and finite (mrs_params_check), and it does not change while
 *     STROKING;
 *   - the queue and the list stream stay within their bounds, the counters add up.
 * Built and run by `make -C firmware fuzz` (clang -fsanitize=fuzzer,address,undefined). */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "mrs_core.h"
#include "mrs_mavlink.h"
#include "mrs_node.h"

#define REQUIRE(cond)         \
    do {                      \
        if (!(cond)) {        \
            __builtin_trap(); \
        }                     \
    } while (0)

#define GUARD 16u
#define OUT_MAX 300u
#define GUARD_BYTE 0x5Au

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static const uint32_t SIZES[8] = {0u, 20u, 21u, 40u, 89u, 90u, 128u, OUT_MAX};
static const uint32_t SEALED_IDS[8] = {MAVLINK_MSG_ID_PARAM_REQUEST_READ, MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
                                       MAVLINK_MSG_ID_PARAM_SET,          MAVLINK_MSG_ID_COMMAND_LONG,
                                       MAVLINK_MSG_ID_HEARTBEAT,          MAVLINK_MSG_ID_COMMAND_INT,
                                       MAVLINK_MSG_ID_PARAM_VALUE,        MAVLINK_MSG_ID_MRSEAT_STATUS};
static const uint8_t BUILD_ID[8] = {1u, 2u, 3u, 4u, 5u, 6u, 7u, 8u};

static mrs_node_t node_template;
static mrs_node_t node;
static mrs_params_t params;
static mrs_mav_t mav;
static mavlink_message_t echo_msg;
static mavlink_status_t echo_status;
static uint8_t out[OUT_MAX + GUARD];
static mavlink_status_t seal_status;
static int ready;

static void setup(void)
{
    mrs_params_defaults(&params);
    mrs_node_init(&node_template, &params, mrs_params_crc(&params), &MRS_LUT);
    ready = 1;
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    setup();
    return 0;
}

static void check_output(uint32_t n, uint32_t limit)
{
    uint32_t k;
    REQUIRE(n <= limit);
    for (k = limit; k < limit + GUARD; k++) {
        REQUIRE(out[k] == GUARD_BYTE);
    }
    for (k = 0u; k < n; k++) {
        mavlink_message_t done;
        mavlink_status_t seen;
        const uint8_t framing = mavlink_frame_char_buffer(&echo_msg, &echo_status, out[k], &done, &seen);
        REQUIRE(framing == MAVLINK_FRAMING_INCOMPLETE || framing == MAVLINK_FRAMING_OK);
        REQUIRE(seen.packet_rx_drop_count == 0u); /* no framing error either */
        if (framing == MAVLINK_FRAMING_OK) {
            REQUIRE(done.sysid == MRS_MAV_SYSID && done.compid == MRS_MAV_COMPID && done.magic == MAVLINK_STX);
        }
    }
    /* whole frames: the echo parser is between frames after every poll */
    REQUIRE(echo_status.parse_state == MAVLINK_PARSE_STATE_IDLE);
}

static void check_state(const mrs_params_t *before_stroke, int stroking)
{
    const mrs_mav_stats_t *st = &mav.stats;
    REQUIRE(mav.queue_count <= MRS_MAV_QUEUE && mav.queue_head < MRS_MAV_QUEUE);
    REQUIRE(mav.stream_next <= MRS_PARAM_COUNT);
    REQUIRE(mav.stream_active <= 1u);
    REQUIRE(mrs_params_check(&params) == 0u);
    REQUIRE(st->param_sets + st->param_refused + st->commands <= st->rx_messages);
    REQUIRE(st->rx_messages + st->rx_bad_crc <= st->rx_bytes);
    if (stroking) {
        REQUIRE(memcmp(before_stroke, &params, sizeof params) == 0);
        REQUIRE(mav.params_changed == 0u && mav.save_requested == 0u && mav.load_requested == 0u);
    }
}

/* The port's side: answer what the endpoint asked for (as main.c does, when not STROKING). */
static void play_port(uint32_t turn)
{
    if (mav.save_requested != 0u) {
        mrs_mav_store_done(&mav, (mrs_mav_stored_t)(turn % 3u));
        REQUIRE(mav.save_requested == 0u);
    }
    if (mav.load_requested != 0u) {
        mrs_mav_load_done(&mav, (int)(turn & 1u), "BAD_CRC");
        REQUIRE(mav.load_requested == 0u);
    }
    if (mav.params_changed != 0u) {
        mav.params_changed = 0u;
        REQUIRE(mrs_params_check(&params) == 0u);
    }
}

/* A record's frame (a valid checksum) into frame; its length, or 0 when the record is cut short. */
static uint32_t seal(const uint8_t *record, size_t left, uint8_t *frame, size_t *used)
{
    mavlink_message_t msg;
    const mavlink_msg_entry_t *entry;
    uint32_t length;
    if (left < 2u) {
        *used = left;
        return 0u;
    }
    length = record[1];
    if (left - 2u < length) {
        *used = left;
        return 0u;
    }
    *used = 2u + length;
    memset(&msg, 0, sizeof msg);
    msg.msgid = SEALED_IDS[record[0] % 8u];
    entry = mavlink_get_msg_entry(msg.msgid);
    REQUIRE(entry != NULL);
    memcpy(_MAV_PAYLOAD_NON_CONST(&msg), &record[2], length);
    (void)mavlink_finalize_message_buffer(&msg, 255u, 190u, &seal_status, entry->min_msg_len, (uint8_t)length,
                                          entry->crc_extra);
    return mavlink_msg_to_send_buffer(frame, &msg);
}

static void poll_once(const mrs_params_t *before, int stroking, uint32_t limit, uint32_t *now_ms, uint32_t *turn)
{
    uint32_t n;
    memset(out, GUARD_BYTE, sizeof out);
    n = mrs_mav_poll(&mav, *now_ms, &node, out, limit);
    check_output(n, limit);
    *now_ms += 7u;
    *turn += 1u;
    if (!stroking) {
        play_port(*turn);
    }
    check_state(before, stroking);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    mrs_params_t before;
    uint32_t now_ms = 1000u;
    uint32_t turn = 0u;
    uint32_t limit;
    uint32_t every;
    int stroking;
    size_t k;
    if (ready == 0) {
        setup();
    }
    if (size < 2u) {
        return 0;
    }
    stroking = (data[0] & 1u) != 0u;
    limit = SIZES[(data[0] >> 1) & 7u];
    every = 1u + (uint32_t)(data[0] >> 4);
    node = node_template;
    node.core.mode = (uint8_t)(stroking ? MRS_MODE_STROKING : MRS_MODE_ARMED);
    mrs_params_defaults(&params);
    mrs_mav_init(&mav, &params, BUILD_ID, (uint32_t)sizeof BUILD_ID);
    memset(&echo_msg, 0, sizeof echo_msg);
    memset(&echo_status, 0, sizeof echo_status);
    echo_status.parse_state = MAVLINK_PARSE_STATE_IDLE;
    before = params;

    memset(&seal_status, 0, sizeof seal_status);
    poll_once(&before, stroking, limit, &now_ms, &turn); /* as the port: a poll before the first byte */
    if ((data[1] & 1u) == 0u) {
        for (k = 2u; k < size; k++) {
            mrs_mav_feed(&mav, data[k]);
            if ((k % every) == 0u || k + 1u == size) {
                poll_once(&before, stroking, limit, &now_ms, &turn);
            }
        }
    } else {
        uint32_t records = 0u;
        k = 2u;
        while (k < size) {
            uint8_t frame[MAVLINK_MAX_PACKET_LEN];
            size_t used = 0u;
            const uint32_t length = seal(&data[k], size - k, frame, &used);
            uint32_t i;
            const uint32_t good = mav.stats.rx_messages;
            for (i = 0u; i < length; i++) {
                mrs_mav_feed(&mav, frame[i]);
            }
            if (length > 0u) {
                REQUIRE(mav.stats.rx_messages == good + 1u); /* a sealed frame always parses */
            }
            k += used;
            records++;
            if ((records % every) == 0u || k >= size) {
                poll_once(&before, stroking, limit, &now_ms, &turn);
            }
        }
    }
    /* drain: with room for every frame everything queued comes out within a bounded number of polls */
    limit = OUT_MAX;
    for (k = 0u; k < MRS_MAV_QUEUE + MRS_PARAM_COUNT + 4u; k++) {
        uint32_t n;
        memset(out, GUARD_BYTE, sizeof out);
        n = mrs_mav_poll(&mav, now_ms, &node, out, limit);
        check_output(n, limit);
        if (!stroking) {
            play_port(turn);
        }
        check_state(&before, stroking);
    }
    REQUIRE(mav.queue_count == 0u && mav.stream_active == 0u);
    return 0;
}
