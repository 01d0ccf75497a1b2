/*
 * whole_lockstep.c - software-in-the-loop inner loop for the whole robot: one plant (MuJoCo
 * body + four transmissions) and one firmware core, stepped tick by tick in native code
 * (whole/lockstep.py builds and calls it).
 *
 * It knows neither the plant nor the firmware: both come in as function pointers with an
 * opaque context each (the plant's tick and record, plant/whole_robot_native.c; the core's
 * batched step and telemetry read). Per tick k (the rig lockstep's timing, sil/lockstep.c):
 *   1. the firmware reads the ADC sample of t_k;
 *   2. it answers with N_CH DAC counts, or the experiment overrides them (open-loop drive);
 *   3. the plant integrates over [t_k, t_k+1) with the amplifier command
 *      clip(count * dac_lsb, v_min, v_max);
 *   4. the state at t_k+1 is recorded, and the ADCs sample V^m and V from that record:
 *      round_half_up((V + offset + noise_std * n) / adc_lsb), clipped to [0, adc_max], n
 *      the pre-drawn standard normal of this tick;
 *   5. a channel past its hard stop (|q| > stop) for more than stop_ticks consecutive
 *      records fails the run.
 * Steps 3 and 4's conversions are exchange.h's (hamrgen/plant/), shared with the rig's loops:
 * the same double operations, in the same order, as WholeRobotPlant.step and
 * plant/electronics.py, so a run here equals the step-by-step Python run bit for bit (tested).
 */
#define _POSIX_C_SOURCE 199309L  /* clock_gettime */
#include <math.h>
#include <stdint.h>
#include <string.h>
#include <time.h>
#include "exchange.h"   /* dac_volts, adc_count */

/* N_CH comes from hamrgen/robot/shape.py, the record's columns REC_* from
   WholeRobotPlant.RECORD_LAYOUT: lockstep.py prepends their #defines to this source. */
#if !defined(N_CH) || !defined(REC_QPOS)
#error "compile through hamrgen.whole.lockstep"
#endif

typedef int (*plant_tick_fn)(void *ctx, const double *u);
typedef int (*plant_record_fn)(void *ctx, double *rec);
typedef void (*core_step_fn)(uint32_t n, void *c, const uint16_t *vm, const uint16_t *v,
                             uint16_t *dac);
typedef int (*core_tel_fn)(const void *c, void *t);  /* 0: a consistent snapshot */

typedef struct {
    plant_tick_fn tick;
    plant_record_fn record;
    void *plant;
    core_step_fn step;
    core_tel_fn telemetry;
    void *core;
    int32_t record_size;           /* doubles per record */
    uint32_t tel_size;             /* bytes per telemetry record */
    double dac_lsb_V, v_min_V, v_max_V, adc_lsb_V;
    int32_t dac_max, adc_max;
    double offset_vm_V[N_CH], offset_v_V[N_CH], noise_vm_V[N_CH], noise_v_V[N_CH];
    double stop_m[N_CH];
    int32_t stop_ticks;
    double *timers;   /* NULL, or 4 thread-CPU-time accumulators, s: firmware (step + telemetry),
                         plant tick, plant record, whole loop */
} wl_spec_t;

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* failure codes (whole_lockstep.py); plant tick codes come back as 10 + code */
#define WL_OK 0
#define WL_RECORD_FAILED 1
#define WL_DAC_RANGE 2
#define WL_TELEMETRY 3
#define WL_HARD_STOP 4
#define WL_PLANT 10

/*
 * Run n_ticks. noise (n_ticks, 2, N_CH) or NULL; vm, v: the current ADC sample (N_CH),
 * updated; dac_held (N_CH): the last DAC output, updated; dac_override (n_ticks, N_CH) or
 * NULL, -1 = the firmware's; stop_run (N_CH): consecutive records past each hard stop,
 * carried between runs.
 * rec (n_ticks + 1, record_size): row 0 is recorded here (the state at the first tick),
 * row k + 1 after tick k. Records (n_ticks, N_CH): what the firmware read, its output, the
 * applied DAC; rec_tel (n_ticks, tel_size). On a failure, *fail_tick is the tick and
 * *fail_channel the channel (hard stop). Returns a WL_* code.
 */
int wl_run(const wl_spec_t *s, int32_t n_ticks, const double *noise, uint16_t *vm, uint16_t *v,
           uint16_t *dac_held, const int32_t *dac_override, int32_t *stop_run, double *rec,
           uint16_t *rec_vm, uint16_t *rec_v, uint16_t *rec_fw, uint16_t *rec_dac,
           uint8_t *rec_tel, int32_t *fail_tick, int32_t *fail_channel)
{
    const size_t nr = (size_t)s->record_size;
    int32_t k, i;
    double u[N_CH];
    double *tm = s->timers, t_start = tm ? now_s() : 0.0, t0 = 0.0, t1;
    *fail_tick = -1;
    *fail_channel = -1;
    if (s->record(s->plant, rec) != 0) { return WL_RECORD_FAILED; }
    for (k = 0; k < n_ticks; ++k) {
        const size_t o = (size_t)k * N_CH;
        uint16_t *fw = rec_fw + o, *dac = rec_dac + o;
        double *next = rec + (size_t)(k + 1) * nr;
        int rc;
        *fail_tick = k;
        memcpy(rec_vm + o, vm, N_CH * sizeof(uint16_t));
        memcpy(rec_v + o, v, N_CH * sizeof(uint16_t));
        if (tm) { t0 = now_s(); }
        s->step(1u, s->core, vm, v, fw);
        /* no tick runs concurrently here: a failed snapshot is a broken core */
        if (s->telemetry(s->core, rec_tel + (size_t)k * s->tel_size) != 0) { return WL_TELEMETRY; }
        if (tm) { t1 = now_s(); tm[0] += t1 - t0; }
        for (i = 0; i < N_CH; ++i) {
            int32_t ov = dac_override ? dac_override[o + (size_t)i] : -1;
            if (ov < 0 && (int32_t)fw[i] > s->dac_max) { *fail_channel = i; return WL_DAC_RANGE; }
            dac[i] = (ov >= 0) ? (uint16_t)ov : fw[i];
            dac_held[i] = dac[i];
            u[i] = dac_volts(dac[i], s->dac_lsb_V, s->v_min_V, s->v_max_V);
        }
        if (tm) { t0 = now_s(); }
        rc = s->tick(s->plant, u);
        if (rc != 0) { return WL_PLANT + rc; }
        if (tm) { t1 = now_s(); tm[1] += t1 - t0; t0 = t1; }
        if (s->record(s->plant, next) != 0) { return WL_RECORD_FAILED; }
        if (tm) { tm[2] += now_s() - t0; }
        for (i = 0; i < N_CH; ++i) {
            const double *nk = noise ? noise + (size_t)k * 2u * N_CH : NULL;
            vm[i] = adc_count(next[REC_VM_V + i], s->offset_vm_V[i], s->noise_vm_V[i],
                              nk ? nk + i : NULL, s->adc_lsb_V, s->adc_max);
            v[i] = adc_count(next[REC_V_V + i], s->offset_v_V[i], s->noise_v_V[i],
                             nk ? nk + N_CH + i : NULL, s->adc_lsb_V, s->adc_max);
            stop_run[i] = (fabs(next[REC_Q_M + i]) > s->stop_m[i]) ? stop_run[i] + 1 : 0;
        }
        for (i = 0; i < N_CH; ++i) {
            if (stop_run[i] > s->stop_ticks) { *fail_channel = i; return WL_HARD_STOP; }
        }
    }
    *fail_tick = -1;
    if (tm) { tm[3] += now_s() - t_start; }
    return WL_OK;
}
