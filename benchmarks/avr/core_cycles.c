/* core_cycles.c - the estimation core alone on the emulated ATmega328P, the pipeline
 * BENCH_PIPELINE (ins_pipeline_t) of the build (bench/core_avr.py builds one image each).
 *
 * The Uno image leaves the thesis's pipeline out (INS_NO_SEED: it does not fit beside ours),
 * so its cycles are measured here, with the same compiler and flags, on the same counts as the
 * default pipeline's. Protocol on the UART (1 Mbaud, polled):
 *   in:  float acc_residual[3], float gyro_residual[3] (the unit's calibration), uint16 n,
 *        then n samples of int16 acc[3], int16 gyro[3] (RIG_SAMPLE order), little-endian;
 *   out: per sample uint16 cycles of ins_filter, ins_fuse, ins_integrate, ins_update,
 *        ins_output, stamped with Timer1 at the CPU clock as the firmware's sample loop stamps
 *        its stages.
 * After n samples it sleeps, which the emulator skips through, until the host ends the run. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <string.h>
#include "ins.h"

static ins_config_t cfg;
static ins_t st;
static ins_output_t out;

static uint8_t rx(void)
{
	while (!(UCSR0A & _BV(RXC0)))
		;
	return UDR0;
}

static void rx_bytes(void *p, uint8_t n)
{
	uint8_t *b = p;
	while (n--)
		*b++ = rx();
}

static void tx16(uint16_t v)
{
	while (!(UCSR0A & _BV(UDRE0)))
		;
	UDR0 = (uint8_t)v;
	while (!(UCSR0A & _BV(UDRE0)))
		;
	UDR0 = (uint8_t)(v >> 8);
}

int main(void)
{
	UBRR0 = 1; /* 1,000,000 baud with U2X at 16 MHz, as the firmware */
	UCSR0A = _BV(U2X0);
	UCSR0B = _BV(RXEN0) | _BV(TXEN0);
	UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
	TCCR1A = 0;
	TCCR1B = _BV(CS10); /* Timer1 at the CPU clock */

	float residual[6];
	rx_bytes(residual, sizeof residual);
	if (BENCH_PIPELINE == INS_PIPELINE_SEED) {
		ins_config_seed(&cfg);
		cfg.filter = INS_FILTER_KALMAN; /* the seed configuration: PIPELINE 1, FILTER kalman */
	} else {
		ins_config_default(&cfg);
	}
	memcpy(cfg.cal.acc_residual, residual, 3 * sizeof(float));
	memcpy(cfg.cal.gyro_residual, residual + 3, 3 * sizeof(float));
	ins_init(&st, &cfg);
	uint16_t n;
	rx_bytes(&n, sizeof n);
	while (n--) {
		ins_raw_t raw = {0};
		rx_bytes(raw.acc, sizeof raw.acc);
		rx_bytes(raw.gyro, sizeof raw.gyro);
		uint16_t t0 = TCNT1;
		ins_filter(&st, &raw);
		uint16_t t1 = TCNT1;
		ins_fuse(&st, &raw);
		uint16_t t2 = TCNT1;
		ins_integrate(&st);
		uint16_t t3 = TCNT1;
		ins_update(&st);
		uint16_t t4 = TCNT1;
		ins_output(&st, &out);
		uint16_t t5 = TCNT1;
		tx16(t1 - t0);
		tx16(t2 - t1);
		tx16(t3 - t2);
		tx16(t4 - t3);
		tx16(t5 - t4);
	}
	set_sleep_mode(SLEEP_MODE_IDLE);
	sei(); /* sleeping with interrupts off would halt the emulated CPU */
	for (;;)
		sleep_mode();
}
