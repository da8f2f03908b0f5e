/* Frame integrity of the mrseat CAN set (declared in firmware/gen/mrs_can_crc_gen.h, which `mrseat codegen` writes
 * from config/can/mrseat.dbc with the frame layout and the CRC-8 SAE J1850 table MRS_CRC8_TABLE). */
#include "mrs_can_crc_gen.h"

/* A table lookup per byte instead of eight shifts: the step seals one or two frames, and the bitwise loop was a
 * large share of its cost on the Cortex-M4. */
uint8_t mrs_crc8(const uint8_t *data, size_t length)
{
    uint8_t crc = 0xFFu;
    size_t i;
    if (data == NULL) {
        return 0u;
    }
    for (i = 0u; i < length; i++) {
        crc = MRS_CRC8_TABLE[(uint8_t)(crc ^ data[i])];
    }
    return (uint8_t)(crc ^ 0xFFu);
}

void mrs_can_seal(uint8_t *frame)
{
    if (frame != NULL) {
        frame[MRS_CAN_CRC_BYTE] = mrs_crc8(frame, MRS_CAN_CRC_BYTE);
    }
}

int mrs_can_crc_ok(const uint8_t *frame)
{
    if (frame == NULL) {
        return 0;
    }
    return (frame[MRS_CAN_CRC_BYTE] == mrs_crc8(frame, MRS_CAN_CRC_BYTE)) ? 1 : 0;
}

uint8_t mrs_can_counter(const uint8_t *frame)
{
    if (frame == NULL) {
        return 0u;
    }
    return (uint8_t)((frame[MRS_CAN_COUNTER_BYTE] & MRS_CAN_COUNTER_MASK) >> MRS_CAN_COUNTER_SHIFT);
}
