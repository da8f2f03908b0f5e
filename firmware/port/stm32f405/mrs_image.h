/* The image header: what the host checks before it flashes an image (host/mrseat/link/image.py, `mrseat fw check`,
 * `mrseat flash`). One const struct in its own section, .mrs_image_header, placed by stm32f405.ld right after the
 * vector table, at MRS_IMAGE_HEADER_OFFSET from the start of flash. Layout (little-endian, 20 bytes):
 *
 *     offset  size
 *     0       4     magic "MRSI"
 *     4       2     header version (MRS_IMAGE_HEADER_VERSION)
 *     6       2     board id (MRS_IMAGE_BOARD_ID: 0x0405, STM32F405)
 *     8       4     image size in bytes: the length of mrseat.bin            } 0 as compiled; written after linking
 *     12      4     CRC-32 of mrseat.bin with this field read as zero         } by firmware/tools/seal_image.py
 *     16      4     flash address of the GNU build-id note (.note.gnu.build-id, 20-byte SHA-1 descriptor)
 *
 * The CRC is zlib.crc32 (IEEE 802.3, reflected, init and xorout 0xFFFFFFFF), the CRC of mrs_crc32 and of the store.
 * The compiler sees the size and CRC as the zeros they are compiled with: code that wants the sealed values must read
 * them through a volatile pointer. */
#ifndef MRS_IMAGE_H
#define MRS_IMAGE_H

#include <stdint.h>

#define MRS_IMAGE_MAGIC "MRSI"
#define MRS_IMAGE_HEADER_VERSION 1u
#define MRS_IMAGE_BOARD_STM32F405 0x0405u
#define MRS_IMAGE_BOARD_ID MRS_IMAGE_BOARD_STM32F405
/* 16 Cortex-M exceptions + 82 STM32F405 interrupts, 4 bytes each (stm32f405.ld asserts the placement). */
#define MRS_IMAGE_HEADER_OFFSET 0x188u

typedef struct {
    uint8_t magic[4];
    uint16_t header_version;
    uint16_t board_id;
    uint32_t image_size;
    uint32_t image_crc;
    const uint8_t *build_id_note;
} mrs_image_header_t;

extern const mrs_image_header_t mrs_image_header;

#endif
