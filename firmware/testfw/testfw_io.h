/* The test firmwares' I/O (mpu_raw.c, mpu_fifo.c): UART rings, frames, and an MPU6050 TWI
 * master, one register transfer at a time. Frames out: 0x5A, type, len, payload,
 * sum8(type, len, payload). UART 1 Mbaud, U2X; TWI 400 kHz, interrupt-driven unless
 * TWI_POLLED is 1 (mpu_poll.c). A header of static functions: each firmware is one file. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#ifndef TWI_POLLED
#define TWI_POLLED 0
#endif
#define TWIE_BIT (TWI_POLLED ? 0 : _BV(TWIE))
#define MPU 0x68

/* Sleeps until an interrupt makes cond false. `sei; sleep` is atomic on AVR, so an interrupt
 * between the test and the sleep cannot be missed. Sleeping is also what makes the emulator
 * fast: simavr jumps over sleep to the next event. */
#define SLEEP_WHILE(cond)                 \
	do {                              \
		cli();                    \
		if (cond) {               \
			sleep_enable();   \
			sei();            \
			sleep_cpu();      \
			sleep_disable();  \
		}                         \
		sei();                    \
	} while (cond)

/* --- UART: TX ring drained by UDRE, RX ring filled by RXC ---------------------------------- */
static volatile uint8_t txb[128], txh, txt, rxb[128], rxh, rxt;

ISR(USART_UDRE_vect)
{
	UDR0 = txb[txt];
	txt = (txt + 1) & 127;
	if (txt == txh)
		UCSR0B &= ~_BV(UDRIE0);
}

ISR(USART_RX_vect)
{
	rxb[rxh] = UDR0;
	rxh = (rxh + 1) & 127;
}

static void put(uint8_t b)
{
	while (((txh + 1) & 127) == txt)
		;
	txb[txh] = b;
	txh = (txh + 1) & 127;
	UCSR0B |= _BV(UDRIE0);
}

static uint8_t get(void)
{
	SLEEP_WHILE(rxh == rxt);
	uint8_t b = rxb[rxt];
	rxt = (rxt + 1) & 127;
	return b;
}

static void frame(uint8_t type, const uint8_t *p, uint8_t n)
{
	uint8_t sum = type + n;
	put(0x5A);
	put(type);
	put(n);
	for (uint8_t i = 0; i < n; i++) {
		put(p[i]);
		sum += p[i];
	}
	put(sum);
}

/* --- TWI master: one register transfer at a time, stepped by status code ----------------- */
static volatile uint8_t tw_busy, tw_err, tw_read /* 2: no pointer */, tw_reg, tw_n, tw_i;
static uint8_t *volatile tw_buf;

static void tw_cr(uint8_t bits) { TWCR = _BV(TWINT) | _BV(TWEN) | TWIE_BIT | bits; }

static void tw_stop(uint8_t err)
{
	TWCR = _BV(TWINT) | _BV(TWEN) | _BV(TWSTO);
	tw_err = err;
	tw_busy = 0;
}

/* One bus event, by the datasheet's status codes (the harness corrects simavr 1.6's). */
static void tw_event(void)
{
	switch (TWSR & 0xF8) {
	case 0x08: /* START: a read without a pointer goes straight to SLA+R */
		TWDR = tw_read == 2 ? MPU << 1 | 1 : MPU << 1;
		tw_cr(0);
		break;
	case 0x10: /* repeated START: now read */
		TWDR = MPU << 1 | 1;
		tw_cr(0);
		break;
	case 0x18: /* SLA+W ACK: send the register pointer */
		TWDR = tw_reg;
		tw_cr(0);
		break;
	case 0x28: /* data ACK */
		if (tw_read)
			tw_cr(_BV(TWSTA));
		else if (tw_i < tw_n) {
			TWDR = tw_buf[tw_i++];
			tw_cr(0);
		} else
			tw_stop(0);
		break;
	case 0x40: /* SLA+R ACK */
		tw_cr(tw_n > 1 ? _BV(TWEA) : 0);
		break;
	case 0x50: /* byte in, ACKed: more follow */
		tw_buf[tw_i++] = TWDR;
		tw_cr(tw_i + 1 < tw_n ? _BV(TWEA) : 0);
		break;
	case 0x58: /* last byte in */
		tw_buf[tw_i++] = TWDR;
		tw_stop(0);
		break;
	default: /* NACK (0x20, 0x30, 0x48) or bus error */
		tw_stop(TWSR);
	}
}

#if !TWI_POLLED
ISR(TWI_vect) { tw_event(); }
#endif

static uint8_t tw_xfer(uint8_t reg, uint8_t *buf, uint8_t n, uint8_t read)
{
	tw_reg = reg, tw_buf = buf, tw_n = n, tw_read = read;
	tw_i = tw_err = 0;
	tw_busy = 1;
	tw_cr(_BV(TWSTA));
#if TWI_POLLED
	while (tw_busy) {
		while (!(TWCR & _BV(TWINT)))
			;
		tw_event();
	}
#else
	SLEEP_WHILE(tw_busy);
#endif
	while (TWCR & _BV(TWSTO))
		;
	return tw_err;
}

static uint8_t wr(uint8_t reg, uint8_t *buf, uint8_t n) { return tw_xfer(reg, buf, n, 0); }
static uint8_t rd(uint8_t reg, uint8_t *buf, uint8_t n) { return tw_xfer(reg, buf, n, 1); }


static void io_init(void)
{
	UBRR0 = 1; /* 1 Mbaud with U2X at 16 MHz */
	UCSR0A = _BV(U2X0);
	UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
	UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
	TWBR = 12; /* 400 kHz */
	set_sleep_mode(SLEEP_MODE_IDLE);
	sei();
}
