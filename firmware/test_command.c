/* test_command.c - the command mailbox against the tick: reference and enable never tear.
 *
 * 1. Deterministic: from every tick of a stride (so at and around the stride boundary),
 *    the main loop's command "reference B and disable" (while trotting on A) is issued
 *    with the tick landing before its store and after it; hamr_ctrl_command is one store
 *    (the objdump check in tests/test_interface.py), so these are all the interleavings.
 *    Every tick must show (A, enabled) or (B, disabled), switching in one tick.
 *    The old protocol (two stores: ref, then enable) is replayed the same way by writing
 *    its intermediate state into the mailbox: the check must see it tear.
 * 2. Asynchronous: a POSIX interval timer runs the tick in a signal handler (it preempts
 *    the main loop as the tick interrupt does) while the main loop toggles the command and
 *    reads telemetry; every tick checks the pair, every snapshot is checked against the
 *    tick's own record of its phase (a torn snapshot would mix two ticks).
 * Exit 0 and "ok" on success. */
#define _XOPEN_SOURCE 700
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/time.h>
#include "hamr_ctrl.h"

#define REF_A 0u
#define REF_B ((uint8_t)(HAMR_N_REFS > 1 ? 1 : 0))

static uint16_t vm[HAMR_N_CHANNELS], v[HAMR_N_CHANNELS], dac[HAMR_N_CHANNELS];

/* 0: (A, on); 1: (B, off); 2: torn (a mixed pair) */
static int pair_state(const hamr_ctrl_t *c)
{
    hamr_telemetry_t t;
    if (hamr_ctrl_telemetry(c, &t) != 0) { return 3; }
    if (t.ref == REF_A && t.enabled == 1u) { return 0; }
    if (t.ref == REF_B && t.enabled == 0u) { return 1; }
    return 2;
}

/* Run from `base` advanced by `offset` ticks; the command lands per `mode`:
   0 tick before the store, 1 tick after it, 2 old two-store protocol with the tick
   between its stores. Returns 1 if a torn pair was seen, 0 if none, -1 if the command
   never took effect. */
static int run_case(const hamr_ctrl_t *base, uint32_t offset, int mode, uint32_t stride)
{
    static hamr_ctrl_t c;
    uint32_t k;
    int torn = 0, done = 0, prev;
    c = *base;
    for (k = 0; k < offset; ++k) { hamr_ctrl_step(&c, vm, v, dac); }
    prev = pair_state(&c);
    if (mode == 0) {
        hamr_ctrl_step(&c, vm, v, dac);          /* the tick lands before the store */
        (void)hamr_ctrl_command(&c, REF_B, 0u);
    } else if (mode == 1) {
        (void)hamr_ctrl_command(&c, REF_B, 0u);
        hamr_ctrl_step(&c, vm, v, dac);          /* ... after it */
    } else {
        /* two stores, ref first: the tick between them sees the new ref, the old enable */
        uint32_t old = c.mailbox;
        c.mailbox = (old & 0xFFFFFF00u) | REF_B;
        hamr_ctrl_step(&c, vm, v, dac);
        c.mailbox = (old & 0xFFFF0000u) | REF_B | (((old >> 16) + 1u) << 16);
    }
    for (k = 0; k < 2u * stride + 2u; ++k) {
        int s = pair_state(&c);
        if (s >= 2 || (s != prev && !(prev == 0 && s == 1))) { torn = 1; }
        if (s == 1) { done = 1; }
        prev = s;
        hamr_ctrl_step(&c, vm, v, dac);
    }
    return torn ? 1 : (done ? 0 : -1);
}

/* ---- asynchronous part ---- */
#define RING 4096u
static hamr_ctrl_t actrl;
static volatile uint32_t ring_phase[RING];
static volatile uint32_t async_bad, async_ticks;

static void on_tick(int sig)
{
    hamr_telemetry_t t;
    (void)sig;
    hamr_ctrl_step(&actrl, vm, v, dac);
    (void)hamr_ctrl_telemetry(&actrl, &t);   /* in the tick context, after the step */
    ring_phase[t.tick % RING] = t.phase;
    if (!((t.ref == REF_A && t.enabled == 1u) || (t.ref == REF_B && t.enabled == 0u))) {
        async_bad = async_bad + 1u;
    }
    async_ticks = async_ticks + 1u;
}

int main(void)
{
    static hamr_ctrl_t base;
    uint32_t c, offset, stride = 0u, phase0, snaps = 0u, torn_snaps = 0u, retries = 0u;
    int mode, r, old_torn = 0;
    struct sigaction sa;
    struct itimerval it;
    for (c = 0; c < HAMR_N_CHANNELS; ++c) { vm[c] = 2048u; v[c] = 2048u; }
    hamr_ctrl_init(&base);
    (void)hamr_ctrl_command(&base, REF_A, 1u);
    hamr_ctrl_step(&base, vm, v, dac);          /* disabled: taken at once */
    if (pair_state(&base) != 0) { printf("enable at once failed\n"); return 1; }
    {                                           /* ticks per stride of reference A */
        static hamr_ctrl_t probe;
        probe = base;
        phase0 = probe.phase;
        do {
            hamr_ctrl_step(&probe, vm, v, dac);
            ++stride;
            if (probe.phase < phase0) { break; }
            phase0 = probe.phase;
        } while (stride < 100000u);
    }
    for (offset = 0; offset <= stride + 1u; ++offset) {
        for (mode = 0; mode < 3; ++mode) {
            r = run_case(&base, offset, mode, stride);
            if (mode < 2 && r != 0) {
                printf("offset %lu mode %d: %s\n", (unsigned long)offset, mode,
                       r > 0 ? "torn reference/enable" : "command never taken");
                return 1;
            }
            if (mode == 2 && r == 1) { old_torn = 1; }
        }
    }
    if (!old_torn && REF_B != REF_A) {
        printf("the two-store protocol did not tear: the check is blind\n");
        return 1;
    }

    hamr_ctrl_init(&actrl);
    (void)hamr_ctrl_command(&actrl, REF_A, 1u);
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_tick;
    sigemptyset(&sa.sa_mask);
    if (sigaction(SIGALRM, &sa, NULL) != 0) { return 1; }
    it.it_interval.tv_sec = 0;
    it.it_interval.tv_usec = 100;
    it.it_value = it.it_interval;
    if (setitimer(ITIMER_REAL, &it, NULL) != 0) { return 1; }
    while (async_ticks < 3000u) {
        hamr_telemetry_t t;
        uint32_t i;
        for (i = 0; i < 50u; ++i) {
            (void)hamr_ctrl_command(&actrl, REF_B, 0u);
            (void)hamr_ctrl_command(&actrl, REF_A, 1u);
        }
        if (hamr_ctrl_telemetry(&actrl, &t) == 0) {
            ++snaps;
            if (t.tick != 0u && ring_phase[t.tick % RING] != t.phase) { ++torn_snaps; }
        } else {
            ++retries;
        }
    }
    it.it_value.tv_usec = 0;
    it.it_interval.tv_usec = 0;
    (void)setitimer(ITIMER_REAL, &it, NULL);
    if (async_bad != 0u || torn_snaps != 0u) {
        printf("async: %lu torn pairs, %lu torn snapshots\n", (unsigned long)async_bad,
               (unsigned long)torn_snaps);
        return 1;
    }
    printf("ok stride %lu ticks, %lu offsets x 2 landings untorn, two-store protocol torn: %d; "
           "async %lu ticks, %lu snapshots consistent, %lu failed attempts\n",
           (unsigned long)stride, (unsigned long)(stride + 2u), old_torn,
           (unsigned long)async_ticks, (unsigned long)snaps, (unsigned long)retries);
    return 0;
}
