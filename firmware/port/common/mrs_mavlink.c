/* The MAVLink endpoint (mrs_mavlink.h). Parsing and packing use the generated library with buffers of the
 * endpoint (mavlink_frame_char_buffer, mavlink_msg_*_pack_status): none of its per-channel globals. */
#include "mrs_mavlink.h"

#include <string.h>

#include "mrs_can_gen.h"
#include "mrs_core.h"

#define Q_PARAM 1u     /* PARAM_VALUE of index */
#define Q_TEXT 2u      /* STATUSTEXT severity, text */
#define Q_ACK 3u       /* COMMAND_ACK of command index, result, to target */
#define Q_VERSION 4u   /* AUTOPILOT_VERSION */
#define Q_HEARTBEAT 5u /* HEARTBEAT (requested) */
#define Q_STATUS 6u    /* MRSEAT_STATUS (requested) */

#define NAME_MAX_LEN 16u /* MAVLink param_id: 16 characters, not terminated when all are used */
#define EXP_MAX 38
#define EXP_MIN (-45) /* the smallest float32 denormal is 1.4e-45 */
#define MSG_ID_MAX 16777215.0f

/* 10^0 .. 10^38 as float32 (each literal correctly rounded by the compiler) */
static const float POW10[EXP_MAX + 1] = {1e0f,  1e1f,  1e2f,  1e3f,  1e4f,  1e5f,  1e6f,  1e7f,  1e8f,  1e9f,
                                         1e10f, 1e11f, 1e12f, 1e13f, 1e14f, 1e15f, 1e16f, 1e17f, 1e18f, 1e19f,
                                         1e20f, 1e21f, 1e22f, 1e23f, 1e24f, 1e25f, 1e26f, 1e27f, 1e28f, 1e29f,
                                         1e30f, 1e31f, 1e32f, 1e33f, 1e34f, 1e35f, 1e36f, 1e37f, 1e38f};

/* ------------------------------------------------------------------ text */

typedef struct {
    char *buf;
    uint32_t size; /* bytes of buf, terminator included */
    uint32_t len;
} text_t;

static void put_char(text_t *t, char c)
{
    if (t->len + 1u < t->size) {
        t->buf[t->len] = c;
        t->len++;
        t->buf[t->len] = '\0';
    }
}

static void put_str(text_t *t, const char *s, uint32_t max)
{
    uint32_t i;
    for (i = 0u; i < max && s[i] != '\0'; i++) {
        put_char(t, s[i]);
    }
}

static void put_uint(text_t *t, uint32_t value)
{
    char digits[10];
    uint32_t n = 0u;
    do {
        digits[n] = (char)('0' + (char)(value % 10u));
        value /= 10u;
        n++;
    } while (value != 0u && n < (uint32_t)sizeof digits);
    while (n > 0u) {
        n--;
        put_char(t, digits[n]);
    }
}

static uint32_t f32_bits(float value)
{
    uint32_t bits;
    (void)memcpy(&bits, &value, sizeof bits);
    return bits;
}

static int f32_finite(float value)
{
    return ((f32_bits(value) >> 23) & 0xFFu) != 0xFFu;
}

/* a * 10^k for k in EXP_MIN-1 .. EXP_MAX+1, in at most two multiplications or one division */
static float scale10(float a, int k)
{
    if (k >= 0) {
        return (k > EXP_MAX) ? a * POW10[EXP_MAX] * POW10[k - EXP_MAX] : a * POW10[k];
    }
    if (-k > EXP_MAX) {
        return a / POW10[EXP_MAX] / POW10[-k - EXP_MAX];
    }
    return a / POW10[-k];
}

/* round(a * 10^n), a = |value| given by its bits, rounding half to even, exactly in 64-bit integers: a is
 * mant * 2^exp with a 24-bit mant; 1 when that fits (|n| <= 12 and the shifts within 64 bits: about
 * 1e-7 <= a < 1e18 for the 6 digits asked), else 0. */
static int exact_scaled(uint32_t bits, int n, uint32_t *out)
{
    static const uint64_t TEN[13] = {1u,           10u,           100u,          1000u,      10000u,
                                     100000u,      1000000u,      10000000u,     100000000u, 1000000000u,
                                     10000000000u, 100000000000u, 1000000000000u};
    const uint32_t field = (bits >> 23) & 0xFFu;
    const uint64_t mant = (uint64_t)(bits & 0x007FFFFFu) | (field != 0u ? 0x00800000u : 0u);
    const int exp2 = (field != 0u ? (int)field : 1) - 150;
    uint64_t num;
    uint64_t den;
    uint64_t q;
    uint64_t r;
    if (n > 12 || n < -12 || exp2 > 40 || exp2 < -63) {
        return 0;
    }
    num = mant * (n >= 0 ? TEN[n] : 1u); /* < 2^24 * 10^12 < 2^64 */
    den = (n >= 0) ? 1u : TEN[-n];       /* <= 10^12 */
    if (exp2 >= 0) {
        if (num > (UINT64_MAX >> exp2)) {
            return 0;
        }
        num <<= exp2;
    } else {
        if (den > (UINT64_MAX >> -exp2)) {
            return 0;
        }
        den <<= -exp2;
    }
    q = num / den;
    r = num - q * den;
    if (r > den - r || (r == den - r && (q & 1u) != 0u)) {
        q++;
    }
    if (q > 0xFFFFFFFFu) {
        return 0;
    }
    *out = (uint32_t)q;
    return 1;
}

/* The 6 significant digits of a (> 0, finite) for the decimal exponent e: exactly when exact_scaled can, else
 * in float (two roundings: the 6th digit may be off by one). */
static uint32_t six_digits(uint32_t bits, float a, int e)
{
    uint32_t digits;
    if (!exact_scaled(bits, 5 - e, &digits)) {
        digits = (uint32_t)(scale10(a, 5 - e) + 0.5f);
    }
    return digits;
}

static void put_f32(text_t *t, float value)
{
    uint32_t bits = f32_bits(value);
    char d[6];
    uint32_t digits;
    uint32_t nd;
    uint32_t i;
    int e;
    float a;
    if (!f32_finite(value)) {
        if ((bits & 0x007FFFFFu) != 0u) {
            put_str(t, "nan", 3u);
        } else {
            put_str(t, (bits >> 31) != 0u ? "-inf" : "inf", 4u);
        }
        return;
    }
    if ((bits >> 31) != 0u) {
        put_char(t, '-');
        bits &= 0x7FFFFFFFu;
    }
    (void)memcpy(&a, &bits, sizeof a);
    if (a == 0.0f) {
        put_char(t, '0');
        return;
    }
    /* decimal exponent: 10^e <= a < 10^(e+1), up to the rounding of the table; then the digits decide */
    e = 0;
    if (a >= 1.0f) {
        while (e < EXP_MAX && a >= POW10[e + 1]) {
            e++;
        }
    } else {
        while (e > EXP_MIN && scale10(a, -e) < 1.0f) {
            e--;
        }
    }
    digits = six_digits(bits, a, e);
    if (digits < 100000u) {
        e--;
        digits = six_digits(bits, a, e);
    }
    if (digits >= 1000000u) { /* 999999.5 and up round to the next power of ten */
        e++;
        digits = six_digits(bits, a, e);
        if (digits >= 1000000u || digits < 100000u) {
            digits = 100000u;
        }
    }
    for (i = 6u; i > 0u; i--) {
        d[i - 1u] = (char)('0' + (char)(digits % 10u));
        digits /= 10u;
    }
    nd = 6u;
    while (nd > 1u && d[nd - 1u] == '0') {
        nd--;
    }
    if (e < -4 || e >= 6) { /* d.ddddde+XX */
        const uint32_t magnitude = (uint32_t)(e < 0 ? -e : e);
        put_char(t, d[0]);
        if (nd > 1u) {
            put_char(t, '.');
            for (i = 1u; i < nd; i++) {
                put_char(t, d[i]);
            }
        }
        put_char(t, 'e');
        put_char(t, e < 0 ? '-' : '+');
        if (magnitude < 10u) {
            put_char(t, '0');
        }
        put_uint(t, magnitude);
    } else if (e >= 0) {
        const uint32_t whole = (uint32_t)e + 1u;
        for (i = 0u; i < whole; i++) {
            put_char(t, i < nd ? d[i] : '0');
        }
        if (nd > whole) {
            put_char(t, '.');
            for (i = whole; i < nd; i++) {
                put_char(t, d[i]);
            }
        }
    } else {
        const uint32_t zeros = (uint32_t)(-e) - 1u;
        put_str(t, "0.", 2u);
        for (i = 0u; i < zeros; i++) {
            put_char(t, '0');
        }
        for (i = 0u; i < nd; i++) {
            put_char(t, d[i]);
        }
    }
}

uint32_t mrs_mav_format_f32(char *buf, uint32_t size, float value)
{
    text_t t;
    if (buf == NULL || size == 0u) {
        return 0u;
    }
    t.buf = buf;
    t.size = size;
    t.len = 0u;
    buf[0] = '\0';
    put_f32(&t, value);
    return t.len;
}

/* ------------------------------------------------------------------ queue */

static mrs_mav_reply_t *queue_push(mrs_mav_t *m, uint8_t kind)
{
    mrs_mav_reply_t *r;
    if (m->queue_count >= MRS_MAV_QUEUE) {
        m->stats.tx_dropped++;
        return NULL;
    }
    r = &m->queue[(m->queue_head + m->queue_count) % MRS_MAV_QUEUE];
    (void)memset(r, 0, sizeof *r);
    r->kind = kind;
    m->queue_count++;
    return r;
}

static void queue_param(mrs_mav_t *m, uint16_t index)
{
    mrs_mav_reply_t *r = queue_push(m, Q_PARAM);
    if (r != NULL) {
        r->index = index;
    }
}

/* A STATUSTEXT with room for its text: the caller writes it through the returned text_t (t->buf NULL: the
 * queue was full, and nothing is written). */
static text_t queue_text(mrs_mav_t *m, uint8_t severity)
{
    text_t t;
    mrs_mav_reply_t *r = queue_push(m, Q_TEXT);
    t.buf = NULL;
    t.size = 0u;
    t.len = 0u;
    if (r != NULL) {
        r->severity = severity;
        t.buf = r->text;
        t.size = (uint32_t)sizeof r->text;
    }
    return t;
}

static void queue_message(mrs_mav_t *m, uint8_t severity, const char *message)
{
    text_t t = queue_text(m, severity);
    if (t.buf != NULL) {
        put_str(&t, message, MRS_MAV_TEXT_MAX);
    }
}

static void queue_ack(mrs_mav_t *m, uint16_t command, uint8_t result, uint8_t sys, uint8_t comp)
{
    mrs_mav_reply_t *r = queue_push(m, Q_ACK);
    if (r != NULL) {
        r->index = command;
        r->result = result;
        r->target_system = sys;
        r->target_component = comp;
    }
}

/* ------------------------------------------------------------------ init */

void mrs_mav_init(mrs_mav_t *m, mrs_params_t *params, const uint8_t *build_id, uint32_t build_id_len)
{
    if (m == NULL || params == NULL) {
        return;
    }
    (void)memset(m, 0, sizeof *m);
    m->params = params;
    m->mode = (uint8_t)MRS_MODE_BOOT;
    if (build_id != NULL && build_id_len >= MRS_MAV_BUILD_ID_LEN) {
        (void)memcpy(m->build_id, build_id, MRS_MAV_BUILD_ID_LEN);
    }
    m->rx_status.parse_state = MAVLINK_PARSE_STATE_IDLE;
}

uint32_t mrs_mav_build_id_note(const uint8_t *note, uint32_t size, const uint8_t **desc)
{
    uint32_t namesz;
    uint32_t descsz;
    uint32_t type;
    uint32_t i;
    uint32_t word[3];
    if (desc != NULL) {
        *desc = NULL;
    }
    if (note == NULL || desc == NULL || size < 16u) {
        return 0u;
    }
    for (i = 0u; i < 3u; i++) {
        word[i] = (uint32_t)note[4u * i] | ((uint32_t)note[4u * i + 1u] << 8) | ((uint32_t)note[4u * i + 2u] << 16) |
                  ((uint32_t)note[4u * i + 3u] << 24);
    }
    namesz = word[0];
    descsz = word[1];
    type = word[2];
    if (namesz != 4u || type != 3u || memcmp(&note[12], "GNU", 4u) != 0 || descsz == 0u || descsz > size - 16u) {
        return 0u;
    }
    *desc = &note[16];
    return descsz;
}

/* ------------------------------------------------------------------ handling */

static int for_us(uint8_t target_system, uint8_t target_component)
{
    return (target_system == 0u || target_system == MRS_MAV_SYSID) &&
           (target_component == 0u || target_component == MRS_MAV_COMPID);
}

/* param_id (16 characters, terminated only when shorter) into name[NAME_MAX_LEN + 1] */
static void copy_name(char *name, const char *param_id)
{
    (void)memcpy(name, param_id, NAME_MAX_LEN);
    name[NAME_MAX_LEN] = '\0';
}

/* "NAME=value " into t */
static void put_assignment(text_t *t, const char *name, float value)
{
    put_str(t, name, NAME_MAX_LEN);
    put_char(t, '=');
    put_f32(t, value);
    put_char(t, ' ');
}

static void handle_param_read(mrs_mav_t *m, const mavlink_message_t *msg)
{
    mavlink_param_request_read_t req;
    char name[NAME_MAX_LEN + 1u];
    int index;
    mavlink_msg_param_request_read_decode(msg, &req);
    if (!for_us(req.target_system, req.target_component)) {
        m->stats.rx_ignored++;
        return;
    }
    if (req.param_index >= 0) {
        if ((uint32_t)req.param_index < (uint32_t)MRS_PARAM_COUNT) {
            queue_param(m, (uint16_t)req.param_index);
        } else {
            text_t t = queue_text(m, MAV_SEVERITY_WARNING);
            if (t.buf != NULL) {
                put_str(&t, "no parameter index ", MRS_MAV_TEXT_MAX);
                put_uint(&t, (uint32_t)req.param_index);
            }
        }
        return;
    }
    copy_name(name, req.param_id);
    index = mrs_param_find(name);
    if (index < 0) {
        text_t t = queue_text(m, MAV_SEVERITY_WARNING);
        if (t.buf != NULL) {
            put_str(&t, "unknown parameter ", MRS_MAV_TEXT_MAX);
            put_str(&t, name, NAME_MAX_LEN);
        }
        return;
    }
    queue_param(m, (uint16_t)index);
}

static void handle_param_set(mrs_mav_t *m, const mavlink_message_t *msg)
{
    mavlink_param_set_t set;
    char name[NAME_MAX_LEN + 1u];
    const mrs_param_meta_t *meta;
    float value;
    float old = 0.0f;
    int index;
    text_t t;
    mavlink_msg_param_set_decode(msg, &set);
    if (!for_us(set.target_system, set.target_component)) {
        m->stats.rx_ignored++;
        return;
    }
    copy_name(name, set.param_id);
    index = mrs_param_find(name);
    if (index < 0) {
        m->stats.param_refused++;
        t = queue_text(m, MAV_SEVERITY_WARNING);
        if (t.buf != NULL) {
            put_str(&t, "unknown parameter ", MRS_MAV_TEXT_MAX);
            put_str(&t, name, NAME_MAX_LEN);
        }
        return;
    }
    meta = &MRS_PARAM_META[index];
    value = set.param_value;
    (void)mrs_param_get(m->params, (uint16_t)index, &old);
    t.buf = NULL;
    if (m->mode == (uint8_t)MRS_MODE_STROKING) {
        t = queue_text(m, MAV_SEVERITY_WARNING);
        put_assignment(&t, meta->name, value);
        put_str(&t, "refused while stroking", MRS_MAV_TEXT_MAX);
    } else if (!f32_finite(value)) {
        t = queue_text(m, MAV_SEVERITY_WARNING);
        put_assignment(&t, meta->name, value);
        put_str(&t, "not finite", MRS_MAV_TEXT_MAX);
    } else if (!(value >= meta->min && value <= meta->max)) {
        t = queue_text(m, MAV_SEVERITY_WARNING);
        put_assignment(&t, meta->name, value);
        put_str(&t, "outside [", MRS_MAV_TEXT_MAX);
        put_f32(&t, meta->min);
        put_str(&t, ", ", 2u);
        put_f32(&t, meta->max);
        put_char(&t, ']');
    } else if (meta->type != (uint8_t)MRS_PARAM_F32 &&
               (!(value >= 0.0f && value <= 65535.0f) || (float)(uint32_t)value != value)) {
        /* the cast only of a value in range of the integer types: defined */
        t = queue_text(m, MAV_SEVERITY_WARNING);
        put_assignment(&t, meta->name, value);
        put_str(&t, "not an integer", MRS_MAV_TEXT_MAX);
    } else if (mrs_param_set(m->params, (uint16_t)index, value) != 0) {
        t = queue_text(m, MAV_SEVERITY_WARNING);
        put_assignment(&t, meta->name, value);
        put_str(&t, "refused", MRS_MAV_TEXT_MAX);
    } else {
        float now = old;
        (void)mrs_param_get(m->params, (uint16_t)index, &now);
        if (f32_bits(now) != f32_bits(old)) {
            m->params_changed = 1u;
        }
        m->stats.param_sets++;
        queue_param(m, (uint16_t)index);
        return;
    }
    /* refused: the STATUSTEXT (queued above) says why, the echo carries the old value */
    m->stats.param_refused++;
    queue_param(m, (uint16_t)index);
}

static uint8_t storage_command(mrs_mav_t *m, const mavlink_command_long_t *cmd, uint8_t sys, uint8_t comp)
{
    if (m->mode == (uint8_t)MRS_MODE_STROKING) {
        queue_message(m, MAV_SEVERITY_WARNING, "storage refused while stroking");
        return MAV_RESULT_TEMPORARILY_REJECTED;
    }
    if (m->save_requested != 0u || m->load_requested != 0u) {
        queue_message(m, MAV_SEVERITY_WARNING, "storage busy");
        return MAV_RESULT_TEMPORARILY_REJECTED;
    }
    if (cmd->param1 == 1.0f) {
        m->save_requested = 1u;
    } else if (cmd->param1 == 0.0f) {
        m->load_requested = 1u;
    } else if (cmd->param1 == 2.0f) {
        mrs_params_defaults(m->params);
        m->params_changed = 1u;
        queue_message(m, MAV_SEVERITY_INFO, "parameters set to defaults (not saved)");
        return MAV_RESULT_ACCEPTED;
    } else {
        return MAV_RESULT_DENIED;
    }
    /* the port answers through mrs_mav_store_done / mrs_mav_load_done */
    m->store_target_system = sys;
    m->store_target_component = comp;
    return MAV_RESULT_IN_PROGRESS;
}

static void handle_command(mrs_mav_t *m, const mavlink_message_t *msg)
{
    mavlink_command_long_t cmd;
    uint8_t result = MAV_RESULT_UNSUPPORTED;
    uint8_t then = 0u;
    mavlink_msg_command_long_decode(msg, &cmd);
    if (!for_us(cmd.target_system, cmd.target_component)) {
        m->stats.rx_ignored++;
        return;
    }
    m->stats.commands++;
    switch (cmd.command) {
    case MAV_CMD_PREFLIGHT_STORAGE:
        result = storage_command(m, &cmd, msg->sysid, msg->compid);
        break;
    case MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        result = MAV_RESULT_ACCEPTED;
        then = Q_VERSION;
        break;
    case MAV_CMD_REQUEST_MESSAGE:
        if (!(cmd.param1 >= 0.0f && cmd.param1 <= MSG_ID_MAX) || (float)(uint32_t)cmd.param1 != cmd.param1) {
            result = MAV_RESULT_DENIED;
        } else if ((uint32_t)cmd.param1 == MAVLINK_MSG_ID_AUTOPILOT_VERSION) {
            result = MAV_RESULT_ACCEPTED;
            then = Q_VERSION;
        } else if ((uint32_t)cmd.param1 == MAVLINK_MSG_ID_HEARTBEAT) {
            result = MAV_RESULT_ACCEPTED;
            then = Q_HEARTBEAT;
        } else if ((uint32_t)cmd.param1 == MAVLINK_MSG_ID_MRSEAT_STATUS) {
            result = MAV_RESULT_ACCEPTED;
            then = Q_STATUS;
        } else {
            result = MAV_RESULT_UNSUPPORTED;
        }
        break;
    default:
        break;
    }
    if (result == MAV_RESULT_IN_PROGRESS) {
        return; /* the final ACK comes with the port's answer */
    }
    queue_ack(m, cmd.command, result, msg->sysid, msg->compid);
    if (then != 0u) {
        (void)queue_push(m, then);
    }
}

static void handle(mrs_mav_t *m, const mavlink_message_t *msg)
{
    switch (msg->msgid) {
    case MAVLINK_MSG_ID_PARAM_REQUEST_LIST: {
        mavlink_param_request_list_t req;
        mavlink_msg_param_request_list_decode(msg, &req);
        if (!for_us(req.target_system, req.target_component)) {
            m->stats.rx_ignored++;
            return;
        }
        m->stream_next = 0u; /* a new request restarts the stream */
        m->stream_active = 1u;
        break;
    }
    case MAVLINK_MSG_ID_PARAM_REQUEST_READ:
        handle_param_read(m, msg);
        break;
    case MAVLINK_MSG_ID_PARAM_SET:
        handle_param_set(m, msg);
        break;
    case MAVLINK_MSG_ID_COMMAND_LONG:
        handle_command(m, msg);
        break;
    default:
        m->stats.rx_ignored++;
        break;
    }
}

void mrs_mav_feed(mrs_mav_t *m, uint8_t byte)
{
    mavlink_status_t seen;
    uint8_t framing;
    if (m == NULL || m->params == NULL) {
        return;
    }
    m->stats.rx_bytes++;
    (void)memset(&seen, 0, sizeof seen);
    framing = mavlink_frame_char_buffer(&m->rx_msg, &m->rx_status, byte, &m->rx_done, &seen);
    /* the parser counts its framing errors per byte in parse_error and hands them out here */
    m->stats.rx_parse_errors += seen.packet_rx_drop_count;
    if (framing == MAVLINK_FRAMING_OK) {
        m->stats.rx_messages++;
        if (m->notice_count != 0u) {
            uint32_t k;
            for (k = 0u; k < m->notice_count; k++) { /* a ground station is there: the notices first, then the answer */
                queue_message(m, m->notice_severity[k], m->notice[k]);
            }
            m->notice_count = 0u;
        }
        handle(m, &m->rx_done);
    } else if (framing == MAVLINK_FRAMING_BAD_CRC || framing == MAVLINK_FRAMING_BAD_SIGNATURE) {
        /* as mavlink_parse_char: drop the frame, and let a start byte begin the next one at once */
        m->stats.rx_bad_crc++;
        m->rx_status.msg_received = MAVLINK_FRAMING_INCOMPLETE;
        m->rx_status.parse_state = MAVLINK_PARSE_STATE_IDLE;
        if (byte == MAVLINK_STX) {
            m->rx_status.parse_state = MAVLINK_PARSE_STATE_GOT_STX;
            m->rx_msg.len = 0u;
            mavlink_start_checksum(&m->rx_msg);
        }
    }
}

/* ------------------------------------------------------------------ output */

static uint8_t system_status(uint8_t mode)
{
    switch (mode) {
    case MRS_MODE_BOOT:
        return MAV_STATE_BOOT;
    case MRS_MODE_ARMED:
    case MRS_MODE_STROKING:
        return MAV_STATE_ACTIVE;
    case MRS_MODE_SETTLED:
        return MAV_STATE_STANDBY;
    default:
        return MAV_STATE_CRITICAL;
    }
}

static uint8_t param_type(uint8_t type)
{
    switch (type) {
    case MRS_PARAM_U8:
        return MAV_PARAM_TYPE_UINT8;
    case MRS_PARAM_U16:
        return MAV_PARAM_TYPE_UINT16;
    default:
        return MAV_PARAM_TYPE_REAL32;
    }
}

typedef struct {
    uint8_t *out;
    uint32_t size;
    uint32_t used;
} sink_t;

/* room for a frame of a message whose payload is at most payload_max bytes */
static int fits(const sink_t *s, uint32_t payload_max)
{
    return s->size - s->used >= (uint32_t)MAVLINK_NUM_NON_PAYLOAD_BYTES + payload_max;
}

static void emit(mrs_mav_t *m, sink_t *s, const mavlink_message_t *msg)
{
    s->used += mavlink_msg_to_send_buffer(s->out + s->used, msg);
    m->stats.tx_messages++;
}

static void send_param(mrs_mav_t *m, sink_t *s, uint16_t index, mavlink_message_t *msg)
{
    const mrs_param_meta_t *meta = &MRS_PARAM_META[index];
    char id[NAME_MAX_LEN];
    float value = 0.0f;
    (void)memset(id, 0, sizeof id);
    if (meta->name != NULL) {
        uint32_t i;
        for (i = 0u; i < NAME_MAX_LEN && meta->name[i] != '\0'; i++) {
            id[i] = meta->name[i]; /* all 16 when the name has 16: not terminated, as MAVLink has it */
        }
    }
    (void)mrs_param_get(m->params, index, &value);
    (void)mavlink_msg_param_value_pack_status(MRS_MAV_SYSID, MRS_MAV_COMPID, &m->tx_status, msg, id, value,
                                              param_type(meta->type), MRS_PARAM_COUNT, index);
    emit(m, s, msg);
}

static void send_heartbeat(mrs_mav_t *m, sink_t *s, mavlink_message_t *msg)
{
    (void)mavlink_msg_heartbeat_pack_status(MRS_MAV_SYSID, MRS_MAV_COMPID, &m->tx_status, msg, MAV_TYPE_GENERIC,
                                            MAV_AUTOPILOT_GENERIC, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, m->mode,
                                            system_status(m->mode));
    emit(m, s, msg);
}

static void send_status(mrs_mav_t *m, sink_t *s, uint32_t now_ms, const mrs_node_t *node, mavlink_message_t *msg)
{
    const mrs_state_t *c = &node->core;
    (void)mavlink_msg_mrseat_status_pack_status(MRS_MAV_SYSID, MRS_MAV_COMPID, &m->tx_status, msg, now_ms, c->mode,
                                                c->scheme, c->faults, c->v0_source, c->v0_m_s, c->mass_kg,
                                                c->current_cmd_A, m->duty, node->stats.steps, node->stats.rx_crc_errors,
                                                node->stats.rx_lost);
    emit(m, s, msg);
}

static void send_version(mrs_mav_t *m, sink_t *s, mavlink_message_t *msg)
{
    static const uint8_t zeros[18] = {0u};
    (void)mavlink_msg_autopilot_version_pack_status(
        MRS_MAV_SYSID, MRS_MAV_COMPID, &m->tx_status, msg,
        (uint64_t)(MAV_PROTOCOL_CAPABILITY_MAVLINK2 | MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST), MRS_MAV_SW_VERSION,
        0u, 0u, 0u, m->build_id, zeros, zeros, 0u, 0u, 0u, zeros);
    emit(m, s, msg);
}

/* The payload bound of a queued reply; 0: it cannot be sent (and is dropped). */
static uint32_t reply_bound(const mrs_mav_reply_t *r, const mrs_node_t *node)
{
    switch (r->kind) {
    case Q_PARAM:
        return r->index < MRS_PARAM_COUNT ? MAVLINK_MSG_ID_PARAM_VALUE_LEN : 0u;
    case Q_TEXT:
        return MAVLINK_MSG_ID_STATUSTEXT_LEN;
    case Q_ACK:
        return MAVLINK_MSG_ID_COMMAND_ACK_LEN;
    case Q_VERSION:
        return MAVLINK_MSG_ID_AUTOPILOT_VERSION_LEN;
    case Q_HEARTBEAT:
        return MAVLINK_MSG_ID_HEARTBEAT_LEN;
    case Q_STATUS:
        return node != NULL ? MAVLINK_MSG_ID_MRSEAT_STATUS_LEN : 0u;
    default:
        return 0u;
    }
}

static void send_reply(mrs_mav_t *m, sink_t *s, const mrs_mav_reply_t *r, uint32_t now_ms, const mrs_node_t *node,
                       mavlink_message_t *msg)
{
    switch (r->kind) {
    case Q_PARAM:
        send_param(m, s, r->index, msg);
        break;
    case Q_TEXT: {
        char text[MRS_MAV_TEXT_MAX];
        (void)memcpy(text, r->text, sizeof text); /* 50 characters, terminated only when shorter */
        (void)mavlink_msg_statustext_pack_status(MRS_MAV_SYSID, MRS_MAV_COMPID, &m->tx_status, msg, r->severity, text,
                                                 0u, 0u);
        emit(m, s, msg);
        break;
    }
    case Q_ACK:
        (void)mavlink_msg_command_ack_pack_status(MRS_MAV_SYSID, MRS_MAV_COMPID, &m->tx_status, msg, r->index,
                                                  r->result, 0u, 0, r->target_system, r->target_component);
        emit(m, s, msg);
        break;
    case Q_VERSION:
        send_version(m, s, msg);
        break;
    case Q_HEARTBEAT:
        send_heartbeat(m, s, msg);
        break;
    default: /* Q_STATUS (reply_bound has checked node) */
        send_status(m, s, now_ms, node, msg);
        break;
    }
}

uint32_t mrs_mav_poll(mrs_mav_t *m, uint32_t now_ms, const mrs_node_t *node, uint8_t *out, uint32_t size)
{
    mavlink_message_t msg;
    sink_t s;
    uint32_t streamed = 0u;
    if (m == NULL || m->params == NULL || out == NULL) {
        return 0u;
    }
    s.out = out;
    s.size = size;
    s.used = 0u;
    if (node != NULL) {
        m->mode = node->core.mode;
    }
    if ((m->heartbeat_sent == 0u || now_ms - m->heartbeat_ms >= MRS_MAV_HEARTBEAT_MS) &&
        fits(&s, MAVLINK_MSG_ID_HEARTBEAT_LEN)) {
        /* on the period's grid, unless more than a period late (a stall): then from now */
        m->heartbeat_ms = (m->heartbeat_sent != 0u && now_ms - m->heartbeat_ms < 2u * MRS_MAV_HEARTBEAT_MS)
                              ? m->heartbeat_ms + MRS_MAV_HEARTBEAT_MS
                              : now_ms;
        m->heartbeat_sent = 1u;
        send_heartbeat(m, &s, &msg);
    }
    while (m->queue_count > 0u) {
        const mrs_mav_reply_t *r = &m->queue[m->queue_head];
        const uint32_t bound = reply_bound(r, node);
        if (bound != 0u) {
            if (!fits(&s, bound)) {
                break;
            }
            send_reply(m, &s, r, now_ms, node, &msg);
        }
        m->queue_head = (uint8_t)((m->queue_head + 1u) % MRS_MAV_QUEUE);
        m->queue_count--;
    }
    if (node != NULL && (m->status_sent == 0u || now_ms - m->status_ms >= MRS_MAV_STATUS_MS) &&
        fits(&s, MAVLINK_MSG_ID_MRSEAT_STATUS_LEN)) {
        m->status_ms = (m->status_sent != 0u && now_ms - m->status_ms < 2u * MRS_MAV_STATUS_MS)
                           ? m->status_ms + MRS_MAV_STATUS_MS
                           : now_ms;
        m->status_sent = 1u;
        send_status(m, &s, now_ms, node, &msg);
    }
    while (m->stream_active != 0u && streamed < MRS_MAV_STREAM_PER_POLL && fits(&s, MAVLINK_MSG_ID_PARAM_VALUE_LEN)) {
        if (m->stream_next >= MRS_PARAM_COUNT) {
            m->stream_active = 0u;
            break;
        }
        send_param(m, &s, m->stream_next, &msg);
        m->stream_next++;
        streamed++;
        if (m->stream_next >= MRS_PARAM_COUNT) {
            m->stream_active = 0u;
        }
    }
    return s.used;
}

/* ------------------------------------------------------------------ the port's side */

void mrs_mav_notice(mrs_mav_t *m, uint8_t severity, const char *text)
{
    text_t t;
    uint32_t slot;
    if (m == NULL || text == NULL) {
        return;
    }
    slot = (m->notice_count < MRS_MAV_NOTICES) ? m->notice_count : MRS_MAV_NOTICES - 1u;
    t.buf = m->notice[slot];
    t.size = (uint32_t)sizeof m->notice[slot];
    t.len = 0u;
    m->notice[slot][0] = '\0';
    put_str(&t, text, MRS_MAV_TEXT_MAX);
    m->notice_severity[slot] = severity;
    m->notice_count = (uint8_t)(slot + 1u);
}

void mrs_mav_boot_notice(mrs_mav_t *m, const char *reset, const char *store_reason)
{
    char text[MRS_MAV_TEXT_MAX + 1u];
    text_t t;
    if (m == NULL) {
        return;
    }
    if (reset != NULL && reset[0] != '\0') {
        mrs_mav_notice(m, MAV_SEVERITY_CRITICAL, reset);
    }
    if (store_reason != NULL) {
        t.buf = text;
        t.size = (uint32_t)sizeof text;
        t.len = 0u;
        text[0] = '\0';
        put_str(&t, MRS_MAV_STORE_REFUSED, MRS_MAV_TEXT_MAX);
        put_str(&t, store_reason, MRS_MAV_TEXT_MAX);
        mrs_mav_notice(m, MAV_SEVERITY_CRITICAL, text);
    }
}

void mrs_mav_note_frames(mrs_mav_t *m, const mrs_frame_t *frames, uint32_t count)
{
    uint32_t i;
    if (m == NULL || frames == NULL) {
        return;
    }
    for (i = 0u; i < count; i++) {
        struct mrs_can_command_t cmd;
        if (frames[i].id == MRS_CAN_COMMAND_FRAME_ID && frames[i].len == MRS_CAN_COMMAND_LENGTH &&
            mrs_can_command_unpack(&cmd, frames[i].data, frames[i].len) == 0) {
            m->duty = mrs_can_command_duty_decode(cmd.duty);
        }
    }
}

void mrs_mav_store_done(mrs_mav_t *m, mrs_mav_stored_t how)
{
    uint8_t result = MAV_RESULT_FAILED;
    if (m == NULL || m->save_requested == 0u) {
        return;
    }
    m->save_requested = 0u;
    if (how == MRS_MAV_STORED_FLASH) {
        result = MAV_RESULT_ACCEPTED;
        queue_message(m, MAV_SEVERITY_INFO, "parameters saved to flash");
    } else if (how == MRS_MAV_STORED_RAM) {
        queue_message(m, MAV_SEVERITY_WARNING, "store kept in RAM: flash not programmable here");
    } else {
        queue_message(m, MAV_SEVERITY_ERROR, "store failed");
    }
    queue_ack(m, MAV_CMD_PREFLIGHT_STORAGE, result, m->store_target_system, m->store_target_component);
}

void mrs_mav_load_done(mrs_mav_t *m, int ok, const char *what)
{
    if (m == NULL || m->load_requested == 0u) {
        return;
    }
    m->load_requested = 0u;
    if (ok) {
        queue_message(m, MAV_SEVERITY_INFO, "parameters loaded from the store");
    } else {
        text_t t = queue_text(m, MAV_SEVERITY_WARNING);
        if (t.buf != NULL) {
            put_str(&t, "store not loaded: ", MRS_MAV_TEXT_MAX);
            if (what != NULL) {
                put_str(&t, what, MRS_MAV_TEXT_MAX);
            }
        }
    }
    queue_ack(m, MAV_CMD_PREFLIGHT_STORAGE, ok ? MAV_RESULT_ACCEPTED : MAV_RESULT_FAILED, m->store_target_system,
              m->store_target_component);
}
