/* Timer1 at F_CPU: cycle stamps for the timing model, the uptime clock, and idle accounting. */
#ifndef CLOCK_H
#define CLOCK_H

#include <stdint.h>
#include <avr/io.h>

#define CLOCK_CYCLES_PER_MS (F_CPU / 1000UL)

void clock_init(void);

/* 16-bit cycle stamp; differences are exact up to 65535 cycles (4 ms). */
static inline uint16_t clock_stamp(void) { return TCNT1; }

/* Timer1 overflows (one per 65536 cycles, 4.1 ms), low byte: a cheap coarse timeout base. */
extern volatile uint8_t clock_tick;

/* 32-bit cycle counter (wraps after 268 s) and milliseconds since boot. */
uint32_t clock_cycles(void);
uint32_t clock_ms(void);

/* Idle accounting for the duty figure. The main loop sleeps through clock_sleep(); every ISR
 * starts with CLOCK_WAKE() so that the time of the interrupt that woke the CPU counts as busy. */
extern volatile uint8_t clock_asleep;
extern volatile uint16_t clock_woke;
#define CLOCK_WAKE() do { if (clock_asleep) { clock_woke = TCNT1; clock_asleep = 0; } } while (0)
/* Sleep (SLEEP_MODE_IDLE) unless an interrupt has already come: call with interrupts disabled,
 * returns with them enabled. */
void clock_sleep(void);
/* Idle cycles since the last call. */
uint32_t clock_take_idle(void);

#endif
