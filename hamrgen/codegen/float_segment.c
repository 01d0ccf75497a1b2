/*
 * float_segment.c - the float loop behind the firmware core's step interface, so that the
 * SIL's native lockstep (hamrgen/sil/lockstep.c: core_step_fn, core_tel_fn) runs a rig
 * experiment's plant and float loop tick by tick in C (hamrgen/sil/float_lockstep.py).
 *
 * hamrgen.codegen.floatnative appends this file to the CasADi source of the loop's tick
 * (hamr_ftick_batch), so one library holds both. Per call of hamr_fseg_step, for every
 * (robot, leg) row, FloatLoop.step's operations in its order:
 *   1. this tick's varying inputs (the reference, the feed-forward, the learning's flags and
 *      basis) and the ADC counts as doubles are copied into the row's signals;
 *   2. the tick's statements run (hamr_ftick_batch; the first-tick form on the first call);
 *   3. its results are stored, then each carried state takes its source, in order;
 *   4. each actuator's command becomes DAC counts: floor(cmd / dac_lsb + 0.5), limited to
 *      [0, dac_max] (a NaN command sets `bad`: the caller reruns the experiment in Python).
 * Every value is a copy or the same double operation as numpy's, so the runs are the Python
 * loop's bit for bit (tests/test_floatnative.py); the file is compiled with the loop's
 * flags (-O2 -ffp-contract=off).
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

typedef struct {
    int32_t rows, legs;               /* robots x legs; legs per robot */
    int32_t n_sig, n_free, n_out, n_carry, n_in, n_rec;
    int32_t first, k, bad, dac_max;   /* first: the next call is the loop's first tick; k: tick in the inputs */
    int32_t vm_idx[2], v_idx[2], cmd_idx[2];
    double dac_lsb_V;
    const int32_t *free_idx, *out_idx, *carry_dst, *carry_src, *in_idx, *rec_idx;
    double *sig;                      /* (rows, n_sig): every signal of every row */
    double *x, *y;                    /* (rows, n_free), (rows, n_out): the tick's arguments, results */
    const double *p, *g, *inp;        /* (legs, P) coefficients; (robots,) feedback gain; (ticks, rows, n_in) */
} hamr_fseg_t;

typedef struct {                      /* one per robot: what the lockstep calls a core instance */
    hamr_fseg_t *seg;
    int64_t robot;
} hamr_fslot_t;

void hamr_fseg_step(uint32_t n, void *c, const uint16_t *vm, const uint16_t *v, uint16_t *dac)
{
    hamr_fseg_t *s = ((hamr_fslot_t *)c)->seg;
    int32_t r, j, a;
    (void)n;  /* every row steps: the segment knows its own size */
    for (r = 0; r < s->rows; ++r) {
        double *sg = s->sig + (size_t)r * (size_t)s->n_sig;
        const double *in = s->inp + ((size_t)s->k * (size_t)s->rows + (size_t)r) * (size_t)s->n_in;
        for (j = 0; j < s->n_in; ++j) { sg[s->in_idx[j]] = in[j]; }
        for (a = 0; a < 2; ++a) {
            sg[s->vm_idx[a]] = (double)vm[2 * r + a];
            sg[s->v_idx[a]] = (double)v[2 * r + a];
        }
        for (j = 0; j < s->n_free; ++j) { s->x[(size_t)r * (size_t)s->n_free + (size_t)j] = sg[s->free_idx[j]]; }
    }
    if (hamr_ftick_batch(s->rows, s->legs, s->first, s->x, s->p, s->g, s->y)) { s->bad = 1; }
    for (r = 0; r < s->rows; ++r) {
        double *sg = s->sig + (size_t)r * (size_t)s->n_sig;
        const double *y = s->y + (size_t)r * (size_t)s->n_out;
        for (j = 0; j < s->n_out; ++j) { sg[s->out_idx[j]] = y[j]; }
        for (j = 0; j < s->n_carry; ++j) { sg[s->carry_dst[j]] = sg[s->carry_src[j]]; }
        for (a = 0; a < 2; ++a) {
            double d = floor(sg[s->cmd_idx[a]] / s->dac_lsb_V + 0.5);
            if (d != d) { s->bad = 1; d = 0.0; }
            if (d < 0.0) { d = 0.0; }
            if (d > (double)s->dac_max) { d = (double)s->dac_max; }
            dac[2 * r + a] = (uint16_t)d;
        }
    }
    s->first = 0;
    s->k += 1;
}

/* The recorded signals of one robot after its tick: (legs, n_rec) doubles. Returns 0. */
int hamr_fseg_tel(const void *c, void *t)
{
    const hamr_fslot_t *slot = (const hamr_fslot_t *)c;
    const hamr_fseg_t *s = slot->seg;
    double *out = (double *)t;
    int32_t l, j;
    for (l = 0; l < s->legs; ++l) {
        const double *sg = s->sig + ((size_t)slot->robot * (size_t)s->legs + (size_t)l) * (size_t)s->n_sig;
        for (j = 0; j < s->n_rec; ++j) { out[l * s->n_rec + j] = sg[s->rec_idx[j]]; }
    }
    return 0;
}
