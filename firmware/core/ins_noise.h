/* ins_noise.h - accel noise filters on raw counts (before calibration, which is linear and so
 * commutes with the SMA and the 1-D Kalman): none, 1-D Kalman, the thesis's noise filter, SMA.
 * Integer state; the output is filtered counts times ins_noise_t.scale (SMA: its sum, so no
 * division; the calibration matrix absorbs the scale). */
#ifndef INS_NOISE_H
#define INS_NOISE_H

#include <stdint.h>

#define INS_SMA_MAX 16
#define INS_NOISE_Q 2          /* Kalman / noise filter / none: output in counts Q2 */

typedef struct {
    int16_t ring[INS_SMA_MAX][3];  /* SMA window, sample-major: one pointer per update */
    int32_t sum[3];                /* SMA window sums */
    int32_t x[3];                  /* Kalman / noise filter estimate, counts Q2 */
    float p;                       /* 1-D Kalman error covariance while the gain still moves */
    float q, r;
    int16_t gain;                  /* 1-D Kalman gain, Q15, shared by the three axes */
    int16_t big, small;            /* noise filter thresholds, counts Q2 */
    uint16_t npl;                  /* noise filter low-pass factor, Q16 (< 0.5) */
    uint8_t kind;                  /* ins_filter_kind_t */
    uint8_t n;                     /* SMA length */
    uint8_t idx;                   /* SMA ring position */
    uint8_t scale;                 /* output = counts * scale */
    uint8_t gain_settled;          /* gain sequence reached its fixed point */
    uint8_t started;
} ins_noise_t;

/* q, r: 1-D Kalman variances (counts^2); big, small: noise thresholds in counts; npl 0..1. */
void ins_noise_init(ins_noise_t *f, uint8_t kind, uint8_t sma_n, float q, float r,
                    int16_t big, int16_t small, float npl);
void ins_noise_step(ins_noise_t *f, const int16_t in[3], int32_t out[3]);

/* The SMA step of ins_noise_step (after the first sample), inline for the per-sample path. */
static inline void ins_noise_sma(ins_noise_t *f, const int16_t *in, int32_t *out)
{
    int16_t *slot = f->ring[f->idx];
    int32_t *sum = f->sum;
    sum[0] += (int32_t)in[0] - slot[0];
    sum[1] += (int32_t)in[1] - slot[1];
    sum[2] += (int32_t)in[2] - slot[2];
    slot[0] = in[0];
    slot[1] = in[1];
    slot[2] = in[2];
    out[0] = sum[0];
    out[1] = sum[1];
    out[2] = sum[2];
    if (++f->idx == f->n)
        f->idx = 0;
}

/* One step of the 1-D Kalman gain sequence (A = H = 1): with constant q and r it does not
 * depend on the data, so one sequence serves all axes. Advances *p, returns the gain. */
float ins_kalman1_gain(float *p, float q, float r);

#endif
