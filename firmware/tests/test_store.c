/* Unit tests of the parameter store reader (firmware/port/common/mrs_store.c): round trip of an image built
 * here (a test-only writer, independent of the reader), every status, the fallback outputs and what mrs_init
 * makes of them, NULL safety. Built and run by `make -C firmware host-tests` under ASan + UBSan. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "mrs_core.h"
#include "mrs_store.h"
#include "mrs_test.h"

/* Larger than any content (44 + 4 * 46 + 4 * 32 * 32 = 4324 bytes). */
#define IMAGE_CAP 8192u
/* Room for the parameter values of one image (MRS_PARAM_COUNT is 46). */
#define VALUES_MAX 64u

static uint8_t image[IMAGE_CAP];
static uint8_t sector[MRS_STORE_SECTOR_SIZE];
static mrs_lut_t lut_in;
static mrs_lut_t lut_out;

/* ------------------------------------------------------------------ the test-only writer */

static void put_u16(uint8_t *p, uint32_t off, uint16_t v)
{
    p[off] = (uint8_t)(v & 0xFFu);
    p[off + 1u] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t off, uint32_t v)
{
    p[off] = (uint8_t)(v & 0xFFu);
    p[off + 1u] = (uint8_t)((v >> 8) & 0xFFu);
    p[off + 2u] = (uint8_t)((v >> 16) & 0xFFu);
    p[off + 3u] = (uint8_t)(v >> 24);
}

static uint32_t f32_bits(float v)
{
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    return bits;
}

static void put_f32(uint8_t *p, uint32_t off, float v)
{
    put_u32(p, off, f32_bits(v));
}

static uint32_t get_u32(const uint8_t *p, uint32_t off)
{
    return (uint32_t)p[off] | ((uint32_t)p[off + 1u] << 8) | ((uint32_t)p[off + 2u] << 16) |
           ((uint32_t)p[off + 3u] << 24);
}

/* The table CRC written out here from its definition: each name's bytes and a 0 byte. */
static uint32_t names_crc(void)
{
    const uint8_t zero = 0u;
    uint32_t crc = 0u;
    uint16_t i;
    for (i = 0u; i < MRS_PARAM_COUNT; i++) {
        const char *name = MRS_PARAM_META[i].name;
        crc = mrs_crc32(crc, (const uint8_t *)name, strlen(name));
        crc = mrs_crc32(crc, &zero, 1u);
    }
    return crc;
}

static uint32_t lut_crc(const mrs_lut_t *lut)
{
    uint8_t b[4];
    uint32_t crc = 0u;
    uint32_t k;
    const uint32_t n = (uint32_t)lut->n_v * (uint32_t)lut->n_m;
    put_u16(b, 0u, lut->n_v);
    put_u16(b, 2u, lut->n_m);
    crc = mrs_crc32(crc, b, 4u);
    put_f32(b, 0u, lut->v0_min_m_s);
    crc = mrs_crc32(crc, b, 4u);
    put_f32(b, 0u, lut->v0_step_m_s);
    crc = mrs_crc32(crc, b, 4u);
    put_f32(b, 0u, lut->mass_min_kg);
    crc = mrs_crc32(crc, b, 4u);
    put_f32(b, 0u, lut->mass_step_kg);
    crc = mrs_crc32(crc, b, 4u);
    for (k = 0u; k < n; k++) {
        put_f32(b, 0u, lut->current_A[k]);
        crc = mrs_crc32(crc, b, 4u);
    }
    return crc;
}

/* Offsets of an image with MRS_PARAM_COUNT parameters and an n_v x n_m table. */
static uint32_t off_value(uint16_t index)
{
    return 12u + 4u * (uint32_t)index;
}
static uint32_t off_params_crc(void)
{
    return 12u + 4u * (uint32_t)MRS_PARAM_COUNT;
}
static uint32_t off_dims(void)
{
    return off_params_crc() + 4u;
}
static uint32_t off_current(uint32_t k)
{
    return off_dims() + 4u + 16u + 4u * k;
}

/* Recompute the image CRC of an image of size bytes (the last 4). */
static void reseal(uint8_t *p, uint32_t size)
{
    put_u32(p, size - 4u, mrs_crc32(0u, p, (size_t)(size - 4u)));
}

/* Write the image of values (MRS_PARAM_COUNT floats), params_crc and lut into p with the given header fields;
 * the size written. */
static uint32_t build_raw(uint8_t *p, const float *values, uint32_t params_crc, const mrs_lut_t *lut, uint16_t version,
                          uint16_t n_params, uint32_t table_crc)
{
    uint32_t off = 0u;
    uint32_t k;
    const uint32_t n = (uint32_t)lut->n_v * (uint32_t)lut->n_m;
    uint16_t i;
    p[0] = (uint8_t)'M';
    p[1] = (uint8_t)'R';
    p[2] = (uint8_t)'S';
    p[3] = (uint8_t)'1';
    put_u16(p, 4u, version);
    put_u16(p, 6u, n_params);
    put_u32(p, 8u, table_crc);
    off = 12u;
    for (i = 0u; i < n_params; i++) {
        put_f32(p, off, values[i % MRS_PARAM_COUNT]);
        off += 4u;
    }
    put_u32(p, off, params_crc);
    off += 4u;
    put_u16(p, off, lut->n_v);
    put_u16(p, off + 2u, lut->n_m);
    off += 4u;
    put_f32(p, off, lut->v0_min_m_s);
    put_f32(p, off + 4u, lut->v0_step_m_s);
    put_f32(p, off + 8u, lut->mass_min_kg);
    put_f32(p, off + 12u, lut->mass_step_kg);
    off += 16u;
    for (k = 0u; k < n; k++) {
        put_f32(p, off, lut->current_A[k]);
        off += 4u;
    }
    put_u32(p, off, lut->crc);
    off += 4u;
    put_u32(p, off, mrs_crc32(0u, p, off));
    return off + 4u;
}

static void values_of(const mrs_params_t *params, float *values)
{
    uint16_t i;
    for (i = 0u; i < MRS_PARAM_COUNT && i < VALUES_MAX; i++) {
        values[i] = 0.0f;
        (void)mrs_param_get(params, i, &values[i]);
    }
}

/* The image of a parameter set (stored with its CRC) and a table, as the host writes it. */
static uint32_t build(uint8_t *p, const mrs_params_t *params, const mrs_lut_t *lut)
{
    float values[VALUES_MAX];
    values_of(params, values);
    return build_raw(p, values, mrs_params_crc(params), lut, 1u, MRS_PARAM_COUNT, names_crc());
}

/* A 3 x 4 table with its CRC. */
static void make_lut(mrs_lut_t *lut)
{
    uint32_t k;
    memset(lut, 0, sizeof *lut);
    lut->n_v = 3u;
    lut->n_m = 4u;
    lut->v0_min_m_s = 2.0f;
    lut->v0_step_m_s = 1.5f;
    lut->mass_min_kg = 50.0f;
    lut->mass_step_kg = 25.0f;
    for (k = 0u; k < 12u; k++) {
        lut->current_A[k] = 0.25f * (float)k + 0.125f;
    }
    lut->crc = lut_crc(lut);
}

/* A parameter set unlike the defaults in many fields, integers included, still in range. */
static void make_params(mrs_params_t *p)
{
    mrs_params_defaults(p);
    CHECK(mrs_param_set(p, (uint16_t)mrs_param_find("CTL_RATE_HZ"), 1000.0f) == 0);
    CHECK(mrs_param_set(p, (uint16_t)mrs_param_find("CTL_SCHEME"), 2.0f) == 0);
    CHECK(mrs_param_set(p, (uint16_t)mrs_param_find("IMP_HOLD"), 7.0f) == 0);
    CHECK(mrs_param_set(p, (uint16_t)mrs_param_find("SET_TICKS"), 123.0f) == 0);
    CHECK(mrs_param_set(p, (uint16_t)mrs_param_find("VEH_TIMEOUT"), 4321.0f) == 0);
    CHECK(mrs_param_set(p, (uint16_t)mrs_param_find("FF_G1"), 1.2345f) == 0);
    CHECK(mrs_param_set(p, (uint16_t)mrs_param_find("MR_FMR_QUAD"), -100.5f) == 0);
    CHECK(mrs_param_set(p, (uint16_t)mrs_param_find("TTC_MIN_LEFT_M"), 0.0123f) == 0);
}

/* Fill the outputs with a pattern, so a test sees that the load wrote them. */
static void scribble(mrs_params_t *params, uint32_t *crc, mrs_lut_t *lut)
{
    memset(params, 0xA5, sizeof *params);
    *crc = 0x5A5A5A5Au;
    memset(lut, 0xA5, sizeof *lut);
}

static int params_equal(const mrs_params_t *a, const mrs_params_t *b)
{
    uint16_t i;
    for (i = 0u; i < MRS_PARAM_COUNT; i++) {
        float va = 0.0f;
        float vb = 0.0f;
        (void)mrs_param_get(a, i, &va);
        (void)mrs_param_get(b, i, &vb);
        if (f32_bits(va) != f32_bits(vb)) {
            printf("  parameter %s differs: %.9g, %.9g\n", MRS_PARAM_META[i].name, (double)va, (double)vb);
            return 0;
        }
    }
    return 1;
}

/* Field by field, and every entry past n_v * n_m is 0. */
static int lut_equal(const mrs_lut_t *a, const mrs_lut_t *b)
{
    uint32_t k;
    const uint32_t n = (uint32_t)a->n_v * (uint32_t)a->n_m;
    if (a->n_v != b->n_v || a->n_m != b->n_m || f32_bits(a->v0_min_m_s) != f32_bits(b->v0_min_m_s) ||
        f32_bits(a->v0_step_m_s) != f32_bits(b->v0_step_m_s) || f32_bits(a->mass_min_kg) != f32_bits(b->mass_min_kg) ||
        f32_bits(a->mass_step_kg) != f32_bits(b->mass_step_kg) || a->crc != b->crc) {
        return 0;
    }
    for (k = 0u; k < MRS_LUT_MAX_V * MRS_LUT_MAX_M; k++) {
        if (f32_bits(a->current_A[k]) != f32_bits(k < n ? b->current_A[k] : 0.0f)) {
            return 0;
        }
    }
    return 1;
}

/* A status other than OK and EMPTY: the whole image refused, the defaults with their CRC and MRS_LUT, on which
 * mrs_init runs without a fault (the port flags MRS_FAULT_STORE). */
static void check_corrupt(const uint8_t *p, uint32_t size, mrs_store_status_t expected)
{
    mrs_params_t params;
    mrs_params_t defaults;
    uint32_t crc;
    mrs_state_t s;
    mrs_store_status_t status;
    scribble(&params, &crc, &lut_out);
    status = mrs_store_load(p, size, &params, &crc, &lut_out);
    if (status != expected) {
        printf("  status %s, expected %s\n", mrs_store_status_name(status), mrs_store_status_name(expected));
    }
    CHECK(status == expected);
    mrs_params_defaults(&defaults);
    CHECK(memcmp(&params, &defaults, sizeof params) == 0);
    CHECK_EQ_U(crc, mrs_params_crc(&defaults));
    CHECK(memcmp(&lut_out, &MRS_LUT, sizeof lut_out) == 0);
    mrs_init(&s, &params, crc, &lut_out);
    CHECK_EQ_U(s.faults, 0u);
    CHECK(s.mode == (uint8_t)MRS_MODE_BOOT);
}

static uint32_t build_default_image(void)
{
    mrs_params_t p;
    make_params(&p);
    make_lut(&lut_in);
    return build(image, &p, &lut_in);
}

/* ------------------------------------------------------------------ tests */

static void test_table_crc_and_size(void)
{
    CHECK_EQ_U(mrs_store_table_crc(), names_crc());
    CHECK_EQ_U(mrs_store_size(3u, 4u), 44u + 4u * (uint32_t)MRS_PARAM_COUNT + 48u);
    CHECK_EQ_U(mrs_store_size(2u, 2u), 44u + 4u * (uint32_t)MRS_PARAM_COUNT + 16u);
    CHECK_EQ_U(mrs_store_size(MRS_LUT_MAX_V, MRS_LUT_MAX_M), 44u + 4u * (uint32_t)MRS_PARAM_COUNT + 4096u);
    CHECK(mrs_store_size(MRS_LUT_MAX_V, MRS_LUT_MAX_M) <= IMAGE_CAP);
    CHECK(mrs_store_size(MRS_LUT_MAX_V, MRS_LUT_MAX_M) <= MRS_STORE_SECTOR_SIZE);
    CHECK_EQ_U(mrs_store_size(1u, 4u), 0u);
    CHECK_EQ_U(mrs_store_size(3u, 1u), 0u);
    CHECK_EQ_U(mrs_store_size(MRS_LUT_MAX_V + 1u, 4u), 0u);
    CHECK_EQ_U(mrs_store_size(3u, MRS_LUT_MAX_M + 1u), 0u);
    CHECK_EQ_U(mrs_store_size(0xFFFFu, 0xFFFFu), 0u);
    {
        mrs_params_t p;
        mrs_params_defaults(&p);
        CHECK_EQ_U(mrs_store_size(MRS_LUT.n_v, MRS_LUT.n_m), build(image, &p, &MRS_LUT));
    }
    CHECK(MRS_PARAM_COUNT <= VALUES_MAX);
}

static void test_round_trip(void)
{
    mrs_params_t p;
    mrs_params_t params;
    uint32_t crc;
    uint32_t size;
    mrs_state_t s;
    make_params(&p);
    make_lut(&lut_in);
    size = build(image, &p, &lut_in);
    CHECK_EQ_U(size, mrs_store_size(3u, 4u));
    scribble(&params, &crc, &lut_out);
    CHECK(mrs_store_load(image, size, &params, &crc, &lut_out) == MRS_STORE_OK);
    CHECK(params_equal(&params, &p));
    CHECK(memcmp(&params, &p, sizeof p) == 0); /* both from mrs_params_defaults: the padding is 0 too */
    CHECK_EQ_U(crc, mrs_params_crc(&p));
    CHECK(lut_equal(&lut_out, &lut_in));
    mrs_init(&s, &params, crc, &lut_out);
    CHECK_EQ_U(s.faults, 0u);
    CHECK(s.scheme == 2u);
    CHECK_NEAR(s.dt_s, 0.001f, 1e-9);
}

static void test_round_trip_generated(void)
{
    mrs_params_t p;
    mrs_params_t params;
    uint32_t crc;
    uint32_t size;
    mrs_state_t s;
    mrs_params_defaults(&p);
    size = build(image, &p, &MRS_LUT);
    scribble(&params, &crc, &lut_out);
    CHECK(mrs_store_load(image, size, &params, &crc, &lut_out) == MRS_STORE_OK);
    CHECK(memcmp(&params, &p, sizeof p) == 0);
    CHECK_EQ_U(crc, mrs_params_crc(&p));
    CHECK(memcmp(&lut_out, &MRS_LUT, sizeof lut_out) == 0);
    mrs_init(&s, &params, crc, &lut_out);
    CHECK_EQ_U(s.faults, 0u);
}

/* The whole sector as it reads after flashing: the content, then erased bytes. */
static void test_image_in_erased_sector(void)
{
    mrs_params_t p;
    mrs_params_t params;
    uint32_t crc;
    uint32_t size;
    make_params(&p);
    make_lut(&lut_in);
    memset(sector, 0xFF, sizeof sector);
    size = build(sector, &p, &lut_in);
    scribble(&params, &crc, &lut_out);
    CHECK(mrs_store_load(sector, (uint32_t)sizeof sector, &params, &crc, &lut_out) == MRS_STORE_OK);
    CHECK(params_equal(&params, &p));
    CHECK(lut_equal(&lut_out, &lut_in));
    /* trailing bytes are not part of the content: changing them changes nothing */
    sector[size] = 0x00u;
    sector[sizeof sector - 1u] = 0x12u;
    CHECK(mrs_store_load(sector, (uint32_t)sizeof sector, &params, &crc, &lut_out) == MRS_STORE_OK);
    CHECK_EQ_U(crc, mrs_params_crc(&p));
}

static void test_erased_is_empty_and_runs_on_defaults(void)
{
    mrs_params_t params;
    mrs_params_t defaults;
    uint32_t crc;
    mrs_state_t s;
    memset(sector, 0xFF, sizeof sector);
    scribble(&params, &crc, &lut_out);
    CHECK(mrs_store_load(sector, (uint32_t)sizeof sector, &params, &crc, &lut_out) == MRS_STORE_EMPTY);
    mrs_params_defaults(&defaults);
    CHECK(memcmp(&params, &defaults, sizeof params) == 0);
    CHECK_EQ_U(crc, mrs_params_crc(&defaults));
    CHECK(memcmp(&lut_out, &MRS_LUT, sizeof lut_out) == 0);
    mrs_init(&s, &params, crc, &lut_out);
    CHECK_EQ_U(s.faults, 0u);
    CHECK(s.mode == (uint8_t)MRS_MODE_BOOT);
    /* only the first 4 bytes decide; 4 bytes are enough */
    scribble(&params, &crc, &lut_out);
    CHECK(mrs_store_load(sector, 4u, &params, &crc, &lut_out) == MRS_STORE_EMPTY);
    CHECK_EQ_U(crc, mrs_params_crc(&defaults));
    sector[3] = 0xFEu;
    check_corrupt(sector, (uint32_t)sizeof sector, MRS_STORE_BAD_MAGIC);
}

static void test_bad_magic(void)
{
    const uint32_t size = build_default_image();
    image[3] = (uint8_t)'2';
    reseal(image, size);
    check_corrupt(image, size, MRS_STORE_BAD_MAGIC);
    memset(image, 0, 4u); /* a zeroed sector */
    check_corrupt(image, size, MRS_STORE_BAD_MAGIC);
}

static void test_bad_version(void)
{
    uint32_t size = build_default_image();
    put_u16(image, 4u, 2u);
    reseal(image, size);
    check_corrupt(image, size, MRS_STORE_BAD_VERSION);
    put_u16(image, 4u, 0u);
    reseal(image, size);
    check_corrupt(image, size, MRS_STORE_BAD_VERSION);
    put_u16(image, 4u, 0x0100u); /* 1 big-endian */
    reseal(image, size);
    check_corrupt(image, size, MRS_STORE_BAD_VERSION);
}

/* Every truncation of a valid image. */
static void test_short_image(void)
{
    const uint32_t size = build_default_image();
    uint32_t cut;
    for (cut = 0u; cut < size; cut++) {
        check_corrupt(image, cut, MRS_STORE_BAD_SIZE);
    }
}

static void test_bad_n_params(void)
{
    mrs_params_t p;
    float values[VALUES_MAX];
    uint32_t size;
    make_params(&p);
    make_lut(&lut_in);
    values_of(&p, values);
    size = build_raw(image, values, mrs_params_crc(&p), &lut_in, 1u, (uint16_t)(MRS_PARAM_COUNT + 1u), names_crc());
    check_corrupt(image, size, MRS_STORE_BAD_SIZE);
    size = build_raw(image, values, mrs_params_crc(&p), &lut_in, 1u, (uint16_t)(MRS_PARAM_COUNT - 1u), names_crc());
    check_corrupt(image, size, MRS_STORE_BAD_SIZE);
    size = build_raw(image, values, mrs_params_crc(&p), &lut_in, 1u, 0u, names_crc());
    check_corrupt(image, size, MRS_STORE_BAD_SIZE);
}

static void test_bad_lut_size(void)
{
    const uint16_t bad[][2] = {
        {1u, 4u}, {0u, 4u}, {MRS_LUT_MAX_V + 1u, 4u}, {3u, 1u}, {3u, 0u}, {3u, MRS_LUT_MAX_M + 1u}, {0xFFFFu, 0xFFFFu}};
    uint32_t size;
    size_t k;
    for (k = 0u; k < sizeof bad / sizeof bad[0]; k++) {
        size = build_default_image();
        put_u16(image, off_dims(), bad[k][0]);
        put_u16(image, off_dims() + 2u, bad[k][1]);
        reseal(image, size);
        check_corrupt(image, IMAGE_CAP, MRS_STORE_BAD_SIZE);
    }
    /* a larger table than the image holds: its content runs past the end */
    size = build_default_image();
    put_u16(image, off_dims(), 4u);
    reseal(image, size);
    check_corrupt(image, size, MRS_STORE_BAD_SIZE);
}

static void test_bad_table(void)
{
    mrs_params_t p;
    float values[VALUES_MAX];
    uint32_t size;
    make_params(&p);
    make_lut(&lut_in);
    values_of(&p, values);
    size = build_raw(image, values, mrs_params_crc(&p), &lut_in, 1u, MRS_PARAM_COUNT, names_crc() ^ 1u);
    check_corrupt(image, size, MRS_STORE_BAD_TABLE);
    /* the CRC of the names without their terminators: another table */
    {
        uint32_t crc = 0u;
        uint16_t i;
        for (i = 0u; i < MRS_PARAM_COUNT; i++) {
            crc = mrs_crc32(crc, (const uint8_t *)MRS_PARAM_META[i].name, strlen(MRS_PARAM_META[i].name));
        }
        size = build_raw(image, values, mrs_params_crc(&p), &lut_in, 1u, MRS_PARAM_COUNT, crc);
        check_corrupt(image, size, MRS_STORE_BAD_TABLE);
    }
}

static void test_bad_image_crc(void)
{
    uint32_t size = build_default_image();
    image[off_value(0u)] ^= 0x01u;
    check_corrupt(image, size, MRS_STORE_BAD_CRC);
    size = build_default_image();
    put_u32(image, size - 4u, get_u32(image, size - 4u) ^ 0x80000000u);
    check_corrupt(image, size, MRS_STORE_BAD_CRC);
    size = build_default_image();
    image[off_current(11u)] ^= 0x10u;
    check_corrupt(image, size, MRS_STORE_BAD_CRC);
    /* the table CRC corrupted in place: the image CRC is checked first */
    size = build_default_image();
    image[8] ^= 0x01u;
    check_corrupt(image, size, MRS_STORE_BAD_CRC);
}

static void check_value(const char *name, float value, mrs_store_status_t expected)
{
    const int index = mrs_param_find(name);
    const uint32_t size = build_default_image();
    CHECK(index >= 0);
    if (index < 0) {
        return;
    }
    put_f32(image, off_value((uint16_t)index), value);
    reseal(image, size);
    check_corrupt(image, size, expected);
}

static void test_bad_values(void)
{
    check_value("CTL_RATE_HZ", NAN, MRS_STORE_BAD_VALUE);
    check_value("FF_G1", INFINITY, MRS_STORE_BAD_VALUE);
    check_value("MR_FMR_QUAD", -INFINITY, MRS_STORE_BAD_VALUE);
    check_value("CTL_SCHEME", NAN, MRS_STORE_BAD_VALUE);
    check_value("CTL_SCHEME", 2.5f, MRS_STORE_BAD_VALUE);
    check_value("CTL_SCHEME", 300.0f, MRS_STORE_BAD_VALUE);
    check_value("CTL_SCHEME", 256.0f, MRS_STORE_BAD_VALUE);
    check_value("CTL_SCHEME", -1.0f, MRS_STORE_BAD_VALUE);
    check_value("IMP_HOLD", 1e30f, MRS_STORE_BAD_VALUE);
    check_value("IMP_HOLD", 0.0001f, MRS_STORE_BAD_VALUE);
    check_value("SET_TICKS", 65536.0f, MRS_STORE_BAD_VALUE);
    check_value("SET_TICKS", 100.5f, MRS_STORE_BAD_VALUE);
    check_value("VEH_TIMEOUT", -INFINITY, MRS_STORE_BAD_VALUE);
}

static void test_bad_lut_values(void)
{
    uint32_t size = build_default_image();
    put_f32(image, off_current(5u), NAN);
    reseal(image, size);
    check_corrupt(image, size, MRS_STORE_BAD_VALUE);
    size = build_default_image();
    put_f32(image, off_dims() + 4u + 4u, INFINITY); /* v0_step_m_s */
    reseal(image, size);
    check_corrupt(image, size, MRS_STORE_BAD_VALUE);
}

/* A value may be anything its C type holds: the ranges are mrs_init's business (it faults). */
static void test_ranges_refused(void)
{
    const struct {
        const char *name;
        float value;
    } cases[] = {{"CTL_SCHEME", 255.0f}, {"SET_TICKS", 65535.0f}, {"CTL_RATE_HZ", -1.0f}, {"FF_G2", 1e30f}};
    size_t k;
    for (k = 0u; k < sizeof cases / sizeof cases[0]; k++) {
        mrs_params_t p;
        mrs_params_t params;
        uint32_t crc;
        uint32_t size;
        uint16_t bad = 0u;
        const int index = mrs_param_find(cases[k].name);
        float values[VALUES_MAX];
        CHECK(index >= 0);
        if (index < 0) {
            continue;
        }
        make_params(&p);
        make_lut(&lut_in);
        values_of(&p, values);
        values[index] = cases[k].value;
        size = build_raw(image, values, 0u, &lut_in, 1u, MRS_PARAM_COUNT, names_crc());
        /* the range is checked before the stored params_crc (0 here): BAD_RANGE names the parameter */
        check_corrupt(image, size, MRS_STORE_BAD_RANGE);
        (void)memcpy(&params, &p, sizeof params);
        CHECK(mrs_param_set(&params, (uint16_t)index, cases[k].value) != 0); /* the setter refuses it too */
        CHECK(mrs_store_load_why(image, size, &params, &crc, &lut_out, &bad) == MRS_STORE_BAD_RANGE);
        CHECK_EQ_U(bad, (uint32_t)index + 1u);
    }
}

/* The two CRCs an intact image carries are checked as mrs_init would: a mismatch refuses the whole image. */
static void test_stored_crcs_refused(void)
{
    char reason[40];
    uint32_t size = build_default_image();
    put_u32(image, off_params_crc(), get_u32(image, off_params_crc()) ^ 4u);
    reseal(image, size);
    check_corrupt(image, size, MRS_STORE_BAD_PARAMS_CRC);

    size = build_default_image();
    put_u32(image, size - 8u, lut_in.crc ^ 1u);
    reseal(image, size);
    check_corrupt(image, size, MRS_STORE_BAD_LUT);

    size = build_default_image();
    put_f32(image, off_current(0u), 7.0f); /* above the 6 A of mrs_lut_valid */
    reseal(image, size);
    check_corrupt(image, size, MRS_STORE_BAD_LUT);

    CHECK_EQ_U(mrs_store_reason(reason, (uint32_t)sizeof reason, MRS_STORE_BAD_LUT, 0u), 7u);
    CHECK(strcmp(reason, "BAD_LUT") == 0);
    (void)mrs_store_reason(reason, (uint32_t)sizeof reason, MRS_STORE_BAD_RANGE, 1u);
    CHECK(strncmp(reason, "BAD_RANGE ", 10u) == 0 && strcmp(reason + 10, MRS_PARAM_META[0].name) == 0);
    CHECK_EQ_U(mrs_store_reason(reason, 5u, MRS_STORE_BAD_RANGE, 1u), 4u); /* cut, terminated */
    CHECK(strcmp(reason, "BAD_") == 0);
}

static void test_null_safety(void)
{
    mrs_params_t params;
    mrs_params_t defaults;
    uint32_t crc;
    const uint32_t size = build_default_image();
    mrs_params_defaults(&defaults);
    CHECK(mrs_store_load(NULL, 0u, NULL, NULL, NULL) == MRS_STORE_BAD_ARG);
    CHECK(mrs_store_load(image, size, NULL, NULL, NULL) == MRS_STORE_BAD_ARG);

    scribble(&params, &crc, &lut_out);
    CHECK(mrs_store_load(NULL, size, &params, &crc, &lut_out) == MRS_STORE_BAD_ARG);
    CHECK(memcmp(&params, &defaults, sizeof params) == 0);
    CHECK_EQ_U(crc, mrs_params_crc(&defaults));
    CHECK(memcmp(&lut_out, &MRS_LUT, sizeof lut_out) == 0);

    scribble(&params, &crc, &lut_out);
    CHECK(mrs_store_load(image, size, NULL, &crc, &lut_out) == MRS_STORE_BAD_ARG);
    CHECK_EQ_U(crc, mrs_params_crc(&defaults));
    CHECK(memcmp(&lut_out, &MRS_LUT, sizeof lut_out) == 0);

    scribble(&params, &crc, &lut_out);
    CHECK(mrs_store_load(image, size, &params, NULL, &lut_out) == MRS_STORE_BAD_ARG);
    CHECK(memcmp(&params, &defaults, sizeof params) == 0);

    scribble(&params, &crc, &lut_out);
    CHECK(mrs_store_load(image, size, &params, &crc, NULL) == MRS_STORE_BAD_ARG);
    CHECK(memcmp(&params, &defaults, sizeof params) == 0);
    CHECK_EQ_U(crc, mrs_params_crc(&defaults));
}

static void test_status_names(void)
{
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_OK), "OK") == 0);
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_EMPTY), "EMPTY") == 0);
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_BAD_MAGIC), "BAD_MAGIC") == 0);
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_BAD_VERSION), "BAD_VERSION") == 0);
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_BAD_SIZE), "BAD_SIZE") == 0);
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_BAD_TABLE), "BAD_TABLE") == 0);
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_BAD_CRC), "BAD_CRC") == 0);
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_BAD_VALUE), "BAD_VALUE") == 0);
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_BAD_ARG), "BAD_ARG") == 0);
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_BAD_RANGE), "BAD_RANGE") == 0);
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_BAD_PARAMS_CRC), "BAD_PARAMS_CRC") == 0);
    CHECK(strcmp(mrs_store_status_name(MRS_STORE_BAD_LUT), "BAD_LUT") == 0);
    CHECK(strcmp(mrs_store_status_name((mrs_store_status_t)99), "UNKNOWN") == 0);
}

/* Every single flipped bit of a valid image is refused (no bit of the content is left unchecked). */
static void test_every_bit_flip_refused(void)
{
    mrs_params_t params;
    uint32_t crc;
    const uint32_t size = build_default_image();
    uint32_t bit;
    int all_refused = 1;
    for (bit = 0u; bit < 8u * size; bit++) {
        image[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
        if (mrs_store_load(image, size, &params, &crc, &lut_out) == MRS_STORE_OK) {
            printf("  bit %u accepted\n", (unsigned)bit);
            all_refused = 0;
        }
        image[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
    }
    CHECK(all_refused);
    CHECK(mrs_store_load(image, size, &params, &crc, &lut_out) == MRS_STORE_OK);
}

int main(void)
{
    RUN(test_table_crc_and_size);
    RUN(test_round_trip);
    RUN(test_round_trip_generated);
    RUN(test_image_in_erased_sector);
    RUN(test_erased_is_empty_and_runs_on_defaults);
    RUN(test_bad_magic);
    RUN(test_bad_version);
    RUN(test_short_image);
    RUN(test_bad_n_params);
    RUN(test_bad_lut_size);
    RUN(test_bad_table);
    RUN(test_bad_image_crc);
    RUN(test_bad_values);
    RUN(test_bad_lut_values);
    RUN(test_ranges_refused);
    RUN(test_stored_crcs_refused);
    RUN(test_null_safety);
    RUN(test_status_names);
    RUN(test_every_bit_flip_refused);
    return mrs_test_summary();
}
