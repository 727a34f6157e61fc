/* ins_seed.c - the thesis (its sections 3.3-3.4) in float, as written for the Arduino:
 * registers-only calibration, 1-D Kalman per accel axis with its division (eq. 3.1-3.6) or
 * the other filters, TKJ 2-state Kalman on roll and pitch from eq. 3.12-3.13, gravity removed
 * with sin/cos of those angles (eq. 3.16-3.17, with the evident intent: the printed sign of
 * x and cos for y are garbled), trapezoid (eq. 3.9) with the slow-pass drift removal
 * (eq. 3.10-3.11) between the integrations. No stillness, no ZUPT. */
#include "ins_seed.h"
#ifndef INS_NO_SEED
#include <math.h>

#define G_MS2 9.80665f
#define PI_F 3.14159265f

void ins_seed_init(ins_t *s)
{
    ins_flt_t *f = &s->u.fl;
    for (uint8_t i = 0; i < 3; i++)
        f->kp[i] = 1.0f;    /* P = 1, x = 0 as the thesis initialises */
    f->dt = 1.0f / ins_cal_sample_rate(&s->cfg.cal, s->cfg.rate_hz);
}

void ins_seed_filter(ins_t *s, const ins_raw_t *raw)
{
    ins_flt_t *f = &s->u.fl;
    if (s->cfg.filter == INS_FILTER_KALMAN) {
        for (uint8_t i = 0; i < 3; i++) {
            float p = f->kp[i] + s->cfg.kalman_q;
            float k = p / (p + s->cfg.kalman_r);
            f->kx[i] += k * ((float)raw->acc[i] - f->kx[i]);
            f->kp[i] = (1.0f - k) * p;
            f->acc[i] = f->kx[i];
        }
    } else {
        ins_noise_step(&s->nf, raw->acc, s->acc_x);
        float inv = 1.0f / (float)s->nf.scale;
        for (uint8_t i = 0; i < 3; i++)
            f->acc[i] = (float)s->acc_x[i] * inv;
    }
}

/* TKJ Kalman (Lauszus), one axis */
static float tkj(ins_flt_t *f, uint8_t ax, const ins_config_t *cfg, float angle_m, float rate,
                 float dt)
{
    float (*p)[2] = f->p[ax];
    f->angle[ax] += dt * (rate - f->bias[ax]);
    p[0][0] += dt * (dt * p[1][1] - p[0][1] - p[1][0] + cfg->att_q_angle);
    p[0][1] -= dt * p[1][1];
    p[1][0] -= dt * p[1][1];
    p[1][1] += cfg->att_q_bias * dt;
    float sden = p[0][0] + cfg->att_r;
    float k0 = p[0][0] / sden, k1 = p[1][0] / sden;
    float y = angle_m - f->angle[ax];
    f->angle[ax] += k0 * y;
    f->bias[ax] += k1 * y;
    float p00 = p[0][0], p01 = p[0][1];
    p[0][0] -= k0 * p00;
    p[0][1] -= k0 * p01;
    p[1][0] -= k1 * p00;
    p[1][1] -= k1 * p01;
    return f->angle[ax];
}

void ins_seed_fuse(ins_t *s, const ins_raw_t *raw)
{
    ins_flt_t *f = &s->u.fl;
    float ax = f->acc[0], ay = f->acc[1], az = f->acc[2];
    float roll_m = atan2f(ay, sqrtf(ax * ax + az * az));     /* eq. 3.12 */
    float pitch_m = atan2f(-ax, sqrtf(ay * ay + az * az));   /* eq. 3.13 */
    float k = PI_F / 180.0f / ins_gyro_lsb_per_dps(s->cfg.gyro_fs_dps);  /* eq. 3.15 */
    tkj(f, 0, &s->cfg, roll_m, (float)raw->gyro[0] * k, f->dt);
    tkj(f, 1, &s->cfg, pitch_m, (float)raw->gyro[1] * k, f->dt);
}

/* eq. 3.10-3.11: u_n = (1 - a) u_{n-1} + a x_{n-1}, y_n = x_n - u_n */
static float slowpass(float *u, float *x_prev, float x, float alpha)
{
    *u = (1.0f - alpha) * *u + alpha * *x_prev;
    *x_prev = x;
    return x - *u;
}

static int16_t sat16f(float v)
{
    return (int16_t)(v > 32767.0f ? 32767 : v < -32768.0f ? -32768 : v < 0 ? v - 0.5f : v + 0.5f);
}

void ins_seed_integrate(ins_t *s)
{
    ins_flt_t *f = &s->u.fl;
    float lsb = (float)ins_acc_lsb_per_g(s->cfg.acc_fs_g);
    float sr = sinf(f->angle[0]), cr = cosf(f->angle[0]);
    float sp = sinf(f->angle[1]), cp = cosf(f->angle[1]);
    /* the gravity vector the seed's angles stand for (both are elevation angles) */
    float *grav = f->grav;
    grav[0] = -sp;
    grav[1] = sr;
    grav[2] = cr * cp;
    float dt2 = 0.5f * f->dt;
    uint8_t slow = s->cfg.drift == INS_DRIFT_SLOWPASS;
    float alpha = s->cfg.slowpass_alpha;
    for (uint8_t i = 0; i < 3; i++) {
        float a = (f->acc[i] / lsb - grav[i]) * G_MS2;
        if (slow)
            a = slowpass(&f->slow_a[i], &f->in_prev_a[i], a, alpha);
        f->vel[i] += dt2 * (f->free_prev[i] + a);          /* eq. 3.9 */
        f->free_prev[i] = a;
        float v = f->vel[i];
        if (slow)
            v = slowpass(&f->slow_v[i], &f->in_prev_v[i], v, alpha);
        f->pos[i] += dt2 * (f->vel_prev[i] + v);           /* eq. 3.9 */
        f->vel_prev[i] = v;
    }
}

void ins_seed_zero(ins_t *s)
{
    ins_flt_t *f = &s->u.fl;
    for (uint8_t i = 0; i < 3; i++) {
        f->vel[i] = f->vel_prev[i] = f->pos[i] = 0;
        f->slow_v[i] = f->in_prev_v[i] = 0;
    }
}

void ins_seed_output(ins_t *s, ins_output_t *out)
{
    const ins_flt_t *f = &s->u.fl;
    float lsb = (float)ins_acc_lsb_per_g(s->cfg.acc_fs_g);
    float one = (float)(1UL << INS_ACC_ONE_SHIFT);
    const float *g = f->grav;   /* as of the last ins_integrate() */
    for (uint8_t i = 0; i < 3; i++) {
        float um = f->pos[i] * 1.0e6f;
        out->pos[i] = s->pos[i] = (int32_t)(um > 2.0e9f ? 2.0e9f : um < -2.0e9f ? -2.0e9f : um);
        out->vel[i] = s->vel[i] = sat16f(f->vel_prev[i] * 1.0e4f);
        out->acc_f[i] = sat16f(f->acc[i]);
        out->acc[i] = (int32_t)(f->acc[i] / lsb * one);
        out->grav[i] = (int32_t)(g[i] * 1073741824.0f);
    }
}
#endif /* INS_NO_SEED */
