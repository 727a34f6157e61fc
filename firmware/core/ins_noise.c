/* ins_noise.c - see ins_noise.h. */
#include "ins_noise.h"
#include "ins.h"
#include "ins_mul.h"

#define ONE_Q2 (1L << INS_NOISE_Q)

float ins_kalman1_gain(float *p, float q, float r)
{
    float pp = *p + q;          /* eq. 3.2 */
    float k = pp / (pp + r);    /* eq. 3.3 */
    *p = (1.0f - k) * pp;       /* eq. 3.6 */
    return k;
}

void ins_noise_init(ins_noise_t *f, uint8_t kind, uint8_t sma_n, float q, float r,
                    int16_t big, int16_t small, float npl)
{
    uint8_t *b = (uint8_t *)f;
    for (uint16_t i = 0; i < sizeof(*f); i++)
        b[i] = 0;
    f->kind = kind;
    f->n = sma_n < 1 ? 1 : sma_n > INS_SMA_MAX ? INS_SMA_MAX : sma_n;
    f->scale = kind == INS_FILTER_SMA ? f->n : (uint8_t)ONE_Q2;
    f->q = q;
    f->r = r;
    f->p = 1.0f;                /* the thesis starts from P = 1 */
    f->big = (int16_t)(big * ONE_Q2);
    f->small = (int16_t)(small * ONE_Q2);
    /* Q16 in an int16 product: NPL below 0.5 (the thesis: 0.01; larger is no low-pass) */
    f->npl = (uint16_t)((npl < 0.49f ? npl : 0.49f) * 65536.0f + 0.5f);
}

/* Gain sequence: a float step per sample (shared by the axes) until the Q12 gain stops
 * changing, then nothing: the steady state costs no arithmetic at all. */
static void kalman_gain_advance(ins_noise_t *f)
{
    if (f->gain_settled)
        return;
    float k = ins_kalman1_gain(&f->p, f->q, f->r);
    int16_t g = (int16_t)(k >= 1.0f ? 32767 : k * 32768.0f + 0.5f);
    if (g == f->gain)
        f->gain_settled = 1;
    f->gain = g;
}

static void start(ins_noise_t *f, const int16_t in[3])
{
    {
        /* start from the first sample: no start-up transient to integrate */
        for (uint8_t i = 0; i < 3; i++) {
            f->x[i] = (int32_t)in[i] * ONE_Q2;
            f->sum[i] = 0;
            for (uint8_t j = 0; j < f->n; j++) {
                f->ring[j][i] = in[i];
                f->sum[i] += in[i];
            }
        }
        f->started = 1;
    }
}

void ins_noise_step(ins_noise_t *f, const int16_t in[3], int32_t out[3])
{
    if (!f->started)
        start(f, in);
    switch (f->kind) {
    case INS_FILTER_SMA:
        ins_noise_sma(f, in, out);
        break;
    case INS_FILTER_KALMAN:
        kalman_gain_advance(f);
        for (uint8_t i = 0; i < 3; i++) {
            int32_t d = (int32_t)in[i] * ONE_Q2 - f->x[i];   /* eq. 3.4 innovation */
            /* 16-bit innovation: a jump over 8191 counts takes two samples */
            int16_t d16 = (int16_t)(d > 32767 ? 32767 : d < -32767 ? -32767 : d);
            f->x[i] += ((ins_mul16(d16, f->gain) << 1) + 32768L) >> 16;   /* Q15 gain */
            out[i] = f->x[i];
        }
        break;
    case INS_FILTER_NOISE:
        /* the evident intent of the thesis's pseudo-code: a large jump is a real change and
         * passes, a medium one is averaged with the previous output, a small one is noise
         * and is low-passed with NPL */
        for (uint8_t i = 0; i < 3; i++) {
            int32_t d = (int32_t)in[i] * ONE_Q2 - f->x[i];
            if (d > f->big || d < -f->big) {
                f->x[i] += d;
            } else {   /* |d| <= big: 16 bits from here */
                int16_t d16 = (int16_t)d;
                if (d16 > f->small || d16 < -f->small)
                    f->x[i] += d16 / 2;
                else
                    f->x[i] += (ins_mul16(d16, (int16_t)f->npl) + 32768L) >> 16;
            }
            out[i] = f->x[i];
        }
        break;
    default:
        for (uint8_t i = 0; i < 3; i++)
            out[i] = (int32_t)in[i] * ONE_Q2;
        break;
    }
}
