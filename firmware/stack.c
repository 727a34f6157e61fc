#include "stack.h"

#include <avr/io.h>

#define STACK_PAINT 0xC5

extern uint8_t _end;          /* end of .bss (no heap: malloc is not used) */
extern uint8_t __stack;       /* RAMEND */

/* Runs from .init1, before the C runtime has a stack frame worth keeping: paint up to the
 * current stack pointer. Naked and inline-free so it uses no stack itself. */
void stack_paint(void) __attribute__((naked, used, section(".init1")));
void stack_paint(void)
{
	__asm__ volatile(
		"	ldi r30, lo8(_end)\n"
		"	ldi r31, hi8(_end)\n"
		"	ldi r24, %0\n"
		"	ldi r25, hi8(__stack)\n"
		"1:	st Z+, r24\n"
		"	cpi r30, lo8(__stack)\n"
		"	cpc r31, r25\n"
		"	brlo 1b\n"
		"	breq 1b\n"
		:
		: "i"(STACK_PAINT)
		: "memory");
}

uint16_t stack_free(void)
{
	const uint8_t *p = &_end;
	while (p <= &__stack && *p == STACK_PAINT)
		p++;
	return (uint16_t)(p - &_end);
}

/* 16 bytes a 4 ms tick: ~300 free bytes in ~80 ms, for the once-a-second RIG_TIMING, at
 * ~60 cycles a sample (64 bytes a tick cost the 1 kHz loop ~250) */
#define STACK_POLL_BYTES 16
static const uint8_t *stack_scan = &_end;
static uint16_t stack_last = 0xFFFF;   /* until the first scan completes */

void stack_poll(void)
{
	for (uint8_t i = 0; i < STACK_POLL_BYTES; i++) {
		if (stack_scan > &__stack || *stack_scan != STACK_PAINT) {
			stack_last = (uint16_t)(stack_scan - &_end);
			stack_scan = &_end;
			return;
		}
		stack_scan++;
	}
}

uint16_t stack_free_last(void)
{
	return stack_last;
}
