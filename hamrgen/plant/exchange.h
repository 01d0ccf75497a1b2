/*
 * exchange.h - the per-tick exchange of a native loop with the firmware, in the rules of
 * plant/electronics.py (the same double operations in the same order, so that a native run
 * equals stepping the plant from Python bit for bit): the DAC count the firmware wrote to
 * the amplifier's command, and a voltage to the ADC count the firmware reads.
 *
 * Shared by the rig's loops (sil/lockstep.c, plant/openloop.c) and the whole robot's
 * (whole/lockstep.c): plant/openloop.py's kernel_source() puts this text in place of their
 * #include of it, after their <math.h> and <stdint.h>.
 */

/* The amplifier command of DAC count `count`: clip(count * lsb, v_min, v_max), volts. */
static double dac_volts(uint16_t count, double lsb, double v_min, double v_max)
{
    double u = (double)count * lsb;
    if (u < v_min) { u = v_min; }
    if (u > v_max) { u = v_max; }
    return u;
}

/* The ADC count of voltage v: round_half_up((v + offset + noise_std * n) / lsb), clipped to
   [0, max]; n the pre-drawn standard normal of the tick (NULL: no noise). */
static uint16_t adc_count(double v, double offset, double noise_std, const double *n, double lsb,
                          int32_t max)
{
    double t = v + offset;
    double c;
    if (n) { t = t + noise_std * *n; }
    c = floor(t / lsb + 0.5);
    if (c != c) { c = 0.0; }   /* a NaN voltage (a failed plant): defined, not a sample */
    if (c < 0.0) { c = 0.0; }
    if (c > (double)max) { c = (double)max; }
    return (uint16_t)c;
}

/* The rig's ADC sample after a tick (sil/lockstep.c, plant/openloop.c): V^m and V of the
   B * ch channels from the state rows x (one row per transmission of 2 channels, ns states,
   V^m and V at columns col_vm[a], col_v[a]), with the tick's pre-drawn normals nk (2, B, ch:
   V^m's, then V's) or NULL; offsets and noise per channel, lsb and max per robot. */
static void adc_sample_rows(int32_t B, int32_t ch, int32_t ns, const int32_t *col_vm,
                            const int32_t *col_v, const double *x, const double *offset_vm,
                            const double *offset_v, const double *noise_vm, const double *noise_v,
                            const double *nk, const double *lsb, const int32_t *max,
                            uint16_t *vm, uint16_t *v)
{
    int32_t i, nch = B * ch;
    for (i = 0; i < nch; ++i) {
        int32_t b = i / ch, row = i / 2, a = i % 2;
        vm[i] = adc_count(x[row * ns + col_vm[a]], offset_vm[i], noise_vm[i], nk ? nk + i : NULL,
                          lsb[b], max[b]);
        v[i] = adc_count(x[row * ns + col_v[a]], offset_v[i], noise_v[i], nk ? nk + nch + i : NULL,
                         lsb[b], max[b]);
    }
}
