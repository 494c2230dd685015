/* QEMU mps2-an385: code in SSRAM1 at 0x0, data in SSRAM2 at 0x20000000. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
INCLUDE cortexm_sections.ld
