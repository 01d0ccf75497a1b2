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
