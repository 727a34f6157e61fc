/* Test firmware for the estimation core's AVR product routines (firmware/core/ins_mul.c):
 * reads 7-byte requests over the UART (1 Mbaud; a receive interrupt fills a ring, so that
 * requests arriving back to back are not lost while an answer goes out), answers each with
 * the 4-byte product.
 * Request: op (0: ins_mul16(a, b), 1: ins_mul16x32(a, x), 2: ins_mulhi16x32(a, x) with a
 * unsigned), a int16, then b int16 with two pad bytes or x int32, little-endian. Answer: the int32 result, little-endian. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <stdint.h>

#include "../core/ins_mul.h"
#include "../core/ins_mul.c"

static volatile uint8_t rx_buf[256];
static volatile uint8_t rx_head;
static uint8_t rx_tail;

ISR(USART_RX_vect)
{
	rx_buf[rx_head++] = UDR0;
}

static uint8_t getc_ring(void)
{
	while (rx_tail == rx_head)
		;
	return rx_buf[rx_tail++];
}

static void putc_polled(uint8_t c)
{
	while (!(UCSR0A & _BV(UDRE0)))
		;
	UDR0 = c;
}

int main(void)
{
	UBRR0 = 1; /* 1 Mbaud with U2X at 16 MHz */
	UCSR0A = _BV(U2X0);
	UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
	UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
	sei();
	for (;;) {
		uint8_t req[7];
		for (uint8_t i = 0; i < sizeof req; i++)
			req[i] = getc_ring();
		int16_t a = (int16_t)(req[1] | req[2] << 8);
		int32_t x = (int32_t)((uint32_t)req[3] | (uint32_t)req[4] << 8 |
				      (uint32_t)req[5] << 16 | (uint32_t)req[6] << 24);
		int32_t r = req[0] == 2 ? ins_mulhi16x32((uint16_t)a, x) :
			    req[0] == 1 ? ins_mul16x32(a, x) : ins_mul16(a, (int16_t)x);
		for (uint8_t i = 0; i < 4; i++)
			putc_polled((uint8_t)((uint32_t)r >> (8 * i)));
	}
}
