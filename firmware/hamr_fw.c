/* hamr_fw.c - the firmware's tick, independent of where it runs (see hamr_hal.h). */
#include "hamr_fw.h"
#include "hamr_hal.h"

hamr_ctrl_t hamr_fw_ctrl;

void hamr_fw_init(void)
{
    hal_init();
    hamr_ctrl_init(&hamr_fw_ctrl);
}

void hamr_fw_tick(void)
{
    uint16_t vm[HAMR_N_CHANNELS], v[HAMR_N_CHANNELS], dac[HAMR_N_CHANNELS];
    uint32_t missed = hal_missed_ticks();
    if (missed != 0u) { hamr_ctrl_missed(&hamr_fw_ctrl, missed); }
    hal_adc_read(vm, v);
    hamr_ctrl_step(&hamr_fw_ctrl, vm, v, dac);
    hal_dac_write(dac);
}
