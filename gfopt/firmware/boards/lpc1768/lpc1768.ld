/* NXP LPC1768: 512 KB flash at 0x0, 32 KB main SRAM at 0x10000000 (stack at its top). */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 512K
    RAM   (rwx) : ORIGIN = 0x10000000, LENGTH = 32K
}
_crp_offset = 0x2FC;
INCLUDE cortexm_sections.ld
