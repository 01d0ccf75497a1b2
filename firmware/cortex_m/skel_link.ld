/* Flash + RAM layout of the drop-in skeleton on QEMU mps2-an385 / mps2-an386 (mps2.h):
   code, constants and the initial image of .data in "flash" (SSRAM1 at 0), .data copied
   to and .bss zeroed in RAM (SSRAM2/3 at 0x20000000) by skel_startup.c; the stack tops
   RAM. On a board with real flash only the two ORIGIN/LENGTH lines change. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
ENTRY(Reset_Handler)
SECTIONS
{
    .text : {
        KEEP(*(.vectors))
        *(.text*)
        *(.rodata*)
        . = ALIGN(4);
    } > FLASH
    .ARM.exidx : { *(.ARM.exidx*) } > FLASH
    .data : {
        . = ALIGN(4);
        __data_start__ = .;
        *(.data*)
        . = ALIGN(4);
        __data_end__ = .;
    } > RAM AT > FLASH
    __data_load__ = LOADADDR(.data);
    .bss (NOLOAD) : {
        . = ALIGN(4);
        __bss_start__ = .;
        *(.bss*) *(COMMON)
        . = ALIGN(8);
        __bss_end__ = .;
    } > RAM
    end = .;
    __end__ = .;
    __stack_top__ = ORIGIN(RAM) + LENGTH(RAM);
    ASSERT(__bss_end__ + 0x4000 <= __stack_top__, "RAM: less than 16 KiB left for the stack")
}
