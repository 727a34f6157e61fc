/* The per-sample path shared by both sources: after the read, through the estimation core's
 * stages, to the telemetry; Timer1 stamps between stages; per-stage statistics. */
#ifndef SAMPLE_H
#define SAMPLE_H

#include "mav.h"
#include "mpu6050.h"
#include "sensor.h"

#include <stdbool.h>
#include <stdint.h>

/* RIG_TIMING stage order. */
enum { SAMPLE_ST_READ, SAMPLE_ST_FILTER, SAMPLE_ST_FUSE, SAMPLE_ST_INTEGRATE, SAMPLE_ST_TLM,
       SAMPLE_ST_TOTAL, SAMPLE_N_ST };

/* One sample: its counts (as the chip would give them), data-ready and read-done stamps,
 * the sample index for the record, flags known so far (RIG_SAMPLE_FLAGS). Its record is sent
 * later by sample_telemetry(): called from here, the telemetry's stack frames would sit on top
 * of this one's. */
void sample_process(struct mpu_sample *s, uint16_t t_drdy, uint16_t t_read, uint32_t index,
		    uint8_t flags);

/* What is due, the last sample's record first, then HEARTBEAT, RIG_TIMING and the reports
 * after it, then the 10 Hz messages; false if nothing was. One frame per main-loop turn, or a
 * record and one piece of work after it: a sample whose read ends meanwhile waits for one
 * piece at most (the data-ready interrupt starts the reads, so the bus never waits). */
bool sample_telemetry(void);
/* HEARTBEAT due (main.c's second): sent by sample_telemetry() once the TX ring has room for it
 * beside a record. */
void sample_heartbeat(void);

/* Restart the estimation core from config_ins (parameters changed, calibration done). */
void sample_restart(void);

/* RIG_SOURCE_SENSOR or RIG_SOURCE_INJECTION; switching restarts the core so both sources
 * start from the same state. */
void sample_set_source(uint8_t src);
uint8_t sample_source(void);
/* A RIG_INJECT (from the parser); the main loop takes it as a sample from
 * sample_injected(): the counts as the chip would give them, the arrival stamp, index and
 * flags for sample_process(). */
void sample_on_inject(const mavlink_rig_inject_t *m);
bool sample_injected(struct mpu_sample *s, struct sample_in *in);
bool sample_injection_due(void);

/* MAV_CMD_RIG_STREAM: the instrument stream on or off (sample_request_timing). */
void sample_stream(bool on);

/* SYS_STATUS now: the MPU6050's accelerometer and gyro, healthy unless it has a fault. */
void sample_send_sys_status(void);

/* RIG_TIMING goes once its window (the power of two of samples nearest the rate, about a
 * second) is complete, while the instrument stream is on (RIG_STREAM 0 stops it, and the
 * records; the windows and their reports go on); after this
 * (MAV_CMD_REQUEST_MESSAGE), with or without the stream, at the next opportunity, for the
 * window so far. */
void sample_request_timing(void);
uint32_t sample_count(void);

/* The loop's longer pieces of work (a 10 Hz message or its angles, a slow message): from
 * 500 Hz at most one a millisecond, and none around an attitude block's end (before that
 * sample, and for a millisecond after its update). Two in a row, each allowed on its own, or
 * one beside a block's end, made samples at 1 kHz late. */
bool sample_piece_free(void);
void sample_piece_take(void);

#endif
