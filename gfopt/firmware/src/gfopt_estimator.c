/* Portable gyro-free IMU estimator (see gfopt_estimator.h for the definition). */
#include "gfopt_estimator.h"

#include <stddef.h>

static void index_estimator(gfopt_estimator_t *est, const gfopt_config_t *cfg);
#ifdef GFOPT_CALIBRATED
static int fold_calibration(gfopt_estimator_t *est, const gfopt_config_t *cfg);
#endif
static void index_terms(gfopt_terms_t *set, const gfopt_config_t *cfg, int first,
                        const gfopt_scale_t *scale);
static gfopt_scale_t reciprocal_scale(float rate, uint32_t d);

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
#ifdef GFOPT_CALIBRATED
    if (config->bias_mps2 == NULL || config->scale_correction == NULL ||
        config->bias_counts_frac_bits > 30 ||
        (config->estimator_counts_q != NULL &&
         (config->bias_counts_q == NULL || config->scale_correction_q == NULL))) {
        return -1;
    }
#endif
    est->config = config;
    est->h = 1.0f / config->sample_rate_hz;
    est->half_h = 0.5f * est->h;
    est->sixth_h = est->h / 6.0f;
    est->counts_scale = 1.0f;
    for (bit = 0; bit < config->counts_frac_bits; ++bit) {
        est->counts_scale *= 0.5f;
    }
    index_coupling(est, config->centripetal);
    index_estimator(est, config);
#ifdef GFOPT_CALIBRATED
    if (fold_calibration(est, config) != 0) {
        return -1;
    }
#endif
    est->fixed = 0;
    if (config->estimator_counts_q != NULL && config->centripetal_q != NULL) {
        if (config->rate_frac_bits < 1 || config->rate_frac_bits > 30 ||
            !(config->sample_rate_hz > 1.0f) || config->centripetal_frac_bits > 62) {
            return -1;
        }
        est->fixed = 1;
        est->counts_shift = (int8_t)(2 * config->rate_frac_bits - config->counts_frac_bits);
        est->rate_limit = (int64_t)0x1FFFFFFF << config->rate_frac_bits;
        est->rate_half = (int64_t)1 << (config->rate_frac_bits - 1);
        /* h/2 = 1 / (2 rate) and h/6 = 1 / (6 rate), below 1/2 for rate > 1 Hz. */
        est->half_h_q = reciprocal_scale(config->sample_rate_hz, 2u);
        est->sixth_h_q = reciprocal_scale(config->sample_rate_hz, 6u);
        if (est->half_h_q.s > 62 || est->sixth_h_q.s > 62) {
            return -1;
        }
        index_terms(&est->c_w, config, 0, NULL);
        index_terms(&est->c_p, config, 3, NULL);
        index_terms(&est->ch_w, config, 0, &est->sixth_h_q);
        if (est->c_w.shift > 31 || est->c_p.shift > 31 || est->ch_w.shift > 31) {
            return -1; /* |C| >= 2^30 */
        }
#ifdef GFOPT_CALIBRATED
        est->c_w.dense = est->c_w.count[0] + est->c_w.count[1] + est->c_w.count[2] == 18;
        est->c_p.dense = est->c_p.count[0] + est->c_p.count[1] + est->c_p.count[2] == 18;
        est->ch_w.dense = est->ch_w.count[0] + est->ch_w.count[1] + est->ch_w.count[2] == 18;
#endif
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
    for (i = 0; i < 3; ++i) {
        est->uh_prev[i] = 0;
        est->eh_prev[i] = 0;
    }
    if (est->fixed) {
        const float one = (float)((int32_t)1 << est->config->rate_frac_bits);
        for (i = 0; i < 3; ++i) {
            const int32_t w = (int32_t)(est->w[i] * one + (est->w[i] < 0.0f ? -0.5f : 0.5f));
            est->wq[i] = (int64_t)w * ((int64_t)1 << est->config->rate_frac_bits) +
                         est->rate_half;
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
#ifdef GFOPT_CALIBRATED
    float corrected[GFOPT_MAX_SENSORS];
    const float *bias = est->config->bias_mps2, *k = est->config->scale_correction;
    for (i = 0; i < n; ++i) {
        corrected[i] = (readings[i] - bias[i]) * k[i];
    }
    readings = corrected;
#endif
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
 * gcc, clang, arm-none-eabi-gcc); shifts round to nearest. Every product of an
 * update is 32 x 32 -> 64 bits (one SMULL or SMLAL on a Cortex-M3, no 64-bit
 * multiply call), and each sum is shifted once. */

/* Small helpers of the update, inlined where the compiler allows. */
#if defined(__GNUC__)
#define GFOPT_INLINE static inline __attribute__((always_inline))
#else
#define GFOPT_INLINE static inline
#endif

static int64_t asr64(int64_t v, unsigned s)
{
    return s ? (v + ((int64_t)1 << (s - 1))) >> s : v;
}

/* v 2^s for |s| < 32 in 32-bit halves (a Cortex-M3 has no 64-bit shift):
 * a left shift, or for s < 0 an arithmetic right shift (floor). */
GFOPT_INLINE int64_t shift_halves(int64_t v, int s)
{
    uint32_t lo = (uint32_t)v, hi = (uint32_t)((uint64_t)v >> 32);
    if (s >= 0) {
        hi = (hi << s) | ((lo >> 1) >> (31 - s));
        lo <<= s;
    } else {
        lo = (lo >> -s) | (hi << (32 + s));
        hi = (uint32_t)((int32_t)hi >> -s);
    }
    return (int64_t)(((uint64_t)hi << 32) | lo);
}

/* v 2^s: a left shift for s >= 0, a rounded right shift for s < 0. */
GFOPT_INLINE int64_t shift64(int64_t v, int s)
{
    if (s > -32 && s < 32) {
        return shift_halves(s < 0 ? v + ((int64_t)1 << (-s - 1)) : v, s);
    }
    return s >= 0 ? v * ((int64_t)1 << s) : asr64(v, (unsigned)-s);
}

/* The rounding constant a sum starts at when it is shifted by s afterwards. */
static int64_t round_for(int s)
{
    return s < 0 ? (int64_t)1 << (-s - 1) : 0;
}

/* C99 allows the union pun. */
typedef union {
    float f;
    uint32_t u;
} float_bits_t;

/* 1 / (d rate) as m / 2^(31 + s), 2^30 <= m < 2^31, for a rate > 1 Hz and
 * d >= 2 (so the constant is below 1/2 and s >= 1). The float rate is
 * M 2^e exactly (M < 2^24), and m is 2^63 / (d M) rounded to 31 bits: correct
 * to 2^-30 relative, where h / 6 in Q31 would keep only 22 bits at 100 Hz. */
static gfopt_scale_t reciprocal_scale(float rate, uint32_t d)
{
    float_bits_t x;
    gfopt_scale_t out;
    uint64_t q;
    int e, t = 1;
    x.f = rate;
    e = (int)((x.u >> 23) & 0xFFu) - 150;
    q = ((uint64_t)1 << 63) / ((uint64_t)d * ((x.u & 0x7FFFFFu) | 0x800000u));
    while ((q >> t) >= ((uint64_t)1 << 31)) {
        ++t;
    }
    q = (q + ((uint64_t)1 << (t - 1))) >> t; /* q >= 2^36 before, so t > 1 */
    if (q >> 31) {                           /* rounded up to 2^31 */
        q >>= 1;
        ++t;
    }
    out.m = (int32_t)q; /* m / 2^(63 - t) = 1 / (d M), so 31 + s = 63 - t + e */
    out.s = (uint8_t)(32 - t + e);
    out.round = out.s >= 2 && out.s <= 62 ? (int64_t)1 << (out.s - 2) : 0;
    return out;
}

/* round(k c) for an int64 k and c = m / 2^(31 + s): with k = hi 2^32 + lo,
 * floor(k m / 2^32) = hi m + floor(lo m / 2^32) (two 32 x 32 products), then
 * a rounded shift by s - 1 (in 32-bit halves below 32). */
GFOPT_INLINE int64_t mul_scale(int64_t k, gfopt_scale_t c)
{
    const int64_t hi = (int64_t)(int32_t)((uint64_t)k >> 32) * (int64_t)c.m;
    const uint64_t lo = (uint64_t)(uint32_t)k * (uint32_t)c.m;
    const int64_t v = hi + (int64_t)(lo >> 32) + c.round;
    return c.s <= 32 ? shift_halves(v, 1 - (int)c.s) : v >> (c.s - 1u);
}

/* The nonzero entries of estimator_counts_q, row by row, and their columns. */
static void index_estimator(gfopt_estimator_t *est, const gfopt_config_t *cfg)
{
    const uint16_t n = cfg->n_sensors;
    int r;
    uint16_t i, k = 0;
    for (r = 0; r < 6; ++r) {
        est->s_count[r] = 0;
        for (i = 0; cfg->estimator_counts_q != NULL && i < n; ++i) {
            const int32_t v = cfg->estimator_counts_q[(size_t)r * n + i];
            if (v != 0) {
                est->s_coef[k] = v;
                est->s_col[k++] = (uint8_t)i;
                est->s_count[r]++;
            }
        }
    }
}

#ifdef GFOPT_CALIBRATED
/* s_coef becomes S diag(k): each entry times k_i of its column, rounded; and
 * s_offset[r] = sum over row r of s_coef b_i (b_i in Q(bias_counts_frac_bits),
 * each product rounded to the Q of s_coef; |s_coef b_i| < 2^62). Returns -1 if
 * an entry leaves int32 (the generator's Q for S leaves room for k < 2). */
static int fold_calibration(gfopt_estimator_t *est, const gfopt_config_t *cfg)
{
    const unsigned fb = cfg->bias_counts_frac_bits;
    uint16_t j = 0, e;
    int r;
    for (r = 0; r < 6; ++r) {
        int64_t offset = 0;
        for (e = 0; e < est->s_count[r]; ++e, ++j) {
            const uint8_t i = est->s_col[j];
            const int64_t coef = asr64((int64_t)est->s_coef[j] * cfg->scale_correction_q[i],
                                       GFOPT_SCALE_CORRECTION_FRAC_BITS);
            if (coef > 0x7FFFFFFF || coef < -0x7FFFFFFF) {
                return -1;
            }
            est->s_coef[j] = (int32_t)coef;
            offset += asr64(coef * cfg->bias_counts_q[i], fb);
        }
        est->s_offset[r] = offset;
    }
    est->s_dense = j == 6u * cfg->n_sensors;
    return 0;
}
#endif

static const uint8_t pair_a[6] = {0, 1, 2, 0, 0, 1};
static const uint8_t pair_b[6] = {0, 1, 2, 1, 2, 2};

/* The nonzero entries of rows first..first+2 of centripetal_q, times `scale`
 * where given, as terms whose coefficients use all 31 bits of an int32. */
static void index_terms(gfopt_terms_t *set, const gfopt_config_t *cfg, int first,
                        const gfopt_scale_t *scale)
{
    int64_t value[18], peak = 0;
    int frac = cfg->centripetal_frac_bits, k, n = 0, r, c, j, fits;
    if (scale != NULL) {
        frac += 31 + scale->s;
    }
    for (r = 0; r < 3; ++r) {
        set->count[r] = 0;
        for (c = 0; c < 6; ++c) {
            const int32_t v = cfg->centripetal_q[6 * (first + r) + c];
            if (v != 0) {
                value[n] = scale != NULL ? (int64_t)v * scale->m : v;
                if (value[n] > peak) peak = value[n];
                if (-value[n] > peak) peak = -value[n];
                set->term[n].a = pair_a[c];
                set->term[n].b = pair_b[c];
                set->count[r]++;
                ++n;
            }
        }
    }
    /* coef = value 2^k = C 2^(frac + k), with k the largest that fits. */
    for (k = 31; k > -32 && (peak >> (31 - k)) != 0; --k) {
    }
    if (k > 63 - frac) {
        k = 63 - frac; /* a shift of the sum of at most 31 bits (tiny entries lose bits) */
    }
    do {
        fits = 1;
        for (j = 0; j < n; ++j) {
            const int64_t coef = shift64(value[j], k);
            fits &= coef <= 0x7FFFFFFF && coef >= -0x7FFFFFFF;
        }
        k -= !fits;
    } while (!fits);
    for (j = 0; j < n; ++j) {
        set->term[j].coef = (int32_t)shift64(value[j], k);
    }
    set->shift = (int8_t)(32 - frac - k);
    set->round = round_for(set->shift);
    set->by = (uint8_t)(set->shift >= 0 ? set->shift : -set->shift);
    set->rest = (uint8_t)(set->shift >= 0 ? 31 - set->by : 32 - set->by);
}

/* out = base - acc 2^shift of a set's row, for |shift| < 32 (see index_terms),
 * in 32-bit halves (lo, hi: uint32_t scratch); acc started at the rounding
 * constant of the shift. A macro, so that the sparse and the dense sums below
 * share it and the sparse one compiles as it did before the dense one existed. */
#define GFOPT_ROW_OUT(out, base, acc, set, by, rest, lo, hi)                 \
    do {                                                                     \
        lo = (uint32_t)(acc);                                                \
        hi = (uint32_t)((uint64_t)(acc) >> 32);                              \
        if ((set)->shift >= 0) { /* rest = 31 - by */                        \
            hi = (hi << (by)) | ((lo >> 1) >> (rest));                       \
            lo <<= (by);                                                     \
        } else { /* rest = 32 - by */                                        \
            lo = (lo >> (by)) | (hi << (rest));                              \
            hi = (uint32_t)((int32_t)hi >> (by));                            \
        }                                                                    \
        (out) = (base) - (int64_t)(((uint64_t)hi << 32) | lo);               \
    } while (0)

#ifdef GFOPT_CALIBRATED
/* One term hi32(coef w_a) w_b (see centripetal_fixed). */
GFOPT_INLINE int64_t term(int32_t coef, int32_t wa, int32_t wb)
{
    return (int64_t)(int32_t)(((int64_t)coef * wa) >> 32) * wb;
}

/* centripetal_fixed (below) for a set with all 18 terms (a unit as built has every
 * entry of C nonzero): the same sums in the same order (index_terms stores
 * q_0..q_5 row by row), with w in registers and no index loads. */
static void centripetal_dense(const gfopt_terms_t *set, const int64_t base[3],
                              const int32_t w[3], int64_t out[3])
{
    const gfopt_term_t *t = set->term;
    const int32_t w0 = w[0], w1 = w[1], w2 = w[2];
    const unsigned by = set->by, rest = set->rest;
    int r;
    for (r = 0; r < 3; ++r, t += 6) {
        int64_t acc = set->round;
        uint32_t lo, hi;
        acc += term(t[0].coef, w0, w0);
        acc += term(t[1].coef, w1, w1);
        acc += term(t[2].coef, w2, w2);
        acc += term(t[3].coef, w0, w1);
        acc += term(t[4].coef, w0, w2);
        acc += term(t[5].coef, w1, w2);
        GFOPT_ROW_OUT(out[r], base[r], acc, set, by, rest, lo, hi);
    }
}
#endif

/* out[r] = base[r] - sum of the row's terms, Q(2W), for w in Q(W): each term
 * is the high word of coef w_a (C w_a in Q(W), scaled) times w_b. */
static void centripetal_fixed(const gfopt_terms_t *set, const int64_t base[3],
                              const int32_t w[3], int64_t out[3])
{
    const gfopt_term_t *t = set->term;
    const unsigned by = set->by, rest = set->rest;
    int r;
#ifdef GFOPT_CALIBRATED
    if (set->dense) {
        centripetal_dense(set, base, w, out);
        return;
    }
#endif
    for (r = 0; r < 3; ++r) {
        const gfopt_term_t *end = t + set->count[r];
        int64_t acc = set->round;
        uint32_t lo, hi;
        for (; t != end; ++t) {
            const int32_t cw = (int32_t)(((int64_t)t->coef * w[t->a]) >> 32);
            acc += (int64_t)cw * w[t->b];
        }
        GFOPT_ROW_OUT(out[r], base[r], acc, set, by, rest, lo, hi);
    }
}

/* Leading zeros of a nonzero word (one CLZ instruction on a Cortex-M3). */
GFOPT_INLINE int clz32(uint32_t x)
{
#if defined(__GNUC__)
    return __builtin_clz(x);
#else
    int n = 0;
    while (!(x & 0x80000000u)) {
        x <<= 1;
        ++n;
    }
    return n;
#endif
}

/* v / 2^frac as a float, rounded to nearest even as (float)v would be, with
 * the exponent lowered by frac (|v| >= 1 keeps the result normal for
 * frac < 64): the 24 leading bits found with CLZ, no soft-float call. */
GFOPT_INLINE float q64_to_float(int64_t v, unsigned frac)
{
    float_bits_t x;
    const uint32_t sign = v < 0 ? 0x80000000u : 0u;
    const uint64_t m = v < 0 ? (uint64_t)0 - (uint64_t)v : (uint64_t)v;
    uint32_t hi = (uint32_t)(m >> 32), lo = (uint32_t)m, top, mant, rest;
    int n, e;
    if (hi != 0) {
        n = clz32(hi);
        top = n ? (hi << n) | (lo >> (32 - n)) : hi;
        lo = n ? lo << n : lo; /* the bits below top */
        e = 63 - n;
    } else if (lo != 0) {
        n = clz32(lo);
        top = lo << n;
        lo = 0;
        e = 31 - n;
    } else {
        return 0.0f;
    }
    mant = top >> 8; /* 24 bits, the leading one at bit 23 */
    rest = top & 0xFFu;
    if (rest > 0x80u || (rest == 0x80u && (lo != 0 || (mant & 1u)))) {
        ++mant; /* 2^24 carries into the exponent */
    }
    x.u = sign | (((uint32_t)(e + 126 - (int)frac) << 23) + mant);
    return x.f;
}

/* The rate is kept in Q(2W) (rounding at 2^-2W does not accumulate), biased
 * by 2^(W-1) so that a shift rounds it to Q(W), and
 * saturates at est->rate_limit, a quarter of the int32 range of Q(W), above
 * GFOPT_FIXED_RATE_MAX by construction. */
GFOPT_INLINE int64_t add_rate(int64_t w, int64_t dw, int64_t limit, unsigned W)
{
    const int64_t v = w + dw;
    if (W >= 4) { /* |v| < 2^(28 + W) < limit exactly when v >> (28 + W) is 0 or -1 */
        const int32_t hi = (int32_t)((uint64_t)v >> 32);
        if ((uint32_t)((hi >> (W - 4)) + 1) <= 1u) {
            return v;
        }
    }
    return v > limit ? limit : (v < -limit ? -limit : v);
}

/* A saturated, biased Q(2W) rate as Q(W) int32 (rounded by the bias). */
GFOPT_INLINE int32_t rate_word(int64_t w, unsigned W)
{
    return (int32_t)(((uint32_t)w >> W) | ((uint32_t)((uint64_t)w >> 32) << (32 - W)));
}

/* The rate w + dw of an RK4 stage as Q(W) int32 (w biased, see advance_fixed),
 * saturated at the limit of add_rate: for W >= 3 from the high word alone
 * (|v| < 2^(29 + W) exactly when v >> (29 + W) is 0 or -1). */
GFOPT_INLINE int32_t stage_rate(int64_t w, int64_t dw, int64_t limit, unsigned W)
{
    if (W >= 3) {
        const int64_t v = w + dw;
        const int32_t hi = (int32_t)((uint64_t)v >> 32);
        if ((uint32_t)((hi >> (W - 3)) + 1) > 1u) {
            return hi < 0 ? -0x1FFFFFFF : 0x1FFFFFFF;
        }
        return (int32_t)(((uint32_t)v >> W) | ((uint32_t)hi << (32 - W)));
    }
    return rate_word(add_rate(w, dw, limit, W), W);
}

static void advance_fixed(gfopt_estimator_t *est, const int64_t u[6], gfopt_output_t *out)
{
    const unsigned W = est->config->rate_frac_bits;
    const int64_t limit = est->rate_limit, half = est->rate_half;
    int64_t wdot[3], p[3], uh[3];
    int32_t wq[3];
    int i;
    if (est->angular_coupled) {
        for (i = 0; i < 3; ++i) uh[i] = mul_scale(u[i], est->sixth_h_q);
    }
    if (est->samples > 0) {
        if (est->angular_coupled) {
            /* RK4 in rate increments e_j = h/6 k_j = h/6 S_w a - (h/6 C_w) q(y_j):
             * e_1 = h/6 wdot_{k-1}, y_2 = w + 3 e_1, y_3 = w + 3 e_2,
             * y_4 = w + 6 e_3, and w += e_1 + 2 e_2 + 2 e_3 + e_4. */
            int64_t um[3], e[3], sum[3];
            int32_t y[3];
            for (i = 0; i < 3; ++i) {
                um[i] = (est->uh_prev[i] + uh[i]) >> 1;
                sum[i] = est->eh_prev[i];
                y[i] = stage_rate(est->wq[i], 3 * est->eh_prev[i], limit, W);
            }
            centripetal_fixed(&est->ch_w, um, y, e);
            for (i = 0; i < 3; ++i) {
                sum[i] += 2 * e[i];
                y[i] = stage_rate(est->wq[i], 3 * e[i], limit, W);
            }
            centripetal_fixed(&est->ch_w, um, y, e);
            for (i = 0; i < 3; ++i) {
                sum[i] += 2 * e[i];
                y[i] = stage_rate(est->wq[i], 6 * e[i], limit, W);
            }
            centripetal_fixed(&est->ch_w, uh, y, e);
            for (i = 0; i < 3; ++i) {
                est->wq[i] = add_rate(est->wq[i], sum[i] + e[i], limit, W);
            }
        } else {
            /* The trapezoid h/2 (u0 + u1) (see advance). */
            for (i = 0; i < 3; ++i) {
                est->wq[i] = add_rate(est->wq[i],
                                      mul_scale(est->uq_prev[i] + u[i], est->half_h_q), limit, W);
            }
        }
    }
    est->samples++;
    for (i = 0; i < 3; ++i) {
        wq[i] = rate_word(est->wq[i], W);
    }
    if (est->angular_coupled) {
        centripetal_fixed(&est->c_w, u, wq, wdot);
        for (i = 0; i < 3; ++i) {
            est->uh_prev[i] = uh[i];
            est->eh_prev[i] = mul_scale(wdot[i], est->sixth_h_q);
        }
    } else {
        for (i = 0; i < 3; ++i) {
            wdot[i] = u[i];
            est->uq_prev[i] = u[i];
        }
    }
    if (est->linear_coupled) {
        centripetal_fixed(&est->c_p, u + 3, wq, p);
    } else {
        for (i = 0; i < 3; ++i) p[i] = u[3 + i];
    }
    for (i = 0; i < 3; ++i) {
        out->wdot[i] = q64_to_float(wdot[i], 2u * W);
        out->p[i] = q64_to_float(p[i], 2u * W);
        out->w[i] = q64_to_float(est->wq[i] - half, 2u * W);
        est->w[i] = out->w[i];
    }
}

#ifdef GFOPT_CALIBRATED
/* counts_products (below) for an S with every entry nonzero (a unit as built): the
 * coefficients are s_coef row by row, the columns in order. */
static void dense_products(const gfopt_estimator_t *est, const int16_t *counts, int64_t start,
                           int64_t acc[6])
{
    const int32_t *coef = est->s_coef;
    const int16_t *end = counts + est->config->n_sensors;
    int r;
    for (r = 0; r < 6; ++r) {
        const int16_t *c = counts;
        int64_t sum = start - est->s_offset[r];
        for (; c + 3 < end; c += 4, coef += 4) {
            sum += (int64_t)coef[0] * c[0];
            sum += (int64_t)coef[1] * c[1];
            sum += (int64_t)coef[2] * c[2];
            sum += (int64_t)coef[3] * c[3];
        }
        for (; c != end; ++c) {
            sum += (int64_t)*coef++ * *c;
        }
        acc[r] = sum;
    }
}
#endif

/* S a from raw counts: exact integer dot products over the nonzero entries
 * (|coef| < 2^31, |count| < 2^15, N <= 64 fit in 64 bits); calibrated, each
 * row starts less its offset (S diag k) b, so the sum is S diag(k) (c - b). */
static void counts_products(const gfopt_estimator_t *est, const int16_t *counts, int64_t start,
                            int64_t acc[6])
{
    const int32_t *coef = est->s_coef;
    const uint8_t *col = est->s_col;
    int r;
#ifdef GFOPT_CALIBRATED
    if (est->s_dense) {
        dense_products(est, counts, start, acc);
        return;
    }
#endif
    for (r = 0; r < 6; ++r) {
        const uint8_t *end = col + est->s_count[r];
#ifdef GFOPT_CALIBRATED
        int64_t sum = start - est->s_offset[r];
#else
        int64_t sum = start;
#endif
        while (col != end) {
            sum += (int64_t)*coef++ * counts[*col++];
        }
        acc[r] = sum;
    }
}

void gfopt_estimator_update_counts(gfopt_estimator_t *est, const int16_t *counts,
                                   gfopt_output_t *out)
{
    const gfopt_config_t *cfg = est->config;
    int r;
    if (cfg->estimator_counts_q != NULL) {
        int64_t acc[6];
        if (est->fixed) {
            const int cs = est->counts_shift;
            /* S a in Q(2W): the sums start at the rounding constant of the shift. */
            counts_products(est, counts, round_for(cs), acc);
            for (r = 0; r < 6; ++r) {
                acc[r] = cs > -32 && cs < 32 ? shift_halves(acc[r], cs)
                                             : shift64(acc[r] - round_for(cs), cs);
            }
            advance_fixed(est, acc, out);
        } else {
            float u[6];
            counts_products(est, counts, 0, acc);
            for (r = 0; r < 6; ++r) {
                u[r] = (float)acc[r] * est->counts_scale; /* one rounding per row */
            }
            advance(est, u, out);
        }
    } else {
        float readings[GFOPT_MAX_SENSORS];
        uint16_t i;
        for (i = 0; i < cfg->n_sensors; ++i) {
            readings[i] = (float)counts[i] * cfg->count_to_mps2;
        }
        gfopt_estimator_update(est, readings, out);
    }
}
