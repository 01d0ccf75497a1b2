/*
 * casadi_pil.c - processor-in-the-loop replayer for the CasADi-generated C of the tick.
 *
 * The CasADi comparison of hamrgen/targets/cortex_m/casadi_pil.py: the same recorded streams the
 * fixed-point core's PIL replays (cortex_m/pil_main.c), through CasADi's C of the same
 * tick IR (hamrgen/codegen/casadi_tick.py) in float or double. Built for the host (gcc,
 * double: checked against the Python float core) and for Cortex-M3/M4 (arm-none-eabi-gcc,
 * newlib semihosting for the files), next to the generated tick.c / tick_init.c and with
 * the firmware folder on the include path (hamr_ctrl.h: HAMR_N_CHANNELS), with
 *   -DCPIL_N_STATE=<carried state, all legs> -DCPIL_N_REF=<reference inputs, all legs>
 *   -DCPIL_DAC_MAX=<DAC full scale> -DCPIL_U0=<DAC counts of u_0>
 *
 * Input "pil_in.bin" (or argv[1]): one record per stepped tick (Python has resolved the
 * streams' commands, missed ticks and resets with the float core's sequencer):
 *   uint8 flags, uint8 unused[3], uint16 vm[HAMR_N_CHANNELS], uint16 v[HAMR_N_CHANNELS],
 *   float64 ref[CPIL_N_REF]
 *   (little endian); flags bit 0: first tick after a reset (the state from tick_init),
 *   bit 1: enabled (else the DAC gets u_0), bit 2: resync (ticks were missed before it),
 *   bit 3: the integrators run (enabled, with integral action on).
 * Output "pil_out.bin" (or argv[2]): pil_main.c's format with no telemetry: 4 uint32
 * (magic 0x4C495048, record bytes CPIL_OUT_REC, telemetry bytes 0, SysTick counts of an
 * empty measurement), then per tick uint16 dac[HAMR_N_CHANNELS] and uint32 SysTick
 * counts (0 on the host).
 *
 * Measured span (SysTick, as pil_main.c): the ADC counts to casadi_real, the CasADi tick,
 * the copy of the carried state, and the DAC counts (clip to the DAC range, u_0 while
 * disabled) as uint16. Outside it: decoding the record, the reference/feed-forward table
 * values and the resync flag (looked up in Python: the fixed-point core's span includes
 * its sequencer and table lookup, so this favours CasADi), and the reset: tick_init sets
 * the state the first tick starts from (the first-tick rule: its previous samples are the
 * first tick's). QEMU counts instructions, not cycles.
 * Exit status 0, or 1 on an unreadable file or a bad record.
 */
#include <stdio.h>
#include <string.h>
#include <stdint.h>
#include "tick.h"
#include "tick_init.h"
#include "hamr_ctrl.h"   /* HAMR_N_CHANNELS */

#if !defined(CPIL_N_STATE) || !defined(CPIL_N_REF) || !defined(CPIL_DAC_MAX) || !defined(CPIL_U0)
#error "build with -DCPIL_N_STATE=.. -DCPIL_N_REF=.. -DCPIL_DAC_MAX=.. -DCPIL_U0=.. (casadi_pil.py)"
#endif

/* an input record: flags, unused[3], the ADC counts of V^m and of V, the reference inputs */
#define CPIL_VM 4u
#define CPIL_V (CPIL_VM + (2u * HAMR_N_CHANNELS))
#define CPIL_REF (CPIL_V + (2u * HAMR_N_CHANNELS))
#define CPIL_REC (CPIL_REF + (8u * (CPIL_N_REF)))
/* an output record: the DAC counts, the tick's SysTick counts */
#define CPIL_OUT_TIME (2u * HAMR_N_CHANNELS)
#define CPIL_OUT_REC (CPIL_OUT_TIME + 4u)
#define CPIL_CHUNK 64u
#define CPIL_MAGIC 0x4C495048u
#define CPIL_FIRST 1u
#define CPIL_ENABLED 2u
#define CPIL_RESYNC 4u
#define CPIL_INTEGRATE 8u   /* the integrators run: enabled, integral action on */
#define CPIL_MAX(a, b) (((a) > (b)) ? (a) : (b))
#define CPIL_SZ_W CPIL_MAX(CPIL_MAX(tick_SZ_W, tick_init_SZ_W), 1)
#define CPIL_SZ_IW CPIL_MAX(CPIL_MAX(tick_SZ_IW, tick_init_SZ_IW), 1)

#if defined(__arm__)
#include "systick.h"
#define CPIL_NOW() systick_now()
#define CPIL_START() systick_start()
#else
#define CPIL_NOW() 0u
#define CPIL_START() ((void)0)
#endif

static casadi_real cpil_state[CPIL_N_STATE];
static casadi_real cpil_next[CPIL_N_STATE];
static casadi_real cpil_w[CPIL_SZ_W];
static casadi_int cpil_iw[CPIL_SZ_IW];

static void cpil_put_u32(unsigned char *p, uint32_t x)
{
    p[0] = (unsigned char)(x & 0xFFu);
    p[1] = (unsigned char)((x >> 8) & 0xFFu);
    p[2] = (unsigned char)((x >> 16) & 0xFFu);
    p[3] = (unsigned char)((x >> 24) & 0xFFu);
}

static uint16_t cpil_get_u16(const unsigned char *p)
{
    return (uint16_t)((uint32_t)p[0] | ((uint32_t)p[1] << 8));
}

/* A rounded DAC command to counts: NaN and below 0 give 0, above full scale the full scale. */
static uint16_t cpil_dac(casadi_real x)
{
    uint16_t out;
    if (!(x > (casadi_real)0)) {
        out = 0u;
    } else if (x >= (casadi_real)(CPIL_DAC_MAX)) {
        out = (uint16_t)(CPIL_DAC_MAX);
    } else {
        out = (uint16_t)x;
    }
    return out;
}

/* One input record r -> output record o: 0, or -1 on a bad record (the message is printed). */
static int cpil_record(const unsigned char *r, unsigned char *o, unsigned long ticks)
{
    static casadi_real vm[HAMR_N_CHANNELS];
    static casadi_real v[HAMR_N_CHANNELS];
    static casadi_real ref[CPIL_N_REF];
    static casadi_real flag_in[2];   /* resync, run: the tick function's flags argument */
    static casadi_real dac_real[HAMR_N_CHANNELS];
    const casadi_real *arg[5];
    casadi_real *res[2];
    uint16_t vm16[HAMR_N_CHANNELS];
    uint16_t v16[HAMR_N_CHANNELS];
    uint16_t dac[HAMR_N_CHANNELS];
    const unsigned flags = r[0];
    uint32_t t0;
    uint32_t t1;
    uint32_t c;
    int rc = 0;
    if (flags > 15u) {
        (void)fprintf(stderr, "cpil: bad flags %u in record %lu\n", flags, ticks);
        rc = -1;
    } else {
        for (c = 0u; c < HAMR_N_CHANNELS; ++c) {
            vm16[c] = cpil_get_u16(&r[CPIL_VM + (2u * c)]);
            v16[c] = cpil_get_u16(&r[CPIL_V + (2u * c)]);
        }
        for (c = 0u; c < (uint32_t)(CPIL_N_REF); ++c) {
            double d;
            (void)memcpy(&d, &r[CPIL_REF + (8u * c)], sizeof d);
            ref[c] = (casadi_real)d;
        }
        flag_in[0] = ((flags & CPIL_RESYNC) != 0u) ? (casadi_real)1 : (casadi_real)0;
        flag_in[1] = ((flags & CPIL_INTEGRATE) != 0u) ? (casadi_real)1 : (casadi_real)0;
        if ((flags & CPIL_FIRST) != 0u) {
            for (c = 0u; c < HAMR_N_CHANNELS; ++c) {
                vm[c] = (casadi_real)vm16[c];
                v[c] = (casadi_real)v16[c];
            }
            arg[0] = vm;
            arg[1] = v;
            res[0] = cpil_state;
            (void)tick_init(arg, res, cpil_iw, cpil_w, 0);
        }
        arg[0] = vm;
        arg[1] = v;
        arg[2] = cpil_state;
        arg[3] = ref;
        arg[4] = flag_in;
        res[0] = dac_real;
        res[1] = cpil_next;
        t0 = CPIL_NOW();
        for (c = 0u; c < HAMR_N_CHANNELS; ++c) {
            vm[c] = (casadi_real)vm16[c];
            v[c] = (casadi_real)v16[c];
        }
        (void)tick(arg, res, cpil_iw, cpil_w, 0);
        for (c = 0u; c < (uint32_t)(CPIL_N_STATE); ++c) {
            cpil_state[c] = cpil_next[c];
        }
        for (c = 0u; c < HAMR_N_CHANNELS; ++c) {
            dac[c] = ((flags & CPIL_ENABLED) != 0u) ? cpil_dac(dac_real[c]) : (uint16_t)(CPIL_U0);
        }
        t1 = CPIL_NOW();
        for (c = 0u; c < HAMR_N_CHANNELS; ++c) {
            o[2u * c] = (unsigned char)(dac[c] & 0xFFu);
            o[(2u * c) + 1u] = (unsigned char)(dac[c] >> 8);
        }
        cpil_put_u32(&o[CPIL_OUT_TIME], (t0 - t1) & 0x00FFFFFFu);
    }
    return rc;
}

/* The whole input: 0, or 1 on a bad record, a truncated file or a failed write. */
static int cpil_run(FILE *in, FILE *out)
{
    static unsigned char in_buf[CPIL_CHUNK * CPIL_REC];
    static unsigned char out_buf[CPIL_CHUNK * CPIL_OUT_REC];
    unsigned char head[16];
    unsigned long ticks = 0u;
    uint32_t t0;
    uint32_t t1;
    size_t n = 1u;
    size_t i;
    int rc = 0;
    CPIL_START();
    t0 = CPIL_NOW();
    t1 = CPIL_NOW();
    cpil_put_u32(&head[0], CPIL_MAGIC);
    cpil_put_u32(&head[4], CPIL_OUT_REC);
    cpil_put_u32(&head[8], 0u);
    cpil_put_u32(&head[12], (t0 - t1) & 0x00FFFFFFu);
    if (fwrite(head, sizeof head, 1u, out) != 1u) { rc = 1; }
    while ((rc == 0) && (n > 0u)) {
        n = fread(in_buf, CPIL_REC, CPIL_CHUNK, in);
        for (i = 0u; (rc == 0) && (i < n); ++i) {
            if (cpil_record(&in_buf[i * CPIL_REC], &out_buf[i * CPIL_OUT_REC], ticks) != 0) {
                rc = 1;
            }
            ++ticks;
        }
        if ((rc == 0) && (n != 0u) && (fwrite(out_buf, CPIL_OUT_REC, n, out) != n)) { rc = 1; }
    }
    if ((rc == 0) && (ferror(in) != 0)) { rc = 1; }
    if (rc == 0) { (void)fprintf(stderr, "cpil: %lu ticks\n", ticks); }
    return rc;
}

int main(int argc, char **argv)
{
    const char *in_name = (argc > 1) ? argv[1] : "pil_in.bin";
    const char *out_name = (argc > 2) ? argv[2] : "pil_out.bin";
    FILE *in = fopen(in_name, "rb");
    FILE *out = fopen(out_name, "wb");
    int rc = 1;
    if ((in == NULL) || (out == NULL)) {
        (void)fprintf(stderr, "cpil: cannot open %s or %s\n", in_name, out_name);
    } else {
        rc = cpil_run(in, out);
    }
    if ((out != NULL) && (fclose(out) != 0)) { rc = 1; }
    if (in != NULL) { (void)fclose(in); }
    return rc;
}
