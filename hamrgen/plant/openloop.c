/*
 * openloop.c - a rig session's inner loop in native code (plant/openloop.py builds and calls
 * it): B robots under a prescribed drive, no firmware. Per tick k, for every robot:
 *   1. the ADC sample of t_k and the plant's state at t_k are recorded;
 *   2. the plant integrates over [t_k, t_k+1) with the amplifier command
 *      clip(count * dac_lsb, v_min, v_max) of the drive's DAC count;
 *   3. the ADCs sample V^m and V: round_half_up((V + offset + noise_std * n) / adc_lsb),
 *      clipped to [0, adc_max], n the pre-drawn standard normal of this tick.
 * Steps 2 and 3 are exchange.h's (dac_volts, adc_sample_rows): the same double operations, in the same order, as
 * plant/electronics.py and the SIL's loop (sil/lockstep.c), so a run here equals stepping
 * RobotPlant from Python bit for bit (tested).
 */
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "exchange.h"   /* dac_volts, adc_count */

#if !defined(N_CH) || !defined(N_LEGS)
#error "compile through hamrgen.plant.openloop"
#endif

typedef int (*plant_tick_fn)(int n, const double *x, const double *u, const double *p, double *out);

typedef struct {
    int32_t n_robots;
    int32_t n_states;              /* per transmission */
    int32_t col_vm[2], col_v[2];
    const double *dac_lsb_V, *v_min_V, *v_max_V, *adc_lsb_V;   /* (B) */
    const int32_t *adc_max;                                    /* (B) */
    const double *offset_vm_V, *offset_v_V, *noise_vm_V, *noise_v_V;  /* (B, N_CH) */
} ol_spec_t;

/*
 * Run n_ticks of dac (n_ticks, B, N_CH). x, xtmp: plant state (N_LEGS B, n_states) and
 * scratch; params (N_LEGS B, n_params); noise (n_ticks, 2, B, N_CH) or NULL; vm, v: the
 * current ADC sample (B, N_CH), updated. Records: rec_vm, rec_v (n_ticks, B, N_CH), rec_x
 * (n_ticks, N_LEGS B, n_states). ubuf (N_LEGS B, 2). Returns 0, 1 if the plant failed.
 */
int ol_run(const ol_spec_t *s, plant_tick_fn tick, int32_t n_ticks, double *x, double *xtmp,
           const double *params, const double *noise, const uint16_t *dac, uint16_t *vm,
           uint16_t *v, uint16_t *rec_vm, uint16_t *rec_v, double *rec_x, double *ubuf)
{
    const int32_t B = s->n_robots, ns = s->n_states, nch = B * N_CH;
    int32_t k, i;
    size_t state_bytes = (size_t)(B * N_LEGS * ns) * sizeof(double);
    for (k = 0; k < n_ticks; ++k) {
        const uint16_t *d = dac + (size_t)k * (size_t)nch;
        memcpy(rec_vm + (size_t)k * (size_t)nch, vm, (size_t)nch * sizeof(uint16_t));
        memcpy(rec_v + (size_t)k * (size_t)nch, v, (size_t)nch * sizeof(uint16_t));
        memcpy(rec_x + (size_t)k * (size_t)(B * N_LEGS * ns), x, state_bytes);
        for (i = 0; i < nch; ++i) {
            int32_t b = i / N_CH;
            ubuf[i] = dac_volts(d[i], s->dac_lsb_V[b], s->v_min_V[b], s->v_max_V[b]);
        }
        if (tick(B * N_LEGS, x, ubuf, params, xtmp)) { return 1; }
        memcpy(x, xtmp, state_bytes);
        adc_sample_rows(B, N_CH, ns, s->col_vm, s->col_v, x, s->offset_vm_V, s->offset_v_V,
                        s->noise_vm_V, s->noise_v_V,
                        noise ? noise + (size_t)k * 2u * (size_t)nch : NULL, s->adc_lsb_V,
                        s->adc_max, vm, v);
    }
    return 0;
}
