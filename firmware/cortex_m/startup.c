/* Minimal Cortex-M startup for QEMU's mps2 boards: vector table, FPU enable when built
   for hard float, then newlib's _start (semihosting: printf to the host, clean exit). */
#include <stdint.h>

extern void _start(void);
void Reset_Handler(void);
static void startup_default_handler(void) { for (;;) { } }

__attribute__((section(".vectors"), used))
static const uintptr_t vectors[16] = {
    (uintptr_t)0x20400000u,          /* initial stack pointer */
    (uintptr_t)Reset_Handler,
    (uintptr_t)startup_default_handler, (uintptr_t)startup_default_handler, (uintptr_t)startup_default_handler,
    (uintptr_t)startup_default_handler, (uintptr_t)startup_default_handler, 0, 0, 0, 0,
    (uintptr_t)startup_default_handler, (uintptr_t)startup_default_handler, 0,
    (uintptr_t)startup_default_handler, (uintptr_t)startup_default_handler,
};

void Reset_Handler(void)
{
#if defined(__ARM_FP)
    /* CPACR: full access to CP10 and CP11 before the first floating-point instruction */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm volatile ("dsb\n isb");
#endif
    _start();
    for (;;) { }
}
