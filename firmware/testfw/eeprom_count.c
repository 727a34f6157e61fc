/* Test firmware for EEPROM persistence: counts boots in EEPROM address 0 and sends the count
 * as frame 'B' (uint32 little-endian) on the UART, then sleeps. */
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

static void put(uint8_t b)
{
	while (!(UCSR0A & _BV(UDRE0)))
		;
	UDR0 = b;
}

int main(void)
{
	UBRR0 = 1;
	UCSR0A = _BV(U2X0);
	UCSR0B = _BV(TXEN0);
	UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
	uint32_t n = eeprom_read_dword((uint32_t *)0);
	n = (n == 0xFFFFFFFFu ? 0 : n) + 1; /* erased EEPROM reads all ones */
	eeprom_write_dword((uint32_t *)0, n);
	uint8_t p[4] = { n, n >> 8, n >> 16, n >> 24 }, sum = 'B' + 4;
	put(0x5A);
	put('B');
	put(4);
	for (uint8_t i = 0; i < 4; i++) {
		put(p[i]);
		sum += p[i];
	}
	put(sum);
	set_sleep_mode(SLEEP_MODE_IDLE);
	sei();
	for (;;)
		sleep_mode();
}
