/* ins_att.h - attitude as the gravity vector in sensor axes, fused from gyro and accel.
 *
 * The thesis's 2-state Kalman (angle, gyro bias) per axis, applied to the two tangent axes of
 * the gravity vector instead of to Euler angles: no singularity anywhere on the sphere. With
 * constant Q, R and dt the gains do not depend on the data: the steady-state gains are solved
 * once (ins_att_gains).
 * The gyro propagates g every sample. The accelerometer corrects it in blocks of N samples:
 * the block's mean accel is one measurement (variance R / N, at dt N), applied only once the
 * block and the block after it were still throughout. So samples at the start of a move,
 * before the stillness detector notices, never pull the tilt, and the per-sample cost is two
 * sums instead of a correction. N = 2^block_shift, at most 2^INS_ATT_BLOCK_SHIFT; the caller
 * bounds the block in time (ins.c: 128 samples at 1 kHz and 500 Hz, 16 at 100 Hz).
 * Units: g in Q30 (unit vector); rate in 2^-rate_k rad per sample (int16; rate_k <= 22 is
 * chosen for the range and rate so that full scale fits); acc 1 g = 2^20. */
#ifndef INS_ATT_H
#define INS_ATT_H

#include <stdint.h>

#define INS_ACC_ONE_SHIFT 20   /* internal accel unit: 1 g = 2^20 */
#define INS_ATT_BLOCK_SHIFT 7  /* at most 128: at 500 Hz and up < 1 % of samples carry a
                                * correction (at 100 Hz 1 in 16: ten times the time for one) */

typedef struct {
    int32_t g[3];      /* estimated unit gravity (specific force at rest), Q30 */
    int32_t bias[3];   /* gyro bias, rate units << 16 */
    int32_t sum_m[3];  /* this block: sums of accel (Q12 g) and rate */
    int32_t sum_w[3];
    int32_t prev_m[3]; /* the previous, still block: applied if this one is still too */
    int32_t prev_w[3];
    int32_t turn[3];   /* this sample's prediction step (g += turn), Q30: the output's lead */
    int16_t k0;        /* angle gain per block, Q15 */
    int16_t k1;        /* bias gain per block, see ins_att.c */
    uint8_t k1_shift;  /* k1 applies with >> k1_shift (0, 8 or 16) */
    uint8_t pshift;    /* 24 - rate_k: the prediction's shift after a byte shift */
    uint8_t count;     /* samples in this block */
    uint8_t blk_still; /* every sample of this block was still */
    uint8_t prev_ok;   /* prev_* hold a still block */
    uint8_t blocks;    /* blocks completed (saturates at 255): the first one's mean sets g */
    uint8_t block_n;   /* samples per block, a power of two */
} ins_att_t;

/* Steady-state gains of the per-axis Kalman of the thesis (TKJ form, Q scaled by dt):
 * k0 for the angle, k1 for the bias (rad/s per rad of innovation). */
void ins_att_gains(float q_angle, float q_bias, float r, float dt, float *k0, float *k1);

/* Gains for rate_hz and blocks of 2^block_shift samples (2..7); gravity straight up until
 * ins_att_align(). */
void ins_att_init(ins_att_t *a, float q_angle, float q_bias, float r, uint16_t rate_hz,
                  uint8_t rate_k, uint8_t block_shift);
/* Gravity to the direction of acc (1 g = 2^20); the bias is kept. */
void ins_att_align(ins_att_t *a, const int32_t acc[3]);
/* rate: calibrated gyro (bias not removed); w: the bias-free rate it used; still: this
 * sample may serve as a measurement of gravity. */
void ins_att_step(ins_att_t *a, const int16_t rate[3], const int32_t acc[3], uint8_t still,
                  int16_t w[3]);
/* A Q30 vector (not 0) to unit length, by Newton steps: a few from near 1, ~15 from 0.01.
 * Its direction does not change. */
void ins_att_unit(int32_t v[3]);
/* After the step of a sample that completes a block (count == block_n, which the caller
 * checks), before the next step: |g| renormalised, the correction from the still blocks (of
 * the tilt, the gyro bias and, along gravity, the accel offsets acc_off, 2^-20 g), the sums
 * restarted. */
void ins_att_block(ins_att_t *a, int32_t acc_off[3]);

#endif
