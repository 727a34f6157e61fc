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

/* Idle accounting for the duty figure (RIG_TIMING.duty_permille, on a board the only one).
 * A sleep sets clock_asleep, reads TCNT1 and sleeps; the interrupt that ends it stamps
 * clock_woke with the cycle the sleep ended, so that its own time counts as busy: TCNT1 less
 * the cycles since, which are CLOCK_WAKE_ENTRY (the sleep's own after its read, the wake-up,
 * the interrupt's response and vector, the stamp's test) and the handler's instructions
 * before it. The asm handlers count theirs (CLOCK_WAKE_ASM); the data-ready's and Timer1's,
 * in C, read TCNT1 first and take their prologue's cycles off (CLOCK_WAKE_FROM; an asm entry
 * in front of the data-ready's delayed the bus read, and the 10 Hz messages lost their
 * margin). Stamped at each handler's entry, the duty read ~4 points under. */
#define clock_asleep GPIOR0   /* 0 or 1; an I/O register: the asm ISRs test it with sbis */
extern volatile uint16_t clock_woke;
/* simavr 1.6's: the asm handlers' wake-ups then count to the cycle (at 12, one pending at the
 * sleep stamped before t0). The datasheet's wake-up takes 4 cycles more, so on a board the
 * figure may read up to a point low, never a wrapped difference. */
#define CLOCK_WAKE_ENTRY 10
#define CLOCK_WAKE() do { if (clock_asleep) { clock_woke = TCNT1; clock_asleep = 0; } } while (0)
/* The same in a C handler from its first stamp t, read `m` cycles into it (its prologue's
 * pushes, counted in the disassembly: `avr-objdump -d`; an asm handler's lds comes m = n + 2
 * in, after the sbis): the cycle the sleep ended, as those count it. Stamped after the test
 * instead, the data-ready's wake-up came ~37 cycles late at every sample: the duty read 0.3-0.5
 * point under the emulator's count. A prologue that shrinks below m makes the stamp early, and
 * a sleep served at once could wrap: count again after changing a handler. */
#define CLOCK_WAKE_FROM(t, m) do { if (clock_asleep) {                      \
	clock_woke = (t) - (CLOCK_WAKE_ENTRY - 2 + (m)); clock_asleep = 0; } } while (0)
/* The stamp in an asm handler `n` cycles in (its operands: CLOCK_WAKE_OPERANDS(n)), in two
 * of r16-r31 that it has saved; SREG too. */
#define CLOCK_WAKE_ASM(lo, hi)                    \
	"	sbis %[asleep], 0\n"                     \
	"	rjmp 9f\n"                               \
	"	lds " lo ", %[tcntl]\n"                  \
	"	lds " hi ", %[tcnth]\n"                  \
	"	subi " lo ", lo8(%[wake])\n"             \
	"	sbci " hi ", hi8(%[wake])\n"             \
	"	sts clock_woke+1, " hi "\n"              \
	"	sts clock_woke, " lo "\n"                \
	"	cbi %[asleep], 0\n"                      \
	"9:\n"
#define CLOCK_WAKE_OPERANDS(n)                                                        \
	[asleep] "I"(_SFR_IO_ADDR(clock_asleep)), [tcntl] "i"(_SFR_MEM_ADDR(TCNT1L)),  \
	[tcnth] "i"(_SFR_MEM_ADDR(TCNT1H)), [wake] "i"(CLOCK_WAKE_ENTRY + (n))
/* The entry of an asm handler that works in r24 and r25: saved with SREG, then the stamp (its
 * operands CLOCK_WAKE_OPERANDS(CLOCK_WAKE_SAVED)); CLOCK_WAKE_RESTORE_ASM puts them back. */
#define CLOCK_WAKE_SAVE_ASM                       \
	"	push r24\n"                              \
	"	in r24, __SREG__\n"                      \
	"	push r24\n"                              \
	"	push r25\n"                              \
	CLOCK_WAKE_ASM("r24", "r25")
#define CLOCK_WAKE_SAVED 7   /* push, in, push, push */
#define CLOCK_WAKE_RESTORE_ASM                    \
	"	pop r25\n"                               \
	"	pop r24\n"                               \
	"	out __SREG__, r24\n"                     \
	"	pop r24\n"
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
