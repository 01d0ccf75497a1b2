/* replay.c - replay a recorded SIL input stream through the core (sanitizer runs).
 *
 * stdin: records of 36 bytes, one per tick: uint8 op (0 step, 1 dropped tick: the next
 * step is told with hamr_ctrl_missed, as hamr_fw.c does; 2 command then step), uint8 ref, uint8 enable, uint8 unused, uint16 vm[8], uint16 v[8] (host
 * byte order). stdout: uint16 dac[8] per stepped tick. Exit 0, or 1 on a bad record. */
#include <stdio.h>
#include <string.h>
#include "hamr_ctrl.h"

static hamr_ctrl_t ctrl;

int main(void)
{
    unsigned char rec[36];
    uint16_t vm[8], v[8], dac[8];
    unsigned long ticks = 0;
    uint32_t missed = 0;
    hamr_ctrl_init(&ctrl);
    while (fread(rec, 1, sizeof rec, stdin) == sizeof rec) {
        if (rec[0] > 2u) { return 1; }
        if (rec[0] == 1u) { ++missed; continue; }
        if (missed != 0u) { hamr_ctrl_missed(&ctrl, missed); missed = 0; }
        if (rec[0] == 2u && hamr_ctrl_command(&ctrl, rec[1], rec[2]) != 0) { return 1; }
        memcpy(vm, rec + 4, sizeof vm);
        memcpy(v, rec + 20, sizeof v);
        hamr_ctrl_step(&ctrl, vm, v, dac);
        if (fwrite(dac, sizeof dac, 1, stdout) != 1) { return 1; }
        ++ticks;
    }
    fprintf(stderr, "replayed %lu ticks\n", ticks);
    return 0;
}
