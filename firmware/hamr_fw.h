/*
 * hamr_fw.h - the firmware around the generated core: one control tick over the HAL
 * (read ADCs, step the core, write DACs) and the main loop's access to the one core.
 *
 * Contexts: hamr_fw_tick() is the tick (the timer interrupt at the loop rate, or a loop
 * around hal_wait_tick()); hamr_fw_command(), hamr_fw_integral() and hamr_fw_telemetry()
 * are for the main loop (anything the tick preempts). See the generated <prefix>_ctrl.h
 * for the protocol.
 */
#ifndef HAMR_FW_H
#define HAMR_FW_H

#include "hamr_ctrl.h"

#ifdef __cplusplus
extern "C" {
#endif

/** @brief Initialise the HAL and the core. Context: before the tick is started. */
void hamr_fw_init(void);
/** @brief One control tick: report missed ticks, read the ADCs, step, write the DACs.
 *  Context: tick only. Cost: the core's step plus the HAL calls. */
void hamr_fw_tick(void);
/** @brief Command reference `ref` and enable/disable (see hamr_ctrl_command).
 *  @param[in] ref reference index  @param[in] enable 0: u_0, else drive
 *  @return 0, or -1 if ref is out of range. Context: main (single writer). */
int hamr_fw_command(uint8_t ref, uint8_t enable);
/** @brief Integral action on (non-zero, the default) or off (see hamr_ctrl_integral): off
 *  on a rig whose floor does not give way, on for the robot.
 *  @param[in] enable 0: the integrators held at zero, else they run. Context: main. */
void hamr_fw_integral(uint8_t enable);
/** @brief A consistent telemetry snapshot (see hamr_ctrl_telemetry).
 *  @param[out] t the record  @return 0, or -1 if the tick preempted every attempt.
 *  Context: main. */
int hamr_fw_telemetry(hamr_telemetry_t *t);

#ifdef __cplusplus
}
#endif

#endif
