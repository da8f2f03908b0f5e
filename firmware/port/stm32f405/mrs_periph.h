/* Register blocks of the STM32F405 peripherals that the drivers program through a pointer (RM0090): the
 * general-purpose timers (TIM2: the control tick, TIM3: the H-bridge PWM), ADC1 (coil current) and bxCAN1.
 * Plain C, no intrinsics: the host tests build these drivers against register blocks in RAM. */
#ifndef MRS_PERIPH_H
#define MRS_PERIPH_H

#include <stdint.h>

/* TIM2..TIM5 (RM0090 18.4) */
typedef struct {
    volatile uint32_t CR1, CR2, SMCR, DIER, SR, EGR, CCMR1, CCMR2, CCER, CNT, PSC, ARR, RCR;
    volatile uint32_t CCR1, CCR2, CCR3, CCR4, BDTR, DCR, DMAR;
} mrs_tim_regs_t;

#define MRS_TIM_CR1_CEN (1u << 0)
#define MRS_TIM_CR1_ARPE (1u << 7)
#define MRS_TIM_DIER_UIE (1u << 0)
#define MRS_TIM_SR_UIF (1u << 0)
#define MRS_TIM_EGR_UG (1u << 0)
#define MRS_TIM_CCMR_PWM1_PRELOAD 0x68u /* OCxM = 110 (PWM mode 1), OCxPE: one channel's byte of CCMRx */
#define MRS_TIM_CCER_CC1E (1u << 0)
#define MRS_TIM_CCER_CC2E (1u << 4)

/* ADC1..3 (RM0090 13.13) */
typedef struct {
    volatile uint32_t SR, CR1, CR2, SMPR1, SMPR2, JOFR1, JOFR2, JOFR3, JOFR4, HTR, LTR, SQR1, SQR2, SQR3, JSQR;
    volatile uint32_t JDR1, JDR2, JDR3, JDR4, DR;
} mrs_adc_regs_t;

#define MRS_ADC_SR_EOC (1u << 1)
#define MRS_ADC_CR2_ADON (1u << 0)
#define MRS_ADC_CR2_SWSTART (1u << 30)

/* bxCAN (RM0090 32.9) */
typedef struct {
    volatile uint32_t IR, DTR, DLR, DHR; /* TIxR, TDTxR, TDLxR, TDHxR (or RIxR, RDTxR, ... of a FIFO) */
} mrs_bxcan_mailbox_t;

typedef struct {
    volatile uint32_t FR1, FR2;
} mrs_bxcan_filter_t;

typedef struct {
    volatile uint32_t MCR, MSR, TSR, RF0R, RF1R, IER, ESR, BTR; /* 0x000 */
    uint32_t reserved0[88];                                     /* 0x020 */
    mrs_bxcan_mailbox_t tx[3];                                  /* 0x180 */
    mrs_bxcan_mailbox_t rx[2];                                  /* 0x1B0: FIFO 0 and 1 output mailboxes */
    uint32_t reserved1[12];                                     /* 0x1D0 */
    volatile uint32_t FMR, FM1R;                                /* 0x200 */
    uint32_t reserved2;
    volatile uint32_t FS1R; /* 0x20C */
    uint32_t reserved3;
    volatile uint32_t FFA1R; /* 0x214 */
    uint32_t reserved4;
    volatile uint32_t FA1R;        /* 0x21C */
    uint32_t reserved5[8];         /* 0x220 */
    mrs_bxcan_filter_t filter[28]; /* 0x240 */
} mrs_bxcan_regs_t;

#define MRS_CAN_MCR_INRQ (1u << 0)
#define MRS_CAN_MCR_SLEEP (1u << 1)
#define MRS_CAN_MCR_TXFP (1u << 2)
#define MRS_CAN_MCR_ABOM (1u << 6)
#define MRS_CAN_MSR_INAK (1u << 0)
#define MRS_CAN_TSR_TME0 (1u << 26)
#define MRS_CAN_TIR_TXRQ (1u << 0)
#define MRS_CAN_TIR_RTR (1u << 1)
#define MRS_CAN_TIR_IDE (1u << 2)
#define MRS_CAN_RF0R_FMP_MASK 0x3u
#define MRS_CAN_RF0R_FOVR (1u << 4)
#define MRS_CAN_RF0R_RFOM (1u << 5)
#define MRS_CAN_IER_FMPIE0 (1u << 1)
#define MRS_CAN_FMR_FINIT (1u << 0)

#endif
