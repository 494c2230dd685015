/* Sections common to the Cortex-M boards; MEMORY comes from the board's script. */
ENTRY(Reset_Handler)
_estack = ORIGIN(RAM) + LENGTH(RAM);
_min_stack = 0x800;

SECTIONS
{
    .isr_vector : ALIGN(4)
    {
        KEEP(*(.isr_vector))
        /* LPC17xx: the code-read-protection word lives at a fixed offset; it
         * must never hold a CRP pattern by accident, so it gets its own slot. */
        . = DEFINED(_crp_offset) ? _crp_offset : .;
        KEEP(*(.crp))
    } > FLASH

    .text : ALIGN(4)
    {
        *(.text .text.*)
        *(.rodata .rodata.*)
        KEEP(*(.init)) KEEP(*(.fini))
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

    _sidata = LOADADDR(.data);
    .data : ALIGN(4)
    {
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > FLASH

    .bss (NOLOAD) : ALIGN(4)
    {
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM

    /* Kept across a reset (never zeroed or loaded): what a fault handler saw. */
    .noinit (NOLOAD) : ALIGN(4)
    {
        *(.noinit .noinit.*)
        . = ALIGN(4);
    } > RAM

    /* Fail the link when data, bss and the minimum stack do not fit. */
    ASSERT(ADDR(.noinit) + SIZEOF(.noinit) + _min_stack <= _estack, "RAM overflow: data + bss + stack exceed RAM")
}
