/* ins_att.h - attitude as the gravity vector in sensor axes, fused from gyro and accel.
 *
 * The thesis's 2-state Kalman (angle, gyro bias) per axis, applied to the two tangent axes of
 * the gravity vector instead of to Euler angles: no singularity anywhere on the sphere. With
 * constant Q, R and dt the gains do not depend on the data, so the steady-state gains are
 * solved once (ins_att_gains) and the per-sample step is a few integer products.
 * Units: g in Q30 (unit vector); rate in 2^-rate_k rad per sample (int16; rate_k <= 22 is
 * chosen for the range and rate so that full scale fits); acc 1 g = 2^20. */
#ifndef INS_ATT_H
#define INS_ATT_H

#include <stdint.h>

#define INS_ACC_ONE_SHIFT 20   /* internal accel unit: 1 g = 2^20 */

typedef struct {
    int32_t g[3];      /* estimated unit gravity (specific force at rest), Q30 */
    int32_t bias[3];   /* gyro bias, rate units << 16 */
    int16_t k0;        /* angle gain, Q16 */
    int16_t k1;        /* bias gain, see ins_att.c */
    uint8_t k1_shift16;/* k1 applies with >> 16 (else >> 8) */
    uint8_t pshift;    /* 24 - rate_k: the prediction's shift after a byte shift */
} ins_att_t;

/* Steady-state gains of the per-axis Kalman of the thesis (TKJ form, Q scaled by dt):
 * k0 for the angle, k1 for the bias (rad/s per rad of innovation). */
void ins_att_gains(float q_angle, float q_bias, float r, float dt, float *k0, float *k1);

/* Gains for rate_hz; gravity straight up until ins_att_align(). */
void ins_att_init(ins_att_t *a, float q_angle, float q_bias, float r, uint16_t rate_hz,
                  uint8_t rate_k);
/* Gravity to the direction of acc (1 g = 2^20); the bias is kept. */
void ins_att_align(ins_att_t *a, const int32_t acc[3]);
/* rate: calibrated gyro (bias not removed); w: the bias-free rate it used. mode 0: predict
 * only; 1: predict and pull toward the accelerometer (only while the unit is still; its gains
 * are for every other sample); 2: predict and renormalise |g|. */
void ins_att_step(ins_att_t *a, const int16_t rate[3], const int32_t acc[3], uint8_t mode,
                  int16_t w[3]);

#endif
