/* ins_att.c - see ins_att.h.
 *
 * Per sample, with g the estimated gravity and w the bias-free rate (rad per sample):
 *   predict  g += g x w                       (gravity seen from the body turns by -w)
 *   correct  (still only) e = g x a/|a|: the small rotation from g to the measured a.
 *            TKJ innovation y = -e (a body-angle error); angle update moves g toward a by
 *            k0 (done as a blend, the radial part is removed by the renormalisation);
 *            bias update b += k1 * y per axis.
 *            Still also means the true rate is zero: the bias also tracks the gyro directly.
 *   renormalise |g| = 1 by one Newton step (no sqrt, no division). */
#include "ins_att.h"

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

void ins_att_init(ins_att_t *a, float q_angle, float q_bias, float r, uint16_t rate_hz,
                  uint8_t rate_k)
{
    float k0, k1;
    float dt = 2.0f / (float)rate_hz;   /* the correction runs every other sample */
    ins_att_gains(q_angle, q_bias, r, dt, &k0, &k1);
    a->k0 = (int16_t)(k0 * 65536.0f + 0.5f);
    /* bias units 2^-(k+16) rad/sample; innovation e in Q20 rad: b += (e * k1q) >> 8 or 16,
     * k1q = -k1 * dt * 2^(k+16) / 2^20 * 2^(8 or 16): the shift that keeps k1q in int16 */
    float k1q = -k1 / (float)rate_hz * (float)(1UL << rate_k) * 16.0f;
    a->k1_shift16 = k1q < 128.0f;
    if (a->k1_shift16)
        k1q *= 256.0f;
    a->k1 = (int16_t)(k1q > 32767.0f ? 32767.0f : k1q + 0.5f);
    a->pshift = (uint8_t)(24 - rate_k);
    for (uint8_t i = 0; i < 3; i++) {
        a->bias[i] = 0;
        a->g[i] = 0;
    }
    a->g[2] = 1L << 30;
}

void ins_att_align(ins_att_t *a, const int32_t acc[3])
{
    /* normalise in float once: start at the measured gravity direction */
    float v[3], n = 0;
    for (uint8_t i = 0; i < 3; i++) {
        v[i] = (float)acc[i] * (1.0f / (float)(1UL << INS_ACC_ONE_SHIFT));
        n += v[i] * v[i];
    }
    if (n < 0.25f || n > 2.25f)   /* not gravity alone: keep the previous estimate */
        return;
    float y = 1.0f;                 /* Newton 1/sqrt(n): no libm sqrt in the image */
    for (uint8_t i = 0; i < 30; i++)
        y = y * (1.5f - 0.5f * n * y * y);
    for (uint8_t i = 0; i < 3; i++)
        a->g[i] = (int32_t)(v[i] * y * 1073741824.0f);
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

/* 16x16 products only (the AVR multiplies 8x8 in hardware; 16x32 costs twice 16x16) and
 * shifts by whole bytes where the precision allows. Axes are written out: -Os keeps loops,
 * and indexing costs as much as the arithmetic. */
void ins_att_step(ins_att_t *a, const int16_t rate[3], const int32_t acc[3], uint8_t mode,
                  int16_t w[3])
{
    int32_t *b = a->bias;
    w[0] = (int16_t)(rate[0] - hi16(b[0]));
    w[1] = (int16_t)(rate[1] - hi16(b[1]));
    w[2] = (int16_t)(rate[2] - hi16(b[2]));
    int16_t gx = hi16(a->g[0]), gy = hi16(a->g[1]), gz = hi16(a->g[2]);
    /* predict: g += g x w; Q14 * 2^-k rad is Q30 * 2^(k-16): a byte down, 24 - k up */
    int32_t cx = ((int32_t)gy * w[2] - (int32_t)gz * w[1] + 128) >> 8;
    int32_t cy = ((int32_t)gz * w[0] - (int32_t)gx * w[2] + 128) >> 8;
    int32_t cz = ((int32_t)gx * w[1] - (int32_t)gy * w[0] + 128) >> 8;
    uint8_t ps = a->pshift;
    a->g[0] += cx << ps;
    a->g[1] += cy << ps;
    a->g[2] += cz << ps;
    if (mode == 1) {
        /* measured direction, 1 g = 2^14 like g (|a| ~ 1 g while still) */
        int16_t mx = clamp16(((acc[0] + 128) >> 8) << 2);
        int16_t my = clamp16(((acc[1] + 128) >> 8) << 2);
        int16_t mz = clamp16(((acc[2] + 128) >> 8) << 2);
        /* e = g x m (Q28): the small rotation from g to m; kept as Q20 int16 (clamp +-0.03
         * rad: larger disagreements move the bias no faster) */
        int16_t ex = clamp16(((int32_t)gy * mz - (int32_t)gz * my + 128) >> 8);
        int16_t ey = clamp16(((int32_t)gz * mx - (int32_t)gx * mz + 128) >> 8);
        int16_t ez = clamp16(((int32_t)gx * my - (int32_t)gy * mx + 128) >> 8);
        /* angle: g += k0 (m - g): Q14 * Q16 = Q30; the radial part goes in the renormalisation */
        a->g[0] += (int32_t)clamp16((int32_t)mx - gx) * a->k0;
        a->g[1] += (int32_t)clamp16((int32_t)my - gy) * a->k0;
        a->g[2] += (int32_t)clamp16((int32_t)mz - gz) * a->k0;
        /* bias: TKJ b += k1 y with y = -e, k1 < 0: b += |k1| e, scaled by a byte shift */
        int32_t bx = (int32_t)ex * a->k1, by = (int32_t)ey * a->k1, bz = (int32_t)ez * a->k1;
        if (a->k1_shift16) {
            bx >>= 16;
            by >>= 16;
            bz >>= 16;
        } else {
            bx >>= 8;
            by >>= 8;
            bz >>= 8;
        }
        /* zero-rate update: still means the true rate is 0, so the gyro reads its bias;
         * b += (rate - b) / 256 in units of 2^-16 rate */
        b[0] += bx + ((int32_t)rate[0] << 8) - (b[0] >> 8);
        b[1] += by + ((int32_t)rate[1] << 8) - (b[1] >> 8);
        b[2] += bz + ((int32_t)rate[2] << 8) - (b[2] >> 8);
        return;
    }
    if (mode != 2)
        return;
    /* |g| -> 1: g += g (1 - |g|^2) / 2; |g|^2 in Q28 from the Q14 parts, (1 - |g|^2) in Q12 */
    gx = hi16(a->g[0]);
    gy = hi16(a->g[1]);
    gz = hi16(a->g[2]);
    int32_t n2 = (int32_t)gx * gx + (int32_t)gy * gy + (int32_t)gz * gz;
    int16_t err = clamp16(((1L << 28) - n2 + 32768L) >> 16);
    /* Q14 * Q12 = Q26; / 2 in Q30 = << 3 */
    a->g[0] += ((int32_t)gx * err) << 3;
    a->g[1] += ((int32_t)gy * err) << 3;
    a->g[2] += ((int32_t)gz * err) << 3;
}
