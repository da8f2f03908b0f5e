/* Unit tests of the SLCAN codec (firmware/port/common/mrs_slcan.c): every command and its reply, standard,
 * extended and remote frames, hex case, malformed lines (bad hex, data length, DLC 9, id out of range),
 * overlong lines and the recovery after them, the closed channel, the encoder (all lengths, small buffers),
 * a SENSORS + SYNC exchange through the node, NULL safety.
 * Built and run by `make -C firmware host-tests` under AddressSanitizer + UndefinedBehaviorSanitizer. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "mrs_can_crc_gen.h"
#include "mrs_can_gen.h"
#include "mrs_node.h"
#include "mrs_slcan.h"
#include "mrs_test.h"

/* ------------------------------------------------------------------ helpers */

/* What a run of bytes produced: the frames, the replies (concatenated) and how many of each result. */
typedef struct {
    mrs_frame_t frames[8];
    uint32_t n_frames;
    char replies[128];
    uint32_t replies_len;
    uint32_t n_replies;
    uint32_t n_none;
} feed_result_t;

static mrs_slcan_t slcan;
static mrs_node_t node; /* static: mrs_node_t holds the whole core state */

static feed_result_t feed_bytes(mrs_slcan_t *s, const char *text, size_t n)
{
    feed_result_t r;
    size_t k;
    memset(&r, 0, sizeof r);
    for (k = 0u; k < n; k++) {
        mrs_frame_t f;
        char reply[MRS_SLCAN_REPLY_MAX];
        uint32_t reply_len = 0xFFFFu;
        int res;
        memset(&f, 0xEE, sizeof f);
        res = mrs_slcan_feed(s, (uint8_t)text[k], &f, reply, sizeof reply, &reply_len);
        if (res == MRS_SLCAN_FRAME) {
            CHECK_EQ_U(reply_len, 0u);
            if (r.n_frames < 8u) {
                r.frames[r.n_frames] = f;
            }
            r.n_frames++;
        } else if (res == MRS_SLCAN_REPLY) {
            CHECK(reply_len >= 1u && reply_len <= sizeof reply);
            if (reply_len <= sizeof reply && r.replies_len + reply_len <= sizeof r.replies - 1u) {
                memcpy(&r.replies[r.replies_len], reply, reply_len);
                r.replies_len += reply_len;
            }
            r.n_replies++;
        } else {
            CHECK_EQ_U(res, MRS_SLCAN_NONE);
            CHECK_EQ_U(reply_len, 0u);
            r.n_none++;
        }
    }
    r.replies[r.replies_len] = '\0';
    return r;
}

static feed_result_t feed(mrs_slcan_t *s, const char *text)
{
    return feed_bytes(s, text, strlen(text));
}

static void open_channel(mrs_slcan_t *s)
{
    feed_result_t r;
    mrs_slcan_init(s);
    r = feed(s, "O\r");
    CHECK(strcmp(r.replies, "\r") == 0);
    CHECK_EQ_U(s->open, 1u);
}

static int stats_consistent(const mrs_slcan_t *s)
{
    const mrs_slcan_stats_t *st = &s->stats;
    return st->lines == st->frames + st->commands + st->errors + st->overflows + st->rejected_closed;
}

/* One line that must be refused as malformed: BEL, errors + 1, no frame. */
static void check_malformed(const char *line)
{
    const uint32_t errors = slcan.stats.errors;
    const feed_result_t r = feed(&slcan, line);
    if (r.n_frames != 0u || strcmp(r.replies, "\a") != 0 || slcan.stats.errors != errors + 1u) {
        printf("  line %s: %u frames, reply %s\n", line, (unsigned)r.n_frames,
               r.replies_len == 0u ? "(none)" : (r.replies[0] == '\a' ? "BEL" : r.replies));
    }
    CHECK_EQ_U(r.n_frames, 0u);
    CHECK(strcmp(r.replies, "\a") == 0);
    CHECK_EQ_U(slcan.stats.errors, errors + 1u);
    CHECK_EQ_U(slcan.len, 0u); /* the next line starts clean */
}

/* One line that must give exactly one frame and no reply. */
static mrs_frame_t check_frame(const char *line)
{
    const feed_result_t r = feed(&slcan, line);
    mrs_frame_t f;
    memset(&f, 0, sizeof f);
    if (r.n_frames != 1u) {
        printf("  line %s: %u frames\n", line, (unsigned)r.n_frames);
    }
    CHECK_EQ_U(r.n_frames, 1u);
    CHECK_EQ_U(r.n_replies, 0u);
    if (r.n_frames >= 1u) {
        f = r.frames[0];
    }
    return f;
}

static mrs_frame_t sealed(uint32_t id, const uint8_t *payload7, uint8_t counter)
{
    mrs_frame_t f;
    memset(&f, 0, sizeof f);
    f.id = id;
    f.len = 8u;
    memcpy(f.data, payload7, 7u);
    f.data[MRS_CAN_COUNTER_BYTE] = (uint8_t)((f.data[MRS_CAN_COUNTER_BYTE] & 0x0Fu) | (uint8_t)(counter << 4));
    mrs_can_seal(f.data);
    return f;
}

/* ------------------------------------------------------------------ tests */

static void test_init(void)
{
    memset(&slcan, 0x5A, sizeof slcan);
    mrs_slcan_init(&slcan);
    CHECK_EQ_U(slcan.len, 0u);
    CHECK_EQ_U(slcan.discarding, 0u);
    CHECK_EQ_U(slcan.open, 0u);
    CHECK_EQ_U(slcan.stats.lines, 0u);
    CHECK_EQ_U(slcan.stats.frames, 0u);
    CHECK_EQ_U(slcan.stats.commands, 0u);
    CHECK_EQ_U(slcan.stats.errors, 0u);
    CHECK_EQ_U(slcan.stats.overflows, 0u);
    CHECK_EQ_U(slcan.stats.rejected_closed, 0u);
    CHECK_EQ_U(sizeof slcan.line, 26u); /* 'T' + 8 id + 1 DLC + 16 data */
}

static void test_commands(void)
{
    static const char *const ok[] = {"S0\r", "S1\r", "S2\r",    "S3\r",    "S4\r", "S5\r", "S6\r",
                                     "S7\r", "S8\r", "s031C\r", "sabcd\r", "Z0\r", "Z1\r"};
    feed_result_t r;
    size_t k;
    mrs_slcan_init(&slcan);
    r = feed(&slcan, "O\r");
    CHECK(strcmp(r.replies, "\r") == 0);
    CHECK_EQ_U(slcan.open, 1u);
    r = feed(&slcan, "C\r");
    CHECK(strcmp(r.replies, "\r") == 0);
    CHECK_EQ_U(slcan.open, 0u);
    r = feed(&slcan, "V\r");
    CHECK(strcmp(r.replies, "V1013\r") == 0);
    r = feed(&slcan, "N\r");
    CHECK(strcmp(r.replies, "NMRS1\r") == 0);
    r = feed(&slcan, "F\r");
    CHECK(strcmp(r.replies, "F00\r") == 0);
    for (k = 0u; k < sizeof ok / sizeof ok[0]; k++) {
        r = feed(&slcan, ok[k]);
        CHECK(strcmp(r.replies, "\r") == 0);
        CHECK_EQ_U(r.n_replies, 1u);
    }
    CHECK_EQ_U(slcan.stats.commands, 5u + sizeof ok / sizeof ok[0]);
    CHECK_EQ_U(slcan.stats.errors, 0u);
    CHECK_EQ_U(slcan.open, 0u); /* none of these opens the channel */
    /* an empty line: nothing, and not counted */
    r = feed(&slcan, "\r\r\n\r");
    CHECK_EQ_U(r.n_replies, 0u);
    CHECK_EQ_U(r.n_frames, 0u);
    CHECK_EQ_U(slcan.stats.lines, slcan.stats.commands);
    /* '\n' is ignored anywhere */
    r = feed(&slcan, "\nO\n\r\n");
    CHECK(strcmp(r.replies, "\r") == 0);
    CHECK_EQ_U(slcan.open, 1u);
    CHECK(stats_consistent(&slcan));
}

static void test_unknown_commands(void)
{
    static const char *const bad[] = {"X\r",  "o\r",   "v\r",  "OO\r", "O1\r",   "C0\r",     "S\r",
                                      "S9\r", "S10\r", "SA\r", "s\r",  "s031\r", "s031C0\r", "s03G1\r",
                                      "Z\r",  "Z2\r",  "L\r",  "VV\r", "\a\r",   " O\r",     "O \r"};
    size_t k;
    mrs_slcan_init(&slcan);
    for (k = 0u; k < sizeof bad / sizeof bad[0]; k++) {
        check_malformed(bad[k]);
    }
    CHECK_EQ_U(slcan.stats.commands, 0u);
    CHECK_EQ_U(slcan.open, 0u);
    CHECK(stats_consistent(&slcan));
}

/* What python-can's slcan interface writes when it opens with a bitrate: close, bitrate, the empty data
 * bitrate ("" + '\r'), open, and open once more. */
static void test_python_can_open_sequence(void)
{
    feed_result_t r;
    mrs_slcan_init(&slcan);
    r = feed(&slcan, "C\rS6\r\rO\rO\r");
    CHECK(strcmp(r.replies, "\r\r\r\r") == 0);
    CHECK_EQ_U(r.n_replies, 4u);
    CHECK_EQ_U(slcan.open, 1u);
    CHECK_EQ_U(slcan.stats.errors, 0u);
    CHECK_EQ_U(slcan.stats.commands, 4u);
    (void)check_frame("t1000\r");
    /* shutdown: 'C' */
    r = feed(&slcan, "C\r");
    CHECK(strcmp(r.replies, "\r") == 0);
    CHECK_EQ_U(slcan.open, 0u);
}

/* No reply could be read by python-can as a frame: it decodes lines starting with t T x r R d D b B. */
static void test_replies_are_not_frames(void)
{
    static const char *const lines[] = {"O\r", "C\r", "S6\r", "s031C\r", "V\r", "N\r", "F\r", "Z0\r", "X\r", "t800\r"};
    size_t k;
    mrs_slcan_init(&slcan);
    for (k = 0u; k < sizeof lines / sizeof lines[0]; k++) {
        const feed_result_t r = feed(&slcan, lines[k]);
        CHECK_EQ_U(r.n_replies, 1u);
        CHECK(r.replies_len >= 1u);
        CHECK(strchr("tTxrRdDbB", r.replies[0]) == NULL);
        /* python-can ends a reply at '\r' or '\a', which is the last byte */
        CHECK(r.replies[r.replies_len - 1u] == '\r' || r.replies[r.replies_len - 1u] == '\a');
        CHECK(strcspn(r.replies, "\r\a") == r.replies_len - 1u);
    }
}

static void test_standard_frame(void)
{
    mrs_frame_t f;
    open_channel(&slcan);
    f = check_frame("t10080123456789ABCDEF\r");
    CHECK_EQ_U(f.id, 0x100u);
    CHECK_EQ_U(f.len, 8u);
    CHECK_EQ_U(f.data[0], 0x01u);
    CHECK_EQ_U(f.data[3], 0x67u);
    CHECK_EQ_U(f.data[7], 0xEFu);
    f = check_frame("t7FF0\r");
    CHECK_EQ_U(f.id, 0x7FFu);
    CHECK_EQ_U(f.len, 0u);
    CHECK_EQ_U(f.data[0], 0u); /* unused bytes are zero */
    f = check_frame("t0002A55A\r");
    CHECK_EQ_U(f.id, 0u);
    CHECK_EQ_U(f.len, 2u);
    CHECK_EQ_U(f.data[0], 0xA5u);
    CHECK_EQ_U(f.data[1], 0x5Au);
    CHECK_EQ_U(f.data[2], 0u);
    CHECK_EQ_U(slcan.stats.frames, 3u);
    CHECK(stats_consistent(&slcan));
}

static void test_case_insensitive_hex(void)
{
    mrs_frame_t f;
    open_channel(&slcan);
    f = check_frame("t10a4abcdefAB\r");
    CHECK_EQ_U(f.id, 0x10Au);
    CHECK_EQ_U(f.len, 4u);
    CHECK_EQ_U(f.data[0], 0xABu);
    CHECK_EQ_U(f.data[1], 0xCDu);
    CHECK_EQ_U(f.data[2], 0xEFu);
    CHECK_EQ_U(f.data[3], 0xABu);
    f = check_frame("T1aBcDeF01fF\r");
    CHECK_EQ_U(f.id, 0x1ABCDEF0u | MRS_SLCAN_EFF_FLAG);
    CHECK_EQ_U(f.len, 1u);
    CHECK_EQ_U(f.data[0], 0xFFu);
}

static void test_extended_frame(void)
{
    mrs_frame_t f;
    mrs_params_t p;
    open_channel(&slcan);
    f = check_frame("T123456782AABB\r");
    CHECK_EQ_U(f.id, 0x12345678u | MRS_SLCAN_EFF_FLAG);
    CHECK_EQ_U(f.len, 2u);
    CHECK_EQ_U(f.data[1], 0xBBu);
    f = check_frame("T1FFFFFFF0\r");
    CHECK_EQ_U(f.id, 0x1FFFFFFFu | MRS_SLCAN_EFF_FLAG);
    /* an extended id that is a node id is still not the node's frame */
    f = check_frame("T0000010080000000000000000\r");
    CHECK_EQ_U(f.id, 0x100u | MRS_SLCAN_EFF_FLAG);
    mrs_params_defaults(&p);
    mrs_node_init(&node, &p, mrs_params_crc(&p), &MRS_LUT);
    CHECK(mrs_node_receive(&node, &f) == 0);
    CHECK_EQ_U(node.stats.rx_bad_length, 1u);
    check_malformed("T200000000\r"); /* > 0x1FFFFFFF */
    check_malformed("TFFFFFFFF0\r");
    check_malformed("T1234567\r"); /* 7 id digits and no DLC */
    check_malformed("T12345670\r");
    check_malformed("T1234567G0\r");
}

static void test_remote_frames(void)
{
    mrs_frame_t f;
    open_channel(&slcan);
    f = check_frame("r1003\r");
    CHECK_EQ_U(f.id, 0x100u | MRS_SLCAN_RTR_FLAG);
    CHECK_EQ_U(f.len, 3u);
    CHECK_EQ_U(f.data[0], 0u);
    f = check_frame("r7ff0\r");
    CHECK_EQ_U(f.id, 0x7FFu | MRS_SLCAN_RTR_FLAG);
    CHECK_EQ_U(f.len, 0u);
    f = check_frame("R000001008\r");
    CHECK_EQ_U(f.id, 0x100u | MRS_SLCAN_RTR_FLAG | MRS_SLCAN_EFF_FLAG);
    CHECK_EQ_U(f.len, 8u);
    check_malformed("r100\r");    /* no DLC */
    check_malformed("r1009\r");   /* DLC 9 */
    check_malformed("r1001AA\r"); /* data after a remote DLC */
    check_malformed("r8000\r");   /* > 0x7FF */
    check_malformed("R200000000\r");
    check_malformed("R0000010\r");
    CHECK(stats_consistent(&slcan));
}

static void test_bad_hex(void)
{
    open_channel(&slcan);
    check_malformed("tG001AA\r"); /* id */
    check_malformed("t1g01AA\r");
    check_malformed("t10 1AA\r");
    check_malformed("t1001AG\r"); /* data */
    check_malformed("t1001gA\r");
    check_malformed("t1002AA-1\r");
    check_malformed("t1001 A\r");
    check_malformed("t1001A\n\r"); /* '\n' is ignored: 1 digit */
    check_malformed("t10x1AA\r");
    check_malformed("t1001\xAA\xAA\r");
    {
        static const char with_nul[] = {'t', '1', '0', '0', '1', 'A', '\0', '\r'};
        const uint32_t errors = slcan.stats.errors;
        const feed_result_t r = feed_bytes(&slcan, with_nul, sizeof with_nul);
        CHECK_EQ_U(r.n_frames, 0u);
        CHECK(strcmp(r.replies, "\a") == 0);
        CHECK_EQ_U(slcan.stats.errors, errors + 1u);
    }
    CHECK_EQ_U(slcan.stats.frames, 0u);
    /* a '\n' inside a valid line changes nothing */
    (void)check_frame("t10\n01A\nA\r");
}

static void test_wrong_data_length(void)
{
    open_channel(&slcan);
    check_malformed("t1002AA\r");   /* short */
    check_malformed("t1001AABB\r"); /* long */
    check_malformed("t1001A\r");    /* odd */
    check_malformed("t1000AA\r");
    check_malformed("t1008001122334455667\r"); /* 15 digits */
    check_malformed("t100800112233445566778\r");
    check_malformed("t10\r");
    check_malformed("t\r");
    check_malformed("T\r");
    check_malformed("r\r");
    check_malformed("T123456781\r");
    CHECK_EQ_U(slcan.stats.frames, 0u);
}

static void test_dlc_out_of_range(void)
{
    open_channel(&slcan);
    check_malformed("t1009001122334455667788\r");
    check_malformed("t100900112233445566778899\r");
    check_malformed("t100:\r");
    check_malformed("t100/\r");
    check_malformed("t100A\r");
    check_malformed("T0000010090011223344556677\r"); /* 26 characters, DLC 9 */
}

static void test_standard_id_range(void)
{
    mrs_frame_t f;
    open_channel(&slcan);
    check_malformed("t8000\r");
    check_malformed("tFFF0\r");
    check_malformed("t8001AA\r");
    f = check_frame("t7FF1AA\r");
    CHECK_EQ_U(f.id, 0x7FFu);
}

static void test_overflow_and_recovery(void)
{
    char longline[200];
    feed_result_t r;
    mrs_frame_t f;
    open_channel(&slcan);
    /* exactly MRS_SLCAN_LINE_MAX characters: the longest valid line is accepted */
    f = check_frame("T1FFFFFFF80011223344556677\r");
    CHECK_EQ_U(f.id, 0x1FFFFFFFu | MRS_SLCAN_EFF_FLAG);
    CHECK_EQ_U(f.data[7], 0x77u);
    /* one more: discarded up to the '\r', BEL once, not an error */
    r = feed(&slcan, "T1FFFFFFF800112233445566778\r");
    CHECK_EQ_U(r.n_frames, 0u);
    CHECK(strcmp(r.replies, "\a") == 0);
    CHECK_EQ_U(slcan.stats.overflows, 1u);
    CHECK_EQ_U(slcan.stats.errors, 0u);
    /* a long run with frame-like text and '\n' inside: one overflow, one BEL at its '\r' */
    memset(longline, 'A', sizeof longline);
    memcpy(&longline[40], "\nt1000\n", 7u);
    longline[sizeof longline - 1u] = '\r';
    r = feed_bytes(&slcan, longline, sizeof longline - 1u);
    CHECK_EQ_U(r.n_replies, 0u);
    CHECK_EQ_U(slcan.discarding, 1u);
    CHECK_EQ_U(slcan.stats.overflows, 1u); /* counted at the '\r' */
    r = feed_bytes(&slcan, &longline[sizeof longline - 1u], 1u);
    CHECK(strcmp(r.replies, "\a") == 0);
    CHECK_EQ_U(slcan.stats.overflows, 2u);
    CHECK_EQ_U(slcan.discarding, 0u);
    /* the next line is read normally */
    f = check_frame("t1001AB\r");
    CHECK_EQ_U(f.id, 0x100u);
    CHECK_EQ_U(f.data[0], 0xABu);
    r = feed(&slcan, "V\r");
    CHECK(strcmp(r.replies, "V1013\r") == 0);
    CHECK_EQ_U(slcan.stats.overflows, 2u);
    CHECK(stats_consistent(&slcan));
    /* a corrupted length is not used as an index: that line is discarded */
    slcan.len = 200u;
    r = feed(&slcan, "t1000\r");
    CHECK_EQ_U(r.n_frames, 0u);
    CHECK(strcmp(r.replies, "\a") == 0);
    CHECK_EQ_U(slcan.stats.overflows, 3u);
    (void)check_frame("t1000\r");
}

static void test_closed_channel(void)
{
    feed_result_t r;
    mrs_frame_t f;
    mrs_slcan_init(&slcan);
    r = feed(&slcan, "t1001AA\r");
    CHECK_EQ_U(r.n_frames, 0u);
    CHECK(strcmp(r.replies, "\a") == 0);
    CHECK_EQ_U(slcan.stats.rejected_closed, 1u);
    CHECK_EQ_U(slcan.stats.errors, 0u);
    r = feed(&slcan, "T000001001AA\rr1000\r");
    CHECK_EQ_U(r.n_frames, 0u);
    CHECK_EQ_U(slcan.stats.rejected_closed, 3u);
    /* a malformed line is an error, open or not */
    check_malformed("t1002AA\r");
    CHECK_EQ_U(slcan.stats.rejected_closed, 3u);
    r = feed(&slcan, "O\r");
    CHECK(strcmp(r.replies, "\r") == 0);
    f = check_frame("t1001AA\r");
    CHECK_EQ_U(f.id, 0x100u);
    r = feed(&slcan, "C\rt1001AA\r");
    CHECK(strcmp(r.replies, "\r\a") == 0);
    CHECK_EQ_U(r.n_frames, 0u);
    CHECK_EQ_U(slcan.stats.rejected_closed, 4u);
    CHECK_EQ_U(slcan.stats.frames, 1u);
    CHECK(stats_consistent(&slcan));
}

static void test_encode_all_lengths_round_trip(void)
{
    static const uint32_t ids[] = {0x000u, 0x080u, 0x100u, 0x2ABu, 0x7FFu};
    uint32_t i;
    uint32_t len;
    open_channel(&slcan);
    for (i = 0u; i < sizeof ids / sizeof ids[0]; i++) {
        for (len = 0u; len <= 8u; len++) {
            mrs_frame_t f;
            mrs_frame_t back;
            char out[MRS_SLCAN_ENCODE_MAX + 1u];
            uint32_t n;
            uint32_t k;
            memset(&f, 0, sizeof f);
            f.id = ids[i];
            f.len = (uint8_t)len;
            for (k = 0u; k < len; k++) {
                f.data[k] = (uint8_t)(0x9Fu * (k + 1u) + i);
            }
            memset(out, 0, sizeof out);
            n = mrs_slcan_encode(&f, out, MRS_SLCAN_ENCODE_MAX);
            CHECK_EQ_U(n, 6u + 2u * len);
            CHECK(out[0] == 't');
            CHECK(out[4] == (char)('0' + len));
            CHECK(out[n - 1u] == '\r');
            CHECK(strspn(&out[1], "0123456789ABCDEF") == n - 2u); /* upper case */
            back = check_frame(out);
            CHECK_EQ_U(back.id, f.id);
            CHECK_EQ_U(back.len, f.len);
            CHECK(memcmp(back.data, f.data, sizeof f.data) == 0);
        }
    }
    {
        mrs_frame_t f;
        char out[MRS_SLCAN_ENCODE_MAX + 1u];
        static const uint8_t data[8] = {0x01u, 0x23u, 0x45u, 0x67u, 0x89u, 0xABu, 0xCDu, 0xEFu};
        memset(&f, 0, sizeof f);
        f.id = 0x2Au;
        f.len = 8u;
        memcpy(f.data, data, sizeof data);
        memset(out, 0, sizeof out);
        CHECK_EQ_U(mrs_slcan_encode(&f, out, sizeof out), 22u);
        CHECK(strcmp(out, "t02A80123456789ABCDEF\r") == 0);
        f.len = 0u;
        memset(out, 0, sizeof out);
        CHECK_EQ_U(mrs_slcan_encode(&f, out, sizeof out), 6u);
        CHECK(strcmp(out, "t02A0\r") == 0);
    }
}

static void test_encode_small_buffer_and_range(void)
{
    mrs_frame_t f;
    char out[32];
    uint32_t size;
    memset(&f, 0, sizeof f);
    f.id = 0x300u;
    f.len = 8u;
    f.data[0] = 0x11u;
    for (size = 0u; size < 22u; size++) {
        memset(out, '#', sizeof out);
        CHECK_EQ_U(mrs_slcan_encode(&f, out, size), 0u);
        CHECK(out[0] == '#'); /* nothing written */
    }
    memset(out, '#', sizeof out);
    CHECK_EQ_U(mrs_slcan_encode(&f, out, 22u), 22u);
    CHECK(out[22] == '#');
    f.len = 3u;
    CHECK_EQ_U(mrs_slcan_encode(&f, out, 11u), 0u);
    CHECK_EQ_U(mrs_slcan_encode(&f, out, 12u), 12u);
    /* not a standard data frame */
    memset(out, '#', sizeof out);
    f.len = 9u;
    CHECK_EQ_U(mrs_slcan_encode(&f, out, sizeof out), 0u);
    f.len = 8u;
    f.id = 0x800u;
    CHECK_EQ_U(mrs_slcan_encode(&f, out, sizeof out), 0u);
    f.id = 0x100u | MRS_SLCAN_EFF_FLAG;
    CHECK_EQ_U(mrs_slcan_encode(&f, out, sizeof out), 0u);
    f.id = 0x100u | MRS_SLCAN_RTR_FLAG;
    CHECK_EQ_U(mrs_slcan_encode(&f, out, sizeof out), 0u);
    CHECK(out[0] == '#');
}

static void test_small_reply_buffer(void)
{
    mrs_frame_t f;
    char reply[8];
    uint32_t reply_len = 99u;
    mrs_slcan_init(&slcan);
    memset(reply, '#', sizeof reply);
    CHECK(mrs_slcan_feed(&slcan, (uint8_t)'V', &f, reply, 5u, &reply_len) == MRS_SLCAN_NONE);
    CHECK(mrs_slcan_feed(&slcan, (uint8_t)'\r', &f, reply, 5u, &reply_len) == MRS_SLCAN_NONE);
    CHECK_EQ_U(reply_len, 0u);
    CHECK(reply[0] == '#'); /* "V1013\r" does not fit in 5: not written */
    CHECK(mrs_slcan_feed(&slcan, (uint8_t)'V', &f, reply, 6u, &reply_len) == MRS_SLCAN_NONE);
    CHECK(mrs_slcan_feed(&slcan, (uint8_t)'\r', &f, reply, 6u, &reply_len) == MRS_SLCAN_REPLY);
    CHECK_EQ_U(reply_len, 6u);
    CHECK(memcmp(reply, "V1013\r", 6u) == 0);
    CHECK(reply[6] == '#');
    /* with no room at all a command still takes effect */
    memset(reply, '#', sizeof reply);
    CHECK(mrs_slcan_feed(&slcan, (uint8_t)'O', &f, reply, 0u, &reply_len) == MRS_SLCAN_NONE);
    CHECK(mrs_slcan_feed(&slcan, (uint8_t)'\r', &f, reply, 0u, &reply_len) == MRS_SLCAN_NONE);
    CHECK_EQ_U(slcan.open, 1u);
    CHECK(mrs_slcan_feed(&slcan, (uint8_t)'X', &f, reply, 0u, &reply_len) == MRS_SLCAN_NONE);
    CHECK(mrs_slcan_feed(&slcan, (uint8_t)'\r', &f, reply, 0u, &reply_len) == MRS_SLCAN_NONE);
    CHECK(reply[0] == '#');
    CHECK_EQ_U(slcan.stats.commands, 3u);
    CHECK_EQ_U(slcan.stats.errors, 1u);
}

/* SLCAN lines of real frames (SENSORS at rest, then SYNC) through the node: the step's STATUS and COMMAND
 * come back as lines python-can decodes. */
static void test_node_exchange(void)
{
    static const uint8_t zero7[7] = {0u, 0u, 0u, 0u, 0u, 0u, 0u};
    struct mrs_can_sensors_t m;
    mrs_params_t p;
    mrs_frame_t in[2];
    mrs_frame_t out[MRS_NODE_MAX_OUT];
    char line[MRS_SLCAN_ENCODE_MAX + 1u];
    uint32_t k;
    uint32_t n;
    uint32_t steps = 0u;
    memset(&m, 0, sizeof m);
    memset(&in[0], 0, sizeof in[0]);
    m.load_n = mrs_can_sensors_load_n_encode(1068.0f);
    m.seat_accel_ms2 = mrs_can_sensors_seat_accel_ms2_encode(MRS_G_MS2);
    in[0].id = MRS_CAN_SENSORS_FRAME_ID;
    in[0].len = 8u;
    (void)mrs_can_sensors_pack(in[0].data, &m, sizeof in[0].data);
    mrs_can_seal(in[0].data);
    in[1] = sealed(MRS_CAN_SYNC_FRAME_ID, zero7, 0u);
    mrs_params_defaults(&p);
    mrs_node_init(&node, &p, mrs_params_crc(&p), &MRS_LUT);
    open_channel(&slcan);
    for (k = 0u; k < 2u; k++) {
        mrs_frame_t f;
        memset(line, 0, sizeof line);
        CHECK(mrs_slcan_encode(&in[k], line, sizeof line) == 22u);
        f = check_frame(line);
        CHECK(memcmp(&f, &in[k], sizeof f) == 0);
        if (mrs_node_receive(&node, &f) == 1) {
            n = mrs_node_step(&node, out, MRS_NODE_MAX_OUT);
            steps++;
            CHECK_EQ_U(n, 2u);
            memset(line, 0, sizeof line);
            CHECK_EQ_U(mrs_slcan_encode(&out[0], line, sizeof line), 22u);
            CHECK(strncmp(line, "t3008", 5u) == 0); /* STATUS first */
            memset(line, 0, sizeof line);
            CHECK_EQ_U(mrs_slcan_encode(&out[1], line, sizeof line), 22u);
            CHECK(strncmp(line, "t2008", 5u) == 0); /* then COMMAND */
        }
    }
    CHECK_EQ_U(steps, 1u);
    CHECK_EQ_U(node.stats.rx_crc_errors, 0u);
    CHECK_EQ_U(node.stats.rx_frames, 2u);
}

static void test_null_safety(void)
{
    mrs_frame_t f;
    char reply[8];
    uint32_t reply_len = 7u;
    mrs_slcan_init(NULL);
    mrs_slcan_init(&slcan);
    CHECK(mrs_slcan_feed(NULL, (uint8_t)'O', &f, reply, sizeof reply, &reply_len) == MRS_SLCAN_NONE);
    CHECK(mrs_slcan_feed(&slcan, (uint8_t)'O', NULL, reply, sizeof reply, &reply_len) == MRS_SLCAN_NONE);
    CHECK(mrs_slcan_feed(&slcan, (uint8_t)'O', &f, NULL, sizeof reply, &reply_len) == MRS_SLCAN_NONE);
    CHECK(mrs_slcan_feed(&slcan, (uint8_t)'O', &f, reply, sizeof reply, NULL) == MRS_SLCAN_NONE);
    CHECK_EQ_U(reply_len, 7u);
    CHECK_EQ_U(slcan.len, 0u); /* no byte was taken */
    memset(&f, 0, sizeof f);
    CHECK_EQ_U(mrs_slcan_encode(NULL, reply, sizeof reply), 0u);
    CHECK_EQ_U(mrs_slcan_encode(&f, NULL, 64u), 0u);
}

int main(void)
{
    RUN(test_init);
    RUN(test_commands);
    RUN(test_unknown_commands);
    RUN(test_python_can_open_sequence);
    RUN(test_replies_are_not_frames);
    RUN(test_standard_frame);
    RUN(test_case_insensitive_hex);
    RUN(test_extended_frame);
    RUN(test_remote_frames);
    RUN(test_bad_hex);
    RUN(test_wrong_data_length);
    RUN(test_dlc_out_of_range);
    RUN(test_standard_id_range);
    RUN(test_overflow_and_recovery);
    RUN(test_closed_channel);
    RUN(test_encode_all_lengths_round_trip);
    RUN(test_encode_small_buffer_and_range);
    RUN(test_small_reply_buffer);
    RUN(test_node_exchange);
    RUN(test_null_safety);
    return mrs_test_summary();
}
