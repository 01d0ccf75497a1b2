/*
 * fuzz_core.c - libFuzzer harness for the generated core (host only, not on-board code).
 *
 * Built by fuzz/Makefile with clang -fsanitize=fuzzer,address,undefined and
 * -fno-sanitize-recover=all, so any undefined behaviour (signed overflow, shift out of
 * range, misaligned or out-of-bounds access) in the core is a finding, and so is a DAC
 * count outside [FUZZ_DAC_MIN, FUZZ_DAC_MAX] (the core's DAC limits).
 *
 * Input format: a sequence of records, each one opcode byte (op & 3) and its operands;
 * a record cut short by the end of the input ends the run. Multi-byte operands are
 * little endian. Every input starts from a freshly initialised core.
 *   0 step       uint16 vm[N_CH], v[N_CH]    any 16-bit counts, ADC range or not
 *   1 command    uint8 ref, uint8 enable     any bytes (ref >= N_REFS must be refused)
 *   2 missed     uint32 n                    any n, 0 and 2^32-1 included
 *   3 telemetry  (none); the opcode byte's bit 2 also sets integral action: off while
 *                it is set, on while clear (<prefix>_ctrl_integral before the read)
 * hamrgen/checks/fuzz.py (encode_ops) writes this format; corpus/ holds the seeds.
 *
 * Besides the sanitizers, after every operation the harness holds the core to its
 * interface (docs/codegen.md "Integrating the core"): DAC counts within the limits and
 * u_0 on every channel while disabled; the telemetry call returns 0 (nothing preempts it
 * here, so -1 would be a broken sequence protocol) with a tick counter equal to the steps
 * since init, a `clamped` count equal to the samples above the ADC full scale (saturating
 * at 2^32-1), a reference that exists and an enable flag of 0 or 1.
 *
 * Adapting to a changed core API: only the FUZZ_* macros below name the core.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The generated core's header and symbol prefix (lower case for functions and types,
   upper case for macros); fuzz/Makefile passes them from the folder's core.mk. */
#ifndef FUZZ_HEADER
#define FUZZ_HEADER "hamr_ctrl.h"
#endif
#include FUZZ_HEADER

#ifndef FUZZ_PREFIX
#define FUZZ_PREFIX hamr
#endif
#ifndef FUZZ_PREFIX_UC
#define FUZZ_PREFIX_UC HAMR
#endif
#define FUZZ_CAT2(a, b) a##b
#define FUZZ_CAT(a, b) FUZZ_CAT2(a, b)
#define FZ(name) FUZZ_CAT(FUZZ_PREFIX, name)      /* FZ(_ctrl_step) -> hamr_ctrl_step */
#define FZU(name) FUZZ_CAT(FUZZ_PREFIX_UC, name)  /* FZU(_N_REFS) -> HAMR_N_REFS */

#define N_CH FZU(_N_CHANNELS)
#define N_REFS FZU(_N_REFS)
#define DAC_U0 FZU(_DAC_U0)
/* the ADC full scale the clamped count is checked against (overridable so that a test
   can show the check fires) */
#ifndef FUZZ_ADC_MAX
#define FUZZ_ADC_MAX FZU(_ADC_MAX)
#endif
#define ADC_MAX FUZZ_ADC_MAX
typedef FZ(_ctrl_t) core_t;
typedef FZ(_telemetry_t) telemetry_t;

/* The DAC limits: passed by the Makefile (from the design), else the meta header's drive
   limits (u_0 lies within them). */
#ifndef FUZZ_DAC_MIN
#define FUZZ_DAC_MIN FZU(_DAC_MIN)
#endif
#ifndef FUZZ_DAC_MAX
#define FUZZ_DAC_MAX FZU(_DAC_MAX_DRIVE)
#endif

#define FUZZ_INIT(c) FZ(_ctrl_init)(c)
#define FUZZ_STEP(c, vm, v, dac) FZ(_ctrl_step)(c, vm, v, dac)
#define FUZZ_COMMAND(c, ref, en) FZ(_ctrl_command)(c, ref, en)
#define FUZZ_MISSED(c, n) FZ(_ctrl_missed)(c, n)
#define FUZZ_INTEGRAL(c, on) FZ(_ctrl_integral)(c, on)
#define FUZZ_TELEMETRY(c, t) FZ(_ctrl_telemetry)(c, t)
/* What telemetry must satisfy after any sequence (the active reference exists, the
   enable is a flag), and where it carries the tick counter and the clamped count. */
#define FUZZ_TELEMETRY_OK(t) ((t)->ref < N_REFS && (t)->enabled <= 1u)
#define FUZZ_TELEMETRY_ENABLED(t) ((t)->enabled != 0u)
#define FUZZ_TELEMETRY_TICK(t) ((t)->tick)
#define FUZZ_TELEMETRY_CLAMPED(t) ((t)->clamped)

/* Heap buffers of exactly the API's sizes, so ASan sees any access beyond them. */
static core_t *core;
static telemetry_t *tel;
static uint16_t *vm_buf, *v_buf, *dac_buf;

static void finding(const char *what, size_t at, unsigned detail)
{
    fprintf(stderr, "fuzz_core: %s (input offset %zu, value %u)\n", what, at, detail);
    abort();
}

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    core = malloc(sizeof *core);
    tel = malloc(sizeof *tel);
    vm_buf = malloc(N_CH * sizeof *vm_buf);
    v_buf = malloc(N_CH * sizeof *v_buf);
    dac_buf = malloc(N_CH * sizeof *dac_buf);
    if (!core || !tel || !vm_buf || !v_buf || !dac_buf) {
        fprintf(stderr, "fuzz_core: out of memory\n");
        exit(2);
    }
    return 0;
}

/* One telemetry call, held to the interface; `steps` and `over` are the harness's own
   counts of steps since init and of samples above ADC_MAX (saturating). */
static void check_telemetry(size_t at, uint32_t steps, uint32_t over)
{
    int rc;
    memset(tel, 0xa5, sizeof *tel);   /* a field the call leaves unwritten shows */
    rc = FUZZ_TELEMETRY(core, tel);
    if (rc != 0) { finding("telemetry call failed with nothing preempting it", at, (unsigned)rc); }
    if (!FUZZ_TELEMETRY_OK(tel)) { finding("telemetry out of range", at, tel->ref); }
    if (FUZZ_TELEMETRY_TICK(tel) != steps) { finding("telemetry tick counter", at, (unsigned)FUZZ_TELEMETRY_TICK(tel)); }
    if (FUZZ_TELEMETRY_CLAMPED(tel) != over) { finding("telemetry clamped count", at, (unsigned)FUZZ_TELEMETRY_CLAMPED(tel)); }
}

static uint16_t u16le(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static uint32_t u32le(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    size_t i = 0;
    unsigned ch;
    uint32_t steps = 0, over = 0;
    FUZZ_INIT(core);
    while (i < size) {
        size_t at = i;
        unsigned op = data[i++] & 3u;
        if (op == 0u) {                       /* step */
            if (size - i < 4u * N_CH) { break; }
            for (ch = 0; ch < N_CH; ++ch) {
                vm_buf[ch] = u16le(data + i + 2u * ch);
                v_buf[ch] = u16le(data + i + 2u * (N_CH + ch));
            }
            i += 4u * N_CH;
            for (ch = 0; ch < N_CH; ++ch) {
                unsigned n = (vm_buf[ch] > ADC_MAX) + (v_buf[ch] > ADC_MAX);
                over = (over > UINT32_MAX - n) ? UINT32_MAX : over + n;
            }
            ++steps;
            /* poison the output so a channel the core leaves unwritten is caught too */
            memset(dac_buf, 0xff, N_CH * sizeof *dac_buf);
            FUZZ_STEP(core, vm_buf, v_buf, dac_buf);
            for (ch = 0; ch < N_CH; ++ch) {
                if (dac_buf[ch] < FUZZ_DAC_MIN || dac_buf[ch] > FUZZ_DAC_MAX) {
                    finding("DAC count outside the DAC limits", at, dac_buf[ch]);
                }
            }
            /* disabled drive is u_0 on every channel */
            check_telemetry(at, steps, over);
            if (!FUZZ_TELEMETRY_ENABLED(tel)) {
                for (ch = 0; ch < N_CH; ++ch) {
                    if (dac_buf[ch] != DAC_U0) { finding("disabled but DAC != u_0", at, dac_buf[ch]); }
                }
            }
        } else if (op == 1u) {                /* command */
            int rc;
            if (size - i < 2u) { break; }
            rc = FUZZ_COMMAND(core, data[i], data[i + 1]);
            if (rc != ((data[i] < N_REFS) ? 0 : -1)) { finding("command return value", at, (unsigned)rc); }
            i += 2;
        } else if (op == 2u) {                /* missed */
            if (size - i < 4u) { break; }
            FUZZ_MISSED(core, u32le(data + i));
            i += 4;
        } else {                              /* integral action, telemetry */
            FUZZ_INTEGRAL(core, (uint8_t)(((data[at] >> 2) & 1u) ^ 1u));
            check_telemetry(at, steps, over);
        }
    }
    return 0;
}
