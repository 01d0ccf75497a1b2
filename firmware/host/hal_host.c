/* hal_host.c - host HAL for software-in-the-loop: the harness sets the ADC counts and
   reads the DAC counts around each hamr_fw_tick(). */
#include "hamr_hal.h"

static uint16_t adc_vm[HAMR_N_CHANNELS];
static uint16_t adc_v[HAMR_N_CHANNELS];
static uint16_t dac_out[HAMR_N_CHANNELS];
static uint32_t missed_ticks;

void hal_host_set_adc(const uint16_t vm[HAMR_N_CHANNELS], const uint16_t v[HAMR_N_CHANNELS]);
void hal_host_get_dac(uint16_t dac[HAMR_N_CHANNELS]);
void hal_host_set_missed(uint32_t n);

void hal_init(void)
{
    uint32_t i;
    for (i = 0u; i < HAMR_N_CHANNELS; ++i) { adc_vm[i] = 0u; adc_v[i] = 0u; dac_out[i] = 0u; }
}

void hal_adc_read(uint16_t vm[HAMR_N_CHANNELS], uint16_t v[HAMR_N_CHANNELS])
{
    uint32_t i;
    for (i = 0u; i < HAMR_N_CHANNELS; ++i) { vm[i] = adc_vm[i]; v[i] = adc_v[i]; }
}

void hal_dac_write(const uint16_t dac[HAMR_N_CHANNELS])
{
    uint32_t i;
    for (i = 0u; i < HAMR_N_CHANNELS; ++i) { dac_out[i] = dac[i]; }
}

void hal_wait_tick(void) {}

uint32_t hal_missed_ticks(void)
{
    uint32_t n = missed_ticks;
    missed_ticks = 0u;
    return n;
}

void hal_host_set_missed(uint32_t n) { missed_ticks = n; }

void hal_host_set_adc(const uint16_t vm[HAMR_N_CHANNELS], const uint16_t v[HAMR_N_CHANNELS])
{
    uint32_t i;
    for (i = 0u; i < HAMR_N_CHANNELS; ++i) { adc_vm[i] = vm[i]; adc_v[i] = v[i]; }
}

void hal_host_get_dac(uint16_t dac[HAMR_N_CHANNELS])
{
    uint32_t i;
    for (i = 0u; i < HAMR_N_CHANNELS; ++i) { dac[i] = dac_out[i]; }
}
