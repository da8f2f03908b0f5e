#include "mrs_timers.h"

#include <stddef.h>

#define TIM3_ARR_MAX 0xFFFFu     /* 16-bit timer */
#define TIM2_ARR_MAX 0xFFFFFFFFu /* 32-bit timer */

uint32_t mrs_timer_arr(uint32_t timer_hz, uint32_t rate_hz, uint32_t max_arr)
{
    uint32_t counts;
    if (rate_hz == 0u || rate_hz > timer_hz) {
        return 0u;
    }
    counts = (timer_hz + rate_hz / 2u) / rate_hz; /* nearest */
    if (counts - 1u > max_arr) {
        return 0u;
    }
    return counts - 1u;
}

/* Stopped, undivided, with its period: what both timers start from. */
static void stop_with_period(mrs_tim_regs_t *tim, uint32_t arr)
{
    tim->CR1 = 0u;
    tim->PSC = 0u;
    tim->ARR = arr;
}

int mrs_tick_start(mrs_tim_regs_t *tim, uint32_t timer_hz, uint32_t rate_hz)
{
    const uint32_t arr = mrs_timer_arr(timer_hz, rate_hz, TIM2_ARR_MAX);
    if (tim == NULL || arr == 0u) {
        return 0;
    }
    stop_with_period(tim, arr);
    tim->EGR = MRS_TIM_EGR_UG; /* load PSC and ARR now */
    tim->SR = 0u;
    tim->DIER = MRS_TIM_DIER_UIE;
    tim->CR1 = MRS_TIM_CR1_ARPE | MRS_TIM_CR1_CEN;
    return 1;
}

void mrs_tick_stop(mrs_tim_regs_t *tim)
{
    if (tim == NULL) {
        return;
    }
    tim->DIER = 0u;
    tim->CR1 = 0u;
    tim->SR = 0u;
}

int mrs_tick_isr(mrs_tim_regs_t *tim)
{
    if (tim == NULL || (tim->SR & MRS_TIM_SR_UIF) == 0u) {
        return 0;
    }
    tim->SR = ~MRS_TIM_SR_UIF; /* rc_w0 */
    return 1;
}

mrs_pwm_counts_t mrs_pwm_counts(float duty, uint32_t arr)
{
    mrs_pwm_counts_t counts = {0u, 0u};
    const float period = (float)arr + 1.0f;
    float magnitude;
    uint32_t compare;
    if (!(duty == duty) || duty == 0.0f) { /* NaN: coast */
        return counts;
    }
    magnitude = duty < 0.0f ? -duty : duty;
    if (magnitude > 1.0f) {
        magnitude = 1.0f;
    }
    compare = (uint32_t)(magnitude * period + 0.5f);
    if (compare > arr + 1u) {
        compare = arr + 1u; /* 100 %: CCR > ARR holds the output high */
    }
    if (duty > 0.0f) {
        counts.ccr1 = compare;
    } else {
        counts.ccr2 = compare;
    }
    return counts;
}

int mrs_pwm_start(mrs_tim_regs_t *tim, uint32_t timer_hz)
{
    const uint32_t arr = mrs_timer_arr(timer_hz, MRS_PWM_HZ, TIM3_ARR_MAX);
    if (tim == NULL || arr == 0u) {
        return 0;
    }
    stop_with_period(tim, arr);
    tim->CCR1 = 0u;
    tim->CCR2 = 0u;
    tim->CCMR1 = MRS_TIM_CCMR_PWM1_PRELOAD | (MRS_TIM_CCMR_PWM1_PRELOAD << 8);
    tim->CCER = MRS_TIM_CCER_CC1E | MRS_TIM_CCER_CC2E;
    tim->EGR = MRS_TIM_EGR_UG;
    tim->CR1 = MRS_TIM_CR1_ARPE | MRS_TIM_CR1_CEN;
    return 1;
}

void mrs_pwm_set(mrs_tim_regs_t *tim, float duty)
{
    mrs_pwm_counts_t counts;
    if (tim == NULL) {
        return;
    }
    counts = mrs_pwm_counts(duty, tim->ARR);
    tim->CCR1 = counts.ccr1;
    tim->CCR2 = counts.ccr2;
}
