#include "mrs_board.h"

#include <stddef.h>

#include "stm32f405.h"

#define HSE_HZ 8000000u
#define HSI_HZ 16000000u
#define EMULATED_SYSCLK_HZ 168000000u
#define EMULATED_TIMER_HZ 48000000u /* QEMU's stm32f2xx_timer counts at a fixed 48 MHz */
#define READY_SPINS 100000u         /* bounded waits: a clock that does not come up is not waited for forever */

static volatile uint32_t ms_count;

void SysTick_Handler(void);

static int wait_set(const volatile uint32_t *reg, uint32_t mask, uint32_t value)
{
    uint32_t spins;
    for (spins = 0u; spins < READY_SPINS; spins++) {
        if ((*reg & mask) == value) {
            return 1;
        }
    }
    return 0;
}

void mrs_board_clocks(mrs_clocks_t *clocks)
{
    if (clocks == NULL) {
        return;
    }
    clocks->sysclk_hz = HSI_HZ;
    clocks->apb1_hz = HSI_HZ;
    clocks->apb2_hz = HSI_HZ;
    clocks->apb1_timer_hz = HSI_HZ; /* APB1 undivided: the timers run at APB1 */
    clocks->pll_locked = 0u;
    clocks->emulated = 0u;
    if ((MRS_RCC_CR & MRS_RCC_CR_HSIRDY) == 0u) {
        /* the HSI is on and ready out of reset on every STM32F405: a clock controller that reads 0 is an
         * emulator without an RCC model (QEMU's netduinoplus2), whose core runs at a fixed 168 MHz */
        clocks->sysclk_hz = EMULATED_SYSCLK_HZ;
        clocks->apb1_hz = EMULATED_SYSCLK_HZ / 4u;
        clocks->apb2_hz = EMULATED_SYSCLK_HZ / 2u;
        clocks->apb1_timer_hz = EMULATED_TIMER_HZ;
        clocks->emulated = 1u;
        return;
    }
    MRS_RCC_CR |= MRS_RCC_CR_HSEON;
    if (!wait_set(&MRS_RCC_CR, MRS_RCC_CR_HSERDY, MRS_RCC_CR_HSERDY)) {
        return;
    }
    /* PLL: 8 MHz / M 8 * N 336 / P 2 = 168 MHz, Q 7 = 48 MHz; AHB 168, APB1 42 (/4), APB2 84 (/2) */
    MRS_RCC_PLLCFGR = 8u | (336u << 6) | (1u << 22) | (7u << 24); /* PLLP = 0: divide by 2 */
    MRS_RCC_CR |= MRS_RCC_CR_PLLON;
    if (!wait_set(&MRS_RCC_CR, MRS_RCC_CR_PLLRDY, MRS_RCC_CR_PLLRDY)) {
        return;
    }
    MRS_FLASH_ACR = MRS_FLASH_ACR_5WS_CACHES;
    MRS_RCC_CFGR = (0x5u << 10) | (0x4u << 13) | MRS_RCC_CFGR_SW_PLL; /* PPRE1 /4, PPRE2 /2, SW = PLL */
    if (!wait_set(&MRS_RCC_CFGR, MRS_RCC_CFGR_SWS_MASK, MRS_RCC_CFGR_SWS_PLL)) {
        return;
    }
    clocks->sysclk_hz = 168000000u;
    clocks->apb1_hz = 42000000u;
    clocks->apb2_hz = 84000000u;
    clocks->apb1_timer_hz = 84000000u;
    clocks->pll_locked = 1u;
}

static void alternate(uint32_t base, uint32_t pin, uint32_t af)
{
    MRS_GPIO_MODER(base) = (MRS_GPIO_MODER(base) & ~(3u << (2u * pin))) | (2u << (2u * pin));
    if (pin < 8u) {
        MRS_GPIO_AFRL(base) = (MRS_GPIO_AFRL(base) & ~(0xFu << (4u * pin))) | (af << (4u * pin));
    } else {
        MRS_GPIO_AFRH(base) = (MRS_GPIO_AFRH(base) & ~(0xFu << (4u * (pin - 8u)))) | (af << (4u * (pin - 8u)));
    }
}

void mrs_board_pins(void)
{
    MRS_RCC_AHB1ENR |= MRS_RCC_AHB1ENR_GPIOA | MRS_RCC_AHB1ENR_GPIOB | MRS_RCC_AHB1ENR_GPIOC;
    MRS_RCC_APB2ENR |= MRS_RCC_APB2ENR_USART1 | MRS_RCC_APB2ENR_ADC1;
    MRS_RCC_APB1ENR |= MRS_RCC_APB1ENR_USART2 | MRS_RCC_APB1ENR_TIM2 | MRS_RCC_APB1ENR_TIM3 | MRS_RCC_APB1ENR_CAN1;
    alternate(MRS_GPIOA_BASE, 6u, 2u);         /* TIM3_CH1: H-bridge IN1 */
    alternate(MRS_GPIOA_BASE, 7u, 2u);         /* TIM3_CH2: H-bridge IN2 */
    alternate(MRS_GPIOB_BASE, 8u, 9u);         /* CAN1_RX */
    alternate(MRS_GPIOB_BASE, 9u, 9u);         /* CAN1_TX */
    MRS_GPIO_MODER(MRS_GPIOA_BASE) |= 3u << 0; /* PA0 analog: ADC1_IN0 */
    MRS_ADC_CCR = 1u << 16;                    /* ADCPRE /4: 21 MHz from APB2 84 MHz (<= 36 MHz) */
    alternate(MRS_GPIOA_BASE, 9u, 7u);         /* USART1_TX */
    alternate(MRS_GPIOA_BASE, 10u, 7u);        /* USART1_RX */
    alternate(MRS_GPIOA_BASE, 2u, 7u);         /* USART2_TX */
    alternate(MRS_GPIOA_BASE, 3u, 7u);         /* USART2_RX */
    MRS_GPIO_MODER(MRS_GPIOC_BASE) = (MRS_GPIO_MODER(MRS_GPIOC_BASE) & ~(3u << 26)) | (1u << 26); /* PC13 out */
}

void mrs_board_systick(uint32_t sysclk_hz)
{
    MRS_SYST_RVR = sysclk_hz / 1000u - 1u;
    MRS_SYST_CVR = 0u;
    MRS_SYST_CSR = 0x7u; /* processor clock, interrupt, enable */
}

void SysTick_Handler(void)
{
    ms_count = ms_count + 1u;
}

uint32_t mrs_board_ms(void)
{
    return ms_count;
}

uint32_t mrs_board_reset_flags(void)
{
    const uint32_t csr = MRS_RCC_CSR;
    MRS_RCC_CSR = csr | MRS_RCC_CSR_RMVF;
    return csr;
}

uint32_t mrs_board_reset_cause(uint32_t csr)
{
    if ((csr & (MRS_RCC_CSR_IWDGRSTF | MRS_RCC_CSR_WWDGRSTF)) != 0u) {
        return MRS_BOARD_RESET_WATCHDOG;
    }
    if ((csr & MRS_RCC_CSR_BORRSTF) != 0u && (csr & MRS_RCC_CSR_PORRSTF) == 0u) {
        return MRS_BOARD_RESET_BROWNOUT;
    }
    return 0u;
}

#define SYST_COUNTFLAG (1u << 16)
#define SYST_TOP 0x00FFFFFFu

void mrs_board_boot_timer_start(void)
{
    MRS_SYST_RVR = SYST_TOP;
    MRS_SYST_CVR = 0u;   /* any write clears it: the count starts from the reload */
    MRS_SYST_CSR = 0x5u; /* processor clock, no interrupt, enable */
}

uint32_t mrs_board_boot_counts(void)
{
    const uint32_t now = MRS_SYST_CVR;
    if ((MRS_SYST_CSR & SYST_COUNTFLAG) != 0u) {
        return 0xFFFFFFFFu;
    }
    return SYST_TOP - now;
}

void mrs_board_watchdog_start(void)
{
    MRS_IWDG_KR = MRS_IWDG_KEY_START;
    MRS_IWDG_KR = MRS_IWDG_KEY_ACCESS;
    MRS_IWDG_PR = 1u;     /* LSI 32 kHz / 8 */
    MRS_IWDG_RLR = 1000u; /* 250 ms */
    MRS_IWDG_KR = MRS_IWDG_KEY_RELOAD;
}

void mrs_board_watchdog_kick(void)
{
    MRS_IWDG_KR = MRS_IWDG_KEY_RELOAD;
}

void mrs_board_irq(uint32_t irqn, uint32_t priority)
{
    MRS_NVIC_IPR_BYTE(irqn) = (uint8_t)((priority & 0xFu) << 4);
    MRS_NVIC_ISER(irqn / 32u) = 1u << (irqn % 32u);
}

void mrs_board_fault_led(int on)
{
    MRS_GPIO_BSRR(MRS_GPIOC_BASE) = on ? (1u << 13) : (1u << (13u + 16u));
}
