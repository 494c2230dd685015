/* Firmware entry point shared by every board: the layout's configuration,
 * then the portable main loop. */
#include "gfopt_app.h"
#include "gfopt_board.h"
#include "gfopt_layout_config.h"

static gfopt_app_t app;

int main(void)
{
    board_init();
    if (gfopt_app_init(&app, &gfopt_layout_config, gfopt_layout_hash, gfopt_layout_chips) != 0) {
        for (;;) {
            board_watchdog_feed();
            board_idle();
        }
    }
    for (;;) {
        gfopt_app_poll(&app);
    }
}
