/*
 * hamr_hal.h - the hardware interface the firmware (hamr_fw.c) runs the core over.
 *
 * A target provides these five functions: hal_host.c is the host version for
 * software-in-the-loop; on the robot, the board's own. The emulated Cortex-M benchmark
 * (cortex_m/bench_main.c) has no HAL: it calls hamr_ctrl_step directly.
 * Channel order: FL.swing, FL.lift, FR.swing, FR.lift, RL.swing, RL.lift, RR.swing, RR.lift.
 * All five are called from the tick (hamr_fw_tick) except hal_init (hamr_fw_init).
 */
#ifndef HAMR_HAL_H
#define HAMR_HAL_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** @brief Bring up ADCs, DACs and the tick timer. Context: before the tick starts. */
void hal_init(void);
/** @brief Raw ADC counts of V^m (amplifier side of the shunt) and V (actuator side),
 *  sampled together at the start of the tick.
 *  @param[out] vm 8 counts  @param[out] v 8 counts. Any uint16_t is safe (the core
 *  saturates counts above its ADC full scale and counts them). Context: tick. */
void hal_adc_read(uint16_t vm[8], uint16_t v[8]);
/** @brief DAC counts for the 8 drive channels, held until the next write.
 *  @param[in] dac 8 counts. Context: tick. */
void hal_dac_write(const uint16_t dac[8]);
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
