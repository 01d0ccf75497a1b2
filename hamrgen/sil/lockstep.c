/*
 * lockstep.c - software-in-the-loop inner loop: B robots, each a plant and a firmware core,
 * stepped tick by tick in native code (sil/lockstep.py builds and calls it).
 *
 * It knows neither the plant nor the firmware: both come in as function pointers (a batched
 * plant tick, a batched core step, a telemetry read), the plant's state layout as column
 * indices. Per tick k, for every robot (the timing of sil/plant.py):
 *   1. the firmware reads the ADC sample of t_k (stuck channels replaced by their value);
 *   2. it answers with N_CH DAC counts (unless the tick is dropped: the DAC holds), or the
 *      experiment overrides them (open-loop drive);
 *   3. the plant integrates over [t_k, t_k+1) with the amplifier command
 *      clip(count * dac_lsb, v_min, v_max);
 *   4. the ADCs sample V^m and V: round_half_up((V + offset + noise_std * n) / adc_lsb),
 *      clipped to [0, adc_max], n the pre-drawn standard normal of this tick.
 * Steps 3 and 4 are exchange.h's, shared with the whole robot's loop: the same double
 * operations, in the same order, as plant/electronics.py, so a run here equals the
 * step-by-step Python run bit for bit (tested).
 */
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "exchange.h"   /* dac_volts, adc_count */

/* N_CH and N_LEGS come from hamrgen/robot/shape.py: lockstep.py prepends their #defines to this source. */
#if !defined(N_CH) || !defined(N_LEGS)
#error "compile through hamrgen.sil.lockstep"
#endif

typedef int (*plant_tick_fn)(int n, const double *x, const double *u, const double *p, double *out);
typedef void (*core_step_fn)(uint32_t n, void *c, const uint16_t *vm, const uint16_t *v,
                             uint16_t *dac);
typedef int (*core_tel_fn)(const void *c, void *t);  /* 0: a consistent snapshot */

typedef struct {
    int32_t n_robots;
    int32_t n_states;              /* per transmission */
    int32_t col_vm[2], col_v[2], col_q[2];
    uint32_t core_size, tel_size;  /* bytes per core instance / telemetry record */
    const double *dac_lsb_V, *v_min_V, *v_max_V, *adc_lsb_V;   /* (B) */
    const int32_t *dac_max, *adc_max;                          /* (B) */
    const double *offset_vm_V, *offset_v_V, *noise_vm_V, *noise_v_V;  /* (B, N_CH) */
} sil_spec_t;

typedef struct {
    plant_tick_fn tick;
    core_step_fn step;
    core_tel_fn telemetry;
} sil_fns_t;

/*
 * Run n_ticks. x, xtmp: plant state (N_LEGS B, n_states) and scratch; params (N_LEGS B,
 * n_params); noise (n_ticks, 2, B, N_CH) or NULL; vm, v: the current ADC sample (B, N_CH),
 * updated; dac_held (B, N_CH): the DAC output, updated; dac_override (n_ticks, B, N_CH) or
 * NULL, -1 = the firmware's; stuck_vm, stuck_v (B, N_CH) or NULL, -1 = live; drop: 1 = the
 * firmware is not stepped (dropped ticks). Records (n_ticks, B, N_CH): what the firmware
 * read, its output, the applied DAC, the true deflections; rec_tel (n_ticks, B, tel_size).
 * ubuf (N_LEGS B, 2).
 * Returns 0, 1 if the plant failed, 2 if the firmware wrote a count above the DAC range,
 * 3 if a telemetry snapshot failed.
 */
int sil_run(const sil_spec_t *s, const sil_fns_t *f, int32_t n_ticks, double *x, double *xtmp,
            const double *params, const double *noise, uint8_t *cores, uint16_t *vm,
            uint16_t *v, uint16_t *dac_held, const int32_t *dac_override,
            const int32_t *stuck_vm, const int32_t *stuck_v, int32_t drop,
            uint16_t *rec_vm, uint16_t *rec_v, uint16_t *rec_fw, uint16_t *rec_dac,
            double *rec_q, uint8_t *rec_tel, double *ubuf)
{
    const int32_t B = s->n_robots, ns = s->n_states, nch = B * N_CH;
    int32_t k, i;
    size_t state_bytes = (size_t)(B * N_LEGS * ns) * sizeof(double);
    for (k = 0; k < n_ticks; ++k) {
        uint16_t *rvm = rec_vm + (size_t)k * (size_t)nch, *rv = rec_v + (size_t)k * (size_t)nch;
        uint16_t *fw = rec_fw + (size_t)k * (size_t)nch, *dac = rec_dac + (size_t)k * (size_t)nch;
        double *q = rec_q + (size_t)k * (size_t)nch;
        for (i = 0; i < nch; ++i) {
            int32_t row = i / 2, a = i % 2;
            rvm[i] = (stuck_vm && stuck_vm[i] >= 0) ? (uint16_t)stuck_vm[i] : vm[i];
            rv[i] = (stuck_v && stuck_v[i] >= 0) ? (uint16_t)stuck_v[i] : v[i];
            q[i] = x[row * ns + s->col_q[a]];
        }
        if (drop) {
            memcpy(fw, dac_held, (size_t)nch * sizeof(uint16_t));
        } else {
            f->step((uint32_t)B, cores, rvm, rv, fw);
        }
        for (i = 0; i < B; ++i) {
            /* no tick runs concurrently here: a failed snapshot is a broken core */
            if (f->telemetry(cores + (size_t)i * s->core_size,
                             rec_tel + ((size_t)k * (size_t)B + (size_t)i) * s->tel_size) != 0) {
                return 3;
            }
        }
        for (i = 0; i < nch; ++i) {
            int32_t b = i / N_CH;
            int32_t o = dac_override ? dac_override[(size_t)k * (size_t)nch + (size_t)i] : -1;
            if (o < 0 && (int32_t)fw[i] > s->dac_max[b]) { return 2; }
            dac[i] = (o >= 0) ? (uint16_t)o : fw[i];
            dac_held[i] = dac[i];
            ubuf[i] = dac_volts(dac[i], s->dac_lsb_V[b], s->v_min_V[b], s->v_max_V[b]);
        }
        if (f->tick(B * N_LEGS, x, ubuf, params, xtmp)) { return 1; }
        memcpy(x, xtmp, state_bytes);
        adc_sample_rows(B, N_CH, ns, s->col_vm, s->col_v, x, s->offset_vm_V, s->offset_v_V,
                        s->noise_vm_V, s->noise_v_V,
                        noise ? noise + (size_t)k * 2u * (size_t)nch : NULL, s->adc_lsb_V,
                        s->adc_max, vm, v);
    }
    return 0;
}
