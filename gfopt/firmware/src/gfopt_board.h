/* The thin layer each board provides to the portable firmware (gfopt_app.c). */
#ifndef GFOPT_BOARD_H
#define GFOPT_BOARD_H

#include <stddef.h>
#include <stdint.h>

/* Most chips a board wires (bits of the chip bitmaps). */
#define GFOPT_MAX_CHIPS 8u

/* Counters of one chip, kept by the board since boot. */
typedef struct {
    uint32_t errors;     /* failed reads (any driver error) */
    uint32_t duplicates; /* reads without new data (DATA_READY clear) */
    uint32_t skips;      /* samples the chip overwrote unread (OVERRUN set) */
    uint32_t recoveries; /* bus clears and re-initialisations after an error */
    uint8_t last_error;  /* driver error code of the last failure (adxl345.h), 0 none */
} gfopt_chip_stats_t;

/* Why the board last reset (GFOPT_RESET_* bits, LPC17xx RSID where it has one)
 * and the fault the handlers recorded before it (GFOPT_FAULT_*, 0 none). */
#define GFOPT_RESET_POWER_ON 0x01u
#define GFOPT_RESET_PIN 0x02u
#define GFOPT_RESET_WATCHDOG 0x04u
#define GFOPT_RESET_BROWN_OUT 0x08u
#define GFOPT_RESET_FAULT 0x10u /* a fault handler reset the core (fault holds why) */

#define GFOPT_FAULT_NONE 0u
#define GFOPT_FAULT_NMI 1u
#define GFOPT_FAULT_HARD 2u
#define GFOPT_FAULT_MEMMANAGE 3u
#define GFOPT_FAULT_BUS 4u
#define GFOPT_FAULT_USAGE 5u
#define GFOPT_FAULT_UNEXPECTED_IRQ 6u

typedef struct {
    uint8_t cause;     /* GFOPT_RESET_* bits (0: the board cannot tell) */
    uint8_t fault;     /* GFOPT_FAULT_* recorded before the reset */
    uint32_t fault_pc; /* the stacked program counter of that fault */
} gfopt_reset_info_t;

/* Clocks, UART, sensors, timers and watchdog where the board has them. */
void board_init(void);
/* One received byte, or -1 when none is waiting. */
int board_read_byte(void);
/* Send len bytes (blocks until they are queued). */
void board_write(const uint8_t *data, size_t len);
/* GFOPT_BOARD_HOST, GFOPT_BOARD_QEMU or GFOPT_BOARD_LPC1768. */
uint8_t board_id(void);
/* Chips the board wires (0: none) and the bitmap of those that answered
 * (DEVID 0xE5) at the last initialisation. */
uint8_t board_chip_count(void);
uint8_t board_chips_present(void);
/* Sample periods whose tick came before the previous sample was taken (0 on a
 * board without a sample timer). */
uint32_t board_sample_overruns(void);
/* Nonzero once per sample-timer period (clears itself). */
int board_sample_due(void);
/* Read every chip into counts (counts[i] = sign * register of signal i, layout
 * order); returns the bitmap of chips read, all chips' bits when the sample is
 * whole. A failed chip's signals are left as they were. */
uint8_t board_read_sensors(int16_t *counts);
/* Counters of chip `chip` (< board_chip_count()). */
const gfopt_chip_stats_t *board_chip_stats(unsigned chip);
/* Why the board last reset. */
void board_reset_info(gfopt_reset_info_t *info);
/* Feed the watchdog (the main loop calls it once per pass). */
void board_watchdog_feed(void);
/* Called when the main loop found nothing to do: sleep until an interrupt,
 * unless work arrived meanwhile. Interrupts off, check for a received byte or
 * a due sample, wait for interrupt, interrupts on: an interrupt between the
 * check and the wait stays pending and ends the wait, so none is lost. */
void board_idle(void);

#endif /* GFOPT_BOARD_H */
