/* replay.c - replay a recorded SIL input stream through the core (sanitizer runs).
 *
 * stdin: records of REPLAY_REC bytes, one per tick: uint8 op (0 step, 1 dropped tick:
 * the next step is told with hamr_ctrl_missed, as hamr_fw.c does; 2 command then step),
 * uint8 ref, uint8 enable, uint8 integral (op 2: 0 on, else off), uint16
 * vm[HAMR_N_CHANNELS], uint16 v[HAMR_N_CHANNELS] (little endian; cortex_m/pil_main.c's
 * records). stdout: uint16
 * dac[HAMR_N_CHANNELS] per stepped tick. Exit 0, or 1 on a bad record. */
#include <stdio.h>
#include "hamr_ctrl.h"

#define REPLAY_VM 4u
#define REPLAY_V (REPLAY_VM + (2u * HAMR_N_CHANNELS))
#define REPLAY_REC (REPLAY_V + (2u * HAMR_N_CHANNELS))

int main(void)
{
    static hamr_ctrl_t ctrl;
    unsigned char rec[REPLAY_REC];
    uint16_t vm[HAMR_N_CHANNELS];
    uint16_t v[HAMR_N_CHANNELS];
    uint16_t dac[HAMR_N_CHANNELS];
    unsigned long ticks = 0u;
    uint32_t missed = 0u;
    uint32_t c;
    int rc = 0;
    hamr_ctrl_init(&ctrl);
    while ((rc == 0) && (fread(rec, 1u, sizeof rec, stdin) == sizeof rec)) {
        if (rec[0] > 2u) {
            rc = 1;
        } else if (rec[0] == 1u) {
            ++missed;
        } else {
            if (missed != 0u) { hamr_ctrl_missed(&ctrl, missed); missed = 0u; }
            if (rec[0] == 2u) { hamr_ctrl_integral(&ctrl, (uint8_t)((rec[3] == 0u) ? 1u : 0u)); }
            if ((rec[0] == 2u) && (hamr_ctrl_command(&ctrl, rec[1], rec[2]) != 0)) {
                rc = 1;
            } else {
                for (c = 0u; c < HAMR_N_CHANNELS; ++c) {
                    const unsigned char *pm = &rec[REPLAY_VM + (2u * c)];
                    const unsigned char *pv = &rec[REPLAY_V + (2u * c)];
                    vm[c] = (uint16_t)((uint32_t)pm[0] | ((uint32_t)pm[1] << 8));
                    v[c] = (uint16_t)((uint32_t)pv[0] | ((uint32_t)pv[1] << 8));
                }
                hamr_ctrl_step(&ctrl, vm, v, dac);
                if (fwrite(dac, sizeof dac, 1u, stdout) != 1u) { rc = 1; }
                ++ticks;
            }
        }
    }
    if (rc == 0) { (void)fprintf(stderr, "replayed %lu ticks\n", ticks); }
    return rc;
}
