/* Portable gyro-free IMU estimator (see gfopt_estimator.h for the definition). */
#include "gfopt_estimator.h"

#include <stddef.h>

/* The products q(w) = (wx^2, wy^2, wz^2, wx wy, wx wz, wy wz) that `used` names. */
static void omega_products(const float w[3], unsigned used, float q[6])
{
    if (used & 0x01u) q[0] = w[0] * w[0];
    if (used & 0x02u) q[1] = w[1] * w[1];
    if (used & 0x04u) q[2] = w[2] * w[2];
    if (used & 0x08u) q[3] = w[0] * w[1];
    if (used & 0x10u) q[4] = w[0] * w[2];
    if (used & 0x20u) q[5] = w[1] * w[2];
}

/* out[r] = u[first + r] - sum_c C[first + r][c] q(w)_c for r = 0..2, over the
 * nonzero entries of C only. */
static void coupled_rows(const gfopt_estimator_t *est, int first, const float u[6],
                         const float w[3], float out[3])
{
    float q[6];
    int r;
    uint8_t j;
    omega_products(w, first == 0 ? (est->q_used & 0xFFu) : (unsigned)(est->q_used >> 8), q);
    for (r = 0; r < 3; ++r) {
        const int row = first + r;
        float acc = u[row];
        for (j = 0; j < est->nz_count[row]; ++j) {
            acc -= est->nz_coef[row][j] * q[est->nz_col[row][j]];
        }
        out[r] = acc;
    }
}

static void index_coupling(gfopt_estimator_t *est, const float *centripetal)
{
    int r, c;
    est->q_used = 0;
    for (r = 0; r < 6; ++r) {
        est->nz_count[r] = 0;
        for (c = 0; c < 6; ++c) {
            const float v = centripetal[6 * r + c];
            if (v != 0.0f) {
                est->nz_col[r][est->nz_count[r]] = (uint8_t)c;
                est->nz_coef[r][est->nz_count[r]] = v;
                est->nz_count[r]++;
                est->q_used |= (uint16_t)(1u << (c + (r < 3 ? 0 : 8)));
            }
        }
    }
    est->angular_coupled = (est->q_used & 0xFFu) != 0;
    est->linear_coupled = (est->q_used >> 8) != 0;
}

int gfopt_estimator_init(gfopt_estimator_t *est, const gfopt_config_t *config, const float w0[3])
{
    uint8_t bit;
    if (est == NULL || config == NULL || config->estimator == NULL ||
        config->centripetal == NULL || config->n_sensors < 6 ||
        config->n_sensors > GFOPT_MAX_SENSORS || !(config->sample_rate_hz > 0.0f) ||
        config->counts_frac_bits > 62) {
        return -1;
    }
    est->config = config;
    est->h = 1.0f / config->sample_rate_hz;
    est->half_h = 0.5f * est->h;
    est->sixth_h = est->h / 6.0f;
    est->counts_scale = 1.0f;
    for (bit = 0; bit < config->counts_frac_bits; ++bit) {
        est->counts_scale *= 0.5f;
    }
    index_coupling(est, config->centripetal);
    gfopt_estimator_reset(est, w0);
    return 0;
}

void gfopt_estimator_reset(gfopt_estimator_t *est, const float w0[3])
{
    int i;
    for (i = 0; i < 3; ++i) {
        est->w[i] = (w0 == NULL) ? 0.0f : w0[i];
    }
    for (i = 0; i < 6; ++i) {
        est->u_prev[i] = 0.0f;
    }
    est->samples = 0;
}

/* The common step once u = S a of the new sample is known. */
static void advance(gfopt_estimator_t *est, const float u[6], gfopt_output_t *out)
{
    const float h = est->h;
    int i;
    if (est->samples > 0) {
        if (est->angular_coupled) {
            /* Only the angular rows of u drive dw/dt. */
            float um[6], k1[3], k2[3], k3[3], k4[3], y[3];
            for (i = 0; i < 3; ++i) {
                um[i] = 0.5f * (est->u_prev[i] + u[i]);
            }
            coupled_rows(est, 0, est->u_prev, est->w, k1);
            for (i = 0; i < 3; ++i) y[i] = est->w[i] + est->half_h * k1[i];
            coupled_rows(est, 0, um, y, k2);
            for (i = 0; i < 3; ++i) y[i] = est->w[i] + est->half_h * k2[i];
            coupled_rows(est, 0, um, y, k3);
            for (i = 0; i < 3; ++i) y[i] = est->w[i] + h * k3[i];
            coupled_rows(est, 0, u, y, k4);
            for (i = 0; i < 3; ++i) {
                est->w[i] += est->sixth_h * (k1[i] + 2.0f * (k2[i] + k3[i]) + k4[i]);
            }
        } else {
            /* RK4 of a right side linear in t is Simpson's rule, which here is
             * the trapezoid: h/6 (u0 + 4 um + u1) = h/2 (u0 + u1). */
            for (i = 0; i < 3; ++i) {
                est->w[i] += est->half_h * (est->u_prev[i] + u[i]);
            }
        }
    }
    for (i = 0; i < 6; ++i) {
        est->u_prev[i] = u[i];
    }
    est->samples++;
    if (est->angular_coupled) {
        coupled_rows(est, 0, u, est->w, out->wdot);
    } else {
        for (i = 0; i < 3; ++i) out->wdot[i] = u[i];
    }
    if (est->linear_coupled) {
        coupled_rows(est, 3, u, est->w, out->p);
    } else {
        for (i = 0; i < 3; ++i) out->p[i] = u[3 + i];
    }
    for (i = 0; i < 3; ++i) {
        out->w[i] = est->w[i];
    }
}

void gfopt_estimator_update(gfopt_estimator_t *est, const float *readings, gfopt_output_t *out)
{
    const uint16_t n = est->config->n_sensors;
    const float *S = est->config->estimator;
    float u[6];
    int r;
    uint16_t i;
    for (r = 0; r < 6; ++r) {
        const float *row = S + (size_t)r * n;
        float acc = 0.0f;
        for (i = 0; i < n; ++i) {
            acc += row[i] * readings[i];
        }
        u[r] = acc;
    }
    advance(est, u, out);
}

void gfopt_estimator_update_counts(gfopt_estimator_t *est, const int16_t *counts,
                                   gfopt_output_t *out)
{
    const gfopt_config_t *cfg = est->config;
    const uint16_t n = cfg->n_sensors;
    float u[6];
    int r;
    uint16_t i;
    if (cfg->estimator_counts_q != NULL) {
        /* Exact integer dot products (|coef| < 2^31, |count| < 2^15, N <= 64
         * fit in 64 bits), one rounding per row when converting to float. */
        for (r = 0; r < 6; ++r) {
            const int32_t *row = cfg->estimator_counts_q + (size_t)r * n;
            int64_t acc = 0;
            for (i = 0; i < n; ++i) {
                acc += (int64_t)row[i] * counts[i];
            }
            u[r] = (float)acc * est->counts_scale;
        }
        advance(est, u, out);
    } else {
        float readings[GFOPT_MAX_SENSORS];
        for (i = 0; i < n; ++i) {
            readings[i] = (float)counts[i] * cfg->count_to_mps2;
        }
        gfopt_estimator_update(est, readings, out);
    }
}
