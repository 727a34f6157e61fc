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

void ins_att_gains(float q_angle, float q_bias, float r, float dt, float *k0, float *k1)
{
    /* Riccati iteration of the TKJ filter from P = 0 (as the thesis starts) to its fixed
     * point; runs once at init, never per sample */
    float p00 = 0, p01 = 0, p11 = 0, g0 = -1, g1 = 0;
    for (uint16_t i = 0; i < 30000; i++) {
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
    float dt = 1.0f / (float)rate_hz;
    ins_att_gains(q_angle, q_bias, r, dt, &k0, &k1);
    a->k0 = (int16_t)(k0 * 65536.0f + 0.5f);
    /* bias units: 2^-(rate_k+16) rad/sample; innovation e in Q27 (clamped to 2^23) is
     * applied as (e * k1q) >> 12, so k1q = -k1 * dt * 2^(rate_k+16) * 2^12 / 2^27 */
    a->k1 = (int16_t)(-k1 * dt * (float)(1UL << rate_k) * 2.0f + 0.5f);
    a->rate_k = rate_k;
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

static int16_t hi16(int32_t v)
{
    return (int16_t)((v + 32768L) >> 16);   /* Q30 -> Q14, rounded */
}

void ins_att_step(ins_att_t *a, const int32_t rate[3], const int32_t acc[3], uint8_t correct,
                  int32_t rate_out[3])
{
    int32_t w[3];
    for (uint8_t i = 0; i < 3; i++)
        w[i] = rate[i] - ((a->bias[i] + 32768L) >> 16);
    int16_t q[3] = {hi16(a->g[0]), hi16(a->g[1]), hi16(a->g[2])};
    int16_t gx = q[0], gy = q[1], gz = q[2];
    /* g x w: Q14 * rate units; |w| < 2^16 (rate_k is chosen so) keeps each product < 2^30 */
    int32_t cx = (int32_t)gy * w[2] - (int32_t)gz * w[1];
    int32_t cy = (int32_t)gz * w[0] - (int32_t)gx * w[2];
    int32_t cz = (int32_t)gx * w[1] - (int32_t)gy * w[0];
    /* Q14 * 2^-k rad -> Q30: shift by k - 16 */
    uint8_t sh = (uint8_t)(a->rate_k - 16);
    a->g[0] += cx >> sh;
    a->g[1] += cy >> sh;
    a->g[2] += cz >> sh;
    if (correct) {
        /* measured direction, 1 g = 2^13 (|a| ~ 1 g while still; clamp keeps int16) */
        int16_t m[3];
        for (uint8_t i = 0; i < 3; i++) {
            int32_t v = acc[i] >> (INS_ACC_ONE_SHIFT - 13);
            m[i] = (int16_t)(v > 32767 ? 32767 : v < -32767 ? -32767 : v);
        }
        /* e = g x m, Q27 */
        int32_t e[3];
        e[0] = (int32_t)gy * m[2] - (int32_t)gz * m[1];
        e[1] = (int32_t)gz * m[0] - (int32_t)gx * m[2];
        e[2] = (int32_t)gx * m[1] - (int32_t)gy * m[0];
        for (uint8_t i = 0; i < 3; i++) {
            /* angle: g += k0 (m - g), in Q30 via Q14 differences (k0 is small) */
            int32_t d = ((int32_t)m[i] << 1) - q[i];
            a->g[i] += d * a->k0;
            /* bias: TKJ b += k1 * y with y = -e; k1 < 0 so b += |k1| e */
            int32_t ec = e[i] > (1L << 23) ? (1L << 23) : e[i] < -(1L << 23) ? -(1L << 23) : e[i];
            a->bias[i] += (ec * a->k1) >> 12;
            /* zero-rate update: still means the true rate is 0, so the gyro reads its bias */
            int32_t wr = rate[i] > 16383 ? 16383 : rate[i] < -16383 ? -16383 : rate[i];
            a->bias[i] += (wr << 6) - (a->bias[i] >> 10);
        }
    }
    /* |g| -> 1: g *= (3 - |g|^2) / 2, |g|^2 from the Q14 parts (Q28) */
    gx = hi16(a->g[0]);
    gy = hi16(a->g[1]);
    gz = hi16(a->g[2]);
    int32_t n2 = (int32_t)gx * gx + (int32_t)gy * gy + (int32_t)gz * gz;
    int16_t err = (int16_t)(((1L << 28) - n2) >> 14);   /* Q14, small once normalised */
    a->g[0] += ((int32_t)gx * err) << 1;
    a->g[1] += ((int32_t)gy * err) << 1;
    a->g[2] += ((int32_t)gz * err) << 1;
    for (uint8_t i = 0; i < 3; i++)
        rate_out[i] = w[i];
}
