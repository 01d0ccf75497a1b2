/* hamr_fw.h - one control tick over the HAL: read ADCs, step the core, write DACs. */
#ifndef HAMR_FW_H
#define HAMR_FW_H

#include "hamr_ctrl.h"

extern hamr_ctrl_t hamr_fw_ctrl;   /* the statically allocated core */

void hamr_fw_init(void);
void hamr_fw_tick(void);

#endif
