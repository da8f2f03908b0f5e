/* Unit tests of the MAVLink endpoint (firmware/port/common/mrs_mavlink.c) and of the store writer
 * (mrs_store_write in port/common/mrs_store.c): frames built with the generated pack functions are fed byte by
 * byte, the output of mrs_mav_poll is parsed back with the generated parser. The parameter protocol (list
 * stream, read by index and name, set accepted and refused with the STATUSTEXT of each reason, while STROKING),
 * HEARTBEAT and MRSEAT_STATUS timing, commands (AUTOPILOT_VERSION with the build id, PREFLIGHT_STORAGE and the
 * port's answers), bad checksums and garbage, the output bound, the reply queue bound, %g formatting, the boot
 * notices (never cut).
 * Built and run by `make -C firmware host-tests` under AddressSanitizer + UndefinedBehaviorSanitizer. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mrs_can_crc_gen.h"
#include "mrs_can_gen.h"
#include "mrs_core.h"
#include "mrs_mavlink.h"
#include "mrs_node.h"
#include "mrs_store.h"
#include "mrs_test.h"

#define GCS_SYS 255u
#define GCS_COMP 190u /* MAV_COMP_ID_MISSIONPLANNER */
#define MAX_RX 128u
#define OUT_SIZE 512u
#define FF_G1_INDEX 6u
#define CTL_SCHEME_INDEX 1u

/* ------------------------------------------------------------------ helpers */

static mrs_mav_t mav;
static mrs_node_t node;
static mrs_params_t params;
static uint8_t out[OUT_SIZE];
static const uint8_t BUILD_ID[20] = {0xDEu, 0xADu, 0xBEu, 0xEFu, 0x01u, 0x23u, 0x45u, 0x67u, 0x89u, 0xABu,
                                     0xCDu, 0xEFu, 0x00u, 0x11u, 0x22u, 0x33u, 0x44u, 0x55u, 0x66u, 0x77u};

/* What came out of the endpoint, parsed back. */
typedef struct {
    mavlink_message_t parse;
    mavlink_status_t status;
    mavlink_message_t msgs[MAX_RX];
    uint32_t count;
    uint32_t bad;
} rx_t;

static rx_t rx;

static void rx_reset(rx_t *r)
{
    memset(r, 0, sizeof *r);
    r->status.parse_state = MAVLINK_PARSE_STATE_IDLE;
}

static void rx_bytes(rx_t *r, const uint8_t *bytes, uint32_t n)
{
    uint32_t i;
    for (i = 0u; i < n; i++) {
        mavlink_status_t seen;
        mavlink_message_t done;
        const uint8_t framing = mavlink_frame_char_buffer(&r->parse, &r->status, bytes[i], &done, &seen);
        if (framing == MAVLINK_FRAMING_OK) {
            if (r->count < MAX_RX) {
                r->msgs[r->count] = done;
                r->count++;
            }
        } else if (framing != MAVLINK_FRAMING_INCOMPLETE) {
            r->bad++;
        }
    }
}

static void setup(void)
{
    mrs_params_defaults(&params);
    mrs_node_init(&node, &params, mrs_params_crc(&params), &MRS_LUT);
    mrs_mav_init(&mav, &params, BUILD_ID, (uint32_t)sizeof BUILD_ID);
    rx_reset(&rx);
}

static void feed_msg(const mavlink_message_t *msg)
{
    uint8_t buf[MAVLINK_MAX_PACKET_LEN];
    const uint16_t n = mavlink_msg_to_send_buffer(buf, msg);
    uint16_t i;
    for (i = 0u; i < n; i++) {
        mrs_mav_feed(&mav, buf[i]);
    }
}

/* Poll until nothing more comes (at most 100 calls), collecting the output. */
static uint32_t drain(uint32_t now_ms)
{
    uint32_t total = 0u;
    int k;
    for (k = 0; k < 100; k++) {
        const uint32_t n = mrs_mav_poll(&mav, now_ms, &node, out, OUT_SIZE);
        if (n == 0u) {
            break;
        }
        CHECK(n <= OUT_SIZE);
        rx_bytes(&rx, out, n);
        total += n;
    }
    return total;
}

static uint32_t count_of(uint32_t msgid)
{
    uint32_t i;
    uint32_t n = 0u;
    for (i = 0u; i < rx.count; i++) {
        n += (rx.msgs[i].msgid == msgid) ? 1u : 0u;
    }
    return n;
}

static const mavlink_message_t *find(uint32_t msgid, uint32_t nth)
{
    uint32_t i;
    for (i = 0u; i < rx.count; i++) {
        if (rx.msgs[i].msgid == msgid) {
            if (nth == 0u) {
                return &rx.msgs[i];
            }
            nth--;
        }
    }
    return NULL;
}

static void name16(char id[16], const char *name)
{
    memset(id, 0, 16);
    strncpy(id, name, 16);
}

static void send_set(const char *name, float value, uint8_t type)
{
    mavlink_message_t msg;
    char id[16];
    name16(id, name);
    (void)mavlink_msg_param_set_pack(GCS_SYS, GCS_COMP, &msg, MRS_MAV_SYSID, MRS_MAV_COMPID, id, value, type);
    feed_msg(&msg);
}

static void send_read(const char *name, int16_t index)
{
    mavlink_message_t msg;
    char id[16];
    name16(id, name);
    (void)mavlink_msg_param_request_read_pack(GCS_SYS, GCS_COMP, &msg, MRS_MAV_SYSID, MRS_MAV_COMPID, id, index);
    feed_msg(&msg);
}

static void send_command(uint16_t command, float p1, float p2)
{
    mavlink_message_t msg;
    (void)mavlink_msg_command_long_pack(GCS_SYS, GCS_COMP, &msg, MRS_MAV_SYSID, MRS_MAV_COMPID, command, 0u, p1, p2,
                                        0.0f, 0.0f, 0.0f, 0.0f, 0.0f);
    feed_msg(&msg);
}

/* The n-th PARAM_VALUE and STATUSTEXT of the output (text terminated). */
static int param_value(uint32_t nth, mavlink_param_value_t *pv)
{
    const mavlink_message_t *m = find(MAVLINK_MSG_ID_PARAM_VALUE, nth);
    if (m == NULL) {
        return 0;
    }
    mavlink_msg_param_value_decode(m, pv);
    return 1;
}

static int statustext(uint32_t nth, char text[MRS_MAV_TEXT_MAX + 1u], uint8_t *severity)
{
    mavlink_statustext_t st;
    const mavlink_message_t *m = find(MAVLINK_MSG_ID_STATUSTEXT, nth);
    if (m == NULL) {
        text[0] = '\0';
        return 0;
    }
    mavlink_msg_statustext_decode(m, &st);
    memcpy(text, st.text, MRS_MAV_TEXT_MAX);
    text[MRS_MAV_TEXT_MAX] = '\0';
    if (severity != NULL) {
        *severity = st.severity;
    }
    return 1;
}

static int same_name(const char *param_id, const char *name)
{
    char id[17];
    memcpy(id, param_id, 16);
    id[16] = '\0';
    return strcmp(id, name) == 0;
}

/* One set, its output drained: (STATUSTEXT text or "", the echoed value or NAN) */
static void set_and_collect(const char *name, float value, char text[MRS_MAV_TEXT_MAX + 1u], float *echo)
{
    mavlink_param_value_t pv;
    rx_reset(&rx);
    send_set(name, value, MAV_PARAM_TYPE_REAL32);
    (void)drain(0u);
    (void)statustext(0u, text, NULL);
    *echo = param_value(0u, &pv) ? pv.param_value : NAN;
}

/* ------------------------------------------------------------------ telemetry */

static void test_heartbeat_and_status_timing(void)
{
    mavlink_heartbeat_t hb;
    mavlink_mrseat_status_t st;
    setup();
    (void)drain(5000u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_HEARTBEAT), 1u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_MRSEAT_STATUS), 1u);
    CHECK(rx.msgs[0].msgid == MAVLINK_MSG_ID_HEARTBEAT && rx.msgs[0].sysid == MRS_MAV_SYSID &&
          rx.msgs[0].compid == MRS_MAV_COMPID && rx.msgs[0].magic == MAVLINK_STX);
    mavlink_msg_heartbeat_decode(&rx.msgs[0], &hb);
    CHECK_EQ_U(hb.type, MAV_TYPE_GENERIC);
    CHECK_EQ_U(hb.autopilot, MAV_AUTOPILOT_GENERIC);
    CHECK_EQ_U(hb.base_mode, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED);
    CHECK_EQ_U(hb.custom_mode, MRS_MODE_BOOT);
    CHECK_EQ_U(hb.system_status, MAV_STATE_BOOT);
    CHECK_EQ_U(hb.mavlink_version, 3u);

    rx_reset(&rx);
    (void)drain(5049u);
    CHECK_EQ_U(rx.count, 0u);
    (void)drain(5050u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_MRSEAT_STATUS), 1u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_HEARTBEAT), 0u);
    rx_reset(&rx);
    (void)drain(5999u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_HEARTBEAT), 0u);
    (void)drain(6000u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_HEARTBEAT), 1u);

    /* over one simulated minute polled every ms: 60 heartbeats, 1200 status messages, on the grid */
    {
        uint32_t t;
        uint32_t heartbeats = 0u;
        uint32_t statuses = 0u;
        setup();
        for (t = 0u; t < 60000u; t++) {
            const uint32_t n = mrs_mav_poll(&mav, 100000u + t, &node, out, OUT_SIZE);
            rx_reset(&rx);
            rx_bytes(&rx, out, n);
            heartbeats += count_of(MAVLINK_MSG_ID_HEARTBEAT);
            statuses += count_of(MAVLINK_MSG_ID_MRSEAT_STATUS);
        }
        CHECK_EQ_U(heartbeats, 60u);
        CHECK_EQ_U(statuses, 1200u);
    }

    /* a stall of several periods: one of each at once, then the grid from there (no burst) */
    setup();
    (void)drain(0u);
    rx_reset(&rx);
    (void)drain(10000u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_HEARTBEAT), 1u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_MRSEAT_STATUS), 1u);
    rx_reset(&rx);
    (void)drain(10999u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_HEARTBEAT), 0u);

    /* the counters wrap */
    setup();
    (void)drain(0xFFFFFF00u);
    rx_reset(&rx);
    (void)drain(0xFFFFFF00u + 1000u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_HEARTBEAT), 1u);

    /* MRSEAT_STATUS carries the node */
    setup();
    node.core.mode = (uint8_t)MRS_MODE_FAULT;
    node.core.scheme = (uint8_t)MRS_SCHEME_CSLC;
    node.core.faults = 0x0201u;
    node.core.v0_source = (uint8_t)MRS_V0_FREE_FALL;
    node.core.v0_m_s = 7.25f;
    node.core.mass_kg = 95.5f;
    node.core.current_cmd_A = 2.5f;
    node.stats.steps = 1234u;
    node.stats.rx_crc_errors = 5u;
    node.stats.rx_lost = 7u;
    {
        mrs_frame_t command;
        struct mrs_can_command_t c;
        memset(&c, 0, sizeof c);
        memset(&command, 0, sizeof command);
        c.duty = mrs_can_command_duty_encode(-0.375f);
        command.id = MRS_CAN_COMMAND_FRAME_ID;
        command.len = 8u;
        (void)mrs_can_command_pack(command.data, &c, sizeof command.data);
        mrs_mav_note_frames(&mav, &command, 1u);
    }
    (void)drain(77u);
    CHECK(find(MAVLINK_MSG_ID_MRSEAT_STATUS, 0u) != NULL);
    if (find(MAVLINK_MSG_ID_MRSEAT_STATUS, 0u) != NULL) {
        mavlink_msg_mrseat_status_decode(find(MAVLINK_MSG_ID_MRSEAT_STATUS, 0u), &st);
        CHECK_EQ_U(st.time_boot_ms, 77u);
        CHECK_EQ_U(st.mode, MRS_MODE_FAULT);
        CHECK_EQ_U(st.scheme, MRS_SCHEME_CSLC);
        CHECK_EQ_U(st.faults, 0x0201u);
        CHECK_EQ_U(st.v0_source, MRS_V0_FREE_FALL);
        CHECK(st.v0_est == 7.25f && st.mass_est == 95.5f && st.current_cmd == 2.5f && st.duty == -0.375f);
        CHECK_EQ_U(st.steps, 1234u);
        CHECK_EQ_U(st.rx_crc_errors, 5u);
        CHECK_EQ_U(st.rx_lost, 7u);
    }
    mavlink_msg_heartbeat_decode(find(MAVLINK_MSG_ID_HEARTBEAT, 0u), &hb);
    CHECK_EQ_U(hb.system_status, MAV_STATE_CRITICAL);
    CHECK_EQ_U(hb.custom_mode, MRS_MODE_FAULT);
}

/* ------------------------------------------------------------------ parameters */

static void test_list_stream_of_all_parameters(void)
{
    uint8_t seen[256];
    uint32_t k;
    uint32_t i;
    mavlink_message_t msg;
    setup();
    (void)drain(0u);
    rx_reset(&rx);
    memset(seen, 0, sizeof seen);
    (void)mavlink_msg_param_request_list_pack(GCS_SYS, GCS_COMP, &msg, MRS_MAV_SYSID, 0u);
    feed_msg(&msg);
    for (k = 0u; k < 200u; k++) { /* the stream comes a few at a time */
        const uint32_t n = mrs_mav_poll(&mav, 1u, &node, out, OUT_SIZE);
        const uint32_t before = count_of(MAVLINK_MSG_ID_PARAM_VALUE);
        rx_bytes(&rx, out, n);
        CHECK(count_of(MAVLINK_MSG_ID_PARAM_VALUE) - before <= MRS_MAV_STREAM_PER_POLL);
        if (n == 0u) {
            break;
        }
    }
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_PARAM_VALUE), MRS_PARAM_COUNT);
    for (i = 0u; i < count_of(MAVLINK_MSG_ID_PARAM_VALUE); i++) {
        mavlink_param_value_t pv;
        float value = 0.0f;
        (void)param_value(i, &pv);
        CHECK(pv.param_index < MRS_PARAM_COUNT);
        if (pv.param_index >= MRS_PARAM_COUNT) {
            continue;
        }
        seen[pv.param_index]++;
        CHECK_EQ_U(pv.param_count, MRS_PARAM_COUNT);
        CHECK(same_name(pv.param_id, MRS_PARAM_META[pv.param_index].name));
        (void)mrs_param_get(&params, pv.param_index, &value);
        CHECK(pv.param_value == value);
        switch (MRS_PARAM_META[pv.param_index].type) {
        case MRS_PARAM_U8:
            CHECK_EQ_U(pv.param_type, MAV_PARAM_TYPE_UINT8);
            break;
        case MRS_PARAM_U16:
            CHECK_EQ_U(pv.param_type, MAV_PARAM_TYPE_UINT16);
            break;
        default:
            CHECK_EQ_U(pv.param_type, MAV_PARAM_TYPE_REAL32);
            break;
        }
    }
    for (i = 0u; i < MRS_PARAM_COUNT; i++) {
        CHECK_EQ_U(seen[i], 1u);
    }
    /* a 16-character name fills param_id without a terminator */
    CHECK(strlen(MRS_PARAM_META[3].name) == 16u);
    /* a second request restarts the stream */
    rx_reset(&rx);
    feed_msg(&msg);
    (void)drain(2u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_PARAM_VALUE), MRS_PARAM_COUNT);
    /* a list request for another system: nothing */
    rx_reset(&rx);
    (void)mavlink_msg_param_request_list_pack(GCS_SYS, GCS_COMP, &msg, 42u, 0u);
    feed_msg(&msg);
    (void)drain(3u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_PARAM_VALUE), 0u);
}

static void test_read_by_index_and_name(void)
{
    mavlink_param_value_t pv;
    char text[MRS_MAV_TEXT_MAX + 1u];
    setup();
    (void)drain(0u);

    rx_reset(&rx);
    send_read("", (int16_t)FF_G1_INDEX);
    (void)drain(1u);
    CHECK(param_value(0u, &pv));
    CHECK(same_name(pv.param_id, "FF_G1") && pv.param_index == FF_G1_INDEX && pv.param_value == 0.75f);

    rx_reset(&rx);
    send_read("CTL_SEAT_MASS_KG", -1);
    (void)drain(2u);
    CHECK(param_value(0u, &pv));
    CHECK(same_name(pv.param_id, "CTL_SEAT_MASS_KG") && pv.param_index == 3u && pv.param_value == 0.0f);

    rx_reset(&rx);
    send_read("VEH_TIMEOUT", -1);
    (void)drain(3u);
    CHECK(param_value(0u, &pv));
    CHECK(pv.param_type == MAV_PARAM_TYPE_UINT16 && pv.param_value == 100.0f); /* C cast of the u16 */

    rx_reset(&rx);
    send_read("", 999);
    (void)drain(4u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_PARAM_VALUE), 0u);
    CHECK(statustext(0u, text, NULL) && strcmp(text, "no parameter index 999") == 0);

    rx_reset(&rx);
    send_read("FF_G", -1);
    (void)drain(5u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_PARAM_VALUE), 0u);
    CHECK(statustext(0u, text, NULL) && strcmp(text, "unknown parameter FF_G") == 0);

    /* a 16-character unknown name, not terminated */
    rx_reset(&rx);
    send_read("ABCDEFGHIJKLMNOP", -1);
    (void)drain(6u);
    CHECK(statustext(0u, text, NULL) && strcmp(text, "unknown parameter ABCDEFGHIJKLMNOP") == 0);
}

static void test_set_accepted_and_echoed(void)
{
    char text[MRS_MAV_TEXT_MAX + 1u];
    float echo;
    mavlink_param_value_t pv;
    setup();
    (void)drain(0u);
    set_and_collect("FF_G1", 1.5f, text, &echo);
    CHECK(echo == 1.5f && text[0] == '\0');
    CHECK(params.ff_g1 == 1.5f);
    CHECK(mav.params_changed == 1u);
    CHECK_EQ_U(mav.stats.param_sets, 1u);

    /* the same value again: echoed, but nothing changed */
    mav.params_changed = 0u;
    set_and_collect("FF_G1", 1.5f, text, &echo);
    CHECK(echo == 1.5f && mav.params_changed == 0u);

    /* an integer parameter: the value as a float (C cast), whatever param_type the sender gave */
    rx_reset(&rx);
    send_set("CTL_SCHEME", 2.0f, MAV_PARAM_TYPE_UINT8);
    (void)drain(1u);
    CHECK(param_value(0u, &pv));
    CHECK(pv.param_value == 2.0f && pv.param_type == MAV_PARAM_TYPE_UINT8 && pv.param_index == CTL_SCHEME_INDEX);
    CHECK_EQ_U(params.ctl_scheme, 2u);
    set_and_collect("VEH_TIMEOUT", 60000.0f, text, &echo);
    CHECK(echo == 60000.0f && params.veh_timeout == 60000u && text[0] == '\0');
    /* the edges of the range are in it */
    set_and_collect("FF_G1", 20.0f, text, &echo);
    CHECK(echo == 20.0f && text[0] == '\0');
    set_and_collect("MR_FMR_QUAD", -2000.0f, text, &echo);
    CHECK(echo == -2000.0f && text[0] == '\0');
    /* a set for another component: ignored */
    {
        mavlink_message_t msg;
        char id[16];
        name16(id, "FF_G1");
        rx_reset(&rx);
        (void)mavlink_msg_param_set_pack(GCS_SYS, GCS_COMP, &msg, MRS_MAV_SYSID, 100u, id, 3.0f, MAV_PARAM_TYPE_REAL32);
        feed_msg(&msg);
        (void)drain(1u);
        CHECK_EQ_U(count_of(MAVLINK_MSG_ID_PARAM_VALUE), 0u);
        CHECK(params.ff_g1 == 20.0f);
    }
}

static void test_set_refused(void)
{
    char text[MRS_MAV_TEXT_MAX + 1u];
    uint8_t severity = 0u;
    float echo;
    setup();
    (void)drain(0u);

    set_and_collect("FF_G1", 90.0f, text, &echo);
    CHECK(echo == 0.75f);
    CHECK(strcmp(text, "FF_G1=90 outside [0, 20]") == 0);
    (void)statustext(0u, text, &severity);
    CHECK_EQ_U(severity, MAV_SEVERITY_WARNING);
    /* the STATUSTEXT comes before the echo, so a client has it when the echo arrives */
    CHECK(rx.count == 2u && rx.msgs[0].msgid == MAVLINK_MSG_ID_STATUSTEXT &&
          rx.msgs[1].msgid == MAVLINK_MSG_ID_PARAM_VALUE);
    CHECK(params.ff_g1 == 0.75f && mav.params_changed == 0u);

    set_and_collect("FF_G1", -0.001f, text, &echo);
    CHECK(echo == 0.75f && strcmp(text, "FF_G1=-0.001 outside [0, 20]") == 0);
    set_and_collect("CUR_MAX_A", 6.5f, text, &echo);
    CHECK(echo == 5.5f && strcmp(text, "CUR_MAX_A=6.5 outside [0.1, 6]") == 0);
    set_and_collect("TTC_RATE_N_S", 2e7f, text, &echo);
    CHECK(echo == 200000.0f && strcmp(text, "TTC_RATE_N_S=2e+07 outside [100, 1e+07]") == 0);

    set_and_collect("FF_G1", NAN, text, &echo);
    CHECK(echo == 0.75f && strcmp(text, "FF_G1=nan not finite") == 0);
    set_and_collect("FF_G1", INFINITY, text, &echo);
    CHECK(echo == 0.75f && strcmp(text, "FF_G1=inf not finite") == 0);
    set_and_collect("MR_FMR_QUAD", -INFINITY, text, &echo);
    CHECK(strcmp(text, "MR_FMR_QUAD=-inf not finite") == 0);

    set_and_collect("CTL_SCHEME", 2.5f, text, &echo);
    CHECK(echo == 4.0f && strcmp(text, "CTL_SCHEME=2.5 not an integer") == 0);
    set_and_collect("SET_TICKS", 40.001f, text, &echo);
    CHECK(echo == 40.0f && strcmp(text, "SET_TICKS=40.001 not an integer") == 0);
    set_and_collect("CTL_SCHEME", 6.0f, text, &echo);
    CHECK(echo == 4.0f && strcmp(text, "CTL_SCHEME=6 outside [0, 5]") == 0);
    /* a byte-wise encoded integer (2 as the float with the bits 0x00000002) is not an integer */
    {
        const uint32_t bits = 2u;
        float bytewise;
        memcpy(&bytewise, &bits, sizeof bytewise);
        set_and_collect("CTL_SCHEME", bytewise, text, &echo);
        CHECK(echo == 4.0f && strcmp(text, "CTL_SCHEME=2.8026e-45 not an integer") == 0);
    }

    set_and_collect("NO_SUCH_PARAM", 1.0f, text, &echo);
    CHECK(isnan(echo) && strcmp(text, "unknown parameter NO_SUCH_PARAM") == 0);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_PARAM_VALUE), 0u);
    CHECK_EQ_U(mav.stats.param_refused, 12u);
    CHECK_EQ_U(mav.stats.param_sets, 0u);

    /* while STROKING (the mode seen at the last poll) */
    node.core.mode = (uint8_t)MRS_MODE_STROKING;
    (void)drain(1u);
    set_and_collect("FF_G1", 1.0f, text, &echo);
    CHECK(echo == 0.75f && strcmp(text, "FF_G1=1 refused while stroking") == 0);
    CHECK(strstr(text, "refused while stroking") != NULL);
    CHECK(params.ff_g1 == 0.75f && mav.params_changed == 0u);
    node.core.mode = (uint8_t)MRS_MODE_SETTLED;
    (void)drain(2u);
    set_and_collect("FF_G1", 1.0f, text, &echo);
    CHECK(echo == 1.0f && text[0] == '\0' && mav.params_changed == 1u);

    /* 50 characters fill the text; longer is cut there */
    set_and_collect("SNS_LOAD_MAX_N", -1.23456e-30f, text, &echo);
    CHECK(strlen(text) == 50u && strcmp(text, "SNS_LOAD_MAX_N=-1.23456e-30 outside [1000, 200000]") == 0);
    node.core.mode = (uint8_t)MRS_MODE_STROKING;
    (void)drain(3u);
    set_and_collect("CTL_SEAT_MASS_KG", -1.23456e-30f, text, &echo);
    CHECK(strlen(text) == 50u && strcmp(text, "CTL_SEAT_MASS_KG=-1.23456e-30 refused while stroki") == 0);
}

/* ------------------------------------------------------------------ commands */

static void test_commands(void)
{
    mavlink_command_ack_t ack;
    mavlink_autopilot_version_t version;
    char text[MRS_MAV_TEXT_MAX + 1u];
    setup();
    (void)drain(0u);

    rx_reset(&rx);
    send_command(MAV_CMD_REQUEST_MESSAGE, (float)MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0.0f);
    (void)drain(1u);
    CHECK(find(MAVLINK_MSG_ID_COMMAND_ACK, 0u) != NULL && find(MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0u) != NULL);
    if (find(MAVLINK_MSG_ID_COMMAND_ACK, 0u) != NULL && find(MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0u) != NULL) {
        mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 0u), &ack);
        CHECK(ack.command == MAV_CMD_REQUEST_MESSAGE && ack.result == MAV_RESULT_ACCEPTED);
        CHECK(ack.target_system == GCS_SYS && ack.target_component == GCS_COMP);
        mavlink_msg_autopilot_version_decode(find(MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0u), &version);
        CHECK(memcmp(version.flight_custom_version, BUILD_ID, 8u) == 0);
        CHECK(version.capabilities ==
              (uint64_t)(MAV_PROTOCOL_CAPABILITY_MAVLINK2 | MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST));
        CHECK_EQ_U(version.flight_sw_version, MRS_MAV_SW_VERSION);
    }

    rx_reset(&rx);
    send_command(MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1.0f, 0.0f);
    (void)drain(2u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_AUTOPILOT_VERSION), 1u);

    rx_reset(&rx);
    send_command(MAV_CMD_REQUEST_MESSAGE, (float)MAVLINK_MSG_ID_MRSEAT_STATUS, 0.0f);
    send_command(MAV_CMD_REQUEST_MESSAGE, 0.0f, 0.0f);
    (void)drain(3u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_MRSEAT_STATUS), 1u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_HEARTBEAT), 1u);

    rx_reset(&rx);
    send_command(MAV_CMD_REQUEST_MESSAGE, 33.0f, 0.0f); /* GLOBAL_POSITION_INT: not ours */
    send_command(MAV_CMD_REQUEST_MESSAGE, -1.0f, 0.0f);
    send_command(MAV_CMD_REQUEST_MESSAGE, NAN, 0.0f);
    send_command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0f, 0.0f);
    (void)drain(4u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_COMMAND_ACK), 4u);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 0u), &ack);
    CHECK_EQ_U(ack.result, MAV_RESULT_UNSUPPORTED);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 1u), &ack);
    CHECK_EQ_U(ack.result, MAV_RESULT_DENIED);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 2u), &ack);
    CHECK_EQ_U(ack.result, MAV_RESULT_DENIED);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 3u), &ack);
    CHECK(ack.command == MAV_CMD_COMPONENT_ARM_DISARM && ack.result == MAV_RESULT_UNSUPPORTED);

    /* save: the port is asked, the ACK waits for its answer */
    rx_reset(&rx);
    send_command(MAV_CMD_PREFLIGHT_STORAGE, 1.0f, 0.0f);
    (void)drain(5u);
    CHECK(mav.save_requested == 1u && count_of(MAVLINK_MSG_ID_COMMAND_ACK) == 0u);
    send_command(MAV_CMD_PREFLIGHT_STORAGE, 1.0f, 0.0f); /* a second one while pending */
    (void)drain(5u);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 0u), &ack);
    CHECK_EQ_U(ack.result, MAV_RESULT_TEMPORARILY_REJECTED);
    rx_reset(&rx);
    mrs_mav_store_done(&mav, MRS_MAV_STORED_RAM);
    (void)drain(6u);
    CHECK(mav.save_requested == 0u);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 0u), &ack);
    CHECK(ack.command == MAV_CMD_PREFLIGHT_STORAGE && ack.result == MAV_RESULT_FAILED && ack.target_system == GCS_SYS);
    CHECK(statustext(0u, text, NULL) && strcmp(text, "store kept in RAM: flash not programmable here") == 0);
    /* an answer nobody asked for: nothing */
    rx_reset(&rx);
    mrs_mav_store_done(&mav, MRS_MAV_STORED_FLASH);
    (void)drain(6u);
    CHECK_EQ_U(rx.count, 0u);

    rx_reset(&rx);
    send_command(MAV_CMD_PREFLIGHT_STORAGE, 1.0f, 0.0f);
    mrs_mav_store_done(&mav, MRS_MAV_STORED_FLASH);
    (void)drain(7u);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 0u), &ack);
    CHECK_EQ_U(ack.result, MAV_RESULT_ACCEPTED);
    CHECK(statustext(0u, text, NULL) && strcmp(text, "parameters saved to flash") == 0);

    rx_reset(&rx);
    send_command(MAV_CMD_PREFLIGHT_STORAGE, 1.0f, 0.0f);
    mrs_mav_store_done(&mav, MRS_MAV_STORE_FAILED);
    (void)drain(8u);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 0u), &ack);
    CHECK_EQ_U(ack.result, MAV_RESULT_FAILED);

    /* reload */
    rx_reset(&rx);
    send_command(MAV_CMD_PREFLIGHT_STORAGE, 0.0f, 0.0f);
    CHECK(mav.load_requested == 1u);
    mrs_mav_load_done(&mav, 0, "BAD_CRC");
    (void)drain(9u);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 0u), &ack);
    CHECK_EQ_U(ack.result, MAV_RESULT_FAILED);
    CHECK(statustext(0u, text, NULL) && strcmp(text, "store not loaded: BAD_CRC") == 0);

    /* defaults */
    params.ff_g1 = 3.0f;
    mav.params_changed = 0u;
    rx_reset(&rx);
    send_command(MAV_CMD_PREFLIGHT_STORAGE, 2.0f, 0.0f);
    (void)drain(10u);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 0u), &ack);
    CHECK(ack.result == MAV_RESULT_ACCEPTED && params.ff_g1 == 0.75f && mav.params_changed == 1u);

    rx_reset(&rx);
    send_command(MAV_CMD_PREFLIGHT_STORAGE, 3.0f, 0.0f);
    (void)drain(11u);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 0u), &ack);
    CHECK_EQ_U(ack.result, MAV_RESULT_DENIED);

    /* not while stroking */
    node.core.mode = (uint8_t)MRS_MODE_STROKING;
    (void)drain(12u);
    rx_reset(&rx);
    send_command(MAV_CMD_PREFLIGHT_STORAGE, 1.0f, 0.0f);
    (void)drain(13u);
    CHECK(mav.save_requested == 0u);
    mavlink_msg_command_ack_decode(find(MAVLINK_MSG_ID_COMMAND_ACK, 0u), &ack);
    CHECK_EQ_U(ack.result, MAV_RESULT_TEMPORARILY_REJECTED);
    CHECK(statustext(0u, text, NULL) && strstr(text, "refused while stroking") != NULL);
}

/* ------------------------------------------------------------------ robustness */

static void test_bad_crc_counted_and_ignored(void)
{
    mavlink_message_t msg;
    uint8_t buf[MAVLINK_MAX_PACKET_LEN];
    uint16_t n;
    uint16_t i;
    char id[16];
    mavlink_param_value_t pv;
    setup();
    (void)drain(0u);
    name16(id, "FF_G1");
    (void)mavlink_msg_param_set_pack(GCS_SYS, GCS_COMP, &msg, MRS_MAV_SYSID, MRS_MAV_COMPID, id, 2.0f,
                                     MAV_PARAM_TYPE_REAL32);
    n = mavlink_msg_to_send_buffer(buf, &msg);
    buf[12] ^= 0x40u; /* a payload byte: the checksum fails */
    rx_reset(&rx);
    for (i = 0u; i < n; i++) {
        mrs_mav_feed(&mav, buf[i]);
    }
    (void)drain(1u);
    CHECK_EQ_U(mav.stats.rx_bad_crc, 1u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_PARAM_VALUE), 0u);
    CHECK(params.ff_g1 == 0.75f);

    /* garbage, then a good frame: parsed */
    for (i = 0u; i < 300u; i++) {
        mrs_mav_feed(&mav, (uint8_t)(i * 37u + 11u));
    }
    for (i = 0u; i < 300u; i++) {
        mrs_mav_feed(&mav, 0u); /* end whatever frame the garbage began */
    }
    rx_reset(&rx);
    send_set("FF_G1", 2.0f, MAV_PARAM_TYPE_REAL32);
    (void)drain(2u);
    CHECK(param_value(0u, &pv) && pv.param_value == 2.0f);

    /* a bad frame directly followed by a good one */
    rx_reset(&rx);
    buf[12] ^= 0x40u;
    buf[n - 1u] ^= 0x01u; /* the checksum's second byte */
    for (i = 0u; i < n; i++) {
        mrs_mav_feed(&mav, buf[i]);
    }
    send_set("FF_G1", 3.0f, MAV_PARAM_TYPE_REAL32);
    (void)drain(3u);
    CHECK(param_value(0u, &pv) && pv.param_value == 3.0f);
    CHECK(mav.stats.rx_bad_crc >= 2u);

    /* a message id unknown to the dialect: no CRC_EXTRA, counted with the bad checksums */
    {
        const uint32_t before = mav.stats.rx_bad_crc;
        const uint8_t unknown[] = {0xFDu, 1u, 0u, 0u, 0u, 255u, 190u, 0x34u, 0x12u, 0x00u, 7u, 0xAAu, 0xBBu};
        for (i = 0u; i < (uint16_t)sizeof unknown; i++) {
            mrs_mav_feed(&mav, unknown[i]);
        }
        CHECK_EQ_U(mav.stats.rx_bad_crc, before + 1u);
    }
    /* MAVLink 1 frames are understood too */
    {
        mavlink_status_t *ch = mavlink_get_channel_status(MAVLINK_COMM_0);
        ch->flags |= MAVLINK_STATUS_FLAG_OUT_MAVLINK1;
        rx_reset(&rx);
        send_read("FF_G1", -1);
        ch->flags &= (uint8_t)~MAVLINK_STATUS_FLAG_OUT_MAVLINK1;
        (void)drain(4u);
        CHECK(param_value(0u, &pv) && pv.param_value == 3.0f);
    }
    /* a ground station's HEARTBEAT: fine, ignored */
    {
        const uint32_t before = mav.stats.rx_ignored;
        (void)mavlink_msg_heartbeat_pack(GCS_SYS, GCS_COMP, &msg, MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0u, 0u, 0u);
        feed_msg(&msg);
        CHECK_EQ_U(mav.stats.rx_ignored, before + 1u);
    }
    /* COMMAND_INT is in the dialect though not handled: a ground station's is a good frame, ignored, unanswered */
    {
        const uint32_t before = mav.stats.rx_ignored;
        const uint32_t bad_before = mav.stats.rx_bad_crc;
        rx_reset(&rx);
        (void)mavlink_msg_command_int_pack(GCS_SYS, GCS_COMP, &msg, MRS_MAV_SYSID, MRS_MAV_COMPID, 0u,
                                           MAV_CMD_REQUEST_MESSAGE, 0u, 0u, (float)MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                           0.0f, 0.0f, 0.0f, 0, 0, 0.0f);
        feed_msg(&msg);
        (void)drain(5u);
        CHECK_EQ_U(mav.stats.rx_ignored, before + 1u);
        CHECK_EQ_U(mav.stats.rx_bad_crc, bad_before);
        CHECK_EQ_U(count_of(MAVLINK_MSG_ID_COMMAND_ACK), 0u);
    }
    /* a good frame of a common.xml message outside the dialect (SYSTEM_TIME, id 2, CRC_EXTRA 137 in common.xml):
     * the parser has no CRC_EXTRA for it, so it counts with the bad checksums */
    {
        const uint32_t before = mav.stats.rx_bad_crc;
        mavlink_status_t seal;
        memset(&msg, 0, sizeof msg);
        memset(&seal, 0, sizeof seal);
        msg.msgid = 2u;
        (void)mavlink_finalize_message_buffer(&msg, GCS_SYS, GCS_COMP, &seal, 12u, 12u, 137u);
        feed_msg(&msg);
        CHECK_EQ_U(mav.stats.rx_bad_crc, before + 1u);
    }
    CHECK(mav.stats.rx_bytes > 600u);
}

static void test_output_never_exceeds_size(void)
{
    uint32_t size;
    mavlink_message_t msg;
    uint8_t big[OUT_SIZE + 16u];
    for (size = 0u; size <= 200u; size++) {
        uint32_t k;
        uint32_t total = 0u;
        setup();
        (void)mavlink_msg_param_request_list_pack(GCS_SYS, GCS_COMP, &msg, MRS_MAV_SYSID, MRS_MAV_COMPID);
        feed_msg(&msg);
        send_command(MAV_CMD_REQUEST_MESSAGE, (float)MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0.0f);
        send_set("FF_G1", 99.0f, MAV_PARAM_TYPE_REAL32);
        for (k = 0u; k < 400u; k++) {
            uint32_t n;
            memset(big, 0xA5, sizeof big);
            n = mrs_mav_poll(&mav, k, &node, big, size);
            CHECK(n <= size);
            CHECK(big[size] == 0xA5u);
            rx_bytes(&rx, big, n);
            total += n;
        }
        CHECK_EQ_U(rx.bad, 0u);
        if (size >= MRS_MAV_FRAME_MAX) {
            /* everything gets through: the list, the version, the refusal, and the echo */
            CHECK_EQ_U(count_of(MAVLINK_MSG_ID_PARAM_VALUE), MRS_PARAM_COUNT + 1u);
            CHECK_EQ_U(count_of(MAVLINK_MSG_ID_AUTOPILOT_VERSION), 1u);
            CHECK_EQ_U(count_of(MAVLINK_MSG_ID_STATUSTEXT), 1u);
        }
        if (size < 21u) {
            CHECK_EQ_U(total, 0u); /* not even a HEARTBEAT fits */
        }
    }
    /* NULL safety */
    CHECK_EQ_U(mrs_mav_poll(NULL, 0u, &node, out, OUT_SIZE), 0u);
    CHECK_EQ_U(mrs_mav_poll(&mav, 0u, &node, NULL, OUT_SIZE), 0u);
    CHECK(mrs_mav_poll(&mav, 0u, NULL, out, OUT_SIZE) <= OUT_SIZE);
    mrs_mav_feed(NULL, 0xFDu);
    mrs_mav_init(NULL, &params, NULL, 0u);
    mrs_mav_note_frames(NULL, NULL, 3u);
    mrs_mav_store_done(NULL, MRS_MAV_STORED_FLASH);
    mrs_mav_load_done(NULL, 1, NULL);
    {
        mrs_mav_t blank;
        memset(&blank, 0, sizeof blank);
        mrs_mav_init(&blank, NULL, NULL, 0u); /* refused: stays blank */
        mrs_mav_feed(&blank, 0xFDu);
        CHECK_EQ_U(mrs_mav_poll(&blank, 0u, &node, out, OUT_SIZE), 0u);
    }
}

static void test_reply_queue_is_bounded(void)
{
    uint32_t i;
    setup();
    (void)drain(0u);
    rx_reset(&rx);
    for (i = 0u; i < 20u; i++) {
        send_read("", (int16_t)i);
    }
    CHECK_EQ_U(mav.stats.tx_dropped, 20u - MRS_MAV_QUEUE);
    (void)drain(1u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_PARAM_VALUE), MRS_MAV_QUEUE);
}

/* ------------------------------------------------------------------ build id, formatting */

static void test_build_id_note(void)
{
    uint8_t note[36];
    const uint8_t *desc = NULL;
    memset(note, 0, sizeof note);
    note[0] = 4u;  /* namesz */
    note[4] = 20u; /* descsz */
    note[8] = 3u;  /* NT_GNU_BUILD_ID */
    memcpy(&note[12], "GNU", 4u);
    memcpy(&note[16], BUILD_ID, 20u);
    CHECK_EQ_U(mrs_mav_build_id_note(note, sizeof note, &desc), 20u);
    CHECK(desc == &note[16]);
    CHECK_EQ_U(mrs_mav_build_id_note(note, 35u, &desc), 0u); /* descriptor beyond the size */
    CHECK(desc == NULL);
    note[8] = 1u;
    CHECK_EQ_U(mrs_mav_build_id_note(note, sizeof note, &desc), 0u);
    note[8] = 3u;
    note[13] = 'X';
    CHECK_EQ_U(mrs_mav_build_id_note(note, sizeof note, &desc), 0u);
    note[13] = 'N';
    note[4] = 0xFFu;
    note[7] = 0xFFu;
    CHECK_EQ_U(mrs_mav_build_id_note(note, sizeof note, &desc), 0u);
    CHECK_EQ_U(mrs_mav_build_id_note(NULL, sizeof note, &desc), 0u);
    CHECK_EQ_U(mrs_mav_build_id_note(note, sizeof note, NULL), 0u);
    /* a short build id leaves zeros */
    mrs_mav_init(&mav, &params, BUILD_ID, 4u);
    CHECK(mav.build_id[0] == 0u && mav.build_id[7] == 0u);
}

static void test_format_f32(void)
{
    static const struct {
        float value;
        const char *text;
    } cases[] = {
        {9.0f, "9"},
        {0.75f, "0.75"},
        {20.0f, "20"},
        {0.0f, "0"},
        {-0.0f, "-0"},
        {1e7f, "1e+07"},
        {123456.0f, "123456"},
        {1234567.0f, "1.23457e+06"},
        {0.0001f, "0.0001"},
        {0.00001f, "1e-05"},
        {-129.9f, "-129.9"},
        {2856.1f, "2856.1"},
        {0.1f, "0.1"},
        {200000.0f, "200000"},
        {999999.5f, "1e+06"},
        {0.1778f, "0.1778"},
        {3.4028235e38f, "3.40282e+38"},
        {1.17549435e-38f, "1.17549e-38"},
        {1.4e-45f, "1.4013e-45"},
    };
    char buf[32];
    char ref[32];
    size_t i;
    uint32_t k;
    uint32_t mismatches = 0u;
    uint32_t state = 12345u;
    for (i = 0u; i < sizeof cases / sizeof cases[0]; i++) {
        (void)mrs_mav_format_f32(buf, (uint32_t)sizeof buf, cases[i].value);
        if (strcmp(buf, cases[i].text) != 0) {
            printf("  format %.9g: got %s, expected %s\n", (double)cases[i].value, buf, cases[i].text);
        }
        CHECK(strcmp(buf, cases[i].text) == 0);
    }
    (void)mrs_mav_format_f32(buf, (uint32_t)sizeof buf, NAN);
    CHECK(strcmp(buf, "nan") == 0);
    (void)mrs_mav_format_f32(buf, (uint32_t)sizeof buf, -INFINITY);
    CHECK(strcmp(buf, "-inf") == 0);
    CHECK_EQ_U(mrs_mav_format_f32(buf, 4u, 123456.0f), 3u); /* truncated, terminated */
    CHECK(strcmp(buf, "123") == 0);
    CHECK_EQ_U(mrs_mav_format_f32(buf, 0u, 1.0f), 0u);
    CHECK_EQ_U(mrs_mav_format_f32(NULL, 8u, 1.0f), 0u);
    /* random finite floats against the C library's %g: the same text for 1e-7 <= |v| < 1e18 (exact integer
     * arithmetic), at most one off in the 6th digit outside (float arithmetic) */
    for (k = 0u; k < 50000u; k++) {
        float value;
        double magnitude;
        state = state * 1664525u + 1013904223u;
        memcpy(&value, &state, sizeof value);
        if (!isfinite(value)) {
            continue;
        }
        (void)mrs_mav_format_f32(buf, (uint32_t)sizeof buf, value);
        (void)snprintf(ref, sizeof ref, "%g", (double)value);
        magnitude = fabs((double)value);
        if (magnitude >= 1e-7 && magnitude < 1e18) {
            if (strcmp(buf, ref) != 0) {
                printf("  format %.9g: got %s, %%g gives %s\n", (double)value, buf, ref);
            }
            CHECK(strcmp(buf, ref) == 0);
        } else if (strcmp(buf, ref) != 0) {
            mismatches++;
            CHECK(fabs(strtod(buf, NULL) - (double)value) <= 1.5e-5 * magnitude);
        }
    }
    printf("  %%g: %u of 50000 random floats (outside 1e-7 .. 1e18) one off in the 6th digit\n", mismatches);
    /* ties go to even, as the C library's */
    (void)mrs_mav_format_f32(buf, (uint32_t)sizeof buf, 1234565.0f);
    CHECK(strcmp(buf, "1.23456e+06") == 0);
    (void)mrs_mav_format_f32(buf, (uint32_t)sizeof buf, 1234575.0f);
    CHECK(strcmp(buf, "1.23458e+06") == 0);
}

/* ------------------------------------------------------------------ store writer */

static void test_store_writer_round_trip(void)
{
    static uint8_t image[8192];
    static mrs_lut_t lut;
    mrs_params_t p;
    mrs_params_t back;
    uint32_t crc = 0u;
    uint32_t n;
    mrs_params_defaults(&p);
    p.ff_g1 = 1.25f;
    p.ctl_scheme = 2u;
    p.veh_timeout = 4321u;
    memset(image, 0xFF, sizeof image);
    n = mrs_store_write(&p, &MRS_LUT, image, (uint32_t)sizeof image);
    CHECK_EQ_U(n, mrs_store_size(MRS_LUT.n_v, MRS_LUT.n_m));
    CHECK(image[n] == 0xFFu); /* nothing past the content */
    CHECK_EQ_U(mrs_store_load(image, (uint32_t)sizeof image, &back, &crc, &lut), MRS_STORE_OK);
    CHECK(back.ff_g1 == 1.25f && back.ctl_scheme == 2u && back.veh_timeout == 4321u);
    CHECK_EQ_U(crc, mrs_params_crc(&p));
    CHECK(lut.n_v == MRS_LUT.n_v && lut.crc == MRS_LUT.crc && lut.current_A[7] == MRS_LUT.current_A[7]);
    /* refused: too small, NULL, a non-finite value, a bad table size */
    CHECK_EQ_U(mrs_store_write(&p, &MRS_LUT, image, n - 1u), 0u);
    CHECK_EQ_U(mrs_store_write(NULL, &MRS_LUT, image, n), 0u);
    CHECK_EQ_U(mrs_store_write(&p, NULL, image, n), 0u);
    CHECK_EQ_U(mrs_store_write(&p, &MRS_LUT, NULL, n), 0u);
    p.cur_kp = NAN;
    CHECK_EQ_U(mrs_store_write(&p, &MRS_LUT, image, (uint32_t)sizeof image), 0u);
    mrs_params_defaults(&p);
    lut = MRS_LUT;
    lut.current_A[3] = INFINITY;
    CHECK_EQ_U(mrs_store_write(&p, &lut, image, (uint32_t)sizeof image), 0u);
    lut = MRS_LUT;
    lut.n_v = 1u;
    CHECK_EQ_U(mrs_store_write(&p, &lut, image, (uint32_t)sizeof image), 0u);
}

/* ------------------------------------------------------------------ boot notices */

/* The port's boot report comes whole: the reset cause and the store's refusal, one STATUSTEXT each, the longest
 * refusal (a 16-character parameter name out of range) included; both only once a ground station talks. */
static void test_boot_notices_are_never_cut(void)
{
    static const mrs_store_status_t statuses[] = {MRS_STORE_BAD_MAGIC, MRS_STORE_BAD_VERSION,    MRS_STORE_BAD_SIZE,
                                                  MRS_STORE_BAD_TABLE, MRS_STORE_BAD_CRC,        MRS_STORE_BAD_VALUE,
                                                  MRS_STORE_BAD_RANGE, MRS_STORE_BAD_PARAMS_CRC, MRS_STORE_BAD_LUT};
    char reason[MRS_MAV_TEXT_MAX + 1u];
    char longest[MRS_MAV_TEXT_MAX + 1u];
    char expected[2u * MRS_MAV_TEXT_MAX];
    char text[MRS_MAV_TEXT_MAX + 1u];
    uint8_t severity = 0u;
    mavlink_message_t msg;
    uint32_t k;
    uint32_t i;
    uint16_t bad;
    longest[0] = '\0';
    /* every refusal, with every parameter for the two that name one: the longest reason */
    for (k = 0u; k < sizeof statuses / sizeof statuses[0]; k++) {
        for (bad = 0u; bad <= (uint16_t)MRS_PARAM_COUNT; bad++) {
            const uint32_t n = mrs_store_reason(reason, (uint32_t)sizeof reason, statuses[k], bad);
            CHECK(n < MRS_MAV_TEXT_MAX); /* never cut by the buffer itself */
            if (n > (uint32_t)strlen(longest)) {
                memcpy(longest, reason, n + 1u);
            }
        }
    }
    CHECK(strncmp(longest, "BAD_", 4u) == 0 && strchr(longest, ' ') != NULL); /* one that names a parameter */
    snprintf(expected, sizeof expected, "%s%s", MRS_MAV_STORE_REFUSED, longest);
    CHECK((uint32_t)strlen(expected) <= MRS_MAV_TEXT_MAX);

    setup();
    mrs_mav_boot_notice(&mav, "brown-out reset", longest);
    (void)drain(0u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_STATUSTEXT), 0u); /* nobody is listening yet */
    rx_reset(&rx);
    (void)mavlink_msg_heartbeat_pack(GCS_SYS, GCS_COMP, &msg, MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0u, 0u, 0u);
    feed_msg(&msg);
    (void)drain(1u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_STATUSTEXT), 2u);
    CHECK(statustext(0u, text, &severity) && strcmp(text, "brown-out reset") == 0);
    CHECK_EQ_U(severity, MAV_SEVERITY_CRITICAL);
    CHECK(statustext(1u, text, &severity) && strcmp(text, expected) == 0);
    CHECK_EQ_U(severity, MAV_SEVERITY_CRITICAL);
    rx_reset(&rx); /* sent once */
    feed_msg(&msg);
    (void)drain(2u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_STATUSTEXT), 0u);

    /* only a refusal (a power-on reset), only a reset (a good store), nothing */
    for (i = 0u; i < 3u; i++) {
        setup();
        mrs_mav_boot_notice(&mav, (i == 1u) ? "watchdog reset" : "", (i == 0u) ? "BAD_CRC" : NULL);
        feed_msg(&msg);
        (void)drain(1u);
        CHECK_EQ_U(count_of(MAVLINK_MSG_ID_STATUSTEXT), (i < 2u) ? 1u : 0u);
        (void)statustext(0u, text, NULL);
        CHECK(strcmp(text, (i == 0u) ? "store refused: BAD_CRC" : ((i == 1u) ? "watchdog reset" : "")) == 0);
    }
    /* beyond MRS_MAV_NOTICES the last waiting one is replaced; NULL safety */
    setup();
    mrs_mav_notice(&mav, MAV_SEVERITY_INFO, "one");
    mrs_mav_notice(&mav, MAV_SEVERITY_INFO, "two");
    mrs_mav_notice(&mav, MAV_SEVERITY_INFO, "three");
    mrs_mav_boot_notice(NULL, "watchdog reset", "BAD_CRC");
    feed_msg(&msg);
    (void)drain(1u);
    CHECK_EQ_U(count_of(MAVLINK_MSG_ID_STATUSTEXT), 2u);
    CHECK(statustext(0u, text, NULL) && strcmp(text, "one") == 0);
    CHECK(statustext(1u, text, NULL) && strcmp(text, "three") == 0);
}

int main(void)
{
    RUN(test_heartbeat_and_status_timing);
    RUN(test_list_stream_of_all_parameters);
    RUN(test_read_by_index_and_name);
    RUN(test_set_accepted_and_echoed);
    RUN(test_set_refused);
    RUN(test_commands);
    RUN(test_bad_crc_counted_and_ignored);
    RUN(test_output_never_exceeds_size);
    RUN(test_reply_queue_is_bounded);
    RUN(test_build_id_note);
    RUN(test_format_f32);
    RUN(test_store_writer_round_trip);
    RUN(test_boot_notices_are_never_cut);
    return mrs_test_summary();
}
