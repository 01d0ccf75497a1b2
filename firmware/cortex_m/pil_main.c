/*
 * pil_main.c - processor-in-the-loop replayer: recorded input streams through the core.
 *
 * Built twice from this one source: for the host (gcc, stdio) and for an emulated
 * Cortex-M (arm-none-eabi-gcc, newlib's semihosting: fopen/fread/fwrite reach the host's
 * files through QEMU). hamrgen/sil/pil.py compares the two outputs byte by byte.
 * Semihosting is for this harness only; the drop-in skeleton (skel_main.c) has none.
 *
 * Input "pil_in.bin" (or argv[1]): records of PIL_REC bytes, one per tick:
 *   uint8 op, uint8 ref, uint8 enable, uint8 unused, uint16 vm[8], uint16 v[8] (little endian)
 *   op 0: step; 1: a missed tick (not stepped; the next step is told with
 *   hamr_ctrl_missed, as hamr_fw.c does); 2: hamr_ctrl_command(ref, enable), then step;
 *   3: start of a new stream (hamr_ctrl_init; no step).
 * Output "pil_out.bin" (or argv[2]): a header of 4 uint32 (magic 0x4C495048 "HPIL",
 * record bytes, telemetry bytes, SysTick counts of an empty measurement), then per stepped
 * tick: uint16 dac[8], uint32 SysTick counts of the tick (0 on the host), the core's
 * telemetry struct as bytes (zeroed before the call, so padding compares equal).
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
/* The core's header and symbol prefix (a design may set its own prefix). */
#ifndef PIL_PREFIX
#define PIL_PREFIX hamr
#endif
#ifndef PIL_HEADER
#define PIL_HEADER "hamr_ctrl.h"
#endif
#include PIL_HEADER
#define PIL_CAT2(a, b) a##b
#define PIL_CAT(a, b) PIL_CAT2(a, b)
#define PIL_SYM(name) PIL_CAT(PIL_PREFIX, name)
#define PIL_N_CH 8u   /* 4 legs x (swing, lift) */

#define PIL_REC 36u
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

static PIL_SYM(_ctrl_t) ctrl;
static PIL_SYM(_telemetry_t) tel;
static unsigned char in_buf[PIL_CHUNK * PIL_REC];
static unsigned char out_buf[PIL_CHUNK * (20u + sizeof(PIL_SYM(_telemetry_t)))];

static void put_u32(unsigned char *p, uint32_t x)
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

int main(int argc, char **argv)
{
    const char *in_name = (argc > 1) ? argv[1] : "pil_in.bin";
    const char *out_name = (argc > 2) ? argv[2] : "pil_out.bin";
    const size_t out_rec = 20u + sizeof(PIL_SYM(_telemetry_t));
    FILE *in = fopen(in_name, "rb");
    FILE *out = fopen(out_name, "wb");
    unsigned char head[16];
    uint32_t missed = 0u, t0, t1, base;
    unsigned long ticks = 0;
    size_t n, i, c, used;
    if (in == NULL || out == NULL) {
        fprintf(stderr, "pil: cannot open %s or %s\n", in_name, out_name);
        return 1;
    }
    PIL_START();
    t0 = PIL_NOW();
    t1 = PIL_NOW();
    base = (t0 - t1) & 0x00FFFFFFu;
    put_u32(head, PIL_MAGIC);
    put_u32(head + 4, (uint32_t)out_rec);
    put_u32(head + 8, (uint32_t)sizeof(PIL_SYM(_telemetry_t)));
    put_u32(head + 12, base);
    if (fwrite(head, sizeof head, 1, out) != 1u) { return 1; }
    PIL_SYM(_ctrl_init)(&ctrl);
    while ((n = fread(in_buf, PIL_REC, PIL_CHUNK, in)) > 0u) {
        used = 0;
        for (i = 0; i < n; ++i) {
            const unsigned char *r = &in_buf[i * PIL_REC];
            uint16_t vm[PIL_N_CH], v[PIL_N_CH], dac[PIL_N_CH];
            unsigned char *o = &out_buf[used * out_rec];
            if (r[0] > 3u) {
                fprintf(stderr, "pil: bad op %u in record %lu\n", (unsigned)r[0], ticks);
                return 1;
            }
            if (r[0] == 3u) { PIL_SYM(_ctrl_init)(&ctrl); missed = 0u; continue; }
            if (r[0] == 1u) { ++missed; continue; }
            if (r[0] == 2u && PIL_SYM(_ctrl_command)(&ctrl, r[1], r[2]) != 0) {
                fprintf(stderr, "pil: command rejected in record %lu\n", ticks);
                return 1;
            }
            for (c = 0; c < PIL_N_CH; ++c) {
                vm[c] = get_u16(r + 4u + 2u * c);
                v[c] = get_u16(r + 20u + 2u * c);
            }
            t0 = PIL_NOW();
            if (missed != 0u) { PIL_SYM(_ctrl_missed)(&ctrl, missed); }
            PIL_SYM(_ctrl_step)(&ctrl, vm, v, dac);
            t1 = PIL_NOW();
            missed = 0u;
            for (c = 0; c < PIL_N_CH; ++c) {
                o[2u * c] = (unsigned char)(dac[c] & 0xFFu);
                o[2u * c + 1u] = (unsigned char)(dac[c] >> 8);
            }
            put_u32(o + 16, (t0 - t1) & 0x00FFFFFFu);
            memset(&tel, 0, sizeof tel);
            /* nothing preempts this loop: a snapshot that fails is a defect of the core */
            if (PIL_SYM(_ctrl_telemetry)(&ctrl, &tel) != 0) {
                fprintf(stderr, "pil: telemetry snapshot failed in record %lu\n", ticks);
                return 1;
            }
            memcpy(o + 20, &tel, sizeof tel);
            ++used;
            ++ticks;
        }
        if (used != 0u && fwrite(out_buf, out_rec, used, out) != used) { return 1; }
    }
    if (fclose(out) != 0) { return 1; }
    (void)fclose(in);
    fprintf(stderr, "pil: %lu ticks\n", ticks);
    return 0;
}
