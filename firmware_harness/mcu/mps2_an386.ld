/* mps2-an386 (Cortex-M4F on the MPS2 board, as QEMU models it): code in ZBT SSRAM1 at
 * 0x00000000, data in SSRAM2/3 at 0x20000000. The real board has 4 MB of each; the image
 * is kept to what a mid-range Cortex-M4F part has (256 KB flash, 64 KB RAM) so that a size
 * overflow shows up here rather than on a board. */
ENTRY(reset_handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 256K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 64K
}

STACK_SIZE = 16K;

SECTIONS
{
    .text :
    {
        KEEP(*(.vectors))
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

    .data : ALIGN(8)
    {
        __data_start = .;
        *(.data .data.*)
        . = ALIGN(8);
        __data_end = .;
    } > RAM AT > FLASH
    __data_load = LOADADDR(.data);

    .bss (NOLOAD) : ALIGN(8)
    {
        __bss_start = .;
        *(.bss .bss.* COMMON)
        . = ALIGN(8);
        __bss_end = .;
    } > RAM

    /* The stack takes the top of RAM (outside .bss, so that size reports the static
     * footprint only); the link fails if it would overlap the data. */
    __stack_top = ORIGIN(RAM) + LENGTH(RAM);
    __stack_limit = __stack_top - STACK_SIZE;
    ASSERT(__bss_end <= __stack_limit, "RAM overflow: .data + .bss leave less than STACK_SIZE for the stack")
}
