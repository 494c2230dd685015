/* Host board: the firmware as a POSIX process serving a pseudo-terminal.
 *
 * It opens a pty pair, prints "char device redirected to /dev/pts/N" (the
 * line QEMU prints, so the harness treats both boards alike) and then serves
 * the master side. It exits when its parent dies.
 *
 * Its watchdog counts the process's own CPU time (ITIMER_VIRTUAL: a stalled
 * main loop spins, while a loaded machine that merely delays the process does
 * not fire it), 250 ms from each feed. On a timeout the board resets as a chip
 * does: the process executes itself afresh on the same pty (the descriptor is
 * inherited), all state lost, and its hello reports a watchdog reset.
 */
#define _XOPEN_SOURCE 700
#define _DEFAULT_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>
#ifdef __linux__
#include <signal.h>
#include <sys/prctl.h>
#endif
#include <sys/time.h>

#include "gfopt_board.h"
#include "gfopt_protocol.h"

static int master_fd = -1;
static uint8_t reset_cause = GFOPT_RESET_POWER_ON;
#define WATCHDOG_US 250000
#define RESET_ENV "GFOPT_HOST_BOARD_RESET"
static char reset_env[64];
static char *reset_envp[] = {reset_env, NULL};
static char *reset_argv[] = {"gfopt-host", NULL};

/* The watchdog fired: start afresh on the same pty (async-signal-safe). */
static void watchdog_reset(int sig)
{
    (void)sig;
    execve("/proc/self/exe", reset_argv, reset_envp);
    _exit(3);
}

static void watchdog_init(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = watchdog_reset;
    sa.sa_flags = SA_NODEFER; /* the new image must not start with the signal blocked */
    sigaction(SIGVTALRM, &sa, NULL);
    snprintf(reset_env, sizeof reset_env, RESET_ENV "=%d", master_fd);
}
static uint8_t rx_buf[4096];
static ssize_t rx_len = 0, rx_pos = 0;

void board_init(void)
{
    struct termios tio;
    int slave_fd;
    const char *name;
#ifdef __linux__
    prctl(PR_SET_PDEATHSIG, SIGTERM);
#endif
    name = getenv(RESET_ENV);
    if (name != NULL) { /* after a watchdog reset: the pty is still open */
        master_fd = atoi(name);
        reset_cause = GFOPT_RESET_WATCHDOG;
        watchdog_init();
        return;
    }
    master_fd = posix_openpt(O_RDWR | O_NOCTTY);
    if (master_fd < 0 || grantpt(master_fd) != 0 || unlockpt(master_fd) != 0) {
        perror("gfopt host board: pty");
        exit(2);
    }
    name = ptsname(master_fd);
    /* Keep one slave descriptor open in raw mode so that nothing the host
     * writes before it opens the port is echoed or line-edited, and so that
     * reads never see a hang-up between the host's open and close. */
    slave_fd = open(name, O_RDWR | O_NOCTTY);
    if (slave_fd < 0 || tcgetattr(slave_fd, &tio) != 0) {
        perror("gfopt host board: slave");
        exit(2);
    }
    cfmakeraw(&tio);
    tcsetattr(slave_fd, TCSANOW, &tio);
    printf("char device redirected to %s (label serial0)\n", name);
    fflush(stdout);
    watchdog_init();
}

/* What the board sends is queued and written when it has read all that was
 * waiting (as a UART's transmit FIFO drains while the core works): one write
 * per burst of answers, not one per frame. */
static uint8_t tx_buf[4096];
static size_t tx_len = 0;

static void tx_flush(void)
{
    const uint8_t *data = tx_buf;
    size_t len = tx_len;
    while (len > 0) {
        ssize_t n = write(master_fd, data, len);
        if (n < 0) {
            if (errno == EINTR || errno == EAGAIN) {
                continue;
            }
            perror("gfopt host board: write");
            exit(2);
        }
        data += n;
        len -= (size_t)n;
    }
    tx_len = 0;
}

int board_read_byte(void)
{
    if (rx_pos >= rx_len) {
        struct pollfd p;
        tx_flush();
        p.fd = master_fd;
        p.events = POLLIN;
        p.revents = 0;
        if (poll(&p, 1, 0) <= 0 || !(p.revents & POLLIN)) {
            return -1;
        }
        rx_len = read(master_fd, rx_buf, sizeof rx_buf);
        rx_pos = 0;
        if (rx_len <= 0) {
            rx_len = 0;
            return -1;
        }
    }
    return rx_buf[rx_pos++];
}

void board_write(const uint8_t *data, size_t len)
{
    while (len > 0) {
        size_t n = sizeof tx_buf - tx_len;
        if (n == 0) {
            tx_flush();
            continue;
        }
        if (n > len) {
            n = len;
        }
        memcpy(tx_buf + tx_len, data, n);
        tx_len += n;
        data += n;
        len -= n;
    }
}

void board_idle(void)
{
    struct pollfd p;
    if (rx_pos < rx_len) {
        return;
    }
    tx_flush();
    p.fd = master_fd;
    p.events = POLLIN;
    p.revents = 0;
    (void)poll(&p, 1, 100);
}

static const gfopt_chip_stats_t no_chip;

uint8_t board_id(void) { return GFOPT_BOARD_HOST; }
uint8_t board_chip_count(void) { return 0; }
uint8_t board_chips_present(void) { return 0; }
int board_sample_due(void) { return 0; }
uint32_t board_sample_overruns(void) { return 0; }
uint8_t board_read_sensors(int16_t *counts)
{
    (void)counts;
    return 0;
}
const gfopt_chip_stats_t *board_chip_stats(unsigned chip)
{
    (void)chip;
    return &no_chip;
}
void board_reset_info(gfopt_reset_info_t *info)
{
    info->cause = reset_cause; /* power-on, or watchdog after a reset by it */
    info->fault = GFOPT_FAULT_NONE;
    info->fault_pc = 0;
}
void board_watchdog_feed(void)
{
    struct itimerval t;
    memset(&t, 0, sizeof t);
    t.it_value.tv_sec = WATCHDOG_US / 1000000;
    t.it_value.tv_usec = WATCHDOG_US % 1000000;
    setitimer(ITIMER_VIRTUAL, &t, NULL);
}
