/*
 * hamr_hal.h - the hardware interface the firmware core plugs into.
 *
 * A target provides these five functions (hal_host.c for software-in-the-loop; on the
 * robot, the board's own); hamr_fw.c runs one tick over them. The emulated Cortex-M
 * benchmark (cortex_m/bench_main.c) has no HAL: it calls hamr_ctrl_step directly.
 * Channel order: FL.swing, FL.lift, FR.swing, FR.lift, RL.swing, RL.lift, RR.swing, RR.lift.
 */
#ifndef HAMR_HAL_H
#define HAMR_HAL_H

#include <stdint.h>

void hal_init(void);
/* Raw ADC counts of V^m (amplifier side of the shunt) and V (actuator side), sampled
   together at the start of the tick. */
void hal_adc_read(uint16_t vm[8], uint16_t v[8]);
/* DAC counts for the 8 drive channels, held until the next write. */
void hal_dac_write(const uint16_t dac[8]);
/* Block until the next control tick. */
void hal_wait_tick(void);
/* Control ticks that passed unserved since the previous call (timer overruns), 0 normally. */
uint32_t hal_missed_ticks(void);

#endif
