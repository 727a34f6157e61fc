/* rig-harness: shared declarations of the emulator harness (simavr 1.6 + emulated MPU6050).
 * simavr is single threaded and so is the harness: all I/O is polled from the simulation thread. */
#ifndef RIG_HARNESS_H
#define RIG_HARNESS_H

#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <simavr/sim_avr.h>
#include "mpu6050.h"

#define CPU_HZ 16000000u
#define CYCLES_PER_SAMPLE 16000u /* one stimulus sample = 1 ms at 16 MHz */
extern uint64_t g_sleep_cycles; /* cycles the AVR spent asleep since start */

/* Exit statuses (docs/interfaces.md). */
enum { EXIT_OK = 0, EXIT_USAGE = 2, EXIT_STREAM = 3, EXIT_CRASH = 4, EXIT_CLIENT = 5 };

/* main.c */
extern avr_t *g_avr;
extern int g_exiting; /* harness_exit is running: errors no longer end the run */
extern int g_realtime; /* --realtime */
/* Set when the main loop has work between instructions (a signal, a reset, the drain's end):
 * one test per instruction instead of one per cause. */
extern volatile sig_atomic_t g_attention;
extern double g_realtime_rate; /* --clock-ppm: simulated seconds per wall second */
/* Ends the run if SIGINT/SIGTERM arrived (checked wherever the harness blocks). */
void harness_check_signal(void);
/* Called on `E` (found at the sample boundary `at`): run --drain-ms more, then exit 0. */
void harness_begin_drain(avr_cycle_count_t at);
/* Ends the run: flushes the UART, saves the EEPROM, writes the exit event, exits. */
void harness_exit(int status) __attribute__((noreturn));
/* One sentence on stderr, then exit 2 (before the simulation started). */
void die_usage(const char *fmt, ...) __attribute__((noreturn, format(printf, 1, 2)));

/* events.c: the side channel file (--events); all calls are no-ops without one. */
void events_open(const char *path);
void event(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
void events_close(void);

/* probes.c: copies of data memory at chosen moments (--probe, --probe-out). */
void probes_add(const char *spec);  /* one --probe option; exit 2 if it is malformed */
void probes_open(const char *path); /* after avr_init: hooks the pins, arms the timers */
void probes_int(avr_cycle_count_t at); /* the chip asserts INT at its sample instant */
/* change: probes, checked after every instruction: inline, as that is ~100 M times a second */
#define MAX_WATCH 16
extern unsigned g_watch_n;
extern uint16_t g_watch_addr[MAX_WATCH];
extern uint8_t g_watch_last[MAX_WATCH];
void probes_changed(unsigned i);
static inline __attribute__((always_inline)) void probes_watch(const avr_t *avr)
{
	for (unsigned i = 0; i < g_watch_n; i++)
		if (avr->data[g_watch_addr[i]] != g_watch_last[i])
			probes_changed(i);
}
void probes_avr_reset(void);        /* after an AVR reset: re-arms the every:N timers */
void probes_close(int clean);       /* clean: the exit probes read first */

/* stimulus.c: the RIGS stream on stdin, and the emulated chip's world (mpu6050_world_t). */
/* Consumes records up to and including the next sample, applying U/F records on the way at
 * the sample boundary `at`. Blocks (servicing the UART) until it arrives. Returns 0 after `E`
 * (no more samples). */
int stim_next_sample(mpu6050_input_t *s, uint64_t at);
/* The chip's input: the next sample with the physical faults added; at `E` the drain begins. */
int stim_chip_input(void *param, avr_cycle_count_t at, mpu6050_input_t *in);
/* After each tick of the chip's clock: the `tx` log, --realtime pacing (sleeps, servicing the
 * UART, while simulated time is ahead of wall time) or else I/O polled at most once per
 * wall-clock millisecond. */
void stim_chip_ticked(void *param, avr_cycle_count_t at);
/* Reads what stdin has without blocking (timeout_ms 0) or up to timeout_ms; -1 = forever. */
void stim_poll(int timeout_ms);
int stim_ended(void); /* `E` seen */
int stim_eof(void);   /* stdin closed */
int stim_wants_input(void); /* stdin open and room to read it */

/* uart.c: UART0 <-> TCP client or pty. */
void uart_open(const char *spec, FILE *announce); /* prints the `uart ...` line there */
void uart_wait_client(void);       /* TCP: blocks until the first client connects */
void uart_attach(avr_t *avr);      /* hooks UART0's IRQs */
void uart_queue_rx(const uint8_t *data, size_t n); /* host -> firmware, at line rate */
uint64_t uart_rx_overruns(void);   /* queued bytes lost: the firmware did not read them in time */
extern int g_uart_flow;            /* --uart-flow: bytes wait for room instead (polled readers) */
extern int g_tx_bytes;             /* --tx-bytes: a `txb` event per byte sent */
int uart_fd(void);                 /* fd to poll for client input, -1 if none */
int uart_want_write(void);         /* output pending */
void uart_service(int readable, int writable); /* after poll() */
void uart_flush_all(int wait_client); /* at exit: 1 waits for a TCP client to read it all */
void uart_close(void);
void uart_avr_reset(void);         /* after an AVR reset: re-arm the RX feed timer */

/* boot.c: the Uno's boot path (--uno, --bootloader, --flash, --blank, --reset-on-open). */
#define FLASH_BYTES 32768u
#define BOOT_START 0x7E00u /* Optiboot's 512 B boot section (BOOTSZ as the Uno's fuses set it) */
extern int g_uno, g_blank, g_reset_on_open;
extern const char *g_bootloader, *g_flash_path;
int boot_flash_file_exists(void);
void boot_load_flash_file(avr_t *avr); /* the flash as the last run left it */
void boot_install(avr_t *avr);         /* Optiboot at BOOT_START, the reset vector there */
void boot_save_flash(avr_t *avr);      /* at exit, with --flash */
void boot_entered(avr_t *avr, avr_flashaddr_t from); /* the PC reached BOOT_START from `from` */
void boot_watch_open(const char *pty); /* pty: the host's opens of the slave reset the board */
int boot_fd(void);                     /* fd to poll for those opens, -1 if none */
void boot_service(void);               /* after poll(): an open pulses the external reset */
void boot_client_connected(avr_t *avr); /* TCP: the run starts from the reset of the open */
void harness_press_reset(void);        /* main.c: external reset between instructions */
void uart_host_opened(void);           /* uart.c: drops what nobody read before the open */
const char *uart_pty_name(void);       /* uart.c: the pty slave's path, NULL on TCP */

/* twi_fix.c: simavr 1.6 TWI master corrections (sticky TWINT, SLA+W status, bus time). */
void twi_fix_attach(avr_t *avr);

/* faults.c: `F` records (ids as in rig/sim/faults.py; value 0 clears a lasting fault). */
enum {
	FAULT_NACK = 1, FAULT_STUCK, FAULT_BUS_LOW, FAULT_INT_STOP, FAULT_WHO_AM_I, FAULT_SATURATE,
	FAULT_TEMP_STEP, FAULT_BIT_ERRORS, FAULT_DROP_BYTES, FAULT_GARBAGE, FAULT_FLOOD,
	FAULT_WDT_RESET, FAULT_EXT_RESET, FAULT_BROWNOUT, FAULT_EEPROM_CORRUPT, FAULT_BUS_SLOW,
};
/* The chip the sensor faults act on. */
void faults_attach(mpu6050_t *chip);
/* The physical faults on an input sample: a shock on each accel axis, a temperature step. */
void faults_physical(mpu6050_input_t *in);
/* Applies a fault record at the sample boundary `at` and logs it; 0 if id or value is bad. */
int faults_apply(uint8_t id, double value, avr_cycle_count_t at);
/* A firmware -> host byte through the link faults: 0 drops it, else *b (maybe bits flipped). */
int faults_tx(uint8_t *b);
/* Main loop, between instructions: carries out a reset fault. */
void faults_poll(void);

/* Hooks for faults in the parts. */
void twi_fix_bus_low(int on);                  /* twi_fix.c: stall (or free) the TWI */
void twi_fix_bus_slow(unsigned factor);        /* twi_fix.c: every SCL period x factor (1: none) */
void uart_inject_tx(const uint8_t *p, size_t n); /* uart.c: bytes to the host, not from the AVR */
void uart_log_tx(avr_cycle_count_t at);        /* uart.c: `tx` event of the bytes so far */

#endif
