/* Interrupt-driven USART with ring buffers: the receive interrupt fills rx; tx is drained by the transmit
 * interrupt (TXEIE) and, where an emulator raises no TXE interrupt (QEMU 7.2), by mrs_usart_poll_tx from
 * the main loop. One producer and one consumer per ring; indices wrap at the power-of-two size. */
#ifndef MRS_USART_H
#define MRS_USART_H

#include <stdint.h>

#define MRS_USART_RX_SIZE 512u
#define MRS_USART_TX_SIZE 1024u

typedef struct {
    uint32_t base;
    uint32_t irqn;
    volatile uint32_t rx_head;      /* written by the interrupt */
    volatile uint32_t rx_tail;      /* written by the main loop */
    volatile uint32_t tx_head;      /* written by the main loop */
    volatile uint32_t tx_tail;      /* written by whoever drains */
    volatile uint32_t rx_overflows; /* bytes lost: ring full or hardware overrun */
    volatile uint32_t tx_overflows; /* bytes refused: ring full */
    uint8_t rx[MRS_USART_RX_SIZE];
    uint8_t tx[MRS_USART_TX_SIZE];
} mrs_usart_t;

void mrs_usart_init(mrs_usart_t *u, uint32_t base, uint32_t irqn, uint32_t pclk_hz, uint32_t baud);
/* From the USARTx_IRQHandler: take the received byte, send the next queued one. */
void mrs_usart_isr(mrs_usart_t *u);
/* Next received byte into *byte: 1, or 0 when none. */
int mrs_usart_read(mrs_usart_t *u, uint8_t *byte);
/* Queue bytes; returns how many were queued (the rest counted in tx_overflows). */
uint32_t mrs_usart_write(mrs_usart_t *u, const uint8_t *data, uint32_t length);
/* Bytes mrs_usart_write would queue now without refusing any (the ring keeps one slot empty). */
uint32_t mrs_usart_tx_free(const mrs_usart_t *u);
/* Move queued bytes to the data register while it is empty. */
void mrs_usart_poll_tx(mrs_usart_t *u);

#endif
