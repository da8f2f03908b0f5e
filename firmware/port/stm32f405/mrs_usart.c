#include "mrs_usart.h"

#include <stddef.h>

#include "stm32f405.h"

#define RX_MASK (MRS_USART_RX_SIZE - 1u)
#define TX_MASK (MRS_USART_TX_SIZE - 1u)

void mrs_usart_init(mrs_usart_t *u, uint32_t base, uint32_t irqn, uint32_t pclk_hz, uint32_t baud)
{
    if (u == NULL || baud == 0u) {
        return;
    }
    u->base = base;
    u->irqn = irqn;
    u->rx_head = 0u;
    u->rx_tail = 0u;
    u->tx_head = 0u;
    u->tx_tail = 0u;
    u->rx_overflows = 0u;
    u->tx_overflows = 0u;
    MRS_USART_CR1(base) = 0u;
    MRS_USART_BRR(base) = (pclk_hz + baud / 2u) / baud; /* 16x oversampling: mantissa.fraction in one */
    MRS_USART_CR1(base) = MRS_USART_CR1_UE | MRS_USART_CR1_TE | MRS_USART_CR1_RE | MRS_USART_CR1_RXNEIE;
    MRS_NVIC_IPR_BYTE(irqn) = 0x40u;
    MRS_NVIC_ISER(irqn / 32u) = 1u << (irqn % 32u);
}

void mrs_usart_isr(mrs_usart_t *u)
{
    const uint32_t sr = MRS_USART_SR(u->base);
    if ((sr & (MRS_USART_SR_RXNE | MRS_USART_SR_ORE)) != 0u) {
        const uint8_t byte = (uint8_t)(MRS_USART_DR(u->base) & 0xFFu); /* reading DR clears RXNE and ORE */
        const uint32_t head = u->rx_head;
        if ((sr & MRS_USART_SR_ORE) != 0u) {
            u->rx_overflows = u->rx_overflows + 1u;
        }
        if (((head + 1u) & RX_MASK) == (u->rx_tail & RX_MASK)) {
            u->rx_overflows = u->rx_overflows + 1u;
        } else {
            u->rx[head & RX_MASK] = byte;
            u->rx_head = (head + 1u) & RX_MASK;
        }
    }
    if ((MRS_USART_CR1(u->base) & MRS_USART_CR1_TXEIE) != 0u && (sr & MRS_USART_SR_TXE) != 0u) {
        const uint32_t tail = u->tx_tail;
        if (tail == u->tx_head) {
            MRS_USART_CR1(u->base) &= ~MRS_USART_CR1_TXEIE; /* nothing left: stop the interrupt */
        } else {
            MRS_USART_DR(u->base) = u->tx[tail];
            u->tx_tail = (tail + 1u) & TX_MASK;
        }
    }
}

int mrs_usart_read(mrs_usart_t *u, uint8_t *byte)
{
    const uint32_t tail = u->rx_tail;
    if (byte == NULL || tail == u->rx_head) {
        return 0;
    }
    *byte = u->rx[tail];
    u->rx_tail = (tail + 1u) & RX_MASK;
    return 1;
}

uint32_t mrs_usart_write(mrs_usart_t *u, const uint8_t *data, uint32_t length)
{
    uint32_t i;
    if (data == NULL) {
        return 0u;
    }
    for (i = 0u; i < length; i++) {
        const uint32_t head = u->tx_head;
        if (((head + 1u) & TX_MASK) == u->tx_tail) {
            u->tx_overflows = u->tx_overflows + (length - i);
            break;
        }
        u->tx[head] = data[i];
        u->tx_head = (head + 1u) & TX_MASK;
    }
    mrs_irq_disable(); /* CR1 is also written by the interrupt */
    MRS_USART_CR1(u->base) |= MRS_USART_CR1_TXEIE;
    mrs_irq_enable();
    return i;
}

uint32_t mrs_usart_tx_free(const mrs_usart_t *u)
{
    /* the main loop owns head, the drainer moves tail on: the room only grows between this read and a write */
    const uint32_t head = u->tx_head;
    const uint32_t tail = u->tx_tail;
    return (tail - head - 1u) & TX_MASK;
}

void mrs_usart_poll_tx(mrs_usart_t *u)
{
    /* with the interrupt masked the two drainers never interleave */
    mrs_irq_disable();
    while (u->tx_tail != u->tx_head && (MRS_USART_SR(u->base) & MRS_USART_SR_TXE) != 0u) {
        MRS_USART_DR(u->base) = u->tx[u->tx_tail];
        u->tx_tail = (u->tx_tail + 1u) & TX_MASK;
    }
    if (u->tx_tail == u->tx_head) {
        MRS_USART_CR1(u->base) &= ~MRS_USART_CR1_TXEIE;
    }
    mrs_irq_enable();
}
