/* ins_att.h - attitude as the gravity vector in sensor axes, fused from gyro and accel.
 *
 * The thesis's 2-state Kalman (angle, gyro bias) per axis, applied to the two tangent axes of
 * the gravity vector instead of to Euler angles: no singularity anywhere on the sphere. With
 * constant Q, R and dt the gains do not depend on the data, so the steady-state gains are
 * solved once (ins_att_gains) and the per-sample step is a few integer products.
 * Units: g in Q30 (unit vector); rate in 2^-rate_k rad per sample; acc with 1 g = 2^20. */
#ifndef INS_ATT_H
#define INS_ATT_H

#include <stdint.h>

#define INS_ACC_ONE_SHIFT 20   /* internal accel unit: 1 g = 2^20 */

typedef struct {
    int32_t g[3];      /* estimated unit gravity (specific force at rest), Q30 */
    int32_t bias[3];   /* gyro bias, rate units << 16 */
    int16_t k0;        /* angle gain, Q16 */
    int16_t k1;        /* bias gain, see ins_att.c */
    uint8_t rate_k;    /* rate unit exponent */
} ins_att_t;

/* Steady-state gains of the per-axis Kalman of the thesis (TKJ form, Q scaled by dt):
 * k0 for the angle, k1 for the bias (rad/s per rad of innovation). */
void ins_att_gains(float q_angle, float q_bias, float r, float dt, float *k0, float *k1);

/* Gains for rate_hz; gravity straight up until ins_att_align(). */
void ins_att_init(ins_att_t *a, float q_angle, float q_bias, float r, uint16_t rate_hz,
                  uint8_t rate_k);
/* Gravity to the direction of acc (1 g = 2^20); the bias is kept. */
void ins_att_align(ins_att_t *a, const int32_t acc[3]);
/* rate: calibrated gyro (bias not removed) in rate units; returns the bias-free rate in
 * rate_out. correct: pull toward the accelerometer (only when the unit is still). */
void ins_att_step(ins_att_t *a, const int32_t rate[3], const int32_t acc[3], uint8_t correct,
                  int32_t rate_out[3]);

#endif
