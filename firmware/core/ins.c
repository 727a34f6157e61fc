/* ins.c - configuration, the stage functions, and the fixed-point default pipeline.
 *
 * Default pipeline per sample (cycle budget 3,200 on the ATmega328P at 1 kHz):
 *  filter:    noise filter on raw counts (ins_noise), then the calibration as one int16 3x3
 *             matrix each for accel and gyro (scale, cross-axis, unit conversion, SMA's 1/n
 *             folded in) plus a constant for the sub-LSB residual: no division, no float.
 *  fuse:      gravity-vector Kalman (ins_att), accel correction only while still.
 *  integrate: free acceleration = accel - gravity; trapezoid sums in integers (exact);
 *             stillness = low-passed free accel and rate under thresholds for still_n samples;
 *             on becoming still: velocity to zero and the velocity drift of the move, taken
 *             as linear from the start of the move, removed from the position.
 * The seed pipeline (the thesis, float) is in ins_seed.c. */
#include "ins.h"
#include "ins_math.h"
#include "ins_seed.h"

#define PI_F 3.14159265f
#define G_MS2 9.80665f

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
    cfg->att_r = 0.03f;
    cfg->still_acc_mg = 10.0f;
    cfg->still_gyro_dps = 2.0f;
    cfg->still_n = 250;
    cfg->slowpass_alpha = 1e-4f;  /* the thesis gives no value: ~0.016 Hz at 1 kHz */
    ins_cal_result_default(&cfg->cal);
}

void ins_config_seed(ins_config_t *cfg)
{
    ins_config_default(cfg);
    cfg->pipeline = INS_PIPELINE_SEED;
    cfg->filter = INS_FILTER_KALMAN;
    cfg->drift = INS_DRIFT_SLOWPASS;
    cfg->att_q_bias = 0.003f;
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

static int16_t round16(float v)
{
    return (int16_t)(v < 0 ? v - 0.5f : v + 0.5f);
}

static int32_t round32(float v)
{
    return (int32_t)(v < 0 ? v - 0.5f : v + 0.5f);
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

static void fix_init(ins_t *s)
{
    const ins_config_t *cfg = &s->cfg;
    ins_fix_t *f = &s->u.fx;
    float lsb_g = (float)ins_acc_lsb_per_g(cfg->acc_fs_g);
    float one = (float)(1UL << INS_ACC_ONE_SHIFT);
    float rate = (float)cfg->rate_hz;

    /* accel: acc = M (counts + r) * one/lsb, input is counts * scale */
    float ka = one / (lsb_g * (float)s->nf.scale);
    float xmax = 32768.0f * (float)s->nf.scale;
    float rowmax = 0;
    for (uint8_t i = 0; i < 3; i++) {
        float row = 0;
        for (uint8_t j = 0; j < 3; j++) {
            float m = cfg->cal.acc_matrix[i * 3 + j];
            row += m < 0 ? -m : m;
        }
        rowmax = row > rowmax ? row : rowmax;
    }
    /* most fraction bits such that no coefficient and no row sum overflows */
    uint8_t q = 12;
    while (q > 0 && (rowmax * ka * (float)(1U << q) > 32767.0f ||
                     rowmax * ka * (float)(1U << q) * xmax > 2.0e9f))
        q--;
    f->acc_q = q;
    float ra = residual_scale_acc(cfg);
    for (uint8_t i = 0; i < 3; i++) {
        float off = 0;
        for (uint8_t j = 0; j < 3; j++) {
            float m = cfg->cal.acc_matrix[i * 3 + j];
            f->mat_a[i * 3 + j] = round16(m * ka * (float)(1U << q));
            off += m * cfg->cal.acc_residual[j] * ra;
        }
        f->off_a[i] = round32(off * one / lsb_g);
    }
    f->acc_f_shift = (uint8_t)(INS_ACC_ONE_SHIFT - log2_u16((uint16_t)lsb_g));

    /* gyro: rate in 2^-k rad/sample; the largest k keeping full scale (with 25 % for scale
     * errors) under 2^16, which ins_att_step needs */
    float rad_per_count = PI_F / 180.0f / ins_gyro_lsb_per_dps(cfg->gyro_fs_dps) / rate;
    uint8_t k = 30;
    while (k > 16 && 32768.0f * 1.25f * rad_per_count * (float)(1UL << k) >= 65536.0f)
        k--;
    float kw = rad_per_count * (float)(1UL << k);
    float rw = residual_scale_gyro(cfg);
    for (uint8_t i = 0; i < 3; i++) {
        float off = 0;
        for (uint8_t j = 0; j < 3; j++) {
            float m = cfg->cal.gyro_matrix[i * 3 + j];
            f->mat_w[i * 3 + j] = round16(m * kw * 16384.0f);
            off += m * cfg->cal.gyro_residual[j] * rw;
        }
        f->off_w[i] = round32(off * kw);
    }
    ins_att_init(&f->att, cfg->att_q_angle, cfg->att_q_bias, cfg->att_r, cfg->rate_hz, k);

    /* stillness thresholds on the low-passed signals */
    f->still_acc = round32(cfg->still_acc_mg * 0.001f * one);
    f->still_rate = round32(cfg->still_gyro_dps * PI_F / 180.0f / rate * (float)(1UL << k));

    /* output scales: vsum unit = g/2^20 * dt/2 (m/s); psum unit = vsum unit * dt/2 (m) */
    float cv = G_MS2 / one / (2.0f * rate) * 1.0e4f;            /* 0.1 mm/s per vsum unit */
    float cp = G_MS2 / one / (4.0f * rate * rate) * 1.0e6f;     /* um per psum unit */
    uint8_t vs = 0;
    while (vs < 30 && cv * 65536.0f * (float)(1UL << (vs + 1)) < 65535.0f)
        vs++;
    f->vel_shift = vs;
    f->vel_mul = (uint16_t)(cv * 65536.0f * (float)(1UL << vs) + 0.5f);
    uint8_t ps = 0;
    while (ps < 40 && cp * 65536.0f * (float)(1ULL << (ps + 1)) < 65535.0f)
        ps++;
    f->pos_shift = ps;
    f->pos_mul = (uint16_t)(cp * 65536.0f * (float)(1ULL << ps) + 0.5f);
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
                   round16(cfg->noise_big * k8), round16(cfg->noise_small * k8), cfg->noise_npl);
    if (cfg->pipeline == INS_PIPELINE_SEED)
        ins_seed_init(s);
    else
        fix_init(s);
}

/* (a * m) >> 16 for a 32-bit a without a 64-bit product: two 16x16 multiplies */
static int32_t mul_q16(int32_t a, uint16_t m)
{
    int16_t hi = (int16_t)(a >> 16);
    uint16_t lo = (uint16_t)a;
    return (int32_t)hi * m + (int32_t)(((uint32_t)lo * m) >> 16);
}

static int32_t mat_row(const int16_t *m, const int32_t *x)
{
    return (int32_t)m[0] * x[0] + (int32_t)m[1] * x[1] + (int32_t)m[2] * x[2];
}

static int32_t mat_row16(const int16_t *m, const int16_t *x)
{
    return (int32_t)m[0] * x[0] + (int32_t)m[1] * x[1] + (int32_t)m[2] * x[2];
}

void ins_filter(ins_t *s, const ins_raw_t *raw)
{
    if (s->cfg.pipeline == INS_PIPELINE_SEED) {
        ins_seed_filter(s, raw);
        return;
    }
    ins_noise_step(&s->nf, raw->acc, s->acc_x);
    ins_fix_t *f = &s->u.fx;
    uint8_t q = f->acc_q;
    int32_t rnd = (1L << q) >> 1;
    for (uint8_t i = 0; i < 3; i++) {
        f->acc[i] = ((mat_row(&f->mat_a[i * 3], s->acc_x) + rnd) >> q) + f->off_a[i];
        f->rate[i] = ((mat_row16(&f->mat_w[i * 3], raw->gyro) + 8192) >> 14) + f->off_w[i];
    }
}

void ins_fuse(ins_t *s, const ins_raw_t *raw)
{
    if (s->cfg.pipeline == INS_PIPELINE_SEED) {
        ins_seed_fuse(s, raw);
        return;
    }
    ins_fix_t *f = &s->u.fx;
    if (!f->started) {
        ins_att_align(&f->att, f->acc);
        f->started = 1;
    }
    ins_att_step(&f->att, f->rate, f->acc, s->still, f->rate_free);
}

static int32_t iabs(int32_t v)
{
    return v < 0 ? -v : v;
}

static int16_t sat16(int32_t v)
{
    return (int16_t)(v > 32767 ? 32767 : v < -32768 ? -32768 : v);
}

void ins_integrate(ins_t *s)
{
    if (s->cfg.pipeline == INS_PIPELINE_SEED) {
        ins_seed_integrate(s);
        return;
    }
    ins_fix_t *f = &s->u.fx;
    uint8_t zupt = s->cfg.drift == INS_DRIFT_ZUPT;
    uint8_t quiet = 1;
    f->n++;
    for (uint8_t i = 0; i < 3; i++) {
        int32_t fr = f->acc[i] - ((f->att.g[i] + 512) >> 10);   /* free acceleration */
        /* low-passes with tau = 16 samples: enough to keep noise under the thresholds */
        f->lp_free[i] += (fr - f->lp_free[i]) >> 4;
        f->lp_rate[i] += (f->rate_free[i] - f->lp_rate[i]) >> 4;
        if (iabs(f->lp_free[i]) > f->still_acc || iabs(f->lp_rate[i]) > f->still_rate)
            quiet = 0;
        if (s->still && zupt) {
            fr = 0;          /* held still: nothing to integrate */
        } else {
            int32_t v = f->vsum[i] + fr + f->free_prev[i];
            f->psum[i] += (int64_t)v + f->vsum_prev[i];
            f->vsum[i] = v;
        }
        f->free_prev[i] = fr;
        f->vsum_prev[i] = f->vsum[i];
    }
    /* stillness runs whatever the drift mode: it also gates the attitude correction */
    if (s->still) {
        if (!quiet) {
            s->still = 0;
            f->move_start = f->n - 1;
            f->quiet_count = 0;
        }
    } else if (quiet) {
        if (f->quiet_count == 0) {
            f->quiet_start = f->n;
            for (uint8_t i = 0; i < 3; i++) {
                f->move_vsum[i] = f->vsum[i];
                f->move_psum[i] = f->psum[i];
            }
        }
        if (++f->quiet_count >= s->cfg.still_n) {
            s->still = 1;
            if (zupt) {
                /* ZUPT: still since quiet_start, so the velocity there is drift; taken as
                 * growing linearly over the move, its trapezoid integral over the N samples
                 * of the move is sum((2k-1)/N) * v = N * v */
                int32_t nmove = (int32_t)(f->quiet_start - f->move_start);
                for (uint8_t i = 0; i < 3; i++) {
                    f->psum[i] = f->move_psum[i] - (int64_t)f->move_vsum[i] * nmove;
                    f->vsum[i] = 0;
                    f->vsum_prev[i] = 0;
                    f->free_prev[i] = 0;
                }
            }
        }
    } else {
        f->quiet_count = 0;
    }
    for (uint8_t i = 0; i < 3; i++) {
        s->acc_f[i] = sat16(f->acc[i] >> f->acc_f_shift);
        s->vel[i] = sat16(mul_q16(f->vsum[i], f->vel_mul) >> f->vel_shift);
        s->pos[i] = mul_q16((int32_t)(f->psum[i] >> f->pos_shift), f->pos_mul);
    }
}

void ins_zero_position(ins_t *s)
{
    if (s->cfg.pipeline == INS_PIPELINE_SEED) {
        ins_seed_zero(s);
    } else {
        ins_fix_t *f = &s->u.fx;
        for (uint8_t i = 0; i < 3; i++) {
            f->vsum[i] = f->vsum_prev[i] = f->free_prev[i] = 0;
            f->psum[i] = 0;
            f->move_vsum[i] = 0;
            f->move_psum[i] = 0;
        }
        f->move_start = f->quiet_start = f->n;
    }
    for (uint8_t i = 0; i < 3; i++) {
        s->vel[i] = 0;
        s->pos[i] = 0;
    }
}

void ins_output(const ins_t *s, ins_output_t *out)
{
    for (uint8_t i = 0; i < 3; i++) {
        out->acc_f[i] = s->acc_f[i];
        out->vel[i] = s->vel[i];
        out->pos[i] = s->pos[i];
    }
    out->still = s->still;
    if (s->cfg.pipeline == INS_PIPELINE_SEED) {
        ins_seed_output(s, out);
        return;
    }
    const ins_fix_t *f = &s->u.fx;
    const int32_t *g = f->att.g;
    for (uint8_t i = 0; i < 3; i++) {
        out->acc[i] = f->acc[i];
        out->grav[i] = g[i];
    }
    /* pitch = atan2(-gx, gz), roll = atan2(gy, hypot(gx, gz)), from the Q30 vector cut to
     * Q15 so the hypot fits a 32-bit isqrt */
    int32_t gx = g[0] >> 15, gy = g[1] >> 15, gz = g[2] >> 15;
    uint16_t h = ins_isqrt32((uint32_t)(gx * gx) + (uint32_t)(gz * gz));
    out->pitch = (float)ins_atan2(-gx, gz) * (PI_F / 32768.0f);
    out->roll = (float)ins_atan2(gy, h) * (PI_F / 32768.0f);
}
