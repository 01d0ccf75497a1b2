/* hamr_fw.c - the firmware's tick, independent of where it runs (see hamr_hal.h). */
#include "hamr_fw.h"
#include "hamr_hal.h"

/* The one core; other contexts reach it only through the functions below. */
static hamr_ctrl_t hamr_fw_ctrl;

void hamr_fw_init(void)
{
    hal_init();
    hamr_ctrl_init(&hamr_fw_ctrl);
}

void hamr_fw_tick(void)
{
    uint16_t vm[HAMR_N_CHANNELS];
    uint16_t v[HAMR_N_CHANNELS];
    uint16_t dac[HAMR_N_CHANNELS];
    /* the tick is the only reporter of missed ticks here: a single writer */
    uint32_t missed = hal_missed_ticks();
    if (missed != 0u) { hamr_ctrl_missed(&hamr_fw_ctrl, missed); }
    hal_adc_read(vm, v);
    hamr_ctrl_step(&hamr_fw_ctrl, vm, v, dac);
    hal_dac_write(dac);
}

int hamr_fw_command(uint8_t ref, uint8_t enable)
{
    return hamr_ctrl_command(&hamr_fw_ctrl, ref, enable);
}

void hamr_fw_integral(uint8_t enable)
{
    hamr_ctrl_integral(&hamr_fw_ctrl, enable);
}

int hamr_fw_telemetry(hamr_telemetry_t *t)
{
    return hamr_ctrl_telemetry(&hamr_fw_ctrl, t);
}
