/* Register access for the LPC17xx drivers.
 *
 * On the chip a register is a volatile word at its address. Built with
 * GFOPT_MMIO_MODEL (host tests), every access goes to a register-level model of
 * the peripherals instead (boards/model/lpc17xx_model.c), so that the same
 * driver code runs on the host. The CPU instructions the drivers use
 * (interrupts off/on, wait for interrupt) go the same way. */
#ifndef LPC17XX_MMIO_H
#define LPC17XX_MMIO_H

#include <stdint.h>

#ifdef GFOPT_MMIO_MODEL
uint32_t gfopt_mmio_read(uint32_t addr);
void gfopt_mmio_write(uint32_t addr, uint32_t value);
void gfopt_cpu_event(int event);
#define MMIO_READ(addr) gfopt_mmio_read((uint32_t)(addr))
#define MMIO_WRITE(addr, value) gfopt_mmio_write((uint32_t)(addr), (uint32_t)(value))
#define CPU_EVENT_IRQ_OFF 1
#define CPU_EVENT_IRQ_ON 2
#define CPU_EVENT_WFI 3
#define CPU_IRQ_OFF() gfopt_cpu_event(CPU_EVENT_IRQ_OFF)
#define CPU_IRQ_ON() gfopt_cpu_event(CPU_EVENT_IRQ_ON)
#define CPU_WFI() gfopt_cpu_event(CPU_EVENT_WFI)
#else
#define MMIO_READ(addr) (*(volatile uint32_t *)(uintptr_t)(addr))
#define MMIO_WRITE(addr, value) (*(volatile uint32_t *)(uintptr_t)(addr) = (uint32_t)(value))
#define CPU_IRQ_OFF() __asm volatile("cpsid i" ::: "memory")
#define CPU_IRQ_ON() __asm volatile("cpsie i" ::: "memory")
#define CPU_WFI() __asm volatile("wfi" ::: "memory")
#endif

/* Read-modify-write helpers. */
#define MMIO_SET(addr, bits) MMIO_WRITE((addr), MMIO_READ(addr) | (uint32_t)(bits))
#define MMIO_CLEAR(addr, bits) MMIO_WRITE((addr), MMIO_READ(addr) & ~(uint32_t)(bits))
#define MMIO_FIELD(addr, mask, value) \
    MMIO_WRITE((addr), (MMIO_READ(addr) & ~(uint32_t)(mask)) | (uint32_t)(value))

#endif /* LPC17XX_MMIO_H */
