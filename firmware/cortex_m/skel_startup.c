/*
 * skel_startup.c - reset and vector table of the drop-in skeleton (no debugger, no
 * semihosting, no C library start-up): copies .data from its image in flash, zeroes .bss,
 * enables the FPU when built for hard float, then calls main(). Memory layout:
 * skel_link.ld. Unused exceptions and interrupts park in skel_default_handler.
 */
#include <stdint.h>

extern uint32_t __data_load__;
extern uint32_t __data_start__;
extern uint32_t __data_end__;
extern uint32_t __bss_start__;
extern uint32_t __bss_end__;
extern uint32_t __stack_top__;
extern int main(void);
void Reset_Handler(void);
void SysTick_Handler(void);
void UART0RX_Handler(void);

static void skel_default_handler(void) { for (;;) { } }

#define SKEL_N_IRQ 32u   /* the AN385/AN386 NVIC lines */

__attribute__((section(".vectors"), used))
static const uintptr_t skel_vectors[16u + SKEL_N_IRQ] = {
    (uintptr_t)&__stack_top__,         /* initial stack pointer */
    (uintptr_t)Reset_Handler,
    (uintptr_t)skel_default_handler,        /* NMI */
    (uintptr_t)skel_default_handler,        /* HardFault */
    (uintptr_t)skel_default_handler,        /* MemManage */
    (uintptr_t)skel_default_handler,        /* BusFault */
    (uintptr_t)skel_default_handler,        /* UsageFault */
    0u, 0u, 0u, 0u,
    (uintptr_t)skel_default_handler,        /* SVCall */
    (uintptr_t)skel_default_handler,        /* DebugMonitor */
    0u,
    (uintptr_t)skel_default_handler,        /* PendSV */
    (uintptr_t)SysTick_Handler,        /* SysTick: the control tick */
    (uintptr_t)UART0RX_Handler,        /* IRQ 0: UART 0 receive */
    (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler,
    (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler,
    (uintptr_t)skel_default_handler,
    (uintptr_t)skel_default_handler,        /* IRQ 8: timer 0 */
    (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler,
    (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler,
    (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler,
    (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler,
    (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler,
    (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler,
    (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler, (uintptr_t)skel_default_handler,
    (uintptr_t)skel_default_handler,
    (uintptr_t)skel_default_handler,   /* IRQ 31: every entry written (MISRA 9.3) */
};

void Reset_Handler(void)
{
    /* volatile: keeps gcc from turning the loops into memcpy/memset calls */
    volatile uint32_t *dst = &__data_start__;
    const volatile uint32_t *src = &__data_load__;
    while (dst < &__data_end__) {
        *dst = *src;
        ++dst;
        ++src;
    }
    dst = &__bss_start__;
    while (dst < &__bss_end__) {
        *dst = 0u;
        ++dst;
    }
#if defined(__ARM_FP)
    /* CPACR: full access to CP10 and CP11 before the first floating-point instruction */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm volatile ("dsb\n isb");
#endif
    (void)main();
    for (;;) { }
}
