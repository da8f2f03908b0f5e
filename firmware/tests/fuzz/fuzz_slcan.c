/* libFuzzer target: the bytes of the USART (firmware/port/common/mrs_slcan.c) into the CAN node.
 *
 * The input is a byte stream from the host: every byte goes to mrs_slcan_feed, every frame it yields to
 * mrs_node_receive, a valid SYNC steps the node, and the node's frames are encoded back with
 * mrs_slcan_encode and decoded again by a second (open) decoder. The same stream is then decoded once more
 * with a reply buffer too small for some replies: the decoder's state must not depend on it.
 * An invariant that does not hold is a crash (__builtin_trap), as is anything ASan/UBSan reports.
 * Built and run by `make -C firmware fuzz` (clang -fsanitize=fuzzer,address,undefined). */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "mrs_can_crc_gen.h"
#include "mrs_can_gen.h"
#include "mrs_core.h"
#include "mrs_node.h"
#include "mrs_slcan.h"

#define REQUIRE(cond)         \
    do {                      \
        if (!(cond)) {        \
            __builtin_trap(); \
        }                     \
    } while (0)

#define CANARY '#'
#define GUARD 8u

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static mrs_node_t node_template; /* mrs_node_init once with the generated defaults, copied per input */
static mrs_node_t node;
static int node_ready;
static char canary[MRS_SLCAN_ENCODE_MAX + GUARD]; /* CANARY bytes, to compare buffers with */

static void setup(void)
{
    mrs_params_t p;
    mrs_params_defaults(&p);
    mrs_node_init(&node_template, &p, mrs_params_crc(&p), &MRS_LUT);
    memset(canary, CANARY, sizeof canary);
    node_ready = 1;
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    setup();
    return 0;
}

static void check_stats(const mrs_slcan_t *s)
{
    const mrs_slcan_stats_t *st = &s->stats;
    REQUIRE(s->len <= MRS_SLCAN_LINE_MAX);
    REQUIRE(s->discarding <= 1u && s->open <= 1u);
    REQUIRE(st->lines == st->frames + st->commands + st->errors + st->overflows + st->rejected_closed);
}

/* buf[from..to-1] still holds the canary (one memcmp: the per-byte checks stay cheap). */
static void check_guard(const char *buf, uint32_t from, uint32_t to)
{
    REQUIRE(memcmp(&buf[from], canary, to - from) == 0);
}

/* A frame the decoder produced is one an SLCAN line can carry. */
static void check_frame(const mrs_frame_t *f)
{
    const uint32_t flags = f->id & (MRS_SLCAN_EFF_FLAG | MRS_SLCAN_RTR_FLAG);
    const uint32_t id = f->id & ~(MRS_SLCAN_EFF_FLAG | MRS_SLCAN_RTR_FLAG);
    uint32_t k;
    REQUIRE(f->len <= 8u);
    REQUIRE(id <= (((flags & MRS_SLCAN_EFF_FLAG) != 0u) ? 0x1FFFFFFFu : 0x7FFu));
    for (k = f->len; k < 8u; k++) {
        REQUIRE(f->data[k] == 0u);
    }
    if ((flags & MRS_SLCAN_RTR_FLAG) != 0u) {
        for (k = 0u; k < 8u; k++) {
            REQUIRE(f->data[k] == 0u);
        }
    }
}

/* Encode f (a standard data frame) and decode it again with the open decoder echo: the same frame. */
static void round_trip(mrs_slcan_t *echo, const mrs_frame_t *f)
{
    char line[MRS_SLCAN_ENCODE_MAX + GUARD];
    const uint32_t expected = 6u + 2u * (uint32_t)f->len;
    uint32_t n;
    uint32_t k;
    int got = 0;
    memset(line, CANARY, sizeof line);
    /* one byte short: nothing written */
    REQUIRE(mrs_slcan_encode(f, line, expected - 1u) == 0u);
    check_guard(line, 0u, (uint32_t)sizeof line);
    n = mrs_slcan_encode(f, line, MRS_SLCAN_ENCODE_MAX);
    REQUIRE(n == expected && n <= MRS_SLCAN_ENCODE_MAX);
    check_guard(line, n, (uint32_t)sizeof line);
    REQUIRE(line[0] == 't' && line[n - 1u] == '\r');
    for (k = 0u; k < n; k++) {
        mrs_frame_t back;
        char reply[MRS_SLCAN_REPLY_MAX];
        uint32_t reply_len = 0u;
        const int r = mrs_slcan_feed(echo, (uint8_t)line[k], &back, reply, sizeof reply, &reply_len);
        if (k + 1u < n) {
            REQUIRE(r == MRS_SLCAN_NONE);
        } else {
            REQUIRE(r == MRS_SLCAN_FRAME);
            REQUIRE(memcmp(&back, f, sizeof back) == 0);
            got = 1;
        }
    }
    REQUIRE(got == 1);
    check_stats(echo);
}

static void step_node(mrs_slcan_t *echo)
{
    mrs_frame_t out[MRS_NODE_MAX_OUT];
    const uint32_t steps = node.stats.steps;
    const uint32_t n = mrs_node_step(&node, out, MRS_NODE_MAX_OUT);
    uint32_t k;
    REQUIRE(node.stats.steps == steps + 1u);
    REQUIRE(n >= 1u && n <= MRS_NODE_MAX_OUT);
    REQUIRE(out[n - 1u].id == MRS_CAN_COMMAND_FRAME_ID); /* COMMAND last */
    for (k = 0u; k < n; k++) {
        REQUIRE(out[k].id == MRS_CAN_COMMAND_FRAME_ID || out[k].id == MRS_CAN_STATUS_FRAME_ID);
        REQUIRE(out[k].len == 8u);
        REQUIRE(mrs_can_crc_ok(out[k].data) != 0);
        round_trip(echo, &out[k]);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    mrs_slcan_t s;
    mrs_slcan_t echo;
    mrs_slcan_t small;
    char reply[MRS_SLCAN_REPLY_MAX + GUARD];
    const uint32_t small_size = (uint32_t)(size % MRS_SLCAN_REPLY_MAX); /* 0..5: "V1013\r" never fits */
    uint32_t frames = 0u;
    uint32_t replies = 0u;
    uint32_t small_replies = 0u;
    size_t k;
    if (node_ready == 0) {
        setup();
    }
    node = node_template;
    mrs_slcan_init(&s);
    mrs_slcan_init(&echo);
    echo.open = 1u;
    mrs_slcan_init(&small);

    memset(reply, CANARY, sizeof reply);
    for (k = 0u; k < size; k++) {
        mrs_frame_t f;
        uint32_t reply_len = 0xFFFFFFFFu;
        const int r = mrs_slcan_feed(&s, data[k], &f, reply, MRS_SLCAN_REPLY_MAX, &reply_len);
        REQUIRE(s.len <= MRS_SLCAN_LINE_MAX);
        if (r == MRS_SLCAN_FRAME) {
            const uint32_t rx = node.stats.rx_frames;
            REQUIRE(reply_len == 0u);
            REQUIRE(s.open == 1u);
            check_guard(reply, 0u, (uint32_t)sizeof reply);
            frames++;
            check_frame(&f);
            if (mrs_node_receive(&node, &f) == 1) {
                REQUIRE(f.id == MRS_CAN_SYNC_FRAME_ID && f.len == 8u && mrs_can_crc_ok(f.data) != 0);
                step_node(&echo);
            }
            REQUIRE(node.stats.rx_frames == rx + 1u);
            if (f.id <= 0x7FFu) {
                round_trip(&echo, &f);
            } else {
                char line[MRS_SLCAN_ENCODE_MAX];
                REQUIRE(mrs_slcan_encode(&f, line, sizeof line) == 0u); /* only standard data frames */
            }
        } else if (r == MRS_SLCAN_REPLY) {
            REQUIRE(reply_len >= 1u && reply_len <= MRS_SLCAN_REPLY_MAX);
            check_guard(reply, MRS_SLCAN_REPLY_MAX, (uint32_t)sizeof reply);
            /* python-can: a reply is one line ending at its first '\r' or '\a', never a frame line */
            REQUIRE(reply[reply_len - 1u] == '\r' || reply[reply_len - 1u] == '\a');
            REQUIRE(memchr(reply, '\r', reply_len - 1u) == NULL && memchr(reply, '\a', reply_len - 1u) == NULL);
            REQUIRE(memchr("tTxrRdDbB", reply[0], 9u) == NULL);
            replies++;
            memset(reply, CANARY, sizeof reply);
        } else {
            REQUIRE(r == MRS_SLCAN_NONE);
            REQUIRE(reply_len == 0u);
            check_guard(reply, 0u, (uint32_t)sizeof reply);
        }
        if (data[k] == (uint8_t)'\r') { /* the counters change only at the end of a line */
            check_stats(&s);
        }
    }
    check_stats(&s);
    REQUIRE(s.stats.frames == frames);
    REQUIRE(node.stats.rx_frames == frames);

    /* the same stream, replies into small_size bytes: same state, fewer replies, nothing written past */
    for (k = 0u; k < size; k++) {
        mrs_frame_t f;
        uint32_t reply_len = 0xFFFFFFFFu;
        const int r = mrs_slcan_feed(&small, data[k], &f, reply, small_size, &reply_len);
        REQUIRE(reply_len <= small_size);
        REQUIRE((r == MRS_SLCAN_REPLY) == (reply_len != 0u));
        if (r == MRS_SLCAN_REPLY) {
            small_replies++;
            check_guard(reply, small_size, (uint32_t)sizeof reply);
            memset(reply, CANARY, sizeof reply);
        } else {
            check_guard(reply, 0u, (uint32_t)sizeof reply);
        }
    }
    REQUIRE(small_replies <= replies);
    REQUIRE(memcmp(&small.stats, &s.stats, sizeof s.stats) == 0);
    REQUIRE(small.len == s.len && small.discarding == s.discarding && small.open == s.open);
    REQUIRE(memcmp(small.line, s.line, small.len) == 0);
    return 0;
}
