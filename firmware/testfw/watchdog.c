/* Test firmware for resets: reports MCUSR as frame 'R' on each boot, then lets the watchdog
 * (15 ms) reset the chip, forever. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stdint.h>

static void put(uint8_t b)
{
	while (!(UCSR0A & _BV(UDRE0)))
		;
	UDR0 = b;
}

int main(void)
{
	uint8_t cause = MCUSR;
	MCUSR = 0;
	UBRR0 = 1;
	UCSR0A = _BV(U2X0);
	UCSR0B = _BV(TXEN0);
	UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
	put(0x5A);
	put('R');
	put(1);
	put(cause);
	put('R' + 1 + cause);
	wdt_enable(WDTO_15MS);
	set_sleep_mode(SLEEP_MODE_IDLE);
	sei();
	for (;;)
		sleep_mode();
}
