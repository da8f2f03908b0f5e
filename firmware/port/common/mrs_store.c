/* The parameter store image (mrs_store.h). host/mrseat/link/store.py mirrors this file: keep the order of the
 * checks the same in both. */
#include "mrs_store.h"

#include <string.h>

#include "mrs_core.h" /* mrs_lut_valid: the store is refused on whatever mrs_init would fault on */

/* A name of MRS_PARAM_META is at most 16 characters (mrs_params.h); the scan of the table CRC stops here. */
#define MRS_STORE_NAME_SCAN 64u

static const uint8_t STORE_MAGIC[4] = {(uint8_t)'M', (uint8_t)'R', (uint8_t)'S', (uint8_t)'1'};

/* ------------------------------------------------------------------ little-endian reads (offsets checked by
 * the caller against the size) */

static uint16_t rd_u16(const uint8_t *p, uint32_t off)
{
    return (uint16_t)((uint32_t)p[off] | ((uint32_t)p[off + 1u] << 8));
}

static uint32_t rd_u32(const uint8_t *p, uint32_t off)
{
    return (uint32_t)p[off] | ((uint32_t)p[off + 1u] << 8) | ((uint32_t)p[off + 2u] << 16) |
           ((uint32_t)p[off + 3u] << 24);
}

static float bits_f32(uint32_t bits)
{
    float value;
    (void)memcpy(&value, &bits, sizeof value);
    return value;
}

/* Exponent not all ones: neither an infinity nor a NaN. */
static int bits_finite(uint32_t bits)
{
    return ((bits >> 23) & 0xFFu) != 0xFFu;
}

/* ------------------------------------------------------------------ helpers */

uint32_t mrs_store_size(uint16_t n_v, uint16_t n_m)
{
    if (n_v < 2u || n_v > MRS_LUT_MAX_V || n_m < 2u || n_m > MRS_LUT_MAX_M) {
        return 0u;
    }
    return 44u + 4u * (uint32_t)MRS_PARAM_COUNT + 4u * (uint32_t)n_v * (uint32_t)n_m;
}

uint32_t mrs_store_table_crc(void)
{
    const uint8_t terminator = 0u;
    uint32_t crc = 0u;
    uint16_t i;
    for (i = 0u; i < MRS_PARAM_COUNT; i++) {
        const char *name = MRS_PARAM_META[i].name;
        if (name != NULL) {
            size_t length = 0u;
            while (length < MRS_STORE_NAME_SCAN && name[length] != '\0') {
                length++;
            }
            crc = mrs_crc32(crc, (const uint8_t *)name, length);
        }
        crc = mrs_crc32(crc, &terminator, 1u);
    }
    return crc;
}

const char *mrs_store_status_name(mrs_store_status_t status)
{
    switch (status) {
    case MRS_STORE_OK:
        return "OK";
    case MRS_STORE_EMPTY:
        return "EMPTY";
    case MRS_STORE_BAD_MAGIC:
        return "BAD_MAGIC";
    case MRS_STORE_BAD_VERSION:
        return "BAD_VERSION";
    case MRS_STORE_BAD_SIZE:
        return "BAD_SIZE";
    case MRS_STORE_BAD_TABLE:
        return "BAD_TABLE";
    case MRS_STORE_BAD_CRC:
        return "BAD_CRC";
    case MRS_STORE_BAD_VALUE:
        return "BAD_VALUE";
    case MRS_STORE_BAD_ARG:
        return "BAD_ARG";
    case MRS_STORE_BAD_RANGE:
        return "BAD_RANGE";
    case MRS_STORE_BAD_PARAMS_CRC:
        return "BAD_PARAMS_CRC";
    case MRS_STORE_BAD_LUT:
        return "BAD_LUT";
    default:
        return "UNKNOWN";
    }
}

/* Every status but OK: the generated defaults, MRS_LUT, and their CRC, into whichever outputs are not NULL:
 * nothing of a refused image is ever used. */
static mrs_store_status_t store_fail(mrs_store_status_t status, mrs_params_t *params, uint32_t *params_crc,
                                     mrs_lut_t *lut)
{
    mrs_params_t defaults;
    mrs_params_defaults(&defaults);
    if (params != NULL) {
        *params = defaults;
    }
    if (params_crc != NULL) {
        *params_crc = mrs_params_crc(&defaults);
    }
    if (lut != NULL) {
        *lut = MRS_LUT;
    }
    return status;
}

/* One parameter into its field through the table's offset and type; 0 when the value does not suit the type
 * (non-finite, or for an integer not an integer or out of its C type), -1 when the table row is unusable. */
static int set_param(mrs_params_t *params, const mrs_param_meta_t *meta, uint32_t bits)
{
    uint8_t *base = (uint8_t *)params;
    const float value = bits_f32(bits);
    float top;
    size_t width;
    switch (meta->type) {
    case (uint8_t)MRS_PARAM_F32:
        width = sizeof(float);
        top = 0.0f;
        break;
    case (uint8_t)MRS_PARAM_U16:
        width = sizeof(uint16_t);
        top = 65535.0f;
        break;
    case (uint8_t)MRS_PARAM_U8:
        width = sizeof(uint8_t);
        top = 255.0f;
        break;
    default:
        return -1;
    }
    if ((size_t)meta->offset > sizeof(mrs_params_t) - width) {
        return -1;
    }
    if (!bits_finite(bits)) {
        return 0;
    }
    if (width == sizeof(float)) {
        (void)memcpy(base + meta->offset, &value, sizeof value);
        return 1;
    }
    /* in range before the conversion: a float out of the integer type's range is undefined behaviour */
    if (!(value >= 0.0f && value <= top) || (float)(uint32_t)value != value) {
        return 0;
    }
    if (width == sizeof(uint16_t)) {
        const uint16_t number = (uint16_t)(uint32_t)value;
        (void)memcpy(base + meta->offset, &number, sizeof number);
    } else {
        base[meta->offset] = (uint8_t)(uint32_t)value;
    }
    return 1;
}

/* ------------------------------------------------------------------ load */

mrs_store_status_t mrs_store_load(const uint8_t *image, uint32_t size, mrs_params_t *params, uint32_t *params_crc,
                                  mrs_lut_t *lut)
{
    return mrs_store_load_why(image, size, params, params_crc, lut, NULL);
}

mrs_store_status_t mrs_store_load_why(const uint8_t *image, uint32_t size, mrs_params_t *params, uint32_t *params_crc,
                                      mrs_lut_t *lut, uint16_t *bad_param)
{
    uint32_t n_params;
    uint32_t off_dims;
    uint32_t off_axes;
    uint32_t off_currents;
    uint32_t off_lut_crc;
    uint32_t off_image_crc;
    uint32_t n;
    uint32_t k;
    uint16_t n_v;
    uint16_t n_m;
    uint16_t i;
    uint16_t bad;
    uint32_t bits;

    if (bad_param != NULL) {
        *bad_param = 0u;
    }
    if (image == NULL || params == NULL || params_crc == NULL || lut == NULL) {
        return store_fail(MRS_STORE_BAD_ARG, params, params_crc, lut);
    }
    if (size < 4u) {
        return store_fail(MRS_STORE_BAD_SIZE, params, params_crc, lut);
    }
    if (image[0] == 0xFFu && image[1] == 0xFFu && image[2] == 0xFFu && image[3] == 0xFFu) {
        return store_fail(MRS_STORE_EMPTY, params, params_crc, lut);
    }
    if (memcmp(image, STORE_MAGIC, sizeof STORE_MAGIC) != 0) {
        return store_fail(MRS_STORE_BAD_MAGIC, params, params_crc, lut);
    }
    if (size < 6u) {
        return store_fail(MRS_STORE_BAD_SIZE, params, params_crc, lut);
    }
    if (rd_u16(image, 4u) != MRS_STORE_VERSION) {
        return store_fail(MRS_STORE_BAD_VERSION, params, params_crc, lut);
    }
    if (size < 8u) {
        return store_fail(MRS_STORE_BAD_SIZE, params, params_crc, lut);
    }
    n_params = rd_u16(image, 6u);
    if (n_params != (uint32_t)MRS_PARAM_COUNT) {
        return store_fail(MRS_STORE_BAD_SIZE, params, params_crc, lut);
    }
    /* header, values, params_crc: then n_v and n_m (n_params <= 0xFFFF, no overflow) */
    off_dims = MRS_STORE_HEADER_SIZE + 4u * n_params + 4u;
    if (size < off_dims + 4u) {
        return store_fail(MRS_STORE_BAD_SIZE, params, params_crc, lut);
    }
    n_v = rd_u16(image, off_dims);
    n_m = rd_u16(image, off_dims + 2u);
    if (n_v < 2u || n_v > MRS_LUT_MAX_V || n_m < 2u || n_m > MRS_LUT_MAX_M) {
        return store_fail(MRS_STORE_BAD_SIZE, params, params_crc, lut);
    }
    n = (uint32_t)n_v * (uint32_t)n_m;
    off_axes = off_dims + 4u;
    off_currents = off_axes + 16u;
    off_lut_crc = off_currents + 4u * n;
    off_image_crc = off_lut_crc + 4u;
    if (size < off_image_crc + 4u) {
        return store_fail(MRS_STORE_BAD_SIZE, params, params_crc, lut);
    }
    if (mrs_crc32(0u, image, off_image_crc) != rd_u32(image, off_image_crc)) {
        return store_fail(MRS_STORE_BAD_CRC, params, params_crc, lut);
    }
    if (rd_u32(image, 8u) != mrs_store_table_crc()) {
        return store_fail(MRS_STORE_BAD_TABLE, params, params_crc, lut);
    }

    /* the outputs are written from here on; any failure below replaces them with the defaults */
    mrs_params_defaults(params);
    for (i = 0u; i < MRS_PARAM_COUNT; i++) {
        const int result = set_param(params, &MRS_PARAM_META[i], rd_u32(image, MRS_STORE_HEADER_SIZE + 4u * i));
        if (result < 0) {
            return store_fail(MRS_STORE_BAD_TABLE, params, params_crc, lut);
        }
        if (result == 0) {
            if (bad_param != NULL) {
                *bad_param = (uint16_t)(i + 1u);
            }
            return store_fail(MRS_STORE_BAD_VALUE, params, params_crc, lut);
        }
    }
    (void)memset(lut, 0, sizeof *lut);
    lut->n_v = n_v;
    lut->n_m = n_m;
    for (k = 0u; k < 4u; k++) {
        bits = rd_u32(image, off_axes + 4u * k);
        if (!bits_finite(bits)) {
            return store_fail(MRS_STORE_BAD_VALUE, params, params_crc, lut);
        }
        if (k == 0u) {
            lut->v0_min_m_s = bits_f32(bits);
        } else if (k == 1u) {
            lut->v0_step_m_s = bits_f32(bits);
        } else if (k == 2u) {
            lut->mass_min_kg = bits_f32(bits);
        } else {
            lut->mass_step_kg = bits_f32(bits);
        }
    }
    for (k = 0u; k < n; k++) {
        bits = rd_u32(image, off_currents + 4u * k);
        if (!bits_finite(bits)) {
            return store_fail(MRS_STORE_BAD_VALUE, params, params_crc, lut);
        }
        lut->current_A[k] = bits_f32(bits);
    }
    lut->crc = rd_u32(image, off_lut_crc);
    *params_crc = rd_u32(image, MRS_STORE_HEADER_SIZE + 4u * n_params);
    /* what mrs_init would fault on refuses the whole store here: the port then runs on the defaults (STORE),
     * not in FAULT on a set it should never have taken */
    bad = mrs_params_check(params);
    if (bad != 0u) {
        if (bad_param != NULL) {
            *bad_param = bad;
        }
        return store_fail(MRS_STORE_BAD_RANGE, params, params_crc, lut);
    }
    if (*params_crc != mrs_params_crc(params)) {
        return store_fail(MRS_STORE_BAD_PARAMS_CRC, params, params_crc, lut);
    }
    if (mrs_lut_valid(lut) == 0) {
        return store_fail(MRS_STORE_BAD_LUT, params, params_crc, lut);
    }
    return MRS_STORE_OK;
}

uint32_t mrs_store_reason(char *buf, uint32_t size, mrs_store_status_t status, uint16_t bad_param)
{
    const char *parts[3];
    uint32_t used = 0u;
    uint32_t k;
    if (buf == NULL || size == 0u) {
        return 0u;
    }
    parts[0] = mrs_store_status_name(status);
    parts[1] = NULL;
    parts[2] = NULL;
    if (bad_param != 0u && bad_param <= MRS_PARAM_COUNT && MRS_PARAM_META[bad_param - 1u].name != NULL) {
        parts[1] = " ";
        parts[2] = MRS_PARAM_META[bad_param - 1u].name;
    }
    for (k = 0u; k < 3u; k++) {
        const char *text = parts[k];
        uint32_t j;
        for (j = 0u; text != NULL && j < MRS_STORE_NAME_SCAN && text[j] != '\0' && used + 1u < size; j++) {
            buf[used] = text[j];
            used++;
        }
    }
    buf[used] = '\0';
    return used;
}

/* ------------------------------------------------------------------ write */

static void wr_u16(uint8_t *p, uint32_t off, uint16_t value)
{
    p[off] = (uint8_t)(value & 0xFFu);
    p[off + 1u] = (uint8_t)(value >> 8);
}

static void wr_u32(uint8_t *p, uint32_t off, uint32_t value)
{
    p[off] = (uint8_t)(value & 0xFFu);
    p[off + 1u] = (uint8_t)((value >> 8) & 0xFFu);
    p[off + 2u] = (uint8_t)((value >> 16) & 0xFFu);
    p[off + 3u] = (uint8_t)(value >> 24);
}

static uint32_t f32_to_bits(float value)
{
    uint32_t bits;
    (void)memcpy(&bits, &value, sizeof bits);
    return bits;
}

uint32_t mrs_store_write(const mrs_params_t *params, const mrs_lut_t *lut, uint8_t *image, uint32_t size)
{
    uint32_t content;
    uint32_t off;
    uint32_t n;
    uint32_t k;
    uint16_t i;
    if (params == NULL || lut == NULL || image == NULL) {
        return 0u;
    }
    content = mrs_store_size(lut->n_v, lut->n_m);
    if (content == 0u || size < content) {
        return 0u;
    }
    (void)memcpy(image, STORE_MAGIC, sizeof STORE_MAGIC);
    wr_u16(image, 4u, (uint16_t)MRS_STORE_VERSION);
    wr_u16(image, 6u, MRS_PARAM_COUNT);
    wr_u32(image, 8u, mrs_store_table_crc());
    off = MRS_STORE_HEADER_SIZE;
    for (i = 0u; i < MRS_PARAM_COUNT; i++) {
        float value = 0.0f;
        uint32_t bits;
        if (mrs_param_get(params, i, &value) != 0) {
            return 0u;
        }
        bits = f32_to_bits(value);
        if (!bits_finite(bits)) {
            return 0u;
        }
        wr_u32(image, off, bits);
        off += 4u;
    }
    wr_u32(image, off, mrs_params_crc(params));
    off += 4u;
    wr_u16(image, off, lut->n_v);
    wr_u16(image, off + 2u, lut->n_m);
    off += 4u;
    n = (uint32_t)lut->n_v * (uint32_t)lut->n_m;
    for (k = 0u; k < 4u + n; k++) {
        float value;
        uint32_t bits;
        if (k == 0u) {
            value = lut->v0_min_m_s;
        } else if (k == 1u) {
            value = lut->v0_step_m_s;
        } else if (k == 2u) {
            value = lut->mass_min_kg;
        } else if (k == 3u) {
            value = lut->mass_step_kg;
        } else {
            value = lut->current_A[k - 4u];
        }
        bits = f32_to_bits(value);
        if (!bits_finite(bits)) {
            return 0u;
        }
        wr_u32(image, off, bits);
        off += 4u;
    }
    wr_u32(image, off, lut->crc);
    off += 4u;
    wr_u32(image, off, mrs_crc32(0u, image, off));
    return off + 4u;
}
