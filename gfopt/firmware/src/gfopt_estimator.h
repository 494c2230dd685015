/* Portable gyro-free IMU estimator: C99, no dynamic memory, no OS.
 *
 * For readings a (m/s^2, one per signal) the least-squares estimate is
 *   [wdot; p] = S a - C q(w),   q(w) = (wx^2, wy^2, wz^2, wx*wy, wx*wz, wy*wz),
 * with S (6 x N) and C (6 x 6) from the generated coefficient header. The
 * angular rate w is integrated sample by sample, exactly as gfopt's Python
 * reference estimator (gfopt.simulate.estimate) does:
 *   sample 0:  w_0 = w0 (the initial rate, usually zero);
 *   sample k:  one classical RK4 step of dw/dt = S_w a(t) - C_w q(w) over
 *              h = 1 / rate, with a(t) linear between a_{k-1} and a_k (the
 *              midpoint stages use (a_{k-1} + a_k) / 2);
 *   outputs:   wdot_k = S_w a_k - C_w q(w_k),  p_k = S_p a_k - C_p q(w_k).
 * Only the nonzero entries of C are evaluated (exactly zero rows: a
 * non-recursive part). With the raw-count inputs and the header's fixed-point
 * tables, the whole update runs in integers (the LPC1768 has no FPU): w, S a,
 * wdot, p and the RK4 stages in Q(2W) int64 (w as Q(W) int32 inside the
 * centripetal terms), converted to float only for the output.
 *
 * Calibrated unit (compiled with GFOPT_CALIBRATED, which the build defines for a
 * header with GFOPT_HAVE_CALIBRATION): each reading is corrected first,
 *   a_i' = (a_i - b_i) k_i,   k_i = 1 / (1 + s_i),
 * with S and C those of the unit as built. The float path does it reading by
 * reading (b_i in m/s^2). The raw-count path does it through its integer dot
 * product, S a' = (S diag k) c - (S diag k) b with b_i in counts: init folds
 * k_i into its copy of S's nonzero entries and forms the six offsets
 * (S diag k) b, so an update costs six 64-bit subtractions more. Without
 * GFOPT_CALIBRATED none of this is compiled (same code, same cycles).
 */
#ifndef GFOPT_ESTIMATOR_H
#define GFOPT_ESTIMATOR_H

#include <stdint.h>

/* Upper bound on signals per layout (sizes of the fixed buffers only). */
#define GFOPT_MAX_SENSORS 64
/* Fractional bits of the scale corrections k_i on the raw-count path (k_i < 2). */
#define GFOPT_SCALE_CORRECTION_FRAC_BITS 30

typedef struct {
    uint16_t n_sensors;            /* N, 6..GFOPT_MAX_SENSORS */
    float sample_rate_hz;          /* Hz, > 0 */
    const float *estimator;        /* S, row-major [6][N]; rows wdot_x,y,z (1/m), a_x,y,z (1) */
    const float *centripetal;      /* C, row-major [6][6]; columns q(w); rows as S */
    const int32_t *estimator_counts_q; /* S * count_to_mps2 in Q(counts_frac_bits), [6][N]; or NULL */
    uint8_t counts_frac_bits;      /* fractional bits of estimator_counts_q */
    float count_to_mps2;           /* m/s^2 per raw count (used when estimator_counts_q is NULL) */
    const int32_t *centripetal_q;  /* C in Q(centripetal_frac_bits), [6][6]; NULL: float RK4 */
    uint8_t centripetal_frac_bits; /* fractional bits of centripetal_q */
    uint8_t rate_frac_bits;        /* W: w in Q(W), 1..30 (GFOPT_FIXED_RATE_FRAC_BITS) */
#ifdef GFOPT_CALIBRATED
    /* Corrections a_i' = (a_i - b_i) k_i, signals in layout order, [N] each. */
    const float *bias_mps2;            /* b_i, m/s^2 (float path) */
    const float *scale_correction;     /* k_i = 1 / (1 + s_i), dimensionless */
    const int32_t *bias_counts_q;      /* b_i in raw counts, Q(bias_counts_frac_bits) */
    const int32_t *scale_correction_q; /* k_i in Q(GFOPT_SCALE_CORRECTION_FRAC_BITS) */
    uint8_t bias_counts_frac_bits;     /* 0..30 */
#endif
} gfopt_config_t;

typedef struct {
    float wdot[3]; /* angular acceleration, rad/s^2 */
    float w[3];    /* angular rate, rad/s */
    float p[3];    /* specific force at the block origin, m/s^2 */
} gfopt_output_t;

/* The centripetal terms of three rows in fixed point: row r (0..2) is
 *   sum over its terms of hi32(coef * w_a) * w_b, times 2^shift, in Q(2W),
 * with w in Q(W) and coef = C_rc 2^(32 - shift) (q_c = w_a w_b). */
typedef struct {
    int32_t coef;
    uint8_t a, b;
} gfopt_term_t;

typedef struct {
    gfopt_term_t term[18];
    uint8_t count[3]; /* terms of rows 0, 1, 2, stored in that order */
    int8_t shift;     /* -31..31 */
    uint8_t by, rest; /* |shift|, and 31 - |shift| (shift >= 0) or 32 - |shift| */
    int64_t round;    /* 2^(-shift - 1) for shift < 0, else 0 */
#ifdef GFOPT_CALIBRATED
    uint8_t dense;    /* all 18 terms present (a unit as built): the unrolled sums */
#endif
} gfopt_terms_t;

/* A positive constant c < 1/2 as m / 2^(31 + s) with 2^30 <= m < 2^31. */
typedef struct {
    int64_t round; /* 2^(s - 2): rounds the product's final shift */
    int32_t m;
    uint8_t s;
} gfopt_scale_t;

typedef struct {
    const gfopt_config_t *config;
    float w[3];          /* current angular rate, rad/s */
    float u_prev[6];     /* S a of the previous sample */
    float wdot_prev[3];  /* wdot of the previous sample (the next RK4 step's k1) */
    float h;             /* sample period, s */
    float half_h;        /* h / 2, s */
    float sixth_h;       /* h / 6, s */
    float counts_scale;  /* 2^-counts_frac_bits */
    uint32_t samples;    /* samples processed since init */
    uint8_t angular_coupled; /* rows 0-2 of C not all zero */
    uint8_t linear_coupled;  /* rows 3-5 of C not all zero */
    /* C is sparse for symmetric layouts: its nonzero entries, row by row, and
     * which products q(w)_c the angular (bit c) and linear (bit 8 + c) rows use. */
    uint8_t nz_count[6];
    uint8_t nz_col[6][6];
    float nz_coef[6][6];
    uint16_t q_used;
    /* The nonzero entries of estimator_counts_q, row by row (S a is a sparse
     * sum): s_count[r] of them for row r, with their columns. */
    uint8_t s_count[6];
    uint8_t s_col[6 * GFOPT_MAX_SENSORS];
    int32_t s_coef[6 * GFOPT_MAX_SENSORS];
#ifdef GFOPT_CALIBRATED
    /* s_coef holds S diag(k) (counts); s_offset[r] = row r of (S diag k) b, same Q. */
    int64_t s_offset[6];
    uint8_t s_dense; /* every entry of S nonzero: s_coef is [6][N] */
#endif
    /* Fixed-point path (raw counts with estimator_counts_q and centripetal_q). */
    uint8_t fixed;
    int8_t counts_shift;       /* 2W - counts_frac_bits */
    int64_t rate_limit;        /* saturation of w, Q(2W): (2^29 - 1) 2^W */
    int64_t rate_half;         /* 2^(W - 1): rounds Q(2W) to Q(W) */
    int64_t wq[3];             /* w + 2^(W-1), Q(2W): the bias rounds it to Q(W) by a shift */
    int64_t uq_prev[6];        /* S a of the previous sample, Q(2W) */
    int64_t uh_prev[3];        /* h/6 S_w a of the previous sample, Q(2W) */
    int64_t eh_prev[3];        /* h/6 wdot of the previous sample, Q(2W) (next step's h/6 k1) */
    gfopt_terms_t c_w;         /* C_w q(w): angular rows of C */
    gfopt_terms_t c_p;         /* C_p q(w): linear rows of C */
    gfopt_terms_t ch_w;        /* h/6 C_w q(w): the RK4 stages in rate increments */
    gfopt_scale_t half_h_q, sixth_h_q; /* h/2 and h/6 */
} gfopt_estimator_t;

/* Returns 0, or -1 for a bad configuration (N out of range, rate <= 0, NULL S
 * or C, or a fixed-point configuration with W out of range or rate <= 1 Hz; when
 * calibrated, a NULL correction table or a folded coefficient outside int32). */
int gfopt_estimator_init(gfopt_estimator_t *est, const gfopt_config_t *config, const float w0[3]);

/* Reset to sample 0 with initial rate w0 (NULL: zero). */
void gfopt_estimator_reset(gfopt_estimator_t *est, const float w0[3]);

/* Feed an estimator one kind of input only (readings or raw counts): the two
 * keep their state in different formats. */

/* One sample of N readings in m/s^2. */
void gfopt_estimator_update(gfopt_estimator_t *est, const float *readings, gfopt_output_t *out);

/* One sample of N raw ADXL345 counts (already mapped to layout order and sign). */
void gfopt_estimator_update_counts(gfopt_estimator_t *est, const int16_t *counts,
                                   gfopt_output_t *out);

#endif /* GFOPT_ESTIMATOR_H */
