/*
 * skel_main.c - a firmware skeleton that boots without a debugger on QEMU mps2-an386
 * (Cortex-M4) and mps2-an385 (Cortex-M3): reset (skel_startup.c), a timer interrupt at
 * the loop rate (SysTick) that runs the control tick (hamr_fw_tick() of hamr_fw.c over the HAL of
 * hal_qemu.c), and a serial link on UART 0 carrying telemetry out and commands in, framed
 * by hamr_link.c (COBS + CRC-16). No semihosting, no C library start-up, no heap.
 *
 * The core is reached only through hamr_fw.h (hamr_fw_tick, hamr_fw_command,
 * hamr_fw_integral, hamr_fw_telemetry), so this file builds unchanged for a core of any symbol prefix (the
 * generated hamr_ctrl.h maps the names).
 *
 * Contexts: SysTick_Handler (priority 0) runs the tick and, every SKEL_TELEMETRY_DIV ticks,
 * takes the snapshot (the core's record through hamr_fw_telemetry(), allowed in the tick
 * after the step, plus this file's counters and the DAC counts of the same tick);
 * UART0RX_Handler (priority 1) only moves received bytes into a ring; main() decodes
 * frames, applies commands and sends telemetry; while it waits to send a byte it keeps
 * decoding the received ones, so a command (a disable) is applied within a few bytes' time
 * of its frame even while a long telemetry frame goes out (the acks wait in a queue). The
 * first tick after a command takes a snapshot of its own (held until main has sent it), so
 * the host sees the tick the command reached the DAC. The command goes through the core's
 * single-word mailbox (hamr_fw_command), safe against the tick by itself; interrupts are
 * masked around it only so that the ack's tick stamp names exactly the last tick before
 * the command (the host-side replay of a test relies on it). The snapshot is a
 * sequence-counted copy: main() retries when a tick interrupted its read.
 *
 * Payload types (first byte; then a frame counter byte; little endian):
 *   target -> host
 *     0x80 boot:      uint32 0x524D4148 ("HAMR", an initialised variable: proves the
 *                     .data copy from flash), uint32 telemetry bytes, uint32 loop rate
 *                     Hz, uint16 DAC u_0 count
 *     0x81 telemetry: uint32 period, uint32 ticks run, uint32 ticks missed,
 *                     uint32 bad frames received, uint16 dac[HAMR_N_CHANNELS], the core's telemetry
 *                     struct as bytes (every SKEL_TELEMETRY_DIV ticks)
 *     0x82 ack:       uint8 type acknowledged, uint8 status (0 done, 1 rejected by the
 *                     core, 2 bad length, 3 unknown type), uint32 ticks run when applied,
 *                     uint32 tick period when applied, uint32 tick period in which the
 *                     frame's last byte arrived (the latency of a command: the telemetry
 *                     frame of the first tick after it, sent for every command, names its
 *                     period)
 *   host -> target
 *     0x01 command:   uint8 reference index, uint8 enable (0/1)
 *     0x02 stall:     uint16 n (1..999): the next tick's interrupt overruns so that n
 *                     ticks are missed (test of hal_missed_ticks; a diagnostic, remove
 *                     it from a flight build)
 *     0x03 integral:  uint8 enable (0: integral action off, a rig's fixed floor; else on)
 */
#include <stdint.h>
#include <string.h>
#include "mps2.h"
#include "hal_qemu.h"
#include "hamr_link.h"
#include "hamr_fw.h"

#ifndef SKEL_DAC_U0
#define SKEL_DAC_U0 HAMR_DAC_U0
#endif
#ifndef SKEL_TELEMETRY_DIV
#define SKEL_TELEMETRY_DIV 25u   /* 100 Hz at 2.5 kHz: ~21 kB/s of the 92 kB/s at 921600 baud */
#endif
#define SKEL_BAUDDIV (MPS2_SYSCLK_HZ / 921600u)
/* Idle between interrupts: WFI on a board. Under `qemu-system-arm -icount ...,sleep=off`
   a WFI wakes one loop period late (measured: every interrupt comes 2 periods apart, each
   reported as one missed tick), so QEMU runs build with -DSKEL_IDLE_BUSY=1. */
#ifndef SKEL_IDLE_BUSY
#define SKEL_IDLE_BUSY 0
#endif

void SysTick_Handler(void);
void UART0RX_Handler(void);
extern uint32_t skel_boot_magic;

typedef struct {
    uint32_t period;
    uint32_t ticks;
    uint32_t missed;
    uint32_t bad_frames;
    uint16_t dac[HAMR_N_CHANNELS];
    int tel_rc;               /* hamr_fw_telemetry()'s return: 0, else not sent (torn) */
    hamr_telemetry_t tel;
} skel_snapshot_t;

/* a telemetry payload: type, counter, 4 uint32, the DAC counts, the core's record */
#define SKEL_TEL_DAC 18u
#define SKEL_TEL_REC (SKEL_TEL_DAC + (2u * HAMR_N_CHANNELS))
#define SKEL_TEL_PAYLOAD (SKEL_TEL_REC + (uint32_t)sizeof(hamr_telemetry_t))
typedef char skel_requires_telemetry_in_a_frame[(SKEL_TEL_PAYLOAD <= HAMR_LINK_MAX_PAYLOAD) ? 1 : -1];

static volatile uint32_t ticks_run;
static volatile uint32_t stall_periods;
static volatile uint32_t snap_seq;            /* odd while the ISR writes snap */
static skel_snapshot_t snap;
static volatile uint32_t bad_frames;
static volatile uint8_t rx_ring[256];
static volatile uint32_t rx_stamp[256];       /* the tick period each byte arrived in */
static volatile uint32_t rx_head;   /* written by the ISR only */
static volatile uint32_t rx_tail;   /* written by main() only */
static volatile uint32_t snap_cmd;            /* main: 1 = snapshot the next tick (a command) */
static volatile uint32_t snap_held;           /* ISR: 1 = that snapshot is not sent yet */

/* acknowledgements waiting to be sent (main() only): a command is applied while a frame
   goes out, its ack follows that frame */
typedef struct {
    uint8_t type;
    uint8_t status;
    uint32_t ticks;
    uint32_t period;
    uint32_t frame_period;
} skel_ack_t;
#define SKEL_ACKS 8u
static skel_ack_t ack_q[SKEL_ACKS];
static uint32_t ack_head;
static uint32_t ack_tail;
static hamr_link_rx_t rx;
static void skel_poll_rx(void);
uint32_t skel_boot_magic = 0x524D4148u;   /* in .data (external: not folded): copied from flash at reset */

#define SKEL_BARRIER() __asm volatile ("" ::: "memory")

/* Interrupts off and on again around a few instructions of main(), which always runs with
   them on (no state to save). */
static void irq_disable(void)
{
    __asm volatile ("cpsid i" ::: "memory");
}

static void irq_enable(void)
{
    __asm volatile ("cpsie i" ::: "memory");
}

static void skel_put_u32(uint8_t *p, uint32_t x)
{
    p[0] = (uint8_t)(x & 0xFFu);
    p[1] = (uint8_t)((x >> 8) & 0xFFu);
    p[2] = (uint8_t)((x >> 16) & 0xFFu);
    p[3] = (uint8_t)(x >> 24);
}

static void uart_send(const uint8_t *p, uint32_t n)
{
    uint32_t i;
    for (i = 0u; i < n; ++i) {
        /* decode what arrived while the FIFO drains: commands do not wait for the frame */
        while ((MPS2_UART0->state & MPS2_UART_TXFULL) != 0u) { skel_poll_rx(); }
        MPS2_UART0->data = p[i];
    }
}

static void send_payload(uint8_t *payload, uint32_t n)
{
    static uint8_t tx_seq;   /* frame counter, main() only */
    uint8_t frame[HAMR_LINK_MAX_FRAME];
    uint32_t len;
    payload[1] = tx_seq;
    tx_seq = (uint8_t)(tx_seq + 1u);
    len = hamr_link_encode(payload, n, frame);
    uart_send(frame, len);
}

void SysTick_Handler(void)
{
    uint32_t t;
    hamr_fw_tick();
    t = ticks_run + 1u;
    ticks_run = t;
    /* the periodic snapshot, or the first tick after a command; one the host has not got
       yet (a command's) is not overwritten */
    if ((snap_cmd != 0u) || (((t % SKEL_TELEMETRY_DIV) == 0u) && (snap_held == 0u))) {
        snap_seq = snap_seq + 1u;
        SKEL_BARRIER();
        /* snap_cmd: set by main() with interrupts masked, cleared here */
        snap_held = snap_cmd;
        snap_cmd = 0u;
        snap.period = hal_qemu_period();
        snap.ticks = t;
        snap.missed = hal_qemu_missed_total();
        snap.bad_frames = bad_frames;
        hal_qemu_dac(snap.dac);
        (void)memset(&snap.tel, 0, sizeof snap.tel);   /* padding bytes compare equal */
        /* in the tick after the step nothing can preempt the copy: the core's sequence
           check passes at the first attempt, so 0 is the only outcome here */
        snap.tel_rc = hamr_fw_telemetry(&snap.tel);
        SKEL_BARRIER();
        snap_seq = snap_seq + 1u;
    }
    if (stall_periods != 0u) {
        hal_qemu_overrun(stall_periods);   /* the next n ticks pass unserved */
        stall_periods = 0u;
    }
}

void UART0RX_Handler(void)
{
    /* Clear first, then drain: a byte that arrives after the last RXFULL check raises
       the interrupt again. Clearing after the drain could drop that interrupt and leave
       the byte (and the UART, which holds further bytes while RXFULL) stuck. */
    MPS2_UART0->intstatus = MPS2_UART_INT_RX;
    while ((MPS2_UART0->state & MPS2_UART_RXFULL) != 0u) {
        uint32_t h = rx_head;
        uint8_t b = (uint8_t)(MPS2_UART0->data & 0xFFu);
        if ((uint32_t)(h - rx_tail) < sizeof rx_ring) {   /* else the byte is lost */
            rx_ring[h % sizeof rx_ring] = b;
            rx_stamp[h % sizeof rx_ring] = hal_qemu_period();
            rx_head = h + 1u;
        }
    }
}

/* Queue an ack (sent by main() after the frame going out); a full queue drops it. */
static void queue_ack(uint8_t type, uint8_t status, uint32_t ticks, uint32_t frame_period)
{
    if ((uint32_t)(ack_head - ack_tail) < SKEL_ACKS) {
        skel_ack_t *a = &ack_q[ack_head % SKEL_ACKS];
        a->type = type;
        a->status = status;
        a->ticks = ticks;
        a->period = hal_qemu_period();
        a->frame_period = frame_period;
        ack_head = ack_head + 1u;
    }
}

static void send_ack(const skel_ack_t *a)
{
    uint8_t p[16];
    p[0] = 0x82u;
    p[2] = a->type;
    p[3] = a->status;
    skel_put_u32(&p[4], a->ticks);
    skel_put_u32(&p[8], a->period);
    skel_put_u32(&p[12], a->frame_period);
    send_payload(p, sizeof p);
}

static void handle(const uint8_t *p, uint32_t n, uint32_t frame_period)
{
    uint32_t t;
    int rc;
    if ((p[0] == 0x01u) || (p[0] == 0x02u)) {
        if (n != 3u) {
            queue_ack(p[0], 2u, ticks_run, frame_period);
        } else if (p[0] == 0x01u) {
            irq_disable();
            rc = hamr_fw_command(p[1], p[2]);
            t = ticks_run;
            snap_cmd = 1u;
            irq_enable();
            queue_ack(p[0], (rc == 0) ? (uint8_t)0u : (uint8_t)1u, t, frame_period);
        } else {
            t = (uint32_t)p[1] | ((uint32_t)p[2] << 8);
            if ((t == 0u) || (t > 999u)) {
                queue_ack(p[0], 1u, ticks_run, frame_period);
            } else {
                stall_periods = t;
                queue_ack(p[0], 0u, ticks_run, frame_period);
            }
        }
    } else if (p[0] == 0x03u) {
        if (n != 2u) {
            queue_ack(p[0], 2u, ticks_run, frame_period);
        } else {
            hamr_fw_integral(p[1]);   /* one byte store: safe against the tick */
            queue_ack(p[0], 0u, ticks_run, frame_period);
        }
    } else {
        queue_ack(p[0], 3u, ticks_run, frame_period);
    }
}

/* Decode the received bytes; a whole frame is handled at once (its ack queued). */
static void skel_poll_rx(void)
{
    static uint8_t rx_payload[HAMR_LINK_MAX_PAYLOAD + 2u];
    uint32_t len;
    while (rx_tail != rx_head) {
        const uint32_t at = rx_tail % sizeof rx_ring;
        const uint8_t b = rx_ring[at];
        const uint32_t stamp = rx_stamp[at];
        rx_tail = rx_tail + 1u;
        if (hamr_link_rx_byte(&rx, b, rx_payload, &len) != 0) { handle(rx_payload, len, stamp); }
        bad_frames = rx.bad_frames;
    }
}

static void send_telemetry(const skel_snapshot_t *s)
{
    uint8_t p[SKEL_TEL_PAYLOAD];
    const uint8_t *tel;
    uint32_t c;
    p[0] = 0x81u;
    skel_put_u32(&p[2], s->period);
    skel_put_u32(&p[6], s->ticks);
    skel_put_u32(&p[10], s->missed);
    skel_put_u32(&p[14], s->bad_frames);
    for (c = 0u; c < HAMR_N_CHANNELS; ++c) {
        p[SKEL_TEL_DAC + (2u * c)] = (uint8_t)(s->dac[c] & 0xFFu);
        p[SKEL_TEL_DAC + (2u * c) + 1u] = (uint8_t)(s->dac[c] >> 8);
    }
    tel = (const uint8_t *)&s->tel;   /* the record as bytes (host order: both ends little endian) */
    for (c = 0u; c < (uint32_t)sizeof s->tel; ++c) { p[SKEL_TEL_REC + c] = tel[c]; }
    send_payload(p, sizeof p);
}

int main(void)
{
    static skel_snapshot_t copy;
    uint32_t sent_seq = 0u;
    uint8_t boot[16];

    MPS2_UART0->bauddiv = SKEL_BAUDDIV;
    MPS2_UART0->ctrl = MPS2_UART_TX_EN | MPS2_UART_RX_EN | MPS2_UART_RX_INTEN;
    hamr_link_rx_init(&rx);
    hamr_fw_init();
    boot[0] = 0x80u;
    skel_put_u32(&boot[2], skel_boot_magic);
    skel_put_u32(&boot[6], (uint32_t)sizeof(hamr_telemetry_t));
    skel_put_u32(&boot[10], HAL_QEMU_LOOP_HZ);
    boot[14] = (uint8_t)((uint32_t)SKEL_DAC_U0 & 0xFFu);
    boot[15] = (uint8_t)((uint32_t)SKEL_DAC_U0 >> 8);
    send_payload(boot, sizeof boot);

    SCB_SHPR3 = SCB_SHPR3 & 0x00FFFFFFu;   /* SysTick priority 0: the tick preempts all */
    NVIC_IPR[MPS2_IRQ_UART0_RX] = 0x80u;
    NVIC_ISER0 = 1u << MPS2_IRQ_UART0_RX;
    hal_qemu_start();

    for (;;) {
        uint32_t s1;
        uint32_t s2;
        uint32_t held;
        skel_poll_rx();
        while (ack_tail != ack_head) {
            /* sending may queue more (polled commands); each is sent once */
            const skel_ack_t a = ack_q[ack_tail % SKEL_ACKS];
            ack_tail = ack_tail + 1u;
            send_ack(&a);
        }
        do {
            s1 = snap_seq;
            SKEL_BARRIER();
            copy = snap;
            SKEL_BARRIER();
            held = snap_held;
            s2 = snap_seq;
        } while ((s1 != s2) || ((s1 & 1u) != 0u));
        if (s1 != sent_seq) {
            sent_seq = s1;
            if (held != 0u) { snap_held = 0u; }   /* copied: the next periodic one may replace it */
            if (copy.tel_rc == 0) { send_telemetry(&copy); }
        }
#if SKEL_IDLE_BUSY == 0
        __asm volatile ("wfi");
#endif
    }
}
