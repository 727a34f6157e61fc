#include "clock.h"

#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <util/atomic.h>

volatile uint8_t clock_tick;
volatile uint8_t clock_events;
volatile uint8_t clock_alarm_rang;
volatile uint16_t clock_woke __attribute__((used));   /* by name in the asm ISRs */
static uint32_t clock_idle;
static volatile uint16_t clock_ovf;     /* upper word of the cycle counter */
static volatile uint32_t clock_ms_ovf;  /* whole ms at the last overflow */
static volatile uint16_t clock_frac;    /* cycles beyond clock_ms_ovf */

#define CLOCK_OVF_FRAC ((uint16_t)(65536UL - 4 * CLOCK_CYCLES_PER_MS))   /* 65536 = 4 ms + this */

void clock_init(void)
{
	TCCR1A = 0;
	TCCR1B = _BV(CS10);   /* normal mode, clk/1: one count per CPU cycle */
	TIMSK1 = _BV(TOIE1);
	set_sleep_mode(SLEEP_MODE_IDLE);
}

ISR(TIMER1_OVF_vect)
{
	uint16_t t = TCNT1;   /* 26 cycles in: push 3, in, eor, push 9 */
	CLOCK_WAKE_FROM(t, 26);
	uint16_t f = clock_frac + CLOCK_OVF_FRAC;
	uint32_t ms = clock_ms_ovf + 4;
	if (f >= CLOCK_CYCLES_PER_MS) {
		f -= CLOCK_CYCLES_PER_MS;
		ms++;
	}
	clock_frac = f;
	clock_ms_ovf = ms;
	clock_ovf++;
	clock_tick++;
	clock_events |= CLOCK_EV_TICK;
}

void clock_alarm_at(uint16_t stamp)
{
	cli();
	OCR1A = stamp;
	TIFR1 = _BV(OCF1A);
	TIMSK1 |= _BV(OCIE1A);
	clock_alarm_rang = 0;
	sei();
}

void clock_alarm_off(void)
{
	TIMSK1 &= ~_BV(OCIE1A);   /* only main-loop code touches OCIE1A outside its ISR */
}

ISR(TIMER1_COMPA_vect)
{
	uint16_t t = TCNT1;   /* 14 cycles in: push 3, in, eor, push 3 */
	CLOCK_WAKE_FROM(t, 14);
	TIMSK1 &= ~_BV(OCIE1A);
	clock_alarm_rang = 1;
	clock_events |= CLOCK_EV_ALARM;
}

/* Both readers fold in an overflow that is pending but not yet served (TCNT1 then reads
 * small). */
uint32_t clock_cycles(void)
{
	uint16_t t, o;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
		t = TCNT1;
		o = clock_ovf;
		if ((TIFR1 & _BV(TOV1)) && t < 0x8000)
			o++;
	}
	return ((uint32_t)o << 16) | t;
}

uint32_t clock_ms(void)
{
	uint16_t t, f;
	uint32_t m;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
		t = TCNT1;
		m = clock_ms_ovf;
		f = clock_frac;
		if ((TIFR1 & _BV(TOV1)) && t < 0x8000) {
			f += CLOCK_OVF_FRAC;
			m += 4;
		}
	}
	/* f + t < 5 ms of cycles: a few subtractions beat a 32-bit division (~600 cycles). */
	uint32_t c = (uint32_t)f + t;
	while (c >= CLOCK_CYCLES_PER_MS) {
		c -= CLOCK_CYCLES_PER_MS;
		m++;
	}
	return m;
}

void clock_sleep(void)
{
	sleep_enable();
	clock_asleep = 1;
	uint16_t t0 = TCNT1;   /* last before the sleep: CLOCK_WAKE_ENTRY counts what follows */
	sei();
	sleep_cpu();
	sleep_disable();
	/* The waking ISR has run, stamped clock_woke and cleared clock_asleep (every handler
	 * does), unless none did: simavr 1.6 ends the odd sleep without serving an interrupt (the
	 * last stamp, from before t0, then wrapped into a window's idle, 0.4 point of its duty),
	 * and the stamp is now. Sleeps never outlast an overflow. */
	cli();
	CLOCK_WAKE();
	clock_idle += (uint16_t)(clock_woke - t0);
	sei();
}

uint32_t clock_take_idle(void)
{
	cli();
	uint32_t n = clock_idle;
	clock_idle = 0;
	sei();
	return n;
}

void clock_wait_events(void)
{
	/* The CPU wakes for every UART and TWI byte but only an event ends the wait: each of those
	 * wake-ups costs this loop ~25 cycles, with the idle sum kept in registers. */
	uint32_t idle = clock_idle;
	sleep_enable();
	cli();
	while (!clock_events) {
		clock_asleep = 1;
		uint16_t t0 = TCNT1;   /* as in clock_sleep() */
		sei();
		sleep_cpu();
		/* An interrupt already pending at the sleep is served after the instruction that
		 * follows it (in simavr 1.6 too): that must not be the cli. */
		__asm__ volatile("nop");
		cli();
		CLOCK_WAKE();   /* as in clock_sleep() */
		idle += (uint16_t)(clock_woke - t0);
	}
	clock_events = 0;
	clock_idle = idle;
	sei();
	sleep_disable();
}
