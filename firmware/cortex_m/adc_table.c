/* adc_table.c - ADC counts the QEMU skeleton replays (QEMU models no ADC; hal_qemu.h).
   This default holds one row at mid-scale, for V^m and V alike;
   `hamrgen.targets.cortex_m.link.write_adc_table` writes a table of recorded counts (a SIL
   stream) in the same form. */
#include <stdint.h>
#include "hal_qemu.h"

/* one count per channel: a row whose length is not HAMR_N_CHANNELS does not convert to
   the pointers below (incompatible pointer types, an error under -Werror) */
static const uint16_t adc_mid_row[] = {2048u, 2048u, 2048u, 2048u, 2048u, 2048u, 2048u, 2048u};
const uint32_t hal_qemu_adc_rows = 1u;
const uint16_t (*const hal_qemu_adc_vm)[HAMR_N_CHANNELS] = &adc_mid_row;
const uint16_t (*const hal_qemu_adc_v)[HAMR_N_CHANNELS] = &adc_mid_row;
