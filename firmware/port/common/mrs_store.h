/* The parameter store: the image of the flash sector that holds the parameter set and the TTC lookup table
 * (STM32F405 sector 11, MRS_STORE_SECTOR_ADDR, MRS_STORE_SECTOR_SIZE bytes; under QEMU the host loads it there
 * with -device loader,file=store.bin,addr=0x080E0000). Written by the host (host/mrseat/link/store.py, which
 * also mirrors the reader); this file parses it, and writes it for the board's own save (mrs_store_write).
 * Port-independent: a pure function over bytes, no I/O, no heap, no globals. Every multi-byte value is
 * little-endian and read byte by byte (no unaligned access, the buffer is never cast to a struct).
 *
 *   offset  size
 *   0       4          magic "MRS1"
 *   4       2          format version (MRS_STORE_VERSION)
 *   6       2          n_params (must equal MRS_PARAM_COUNT)
 *   8       4          table CRC (mrs_store_table_crc): an image written for another parameter list is refused
 *   12      4 n        the values as float32 in MRS_PARAM_META order (integer parameters as float32)
 *   ..      4          params_crc as stored (mrs_params_crc at save time)
 *   ..      2 + 2      n_v, n_m (each 2..MRS_LUT_MAX_V / MRS_LUT_MAX_M)
 *   ..      4 * 4      v0_min_m_s, v0_step_m_s, mass_min_kg, mass_step_kg (float32)
 *   ..      4 n_v n_m  currents (float32, row-major as mrs_lut_t.current_A)
 *   ..      4          lut crc as stored (mrs_lut_t.crc)
 *   ..      4          image CRC: mrs_crc32 over every byte before it
 *
 * The image may be longer than its content (the rest of an erased sector is 0xFF). */
#ifndef MRS_STORE_H
#define MRS_STORE_H

#include <stdint.h>

#include "mrs_lut.h"
#include "mrs_params.h"

#define MRS_STORE_SECTOR_ADDR 0x080E0000u /* STM32F405 flash sector 11 */
#define MRS_STORE_SECTOR_SIZE 0x00020000u /* 128 KB */
#define MRS_STORE_VERSION 1u
#define MRS_STORE_HEADER_SIZE 12u /* magic, version, n_params, table CRC */

/* The order is the ABI of the ctypes binding (host/mrseat/control/cimpl.py) and of the Python mirror
 * (host/mrseat/link/store.py, STATUS_NAMES): append only. */
typedef enum {
    MRS_STORE_OK = 0,
    MRS_STORE_EMPTY = 1,           /* the first 4 bytes are 0xFF: an erased sector */
    MRS_STORE_BAD_MAGIC = 2,       /* not "MRS1" */
    MRS_STORE_BAD_VERSION = 3,     /* a format version other than MRS_STORE_VERSION */
    MRS_STORE_BAD_SIZE = 4,        /* n_params != MRS_PARAM_COUNT, n_v or n_m out of 2..MAX, or the image is
                                    * shorter than its content */
    MRS_STORE_BAD_TABLE = 5,       /* the table CRC is not that of this firmware's parameter table */
    MRS_STORE_BAD_CRC = 6,         /* the image CRC does not match */
    MRS_STORE_BAD_VALUE = 7,       /* a non-finite float32 (parameter or table), or an integer parameter whose
                                    * value is not an integer or does not fit its C type */
    MRS_STORE_BAD_ARG = 8,         /* a NULL pointer argument */
    MRS_STORE_BAD_RANGE = 9,       /* a parameter outside [min, max] of MRS_PARAM_META (mrs_params_check) */
    MRS_STORE_BAD_PARAMS_CRC = 10, /* the stored params_crc is not mrs_params_crc of the stored values */
    MRS_STORE_BAD_LUT = 11         /* the table fails mrs_lut_valid (its crc, axes or a current out of 0..6 A) */
} mrs_store_status_t;

/* Parse a store image of size bytes, and refuse it whole unless everything in it is what mrs_init accepts.
 *
 * The checks, in this order: NULL arguments (BAD_ARG); at least 4 bytes (BAD_SIZE); erased (EMPTY); magic;
 * version; n_params; n_v and n_m; the size of the content; the image CRC (BAD_CRC); the table CRC (BAD_TABLE);
 * the values (BAD_VALUE); then what mrs_init would check: every parameter in [min, max] (mrs_params_check:
 * BAD_RANGE), the stored params_crc against mrs_params_crc of the values (BAD_PARAMS_CRC), the table
 * (mrs_lut_valid: BAD_LUT). So a corrupted image reports BAD_CRC, and only an intact one written for another
 * parameter table, or by a writer that does not check ranges, reports what else is wrong.
 *
 * MRS_STORE_OK: *params = mrs_params_defaults, then every parameter set from the image through
 * MRS_PARAM_META's offset and type; *params_crc = the stored params_crc (= mrs_params_crc(*params)); *lut =
 * the stored table (entries past n_v * n_m are 0) with its stored crc. mrs_init on these does not fault.
 * Any other status (EMPTY included): nothing of the image is used (never a partial set): *params =
 * mrs_params_defaults, *params_crc = mrs_params_crc(defaults), *lut = MRS_LUT, so mrs_init runs on the
 * compiled-in defaults and generated table without a PARAM or LUT fault. A port flags a refusal (every status
 * but OK and EMPTY, which is a fresh board) with mrs_flag_faults(MRS_FAULT_STORE) after mrs_init.
 * With BAD_ARG the outputs that are not NULL are written so. */
mrs_store_status_t mrs_store_load(const uint8_t *image, uint32_t size, mrs_params_t *params, uint32_t *params_crc,
                                  mrs_lut_t *lut);

/* mrs_store_load, and which parameter was refused: *bad_param (when not NULL) = 1 + the MRS_PARAM_META index of
 * the parameter for BAD_VALUE (a parameter's value) and BAD_RANGE, else 0. */
mrs_store_status_t mrs_store_load_why(const uint8_t *image, uint32_t size, mrs_params_t *params, uint32_t *params_crc,
                                      mrs_lut_t *lut, uint16_t *bad_param);

/* A refusal in words for a report (STATUSTEXT, stderr): the status name, and for a bad_param from
 * mrs_store_load_why the parameter's name ("BAD_RANGE FF_G1"). Written into buf (size bytes, always
 * terminated when size > 0, cut when too short); returns the length written. */
uint32_t mrs_store_reason(char *buf, uint32_t size, mrs_store_status_t status, uint16_t bad_param);

/* Write the store image of a parameter set and a lookup table into image (the content only: mrs_store_size
 * bytes; the rest of a sector is not touched), as host/mrseat/link/store.py's store_image writes it:
 * params_crc = mrs_params_crc(params), the lut's crc as it is. Ranges are not checked (so a test can write
 * what mrs_store_load then refuses as BAD_RANGE or BAD_LUT); what its format cannot hold is not written: a NULL
 * argument, n_v or n_m out of 2..MAX, size smaller than the content, a non-finite parameter or table value.
 * Returns the bytes written, or 0 (image untouched but for a partial write when a value is not finite). */
uint32_t mrs_store_write(const mrs_params_t *params, const mrs_lut_t *lut, uint8_t *image, uint32_t size);

/* The size in bytes of the content of an image with an n_v x n_m table and MRS_PARAM_COUNT parameters
 * (44 + 4 MRS_PARAM_COUNT + 4 n_v n_m); 0 when n_v or n_m is out of 2..MRS_LUT_MAX_V / MRS_LUT_MAX_M. */
uint32_t mrs_store_size(uint16_t n_v, uint16_t n_m);

/* mrs_crc32 over the names of MRS_PARAM_META in order, each name's bytes followed by a 0 byte. */
uint32_t mrs_store_table_crc(void);

/* "OK", "EMPTY", "BAD_MAGIC", "BAD_VERSION", "BAD_SIZE", "BAD_TABLE", "BAD_CRC", "BAD_VALUE", "BAD_ARG",
 * "BAD_RANGE", "BAD_PARAMS_CRC", "BAD_LUT"; "UNKNOWN" for any other value. */
const char *mrs_store_status_name(mrs_store_status_t status);

#endif
