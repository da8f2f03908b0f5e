/* The TTC lookup table: coil current over (drop velocity, total mass), bilinear.
 * firmware/gen/mrs_lut_gen.c (written by `mrseat codegen` from config/controller/ttc_table.toml)
 * defines it. The grid is uniform in both axes. */
#ifndef MRS_LUT_H
#define MRS_LUT_H

#include <stdint.h>

#define MRS_LUT_MAX_V 32
#define MRS_LUT_MAX_M 32

typedef struct {
    uint16_t n_v; /* points along v0, 2..MRS_LUT_MAX_V */
    uint16_t n_m; /* points along mass, 2..MRS_LUT_MAX_M */
    float v0_min_m_s;
    float v0_step_m_s;
    float mass_min_kg;
    float mass_step_kg;
    float current_A[MRS_LUT_MAX_V * MRS_LUT_MAX_M]; /* row-major: index = iv * n_m + im */
    uint32_t crc;                                   /* mrs_crc32 over the fields above as generated */
} mrs_lut_t;

extern const mrs_lut_t MRS_LUT;

#endif
