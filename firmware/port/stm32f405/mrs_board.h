/* Board bring-up of the STM32F405: clocks, pins, SysTick, watchdog, fault LED. */
#ifndef MRS_BOARD_H
#define MRS_BOARD_H

#include <stdint.h>

typedef struct {
    uint32_t sysclk_hz;
    uint32_t apb1_hz;       /* USART2 */
    uint32_t apb2_hz;       /* USART1, ADC1 */
    uint32_t apb1_timer_hz; /* TIM2, TIM3: twice APB1 when APB1 is divided (RM0090 6.2) */
    uint8_t pll_locked;     /* 0: the HSE or the PLL did not come up: running on the HSI */
    uint8_t emulated;       /* 1: no clock controller answered (QEMU): the emulator's fixed 168 MHz */
} mrs_clocks_t;

/* 168 MHz from the 8 MHz HSE through the PLL when it locks within a bounded wait, else the 16 MHz HSI;
 * under an emulator without an RCC model, its fixed 168 MHz. */
void mrs_board_clocks(mrs_clocks_t *clocks);
/* USART1 on PA9/PA10 (SLCAN), USART2 on PA2/PA3 (MAVLink), TIM3 CH1/CH2 on PA6/PA7 (H-bridge IN1/IN2),
 * ADC1 channel 0 on PA0 (coil current sense), CAN1 on PB8/PB9, fault LED on PC13; the clocks of all of them. */
void mrs_board_pins(void);
/* SysTick every 1 ms (mrs_board_ms counts them). */
void mrs_board_systick(uint32_t sysclk_hz);
uint32_t mrs_board_ms(void);
/* Independent watchdog: about 250 ms from the 32 kHz LSI; kick it from the main loop. */
void mrs_board_watchdog_start(void);
void mrs_board_watchdog_kick(void);
void mrs_board_fault_led(int on);
/* The reset cause: RCC_CSR as it reads at boot, then its flags cleared (RMVF) so the next boot sees only its own.
 * QEMU 7.2's netduinoplus2 has no RCC model (the block reads 0): every boot there reads 0, a "power-on". */
uint32_t mrs_board_reset_flags(void);
/* What a reset cause means to the controller: MRS_BOARD_RESET_WATCHDOG for IWDGRSTF or WWDGRSTF,
 * MRS_BOARD_RESET_BROWNOUT for BORRSTF without PORRSTF (a power-on sets both), else 0 (power-on, pin, software
 * reset, or no flags at all). Pure: csr is the value mrs_board_reset_flags returned. */
#define MRS_BOARD_RESET_WATCHDOG 1u
#define MRS_BOARD_RESET_BROWNOUT 2u
uint32_t mrs_board_reset_cause(uint32_t csr);
/* SysTick free-running over its 24 bits at the core clock, no interrupt: started first thing in Reset_Handler so
 * main can time its own boot (mrs_board_boot_counts) until mrs_board_systick takes SysTick over. */
void mrs_board_boot_timer_start(void);
/* SysTick counts since mrs_board_boot_timer_start (valid below 2^24 counts: 99.9 ms at 168 MHz; 0xFFFFFFFF once
 * it has wrapped). */
uint32_t mrs_board_boot_counts(void);
/* Enable an interrupt line of the NVIC at a priority (0 highest .. 15). */
void mrs_board_irq(uint32_t irqn, uint32_t priority);

#endif
