/* The parameter functions without a per-parameter part (mrs_params.h): lookup by name, range check, the value
 * CRC and CRC-32 itself. The per-parameter ones (defaults, get, set) and MRS_PARAM_META are generated from
 * config/params.toml into firmware/gen/mrs_params_gen.c; MRS_GEN_PARAM_COUNT comes with mrs_params_t from
 * firmware/gen/mrs_params_gen.h. */
#include "mrs_params.h"

#include <string.h>

int mrs_param_find(const char *name)
{
    uint16_t i;
    if (name == NULL) {
        return -1;
    }
    for (i = 0u; i < MRS_GEN_PARAM_COUNT; i++) {
        /* at most NAME_MAX + 1 characters are read: a name need not be terminated after that */
        if (strncmp(name, MRS_PARAM_META[i].name, MRS_GEN_PARAM_NAME_MAX + 1u) == 0) {
            return (int)i;
        }
    }
    return -1;
}

/* NULL counts as the first parameter being bad. */
uint16_t mrs_params_check(const mrs_params_t *params)
{
    uint16_t i;
    float value;
    if (params == NULL) {
        return 1u;
    }
    for (i = 0u; i < MRS_GEN_PARAM_COUNT; i++) {
        value = 0.0f;
        (void)mrs_param_get(params, i, &value);
        if (!(value >= MRS_PARAM_META[i].min && value <= MRS_PARAM_META[i].max)) {
            return (uint16_t)(i + 1u);
        }
    }
    return 0u;
}

uint32_t mrs_params_crc(const mrs_params_t *params)
{
    uint32_t crc = 0u;
    uint32_t bits;
    uint8_t bytes[4];
    uint16_t i;
    float value;
    if (params == NULL) {
        return 0u;
    }
    for (i = 0u; i < MRS_GEN_PARAM_COUNT; i++) {
        value = 0.0f;
        (void)mrs_param_get(params, i, &value);
        (void)memcpy(&bits, &value, sizeof(bits));
        bytes[0] = (uint8_t)(bits & 0xFFu);
        bytes[1] = (uint8_t)((bits >> 8) & 0xFFu);
        bytes[2] = (uint8_t)((bits >> 16) & 0xFFu);
        bytes[3] = (uint8_t)((bits >> 24) & 0xFFu);
        crc = mrs_crc32(crc, bytes, sizeof(bytes));
    }
    return crc;
}

/* CRC-32 IEEE 802.3 (reflected polynomial 0xEDB88320, init and xorout 0xFFFFFFFF), bitwise, in
 * zlib's convention: mrs_crc32(0, d, n) is the CRC of d, and mrs_crc32(mrs_crc32(0, a, n), b, m)
 * the CRC of a followed by b. mrs_crc32(0, "123456789", 9) == 0xCBF43926. */
uint32_t mrs_crc32(uint32_t crc, const uint8_t *data, size_t length)
{
    size_t i;
    unsigned int bit;
    if (data == NULL) {
        return crc;
    }
    crc = ~crc;
    for (i = 0u; i < length; i++) {
        crc ^= (uint32_t)data[i];
        for (bit = 0u; bit < 8u; bit++) {
            crc = (crc >> 1) ^ (0xEDB88320u & ((uint32_t)0u - (crc & 1u)));
        }
    }
    return ~crc;
}
