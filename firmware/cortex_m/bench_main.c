/* Instruction count of one control tick on an emulated Cortex-M (see systick.h).
   Runs the core on synthetic ADC samples and prints emulated instructions per tick. */
#include <stdio.h>
#include "hamr_ctrl.h"
#include "systick.h"

#ifndef BENCH_TICKS
#define BENCH_TICKS 500u
#endif

int main(void)
{
    /* static: the core and the samples stay off the stack */
    static hamr_ctrl_t ctrl;
    static uint16_t vm[BENCH_TICKS][HAMR_N_CHANNELS];
    static uint16_t v[BENCH_TICKS][HAMR_N_CHANNELS];
    static uint16_t dac[HAMR_N_CHANNELS];
    uint32_t k;
    uint32_t c;
    uint32_t t0;
    uint32_t t1;
    uint32_t base;
    uint64_t counts = 0u;
    uint32_t s = 1u;
    for (k = 0u; k < BENCH_TICKS; ++k) {
        for (c = 0u; c < HAMR_N_CHANNELS; ++c) {
            s = (s * 1664525u) + 1013904223u;
            vm[k][c] = (uint16_t)(1700u + (s >> 22));
            v[k][c] = (uint16_t)(1700u + ((s >> 12) & 0x3FFu));
        }
    }
    hamr_ctrl_init(&ctrl);
    (void)hamr_ctrl_command(&ctrl, 0u, 1u);
    hamr_ctrl_step(&ctrl, vm[0], v[0], dac);   /* warm up, enable */
    systick_start();
    /* SysTick is 24 bits: time each tick on its own (far below 2^24 counts) and sum;
       the cost of the two reads alone is measured and taken off. */
    t0 = systick_now();
    t1 = systick_now();
    base = (t0 - t1) & 0x00FFFFFFu;
    for (k = 0u; k < BENCH_TICKS; ++k) {
        t0 = systick_now();
        hamr_ctrl_step(&ctrl, vm[k], v[k], dac);
        t1 = systick_now();
        const uint32_t d = ((t0 - t1) & 0x00FFFFFFu) - base;
        counts += (uint64_t)d;
    }
    (void)printf("ticks %lu systick_counts %lu instructions_per_tick %lu dac0 %u\n",
                 (unsigned long)BENCH_TICKS, (unsigned long)counts,
                 (unsigned long)(((counts * 40u) / 64u) / BENCH_TICKS), (unsigned)dac[0]);
    return 0;
}
