/* STM32F405 start-up: the vector table, the image
 * header right after it (mrs_image.h), and a Reset_Handler that copies .data from flash, zeroes .bss, enables the
 * FPU and calls main. Every handler other than Reset_Handler is a weak alias of Default_Handler (a stop loop), to be
 * overridden by name. */
#include <stddef.h>
#include <stdint.h>

#include "mrs_board.h"
#include "mrs_image.h"

/* Linker script symbols: only their addresses mean anything. */
extern uint32_t _sidata[];
extern uint32_t _sdata[];
extern uint32_t _edata[];
extern uint32_t _sbss[];
extern uint32_t _ebss[];
extern uint32_t _estack[];
extern const uint8_t _mrs_build_id[];

int main(void);
void Reset_Handler(void);
void Default_Handler(void);

#define MRS_SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)

/* The X-macro lists and the tables below are laid out by hand (clang-format cannot lay out a macro of
 * macro calls). */
/* clang-format off */
/* Cortex-M exceptions, then the 82 STM32F405 interrupts (RM0090 table 61; 79 is reserved on the F405). */
#define MRS_EXCEPTIONS(X)                                                                          \
    X(NMI_Handler) X(HardFault_Handler) X(MemManage_Handler) X(BusFault_Handler) X(UsageFault_Handler) \
    X(SVC_Handler) X(DebugMon_Handler) X(PendSV_Handler) X(SysTick_Handler)
#define MRS_IRQS(X)                                                                                \
    X(WWDG_IRQHandler) X(PVD_IRQHandler) X(TAMP_STAMP_IRQHandler) X(RTC_WKUP_IRQHandler)            \
    X(FLASH_IRQHandler) X(RCC_IRQHandler) X(EXTI0_IRQHandler) X(EXTI1_IRQHandler)                  \
    X(EXTI2_IRQHandler) X(EXTI3_IRQHandler) X(EXTI4_IRQHandler) X(DMA1_Stream0_IRQHandler)         \
    X(DMA1_Stream1_IRQHandler) X(DMA1_Stream2_IRQHandler) X(DMA1_Stream3_IRQHandler)               \
    X(DMA1_Stream4_IRQHandler) X(DMA1_Stream5_IRQHandler) X(DMA1_Stream6_IRQHandler)               \
    X(ADC_IRQHandler) X(CAN1_TX_IRQHandler) X(CAN1_RX0_IRQHandler) X(CAN1_RX1_IRQHandler)          \
    X(CAN1_SCE_IRQHandler) X(EXTI9_5_IRQHandler) X(TIM1_BRK_TIM9_IRQHandler)                       \
    X(TIM1_UP_TIM10_IRQHandler) X(TIM1_TRG_COM_TIM11_IRQHandler) X(TIM1_CC_IRQHandler)             \
    X(TIM2_IRQHandler) X(TIM3_IRQHandler) X(TIM4_IRQHandler) X(I2C1_EV_IRQHandler)                 \
    X(I2C1_ER_IRQHandler) X(I2C2_EV_IRQHandler) X(I2C2_ER_IRQHandler) X(SPI1_IRQHandler)           \
    X(SPI2_IRQHandler) X(USART1_IRQHandler) X(USART2_IRQHandler) X(USART3_IRQHandler)              \
    X(EXTI15_10_IRQHandler) X(RTC_Alarm_IRQHandler) X(OTG_FS_WKUP_IRQHandler)                      \
    X(TIM8_BRK_TIM12_IRQHandler) X(TIM8_UP_TIM13_IRQHandler) X(TIM8_TRG_COM_TIM14_IRQHandler)      \
    X(TIM8_CC_IRQHandler) X(DMA1_Stream7_IRQHandler) X(FSMC_IRQHandler) X(SDIO_IRQHandler)         \
    X(TIM5_IRQHandler) X(SPI3_IRQHandler) X(UART4_IRQHandler) X(UART5_IRQHandler)                  \
    X(TIM6_DAC_IRQHandler) X(TIM7_IRQHandler) X(DMA2_Stream0_IRQHandler) X(DMA2_Stream1_IRQHandler) \
    X(DMA2_Stream2_IRQHandler) X(DMA2_Stream3_IRQHandler) X(DMA2_Stream4_IRQHandler)               \
    X(ETH_IRQHandler) X(ETH_WKUP_IRQHandler) X(CAN2_TX_IRQHandler) X(CAN2_RX0_IRQHandler)          \
    X(CAN2_RX1_IRQHandler) X(CAN2_SCE_IRQHandler) X(OTG_FS_IRQHandler) X(DMA2_Stream5_IRQHandler)  \
    X(DMA2_Stream6_IRQHandler) X(DMA2_Stream7_IRQHandler) X(USART6_IRQHandler)                     \
    X(I2C3_EV_IRQHandler) X(I2C3_ER_IRQHandler) X(OTG_HS_EP1_OUT_IRQHandler)                       \
    X(OTG_HS_EP1_IN_IRQHandler) X(OTG_HS_WKUP_IRQHandler) X(OTG_HS_IRQHandler) X(DCMI_IRQHandler)  \
    X(Reserved79_IRQHandler) X(HASH_RNG_IRQHandler) X(FPU_IRQHandler)

#define MRS_WEAK_ALIAS(name) void name(void) __attribute__((weak, alias("Default_Handler")));
MRS_EXCEPTIONS(MRS_WEAK_ALIAS)
MRS_IRQS(MRS_WEAK_ALIAS)

/* An entry is a handler, except the first (the initial stack pointer): a union keeps both without
 * converting between object and function pointers. */
typedef union {
    void (*handler)(void);
    uint32_t *stack_top;
    uintptr_t reserved;
} mrs_vector_t;

#define MRS_VECTOR(name) {.handler = name},

__attribute__((section(".isr_vector"), used)) const mrs_vector_t mrs_vector_table[16 + 82] = {
    {.stack_top = _estack},
    {.handler = Reset_Handler},
    {.handler = NMI_Handler},
    {.handler = HardFault_Handler},
    {.handler = MemManage_Handler},
    {.handler = BusFault_Handler},
    {.handler = UsageFault_Handler},
    {.reserved = 0u},
    {.reserved = 0u},
    {.reserved = 0u},
    {.reserved = 0u},
    {.handler = SVC_Handler},
    {.handler = DebugMon_Handler},
    {.reserved = 0u},
    {.handler = PendSV_Handler},
    {.handler = SysTick_Handler},
    MRS_IRQS(MRS_VECTOR)
};

/* Size and CRC are sealed into the linked image by firmware/tools/seal_image.py (the Makefile's post-link step). */
__attribute__((section(".mrs_image_header"), used)) const mrs_image_header_t mrs_image_header = {
    {'M', 'R', 'S', 'I'}, MRS_IMAGE_HEADER_VERSION, MRS_IMAGE_BOARD_ID, 0u, 0u, _mrs_build_id
};
/* clang-format on */

void Default_Handler(void)
{
    for (;;) {
    }
}

void Reset_Handler(void)
{
    /* Word counts from the addresses: no comparison of pointers into different objects. */
    const size_t data_words = ((uintptr_t)_edata - (uintptr_t)_sdata) / sizeof(uint32_t);
    const size_t bss_words = ((uintptr_t)_ebss - (uintptr_t)_sbss) / sizeof(uint32_t);
    size_t i;
    mrs_board_boot_timer_start(); /* first: main times its boot from the reset vector (register writes only) */
    for (i = 0u; i < data_words; i++) {
        _sdata[i] = _sidata[i];
    }
    for (i = 0u; i < bss_words; i++) {
        _sbss[i] = 0u;
    }
    /* CP10 and CP11 full access: the FPU, before any floating-point instruction. */
    MRS_SCB_CPACR |= (0xFu << 20);
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    (void)main();
    for (;;) {
    }
}
