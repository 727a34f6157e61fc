/* ins_cal.h - sensor calibration: offset registers, sub-LSB software residual, scale matrices.
 *
 * Offsets live in the MPU6050 offset registers (they add to the output): accel registers are in
 * +-16 g units (1 reg LSB = 8 counts at +-2 g, bit 0 reserved so steps of 2), gyro registers in
 * +-1000 deg/s units (1 reg LSB = 4 counts at +-250 deg/s). What the registers cannot resolve is
 * kept as a software residual, and scale/cross-axis errors as 3x3 correction matrices.
 * Portable C, no hidden state: every function works on the struct it is given. */
#ifndef INS_CAL_H
#define INS_CAL_H

#include <stdint.h>

/* Raw counts as read from 0x3B..0x48 (already including the offset registers). */
typedef struct {
    int16_t acc[3];
    int16_t gyro[3];
    int16_t temp;
} ins_raw_t;

/* What calibration produces and the firmware keeps in EEPROM; ins_init() takes it in the config.
 * Corrected value = M * (raw + residual), residual in counts at acc_fs_g / gyro_fs_dps. */
typedef struct {
    int16_t acc_offset[3];   /* accel offset register values (XA/YA/ZA_OFFS, bit 0 preserved) */
    int16_t gyro_offset[3];  /* gyro offset register values (XG/YG/ZG_OFFS_USR) */
    float acc_residual[3];   /* counts added after the registers */
    float gyro_residual[3];
    float acc_matrix[9];     /* row-major 3x3 scale/cross-axis correction, identity by default */
    float gyro_matrix[9];
    uint8_t acc_fs_g;        /* range the residuals were measured at: 2, 4, 8, 16 */
    uint16_t gyro_fs_dps;    /* 250, 500, 1000, 2000 */
    float clock_ppm;         /* the chip's sample clock against the fixture's time base: it
                              * samples at nominal * (1 + clock_ppm 1e-6); 0 by default */
} ins_cal_result_t;

void ins_cal_result_default(ins_cal_result_t *r);

/* Samples per second of true time at a nominal rate_hz: what every per-second constant of
 * the core is computed from. The chip's clock is off by up to +-1 % and the firmware has no
 * reference to measure it against: the host measures it on the fixture (rig/scale.py). */
float ins_cal_sample_rate(const ins_cal_result_t *r, uint16_t rate_hz);

/* Sensitivities: counts per g for 2/4/8/16 g, counts per deg/s for 250..2000 deg/s. */
/* The nearest integer, halves away from zero (the one copy for the core's set-up and the
 * calibration). */
int32_t ins_round(float v);
uint16_t ins_acc_lsb_per_g(uint8_t fs_g);
float ins_gyro_lsb_per_dps(uint16_t fs_dps);

/* Procedures. Values match RIG_CAL_STATUS.mode. */
typedef enum {
    INS_CAL_MODE_DEFAULT = 0, /* <= 2 iterations, <= 3 s still data, registers + residual */
    INS_CAL_MODE_SEED = 1     /* the thesis: discard 100, average 1000, deadzones 8 / 1 LSB */
} ins_cal_mode_t;

/* States. Values match RIG_CAL_STATE in firmware/rig.xml. */
typedef enum {
    INS_CAL_IDLE = 0,
    INS_CAL_RUNNING = 1,
    INS_CAL_CONVERGED = 2,
    INS_CAL_FAILED_MOVED = 3,
    INS_CAL_FAILED_NO_CONVERGENCE = 4
} ins_cal_state_t;

/* What ins_cal_feed() asks the caller to do next. */
typedef enum {
    INS_CAL_EV_RUNNING = 0,        /* keep feeding samples */
    INS_CAL_EV_ITERATION_DONE = 1, /* write status.*_offset to the chip, keep feeding */
    INS_CAL_EV_CONVERGED = 2,      /* done: registers already hold result.*_offset; use result */
    INS_CAL_EV_FAILED_MOVED = 3,   /* unit moved: restore the previous registers */
    INS_CAL_EV_FAILED_NO_CONVERGENCE = 4
} ins_cal_event_t;

/* Status after every iteration, field for field the RIG_CAL_STATUS message. */
typedef struct {
    uint8_t state;           /* ins_cal_state_t */
    uint8_t mode;            /* ins_cal_mode_t */
    uint8_t iteration;       /* from 1 */
    uint16_t samples;        /* still samples used so far */
    float acc_mean[3];       /* counts, z relative to 1 g */
    float gyro_mean[3];
    int16_t acc_offset[3];   /* register values to be written / in use */
    int16_t gyro_offset[3];
    float acc_residual[3];
    float gyro_residual[3];
    uint8_t ready;           /* bits 0-2 accel x,y,z inside deadzone, bits 3-5 gyro */
} ins_cal_status_t;

typedef struct {
    ins_cal_status_t status;
    ins_cal_result_t result;
    /* accumulation of the current iteration */
    int32_t acc_sum[3];      /* accel z relative to 1 g */
    int32_t gyro_sum[3];
    int16_t ref_acc[3];      /* motion reference: mean of the first samples */
    int16_t ref_gyro[3];
    float mean1_a[3];        /* default mode: iteration 1's means and the register change */
    float mean1_g[3];
    float shift_a[3];        /* counts */
    float shift_g[3];
    uint16_t n1;
    uint16_t discard;        /* samples still to skip (settling, after a register write) */
    uint16_t count;
    uint16_t n_avg;          /* samples averaged in this iteration */
    uint8_t max_iter;
    int16_t move_acc;        /* |sample - reference| beyond this (counts) means moved */
    int16_t move_gyro;
} ins_cal_t;

/* Start a calibration. Unit level, z up. acc_offset/gyro_offset: the registers' current values. */
void ins_cal_start(ins_cal_t *c, ins_cal_mode_t mode, const int16_t acc_offset[3],
                   const int16_t gyro_offset[3], uint8_t acc_fs_g, uint16_t gyro_fs_dps);
ins_cal_event_t ins_cal_feed(ins_cal_t *c, const ins_raw_t *raw);

/* Scale and offset from static orientations with known gravity direction (the tilt fixture).
 * Model: mean = A * g_true + b (counts); the correction matrix is inv(A) scaled to counts/g. */
typedef struct {
    float n[4][4];      /* normal equations sum(u u^T), u = (g_true, 1) */
    float y[3][4];      /* sum(mean_axis * u) */
    uint8_t count;
} ins_cal_six_t;

void ins_cal_six_init(ins_cal_six_t *s);
/* mean: counts (after registers and residual) of one static orientation; g_true: unit vector of
 * the true specific force in sensor axes. */
void ins_cal_six_add(ins_cal_six_t *s, const float mean[3], const float g_true[3]);
/* Solve: writes the correction matrix and the extra residual (counts) into r. 0 on success,
 * -1 when the orientations do not span 3-D. */
int ins_cal_six_solve(const ins_cal_six_t *s, ins_cal_result_t *r);

/* Gyro scale and cross-axis from a known rotation about one sensor axis (the tilt table's 90).
 * Integrate the bias-corrected gyro over the turn, then solve for that column of the gain. */
typedef struct {
    float sum[3];       /* integrated counts */
    float gain[9];      /* estimated sensor gain G (measured = G * true), columns filled per turn */
} ins_cal_turn_t;

void ins_cal_turn_init(ins_cal_turn_t *t);
void ins_cal_turn_begin(ins_cal_turn_t *t);
void ins_cal_turn_feed(ins_cal_turn_t *t, const ins_raw_t *raw, const ins_cal_result_t *r);
/* axis 0..2, angle in rad of the true rotation; samples at nominal rate_hz, of the clock in
 * r->clock_ppm (set it first: the matrix is then the gyro's own scale, as the core applies it
 * with the same clock). Updates column `axis` of the gain and writes inv(gain) into
 * r->gyro_matrix. 0 on success, -1 if singular. */
int ins_cal_turn_end(ins_cal_turn_t *t, uint8_t axis, float angle_rad, uint16_t rate_hz,
                     ins_cal_result_t *r);

#endif
