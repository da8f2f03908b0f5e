/* The general-purpose timers: TIM2 as the control tick (its update interrupt at the control rate drives the
 * step when no bench sends SYNC) and TIM3 as the H-bridge PWM (sign-magnitude: channel 1 drives the coil
 * forward, channel 2 in reverse, the other held low; 20 kHz, above hearing and well above the coil's L/R
 * corner). Both are modelled by QEMU's stm32f2xx_timer, which counts at its own fixed 48 MHz. */
#ifndef MRS_TIMERS_H
#define MRS_TIMERS_H

#include <stdint.h>

#include "mrs_periph.h"

#define MRS_PWM_HZ 20000u

typedef struct {
    uint32_t ccr1; /* forward */
    uint32_t ccr2; /* reverse */
} mrs_pwm_counts_t;

/* Counts per period - 1 for `rate_hz` from `timer_hz` (0 when the rate is 0, above the clock, or the
 * period does not fit `max_arr`). */
uint32_t mrs_timer_arr(uint32_t timer_hz, uint32_t rate_hz, uint32_t max_arr);
/* TIM2: update interrupt every 1 / rate_hz; 0 on a rate the clock cannot make. */
int mrs_tick_start(mrs_tim_regs_t *tim, uint32_t timer_hz, uint32_t rate_hz);
/* Stop the tick: counter and interrupt off. */
void mrs_tick_stop(mrs_tim_regs_t *tim);
/* The TIM2 interrupt: acknowledges the update, 1 if it was one. */
int mrs_tick_isr(mrs_tim_regs_t *tim);
/* The compare values of a duty in [-1, 1] for a period of arr + 1 counts: |duty| of the period on the
 * channel of its sign, 0 on the other. NaN or out of range -> clipped (NaN: 0, the bridge coasts). */
mrs_pwm_counts_t mrs_pwm_counts(float duty, uint32_t arr);
/* TIM3 channels 1 and 2 in PWM mode 1 at MRS_PWM_HZ, both low; 0 on a clock that cannot make it. */
int mrs_pwm_start(mrs_tim_regs_t *tim, uint32_t timer_hz);
/* Apply a duty (takes effect at the next period: the compare registers are preloaded). */
void mrs_pwm_set(mrs_tim_regs_t *tim, float duty);

#endif
