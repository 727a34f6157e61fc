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

/* One alarm on Timer1's compare unit, up to 65535 cycles ahead: clock_alarm_rang turns true
 * (and CLOCK_EV_ALARM is raised) when TCNT1 reaches the stamp. */
void clock_alarm_at(uint16_t stamp);
void clock_alarm_off(void);
extern volatile uint8_t clock_alarm_rang;

/* Idle accounting for the duty figure. The main loop sleeps through clock_sleep(); every ISR
 * starts with CLOCK_WAKE() so that the time of the interrupt that woke the CPU counts as busy. */
#define clock_asleep GPIOR0   /* 0 or 1; an I/O register: the asm ISRs test it with sbis */
extern volatile uint16_t clock_woke;
#define CLOCK_WAKE() do { if (clock_asleep) { clock_woke = TCNT1; clock_asleep = 0; } } while (0)
/* Sleep (SLEEP_MODE_IDLE) once: call with interrupts disabled, returns with them enabled after
 * the next interrupt. */
void clock_sleep(void);

/* Work for the main loop, set by the ISRs that bring some: the UART TX interrupt (every 10 us
 * while streaming) and TWI byte interrupts wake the CPU too, but the loop sleeps on at once. */
#define CLOCK_EV_DRDY  0x01
#define CLOCK_EV_TWI   0x02
#define CLOCK_EV_RX    0x04
#define CLOCK_EV_TICK  0x08
#define CLOCK_EV_ALARM 0x10
extern volatile uint8_t clock_events;
/* Sleep until an event (and clear them); returns with interrupts enabled. */
void clock_wait_events(void);
/* Idle cycles since the last call. */
uint32_t clock_take_idle(void);

#endif
