/* QEMU mps2-an385 (Cortex-M3) / mps2-an386 (Cortex-M4): 4 MiB of SRAM at 0x00000000
   holds code and data (no copy from flash); the stack tops the 4 MiB at 0x20000000. */
MEMORY
{
    RAM (rwx) : ORIGIN = 0x00000000, LENGTH = 4M
}
ENTRY(Reset_Handler)
SECTIONS
{
    .text : {
        KEEP(*(.vectors))
        *(.text*)
        *(.rodata*)
        . = ALIGN(4);
    } > RAM
    .ARM.exidx : { *(.ARM.exidx*) } > RAM
    .data : { *(.data*) . = ALIGN(4); } > RAM
    .bss (NOLOAD) : {
        __bss_start__ = .;
        *(.bss*) *(COMMON)
        . = ALIGN(8);
        __bss_end__ = .;
    } > RAM
    end = .;
    __end__ = .;
    __HeapLimit = 0x00300000;
    __stack = 0x20400000;
    _stack_top = 0x20400000;
}
