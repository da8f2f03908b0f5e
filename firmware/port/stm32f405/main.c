/* The board's main loop: CAN as SLCAN on USART1, the node (port/common/mrs_node.c) stepping once per SYNC in
 * lockstep, the parameter set and lookup table from the store sector (port/common/mrs_store.c), a watchdog
 * and a fault LED. MAVLink on USART2 (port/common/mrs_mavlink.c): parameters, telemetry, and saving the store
 * sector (mrs_flash.c; where the flash cannot be programmed, as under QEMU, the saved image is kept in RAM and
 * stands in for the sector until reset). Nothing allocates; everything is static. */
#include <stddef.h>
#include <stdint.h>

#include "mrs_board.h"
#include "mrs_flash.h"
#include "mrs_mavlink.h"
#include "mrs_node.h"
#include "mrs_profile.h"
#include "mrs_slcan.h"
#include "mrs_store.h"
#include "mrs_usart.h"
#include "stm32f405.h"

#define MRS_BAUD 115200u /* the SLCAN and MAVLink links (QEMU ignores it) */
#define MRS_SLCAN_OUT 32u
#define MRS_MAV_OUT 256u /* MAVLink bytes per poll at most (>= MRS_MAV_FRAME_MAX) */
/* The RAM copy of a saved store image: room for 64 parameters and the largest lookup table. */
#define MRS_STORE_RAM_BYTES (44u + 4u * 64u + 4u * (uint32_t)MRS_LUT_MAX_V * (uint32_t)MRS_LUT_MAX_M)

/* The store sector (flash sector 11, stm32f405.ld): written by `mrseat` (QEMU: -device loader). */
extern const uint8_t _mrs_store_start[];
extern const uint8_t _mrs_store_end[];
/* The GNU build-id note (stm32f405.ld): 16-byte header, then the 20-byte SHA-1. */
extern const uint8_t _mrs_build_id[];
#define MRS_BUILD_ID_NOTE_SIZE 36u

static mrs_usart_t can_link;
static mrs_usart_t mav_link;
static mrs_slcan_t slcan;
static mrs_node_t node;
static mrs_params_t params;
static mrs_lut_t lut;
static mrs_clocks_t clocks;
static mrs_mav_t mav;
static uint8_t mav_out[MRS_MAV_OUT];
static uint32_t store_ram[(MRS_STORE_RAM_BYTES + 3u) / 4u]; /* words: the flash is programmed by words */
static uint32_t store_ram_length;                           /* 0: no RAM copy, the sector is the store */
static mrs_lut_t lut_loaded;                                 /* scratch of a reload (too big for the stack) */
/* What a debugger (or QEMU's gdb stub) can read: how the board came up. */
volatile uint32_t mrs_store_status;
volatile uint32_t mrs_loop_count;
volatile uint32_t mrs_store_saved;  /* last save: 0 none, 1 to flash, 2 kept in RAM, 3 failed */
volatile uint32_t mrs_flash_status; /* mrs_flash_status_t of the last save */

void USART1_IRQHandler(void);
void USART2_IRQHandler(void);

void USART1_IRQHandler(void)
{
    mrs_usart_isr(&can_link);
}

void USART2_IRQHandler(void)
{
    mrs_usart_isr(&mav_link);
}

static void send_frames(const mrs_frame_t *frames, uint32_t count)
{
    char line[MRS_SLCAN_OUT];
    uint32_t i;
    for (i = 0u; i < count; i++) {
        const uint32_t length = mrs_slcan_encode(&frames[i], line, (uint32_t)sizeof line);
        (void)mrs_usart_write(&can_link, (const uint8_t *)line, length);
    }
}

static void service_can(void)
{
    uint8_t byte;
    while (mrs_usart_read(&can_link, &byte)) {
        mrs_frame_t frame;
        char reply[MRS_SLCAN_OUT];
        uint32_t reply_length = 0u;
        const int what = mrs_slcan_feed(&slcan, byte, &frame, reply, (uint32_t)sizeof reply, &reply_length);
        if (what == MRS_SLCAN_REPLY) {
            (void)mrs_usart_write(&can_link, (const uint8_t *)reply, reply_length);
        } else if (what == MRS_SLCAN_FRAME && mrs_node_receive(&node, &frame)) {
            mrs_frame_t out[MRS_NODE_MAX_OUT];
            const uint32_t before = MRS_SYST_CVR;
            const uint32_t count = mrs_node_step(&node, out, MRS_NODE_MAX_OUT);
            mrs_profile_record(before, MRS_SYST_CVR, MRS_SYST_RVR + 1u);
            send_frames(out, count);
            mrs_mav_note_frames(&mav, out, count);
        }
    }
}

/* MAV_CMD_PREFLIGHT_STORAGE write: the live set and the table as a store image, programmed into the sector;
 * kept in RAM when that fails. */
static void save_store(void)
{
    uint8_t *bytes = (uint8_t *)store_ram;
    const uint32_t length = mrs_store_write(&params, &lut, bytes, (uint32_t)sizeof store_ram);
    mrs_mav_stored_t how = MRS_MAV_STORE_FAILED;
    if (length != 0u) {
        const uint32_t words = (length + 3u) / 4u;
        uint32_t i;
        for (i = length; i < 4u * words; i++) {
            bytes[i] = 0xFFu; /* as erased flash */
        }
        mrs_flash_status = (uint32_t)mrs_flash_write_store(store_ram, words);
        if (mrs_flash_status == (uint32_t)MRS_FLASH_OK) {
            how = MRS_MAV_STORED_FLASH;
            store_ram_length = 0u;
        } else {
            how = MRS_MAV_STORED_RAM;
            store_ram_length = length;
        }
    }
    mrs_store_saved = (uint32_t)how + 1u;
    mrs_mav_store_done(&mav, how);
}

/* MAV_CMD_PREFLIGHT_STORAGE read: the store (its RAM copy when there is one) back into the live set and table. */
static void load_store(void)
{
    const int from_ram = store_ram_length != 0u;
    const uint8_t *image = from_ram ? (const uint8_t *)store_ram : _mrs_store_start;
    const uint32_t size =
        from_ram ? store_ram_length : (uint32_t)((uintptr_t)_mrs_store_end - (uintptr_t)_mrs_store_start);
    mrs_params_t loaded;
    uint32_t crc = 0u;
    const mrs_store_status_t status = mrs_store_load(image, size, &loaded, &crc, &lut_loaded);
    if (status != MRS_STORE_OK) {
        mrs_mav_load_done(&mav, 0, mrs_store_status_name(status));
        return;
    }
    params = loaded;
    lut = lut_loaded;
    mrs_node_init(&node, &params, crc, &lut);
    mav.params_changed = 0u;
    mrs_mav_load_done(&mav, 1, NULL);
}

/* Poll, then feed: the endpoint judges what it receives by the mode of its last poll, which is then the node's
 * mode after this loop's steps; the replies go out at the next poll (the next loop, at most 1 ms later). */
static void service_mav(void)
{
    uint8_t byte;
    uint32_t room = mrs_usart_tx_free(&mav_link);
    uint32_t length;
    if (room > (uint32_t)sizeof mav_out) {
        room = (uint32_t)sizeof mav_out;
    }
    length = mrs_mav_poll(&mav, mrs_board_ms(), &node, mav_out, room);
    if (length > 0u) {
        (void)mrs_usart_write(&mav_link, mav_out, length);
    }
    /* a storage request is served before anything after it is read: a PARAM_SET behind a reload applies to the
     * reloaded set, one before a save is saved */
    while (mav.save_requested == 0u && mav.load_requested == 0u && mrs_usart_read(&mav_link, &byte)) {
        mrs_mav_feed(&mav, byte);
    }
    /* what changes the controller waits for the end of a stroke */
    if (node.core.mode != (uint8_t)MRS_MODE_STROKING) {
        if (mav.save_requested != 0u) {
            save_store();
        }
        if (mav.load_requested != 0u) {
            load_store();
        }
        if (mav.params_changed != 0u) {
            mav.params_changed = 0u;
            mrs_node_init(&node, &params, mrs_params_crc(&params), &lut);
        }
    }
}

int main(void)
{
    const uint8_t *build_id = NULL;
    uint32_t build_id_length;
    uint32_t crc = 0u;
    const uint32_t store_size = (uint32_t)((uintptr_t)_mrs_store_end - (uintptr_t)_mrs_store_start);
    mrs_board_clocks(&clocks);
    mrs_profile_init();
    mrs_board_pins();
    mrs_store_status = (uint32_t)mrs_store_load(_mrs_store_start, store_size, &params, &crc, &lut);
    mrs_node_init(&node, &params, crc, &lut);
    mrs_slcan_init(&slcan);
    build_id_length = mrs_mav_build_id_note(_mrs_build_id, MRS_BUILD_ID_NOTE_SIZE, &build_id);
    mrs_mav_init(&mav, &params, build_id, build_id_length);
    mrs_usart_init(&can_link, MRS_USART1_BASE, MRS_USART1_IRQN, clocks.apb2_hz, MRS_BAUD);
    mrs_usart_init(&mav_link, MRS_USART2_BASE, MRS_USART2_IRQN, clocks.apb1_hz, MRS_BAUD);
    mrs_board_systick(clocks.sysclk_hz);
    mrs_board_watchdog_start();
    mrs_irq_enable();
    for (;;) {
        mrs_board_watchdog_kick();
        service_can();
        mrs_usart_poll_tx(&can_link);
        service_mav();
        mrs_usart_poll_tx(&mav_link);
        mrs_board_fault_led(node.core.faults != 0u);
        mrs_loop_count = mrs_loop_count + 1u;
        /* sleep only with nothing queued: an emulator without a TXE interrupt drains tx from this loop */
        mrs_irq_disable();
        if (can_link.rx_head == can_link.rx_tail && can_link.tx_head == can_link.tx_tail &&
            mav_link.rx_head == mav_link.rx_tail && mav_link.tx_head == mav_link.tx_tail) {
            mrs_wait_for_interrupt();
        }
        mrs_irq_enable();
    }
}
