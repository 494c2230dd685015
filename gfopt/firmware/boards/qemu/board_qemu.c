/* QEMU mps2-an385 board: Cortex-M3 with a CMSDK APB UART0 standing in for the
 * LPC1768's UART0. The main loop reads the one-byte receive buffer (QEMU holds
 * bytes back while it is full, so none are lost) and sleeps in WFI until the
 * receive interrupt when idle.
 *
 * Built with GFOPT_QEMU_SENSORS, it also has four simulated ADXL345
 * (adxl345_sim.c) read through the real ADXL345 driver and chip layer at a
 * SysTick sample clock, with a scripted fault: a sensor fault reported through
 * the real protocol.
 *
 * The watchdog is the AN385's CMSDK APB watchdog (0x40008000, its interrupt on
 * NMI): 2 s (QEMU runs its clock in host time, which a loaded machine stalls),
 * fed by the main loop like the LPC1768's. Its timeout raises NMI, whose
 * handler records it and resets the core; NMI has no other source on this
 * board, so the next boot reports a recorded NMI as a watchdog reset. SysTick
 * runs at the sample rate in every build, so that an idle main loop wakes and
 * feeds it. */
#include "cortexm_handlers.h"
#include "cortexm_scb.h"
#include "gfopt_board.h"
#include "gfopt_protocol.h"
#include "gfopt_sensor_board.h"

#include "gfopt_layout.h"
#ifdef GFOPT_QEMU_SENSORS
#include "adxl345_sim.h"
#endif

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define SYST_ENABLE (1u << 0)
#define SYST_TICKINT (1u << 1)
#define SYST_CPU_CLOCK (1u << 2)
#define CPU_CLOCK_HZ 25000000u

#if defined(GFOPT_QEMU_SENSORS) && GFOPT_NUM_CHIPS > ADXL345_SIM_CHIPS
#error "the simulated sensors are four ADXL345 on two buses"
#endif

#define WDOG_BASE 0x40008000u
#define WDOG_LOAD (*(volatile uint32_t *)(WDOG_BASE + 0x000u))
#define WDOG_CTRL (*(volatile uint32_t *)(WDOG_BASE + 0x008u))
#define WDOG_INTCLR (*(volatile uint32_t *)(WDOG_BASE + 0x00Cu))
#define WDOG_LOCK (*(volatile uint32_t *)(WDOG_BASE + 0xC00u))
#define WDOG_UNLOCK 0x1ACCE551u
#define WDOG_INTEN 1u
#define WDOG_RESEN 2u
#define WATCHDOG_S 2u

void SysTick_Handler(void);
void SysTick_Handler(void)
{
#ifdef GFOPT_QEMU_SENSORS
    adxl345_sim_tick();
#endif
    if (gfopt_board_sample_due) {
        gfopt_board_sample_overruns++; /* the last period's sample is not taken yet */
    }
    gfopt_board_sample_due = 1u;
}

#define UART0_BASE 0x40004000u
#define UART_DATA (*(volatile uint32_t *)(UART0_BASE + 0x00u))
#define UART_STATE (*(volatile uint32_t *)(UART0_BASE + 0x04u))
#define UART_CTRL (*(volatile uint32_t *)(UART0_BASE + 0x08u))
#define UART_INTCLEAR (*(volatile uint32_t *)(UART0_BASE + 0x0Cu))
#define UART_BAUDDIV (*(volatile uint32_t *)(UART0_BASE + 0x10u))
#define IRQ_UART0_RX 0u
#define CTRL_RX_INT_EN 0x8u
#define INT_RX 0x2u
#define STATE_TX_FULL 0x1u
#define STATE_RX_FULL 0x2u
#define CTRL_TX_EN 0x1u
#define CTRL_RX_EN 0x2u

/* The AN385 peripheral clock. */
#define APB_CLOCK_HZ 25000000u
#ifndef GFOPT_UART_BAUD
#define GFOPT_UART_BAUD 115200u
#endif

/* The AN385 has no reset-source register: only a fault handler's record. */
static gfopt_reset_info_t reset_info;

void board_init(void)
{
    cortexm_fault_record_t fault;
    *(volatile uint32_t *)SCB_SHCSR |= SHCSR_FAULTS_ENABLE;
    const int had_fault = cortexm_take_fault_record(&fault);
    if (had_fault && fault.code == GFOPT_FAULT_NMI) {
        reset_info.cause = GFOPT_RESET_WATCHDOG; /* the watchdog is the only NMI source */
    } else if (had_fault) {
        reset_info.cause = GFOPT_RESET_FAULT;
        reset_info.fault = (uint8_t)fault.code;
        reset_info.fault_pc = fault.pc;
    }
    WDOG_LOCK = WDOG_UNLOCK;
    WDOG_LOAD = APB_CLOCK_HZ * WATCHDOG_S;
    WDOG_CTRL = WDOG_INTEN | WDOG_RESEN;
    WDOG_LOCK = 0u;
    UART_BAUDDIV = APB_CLOCK_HZ / GFOPT_UART_BAUD;
    /* The receive interrupt only wakes the core from WFI (board_idle): the
     * main loop reads the byte. */
    UART_CTRL = CTRL_TX_EN | CTRL_RX_EN | CTRL_RX_INT_EN;
    *(volatile uint32_t *)NVIC_ISER0 = 1u << IRQ_UART0_RX;
#ifdef GFOPT_QEMU_SENSORS
    adxl345_sim_init();
    (void)gfopt_sensors_init(&gfopt_board_sensors, GFOPT_NUM_CHIPS, adxl345_sim_buses,
                             adxl345_rate_code(GFOPT_SAMPLE_RATE_HZ));
#endif
    SYST_RVR = (uint32_t)((float)CPU_CLOCK_HZ / GFOPT_SAMPLE_RATE_HZ + 0.5f) - 1u;
    SYST_CVR = 0u;
    SYST_CSR = SYST_ENABLE | SYST_TICKINT | SYST_CPU_CLOCK;
}

int board_read_byte(void)
{
    if (UART_STATE & STATE_RX_FULL) {
        return (int)(UART_DATA & 0xFFu);
    }
    return -1;
}

void board_write(const uint8_t *data, size_t len)
{
    size_t i;
    for (i = 0; i < len; ++i) {
        while (UART_STATE & STATE_TX_FULL) {
        }
        UART_DATA = data[i];
    }
}

void UART0RX_IRQHandler(void);
void UART0RX_IRQHandler(void) { UART_INTCLEAR = INT_RX; }

/* Interrupts off, check, wait, interrupts on (as on the LPC1768): a byte that
 * arrives after the check leaves its interrupt pending, which ends the wait.
 * Sleeping instead of polling leaves the host's CPU to QEMU's I/O thread. */
void board_idle(void)
{
    __asm volatile("cpsid i" ::: "memory");
    if (!(UART_STATE & STATE_RX_FULL) && !gfopt_board_sample_due) {
        __asm volatile("wfi" ::: "memory");
    }
    __asm volatile("cpsie i" ::: "memory");
}

uint8_t board_id(void) { return GFOPT_BOARD_QEMU; }

void board_reset_info(gfopt_reset_info_t *info) { *info = reset_info; }
void board_watchdog_feed(void)
{
    WDOG_LOCK = WDOG_UNLOCK;
    WDOG_INTCLR = 1u; /* clears the interrupt and reloads the counter */
    WDOG_LOCK = 0u;
}
