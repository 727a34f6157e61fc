/* Test firmware that only sleeps: measures the emulator's idle speed. */
#include <avr/interrupt.h>
#include <avr/sleep.h>

int main(void)
{
	set_sleep_mode(SLEEP_MODE_IDLE);
	sei(); /* sleeping with interrupts off would halt the emulated CPU */
	for (;;)
		sleep_mode();
}
