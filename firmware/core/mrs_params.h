/* Controller parameters. `mrseat codegen` writes the struct from config/params.toml into
 * firmware/gen/mrs_params_gen.h (the fields are the tables, same names in lower case, same order) and the
 * defaults, ranges, names, table CRC and per-parameter access into firmware/gen/mrs_params_gen.c; the rest of
 * the functions declared here are firmware/core/mrs_params.c. */
#ifndef MRS_PARAMS_H
#define MRS_PARAMS_H

#include <stddef.h>
#include <stdint.h>

/* mrs_params_t (one field per table of config/params.toml, in its order), MRS_GEN_PARAM_COUNT and
 * MRS_GEN_PARAM_NAME_MAX. */
#include "mrs_params_gen.h"

typedef enum { MRS_PARAM_F32 = 0, MRS_PARAM_U16 = 1, MRS_PARAM_U8 = 2 } mrs_param_type_t;

typedef struct {
    const char *name; /* upper snake, <= 16 characters */
    uint16_t offset;  /* offsetof(mrs_params_t, field) */
    uint8_t type;     /* mrs_param_type_t */
    float def;        /* default */
    float min;
    float max;
} mrs_param_meta_t;

/* Defined in firmware/gen/mrs_params_gen.c */
extern const mrs_param_meta_t MRS_PARAM_META[];
extern const uint16_t MRS_PARAM_COUNT;
extern const uint32_t MRS_PARAM_META_CRC; /* CRC-32 of the metadata table as generated */

/* Generated (firmware/gen/mrs_params_gen.c). Fill a parameter set with the defaults. */
void mrs_params_defaults(mrs_params_t *params);
/* Read/write one parameter as a float by index; 0 on success, -1 bad index, -2 out of range (unchanged). */
int mrs_param_get(const mrs_params_t *params, uint16_t index, float *value);
int mrs_param_set(mrs_params_t *params, uint16_t index, float value);
/* firmware/core/mrs_params.c from here on. Index of a parameter by name, or -1. */
int mrs_param_find(const char *name);
/* 0 when every parameter lies in [min, max] (and is finite), else 1 + the index of the first that does not. */
uint16_t mrs_params_check(const mrs_params_t *params);
/* CRC-32 (IEEE 802.3, reflected, init and xorout 0xFFFFFFFF) over the parameter values in table order,
 * each as its little-endian float32 bytes: the integrity check of a stored parameter set. */
uint32_t mrs_params_crc(const mrs_params_t *params);
uint32_t mrs_crc32(uint32_t crc, const uint8_t *data, size_t length);

#endif
