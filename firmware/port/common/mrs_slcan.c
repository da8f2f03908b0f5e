/* SLCAN line codec (see mrs_slcan.h). C99, no heap, no recursion, fixed buffers; every byte and every
 * field range-checked before use. */
#include "mrs_slcan.h"

#include <string.h>

#define MRS_SLCAN_STD_ID_MAX 0x7FFu
#define MRS_SLCAN_EXT_ID_MAX 0x1FFFFFFFu
#define MRS_SLCAN_DLC_MAX 8u
#define MRS_SLCAN_STD_ID_DIGITS 3u
#define MRS_SLCAN_EXT_ID_DIGITS 8u

static const char hex_digits[16] = {'0', '1', '2', '3', '4', '5', '6', '7', '8', '9', 'A', 'B', 'C', 'D', 'E', 'F'};

/* Replies (mrs_slcan.h). */
static const char reply_ok[] = "\r";
static const char reply_bell[] = "\a";
static const char reply_version[] = "V1013\r";
static const char reply_serial[] = "NMRS1\r";
static const char reply_flags[] = "F00\r";

void mrs_slcan_init(mrs_slcan_t *s)
{
    if (s == NULL) {
        return;
    }
    memset(s, 0, sizeof *s);
}

/* 0..15 for a hex digit (either case), 16 for anything else. */
static uint32_t hex_value(char c)
{
    if (c >= '0' && c <= '9') {
        return (uint32_t)(c - '0');
    }
    if (c >= 'A' && c <= 'F') {
        return (uint32_t)(c - 'A') + 10u;
    }
    if (c >= 'a' && c <= 'f') {
        return (uint32_t)(c - 'a') + 10u;
    }
    return 16u;
}

/* digits (1..8) hex digits at text[0..digits-1] into *value: 1, or 0 on a character that is not one. */
static int parse_hex(const char *text, uint32_t digits, uint32_t *value)
{
    uint32_t v = 0u;
    uint32_t k;
    for (k = 0u; k < digits; k++) {
        const uint32_t d = hex_value(text[k]);
        if (d > 15u) {
            return 0;
        }
        v = (v << 4) | d;
    }
    *value = v;
    return 1;
}

/* The frame of a t/T/r/R line line[0..len-1] (1 <= len <= MRS_SLCAN_LINE_MAX): 1 and *f written when well
 * formed, else 0. */
static int parse_frame(const char *line, uint32_t len, mrs_frame_t *f)
{
    const char kind = line[0];
    const int extended = (kind == 'T' || kind == 'R');
    const int remote = (kind == 'r' || kind == 'R');
    const uint32_t id_digits = extended ? MRS_SLCAN_EXT_ID_DIGITS : MRS_SLCAN_STD_ID_DIGITS;
    const uint32_t id_max = extended ? MRS_SLCAN_EXT_ID_MAX : MRS_SLCAN_STD_ID_MAX;
    uint32_t id;
    uint32_t dlc;
    if (len < 2u + id_digits) {
        return 0;
    }
    if (parse_hex(&line[1], id_digits, &id) == 0 || id > id_max) {
        return 0;
    }
    if (line[1u + id_digits] < '0' || line[1u + id_digits] > '8') {
        return 0;
    }
    dlc = (uint32_t)(line[1u + id_digits] - '0');
    /* remote: nothing after the DLC; data: exactly 2 * DLC hex digits (len <= MRS_SLCAN_LINE_MAX) */
    if (len != 2u + id_digits + (remote ? 0u : 2u * dlc)) {
        return 0;
    }
    memset(f, 0, sizeof *f);
    if (!remote) {
        uint32_t k;
        for (k = 0u; k < dlc; k++) {
            uint32_t byte;
            if (parse_hex(&line[2u + id_digits + 2u * k], 2u, &byte) == 0) {
                return 0;
            }
            f->data[k] = (uint8_t)byte;
        }
    }
    f->id = id | (extended ? MRS_SLCAN_EFF_FLAG : 0u) | (remote ? MRS_SLCAN_RTR_FLAG : 0u);
    f->len = (uint8_t)dlc;
    return 1;
}

/* The reply of an accepted command line s->line[0..len-1] (and its effect), or NULL for a line that is not
 * one. */
static const char *command(mrs_slcan_t *s, uint32_t len)
{
    const char *line = s->line;
    const char c = line[0];
    uint32_t btr;
    if (len == 1u) {
        switch (c) {
        case 'O':
            s->open = 1u;
            return reply_ok;
        case 'C':
            s->open = 0u;
            return reply_ok;
        case 'V':
            return reply_version;
        case 'N':
            return reply_serial;
        case 'F':
            return reply_flags;
        default:
            return NULL;
        }
    }
    if (len == 2u) {
        if (c == 'S' && line[1] >= '0' && line[1] <= '8') {
            return reply_ok;
        }
        if (c == 'Z' && (line[1] == '0' || line[1] == '1')) {
            return reply_ok;
        }
        return NULL;
    }
    if (len == 5u && c == 's' && parse_hex(&line[1], 4u, &btr) != 0) {
        return reply_ok;
    }
    return NULL;
}

/* text[0..n-1] into reply when it fits. */
static int put_reply(const char *text, uint32_t n, char *reply, uint32_t reply_size, uint32_t *reply_len)
{
    if (n > reply_size) {
        return MRS_SLCAN_NONE;
    }
    memcpy(reply, text, n);
    *reply_len = n;
    return MRS_SLCAN_REPLY;
}

/* A '\r': the line in s->line[0..s->len-1] (or the end of a discarded one) is complete. */
static int end_of_line(mrs_slcan_t *s, mrs_frame_t *frame, char *reply, uint32_t reply_size, uint32_t *reply_len)
{
    const uint32_t len = s->len;
    const char *text;
    mrs_frame_t f;
    s->len = 0u;
    if (s->discarding != 0u) {
        s->discarding = 0u;
        s->stats.lines++;
        s->stats.overflows++;
        return put_reply(reply_bell, 1u, reply, reply_size, reply_len);
    }
    if (len == 0u) {
        return MRS_SLCAN_NONE;
    }
    s->stats.lines++;
    if (s->line[0] == 't' || s->line[0] == 'T' || s->line[0] == 'r' || s->line[0] == 'R') {
        if (parse_frame(s->line, len, &f) == 0) {
            s->stats.errors++;
            return put_reply(reply_bell, 1u, reply, reply_size, reply_len);
        }
        if (s->open == 0u) {
            s->stats.rejected_closed++;
            return put_reply(reply_bell, 1u, reply, reply_size, reply_len);
        }
        s->stats.frames++;
        *frame = f;
        return MRS_SLCAN_FRAME;
    }
    text = command(s, len);
    if (text == NULL) {
        s->stats.errors++;
        return put_reply(reply_bell, 1u, reply, reply_size, reply_len);
    }
    s->stats.commands++;
    return put_reply(text, (uint32_t)strlen(text), reply, reply_size, reply_len);
}

int mrs_slcan_feed(mrs_slcan_t *s, uint8_t byte, mrs_frame_t *frame, char *reply, uint32_t reply_size,
                   uint32_t *reply_len)
{
    if (s == NULL || frame == NULL || reply == NULL || reply_len == NULL) {
        return MRS_SLCAN_NONE;
    }
    *reply_len = 0u;
    if (s->len > MRS_SLCAN_LINE_MAX) { /* a corrupted state: start over rather than index past line[] */
        s->len = 0u;
        s->discarding = 1u;
    }
    if (byte == (uint8_t)'\r') {
        return end_of_line(s, frame, reply, reply_size, reply_len);
    }
    if (byte == (uint8_t)'\n' || s->discarding != 0u) {
        return MRS_SLCAN_NONE;
    }
    if (s->len >= MRS_SLCAN_LINE_MAX) {
        s->len = 0u;
        s->discarding = 1u;
        return MRS_SLCAN_NONE;
    }
    s->line[s->len] = (char)byte;
    s->len++;
    return MRS_SLCAN_NONE;
}

uint32_t mrs_slcan_encode(const mrs_frame_t *f, char *out, uint32_t size)
{
    uint32_t n;
    uint32_t k;
    if (f == NULL || out == NULL || f->id > MRS_SLCAN_STD_ID_MAX || f->len > MRS_SLCAN_DLC_MAX) {
        return 0u;
    }
    n = 6u + 2u * (uint32_t)f->len;
    if (n > size) {
        return 0u;
    }
    out[0] = 't';
    out[1] = hex_digits[(f->id >> 8) & 0xFu];
    out[2] = hex_digits[(f->id >> 4) & 0xFu];
    out[3] = hex_digits[f->id & 0xFu];
    out[4] = (char)('0' + f->len);
    for (k = 0u; k < f->len; k++) {
        out[5u + 2u * k] = hex_digits[(f->data[k] >> 4) & 0xFu];
        out[6u + 2u * k] = hex_digits[f->data[k] & 0xFu];
    }
    out[n - 1u] = '\r';
    return n;
}
