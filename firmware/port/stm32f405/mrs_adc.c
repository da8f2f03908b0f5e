#include "mrs_adc.h"

#include <math.h>
#include <stddef.h>

#define SMP_84_CYCLES 4u
#define SMP_BITS 3u /* per channel in SMPR2 */
#define RAW_MASK 0xFFFu
#define CHANNEL_MASK 0x1Fu

void mrs_adc_start(mrs_adc_regs_t *adc)
{
    if (adc == NULL) {
        return;
    }
    adc->CR1 = 0u;                                            /* 12 bits, no scan */
    adc->SMPR2 = SMP_84_CYCLES | (SMP_84_CYCLES << SMP_BITS); /* channels 0 and 1 */
    adc->SQR1 = 0u;                                           /* one conversion */
    adc->SQR3 = 0u;                                           /* channel 0 first */
    adc->CR2 = MRS_ADC_CR2_ADON;                              /* right-aligned, single, software start */
}

void mrs_adc_select(mrs_adc_regs_t *adc, uint32_t channel)
{
    if (adc != NULL) {
        adc->SQR3 = channel & CHANNEL_MASK; /* the first (and only) conversion of the sequence */
    }
}

int mrs_adc_convert(mrs_adc_regs_t *adc, uint32_t wait_spins, uint16_t *raw)
{
    uint32_t spins;
    if (adc == NULL || raw == NULL || (adc->CR2 & MRS_ADC_CR2_ADON) == 0u) {
        return 0;
    }
    (void)adc->DR; /* a late result of an earlier conversion: reading DR clears its EOC */
    adc->CR2 |= MRS_ADC_CR2_SWSTART;
    for (spins = 0u; spins < wait_spins; spins++) {
        if ((adc->SR & MRS_ADC_SR_EOC) != 0u) {
            *raw = (uint16_t)(adc->DR & RAW_MASK); /* reading DR clears EOC */
            return 1;
        }
    }
    return 0;
}

float mrs_adc_coil_current_A(uint16_t raw)
{
    const float volts = (float)(raw & RAW_MASK) * (MRS_ADC_VREF_V / MRS_ADC_FULL_SCALE);
    return (volts - MRS_ADC_ZERO_V) / MRS_ADC_V_PER_A;
}

float mrs_adc_read_coil_current_A(mrs_adc_regs_t *adc, uint32_t wait_spins)
{
    uint16_t raw = 0u;
    mrs_adc_select(adc, MRS_ADC_CH_COIL);
    if (!mrs_adc_convert(adc, wait_spins, &raw)) {
        return NAN;
    }
    return mrs_adc_coil_current_A(raw);
}

float mrs_adc_bus_voltage_V(uint16_t raw)
{
    return (float)(raw & RAW_MASK) * (MRS_ADC_VREF_V / MRS_ADC_FULL_SCALE) * MRS_ADC_VBUS_DIVIDER;
}

float mrs_adc_read_bus_voltage_V(mrs_adc_regs_t *adc, uint32_t wait_spins)
{
    uint16_t raw = 0u;
    mrs_adc_select(adc, MRS_ADC_CH_VBUS);
    if (!mrs_adc_convert(adc, wait_spins, &raw)) {
        return NAN;
    }
    return mrs_adc_bus_voltage_V(raw);
}
