/* Test firmware for the harness: reads the MPU6050's raw counts and sends them on the UART.
 * Boot: reads WHO_AM_I and (pointer write, STOP, read: the pointer must survive the STOP) the
 * factory accel offsets, sends a 'B' frame, waits for a config command ('C' + 17 register
 * bytes) on the UART, writes it, wakes the chip, sends 'A'. Before 'C', 'R' tests DEVICE_RESET.
 * Then on each INT0 edge: PB0 high, burst-read 0x3B..0x48, queue an 'S' frame, PB0 low.
 * TWI is interrupt-driven here; mpu_poll.c builds the same code as a polled TWI master.
 * I/O and frames: testfw_io.h. */
#include "testfw_io.h"

/* Arduino Wire style: set the pointer, STOP, then read from where the chip's pointer is. */
static uint8_t rd_wire(uint8_t reg, uint8_t *buf, uint8_t n)
{
	return wr(reg, buf, 0) | tw_xfer(0, buf, n, 2);
}

/* --- main ---------------------------------------------------------------------------------- */
static volatile uint8_t ints;

ISR(INT0_vect) { ints++; }

int main(void)
{
	DDRB = _BV(PB0);
	io_init();

	uint8_t boot[7];
	rd(0x75, boot, 1);
	rd_wire(0x06, boot + 1, 6);
	frame('B', boot, 7);

	/* 'R': write accel offsets 1, 2, 3 and wake, read back; DEVICE_RESET, read back again. */
	uint8_t cmd;
	while ((cmd = get()) != 'C') {
		if (cmd != 'R')
			continue;
		uint8_t r[15] = { 0, 1, 0, 2, 0, 3, 0 }, reset = 0x80;
		uint8_t e = wr(0x06, r, 6) | wr(0x6B, r + 6, 1) | rd(0x06, r, 6) | rd(0x6B, r + 6, 1);
		e |= wr(0x6B, &reset, 1) | rd(0x06, r + 7, 6) | rd(0x6B, r + 13, 1);
		r[14] = e;
		frame('R', r, 15);
	}
	uint8_t c[17]; /* SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG, INT_PIN_CFG, XA..ZA, XG..ZG */
	for (uint8_t i = 0; i < 17; i++)
		c[i] = get();
	uint8_t err = wr(0x19, c, 4) | wr(0x37, c + 4, 1) | wr(0x06, c + 5, 6) | wr(0x13, c + 11, 6);
	uint8_t one = 1, zero = 0;
	err |= wr(0x38, &one, 1);
	uint8_t back[13];
	err |= rd(0x06, back, 6) | rd(0x13, back + 6, 6);
	back[12] = err;
	/* INT0 on the active edge of INT (INT_PIN_CFG bit 7: active low) */
	EICRA = (c[4] & 0x80) ? _BV(ISC01) : _BV(ISC01) | _BV(ISC00);
	EIFR = _BV(INTF0);
	EIMSK = _BV(INT0);
	frame('A', back, 13);
	wr(0x6B, &zero, 1); /* wake: data from now on */

	uint8_t handled = 0;
	uint16_t seq = 0;
	for (;;) {
		SLEEP_WHILE(ints == handled);
		handled++;
		PORTB |= _BV(PB0);
		uint8_t s[16];
		s[0] = seq, s[1] = seq >> 8;
		seq++;
		rd(0x3B, s + 2, 14);
		if ((c[4] & 0x30) == 0x20) { /* latched, cleared by reading INT_STATUS */
			uint8_t st;
			rd(0x3A, &st, 1);
		}
		frame('S', s, 16);
		PORTB &= ~_BV(PB0);
	}
}
