/* Host check of the generated core: many ticks of pseudo-random, rail and alternating
   ADC inputs with reference and enable changes; the DAC output must stay in range.
   Built with -fsanitize=address,undefined by `make sanitize`, it must run cleanly. */
#include <stdio.h>
#include <stdlib.h>
#include "hamr_ctrl.h"

static hamr_ctrl_t ctrl;

static uint32_t lcg(uint32_t *s)
{
    *s = *s * 1664525u + 1013904223u;
    return *s >> 8;
}

int main(int argc, char **argv)
{
    uint32_t seed = 12345u, k, c;
    uint32_t ticks = (argc > 1) ? (uint32_t)strtoul(argv[1], NULL, 10) : 200000u;
    uint16_t vm[HAMR_N_CHANNELS], v[HAMR_N_CHANNELS], dac[HAMR_N_CHANNELS];
    hamr_ctrl_init(&ctrl);
    for (k = 0; k < ticks; ++k) {
        if (k % 5000u == 10u) {
            (void)hamr_ctrl_command(&ctrl, (uint8_t)(lcg(&seed) % HAMR_N_REFS), (uint8_t)(k % 3u != 0u));
        }
        for (c = 0; c < HAMR_N_CHANNELS; ++c) {
            uint32_t mode = (k / 1000u) % 3u;
            if (mode == 0u) {
                vm[c] = (uint16_t)(lcg(&seed) % 4096u);
                v[c] = (uint16_t)(lcg(&seed) % 4096u);
            } else if (mode == 1u) {
                vm[c] = (uint16_t)(((k + c) & 1u) ? 4095u : 0u);
                v[c] = (uint16_t)(4095u - vm[c]);
            } else {
                vm[c] = (uint16_t)(1843u + lcg(&seed) % 64u);
                v[c] = (uint16_t)(1843u + lcg(&seed) % 64u);
            }
        }
        hamr_ctrl_step(&ctrl, vm, v, dac);
        for (c = 0; c < HAMR_N_CHANNELS; ++c) {
            if (dac[c] > 4095u) {
                printf("DAC out of range at tick %lu\n", (unsigned long)k);
                return 1;
            }
        }
    }
    printf("ok %lu ticks\n", (unsigned long)ticks);
    return 0;
}
