/*
 * skel_startup.c - reset and vector table of the drop-in skeleton (no debugger, no
 * semihosting, no C library start-up): copies .data from its image in flash, zeroes .bss,
 * enables the FPU when built for hard float, then calls main(). Memory layout:
 * skel_link.ld. Unused exceptions and interrupts park in Default_Handler.
 */
#include <stdint.h>

extern uint32_t __data_load__, __data_start__, __data_end__, __bss_start__, __bss_end__;
extern uint32_t __stack_top__;
extern int main(void);
void Reset_Handler(void);
void SysTick_Handler(void);
void UART0RX_Handler(void);

static void Default_Handler(void) { for (;;) { } }

#define SKEL_N_IRQ 32u   /* the AN385/AN386 NVIC lines */

__attribute__((section(".vectors"), used))
static const uintptr_t skel_vectors[16u + SKEL_N_IRQ] = {
    (uintptr_t)&__stack_top__,         /* initial stack pointer */
    (uintptr_t)Reset_Handler,
    (uintptr_t)Default_Handler,        /* NMI */
    (uintptr_t)Default_Handler,        /* HardFault */
    (uintptr_t)Default_Handler,        /* MemManage */
    (uintptr_t)Default_Handler,        /* BusFault */
    (uintptr_t)Default_Handler,        /* UsageFault */
    0u, 0u, 0u, 0u,
    (uintptr_t)Default_Handler,        /* SVCall */
    (uintptr_t)Default_Handler,        /* DebugMonitor */
    0u,
    (uintptr_t)Default_Handler,        /* PendSV */
    (uintptr_t)SysTick_Handler,        /* SysTick: the control tick */
    (uintptr_t)UART0RX_Handler,        /* IRQ 0: UART 0 receive */
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler,        /* IRQ 8: timer 0 */
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler, (uintptr_t)Default_Handler, (uintptr_t)Default_Handler,
    (uintptr_t)Default_Handler,
};

void Reset_Handler(void)
{
    /* volatile: keeps gcc from turning the loops into memcpy/memset calls */
    volatile uint32_t *dst = &__data_start__;
    const volatile uint32_t *src = &__data_load__;
    while (dst < &__data_end__) { *dst++ = *src++; }
    for (dst = &__bss_start__; dst < &__bss_end__; ++dst) { *dst = 0u; }
#if defined(__ARM_FP)
    /* CPACR: full access to CP10 and CP11 before the first floating-point instruction */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm volatile ("dsb\n isb");
#endif
    (void)main();
    for (;;) { }
}
