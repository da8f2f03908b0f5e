/* bxCAN1 driver (RM0090 32): 1 Mbit/s classic CAN, standard ids, every frame accepted into FIFO 0 and drained by
 * the RX0 interrupt into a ring; frames sent through the first free transmit mailbox. The same mrs_frame_t and
 * node as SLCAN. QEMU has no CAN model (its CAN1 block reads 0), so there the initialisation's bounded wait
 * for the controller times out and the image runs on SLCAN alone. */
#ifndef MRS_BXCAN_H
#define MRS_BXCAN_H

#include <stdint.h>

#include "mrs_node.h"
#include "mrs_periph.h"

#define MRS_BXCAN_RX_RING 16u /* a power of two */
#define MRS_BXCAN_WAIT_SPINS 100000u

typedef enum {
    MRS_BXCAN_OK = 0,
    MRS_BXCAN_BAD_TIMING,    /* no prescaler gives the bit rate from this clock with 8..25 time quanta */
    MRS_BXCAN_NO_INIT_ACK,   /* the controller did not enter initialisation mode (absent: QEMU) */
    MRS_BXCAN_NO_NORMAL_ACK, /* it did not leave it (no bus: a transceiver not powered, or bus off) */
    MRS_BXCAN_BAD_ARGUMENT
} mrs_bxcan_status_t;

typedef struct {
    mrs_bxcan_regs_t *regs;
    mrs_frame_t rx[MRS_BXCAN_RX_RING];
    volatile uint32_t rx_head; /* written by the interrupt */
    uint32_t rx_tail;
    volatile uint32_t rx_dropped;  /* ring full, or a frame the node cannot take (extended id, remote) */
    volatile uint32_t rx_overruns; /* FIFO 0 overrun flags seen */
    uint32_t tx_busy;              /* frames not sent: every mailbox pending */
    uint8_t up;                    /* 1 once initialised and on the bus */
} mrs_bxcan_t;

/* The BTR value of `bitrate_bps` from the APB1 clock: the most time quanta (25..8) that divide evenly, the
 * sample point near 87.5 %, SJW 1. 0 when none fits. */
uint32_t mrs_bxcan_timing(uint32_t apb1_hz, uint32_t bitrate_bps);
/* Initialisation mode, timing, filter bank 0 accepting everything into FIFO 0, normal mode, FIFO 0 interrupt.
 * Each wait for the controller is bounded by `wait_spins` register reads. */
mrs_bxcan_status_t mrs_bxcan_init(mrs_bxcan_t *c, mrs_bxcan_regs_t *regs, uint32_t apb1_hz, uint32_t bitrate_bps,
                                  uint32_t wait_spins);
/* Queue a frame (standard id, len <= 8) in a free mailbox: 1, or 0 when none is free or the frame is bad. */
int mrs_bxcan_send(mrs_bxcan_t *c, const mrs_frame_t *f);
/* The RX0 interrupt: every pending FIFO 0 frame into the ring. */
void mrs_bxcan_isr_rx0(mrs_bxcan_t *c);
/* The oldest received frame: 1, or 0 when the ring is empty. */
int mrs_bxcan_read(mrs_bxcan_t *c, mrs_frame_t *f);

#endif
