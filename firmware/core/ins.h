/* ins.h - the portable estimation core: noise filter, attitude, gravity removal, integration.
 *
 * One sample flows through three stages, kept separate so the firmware can stamp Timer1
 * between them:  ins_filter() -> ins_fuse() -> ins_integrate(), and the estimate is ready;
 * then ins_update(), the work of the sample that ends an attitude block (its measurement
 * update and the re-anchoring while still), which changes the state for the next sample
 * only: the firmware runs it after the sample is done. ins_output() converts the estimate to
 * the RIG_SAMPLE units on demand (telemetry).
 * Two pipelines, selectable at run time in the config:
 *  - INS_PIPELINE_DEFAULT: fixed point, calibrated (int16 matrix + residual), gravity-vector
 *    attitude (the 2-state Kalman per tangent axis, steady-state gains; the accelerometer
 *    corrects only with blocks of samples that were still), stillness detection, zero-velocity
 *    update and linear removal of the velocity drift over the move. ATmega328P, the firmware's
 *    build: ~2,930 cycles per sample at p99 (filter ~1,110, fuse ~850, integrate ~960:
 *    bench.core_avr); ins_update() ~3,300 on the sample that ends an attitude block while
 *    still (every 128th at 1 kHz), else ~20; ins_output() ~1,500.
 *  - INS_PIPELINE_SEED: the thesis in float: its filters, TKJ Kalman on roll and pitch from
 *    its eq. 3.12-3.13 (both elevation angles), g*sin/cos gravity removal, trapezoid with its
 *    slow-pass drift removal, no ZUPT. ~41,000 cycles per sample: under 390 Hz on the Uno.
 * Frames: sensor axes as the MPU6050 prints them, for acceleration, rate, gravity and
 * velocity. Position (default pipeline) is in the level frame of docs/profiles.md, "Frames":
 * z up, x the sensor's x projected on the horizontal. A move is integrated in sensor axes and
 * turned into that frame at its zero-velocity update (ins.c, level_move: exact while the
 * attitude does not change during the move, as on the rail); until then the position is the
 * held one plus the move so far in sensor axes. The seed pipeline's is in sensor axes.
 * Attitude convention of the default pipeline: unit gravity (specific force at rest) in
 * sensor axes
 *   g = (-sin(pitch) cos(roll), sin(roll), cos(pitch) cos(roll)),
 *   pitch = atan2(-gx, gz) in (-pi, pi], roll = atan2(gy, hypot(gx, gz)) in [-pi/2, pi/2].
 * Pitch is defined through +-90 deg and beyond; roll through +-90 deg (pitch is then
 * undefined, but the gravity vector is not): compare tilts as angles between gravity vectors
 * (ins_output_t.grav gives the vector). The seed's angles match this for tilts about one axis.
 * No globals, no statics holding state: everything is in ins_t. */
#ifndef INS_H
#define INS_H

#include <stdbool.h>
#include <stdint.h>
#include "ins_cal.h"
#include "ins_noise.h"
#include "ins_att.h"

typedef enum { INS_PIPELINE_DEFAULT = 0, INS_PIPELINE_SEED = 1 } ins_pipeline_t;

typedef enum {
    INS_FILTER_NONE = 0,
    INS_FILTER_KALMAN = 1, /* the thesis's 1-D Kalman per accel axis */
    INS_FILTER_NOISE = 2,  /* the thesis's threshold noise filter */
    INS_FILTER_SMA = 3     /* simple moving average of sma_n samples */
} ins_filter_kind_t;

typedef enum {
    INS_DRIFT_NONE = 0,
    INS_DRIFT_SLOWPASS = 1, /* thesis eq. 3.10-3.11 between the integration steps (seed) */
    INS_DRIFT_ZUPT = 2      /* stillness -> zero velocity, linear velocity-drift removal
                             * (default pipeline) */
} ins_drift_t;

typedef struct {
    uint8_t pipeline;        /* ins_pipeline_t */
    uint8_t filter;          /* ins_filter_kind_t */
    uint8_t sma_n;           /* 1..INS_SMA_MAX, default 3 */
    uint8_t drift;           /* ins_drift_t (default pipeline: ZUPT; seed: SLOWPASS) */
    uint8_t acc_fs_g;        /* 2, 4, 8, 16 */
    uint16_t gyro_fs_dps;    /* 250, 500, 1000, 2000 */
    uint16_t rate_hz;        /* sample rate */
    float kalman_q;          /* 1-D Kalman, LSB^2 at +-8 g (thesis: 13^2) */
    float kalman_r;          /* thesis: 13 */
    int16_t noise_big;       /* noise filter: jumps above pass through (LSB at +-8 g, 200) */
    int16_t noise_small;     /* jumps above are averaged, below low-passed (150) */
    float noise_npl;         /* low-pass factor for small jumps (0.01) */
    float att_q_angle;       /* attitude Kalman (thesis 0.001, 0.003, 0.03; the default
                              * pipeline uses 0.001, 1e-7, 0.3: see ins_config_default) */
    float att_q_bias;
    float att_r;
    float still_acc_mg;      /* stillness: low-passed free acceleration below, per axis */
    float still_gyro_dps;    /* and low-passed rate below, per axis */
    uint16_t still_ms;       /* for this long (ms; samples at the rate: ins_fix_t.still_n) */
    float slowpass_alpha;    /* thesis eq. 3.10 alpha */
    uint16_t lead_us;        /* the sensor's DLPF group delay: the attitude output is
                              * extrapolated by it, less the half sample the gyro
                              * integration already leads (3700: DLPF_CFG 3 as
                              * docs/interfaces.md models it; the datasheet gives 4.9 ms for
                              * the real chip) */
    ins_cal_result_t cal;    /* from calibration (EEPROM) */
} ins_config_t;

/* Defaults: default pipeline, SMA n=3, ZUPT, +-2 g, +-250 dps, 1 kHz, thesis constants. */
void ins_config_default(ins_config_t *cfg);
/* The thesis's configuration: seed pipeline, Kalman filter, slow-pass drift removal. */
void ins_config_seed(ins_config_t *cfg);

/* Outputs in the units of the RIG_SAMPLE message. */
typedef struct {
    int16_t acc_f[3];  /* calibrated, filtered acceleration, accel counts */
    int16_t vel[3];    /* 0.1 mm/s */
    int32_t pos[3];    /* um */
    uint8_t still;     /* stillness detector holds the unit still */
    int32_t acc[3];    /* calibrated filtered acceleration, 1 g = 2^20 */
    int32_t grav[3];   /* estimated unit gravity in sensor axes, Q30 (leads the filter delay) */
} ins_output_t;

/* One axis of the integration (a struct per axis: one pointer walks all fields). */
typedef struct {
    int32_t free_prev;       /* previous free acceleration */
    int32_t vsum;            /* velocity: trapezoid sums of free acceleration */
    int32_t vsum_prev;
    int32_t psum;            /* position: trapezoid sums of vsum >> psum_shift, rounded */
    int32_t move_vsum;       /* vsum and psum at the first quiet sample of a quiet run */
    int32_t move_psum;
    int32_t hold_p;          /* psum held while still */
    int32_t snap_v;          /* vsum and psum at the last snapshot while still */
    int32_t snap_p;
    int16_t lp_free;         /* low-passed free acceleration (1 g = 4096) and rate */
    int16_t lp_rate;
} ins_axis_t;

/* Fixed-point state of the default pipeline. Units: accel 1 g = 2^20, rate 2^-rate_k rad
 * per sample, velocity sums in (accel unit) * dt/2, position sums in (velocity unit) * dt/2
 * * 2^psum_shift. */
typedef struct {
    int16_t mat_a[9];        /* accel correction, filter output -> accel units, Q(acc_q) */
    int16_t mat_w[9];        /* gyro correction, counts -> rate units, Q15 */
    int32_t off_a[3];        /* residual terms of the corrections */
    int16_t off_w[3];
    int32_t cross_a[3];      /* cross-axis terms of the corrections, one row per sample */
    int32_t cross_w[3];
    int32_t acc[3];          /* calibrated filtered accel */
    int16_t rate[3];         /* calibrated rate (bias not removed) */
    int16_t rate_free[3];    /* rate minus the bias estimate */
    ins_att_t att;
    ins_axis_t ax[3];
    uint32_t n;              /* samples integrated */
    uint32_t move_start;     /* sample where the current move started */
    uint32_t snap_n;         /* sample of the snapshot */
    uint16_t quiet_count;
    uint16_t rate_quiet;     /* samples not still but without rotation (recovery) */
    uint16_t recover_n;      /* RECOVER_MS in samples */
    int16_t still_acc;       /* stillness thresholds, units of lp_free and lp_rate */
    int16_t still_rate;
    uint16_t still_n;        /* cfg.still_ms in samples: the same time at every rate */
    uint16_t vel_mul;        /* vel = ((vsum * vel_mul) >> 16) >> vel_shift */
    uint16_t pos_mul;        /* pos = ((psum * pos_mul) >> 16) >> pos_shift */
    uint8_t vel_shift;
    uint8_t pos_shift;
    uint8_t psum_shift16;    /* psum keeps the sums >> 16 (else >> 8) */
    uint8_t acc_f_shift;     /* acc >> acc_f_shift = counts */
    uint8_t acc_q;           /* fraction bits of mat_a */
    uint8_t x_shift;         /* filter output >> x_shift fits int16 */
    uint8_t row;             /* row whose cross-axis terms this sample updates */
    int16_t lead_q8;         /* lead_us less half a sample, in samples, Q8 */
    uint8_t lp_shift;        /* the stillness low-passes: tau = 2^lp_shift samples */
    uint8_t started;
} ins_fix_t;

/* Float state of the seed pipeline (the thesis). */
typedef struct {
    float acc[3];            /* filtered accel, counts */
    float kx[3];             /* its 1-D Kalman estimates */
    float kp[3];
    float angle[2];          /* TKJ roll, pitch (rad) */
    float bias[2];
    float p[2][2][2];        /* TKJ covariance per axis */
    float free_prev[3];      /* previous drift-removed free acceleration, m/s^2 */
    float vel[3];            /* m/s */
    float vel_prev[3];       /* previous drift-removed velocity */
    float pos[3];            /* m */
    float slow_a[3];         /* eq. 3.10 drift states and previous inputs */
    float slow_v[3];
    float in_prev_a[3];
    float in_prev_v[3];
    float grav[3];           /* gravity from the angles, for the output */
    float dt;                /* the true sample period, s (ins_cal_sample_rate) */
} ins_flt_t;

typedef struct {
    ins_config_t cfg;
    ins_noise_t nf;
    int32_t acc_x[3];        /* filter stage output: filtered counts * nf.scale */
    union {                  /* only the configured pipeline's state exists: SRAM is 2 KB */
        ins_fix_t fx;
        ins_flt_t fl;
    } u;
    /* still: updated by ins_integrate(). vel, pos: as of the last ins_output() call (the
     * unit conversion is left out of the per-sample path; it costs ~1,000 cycles) */
    int16_t vel[3];
    int32_t pos[3];
    uint8_t still;
} ins_t;

void ins_init(ins_t *s, const ins_config_t *cfg);
void ins_filter(ins_t *s, const ins_raw_t *raw);   /* calibration residual/scale + noise filter */
void ins_fuse(ins_t *s, const ins_raw_t *raw);     /* attitude */
void ins_integrate(ins_t *s);                      /* gravity removal, trapezoid, ZUPT / drift */
bool ins_update(ins_t *s);   /* after the estimate: a block's end (true if it was one) */
/* The next sample has more work than most: it ends an attitude block (its ins_update()), or
 * it may be the zero-velocity update, which levels the move (~1,600 cycles more in
 * ins_integrate()). The firmware keeps other work out of its period. */
bool ins_heavy_next(const ins_t *s);
void ins_zero_position(ins_t *s);                  /* velocity and position to zero */
/* Fills all outputs (converting units) and refreshes s->vel, s->pos. */
void ins_output(ins_t *s, ins_output_t *out);
/* The default pipeline's gravity estimate, ins_output_t.grav (the seed's: ins_output). */
void ins_gravity(const ins_t *s, int32_t g[3]);
/* Roll and pitch (rad, the convention above) of a Q30 gravity vector (ins_output_t.grav), in
 * two steps of an atan2 each, so that the firmware can take them in two turns of its loop:
 * ins_tilt_pitch() keeps in t what ins_tilt_roll() needs. The record carries the vector
 * itself; this is for the 10 Hz ATTITUDE of ground stations. */
typedef struct {
    int16_t gy;    /* Q14 */
    uint16_t h;    /* hypot(gx, gz), Q14 */
} ins_tilt_t;
float ins_tilt_pitch(const int32_t grav[3], ins_tilt_t *t);
float ins_tilt_roll(const ins_tilt_t *t);

#endif
