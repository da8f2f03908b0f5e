#include "mrs_bxcan.h"

#include <stddef.h>
#include <string.h>

#define STD_ID_MAX 0x7FFu
#define TIR_STID_SHIFT 21u
#define MIN_QUANTA 8u
#define MAX_QUANTA 25u

uint32_t mrs_bxcan_timing(uint32_t apb1_hz, uint32_t bitrate_bps)
{
    uint32_t quanta;
    if (bitrate_bps == 0u) {
        return 0u;
    }
    for (quanta = MAX_QUANTA; quanta >= MIN_QUANTA; quanta--) {
        const uint32_t per_bit = bitrate_bps * quanta;
        if (per_bit / quanta != bitrate_bps || apb1_hz % per_bit != 0u) {
            continue;
        }
        {
            const uint32_t prescaler = apb1_hz / per_bit;
            const uint32_t bs2 = (quanta + 4u) / 8u; /* sample point ~87.5 % */
            const uint32_t bs1 = quanta - 1u - bs2;
            if (prescaler < 1u || prescaler > 1024u || bs1 < 1u || bs1 > 16u || bs2 < 1u || bs2 > 8u) {
                continue;
            }
            return ((bs2 - 1u) << 20) | ((bs1 - 1u) << 16) | (prescaler - 1u); /* SJW = 1 */
        }
    }
    return 0u;
}

static int wait_msr(const mrs_bxcan_regs_t *regs, uint32_t mask, uint32_t value, uint32_t spins)
{
    uint32_t i;
    for (i = 0u; i < spins; i++) {
        if ((regs->MSR & mask) == value) {
            return 1;
        }
    }
    return 0;
}

mrs_bxcan_status_t mrs_bxcan_init(mrs_bxcan_t *c, mrs_bxcan_regs_t *regs, uint32_t apb1_hz, uint32_t bitrate_bps,
                                  uint32_t wait_spins)
{
    uint32_t btr;
    if (c == NULL || regs == NULL) {
        return MRS_BXCAN_BAD_ARGUMENT;
    }
    memset(c, 0, sizeof *c);
    c->regs = regs;
    btr = mrs_bxcan_timing(apb1_hz, bitrate_bps);
    if (btr == 0u) {
        return MRS_BXCAN_BAD_TIMING;
    }
    regs->MCR = (regs->MCR & ~MRS_CAN_MCR_SLEEP) | MRS_CAN_MCR_INRQ;
    if (!wait_msr(regs, MRS_CAN_MSR_INAK, MRS_CAN_MSR_INAK, wait_spins)) {
        return MRS_BXCAN_NO_INIT_ACK;
    }
    /* bus-off recovery by the hardware; mailboxes sent in request order (COMMAND after STATUS) */
    regs->MCR = MRS_CAN_MCR_INRQ | MRS_CAN_MCR_ABOM | MRS_CAN_MCR_TXFP;
    regs->BTR = btr;
    regs->FMR |= MRS_CAN_FMR_FINIT;
    regs->FA1R &= ~1u;
    regs->FM1R &= ~1u;  /* bank 0: mask mode */
    regs->FS1R |= 1u;   /* 32-bit */
    regs->FFA1R &= ~1u; /* to FIFO 0 */
    regs->filter[0].FR1 = 0u;
    regs->filter[0].FR2 = 0u; /* mask 0: every id (the node judges what is its) */
    regs->FA1R |= 1u;
    regs->FMR &= ~MRS_CAN_FMR_FINIT;
    regs->MCR &= ~MRS_CAN_MCR_INRQ;
    if (!wait_msr(regs, MRS_CAN_MSR_INAK, 0u, wait_spins)) {
        return MRS_BXCAN_NO_NORMAL_ACK;
    }
    regs->IER |= MRS_CAN_IER_FMPIE0;
    c->up = 1u;
    return MRS_BXCAN_OK;
}

static uint32_t data_word(const uint8_t *d)
{
    return (uint32_t)d[0] | ((uint32_t)d[1] << 8) | ((uint32_t)d[2] << 16) | ((uint32_t)d[3] << 24);
}

int mrs_bxcan_send(mrs_bxcan_t *c, const mrs_frame_t *f)
{
    uint32_t box;
    if (c == NULL || f == NULL || c->up == 0u || f->id > STD_ID_MAX || f->len > 8u) {
        return 0;
    }
    for (box = 0u; box < 3u; box++) {
        if ((c->regs->TSR & (MRS_CAN_TSR_TME0 << box)) != 0u) {
            mrs_bxcan_mailbox_t *m = &c->regs->tx[box];
            m->DTR = f->len;
            m->DLR = data_word(&f->data[0]);
            m->DHR = data_word(&f->data[4]);
            m->IR = (f->id << TIR_STID_SHIFT) | MRS_CAN_TIR_TXRQ; /* standard id, data frame, request */
            return 1;
        }
    }
    c->tx_busy++;
    return 0;
}

void mrs_bxcan_isr_rx0(mrs_bxcan_t *c)
{
    uint32_t guard;
    if (c == NULL || c->regs == NULL) {
        return;
    }
    if ((c->regs->RF0R & MRS_CAN_RF0R_FOVR) != 0u) {
        c->rx_overruns = c->rx_overruns + 1u;
        c->regs->RF0R = MRS_CAN_RF0R_FOVR; /* rc_w1 */
    }
    /* at most the FIFO's depth of three per interrupt: a controller that never empties cannot hang it */
    for (guard = 0u; guard < 3u && (c->regs->RF0R & MRS_CAN_RF0R_FMP_MASK) != 0u; guard++) {
        const mrs_bxcan_mailbox_t *m = &c->regs->rx[0];
        const uint32_t rir = m->IR;
        const uint32_t length = m->DTR & 0xFu;
        const uint32_t low = m->DLR;
        const uint32_t high = m->DHR;
        const uint32_t head = c->rx_head;
        c->regs->RF0R = MRS_CAN_RF0R_RFOM; /* release the mailbox */
        if ((rir & (MRS_CAN_TIR_IDE | MRS_CAN_TIR_RTR)) != 0u || length > 8u ||
            head - c->rx_tail >= MRS_BXCAN_RX_RING) {
            c->rx_dropped = c->rx_dropped + 1u;
            continue;
        }
        {
            mrs_frame_t *f = &c->rx[head & (MRS_BXCAN_RX_RING - 1u)];
            uint32_t i;
            f->id = rir >> TIR_STID_SHIFT;
            f->len = (uint8_t)length;
            for (i = 0u; i < 4u; i++) {
                f->data[i] = (uint8_t)(low >> (8u * i));
                f->data[4u + i] = (uint8_t)(high >> (8u * i));
            }
        }
        c->rx_head = head + 1u;
    }
}

int mrs_bxcan_read(mrs_bxcan_t *c, mrs_frame_t *f)
{
    if (c == NULL || f == NULL || c->rx_tail == c->rx_head) {
        return 0;
    }
    *f = c->rx[c->rx_tail & (MRS_BXCAN_RX_RING - 1u)];
    c->rx_tail++;
    return 1;
}
