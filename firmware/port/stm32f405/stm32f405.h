/* The STM32F405 registers the port uses (RM0090), as volatile 32-bit locations: no vendor headers. */
#ifndef MRS_STM32F405_H
#define MRS_STM32F405_H

#include <stdint.h>

#include "mrs_periph.h"

#define MRS_REG(addr) (*(volatile uint32_t *)(uintptr_t)(addr))

/* RCC */
#define MRS_RCC_BASE 0x40023800u
#define MRS_RCC_CR MRS_REG(MRS_RCC_BASE + 0x00u)
#define MRS_RCC_PLLCFGR MRS_REG(MRS_RCC_BASE + 0x04u)
#define MRS_RCC_CFGR MRS_REG(MRS_RCC_BASE + 0x08u)
#define MRS_RCC_AHB1ENR MRS_REG(MRS_RCC_BASE + 0x30u)
#define MRS_RCC_APB1ENR MRS_REG(MRS_RCC_BASE + 0x40u)
#define MRS_RCC_APB2ENR MRS_REG(MRS_RCC_BASE + 0x44u)
#define MRS_RCC_CSR MRS_REG(MRS_RCC_BASE + 0x74u) /* reset flags (RM0090 7.3.21) */
#define MRS_RCC_CSR_RMVF (1u << 24)               /* write 1: clear the reset flags */
#define MRS_RCC_CSR_BORRSTF (1u << 25)            /* brown-out (also set with PORRSTF on a power-on) */
#define MRS_RCC_CSR_PINRSTF (1u << 26)
#define MRS_RCC_CSR_PORRSTF (1u << 27)
#define MRS_RCC_CSR_SFTRSTF (1u << 28)
#define MRS_RCC_CSR_IWDGRSTF (1u << 29)
#define MRS_RCC_CSR_WWDGRSTF (1u << 30)
#define MRS_RCC_CSR_LPWRRSTF (1u << 31)
#define MRS_RCC_CR_HSIRDY (1u << 1)
#define MRS_RCC_CR_HSEON (1u << 16)
#define MRS_RCC_CR_HSERDY (1u << 17)
#define MRS_RCC_CR_PLLON (1u << 24)
#define MRS_RCC_CR_PLLRDY (1u << 25)
#define MRS_RCC_CFGR_SW_PLL 0x2u
#define MRS_RCC_CFGR_SWS_MASK (0x3u << 2)
#define MRS_RCC_CFGR_SWS_PLL (0x2u << 2)
#define MRS_RCC_AHB1ENR_GPIOA (1u << 0)
#define MRS_RCC_AHB1ENR_GPIOB (1u << 1)
#define MRS_RCC_AHB1ENR_GPIOC (1u << 2)
#define MRS_RCC_APB1ENR_TIM2 (1u << 0)
#define MRS_RCC_APB1ENR_TIM3 (1u << 1)
#define MRS_RCC_APB1ENR_USART2 (1u << 17)
#define MRS_RCC_APB1ENR_CAN1 (1u << 25)
#define MRS_RCC_APB2ENR_USART1 (1u << 4)
#define MRS_RCC_APB2ENR_ADC1 (1u << 8)

/* Flash interface: wait states for 168 MHz at 3.3 V */
#define MRS_FLASH_ACR MRS_REG(0x40023C00u)
#define MRS_FLASH_ACR_5WS_CACHES (5u | (1u << 8) | (1u << 9) | (1u << 10))

/* GPIO */
#define MRS_GPIOA_BASE 0x40020000u
#define MRS_GPIOB_BASE 0x40020400u
#define MRS_GPIOC_BASE 0x40020800u
#define MRS_GPIO_MODER(base) MRS_REG((base) + 0x00u)
#define MRS_GPIO_ODR(base) MRS_REG((base) + 0x14u)
#define MRS_GPIO_BSRR(base) MRS_REG((base) + 0x18u)
#define MRS_GPIO_AFRL(base) MRS_REG((base) + 0x20u)
#define MRS_GPIO_AFRH(base) MRS_REG((base) + 0x24u)

/* USART (SR, DR, BRR, CR1) */
#define MRS_USART1_BASE 0x40011000u
#define MRS_USART2_BASE 0x40004400u
#define MRS_USART_SR(base) MRS_REG((base) + 0x00u)
#define MRS_USART_DR(base) MRS_REG((base) + 0x04u)
#define MRS_USART_BRR(base) MRS_REG((base) + 0x08u)
#define MRS_USART_CR1(base) MRS_REG((base) + 0x0Cu)
#define MRS_USART_SR_ORE (1u << 3)
#define MRS_USART_SR_RXNE (1u << 5)
#define MRS_USART_SR_TXE (1u << 7)
#define MRS_USART_CR1_RE (1u << 2)
#define MRS_USART_CR1_TE (1u << 3)
#define MRS_USART_CR1_RXNEIE (1u << 5)
#define MRS_USART_CR1_TXEIE (1u << 7)
#define MRS_USART_CR1_UE (1u << 13)
#define MRS_USART1_IRQN 37u
#define MRS_USART2_IRQN 38u

/* The peripherals driven through their register blocks (mrs_periph.h) */
#define MRS_TIM2 ((mrs_tim_regs_t *)(uintptr_t)0x40000000u)
#define MRS_TIM3 ((mrs_tim_regs_t *)(uintptr_t)0x40000400u)
#define MRS_ADC1 ((mrs_adc_regs_t *)(uintptr_t)0x40012000u)
#define MRS_CAN1 ((mrs_bxcan_regs_t *)(uintptr_t)0x40006400u)
#define MRS_ADC_CCR MRS_REG(0x40012304u)
#define MRS_CAN1_RX0_IRQN 20u
#define MRS_TIM2_IRQN 28u

/* Independent watchdog */
#define MRS_IWDG_KR MRS_REG(0x40003000u)
#define MRS_IWDG_PR MRS_REG(0x40003004u)
#define MRS_IWDG_RLR MRS_REG(0x40003008u)
#define MRS_IWDG_KEY_START 0xCCCCu
#define MRS_IWDG_KEY_ACCESS 0x5555u
#define MRS_IWDG_KEY_RELOAD 0xAAAAu

/* Cortex-M4 core: SysTick, NVIC, DWT cycle counter */
#define MRS_SYST_CSR MRS_REG(0xE000E010u)
#define MRS_SYST_RVR MRS_REG(0xE000E014u)
#define MRS_SYST_CVR MRS_REG(0xE000E018u)
#define MRS_NVIC_ISER(n) MRS_REG(0xE000E100u + 4u * (n))
#define MRS_NVIC_IPR_BYTE(irq) (*(volatile uint8_t *)(uintptr_t)(0xE000E400u + (irq)))

static inline void mrs_irq_disable(void)
{
    __asm__ volatile("cpsid i" ::: "memory");
}

static inline void mrs_irq_enable(void)
{
    __asm__ volatile("cpsie i" ::: "memory");
}

static inline void mrs_wait_for_interrupt(void)
{
    __asm__ volatile("wfi");
}

#endif
