/* hal_qemu.c - hamr_hal.h on QEMU mps2-an385/an386 (see hal_qemu.h). Called from the
   SysTick interrupt (hamr_fw_tick) except hal_init/hal_qemu_start (main, before the
   interrupt is enabled) and hal_qemu_dac (inside the tick ISR's snapshot). */
#include "hal_qemu.h"
#include "mps2.h"

static uint32_t last_start;    /* timer 1 value at the start of the last served period */
static uint32_t period;        /* periods since start, up to the current tick */
static uint32_t missed_total;
static uint16_t dac_latch[HAMR_N_CHANNELS];

void hal_init(void)
{
    uint32_t i;
    for (i = 0u; i < HAMR_N_CHANNELS; ++i) { dac_latch[i] = 0u; }
    period = 0u;
    missed_total = 0u;
}

void hal_qemu_start(void)
{
    MPS2_TIMER1->ctrl = 0u;
    MPS2_TIMER1->reload = 0xFFFFFFFFu;    /* free-running: wraps every 2^32 counts */
    MPS2_TIMER1->ctrl = MPS2_TIMER_EN;
    SYST_CSR = 0u;
    SYST_RVR = HAL_QEMU_PERIOD_COUNTS - 1u;   /* period = reload + 1 counts */
    SYST_CVR = 0u;
    last_start = MPS2_TIMER1->value;
    SYST_CSR = SYST_CSR_ENABLE | SYST_CSR_TICKINT | SYST_CSR_CPUCLK;
}

uint32_t hal_missed_ticks(void)
{
    /* counts since the current period began, then that instant on timer 1 (both count
       down; differences modulo 2^32 are exact across timer 1's wrap) */
    uint32_t since = (HAL_QEMU_PERIOD_COUNTS - 1u) - (SYST_CVR & 0x00FFFFFFu);
    uint32_t start = MPS2_TIMER1->value + since;
    uint32_t elapsed = last_start - start;
    uint32_t periods = (elapsed + (HAL_QEMU_PERIOD_COUNTS / 2u)) / HAL_QEMU_PERIOD_COUNTS;
    uint32_t missed = 0u;
    if (periods > 1u) { missed = periods - 1u; }
    last_start = start;
    period += (periods > 0u) ? periods : 1u;
    missed_total += missed;
    return missed;
}

void hal_adc_read(uint16_t vm[HAMR_N_CHANNELS], uint16_t v[HAMR_N_CHANNELS])
{
    uint32_t row = (period - 1u) % hal_qemu_adc_rows;
    uint32_t i;
    for (i = 0u; i < HAMR_N_CHANNELS; ++i) {
        vm[i] = hal_qemu_adc_vm[row][i];
        v[i] = hal_qemu_adc_v[row][i];
    }
}

void hal_dac_write(const uint16_t dac[HAMR_N_CHANNELS])
{
    uint32_t i;
    for (i = 0u; i < HAMR_N_CHANNELS; ++i) { dac_latch[i] = dac[i]; }
}

void hal_wait_tick(void)
{
    /* the skeleton ticks from the timer interrupt; a polled loop would wait here */
    __asm volatile ("wfi");
}

uint32_t hal_qemu_period(void) { return period; }
uint32_t hal_qemu_missed_total(void) { return missed_total; }

void hal_qemu_dac(uint16_t dac[HAMR_N_CHANNELS])
{
    uint32_t i;
    for (i = 0u; i < HAMR_N_CHANNELS; ++i) { dac[i] = dac_latch[i]; }
}

void hal_qemu_overrun(uint32_t n)
{
    /* until n + 1.5 periods after the current period began: the next n ticks pass
       unserved, the one after is served late (within its period) */
    uint32_t until = ((n + 1u) * HAL_QEMU_PERIOD_COUNTS) + (HAL_QEMU_PERIOD_COUNTS / 2u);
    while ((uint32_t)(last_start - MPS2_TIMER1->value) < until) { }
}
