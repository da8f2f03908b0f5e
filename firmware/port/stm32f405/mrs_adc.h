/* ADC1 for the coil current: the current-sense amplifier on PA0 (channel 0), 12 bits, one software-started
 * conversion per control step; and the H-bridge supply through a 49k/1k divider on PA1 (channel 1), 0-165 V.
 * Bidirectional sense: MRS_ADC_ZERO_V at 0 A, MRS_ADC_V_PER_A (a 10 mOhm shunt and a gain-20 amplifier), 3.3 V
 * reference: +-8.25 A full scale, above the coil's 5.5 A. A conversion that
 * does not finish within a bounded wait reads as NaN, which the core flags as MRS_FAULT_CURRENT (QEMU's ADC
 * model never raises EOC: under QEMU the bench's coil current comes over CAN instead). */
#ifndef MRS_ADC_H
#define MRS_ADC_H

#include <stdint.h>

#include "mrs_periph.h"

#define MRS_ADC_VREF_V 3.3f
#define MRS_ADC_FULL_SCALE 4095.0f
#define MRS_ADC_ZERO_V 1.65f
#define MRS_ADC_V_PER_A 0.2f
#define MRS_ADC_CH_COIL 0u
#define MRS_ADC_CH_VBUS 1u
#define MRS_ADC_VBUS_DIVIDER 50.0f /* bus volts per volt at the pin */
#define MRS_ADC_WAIT_SPINS 2000u   /* a conversion takes ~0.5 us at 21 MHz ADC clock; this is ~50 us */

/* 12-bit right-aligned, one channel per conversion (channel 0 selected), 84-cycle sampling, ADC on. */
void mrs_adc_start(mrs_adc_regs_t *adc);
/* The channel the next conversion reads (MRS_ADC_CH_*). */
void mrs_adc_select(mrs_adc_regs_t *adc, uint32_t channel);
/* One conversion: 1 and the raw value, or 0 when it did not finish within `wait_spins` status reads. */
int mrs_adc_convert(mrs_adc_regs_t *adc, uint32_t wait_spins, uint16_t *raw);
/* The coil current of a raw reading (A). */
float mrs_adc_coil_current_A(uint16_t raw);
/* One conversion as a coil current: NaN when it failed. */
float mrs_adc_read_coil_current_A(mrs_adc_regs_t *adc, uint32_t wait_spins);
/* The bus voltage of a raw reading (V). */
float mrs_adc_bus_voltage_V(uint16_t raw);
/* One conversion of channel 1 as the bus voltage: NaN when it failed (the core then flags MRS_FAULT_SUPPLY and
 * keeps CUR_VBUS_V). */
float mrs_adc_read_bus_voltage_V(mrs_adc_regs_t *adc, uint32_t wait_spins);

#endif
