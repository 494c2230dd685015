/* Firmware entry point shared by every board: the layout's configuration,
 * then the portable main loop. */
#include "gfopt_app.h"
#include "gfopt_board.h"
#include "gfopt_layout_config.h"

static gfopt_app_t app;

int main(void)
{
    board_init();
    if (gfopt_app_init(&app, &gfopt_layout_config, gfopt_layout_hash) != 0) {
        for (;;) {
            board_idle();
        }
    }
    for (;;) {
        gfopt_app_poll(&app);
    }
}
