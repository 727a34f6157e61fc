/* ins_att.c - see ins_att.h.
 *
 * Per sample, with g the estimated gravity and w the bias-free rate (rad per sample):
 *   predict  g += g x w                      (gravity seen from the body turns by -w)
 *   sums     of the accel direction and the rate, for the block
 *   |g| -> 1 one Newton step a block (no sqrt, no division)
 * Per block that is confirmed still (mean accel m, mean rate):
 *   e = g x m: the small rotation from g to m. TKJ innovation y = -e (a body-angle error):
 *   the angle update moves g toward m by k0 (a blend, the radial part goes in the
 *   renormalisation); the bias update is b += k1 y per axis. Still also means the true rate
 *   is zero: the bias also tracks the mean rate (zero-rate update). */
#include "ins_att.h"
#include "ins_mul.h"

static float sqrt_newton(float x)
{
    /* Newton's iteration: keeps libm's sqrtf out of the default pipeline; init-time only */
    if (x <= 0)
        return 0;
    float y = x > 1 ? x : 1;
    for (uint8_t i = 0; i < 40; i++)
        y = 0.5f * (y + x / y);
    return y;
}

void ins_att_gains(float q_angle, float q_bias, float r, float dt, float *k0, float *k1)
{
    /* Start from the continuous-time solution (angle/bias system, measurement density
     * r dt): p01 = -sqrt(qb r dt), p00 = sqrt(r dt (qa - 2 p01)), p11 = -p00 p01 / (r dt);
     * then the TKJ covariance iteration to the discrete fixed point. From P = 0 the bias
     * mode takes far too many steps when q_bias is small. Runs once at init. */
    float rc = r * dt;
    float p01 = -sqrt_newton(q_bias * rc);
    float p00 = sqrt_newton(rc * (q_angle - 2.0f * p01));
    float p11 = -p00 * p01 / rc;
    float g0 = -1, g1 = 0;
    for (uint16_t i = 0; i < 4000; i++) {
        float a00 = p00 + dt * (dt * p11 - 2.0f * p01 + q_angle);
        float a01 = p01 - dt * p11;
        float a11 = p11 + q_bias * dt;
        float s = a00 + r;
        float n0 = a00 / s, n1 = a01 / s;
        p00 = a00 - n0 * a00;
        p01 = a01 - n0 * a01;
        p11 = a11 - n1 * a01;
        if (n0 == g0 && n1 == g1)
            break;
        g0 = n0;
        g1 = n1;
    }
    *k0 = g0;
    *k1 = g1;
}

/* log2 of the block length (once per block) */
static uint8_t block_shift(const ins_att_t *a)
{
    uint8_t s = 0;
    for (uint8_t n = a->block_n; n > 1; n >>= 1)
        s++;
    return s;
}

void ins_att_init(ins_att_t *a, float q_angle, float q_bias, float r, uint16_t rate_hz,
                  uint8_t rate_k, uint8_t block_shift)
{
    float k0, k1;
    float dt = 1.0f / (float)rate_hz;
    a->block_n = (uint8_t)(1u << block_shift);
    float nb = (float)a->block_n;
    /* one measurement per block: the mean of N samples (variance R/N) every N dt */
    ins_att_gains(q_angle, q_bias, r / nb, dt * nb, &k0, &k1);
    a->k0 = (int16_t)(k0 * 32768.0f + 0.5f);   /* per block it is large: Q15 */
    /* bias units 2^-(k+16) rad/sample; innovation e in Q20 rad: b += (e * k1q) >> s,
     * k1q = -k1 * dt * 2^(k+16) / 2^20 * 2^s, the byte shift s (0, 8, 16) that keeps k1q
     * in int16 with the most bits */
    float k1q = -k1 * dt * (float)(1UL << rate_k) * 16.0f;
    a->k1_shift = 8;
    if (k1q < 128.0f) {
        a->k1_shift = 16;
        k1q *= 256.0f;
    } else if (k1q > 32767.0f) {
        a->k1_shift = 0;
        k1q /= 256.0f;
    }
    a->k1 = (int16_t)(k1q > 32767.0f ? 32767.0f : k1q + 0.5f);
    a->pshift = (uint8_t)(24 - rate_k);
    for (uint8_t i = 0; i < 3; i++) {
        a->bias[i] = 0;
        a->g[i] = a->turn[i] = 0;
        a->sum_m[i] = a->sum_w[i] = 0;
    }
    a->g[2] = 1L << 30;
    a->count = 0;
    a->blk_still = 1;
    a->prev_ok = 0;
    a->blocks = 0;
}

/* Q30 -> Q14, rounded: a byte shift (AVR shifts by other amounts loop bit by bit) */
static int16_t hi16(int32_t v)
{
    return (int16_t)((v + 32768L) >> 16);
}

static int16_t clamp16(int32_t v)
{
    return (int16_t)(v > 32767 ? 32767 : v < -32767 ? -32767 : v);
}

/* One Newton step of |g| -> 1: g += g (1 - |g|^2) / 2, |g|^2 from the Q14 parts, (1 - |g|^2)
 * in Q15 (clamped at +-1): Q14 * Q15 = Q29, which is the half in Q30. The direction, which is
 * the tilt, is not affected. Returns the step's (1 - |g|^2) in Q15. */
__attribute__((noinline)) static int16_t ins_att_unit_step(int32_t g[3])
{
    /* loops: once a block, flash matters more than the ~100 cycles they add */
    int16_t q[3];
    int32_t d = 1L << 28;
    for (uint8_t i = 0; i < 3; i++) {
        q[i] = hi16(g[i]);
        d -= ins_mul16(q[i], q[i]);
    }
    int16_t err = clamp16(d >> 13);
    for (uint8_t i = 0; i < 3; i++)
        g[i] += ins_mul16(q[i], err);
    return err;
}

void ins_att_align(ins_att_t *a, const int32_t acc[3])
{
    /* start at the measured gravity direction: acc (2^20 per g) read as Q30, then taken to
     * unit length by the steps the blocks use (from 0.5 or 1.5 g in 7, from 1 g +-10 % in 3;
     * ~200 cycles each, where float took ~5k: at the end of the first block that made the
     * sample late at 1 kHz) */
    uint32_t n2 = 0;
    for (uint8_t i = 0; i < 3; i++) {
        int16_t q = clamp16((acc[i] + 32) >> 6);   /* Q14, a component past 2 g is rejected */
        n2 += (uint32_t)ins_mul16(q, q);
    }
    if (n2 < 1UL << 26 || n2 > 9UL << 26)   /* |acc| outside 0.5 .. 1.5 g: not gravity alone */
        return;                            /* keep the previous estimate */
    for (uint8_t i = 0; i < 3; i++)
        a->g[i] = acc[i] << 10;
    ins_att_unit(a->g);
}

void ins_att_unit(int32_t v[3])
{
    /* |v| grows by at most half a step (the error clamped at 1): from 0.01 in ~15 steps. A
     * step from an error e (the one it returns) leaves ~3/4 e^2: from |e| <= 2^-7 that is
     * 4.6e-5, under the Q14 parts' resolution (6.1e-5), and the step after it would change
     * nothing. At a ZUPT the error is the sensor's x off the horizontal (gx^2) and |g|'s
     * own, which follows the accelerometer's mean through the still blocks: a 3 mg low
     * reading and 2° of pitch made two steps, ~600 cycles, and a sample late at 96 % duty */
    for (uint8_t k = 0; k < 24; k++) {
        int16_t err = ins_att_unit_step(v);
        if (err >= -256 && err <= 256)
            break;
    }
}


/* The correction from one still block (sums of accel in Q12 g and of rate). Once per block:
 * kept out of line and with plain products, for flash rather than cycles.
 * At rest the accelerometer's mean less gravity along g is its own error (across g the tilt
 * takes it up): the MPU6050's bias moves with its die's temperature, by several mg as the die
 * warms after power-on (-6 mg on z over a 10 °C warm-up on seed 10's unit), which ate the
 * stillness threshold (10 mg) until the noise crossed it, the attitude went uncorrected and
 * the estimate ran away. Each still block takes 1/16 of it out of the accel offsets acc_off
 * (units 2^-20 g): tau ~2 s at 1 kHz, 0.4 mg behind a warm-up's 0.2 mg/s. */
__attribute__((noinline)) static void correct(ins_att_t *a, const int32_t *sm,
                                               const int32_t *sw, uint8_t bs, int32_t *acc_off)
{
    /* block mean, Q12 sums of 2^bs samples -> Q14 */
    int16_t g[3], m[3];
    for (uint8_t i = 0; i < 3; i++) {
        g[i] = hi16(a->g[i]);
        m[i] = clamp16(sm[i] >> (bs - 2));
    }
    int32_t along = 0;   /* g . (m - g), Q28 */
    /* e = g x m (Q28), kept as Q20 (clamped at +-0.03 rad: larger disagreements move the
     * bias no faster); e_i = g_j m_k - g_k m_j with (i, j, k) cyclic */
    for (uint8_t i = 0; i < 3; i++) {
        uint8_t j = i == 2 ? 0 : i + 1, k = i == 0 ? 2 : i - 1;
        int16_t e = clamp16((ins_mul16(g[j], m[k]) - ins_mul16(g[k], m[j]) + 128) >> 8);
        /* angle: g += k0 (m - g): Q14 * Q15 = Q29 */
        int16_t dm = clamp16((int32_t)m[i] - g[i]);
        a->g[i] += ins_mul16(dm, a->k0) << 1;
        along += ins_mul16(g[i], dm);
        /* bias: TKJ b += k1 y, y = -e, k1 < 0: b += |k1| e */
        int32_t db = ins_mul16(e, a->k1);
        db = a->k1_shift == 16 ? db >> 16 : a->k1_shift == 8 ? db >> 8 : db;
        /* zero-rate update: b moves 1/4 of the way to the block's mean rate; the mean in
         * units of 2^-16 rate is sum << (16 - block shift) */
        int32_t mean = (sw[i] << 8) << (8 - bs);   /* a byte shift first: AVR shifts loop */
        a->bias[i] += db + ((mean - a->bias[i]) >> 2);
    }
    int16_t d = (int16_t)(along >> 10);   /* 2^-18 g (under ~0.02 g while still) */
    for (uint8_t i = 0; i < 3; i++)       /* g d / 16 in 2^-20 g: Q14 x 2^-18 g >> 12, >> 4 */
        acc_off[i] -= (ins_mul16(g[i], d) + 32768L) >> 16;
}

/* 16x16 products only (the AVR multiplies 8x8 in hardware; 16x32 costs twice 16x16) and
 * shifts by whole bytes where the precision allows. Axes are written out: -Os keeps loops,
 * and indexing costs as much as the arithmetic. */
void ins_att_step(ins_att_t *a, const int16_t rate[3], const int32_t acc[3], uint8_t still,
                  int16_t w[3])
{
    int32_t *b = a->bias;
    w[0] = (int16_t)(rate[0] - hi16(b[0]));
    w[1] = (int16_t)(rate[1] - hi16(b[1]));
    w[2] = (int16_t)(rate[2] - hi16(b[2]));
    int16_t gx = hi16(a->g[0]), gy = hi16(a->g[1]), gz = hi16(a->g[2]);
    /* predict: g += g x w; Q14 * 2^-k rad is Q30 * 2^(k-16): a byte down, 24 - k up */
    int32_t cx = (ins_mul16(gy, w[2]) - ins_mul16(gz, w[1]) + 128) >> 8;
    int32_t cy = (ins_mul16(gz, w[0]) - ins_mul16(gx, w[2]) + 128) >> 8;
    int32_t cz = (ins_mul16(gx, w[1]) - ins_mul16(gy, w[0]) + 128) >> 8;
    uint8_t ps = a->pshift;
    int32_t *t = a->turn;
    if (ps == 2) {   /* 250 deg/s at 1 kHz: a constant shift */
        t[0] = cx << 2;
        t[1] = cy << 2;
        t[2] = cz << 2;
    } else {
        t[0] = cx << ps;
        t[1] = cy << ps;
        t[2] = cz << ps;
    }
    a->g[0] += t[0];
    a->g[1] += t[1];
    a->g[2] += t[2];
    /* block sums: accel direction in Q12 g (a byte down from 2^20; the noise dithers the
     * cut bits, the block mean keeps them) */
    a->sum_m[0] += (acc[0] + 128) >> 8;
    a->sum_m[1] += (acc[1] + 128) >> 8;
    a->sum_m[2] += (acc[2] + 128) >> 8;
    a->sum_w[0] += rate[0];
    a->sum_w[1] += rate[1];
    a->sum_w[2] += rate[2];
    a->blk_still &= still;
    a->count++;
}

void ins_att_block(ins_att_t *a, int32_t acc_off[3])
{
    /* |g| -> 1 once a block: the first-order turn above lengthens g by |w|^2 a sample
     * (2.4e-3 over 128 samples at 250 deg/s), one Newton step takes that to ~1e-6 */
    ins_att_unit_step(a->g);
    uint8_t bs = block_shift(a);
    if (a->blocks == 0) {
        /* the first block (the unit is at rest when the estimation starts, right after
         * calibration): its mean is a far better start than the first sample */
        int32_t mean[3];
        for (uint8_t i = 0; i < 3; i++)
            mean[i] = a->sum_m[i] << (8 - bs);   /* Q12 sums of 2^bs samples: 2^20 per g */
        ins_att_align(a, mean);
    }
    if (a->blocks != 255)
        a->blocks++;
    if (a->blk_still) {
        if (a->prev_ok)
            correct(a, a->prev_m, a->prev_w, bs, acc_off);
        for (uint8_t i = 0; i < 3; i++) {
            a->prev_m[i] = a->sum_m[i];
            a->prev_w[i] = a->sum_w[i];
        }
        a->prev_ok = 1;
    } else {
        a->prev_ok = 0;
    }
    for (uint8_t i = 0; i < 3; i++)
        a->sum_m[i] = a->sum_w[i] = 0;
    a->count = 0;
    a->blk_still = 1;
}
