/* The MPU6050 as a sample source: bring-up, data-ready, burst reads, offsets, and the fault
 * supervision (bus timeout and recovery, NACK, silent data-ready, stuck data, temperature
 * steps). */
#ifndef SENSOR_H
#define SENSOR_H

#include "mpu6050.h"

#include <stdbool.h>
#include <stdint.h>

enum sensor_fault {
	SENSOR_FAULT_NONE,
	SENSOR_FAULT_ABSENT,      /* nobody answers at 0x68 / 0x69 */
	SENSOR_FAULT_TIMEOUT,     /* a transfer never completed: bus hung, recovered */
	SENSOR_FAULT_NACK,
	SENSOR_FAULT_BUS,
	SENSOR_FAULT_NO_DRDY,     /* data-ready stopped */
	SENSOR_FAULT_STUCK,       /* identical data for STUCK_N data-readies */
	SENSOR_FAULT_TEMP,        /* the die's temperature jumped */
};

/* Bring-up: probe, reset, read the factory offsets, configure; then put the calibration's
 * offsets into the registers if there is one, else adopt the chip's as the current ones. */
void sensor_init(bool have_cal);
uint8_t sensor_who_am_i(void);
/* Rate, DLPF, ranges, interrupt from the configuration. */
void sensor_configure(void);
/* config_ins.cal's offsets into the registers (and the injection image). */
void sensor_write_offsets(void);
/* The power-on (factory) offsets back into config_ins.cal and the registers. */
void sensor_factory_offsets(void);

/* Sensor mode takes data-ready; injection mode leaves the chip running unheard. */
void sensor_listen(bool on);

/* A sample's stamps and record fields on their way from its source to sample_process(). */
struct sample_in {
	uint16_t t_drdy, t_read;   /* Timer1 stamps: data-ready (or arrival), read done */
	uint32_t index;
	uint8_t flags;             /* RIG_SAMPLE_FLAGS known so far */
};

/* Start a read on data-ready, finish it, supervise. The bus reads into *s, which must stay
 * the same object across calls (main's). True when *s holds a new sample; then in has its
 * Timer1 stamps and RIG_SAMPLE_OVERRUN in flags if its data-ready came while the previous
 * sample was in process (index is the caller's). */
bool sensor_poll(struct mpu_sample *s, struct sample_in *in);
/* A data-ready is waiting for its read: the loop is behind the sensor. */
bool sensor_behind(void);
/* A read is in flight and ends too soon for a longer piece of work (a GCS message, a slow
 * one): the loop keeps those for after the sample. */
bool sensor_read_ending(void);
/* Something for sensor_poll(): a data-ready to serve or a read that has ended. */
bool sensor_pending_work(void);

/* A sample is in process from its data-ready (or injection) until sensor_sample_end(); the
 * debug pin shows it, and a data-ready meanwhile is an overrun. */
void sensor_sample_begin(void);
void sensor_sample_end(void);
/* Overruns since boot. */
uint32_t sensor_overruns(void);

/* The sample path's checks of a sensor sample: same (it repeats the one before) makes stuck
 * data after STUCK_N data-readies; temp (TEMP_OUT) a temperature step. Good samples end a
 * fault. */
void sensor_check(bool same, int16_t temp);
uint8_t sensor_fault(void);
/* STATUSTEXT for a fault that began or ended since the last call (main loop). */
void sensor_report(void);

/* Injection: what the offset registers add beyond their power-on values. */
void sensor_apply_offsets(struct mpu_sample *s);

#endif
