/*
 * pil_main.c - processor-in-the-loop replayer: recorded input streams through the core.
 *
 * Built twice from this one source: for the host (gcc, stdio) and for an emulated
 * Cortex-M (arm-none-eabi-gcc, newlib's semihosting: fopen/fread/fwrite reach the host's
 * files through QEMU). hamrgen/targets/cortex_m/pil.py compares the two outputs byte by byte.
 * Semihosting is for this harness only; the drop-in skeleton (skel_main.c) has none.
 *
 * Input "pil_in.bin" (or argv[1]): records of PIL_REC bytes, one per tick:
 *   uint8 op, uint8 ref, uint8 enable, uint8 integral, uint16 vm[HAMR_N_CHANNELS],
 *   uint16 v[HAMR_N_CHANNELS] (little endian)
 *   op 0: step; 1: a missed tick (not stepped; the next step is told with
 *   hamr_ctrl_missed, as hamr_fw.c does); 2: hamr_ctrl_integral(integral == 0: on, else
 *   off) and hamr_ctrl_command(ref, enable), then step;
 *   3: start of a new stream (hamr_ctrl_init; no step).
 * Output "pil_out.bin" (or argv[2]): a header of 4 uint32 (magic 0x4C495048 "HPIL",
 * record bytes, telemetry bytes, SysTick counts of an empty measurement), then per stepped
 * tick: uint16 dac[HAMR_N_CHANNELS], uint32 SysTick counts of the tick (0 on the host),
 * the core's telemetry struct as bytes (zeroed before the call, so padding compares equal).
 *
 * The measured span is what hamr_fw_tick() does between the HAL calls: hamr_ctrl_missed
 * (when ticks were missed) and hamr_ctrl_step. Under `qemu-system-arm -icount shift=S`
 * with SysTick on the processor clock (25 MHz on mps2) one instruction is 2^S ns, so
 * instructions = counts * 40 / 2^S: emulated instruction counts, not cycles.
 * Exit status 0, or 1 on an unreadable file or a bad record.
 */
#include <stdio.h>
#include <string.h>
#include <stdint.h>
/* The core under the hamr_ names: the core itself for the default prefix, else the
   generated hamr_ctrl.h that maps them onto <prefix>_ (so any prefix builds). */
#include "hamr_ctrl.h"

/* an input record: op, ref, enable, integral, then the ADC counts of V^m and of V */
#define PIL_VM 4u
#define PIL_V (PIL_VM + (2u * HAMR_N_CHANNELS))
#define PIL_REC (PIL_V + (2u * HAMR_N_CHANNELS))
#define PIL_CHUNK 256u
#define PIL_MAGIC 0x4C495048u

#if defined(__arm__)
#include "systick.h"
#define PIL_NOW() systick_now()
#define PIL_START() systick_start()
#else
#define PIL_NOW() 0u
#define PIL_START() ((void)0)
#endif

/* an output record: the DAC counts, the tick's SysTick counts, the core's telemetry */
#define PIL_OUT_TIME (2u * HAMR_N_CHANNELS)
#define PIL_OUT_TEL (PIL_OUT_TIME + 4u)
#define PIL_OUT_REC (sizeof(hamr_telemetry_t) + PIL_OUT_TEL)   /* bytes of one output record */

static void pil_put_u32(unsigned char *p, uint32_t x)
{
    p[0] = (unsigned char)(x & 0xFFu);
    p[1] = (unsigned char)((x >> 8) & 0xFFu);
    p[2] = (unsigned char)((x >> 16) & 0xFFu);
    p[3] = (unsigned char)((x >> 24) & 0xFFu);
}

static uint16_t get_u16(const unsigned char *p)
{
    return (uint16_t)((uint32_t)p[0] | ((uint32_t)p[1] << 8));
}

/* One input record r; a stepped tick's output record goes to o. Returns 0 (not stepped),
   1 (stepped: o written) or -1 (a bad record; the message is printed). */
static int pil_record(hamr_ctrl_t *ctrl, const unsigned char *r, unsigned char *o,
                      uint32_t *missed, unsigned long ticks)
{
    static hamr_telemetry_t tel;
    uint16_t vm[HAMR_N_CHANNELS];
    uint16_t v[HAMR_N_CHANNELS];
    uint16_t dac[HAMR_N_CHANNELS];
    uint32_t t0;
    uint32_t t1;
    uint32_t c;
    int rc = 1;
    if (r[0] == 2u) {
        /* the command's integral byte: 0 on, else off (a rig's fixed floor) */
        hamr_ctrl_integral(ctrl, (uint8_t)((r[3] == 0u) ? 1u : 0u));
    }
    if (r[0] > 3u) {
        (void)fprintf(stderr, "pil: bad op %u in record %lu\n", (unsigned)r[0], ticks);
        rc = -1;
    } else if (r[0] == 3u) {
        hamr_ctrl_init(ctrl);
        *missed = 0u;
        rc = 0;
    } else if (r[0] == 1u) {
        *missed = *missed + 1u;
        rc = 0;
    } else if ((r[0] == 2u) && (hamr_ctrl_command(ctrl, r[1], r[2]) != 0)) {
        (void)fprintf(stderr, "pil: command rejected in record %lu\n", ticks);
        rc = -1;
    } else {
        for (c = 0u; c < HAMR_N_CHANNELS; ++c) {
            vm[c] = get_u16(&r[PIL_VM + (2u * c)]);
            v[c] = get_u16(&r[PIL_V + (2u * c)]);
        }
        t0 = PIL_NOW();
        if (*missed != 0u) { hamr_ctrl_missed(ctrl, *missed); }
        hamr_ctrl_step(ctrl, vm, v, dac);
        t1 = PIL_NOW();
        *missed = 0u;
        for (c = 0u; c < HAMR_N_CHANNELS; ++c) {
            o[2u * c] = (unsigned char)(dac[c] & 0xFFu);
            o[(2u * c) + 1u] = (unsigned char)(dac[c] >> 8);
        }
        pil_put_u32(&o[PIL_OUT_TIME], (t0 - t1) & 0x00FFFFFFu);
        (void)memset(&tel, 0, sizeof tel);
        /* nothing preempts this loop: a snapshot that fails is a defect of the core */
        if (hamr_ctrl_telemetry(ctrl, &tel) != 0) {
            (void)fprintf(stderr, "pil: telemetry snapshot failed in record %lu\n", ticks);
            rc = -1;
        } else {
            const unsigned char *b = (const unsigned char *)&tel;
            size_t j;
            for (j = 0u; j < sizeof tel; ++j) { o[PIL_OUT_TEL + j] = b[j]; }
        }
    }
    return rc;
}

/* The whole input through the core: 0, or 1 on a bad record or a failed write. */
static int pil_run(FILE *in, FILE *out)
{
    static hamr_ctrl_t ctrl;
    static unsigned char in_buf[PIL_CHUNK * PIL_REC];
    static unsigned char out_buf[PIL_CHUNK * PIL_OUT_REC];
    unsigned char head[16];
    unsigned long ticks = 0u;
    uint32_t missed = 0u;
    uint32_t t0;
    uint32_t t1;
    size_t n = 1u;
    size_t i;
    size_t used;
    int rc = 0;
    PIL_START();
    t0 = PIL_NOW();
    t1 = PIL_NOW();
    pil_put_u32(&head[0], PIL_MAGIC);
    pil_put_u32(&head[4], (uint32_t)PIL_OUT_REC);
    pil_put_u32(&head[8], (uint32_t)sizeof(hamr_telemetry_t));
    pil_put_u32(&head[12], (t0 - t1) & 0x00FFFFFFu);
    if (fwrite(head, sizeof head, 1u, out) != 1u) { rc = 1; }
    hamr_ctrl_init(&ctrl);
    while ((rc == 0) && (n > 0u)) {
        n = fread(in_buf, PIL_REC, PIL_CHUNK, in);
        used = 0u;
        for (i = 0u; (rc == 0) && (i < n); ++i) {
            const int r = pil_record(&ctrl, &in_buf[i * PIL_REC], &out_buf[used * PIL_OUT_REC],
                                     &missed, ticks);
            if (r < 0) {
                rc = 1;
            } else if (r > 0) {
                ++used;
                ++ticks;
            } else {
                /* not stepped: nothing to write */
            }
        }
        if ((rc == 0) && (used != 0u) && (fwrite(out_buf, PIL_OUT_REC, used, out) != used)) { rc = 1; }
    }
    if (rc == 0) { (void)fprintf(stderr, "pil: %lu ticks\n", ticks); }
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
        (void)fprintf(stderr, "pil: cannot open %s or %s\n", in_name, out_name);
    } else {
        rc = pil_run(in, out);
    }
    if ((out != NULL) && (fclose(out) != 0)) { rc = 1; }
    if (in != NULL) { (void)fclose(in); }
    return rc;
}
