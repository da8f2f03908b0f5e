/* The board's main loop: CAN as SLCAN on USART1, the node (port/common/mrs_node.c) stepping once per SYNC in
 * lockstep, the parameter set and lookup table from the store sector (port/common/mrs_store.c), a watchdog
 * and a fault LED. USART2 is set up for MAVLink (not spoken yet). Nothing allocates; everything is static. */
#include <stdint.h>

#include "mrs_board.h"
#include "mrs_node.h"
#include "mrs_slcan.h"
#include "mrs_store.h"
#include "mrs_usart.h"
#include "stm32f405.h"

#define MRS_BAUD 115200u /* the SLCAN and MAVLink links (QEMU ignores it) */
#define MRS_SLCAN_OUT 32u

/* The store sector (flash sector 11, stm32f405.ld): written by `mrseat` (QEMU: -device loader). */
extern const uint8_t _mrs_store_start[];
extern const uint8_t _mrs_store_end[];

static mrs_usart_t can_link;
static mrs_usart_t mav_link;
static mrs_slcan_t slcan;
static mrs_node_t node;
static mrs_params_t params;
static mrs_lut_t lut;
static mrs_clocks_t clocks;
/* What a debugger (or QEMU's gdb stub) can read: how the board came up. */
volatile uint32_t mrs_store_status;
volatile uint32_t mrs_loop_count;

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
            send_frames(out, mrs_node_step(&node, out, MRS_NODE_MAX_OUT));
        }
    }
}

int main(void)
{
    uint32_t crc = 0u;
    const uint32_t store_size = (uint32_t)((uintptr_t)_mrs_store_end - (uintptr_t)_mrs_store_start);
    mrs_board_clocks(&clocks);
    mrs_board_pins();
    mrs_store_status = (uint32_t)mrs_store_load(_mrs_store_start, store_size, &params, &crc, &lut);
    mrs_node_init(&node, &params, crc, &lut);
    mrs_slcan_init(&slcan);
    mrs_usart_init(&can_link, MRS_USART1_BASE, MRS_USART1_IRQN, clocks.apb2_hz, MRS_BAUD);
    mrs_usart_init(&mav_link, MRS_USART2_BASE, MRS_USART2_IRQN, clocks.apb1_hz, MRS_BAUD);
    mrs_board_systick(clocks.sysclk_hz);
    mrs_board_watchdog_start();
    mrs_irq_enable();
    for (;;) {
        mrs_board_watchdog_kick();
        service_can();
        mrs_usart_poll_tx(&can_link);
        mrs_usart_poll_tx(&mav_link);
        mrs_board_fault_led(node.core.faults != 0u);
        mrs_loop_count = mrs_loop_count + 1u;
        /* sleep only with nothing queued: an emulator without a TXE interrupt drains tx from this loop */
        mrs_irq_disable();
        if (can_link.rx_head == can_link.rx_tail && can_link.tx_head == can_link.tx_tail &&
            mav_link.tx_head == mav_link.tx_tail) {
            mrs_wait_for_interrupt();
        }
        mrs_irq_enable();
    }
}
