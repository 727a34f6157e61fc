/* The emulated MPU6050 as a simavr part, in the style of simavr's own (i2c_eeprom.c): all its
 * state in an instance, set up by mpu6050_init(), then wired to a TWI bus and an INT pin by
 * mpu6050_attach(), so that a second chip, another address or another pin is a parameter. Its
 * registers are firmware/mpu6050_regs.h's. What the chip measures comes from outside, through
 * mpu6050_world_t: the chip asks for the physical input at each of its 1 kHz internal sample
 * instants and reports its clock's ticks, its samples, its INT assertions and the register
 * writes it takes. */
#ifndef RIG_MPU6050_H
#define RIG_MPU6050_H

#include <stdint.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_irq.h>
#include "dmp.h"
#include "mpu6050_regs.h"

/* One internal sample of physical input: specific force, angular rate, temperature. */
typedef struct mpu6050_input_t {
	double a[3]; /* m/s^2, sensor axes */
	double w[3]; /* rad/s, sensor axes */
	double t;    /* degrees C */
} mpu6050_input_t;

/* The chip's surroundings: callbacks, each given `param`. */
typedef struct mpu6050_world_t {
	/* The physical input at internal sample instant `at` (cycle k x 1 ms): 1 with *in, or 0
	 * when there is no more (the chip then samples nothing and is not asked again). */
	int (*input)(void *param, avr_cycle_count_t at, mpu6050_input_t *in);
	/* After each tick of the chip's clock (1 or 8 kHz, as DLPF_CFG sets it), at cycle `at`. */
	void (*ticked)(void *param, avr_cycle_count_t at);
	/* The chip asserted INT for its sample at cycle `at`. */
	void (*int_asserted)(void *param, avr_cycle_count_t at);
	/* The chip latched a sample at cycle `at` (its data-ready, whatever INT_ENABLE routes). */
	void (*sampled)(void *param, avr_cycle_count_t at);
	/* The firmware wrote `value` to register `reg` over the bus, at cycle `at`, as written. */
	void (*register_written)(void *param, avr_cycle_count_t at, uint8_t reg, uint8_t value);
	void *param;
} mpu6050_world_t;

typedef struct mpu6050_config_t {
	uint8_t addr;             /* 7-bit I2C address, 0x68 or 0x69 */
	uint8_t who_am_i;
	int16_t accel_factory[3]; /* XA/YA/ZA_OFFS reset values (register units) */
} mpu6050_config_t;

enum { MPU6050_TWI_IRQ_INPUT = 0, MPU6050_TWI_IRQ_OUTPUT, MPU6050_IRQ_COUNT };

typedef struct mpu6050_t {
	avr_t *avr;
	mpu6050_config_t cfg;
	mpu6050_world_t world;
	avr_irq_t *irq;     /* the part's TWI IRQs: INPUT (to the AVR), OUTPUT (from it) */
	avr_irq_t *int_pin; /* the AVR pin INT drives */
	/* Failure modes (rig/sim/faults.py), set by the harness's fault records. */
	int nack;           /* answers no address: gone from the bus */
	int stuck;          /* output registers frozen */
	int int_stop;       /* data-ready no longer drives INT */

	unsigned cycles_per_ms; /* AVR cycles per internal sample */
	uint8_t reg[MPU6050_N_REGS];
	uint8_t shadow[MPU6050_REG_GYRO_ZOUT_L + 1]; /* what a burst read returns: refreshed while
						      * the bus is idle */
	uint8_t ptr;        /* register pointer, kept across STOP */
	int selected;       /* addressed in the current transaction */
	int in_transfer;    /* between START to us and STOP: no shadow refresh */
	int first_write;    /* next written byte is the register pointer */
	int int_active;
	double k[8];        /* DLPF coefficient per DLPF_CFG */
	double y1[6], y2[6]; /* DLPF state, accel xyz then gyro xyz (physical units) */
	int dlpf_started;
	mpu6050_input_t in; /* the current input sample, held between 1 kHz instants */
	int have_input;
	int input_ended;    /* world.input said there is no more */
	avr_cycle_count_t next_tick;
	uint8_t fifo[MPU6050_FIFO_SIZE]; /* a ring: fifo_n bytes from fifo_head */
	unsigned fifo_head, fifo_n;
	uint8_t fifo_last;  /* the last byte read: what FIFO_R_W returns when empty */
	dmp_t dmp;
} mpu6050_t;

/* A powered-up chip (registers at reset) with the AVR's clock; call before mpu6050_attach. */
void mpu6050_init(avr_t *avr, mpu6050_t *p, const mpu6050_config_t *cfg,
		const mpu6050_world_t *world);
/* On the TWI bus whose IRQs are at twi_irq_base (AVR_IOCTL_TWI_GETIRQ(n)), driving int_pin. */
void mpu6050_attach(avr_t *avr, mpu6050_t *p, uint32_t twi_irq_base, avr_irq_t *int_pin);
/* Takes sample 0 and starts the chip's clock; call once before running. */
void mpu6050_start(mpu6050_t *p);
/* After an AVR reset: re-arms the chip's timers (avr_reset deleted them), idles the bus. */
void mpu6050_avr_reset(mpu6050_t *p);
/* A clone's identity: WHO_AM_I from now on, kept by DEVICE_RESET. */
void mpu6050_set_who_am_i(mpu6050_t *p, uint8_t v);

#endif
