/* Unit tests of the STM32F405 drivers that program peripherals through a register block (port/stm32f405):
 * bxCAN (bit timing, initialisation up to the controller's acknowledgements, transmit mailboxes, the RX FIFO
 * interrupt and its ring), the timers (tick period, PWM compare values of a duty, both bridge inputs) and the
 * ADC (conversion with a bounded wait, the coil-current scale). The register blocks live in RAM here, so what
 * the hardware would do on its own (set INAK, EOC, empty a FIFO) is what a test writes before the call.
 * The block layouts are checked against RM0090's offsets. Built and run by `make -C firmware host-tests`
 * under AddressSanitizer + UndefinedBehaviorSanitizer. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "mrs_adc.h"
#include "mrs_bxcan.h"
#include "mrs_test.h"
#include "mrs_timers.h"

static mrs_bxcan_regs_t can_regs;
static mrs_bxcan_t can;
static mrs_tim_regs_t tim;
static mrs_adc_regs_t adc;

static void test_register_offsets(void)
{
    CHECK_EQ_U(offsetof(mrs_bxcan_regs_t, BTR), 0x1Cu);
    CHECK_EQ_U(offsetof(mrs_bxcan_regs_t, tx), 0x180u);
    CHECK_EQ_U(offsetof(mrs_bxcan_regs_t, rx), 0x1B0u);
    CHECK_EQ_U(offsetof(mrs_bxcan_regs_t, FMR), 0x200u);
    CHECK_EQ_U(offsetof(mrs_bxcan_regs_t, FS1R), 0x20Cu);
    CHECK_EQ_U(offsetof(mrs_bxcan_regs_t, FFA1R), 0x214u);
    CHECK_EQ_U(offsetof(mrs_bxcan_regs_t, FA1R), 0x21Cu);
    CHECK_EQ_U(offsetof(mrs_bxcan_regs_t, filter), 0x240u);
    CHECK_EQ_U(sizeof(mrs_bxcan_regs_t), 0x320u);
    CHECK_EQ_U(offsetof(mrs_tim_regs_t, ARR), 0x2Cu);
    CHECK_EQ_U(offsetof(mrs_tim_regs_t, CCR1), 0x34u);
    CHECK_EQ_U(offsetof(mrs_tim_regs_t, DMAR), 0x4Cu);
    CHECK_EQ_U(offsetof(mrs_adc_regs_t, SQR3), 0x34u);
    CHECK_EQ_U(offsetof(mrs_adc_regs_t, DR), 0x4Cu);
}

static void test_bit_timing(void)
{
    /* 42 MHz APB1, 1 Mbit/s: 14 quanta, prescaler 3, BS1 11, BS2 2 (sample point 85.7 %) */
    CHECK_EQ_U(mrs_bxcan_timing(42000000u, 1000000u), (1u << 20) | (10u << 16) | 2u);
    /* 16 MHz (the HSI fallback), 1 Mbit/s: 16 quanta, prescaler 1, BS1 13, BS2 2 (87.5 %) */
    CHECK_EQ_U(mrs_bxcan_timing(16000000u, 1000000u), (1u << 20) | (12u << 16) | 0u);
    /* 500 kbit/s at 42 MHz: 21 quanta would need BS1 17 (> 16), so 14 quanta and prescaler 6 */
    CHECK_EQ_U(mrs_bxcan_timing(42000000u, 500000u), (1u << 20) | (10u << 16) | 5u);
    CHECK_EQ_U(mrs_bxcan_timing(42000000u, 0u), 0u);
    CHECK_EQ_U(mrs_bxcan_timing(1000000u, 1000000u), 0u);       /* fewer than 8 quanta per bit */
    CHECK_EQ_U(mrs_bxcan_timing(4294967295u, 4000000000u), 0u); /* bitrate x quanta overflows */
}

static void test_init_without_a_controller(void)
{
    /* QEMU's CAN1 reads 0: initialisation mode is never acknowledged */
    memset(&can_regs, 0, sizeof can_regs);
    CHECK(mrs_bxcan_init(&can, &can_regs, 42000000u, 1000000u, 100u) == MRS_BXCAN_NO_INIT_ACK);
    CHECK(can.up == 0u);
    CHECK((can_regs.MCR & MRS_CAN_MCR_INRQ) != 0u);
    {
        mrs_frame_t f = {0x200u, 8u, {1, 2, 3, 4, 5, 6, 7, 8}};
        CHECK(mrs_bxcan_send(&can, &f) == 0); /* not up: nothing is queued */
    }
}

static void test_init_programs_timing_and_filter(void)
{
    /* INAK stays set (nothing here clears it): everything up to leaving initialisation mode is programmed */
    memset(&can_regs, 0, sizeof can_regs);
    can_regs.MSR = MRS_CAN_MSR_INAK;
    can_regs.MCR = MRS_CAN_MCR_SLEEP;
    can_regs.filter[0].FR1 = 0x12345678u;
    CHECK(mrs_bxcan_init(&can, &can_regs, 42000000u, 1000000u, 100u) == MRS_BXCAN_NO_NORMAL_ACK);
    CHECK_EQ_U(can_regs.BTR, mrs_bxcan_timing(42000000u, 1000000u));
    CHECK_EQ_U(can_regs.MCR, MRS_CAN_MCR_ABOM | MRS_CAN_MCR_TXFP); /* asleep no more, INRQ released */
    CHECK_EQ_U(can_regs.FMR & MRS_CAN_FMR_FINIT, 0u);
    CHECK_EQ_U(can_regs.FA1R & 1u, 1u);
    CHECK_EQ_U(can_regs.FS1R & 1u, 1u);
    CHECK_EQ_U(can_regs.FM1R & 1u, 0u);
    CHECK_EQ_U(can_regs.FFA1R & 1u, 0u);
    CHECK_EQ_U(can_regs.filter[0].FR1, 0u);
    CHECK_EQ_U(can_regs.filter[0].FR2, 0u);
    CHECK(mrs_bxcan_init(&can, &can_regs, 1000000u, 1000000u, 100u) == MRS_BXCAN_BAD_TIMING);
    CHECK(mrs_bxcan_init(NULL, &can_regs, 42000000u, 1000000u, 100u) == MRS_BXCAN_BAD_ARGUMENT);
    CHECK(mrs_bxcan_init(&can, NULL, 42000000u, 1000000u, 100u) == MRS_BXCAN_BAD_ARGUMENT);
}

/* A controller that is up (as mrs_bxcan_init leaves it once the hardware has answered). */
static void up_controller(void)
{
    memset(&can_regs, 0, sizeof can_regs);
    memset(&can, 0, sizeof can);
    can.regs = &can_regs;
    can.up = 1u;
}

static void test_send_fills_the_first_free_mailbox(void)
{
    const mrs_frame_t f = {0x200u, 8u, {0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88}};
    up_controller();
    can_regs.TSR = MRS_CAN_TSR_TME0 << 1; /* mailbox 0 busy, 1 empty */
    CHECK(mrs_bxcan_send(&can, &f) == 1);
    CHECK_EQ_U(can_regs.tx[1].IR, (0x200u << 21) | MRS_CAN_TIR_TXRQ);
    CHECK_EQ_U(can_regs.tx[1].DTR, 8u);
    CHECK_EQ_U(can_regs.tx[1].DLR, 0x44332211u);
    CHECK_EQ_U(can_regs.tx[1].DHR, 0x88776655u);
    CHECK_EQ_U(can_regs.tx[0].IR, 0u);
    can_regs.TSR = 0u; /* all pending */
    CHECK(mrs_bxcan_send(&can, &f) == 0);
    CHECK_EQ_U(can.tx_busy, 1u);
    {
        const mrs_frame_t extended = {0x800u, 8u, {0}};
        const mrs_frame_t too_long = {0x100u, 9u, {0}};
        can_regs.TSR = MRS_CAN_TSR_TME0;
        CHECK(mrs_bxcan_send(&can, &extended) == 0);
        CHECK(mrs_bxcan_send(&can, &too_long) == 0);
        CHECK(mrs_bxcan_send(&can, NULL) == 0);
        CHECK_EQ_U(can_regs.tx[0].IR, 0u);
    }
}

static void put_rx(uint32_t rir, uint32_t length, uint32_t low, uint32_t high)
{
    can_regs.rx[0].IR = rir;
    can_regs.rx[0].DTR = length;
    can_regs.rx[0].DLR = low;
    can_regs.rx[0].DHR = high;
}

static void test_rx_interrupt_and_ring(void)
{
    mrs_frame_t f;
    up_controller();
    CHECK(mrs_bxcan_read(&can, &f) == 0);
    can_regs.RF0R = 0u; /* nothing pending: nothing read */
    mrs_bxcan_isr_rx0(&can);
    CHECK_EQ_U(can.rx_head, 0u);

    put_rx(0x100u << 21, 8u, 0x04030201u, 0x08070605u);
    can_regs.RF0R = 1u; /* one pending; releasing it (RFOM) writes RF0R, which in RAM also clears FMP */
    mrs_bxcan_isr_rx0(&can);
    CHECK_EQ_U(can.rx_head, 1u);
    CHECK_EQ_U(can_regs.RF0R, MRS_CAN_RF0R_RFOM);
    CHECK(mrs_bxcan_read(&can, &f) == 1);
    CHECK_EQ_U(f.id, 0x100u);
    CHECK_EQ_U(f.len, 8u);
    CHECK_EQ_U(f.data[0], 1u);
    CHECK_EQ_U(f.data[7], 8u);

    /* extended and remote frames are not the node's: dropped and counted */
    up_controller();
    put_rx((0x100u << 21) | MRS_CAN_TIR_IDE, 8u, 0u, 0u);
    can_regs.RF0R = 1u;
    mrs_bxcan_isr_rx0(&can);
    put_rx((0x100u << 21) | MRS_CAN_TIR_RTR, 0u, 0u, 0u);
    can_regs.RF0R = 1u;
    mrs_bxcan_isr_rx0(&can);
    CHECK_EQ_U(can.rx_head, 0u);
    CHECK_EQ_U(can.rx_dropped, 2u);

    /* an overrun flag is counted and cleared; a full ring drops, and the ring wraps */
    up_controller();
    can_regs.RF0R = MRS_CAN_RF0R_FOVR;
    mrs_bxcan_isr_rx0(&can);
    CHECK_EQ_U(can.rx_overruns, 1u);
    {
        uint32_t i;
        for (i = 0u; i < 21u; i++) { /* 21 frames into a ring of 16 */
            put_rx((0x100u + i) << 21, 8u, i, 0u);
            can_regs.RF0R = 1u;
            mrs_bxcan_isr_rx0(&can);
        }
        CHECK_EQ_U(can.rx_head, MRS_BXCAN_RX_RING);
        CHECK_EQ_U(can.rx_dropped, 5u);
        for (i = 0u; i < MRS_BXCAN_RX_RING; i++) {
            CHECK(mrs_bxcan_read(&can, &f) == 1);
        }
        CHECK_EQ_U(f.id, 0x10Fu);
        CHECK(mrs_bxcan_read(&can, &f) == 0);
        put_rx(0x123u << 21, 2u, 0xBEEFu, 0u);
        can_regs.RF0R = 1u;
        mrs_bxcan_isr_rx0(&can);
        CHECK(mrs_bxcan_read(&can, &f) == 1);
        CHECK_EQ_U(f.id, 0x123u);
        CHECK_EQ_U(f.len, 2u);
        CHECK_EQ_U(f.data[0], 0xEFu);
    }
    mrs_bxcan_isr_rx0(NULL);
    CHECK(mrs_bxcan_read(NULL, &f) == 0);
}

static void test_timer_periods(void)
{
    CHECK_EQ_U(mrs_timer_arr(84000000u, 2000u, 0xFFFFFFFFu), 41999u);
    CHECK_EQ_U(mrs_timer_arr(84000000u, 20000u, 0xFFFFu), 4199u);
    CHECK_EQ_U(mrs_timer_arr(48000000u, 2000u, 0xFFFFFFFFu), 23999u); /* QEMU's timer clock */
    CHECK_EQ_U(mrs_timer_arr(84000000u, 0u, 0xFFFFu), 0u);
    CHECK_EQ_U(mrs_timer_arr(84000000u, 100u, 0xFFFFu), 0u); /* 840 000 counts do not fit 16 bits */
    CHECK_EQ_U(mrs_timer_arr(1000u, 2000u, 0xFFFFu), 0u);

    memset(&tim, 0, sizeof tim);
    CHECK(mrs_tick_start(&tim, 84000000u, 2000u) == 1);
    CHECK_EQ_U(tim.ARR, 41999u);
    CHECK_EQ_U(tim.PSC, 0u);
    CHECK((tim.DIER & MRS_TIM_DIER_UIE) != 0u);
    CHECK((tim.CR1 & MRS_TIM_CR1_CEN) != 0u);
    CHECK(mrs_tick_isr(&tim) == 0); /* no update pending */
    tim.SR = MRS_TIM_SR_UIF;
    CHECK(mrs_tick_isr(&tim) == 1);
    CHECK_EQ_U(tim.SR & MRS_TIM_SR_UIF, 0u);
    mrs_tick_stop(&tim);
    CHECK_EQ_U(tim.DIER, 0u);
    CHECK_EQ_U(tim.CR1, 0u);
    CHECK(mrs_tick_start(&tim, 84000000u, 0u) == 0);
    CHECK(mrs_tick_start(NULL, 84000000u, 2000u) == 0);
}

static void test_pwm_counts(void)
{
    mrs_pwm_counts_t c = mrs_pwm_counts(0.5f, 4199u);
    CHECK_EQ_U(c.ccr1, 2100u);
    CHECK_EQ_U(c.ccr2, 0u);
    c = mrs_pwm_counts(-0.25f, 4199u);
    CHECK_EQ_U(c.ccr1, 0u);
    CHECK_EQ_U(c.ccr2, 1050u);
    c = mrs_pwm_counts(1.0f, 4199u);
    CHECK_EQ_U(c.ccr1, 4200u); /* CCR > ARR: held high, 100 % */
    c = mrs_pwm_counts(7.0f, 4199u);
    CHECK_EQ_U(c.ccr1, 4200u);
    c = mrs_pwm_counts(-INFINITY, 4199u);
    CHECK_EQ_U(c.ccr2, 4200u);
    c = mrs_pwm_counts(NAN, 4199u);
    CHECK_EQ_U(c.ccr1, 0u);
    CHECK_EQ_U(c.ccr2, 0u);
    c = mrs_pwm_counts(0.0f, 4199u);
    CHECK_EQ_U(c.ccr1 + c.ccr2, 0u);

    memset(&tim, 0, sizeof tim);
    CHECK(mrs_pwm_start(&tim, 84000000u) == 1);
    CHECK_EQ_U(tim.ARR, 4199u);
    CHECK_EQ_U(tim.CCMR1, 0x6868u);
    CHECK_EQ_U(tim.CCER, MRS_TIM_CCER_CC1E | MRS_TIM_CCER_CC2E);
    CHECK_EQ_U(tim.CCR1 + tim.CCR2, 0u);
    mrs_pwm_set(&tim, -0.5f);
    CHECK_EQ_U(tim.CCR1, 0u);
    CHECK_EQ_U(tim.CCR2, 2100u);
    mrs_pwm_set(NULL, 0.5f);
    CHECK(mrs_pwm_start(&tim, 1000u) == 0);
}

static void test_adc(void)
{
    uint16_t raw = 0u;
    memset(&adc, 0, sizeof adc);
    CHECK(mrs_adc_convert(&adc, 10u, &raw) == 0); /* not switched on */
    mrs_adc_start(&adc);
    CHECK_EQ_U(adc.CR2, MRS_ADC_CR2_ADON);
    CHECK_EQ_U(adc.SQR3, 0u);
    CHECK(mrs_adc_convert(&adc, 10u, &raw) == 0); /* EOC never comes (QEMU's model): bounded, fails */
    CHECK((adc.CR2 & MRS_ADC_CR2_SWSTART) != 0u);
    CHECK(isnan(mrs_adc_read_coil_current_A(&adc, 10u)));
    /* a finished conversion (in RAM, EOC stays set: the hardware clears it as DR is read) */
    adc.SR = MRS_ADC_SR_EOC;
    adc.DR = 0xF000u | 2482u; /* stray high bits are not the result's */
    CHECK(mrs_adc_convert(&adc, 10u, &raw) == 1);
    CHECK_EQ_U(raw, 2482u);
    CHECK_NEAR(mrs_adc_read_coil_current_A(&adc, 10u), 1.75, 0.01);
    CHECK_NEAR(mrs_adc_coil_current_A(2482u), 1.75, 0.01); /* 2.0 V */
    CHECK_NEAR(mrs_adc_coil_current_A(2048u), 0.0, 0.01);
    CHECK_NEAR(mrs_adc_coil_current_A(0u), -8.25, 1e-5);
    CHECK_NEAR(mrs_adc_coil_current_A(4095u), 8.25, 1e-5);
    CHECK_EQ_U(adc.SQR3, MRS_ADC_CH_COIL);
    /* the bus voltage: channel 1 through the 50:1 divider, then back to channel 0 for the coil */
    adc.DR = 1737u; /* 1.400 V at the pin */
    CHECK_NEAR(mrs_adc_read_bus_voltage_V(&adc, 10u), 69.98, 0.01);
    CHECK_EQ_U(adc.SQR3, MRS_ADC_CH_VBUS);
    CHECK_NEAR(mrs_adc_bus_voltage_V(4095u), 165.0, 1e-3);
    CHECK_NEAR(mrs_adc_bus_voltage_V(0u), 0.0, 1e-6);
    (void)mrs_adc_read_coil_current_A(&adc, 10u);
    CHECK_EQ_U(adc.SQR3, MRS_ADC_CH_COIL);
    adc.SR = 0u; /* no conversion finishes: NaN, which the core flags as MRS_FAULT_SUPPLY */
    CHECK(isnan(mrs_adc_read_bus_voltage_V(&adc, 10u)));
    CHECK(isnan(mrs_adc_read_bus_voltage_V(NULL, 10u)));
    mrs_adc_select(NULL, MRS_ADC_CH_VBUS);
    CHECK(mrs_adc_convert(NULL, 10u, &raw) == 0);
    CHECK(mrs_adc_convert(&adc, 10u, NULL) == 0);
    mrs_adc_start(NULL);
}

int main(void)
{
    RUN(test_register_offsets);
    RUN(test_bit_timing);
    RUN(test_init_without_a_controller);
    RUN(test_init_programs_timing_and_filter);
    RUN(test_send_fills_the_first_free_mailbox);
    RUN(test_rx_interrupt_and_ring);
    RUN(test_timer_periods);
    RUN(test_pwm_counts);
    RUN(test_adc);
    return mrs_test_summary();
}
