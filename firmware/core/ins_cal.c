/* ins_cal.c - see ins_cal.h. Calibration runs before the estimation (no per-sample budget
 * beyond keeping up at 1 kHz), so float is used where it keeps the code short. */
#include "ins_cal.h"

#define SEED_DISCARD 100
#define SEED_AVERAGE 1000
#define SEED_MAX_ITER 30      /* the thesis loops until done; a stuck unit must end */
#define SEED_ACC_DEADZONE 8
#define SEED_GYRO_DEADZONE 1
/* default mode, at 1 kHz: 20 + 1000 + 10 + 1900 samples = 2.93 s of still data */
#define DEF_DISCARD_1 20      /* DLPF settling after start */
#define DEF_AVERAGE_1 1000    /* coarse mean: sets the registers to within a step or so */
#define DEF_DISCARD_2 10      /* after the register write */
#define DEF_AVERAGE_2 1900
#define DEF_READY_STEPS 2     /* "inside the deadzone": within 2 register steps (noise of
                               * iteration 1's mean can leave one step; the residual covers
                               * any amount) */
#define DEF_MAX_STEPS 4       /* iteration 2 further off than this: registers misbehave */
#define REF_N 64              /* samples that set the motion reference */
#define MOVE_ACC_MG 60        /* beyond noise peaks (8 mg rms at DLPF 260 Hz) */
#define MOVE_GYRO_DPS 3

uint16_t ins_acc_lsb_per_g(uint8_t fs_g)
{
    return fs_g >= 16 ? 2048 : fs_g >= 8 ? 4096 : fs_g >= 4 ? 8192 : 16384;
}

float ins_gyro_lsb_per_dps(uint16_t fs_dps)
{
    return fs_dps >= 2000 ? 16.4f : fs_dps >= 1000 ? 32.8f : fs_dps >= 500 ? 65.5f : 131.0f;
}

static void zero(void *p, uint16_t n)
{
    uint8_t *b = (uint8_t *)p;
    while (n--)
        *b++ = 0;
}

static void identity(float *m)
{
    for (uint8_t i = 0; i < 9; i++)
        m[i] = (i % 4 == 0) ? 1.0f : 0.0f;
}

void ins_cal_result_default(ins_cal_result_t *r)
{
    zero(r, sizeof(*r));
    identity(r->acc_matrix);
    identity(r->gyro_matrix);
    r->acc_fs_g = 2;
    r->gyro_fs_dps = 250;
}

float ins_cal_sample_rate(const ins_cal_result_t *r, uint16_t rate_hz)
{
    float rate = (float)rate_hz;
    return rate + rate * (r->clock_ppm * 1e-6f);
}

/* counts per accel / gyro offset register LSB at the calibration's ranges */
static float acc_cpl(const ins_cal_t *c)
{
    return (float)ins_acc_lsb_per_g(c->result.acc_fs_g) / 2048.0f;
}

static float gyro_cpl(const ins_cal_t *c)
{
    return ins_gyro_lsb_per_dps(c->result.gyro_fs_dps) / 32.8f;
}

int32_t ins_round(float v)
{
    return (int32_t)(v < 0 ? v - 0.5f : v + 0.5f);
}

void ins_cal_start(ins_cal_t *c, ins_cal_mode_t mode, const int16_t acc_offset[3],
                   const int16_t gyro_offset[3], uint8_t acc_fs_g, uint16_t gyro_fs_dps)
{
    zero(c, sizeof(*c));
    ins_cal_result_default(&c->result);
    c->result.acc_fs_g = acc_fs_g;
    c->result.gyro_fs_dps = gyro_fs_dps;
    for (uint8_t i = 0; i < 3; i++) {
        c->status.acc_offset[i] = acc_offset[i];
        c->status.gyro_offset[i] = gyro_offset[i];
    }
    c->status.state = INS_CAL_RUNNING;
    c->status.mode = (uint8_t)mode;
    c->status.iteration = 1;
    if (mode == INS_CAL_MODE_SEED) {
        c->discard = SEED_DISCARD;
        c->n_avg = SEED_AVERAGE;
        c->max_iter = SEED_MAX_ITER;
    } else {
        c->discard = DEF_DISCARD_1;
        c->n_avg = DEF_AVERAGE_1;
        c->max_iter = 2;
    }
    uint16_t lsb_g = ins_acc_lsb_per_g(acc_fs_g);
    c->move_acc = (int16_t)((int32_t)lsb_g * MOVE_ACC_MG / 1000);
    c->move_gyro = (int16_t)ins_round(ins_gyro_lsb_per_dps(gyro_fs_dps) * MOVE_GYRO_DPS);
}

static ins_cal_event_t finish(ins_cal_t *c, ins_cal_state_t st)
{
    c->status.state = (uint8_t)st;
    if (st == INS_CAL_CONVERGED) {
        for (uint8_t i = 0; i < 3; i++) {
            c->result.acc_offset[i] = c->status.acc_offset[i];
            c->result.gyro_offset[i] = c->status.gyro_offset[i];
            c->result.acc_residual[i] = c->status.acc_residual[i];
            c->result.gyro_residual[i] = c->status.gyro_residual[i];
        }
    }
    return (ins_cal_event_t)st;
}

static int16_t with_reserved_bit(int16_t value, int16_t original)
{
    return (int16_t)((value & ~1) | (original & 1));
}

/* The thesis's step (its ref. [3]): first offsets -mean/8, (1 g - mean)/8, -mean/4; then
 * -mean/deadzone (8) for accel and -mean/(deadzone + 1) for gyro until all are inside.
 * Integer means and divisions as in the sketch; /8 and /4 generalise to counts per LSB. */
static ins_cal_event_t seed_iteration(ins_cal_t *c, const int32_t mean_a[3],
                                      const int32_t mean_g[3])
{
    ins_cal_status_t *st = &c->status;
    int16_t acpl = (int16_t)acc_cpl(c);
    int16_t gcpl = (int16_t)ins_round(gyro_cpl(c));
    st->ready = 0;
    for (uint8_t i = 0; i < 3; i++) {
        int32_t ma = mean_a[i], mg = mean_g[i];
        if (st->iteration == 1) {
            st->acc_offset[i] = with_reserved_bit((int16_t)(st->acc_offset[i] - ma / acpl),
                                                  st->acc_offset[i]);
            st->gyro_offset[i] = (int16_t)(st->gyro_offset[i] - mg / gcpl);
            continue;
        }
        if ((ma < 0 ? -ma : ma) <= SEED_ACC_DEADZONE)
            st->ready |= (uint8_t)(1u << i);
        else
            st->acc_offset[i] = with_reserved_bit(
                (int16_t)(st->acc_offset[i] - ma / (SEED_ACC_DEADZONE * acpl / 8)),
                st->acc_offset[i]);
        if ((mg < 0 ? -mg : mg) <= SEED_GYRO_DEADZONE)
            st->ready |= (uint8_t)(8u << i);
        else
            st->gyro_offset[i] = (int16_t)(st->gyro_offset[i] -
                                           mg / (SEED_GYRO_DEADZONE + 1));
    }
    if (st->ready == 0x3F)
        return finish(c, INS_CAL_CONVERGED);
    if (st->iteration >= c->max_iter)
        return finish(c, INS_CAL_FAILED_NO_CONVERGENCE);
    return INS_CAL_EV_ITERATION_DONE;
}

/* Default: iteration 1 sets the registers to the nearest step; iteration 2 measures what is
 * left. The residual uses both iterations' data: iteration 1's samples shifted by the known
 * register change (exact for accel: 8 counts per LSB at 2 g; 3.994 for gyro at 250 deg/s). */
static ins_cal_event_t default_iteration(ins_cal_t *c, const float mean_a[3],
                                         const float mean_g[3])
{
    ins_cal_status_t *st = &c->status;
    float acpl = acc_cpl(c), gcpl = gyro_cpl(c);
    if (st->iteration == 1) {
        for (uint8_t i = 0; i < 3; i++) {
            int16_t na = with_reserved_bit(
                (int16_t)(st->acc_offset[i] + 2 * (int16_t)ins_round(-mean_a[i] / (2.0f * acpl))),
                st->acc_offset[i]);
            int16_t ng = (int16_t)(st->gyro_offset[i] + (int16_t)ins_round(-mean_g[i] / gcpl));
            c->shift_a[i] = (float)((na & ~1) - (st->acc_offset[i] & ~1)) * acpl;
            c->shift_g[i] = (float)(ng - st->gyro_offset[i]) * gcpl;
            c->mean1_a[i] = mean_a[i];
            c->mean1_g[i] = mean_g[i];
            st->acc_offset[i] = na;
            st->gyro_offset[i] = ng;
        }
        c->n1 = c->count;
        return INS_CAL_EV_ITERATION_DONE;
    }
    float w1 = (float)c->n1 / (float)(c->n1 + c->count);
    st->ready = 0;
    uint8_t bad = 0;
    for (uint8_t i = 0; i < 3; i++) {
        float ma = w1 * (c->mean1_a[i] + c->shift_a[i]) + (1.0f - w1) * mean_a[i];
        float mg = w1 * (c->mean1_g[i] + c->shift_g[i]) + (1.0f - w1) * mean_g[i];
        st->acc_residual[i] = -ma;
        st->gyro_residual[i] = -mg;
        float da = mean_a[i] < 0 ? -mean_a[i] : mean_a[i];
        float dg = mean_g[i] < 0 ? -mean_g[i] : mean_g[i];
        if (da <= DEF_READY_STEPS * 2.0f * acpl)
            st->ready |= (uint8_t)(1u << i);
        if (dg <= DEF_READY_STEPS * gcpl)
            st->ready |= (uint8_t)(8u << i);
        if (da > DEF_MAX_STEPS * 2.0f * acpl || dg > DEF_MAX_STEPS * gcpl)
            bad = 1;
    }
    return finish(c, bad ? INS_CAL_FAILED_NO_CONVERGENCE : INS_CAL_CONVERGED);
}

ins_cal_event_t ins_cal_feed(ins_cal_t *c, const ins_raw_t *raw)
{
    ins_cal_status_t *st = &c->status;
    if (st->state != INS_CAL_RUNNING)
        return (ins_cal_event_t)st->state;
    if (c->discard) {
        c->discard--;
        return INS_CAL_EV_RUNNING;
    }
    int16_t one_g = (int16_t)ins_acc_lsb_per_g(c->result.acc_fs_g);
    for (uint8_t i = 0; i < 3; i++) {
        if (c->count >= REF_N) {
            int16_t da = (int16_t)(raw->acc[i] - c->ref_acc[i]);
            int16_t dg = (int16_t)(raw->gyro[i] - c->ref_gyro[i]);
            if (da > c->move_acc || da < -c->move_acc || dg > c->move_gyro || dg < -c->move_gyro)
                return finish(c, INS_CAL_FAILED_MOVED);
        }
        /* z relative to 1 g (unit level, z up): sums stay small */
        c->acc_sum[i] += raw->acc[i] - (i == 2 ? one_g : 0);
        c->gyro_sum[i] += raw->gyro[i];
    }
    c->count++;
    st->samples++;
    if (c->count == REF_N) {
        for (uint8_t i = 0; i < 3; i++) {
            c->ref_acc[i] = (int16_t)(c->acc_sum[i] / REF_N + (i == 2 ? one_g : 0));
            c->ref_gyro[i] = (int16_t)(c->gyro_sum[i] / REF_N);
        }
    }
    if (c->count < c->n_avg)
        return INS_CAL_EV_RUNNING;

    ins_cal_event_t ev;
    if (st->mode == INS_CAL_MODE_SEED) {
        int32_t ma[3], mg[3];
        for (uint8_t i = 0; i < 3; i++) {
            ma[i] = c->acc_sum[i] / c->count;
            mg[i] = c->gyro_sum[i] / c->count;
            st->acc_mean[i] = (float)ma[i];
            st->gyro_mean[i] = (float)mg[i];
        }
        ev = seed_iteration(c, ma, mg);
        c->discard = SEED_DISCARD;
    } else {
        float ma[3], mg[3];
        for (uint8_t i = 0; i < 3; i++) {
            ma[i] = (float)c->acc_sum[i] / (float)c->count;
            mg[i] = (float)c->gyro_sum[i] / (float)c->count;
            st->acc_mean[i] = ma[i];
            st->gyro_mean[i] = mg[i];
        }
        ev = default_iteration(c, ma, mg);
        c->discard = DEF_DISCARD_2;
        c->n_avg = DEF_AVERAGE_2;
    }
    if (ev == INS_CAL_EV_ITERATION_DONE) {
        st->iteration++;
        c->count = 0;
        for (uint8_t i = 0; i < 3; i++)
            c->acc_sum[i] = c->gyro_sum[i] = 0;
    }
    return ev;
}

/* --- 3x3 and 4x4 linear algebra for the scale calibrations --- */

static int inv3(const float *a, float *out)
{
    float c0 = a[4] * a[8] - a[5] * a[7];
    float c1 = a[5] * a[6] - a[3] * a[8];
    float c2 = a[3] * a[7] - a[4] * a[6];
    float det = a[0] * c0 + a[1] * c1 + a[2] * c2;
    if (det < 1e-6f && det > -1e-6f)
        return -1;
    float id = 1.0f / det;
    out[0] = c0 * id;
    out[1] = (a[2] * a[7] - a[1] * a[8]) * id;
    out[2] = (a[1] * a[5] - a[2] * a[4]) * id;
    out[3] = c1 * id;
    out[4] = (a[0] * a[8] - a[2] * a[6]) * id;
    out[5] = (a[2] * a[3] - a[0] * a[5]) * id;
    out[6] = c2 * id;
    out[7] = (a[1] * a[6] - a[0] * a[7]) * id;
    out[8] = (a[0] * a[4] - a[1] * a[3]) * id;
    return 0;
}

/* Solve n x = y (4x4) by Gaussian elimination with partial pivoting. */
static int solve4(const float n[4][4], const float y[4], float x[4])
{
    float m[4][5];
    for (uint8_t i = 0; i < 4; i++) {
        for (uint8_t j = 0; j < 4; j++)
            m[i][j] = n[i][j];
        m[i][4] = y[i];
    }
    for (uint8_t k = 0; k < 4; k++) {
        uint8_t piv = k;
        for (uint8_t i = k + 1; i < 4; i++)
            if ((m[i][k] < 0 ? -m[i][k] : m[i][k]) > (m[piv][k] < 0 ? -m[piv][k] : m[piv][k]))
                piv = i;
        if (m[piv][k] < 1e-6f && m[piv][k] > -1e-6f)
            return -1;
        for (uint8_t j = 0; j < 5; j++) {
            float t = m[k][j];
            m[k][j] = m[piv][j];
            m[piv][j] = t;
        }
        for (uint8_t i = 0; i < 4; i++) {
            if (i == k)
                continue;
            float f = m[i][k] / m[k][k];
            for (uint8_t j = k; j < 5; j++)
                m[i][j] -= f * m[k][j];
        }
    }
    for (uint8_t i = 0; i < 4; i++)
        x[i] = m[i][4] / m[i][i];
    return 0;
}

void ins_cal_six_init(ins_cal_six_t *s)
{
    zero(s, sizeof(*s));
}

void ins_cal_six_add(ins_cal_six_t *s, const float mean[3], const float g_true[3])
{
    float u[4] = {g_true[0], g_true[1], g_true[2], 1.0f};
    for (uint8_t i = 0; i < 4; i++) {
        for (uint8_t j = 0; j < 4; j++)
            s->n[i][j] += u[i] * u[j];
        for (uint8_t a = 0; a < 3; a++)
            s->y[a][i] += mean[a] * u[i];
    }
    s->count++;
}

int ins_cal_six_solve(const ins_cal_six_t *s, ins_cal_result_t *r)
{
    /* per axis: mean_a = A[a] . g + b[a]; then corrected = lsb * inv(A) (x - b) */
    float a[9], b[3], x[4], inv[9];
    if (s->count < 4)
        return -1;
    for (uint8_t ax = 0; ax < 3; ax++) {
        if (solve4(s->n, s->y[ax], x))
            return -1;
        for (uint8_t j = 0; j < 3; j++)
            a[ax * 3 + j] = x[j];
        b[ax] = x[3];
    }
    float lsb = (float)ins_acc_lsb_per_g(r->acc_fs_g);
    for (uint8_t i = 0; i < 9; i++)
        a[i] /= lsb;
    if (inv3(a, inv))
        return -1;
    for (uint8_t i = 0; i < 9; i++)
        r->acc_matrix[i] = inv[i];
    for (uint8_t i = 0; i < 3; i++)
        r->acc_residual[i] -= b[i];
    return 0;
}

void ins_cal_turn_init(ins_cal_turn_t *t)
{
    zero(t, sizeof(*t));
    identity(t->gain);
}

void ins_cal_turn_begin(ins_cal_turn_t *t)
{
    t->sum[0] = t->sum[1] = t->sum[2] = 0;
}

void ins_cal_turn_feed(ins_cal_turn_t *t, const ins_raw_t *raw, const ins_cal_result_t *r)
{
    for (uint8_t i = 0; i < 3; i++)
        t->sum[i] += (float)raw->gyro[i] + r->gyro_residual[i];
}

int ins_cal_turn_end(ins_cal_turn_t *t, uint8_t axis, float angle_rad, uint16_t rate_hz,
                     ins_cal_result_t *r)
{
    if (axis > 2 || angle_rad == 0.0f || rate_hz == 0)
        return -1;
    /* integrated counts -> rad at the nominal sensitivity; column = measured / true */
    float k = 3.14159265f / 180.0f / ins_gyro_lsb_per_dps(r->gyro_fs_dps) /
              ins_cal_sample_rate(r, rate_hz);
    for (uint8_t i = 0; i < 3; i++)
        t->gain[i * 3 + axis] = t->sum[i] * k / angle_rad;
    return inv3(t->gain, r->gyro_matrix);
}
