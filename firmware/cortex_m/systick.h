/* SysTick as an instruction counter under `qemu-system-arm -icount shift=6`: with the
   processor clock source (CSR = 5) it counts at 25 MHz, 40 ns a count, while every
   instruction advances virtual time by 64 ns; instructions = counts * 40 / 64. */
#ifndef HAMR_SYSTICK_H
#define HAMR_SYSTICK_H
#include <stdint.h>
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
static inline void systick_start(void) { SYST_RVR = 0x00FFFFFFu; SYST_CVR = 0u; SYST_CSR = 5u; }
static inline uint32_t systick_now(void) { return SYST_CVR; }
#endif
