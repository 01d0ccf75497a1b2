/*
 * hamr_hal.h - the hardware interface the firmware (hamr_fw.c) runs the core over.
 *
 * A target provides these five functions: hal_host.c is the host version for
 * software-in-the-loop; on the robot, the board's own. The emulated Cortex-M benchmark
 * (cortex_m/bench_main.c) has no HAL: it calls hamr_ctrl_step directly.
 * Channels: HAMR_N_CHANNELS of them (the generated hamr_ctrl.h, from hamrgen/robot/shape.py),
 * in the order FL.swing, FL.lift, FR.swing, FR.lift, RL.swing, RL.lift, RR.swing, RR.lift.
 * All five are called from the tick (hamr_fw_tick) except hal_init (hamr_fw_init).
 */
#ifndef HAMR_HAL_H
#define HAMR_HAL_H

#include <stdint.h>
#include "hamr_ctrl.h"   /* HAMR_N_CHANNELS */

#ifdef __cplusplus
extern "C" {
#endif

/** @brief Bring up ADCs, DACs and the tick timer. Context: before the tick starts. */
void hal_init(void);
/** @brief Raw ADC counts of V^m (amplifier side of the shunt) and V (actuator side),
 *  sampled together at the start of the tick.
 *  @param[out] vm HAMR_N_CHANNELS counts  @param[out] v HAMR_N_CHANNELS counts. Any
 *  uint16_t is safe (the core saturates counts above its ADC full scale and counts them).
 *  Context: tick. */
void hal_adc_read(uint16_t vm[HAMR_N_CHANNELS], uint16_t v[HAMR_N_CHANNELS]);
/** @brief DAC counts for the HAMR_N_CHANNELS drive channels, held until the next write.
 *  @param[in] dac HAMR_N_CHANNELS counts. Context: tick. */
void hal_dac_write(const uint16_t dac[HAMR_N_CHANNELS]);
/** @brief Block until the next control tick (a polled loop; a timer ISR does not need it). */
void hal_wait_tick(void);
/** @brief Control ticks that passed unserved since the previous call (timer overruns), 0
 *  normally. Context: tick (hamr_fw_tick), which passes it to hamr_ctrl_missed; e.g. from
 *  a free-running timer: (now - last) / period - 1, with last kept by the tick. */
uint32_t hal_missed_ticks(void);

#ifdef __cplusplus
}
#endif

#endif
