/*
 * hal_qemu.h - the HAL of hamr_hal.h on QEMU mps2-an385/an386, and what the skeleton
 * reads of it. QEMU models no ADC and no DAC: the ADC counts come from a table linked into
 * the image (adc_table.c: recorded counts, replayed in a loop, one row per timer period),
 * the DAC counts are latched for telemetry.
 *
 * Timing: SysTick interrupts at the loop rate (HAL_QEMU_PERIOD_COUNTS of the 25 MHz
 * processor clock); CMSDK timer 1 runs free as the time base. hal_missed_ticks() compares the time of
 * the current period's start with the previous served one's, so ticks that passed while
 * an ISR overran (the pending interrupt fires once, however many periods were lost) are
 * counted exactly; reading both timers within half a period of each other suffices.
 */
#ifndef HAL_QEMU_H
#define HAL_QEMU_H

#include <stdint.h>
#include "hamr_hal.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef HAL_QEMU_LOOP_HZ
#define HAL_QEMU_LOOP_HZ 2500u
#endif
#define HAL_QEMU_PERIOD_COUNTS (25000000u / HAL_QEMU_LOOP_HZ)

/* Recorded ADC counts (adc_table.c): hal_qemu_adc_rows rows of HAMR_N_CHANNELS channels.
   The rows are reached through pointers, as the length is the linked table's (an array of
   unknown size with external linkage is what MISRA rule 8.11 rules out). */
extern const uint16_t (*const hal_qemu_adc_vm)[HAMR_N_CHANNELS];
extern const uint16_t (*const hal_qemu_adc_v)[HAMR_N_CHANNELS];
extern const uint32_t hal_qemu_adc_rows;

/* Start timer 1 and the SysTick interrupt (give SysTick its priority first). */
void hal_qemu_start(void);
/* Timer periods since hal_qemu_start() up to the current tick (1 at the first tick). */
uint32_t hal_qemu_period(void);
/* Ticks missed in total since start. */
uint32_t hal_qemu_missed_total(void);
/* The DAC counts of the last hal_dac_write(). */
void hal_qemu_dac(uint16_t dac[HAMR_N_CHANNELS]);
/* Overrun injection (tests of hal_missed_ticks): called in the tick interrupt, busy-waits
   so that the next n ticks are missed (n < 1000). */
void hal_qemu_overrun(uint32_t n);

#ifdef __cplusplus
}
#endif

#endif
