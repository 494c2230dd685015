/* Portable gyro-free IMU estimator (see gfopt_estimator.h for the definition). */
#include "gfopt_estimator.h"

#include <stddef.h>

static int64_t asr64(int64_t v, unsigned s);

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
    est->fixed = 0;
    if (config->estimator_counts_q != NULL && config->centripetal_q != NULL) {
        int r;
        uint8_t j;
        if (config->rate_frac_bits < 1 || config->rate_frac_bits > 30 ||
            !(config->sample_rate_hz > 1.0f) || config->centripetal_frac_bits > 62) {
            return -1;
        }
        est->fixed = 1;
        est->counts_shift = (int8_t)(2 * config->rate_frac_bits - config->counts_frac_bits);
        est->h_q31 = (int32_t)(est->h * 2147483648.0f + 0.5f);
        est->half_h_q31 = (int32_t)(est->half_h * 2147483648.0f + 0.5f);
        est->sixth_h_q31 = (int32_t)(est->sixth_h * 2147483648.0f + 0.5f);
        /* Coefficients rescaled to Q(32 - g), g the fewest guard bits that
         * keep every one inside int32. */
        est->guard_bits = 0;
        for (r = 0; r < 36; ++r) {
            int64_t v = config->centripetal_q[r];
            int shift = 32 - (int)config->centripetal_frac_bits - (int)est->guard_bits;
            int64_t scaled = shift >= 0 ? v * ((int64_t)1 << shift) : asr64(v, (unsigned)-shift);
            while (scaled > 0x7FFFFFFF || scaled < -0x7FFFFFFF) {
                est->guard_bits++;
                scaled = asr64(scaled, 1);
            }
        }
        for (r = 0; r < 6; ++r) {
            for (j = 0; j < est->nz_count[r]; ++j) {
                const int64_t v = config->centripetal_q[6 * r + est->nz_col[r][j]];
                const int shift = 32 - (int)config->centripetal_frac_bits - (int)est->guard_bits;
                est->nz_coef_q[r][j] = (int32_t)(shift >= 0 ? v * ((int64_t)1 << shift)
                                                            : asr64(v, (unsigned)-shift));
            }
        }
    }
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
        est->uq_prev[i] = 0;
    }
    if (est->fixed) {
        const float one = (float)((int32_t)1 << est->config->rate_frac_bits);
        for (i = 0; i < 3; ++i) {
            const int32_t w = (int32_t)(est->w[i] * one + (est->w[i] < 0.0f ? -0.5f : 0.5f));
            est->wq[i] = (int64_t)w * ((int64_t)1 << est->config->rate_frac_bits);
        }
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
            /* k1 = f(w_{k-1}, u_{k-1}) is the previous sample's wdot. */
            for (i = 0; i < 3; ++i) k1[i] = est->wdot_prev[i];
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
        for (i = 0; i < 3; ++i) est->wdot_prev[i] = out->wdot[i];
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

/* ---- fixed-point path ------------------------------------------------------
 * Signed right shifts are arithmetic (as on every compiler this code targets:
 * gcc, clang, arm-none-eabi-gcc); shifts round to nearest. */

static int64_t asr64(int64_t v, unsigned s)
{
    return s ? (v + ((int64_t)1 << (s - 1))) >> s : v;
}

/* floor(k * m / 2^31) for an int64 k and a Q31 constant 0 <= m < 2^31,
 * without a 96-bit type: k = hi 2^32 + lo. */
static int64_t mul_q31(int64_t k, int32_t m)
{
    const int64_t hi = (k >> 32) * (int64_t)m;
    const uint64_t lo = (uint64_t)(uint32_t)(k & 0xFFFFFFFF) * (uint32_t)m;
    return 2 * (hi + (int64_t)(lo >> 32)) + (int64_t)((lo >> 31) & 1u);
}

/* v / 2^frac as a float: convert, then lower the exponent (exact; |v| >= 1
 * keeps the result normal for frac < 64). C99 allows the union pun. */
typedef union {
    float f;
    uint32_t u;
} float_bits_t;

static float q64_to_float(int64_t v, unsigned frac)
{
    float_bits_t x;
    if (v == 0) {
        return 0.0f;
    }
    x.f = (float)v;
    x.u -= (uint32_t)frac << 23;
    return x.f;
}

static const uint8_t pair_a[6] = {0, 1, 2, 0, 0, 1};
static const uint8_t pair_b[6] = {0, 1, 2, 1, 2, 2};

/* out[r] = u[first + r] - sum C q(w) over the nonzero entries, Q(2W).
 * Each term takes the high word of (C 2^(32-g)) w, which is C w / 2^g in Q(W)
 * (g guard bits keep C 2^(32-g) inside int32), times the other rate; the row
 * sum is scaled by 2^g once. */
static void fixed_rows(const gfopt_estimator_t *est, int first, const int64_t u[6],
                       const int32_t w[3], int64_t out[3])
{
    int r;
    uint8_t j;
    for (r = 0; r < 3; ++r) {
        const int row = first + r;
        int64_t acc = 0;
        for (j = 0; j < est->nz_count[row]; ++j) {
            const uint8_t c = est->nz_col[row][j];
            const int32_t t = (int32_t)(((int64_t)est->nz_coef_q[row][j] * w[pair_a[c]]) >> 32);
            acc += (int64_t)t * w[pair_b[c]];
        }
        out[r] = u[row] - acc * ((int64_t)1 << est->guard_bits);
    }
}

/* The rate is kept in Q(2W) (rounding at 2^-2W does not accumulate) and
 * saturates at a quarter of the int32 range of Q(W), above GFOPT_FIXED_RATE_MAX
 * by construction. */
static int64_t add_rate(int64_t w, int64_t dw, unsigned W)
{
    const int64_t limit = (int64_t)0x1FFFFFFF << W;
    int64_t v = w + dw;
    if (v > limit) v = limit;
    if (v < -limit) v = -limit;
    return v;
}

/* A Q(2W) rate as Q(W) int32 for the centripetal terms. */
static void rate_words(const int64_t w[3], unsigned W, int32_t out[3])
{
    int i;
    for (i = 0; i < 3; ++i) {
        out[i] = (int32_t)asr64(w[i], W);
    }
}

static void advance_fixed(gfopt_estimator_t *est, const int64_t u[6], gfopt_output_t *out)
{
    const unsigned W = est->config->rate_frac_bits;
    int64_t wdot[3], p[3];
    int32_t wq[3];
    int i;
    if (est->samples > 0) {
        if (est->angular_coupled) {
            int64_t um[6], k1[3], k2[3], k3[3], k4[3], y[3];
            int32_t yq[3];
            for (i = 0; i < 3; ++i) {
                um[i] = (est->uq_prev[i] + u[i]) / 2;
            }
            /* k1 = f(w_{k-1}, u_{k-1}) is the previous sample's wdot. */
            for (i = 0; i < 3; ++i) k1[i] = est->wdot_prev_q[i];
            for (i = 0; i < 3; ++i) y[i] = add_rate(est->wq[i], mul_q31(k1[i], est->half_h_q31), W);
            rate_words(y, W, yq);
            fixed_rows(est, 0, um, yq, k2);
            for (i = 0; i < 3; ++i) y[i] = add_rate(est->wq[i], mul_q31(k2[i], est->half_h_q31), W);
            rate_words(y, W, yq);
            fixed_rows(est, 0, um, yq, k3);
            for (i = 0; i < 3; ++i) y[i] = add_rate(est->wq[i], mul_q31(k3[i], est->h_q31), W);
            rate_words(y, W, yq);
            fixed_rows(est, 0, u, yq, k4);
            for (i = 0; i < 3; ++i) {
                const int64_t sum = k1[i] + 2 * (k2[i] + k3[i]) + k4[i];
                est->wq[i] = add_rate(est->wq[i], mul_q31(sum, est->sixth_h_q31), W);
            }
        } else {
            for (i = 0; i < 3; ++i) {
                est->wq[i] = add_rate(est->wq[i], mul_q31(est->uq_prev[i] + u[i],
                                                          est->half_h_q31), W);
            }
        }
    }
    for (i = 0; i < 6; ++i) {
        est->uq_prev[i] = u[i];
    }
    est->samples++;
    rate_words(est->wq, W, wq);
    if (est->angular_coupled) {
        fixed_rows(est, 0, u, wq, wdot);
        for (i = 0; i < 3; ++i) est->wdot_prev_q[i] = wdot[i];
    } else {
        for (i = 0; i < 3; ++i) wdot[i] = u[i];
    }
    if (est->linear_coupled) {
        fixed_rows(est, 3, u, wq, p);
    } else {
        for (i = 0; i < 3; ++i) p[i] = u[3 + i];
    }
    for (i = 0; i < 3; ++i) {
        out->wdot[i] = q64_to_float(wdot[i], 2u * W);
        out->p[i] = q64_to_float(p[i], 2u * W);
        out->w[i] = q64_to_float(est->wq[i], 2u * W);
        est->w[i] = out->w[i];
    }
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
         * fit in 64 bits). */
        int64_t acc[6];
        for (r = 0; r < 6; ++r) {
            const int32_t *row = cfg->estimator_counts_q + (size_t)r * n;
            int64_t sum = 0;
            for (i = 0; i < n; ++i) {
                sum += (int64_t)row[i] * counts[i];
            }
            acc[r] = sum;
        }
        if (est->fixed) {
            for (r = 0; r < 6; ++r) {
                acc[r] = est->counts_shift >= 0 ? acc[r] * ((int64_t)1 << est->counts_shift)
                                                : asr64(acc[r], (unsigned)(-est->counts_shift));
            }
            advance_fixed(est, acc, out);
            return;
        }
        for (r = 0; r < 6; ++r) {
            u[r] = (float)acc[r] * est->counts_scale; /* one rounding per row */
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
