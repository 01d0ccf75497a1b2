/*
 * mps2.h - the few registers of QEMU's mps2-an385 (Cortex-M3) / mps2-an386 (Cortex-M4)
 * boards that the skeleton uses (ARM AN385/AN386 memory map, QEMU hw/arm/mps2.c).
 *
 *   0x00000000  ZBT SSRAM1, 4 MiB: used as the flash (code, constants, .data's image)
 *   0x20000000  ZBT SSRAM2/3, 4 MiB: RAM (.data, .bss, stack)
 *   0x40000000  CMSDK APB timer 0 (IRQ 8)    0x40001000  timer 1 (IRQ 9)
 *               (QEMU 7.2 raises timer 0's interrupt every second period, measured with
 *               SysTick and timer 1: the skeleton ticks from SysTick instead)
 *   0x40004000  CMSDK APB UART 0 (RX IRQ 0, TX IRQ 1); QEMU connects it to serial0
 *   All APB peripherals run on the 25 MHz system clock.
 */
#ifndef HAMR_MPS2_H
#define HAMR_MPS2_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define MPS2_SYSCLK_HZ 25000000u

typedef struct {
    volatile uint32_t ctrl;       /* bit 0 enable, bit 3 interrupt enable */
    volatile uint32_t value;      /* counts down to 0, then reloads */
    volatile uint32_t reload;     /* period = reload + 1 counts; writing it sets value */
    volatile uint32_t intstatus;  /* bit 0; write 1 to clear */
} mps2_timer_t;

typedef struct {
    volatile uint32_t data;
    volatile uint32_t state;      /* bit 0 TX full, bit 1 RX full */
    volatile uint32_t ctrl;       /* bit 0 TX enable, bit 1 RX enable, bit 3 RX interrupt */
    volatile uint32_t intstatus;  /* bit 0 TX, bit 1 RX; write 1 to clear */
    volatile uint32_t bauddiv;    /* >= 16 */
} mps2_uart_t;

#define MPS2_TIMER1 ((mps2_timer_t *)0x40001000u)
#define MPS2_UART0 ((mps2_uart_t *)0x40004000u)
#define MPS2_TIMER_EN 1u
#define MPS2_UART_TXFULL 1u
#define MPS2_UART_RXFULL 2u
#define MPS2_UART_TX_EN 1u
#define MPS2_UART_RX_EN 2u
#define MPS2_UART_RX_INTEN 8u
#define MPS2_UART_INT_RX 2u

#define MPS2_IRQ_UART0_RX 0u

/* SysTick (every Cortex-M): the loop timer. CSR bit 0 enable, 1 interrupt, 2 processor
   clock (25 MHz here); the interrupt comes every RVR + 1 counts. */
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define SYST_CSR_ENABLE 1u
#define SYST_CSR_TICKINT 2u
#define SYST_CSR_CPUCLK 4u
/* System handler priority of SysTick (SHPR3 bits 31..24) */
#define SCB_SHPR3 (*(volatile uint32_t *)0xE000ED20u)

/* NVIC: set-enable and priority (8 bits a line, the implemented ones at the top) */
#define NVIC_ISER0 (*(volatile uint32_t *)0xE000E100u)
#define NVIC_IPR ((volatile uint8_t *)0xE000E400u)

#ifdef __cplusplus
}
#endif

#endif
