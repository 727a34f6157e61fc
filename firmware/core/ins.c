/* ins.c - configuration, the stage functions, and the fixed-point default pipeline.
 *
 * Default pipeline per sample (cycle budget 3,200 on the ATmega328P at 1 kHz):
 *  filter:    noise filter on raw counts (ins_noise), then the calibration as one int16 3x3
 *             matrix each for accel and gyro (scale, cross-axis, unit conversion, SMA's 1/n
 *             folded in) plus a constant for the sub-LSB residual: no division, no float.
 *  fuse:      gravity-vector Kalman (ins_att), accel correction only while still.
 *  integrate: free acceleration = accel - gravity; trapezoid sums in integers (exact);
 *             stillness = low-passed free accel and rate under thresholds for still_ms;
 *             on becoming still: velocity to zero and the velocity drift of the move, taken
 *             as linear from the start of the move, removed from the position.
 * The seed pipeline (the thesis, float) is in ins_seed.c. */
#include <stddef.h>
#include "ins.h"
#include "ins_math.h"
#include "ins_mul.h"
#include "ins_seed.h"

#define PI_F 3.14159265f
#define G_MS2 9.80665f
/* Not still, yet no rotation for this long (longer than any rail push): the gravity estimate
 * must be off by more than the stillness threshold; let the accelerometer pull it back. */
#define RECOVER_MS 8000

/* Windows that were tuned in samples at 1 kHz, bounded in time so that they hold at every
 * rate (1 kHz and 500 Hz as they were). The stillness low-passes: tau 16 samples, at most
 * 40 ms (500 Hz 32 ms, 100 Hz 40 ms: 16 samples there lagged the end of a move by 0.3 s).
 * The attitude blocks: 128 samples, at most 256 ms (100 Hz: 16; 1.28 s delayed the first
 * correction after a move by 2.6 s, and let the position drift b T^2 between the ZUPT's
 * re-anchorings on the block boundary). The accelerometer's pull at the start: the first
 * four blocks (512 samples at 1 kHz and 500 Hz; 0.64 s at 100 Hz, where 512 samples
 * outlasted the 3 s before the rail push and pulled the push into the tilt). */
#define STILL_LP_MS 40
#define BLOCK_MS 256
#define ALIGN_BLOCKS 4

void ins_config_default(ins_config_t *cfg)
{
    cfg->pipeline = INS_PIPELINE_DEFAULT;
    cfg->filter = INS_FILTER_SMA;
    cfg->sma_n = 3;
    cfg->drift = INS_DRIFT_ZUPT;
    cfg->acc_fs_g = 2;
    cfg->gyro_fs_dps = 250;
    cfg->rate_hz = 1000;
    cfg->kalman_q = 169.0f;
    cfg->kalman_r = 13.0f;
    cfg->noise_big = 200;
    cfg->noise_small = 150;
    cfg->noise_npl = 0.01f;
    cfg->att_q_angle = 0.001f;
    /* the thesis's 0.003 models a bias walking 3 deg/s/sqrt(s): its bias estimate is then
     * as noisy as the accelerometer, and the value frozen at the start of a move tilts the
     * gravity estimate during it (gravity leaks into the push). The MPU6050's bias is far
     * steadier; the zero-rate update while still tracks it. */
    cfg->att_q_bias = 1e-7f;
    /* 10x the thesis's R: the accelerometer's pull then averages over ~0.5 s, which halves
     * the tilt noise at rest (host simulation: steady error 0.036 -> 0.022 deg mean) */
    cfg->att_r = 0.3f;
    cfg->still_acc_mg = 10.0f;
    cfg->still_gyro_dps = 2.0f;
    cfg->still_ms = 250;
    cfg->slowpass_alpha = 1e-4f;  /* the thesis gives no value: ~0.016 Hz at 1 kHz */
    cfg->lead_us = 3700;
    ins_cal_result_default(&cfg->cal);
}

void ins_config_seed(ins_config_t *cfg)
{
    ins_config_default(cfg);
    cfg->pipeline = INS_PIPELINE_SEED;
    cfg->filter = INS_FILTER_KALMAN;
    cfg->drift = INS_DRIFT_SLOWPASS;
    cfg->att_q_bias = 0.003f;
    cfg->att_r = 0.03f;
}

static uint8_t log2_u16(uint16_t v)
{
    uint8_t n = 0;
    while (v > 1) {
        v >>= 1;
        n++;
    }
    return n;
}

/* ms at the configured rate, in samples (rounded down) */
__attribute__((noinline)) static uint16_t ms_samples(const ins_config_t *cfg, uint16_t ms)
{
    return (uint16_t)((uint32_t)ms * cfg->rate_hz / 1000u);
}

/* The residual was measured at the calibration's ranges: counts scale with the range. */
static float residual_scale_acc(const ins_config_t *cfg)
{
    return (float)ins_acc_lsb_per_g(cfg->acc_fs_g) / (float)ins_acc_lsb_per_g(cfg->cal.acc_fs_g);
}

static float residual_scale_gyro(const ins_config_t *cfg)
{
    return ins_gyro_lsb_per_dps(cfg->gyro_fs_dps) / ins_gyro_lsb_per_dps(cfg->cal.gyro_fs_dps);
}

/* An output multiplier in [2^15, 2^16) for c units per sum unit (16 bits of precision, for
 * ins_mulhi16x32); returns its shift (out = ((sum * mul) >> 16) >> shift). */
static uint8_t out_scale(float c, uint16_t *mul)
{
    uint8_t sh = 0;
    while (sh < 30 && c * 65536.0f * (float)(1UL << (sh + 1)) < 65535.0f)
        sh++;
    *mul = (uint16_t)(c * 65536.0f * (float)(1UL << sh) + 0.5f);
    return sh;
}

static void fix_init(ins_t *s)
{
    const ins_config_t *cfg = &s->cfg;
    ins_fix_t *f = &s->u.fx;
    float lsb_g = (float)ins_acc_lsb_per_g(cfg->acc_fs_g);
    float one = (float)(1UL << INS_ACC_ONE_SHIFT);
    /* per second means of true time: a chip clock 0.5 % fast would otherwise make every
     * velocity 0.5 % and every position 1 % too long */
    float rate = ins_cal_sample_rate(&cfg->cal, cfg->rate_hz);

    /* accel: acc = M (counts + r) * one/lsb. The filter's output (counts * scale) is cut
     * to int16 by x_shift; the coefficients are int16 with the most fraction bits (acc_q,
     * 8 at 2 g) that keep them in range */
    uint8_t xs = 0;
    while ((1U << xs) < s->nf.scale)
        xs++;
    f->x_shift = xs;
    float ka = one / (lsb_g * (float)s->nf.scale / (float)(1U << xs));
    float rowmax = 0;
    for (uint8_t i = 0; i < 3; i++) {
        float row = 0;
        for (uint8_t j = 0; j < 3; j++) {
            float m = cfg->cal.acc_matrix[i * 3 + j];
            row += m < 0 ? -m : m;
        }
        rowmax = row > rowmax ? row : rowmax;
    }
    uint8_t q = 8;
    while (q > 0 && rowmax * ka * (float)(1U << q) > 32767.0f)
        q--;
    f->acc_q = q;
    float ra = residual_scale_acc(cfg);
    for (uint8_t i = 0; i < 3; i++) {
        float off = 0;
        for (uint8_t j = 0; j < 3; j++) {
            float m = cfg->cal.acc_matrix[i * 3 + j];
            f->mat_a[i * 3 + j] = (int16_t)ins_round(m * ka * (float)(1U << q));
            off += m * cfg->cal.acc_residual[j] * ra;
        }
        f->off_a[i] = ins_round(off * one / lsb_g);
    }
    f->acc_f_shift = (uint8_t)(INS_ACC_ONE_SHIFT - log2_u16((uint16_t)lsb_g));

    /* gyro: rate in 2^-k rad/sample, int16: the largest k <= 22 keeping full scale (with
     * 25 % for scale errors) in int16; Q15 coefficients (then < 0.8) */
    float rad_per_count = PI_F / 180.0f / ins_gyro_lsb_per_dps(cfg->gyro_fs_dps) / rate;
    uint8_t k = 22;
    while (k > 8 && 32768.0f * 1.25f * rad_per_count * (float)(1UL << k) >= 32767.0f)
        k--;
    float kw = rad_per_count * (float)(1UL << k);
    float rw = residual_scale_gyro(cfg);
    for (uint8_t i = 0; i < 3; i++) {
        float off = 0;
        for (uint8_t j = 0; j < 3; j++) {
            float m = cfg->cal.gyro_matrix[i * 3 + j];
            f->mat_w[i * 3 + j] = (int16_t)ins_round(m * kw * 32768.0f);
            off += m * cfg->cal.gyro_residual[j] * rw;
        }
        f->off_w[i] = (int16_t)ins_round(off * kw);
    }
    /* att_r is per sample: below 500 Hz it is scaled down with the rate, so that the
     * accelerometer's pull keeps 500 Hz's time constant (~0.9 s; at 100 Hz it would be 1.8 s) */
    float r = cfg->att_r;
    if (cfg->rate_hz < 500)
        r *= rate * (1.0f / 500.0f);
    uint8_t bs = log2_u16(ms_samples(cfg, BLOCK_MS));
    ins_att_init(&f->att, cfg->att_q_angle, cfg->att_q_bias, r, cfg->rate_hz, k,
                 bs > INS_ATT_BLOCK_SHIFT ? INS_ATT_BLOCK_SHIFT : bs < 2 ? 2 : bs);

    /* the gyro integration turns g by each rate sample over the interval ending at it: it
     * leads by half a sample (at 100 Hz 5 ms, more than the DLPF delay) */
    f->lead_q8 = (int16_t)ins_round(((float)cfg->lead_us * 1e-6f * rate - 0.5f) * 256.0f);

    /* stillness thresholds on the low-passed signals */
    f->still_acc = (int16_t)ins_round(cfg->still_acc_mg * 0.001f * 4096.0f);
    f->still_rate =
        (int16_t)ins_round(cfg->still_gyro_dps * PI_F / 180.0f / rate * (float)(1UL << k));
    uint16_t still_n = ms_samples(cfg, cfg->still_ms);
    f->still_n = still_n ? still_n : 1;
    uint8_t ls = log2_u16(ms_samples(cfg, STILL_LP_MS));
    f->lp_shift = ls > 4 ? 4 : ls < 1 ? 1 : ls;
    f->recover_n = ms_samples(cfg, RECOVER_MS);

    /* output scales: vsum unit = g/2^20 * dt/2 (m/s); psum unit = vsum unit * dt/2 (m) times
     * 2^16 at 1 kHz (range +-330 m), else 2^8 (+-5 m at 500 Hz, more below): at 500 Hz the
     * 2^16 unit needs a position multiplier beyond the signed 16 bits it is applied with */
    f->psum_shift16 = cfg->rate_hz > 500;
    float cv = G_MS2 / one / (2.0f * rate) * 1.0e4f;            /* 0.1 mm/s per vsum unit */
    float cp = G_MS2 / one / (4.0f * rate * rate) * 1.0e6f *   /* um per psum unit */
               (f->psum_shift16 ? 65536.0f : 256.0f);
    f->vel_shift = out_scale(cv, &f->vel_mul);
    f->pos_shift = out_scale(cp, &f->pos_mul);
}

void ins_init(ins_t *s, const ins_config_t *cfg)
{
    uint8_t *b = (uint8_t *)s;
    for (uint16_t i = 0; i < sizeof(*s); i++)
        b[i] = 0;
    s->cfg = *cfg;
    /* the thesis's filter constants are in LSB at +-8 g */
    float k8 = (float)ins_acc_lsb_per_g(cfg->acc_fs_g) / 4096.0f;
    ins_noise_init(&s->nf, cfg->filter, cfg->sma_n, cfg->kalman_q, cfg->kalman_r,
                   (int16_t)ins_round(cfg->noise_big * k8),
                   (int16_t)ins_round(cfg->noise_small * k8), cfg->noise_npl);
    if (!INS_SEED_BUILT)
        s->cfg.pipeline = INS_PIPELINE_DEFAULT;   /* not in this image: see ins_seed.h */
    if (INS_SEED_BUILT && s->cfg.pipeline == INS_PIPELINE_SEED)
        ins_seed_init(s);
    else
        fix_init(s);
}

void ins_filter(ins_t *s, const ins_raw_t *raw)
{
    if (INS_SEED_BUILT && s->cfg.pipeline == INS_PIPELINE_SEED) {
        ins_seed_filter(s, raw);
        return;
    }
    if (s->nf.kind == INS_FILTER_SMA && s->nf.started)
        ins_noise_sma(&s->nf, raw->acc, s->acc_x);
    else
        ins_noise_step(&s->nf, raw->acc, s->acc_x);
    ins_fix_t *f = &s->u.fx;
    int16_t x0, x1, x2;
    if (f->x_shift == 2) {   /* SMA of 3 or 4, Kalman, noise filter, none: constant shift */
        x0 = (int16_t)((s->acc_x[0] + 2) >> 2);
        x1 = (int16_t)((s->acc_x[1] + 2) >> 2);
        x2 = (int16_t)((s->acc_x[2] + 2) >> 2);
    } else {
        uint8_t xs = f->x_shift;
        int16_t rx = (int16_t)((1 << xs) >> 1);
        x0 = (int16_t)((s->acc_x[0] + rx) >> xs);
        x1 = (int16_t)((s->acc_x[1] + rx) >> xs);
        x2 = (int16_t)((s->acc_x[2] + rx) >> xs);
    }
    const int16_t *g = raw->gyro;
    const int16_t *ma = f->mat_a, *mw = f->mat_w;
    /* cross-axis terms: one row per sample, in turn (they are percent-sized, and a value
     * two samples old is then off by far less than the noise); the diagonal every sample.
     * Written out with constant indices: -Os keeps loops and indexing costs as much as the
     * arithmetic. */
    switch (f->row) {
    case 0:
        f->cross_a[0] = ins_mul16(ma[1], x1) + ins_mul16(ma[2], x2);
        f->cross_w[0] = ins_mul16(mw[1], g[1]) + ins_mul16(mw[2], g[2]);
        f->row = 1;
        break;
    case 1:
        f->cross_a[1] = ins_mul16(ma[3], x0) + ins_mul16(ma[5], x2);
        f->cross_w[1] = ins_mul16(mw[3], g[0]) + ins_mul16(mw[5], g[2]);
        f->row = 2;
        break;
    default:
        f->cross_a[2] = ins_mul16(ma[6], x0) + ins_mul16(ma[7], x1);
        f->cross_w[2] = ins_mul16(mw[6], g[0]) + ins_mul16(mw[7], g[1]);
        f->row = 0;
        break;
    }
    int32_t a0 = ins_mul16(ma[0], x0) + f->cross_a[0];
    int32_t a1 = ins_mul16(ma[4], x1) + f->cross_a[1];
    int32_t a2 = ins_mul16(ma[8], x2) + f->cross_a[2];
    if (f->acc_q == 8) {   /* 2 and 4 g: a byte shift */
        f->acc[0] = ((a0 + 128) >> 8) + f->off_a[0];
        f->acc[1] = ((a1 + 128) >> 8) + f->off_a[1];
        f->acc[2] = ((a2 + 128) >> 8) + f->off_a[2];
    } else {
        int32_t rnd = (1L << f->acc_q) >> 1;
        f->acc[0] = ins_shr32(a0 + rnd, f->acc_q) + f->off_a[0];
        f->acc[1] = ins_shr32(a1 + rnd, f->acc_q) + f->off_a[1];
        f->acc[2] = ins_shr32(a2 + rnd, f->acc_q) + f->off_a[2];
    }
    /* Q15 gyro coefficients: (sum << 1) >> 16, byte shifts */
    f->rate[0] = (int16_t)((((ins_mul16(mw[0], g[0]) + f->cross_w[0]) << 1) + 32768L) >> 16) +
                 f->off_w[0];
    f->rate[1] = (int16_t)((((ins_mul16(mw[4], g[1]) + f->cross_w[1]) << 1) + 32768L) >> 16) +
                 f->off_w[1];
    f->rate[2] = (int16_t)((((ins_mul16(mw[8], g[2]) + f->cross_w[2]) << 1) + 32768L) >> 16) +
                 f->off_w[2];
}

void ins_fuse(ins_t *s, const ins_raw_t *raw)
{
    if (INS_SEED_BUILT && s->cfg.pipeline == INS_PIPELINE_SEED) {
        ins_seed_fuse(s, raw);
        return;
    }
    ins_fix_t *f = &s->u.fx;
    if (!f->started) {
        ins_att_align(&f->att, f->acc);
        f->started = 1;
    }
    /* the accelerometer pulls the tilt only while still; and during the first blocks (the
     * unit is at rest when the estimation starts, right after calibration), so that a
     * first-sample alignment error cannot keep stillness from ever being detected */
    uint8_t pull = s->still || f->att.blocks < ALIGN_BLOCKS || f->rate_quiet >= f->recover_n;
    ins_att_step(&f->att, f->rate, f->acc, pull, f->rate_free);
}

static int16_t abs16(int16_t v)
{
    return v < 0 ? (int16_t)-v : v;
}

static int16_t sat16(int32_t v)
{
    return (int16_t)(v > 32767 ? 32767 : v < -32768 ? -32768 : v);
}

/* One axis: free acceleration, low-passes, trapezoid sums. Returns bit 0: quiet (rate and
 * acceleration), bit 1: rate quiet. */
static __attribute__((noinline)) uint8_t axis_step(ins_fix_t *f, ins_axis_t *a, int32_t acc,
                                                   int32_t grav, int16_t rate)
{
    /* free acceleration: gravity Q30 -> 2^20, rounded (a byte shift, then two bit shifts:
     * avr-gcc loops for the other shift counts) */
    int32_t fr = acc - (((grav >> 8) + 2) >> 2);
    /* low-passes (tau 2^lp_shift samples, 16 at 1 kHz) keep the noise under the thresholds;
     * one shift loop for both (a variable shift is a loop on AVR anyway), lp_shift >= 1 */
    int16_t fr16 = sat16((fr + 128) >> 8);
    int16_t df = (int16_t)(fr16 - a->lp_free), dr = (int16_t)(rate - a->lp_rate);
    uint8_t ls = f->lp_shift;
    do {
        df >>= 1;
        dr >>= 1;
    } while (--ls);
    int16_t lf = a->lp_free += df;
    int16_t lr = a->lp_rate += dr;
    uint8_t quiet = 0;
    if (abs16(lr) <= f->still_rate)
        quiet = abs16(lf) <= f->still_acc ? 3 : 2;
    int32_t v = a->vsum + fr + a->free_prev;
    int32_t t = v + a->vsum_prev;   /* trapezoid, rounded to psum's resolution */
    a->psum += f->psum_shift16 ? (t + 32768L) >> 16 : (t + 128) >> 8;
    a->vsum = v;
    a->free_prev = fr;
    a->vsum_prev = v;
    return quiet;
}

/* While still, the sums keep running (a move is only noticed some samples after it starts,
 * and those samples must not be lost). What they gather before a snapshot that is old
 * enough is drift: remove it, back to the held position, velocity zero at the snapshot. */
static void reanchor(ins_fix_t *f)
{
    uint32_t age = f->n - f->snap_n;
    uint16_t m2 = age > 16000 ? 32000 : (uint16_t)(2 * age);   /* a few hundred in use */
    for (uint8_t i = 0; i < 3; i++) {
        ins_axis_t *a = &f->ax[i];
        /* the velocity offset snap_v over m samples added 2 m snap_v to the trapezoid sums,
         * which psum keeps >> 16 (>> 8 up to 500 Hz; snap_v, a drift while still, is far
         * from overflowing there) */
        int32_t v = a->snap_v;
        if (!f->psum_shift16)
            v <<= 8;
        int32_t dp = ins_mulhi16x32(m2, v);
        a->psum = a->hold_p + (a->psum - a->snap_p) - dp;
        a->vsum -= a->snap_v;
        a->vsum_prev -= a->snap_v;
    }
}

/* (x m) >> 14 for a Q14 m, as ((x m) >> 16) << 2 (floor): ins_mulhi16x32 takes m unsigned,
 * and m < 0 read so is m + 65536, x too many */
static __attribute__((noinline)) int32_t level_mul_q14(int16_t m, int32_t x)
{
    int32_t r = ins_mulhi16x32((uint16_t)m, x);
    return (m < 0 ? r - x : r) << 2;
}

/* (a, b) turned by the angle of cosine c and sine s (Q14) */
static __attribute__((noinline)) void level_turn(int16_t c, int16_t s, int32_t *a, int32_t *b)
{
    int32_t a0 = *a, b0 = *b;
    *a = level_mul_q14(c, a0) - level_mul_q14(s, b0);
    *b = level_mul_q14(s, a0) + level_mul_q14(c, b0);
}

/* The move that just ended (psum less the held position) into the level frame
 * (docs/profiles.md, "Frames": z up, x the sensor's x projected on the horizontal): turned by
 * R = Ry(pitch) Rx(roll) of the gravity estimate g; roll by cos = gz / h, sin = gy / h, the
 * unit vector along (gy, gz) (Newton steps from g itself: no division, no square root), then
 * pitch by cos = h = hypot(gy, gz), sin = -gx. A move is integrated in sensor axes (turning
 * the free acceleration every sample does not fit the cycle budget) and the attitude is
 * steady through a push, so turning its sum once, at its zero-velocity update, is exact.
 * The heading is the sensor's x at the move, which is its x at alignment until the unit turns
 * (no heading is kept through turns). */
static __attribute__((noinline, noclone)) void level_move(ins_axis_t *ax, const int32_t *g)
{
    /* the sensor's x within ~20° of vertical (|gy|, |gz| < 1/4): its projection has little
     * direction left, and the Newton steps from there took ~10 (after a 90° turn: a sample
     * late); the move stays in sensor axes */
    int16_t gy = (int16_t)(g[1] >> 16), gz = (int16_t)(g[2] >> 16);
    if (gy > -4096 && gy < 4096 && gz > -4096 && gz < 4096)
        return;
    /* no move (the first quiet run after the core starts at rest, a still period's
     * flicker): under 2^16 psum units on every axis (10 mm at 1 kHz, less below) the turn
     * changes nothing that counts, and its ~3k cycles made the sample late at 96 % duty */
    uint8_t moved = 0;
    for (uint8_t i = 0; i < 3; i++)
        moved |= (uint16_t)((uint16_t)(ax[i].psum >> 16) + 1) > 1;
    if (!moved)
        return;
    int32_t v[3];
    v[0] = 0;
    v[1] = g[1];
    v[2] = g[2];
    ins_att_unit(v);
    /* Q30 -> Q14 by the upper word (floor: 6e-5 at most, 0.07 mm of 1.2 m) */
    int16_t c = (int16_t)(v[2] >> 16), s = (int16_t)(v[1] >> 16);
    int32_t h = level_mul_q14(c, g[2]) + level_mul_q14(s, g[1]);   /* Q30 */
    level_turn(c, s, &ax[1].psum, &ax[2].psum);
    level_turn((int16_t)(h >> 16), (int16_t)-(g[0] >> 16), &ax[2].psum, &ax[0].psum);
}

/* Out of line: its two sites in the sample's path would be a copy each (~80 B of flash). */
__attribute__((noinline)) static void snapshot(ins_fix_t *f)
{
    f->snap_n = f->n;
    for (uint8_t i = 0; i < 3; i++) {
        f->ax[i].snap_v = f->ax[i].vsum;
        f->ax[i].snap_p = f->ax[i].psum;
    }
}

/* A quiet run that began at speed is the steady middle of a slow push (1.2 m in 6 s: under
 * 10 mg for ~1.2 s around its peak of 0.375 m/s), not rest: the accelerometer cannot tell the
 * two apart, the velocity can. Faster than 0.15 m/s on an axis (above a push's velocity drift,
 * 1 mg over 6 s: 0.06 m/s; below a slow push's middle) the run starts over. Not after a turn
 * in the move (its velocity is no measure then: the tilt lagged through the turn), nor after
 * RECOVER_MS without rotation (longer than any rail push: the velocity is drift). */
static uint8_t gliding(ins_t *s)
{
    ins_fix_t *f = &s->u.fx;
    uint16_t moving = (uint16_t)f->n - (uint16_t)f->move_start;   /* 16 bits: flash */
    if (f->rate_quiet >= f->recover_n || moving > f->rate_quiet + f->att.block_n)
        return 0;
    /* the upper words of the sums: 0.15 m/s is 0.15 2^21 / g / 2^16 = 0.49 per Hz of the
     * rate (the velocity unit is g / 2^20 dt / 2) */
    uint16_t fast = s->cfg.rate_hz >> 1;
    for (uint8_t i = 0; i < 3; i++) {
        /* |v| > fast as one unsigned comparison */
        if ((uint16_t)((uint16_t)(f->ax[i].move_vsum >> 16) + fast) > 2 * fast) {
            f->quiet_count = 0;
            return 1;
        }
    }
    return 0;
}

void ins_integrate(ins_t *s)
{
    if (INS_SEED_BUILT && s->cfg.pipeline == INS_PIPELINE_SEED) {
        ins_seed_integrate(s);
        return;
    }
    ins_fix_t *f = &s->u.fx;
    uint8_t zupt = s->cfg.drift == INS_DRIFT_ZUPT;
    f->n++;
    uint8_t quiet = axis_step(f, &f->ax[0], f->acc[0], f->att.g[0], f->rate_free[0]);
    quiet &= axis_step(f, &f->ax[1], f->acc[1], f->att.g[1], f->rate_free[1]);
    quiet &= axis_step(f, &f->ax[2], f->acc[2], f->att.g[2], f->rate_free[2]);
    /* bit 1 of quiet: the rate alone is quiet */
    if ((quiet & 2) && !s->still) {
        if (f->rate_quiet < f->recover_n)
            f->rate_quiet++;
    } else {
        f->rate_quiet = 0;
    }
    quiet &= 1;
    /* stillness runs whatever the drift mode: it also gates the attitude correction */
    if (s->still) {
        if (!quiet) {
            s->still = 0;
            f->quiet_count = 0;
            /* the move began up to the detector's delay ago (taken as half an attitude block:
             * 64 samples at 1 kHz, where the low-pass's tau of 16 and the threshold crossing
             * take ~30 at a gentle start; block and low-pass are both bounded in time): after
             * the snapshot if that is old enough (then its drift goes), else somewhere near it
             * (the drift since the last re-anchoring, a block of bias, stays for the ZUPT) */
            uint8_t lag = f->att.block_n >> 1;
            if (zupt && f->n - f->snap_n >= lag) {
                reanchor(f);
                f->move_start = f->snap_n;
            } else {
                f->move_start = f->n - lag;
            }
        }
    } else if (quiet) {
        if (f->quiet_count == 0) {
            for (uint8_t i = 0; i < 3; i++) {
                f->ax[i].move_vsum = f->ax[i].vsum;
                f->ax[i].move_psum = f->ax[i].psum;
            }
        }
        if (++f->quiet_count >= f->still_n && !gliding(s)) {
            s->still = 1;
            if (zupt) {
                /* ZUPT: still since the quiet run began (sample n - quiet_count + 1), so the
                 * velocity there is drift; taken as growing linearly over the move, its
                 * trapezoid integral over the N samples of the move is sum((2k-1)/N) * v =
                 * N * v, which psum keeps >> 16 (>> 8 up to 500 Hz: the 8 bits cut there are
                 * 0.6 um); N saturates at 65,535 samples (a move of over 65 s at 1 kHz is
                 * drift-bound anyway). The samples since the quiet run began are drift too:
                 * back to that position. */
                uint32_t nmove = f->n - f->quiet_count + 1 - f->move_start;
                uint16_t nm = nmove > 65535u ? 65535u : (uint16_t)nmove;
                for (uint8_t i = 0; i < 3; i++) {
                    ins_axis_t *a = &f->ax[i];
                    int32_t drift = ins_mulhi16x32(nm, a->move_vsum);
                    if (!f->psum_shift16)
                        drift <<= 8;
                    /* the move alone, from the held position, for level_move() */
                    a->psum = a->move_psum - drift - a->hold_p;
                    a->vsum = a->vsum_prev = a->free_prev = 0;
                }
                level_move(f->ax, f->att.g);
                for (uint8_t i = 0; i < 3; i++)
                    f->ax[i].hold_p = f->ax[i].psum += f->ax[i].hold_p;
                snapshot(f);
            }
        }
    } else {
        f->quiet_count = 0;
    }
}

bool ins_update(ins_t *s)
{
    if (INS_SEED_BUILT && s->cfg.pipeline == INS_PIPELINE_SEED)
        return false;
    ins_fix_t *f = &s->u.fx;
    if (f->att.count < f->att.block_n)
        return false;
    /* on the attitude's block boundary, while still, the drift gathered since the last
     * snapshot goes (a ZUPT this very sample has just taken one: then it changes nothing) */
    if (s->still && s->cfg.drift == INS_DRIFT_ZUPT) {
        reanchor(f);
        snapshot(f);
    }
    ins_att_block(&f->att, f->off_a);
    return true;
}

bool ins_heavy_next(const ins_t *s)
{
    const ins_fix_t *f = &s->u.fx;
    return (!INS_SEED_BUILT || s->cfg.pipeline != INS_PIPELINE_SEED) &&
           (f->att.count + 1 >= f->att.block_n ||
            (!s->still && f->quiet_count + 1 >= f->still_n));
}

void ins_zero_position(ins_t *s)
{
    if (INS_SEED_BUILT && s->cfg.pipeline == INS_PIPELINE_SEED) {
        ins_seed_zero(s);
    } else {
        ins_fix_t *f = &s->u.fx;
        /* the sums and what is kept of them, up to the snapshot (which follows), zeroed */
        for (uint8_t i = 0; i < 3; i++) {
            uint8_t *b = (uint8_t *)&f->ax[i];
            for (uint8_t k = 0; k < offsetof(ins_axis_t, snap_v); k++)
                b[k] = 0;
        }
        f->move_start = f->n;
        snapshot(f);
    }
    uint8_t *b = (uint8_t *)s->vel;   /* and the outputs, vel to the end of pos */
    for (uint8_t k = 0; k < (uint8_t *)(s->pos + 3) - b; k++)
        b[k] = 0;
}

void ins_output(ins_t *s, ins_output_t *out)
{
    out->still = s->still;
    if (INS_SEED_BUILT && s->cfg.pipeline == INS_PIPELINE_SEED) {
        ins_seed_output(s, out);   /* its velocity and position too, into s as well */
        return;
    }
    const ins_fix_t *f = &s->u.fx;
    for (uint8_t i = 0; i < 3; i++) {
        out->vel[i] = s->vel[i] =
            sat16(ins_shr32(ins_mulhi16x32(f->vel_mul, f->ax[i].vsum), f->vel_shift));
        out->pos[i] = s->pos[i] =
            ins_shr32(ins_mulhi16x32(f->pos_mul, f->ax[i].psum), f->pos_shift);
        out->acc[i] = f->acc[i];
        out->acc_f[i] = sat16(ins_shr32(f->acc[i], f->acc_f_shift));
    }
    ins_gravity(s, out->grav);
}

void ins_gravity(const ins_t *s, int32_t g[3])
{
    const ins_fix_t *f = &s->u.fx;
    /* the estimate lags the motion by the sensor's filter delay: extrapolate the gravity
     * vector along the current rate by that delay, lead_q8 times this sample's step (the
     * integration keeps the delayed one, consistent with the delayed accelerometer) */
    for (uint8_t i = 0; i < 3; i++)
        g[i] = f->att.g[i] + ins_mul16x32((int16_t)f->lead_q8, f->att.turn[i] >> 8);
}

float ins_tilt_pitch(const int32_t grav[3], ins_tilt_t *t)
{
    /* pitch = atan2(-gx, gz), roll = atan2(gy, hypot(gx, gz)), from the Q30 vector cut to
     * Q14 (a byte shift) so the hypot fits a 32-bit isqrt */
    int16_t gx = (int16_t)((grav[0] + 32768L) >> 16), gz = (int16_t)((grav[2] + 32768L) >> 16);
    t->gy = (int16_t)((grav[1] + 32768L) >> 16);
    t->h = ins_isqrt32((uint32_t)(ins_mul16(gx, gx) + ins_mul16(gz, gz)));
    return (float)ins_atan2(-(int32_t)gx, gz) * (PI_F / 32768.0f);
}

float ins_tilt_roll(const ins_tilt_t *t)
{
    return (float)ins_atan2(t->gy, t->h) * (PI_F / 32768.0f);
}
