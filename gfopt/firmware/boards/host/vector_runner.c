/* Host test program: runs the estimator over a file of samples.
 *
 *   gfopt-host-vectors float|counts|counts-hybrid|counts-float < input > output
 * input:  int32 T, then T x N samples (float32 m/s^2, or int16 raw counts)
 * output: T x 9 float32: wdot xyz (rad/s^2), w xyz (rad/s), p xyz (m/s^2)
 * "float" feeds gfopt_estimator_update; "counts" feeds
 * gfopt_estimator_update_counts with every fixed-point table (the firmware's
 * path, all integer); "counts-hybrid" without the fixed-point C (integer S a,
 * float RK4); "counts-float" without either (the float fallback). */
#include <stdio.h>
#include <string.h>

#include "gfopt_estimator.h"
#include "gfopt_layout_config.h"

int main(int argc, char **argv)
{
    gfopt_config_t config = gfopt_layout_config;
    gfopt_estimator_t est;
    gfopt_output_t out;
    int32_t total, k;
    const int n = config.n_sensors;
    int counts_mode;
    if (argc != 2 || (strcmp(argv[1], "float") && strcmp(argv[1], "counts") &&
                      strcmp(argv[1], "counts-hybrid") && strcmp(argv[1], "counts-float"))) {
        fprintf(stderr, "usage: %s float|counts|counts-hybrid|counts-float < input > output\n",
                argv[0]);
        return 2;
    }
    counts_mode = strcmp(argv[1], "float") != 0;
    if (strcmp(argv[1], "counts-hybrid") == 0) {
        config.centripetal_q = NULL;
    }
    if (strcmp(argv[1], "counts-float") == 0) {
        config.estimator_counts_q = NULL;
        config.centripetal_q = NULL;
    }
    if (gfopt_estimator_init(&est, &config, NULL) != 0 || fread(&total, 4, 1, stdin) != 1) {
        fprintf(stderr, "bad configuration or input\n");
        return 2;
    }
    for (k = 0; k < total; ++k) {
        float row[GFOPT_MAX_SENSORS];
        int16_t counts[GFOPT_MAX_SENSORS];
        float values[9];
        int i;
        if (counts_mode) {
            if (fread(counts, sizeof counts[0], (size_t)n, stdin) != (size_t)n) return 2;
            gfopt_estimator_update_counts(&est, counts, &out);
        } else {
            if (fread(row, sizeof row[0], (size_t)n, stdin) != (size_t)n) return 2;
            gfopt_estimator_update(&est, row, &out);
        }
        for (i = 0; i < 3; ++i) {
            values[i] = out.wdot[i];
            values[3 + i] = out.w[i];
            values[6 + i] = out.p[i];
        }
        if (fwrite(values, sizeof values[0], 9, stdout) != 9) return 2;
    }
    return 0;
}
