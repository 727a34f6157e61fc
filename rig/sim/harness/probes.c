/* Probes: copies of the AVR's data memory taken at chosen moments, written to a binary file
 * (--probe-out) the host reads after the run. The firmware spends no cycle on them: the
 * harness reads avr->data between or inside instructions, as a debugger would.
 *
 * --probe MOMENT@ADDR+LEN[,ADDR+LEN...]   (repeatable; probe ids count from 0 in that order)
 *   MOMENT: rise:PN | fall:PN | edge:PN (an edge of port P pin N, e.g. rise:B0), int (the
 *   emulated MPU6050 asserts INT), every:CYCLES (at each multiple of CYCLES), exit (once,
 *   when the run ends cleanly). ADDR is a data-space address (0x100 is the first SRAM byte).
 * File: "RIGP", uint16 version 1, uint16 probe count, uint16 payload bytes per probe; then
 * records: uint8 probe id, uint64 cycle, the payload (the ranges in order). Little-endian.
 * The cycle is the CPU's, but an `int` probe's is the chip's sample instant and an every:N
 * probe's its multiple of N, as in the events file (timers fire a few cycles late). */
#include <stdlib.h>
#include <string.h>
#include <simavr/avr_ioport.h>
#include <simavr/sim_cycle_timers.h>
#include <simavr/sim_io.h>
#include "harness.h"

#define MAX_PROBES 16
#define MAX_RANGES 32

enum { AT_RISE, AT_FALL, AT_EDGE, AT_INT, AT_EVERY, AT_CHANGE, AT_EXIT };

typedef struct probe_t {
	int moment;
	char port;
	unsigned pin, level;   /* pin moments: the pin's level as last notified */
	avr_cycle_count_t every;
	unsigned n;
	uint16_t addr[MAX_RANGES], len[MAX_RANGES];
	uint16_t size;   /* payload bytes */
	uint8_t id;
} probe_t;

static probe_t probes[MAX_PROBES];
static unsigned n_probes;
unsigned g_watch_n;   /* change: probes: the bytes watched, their values after the last */
uint16_t g_watch_addr[MAX_WATCH];   /* instruction, and the probe of each */
uint8_t g_watch_last[MAX_WATCH];
static probe_t *watch_probe[MAX_WATCH];
static FILE *out;

static void take(probe_t *p, avr_cycle_count_t c)
{
	if (!out)
		return;
	uint8_t head[9];
	head[0] = p->id;
	for (int i = 0; i < 8; i++)
		head[1 + i] = (uint8_t)(c >> (8 * i));
	fwrite(head, 1, sizeof head, out);
	for (unsigned r = 0; r < p->n; r++)
		fwrite(g_avr->data + p->addr[r], 1, p->len[r], out);
}

void probes_add(const char *spec)
{
	if (n_probes == MAX_PROBES)
		die_usage("at most %d --probe options", MAX_PROBES);
	probe_t *p = &probes[n_probes];
	p->id = (uint8_t)n_probes;
	const char *at = strchr(spec, '@');
	if (!at)
		die_usage("--probe %s: give MOMENT@ADDR+LEN[,ADDR+LEN...]", spec);
	size_t mlen = (size_t)(at - spec);
	char *end;
	if ((mlen == 7 && !strncmp(spec, "rise:", 5)) || (mlen == 7 && !strncmp(spec, "fall:", 5)) ||
	    (mlen == 7 && !strncmp(spec, "edge:", 5))) {
		p->moment = spec[0] == 'r' ? AT_RISE : spec[0] == 'f' ? AT_FALL : AT_EDGE;
		p->port = spec[5];
		p->pin = (unsigned)(spec[6] - '0');
		if (p->port < 'B' || p->port > 'D' || p->pin > 7)
			die_usage("--probe %s: a pin is B0..D7", spec);
	} else if (mlen == 3 && !strncmp(spec, "int", 3)) {
		p->moment = AT_INT;
	} else if (mlen == 4 && !strncmp(spec, "exit", 4)) {
		p->moment = AT_EXIT;
	} else if (mlen > 6 && !strncmp(spec, "every:", 6)) {
		p->moment = AT_EVERY;
		p->every = strtoull(spec + 6, &end, 0);
		if (end != at || p->every == 0)
			die_usage("--probe %s: every:CYCLES takes a positive number of cycles", spec);
	} else if (mlen > 7 && !strncmp(spec, "change:", 7)) {
		p->moment = AT_CHANGE;
		unsigned long a = strtoul(spec + 7, &end, 0);
		if (end != at || a >= 0x900)
			die_usage("--probe %s: change:ADDR takes a data-space address (0..0x8ff)", spec);
		g_watch_addr[g_watch_n] = (uint16_t)a;
		watch_probe[g_watch_n++] = p;
	} else {
		die_usage("--probe %s: the moment is rise:PN, fall:PN, edge:PN, int, every:CYCLES, "
				"change:ADDR or exit", spec);
	}
	const char *s = at + 1;
	unsigned total = 0;
	while (*s) {
		if (p->n == MAX_RANGES)
			die_usage("--probe %s: at most %d ranges", spec, MAX_RANGES);
		unsigned long a = strtoul(s, &end, 0);
		if (end == s || *end != '+')
			die_usage("--probe %s: a range is ADDR+LEN", spec);
		s = end + 1;
		unsigned long l = strtoul(s, &end, 0);
		if (end == s || (*end && *end != ','))
			die_usage("--probe %s: a range is ADDR+LEN", spec);
		/* the ATmega328P's data space: registers, I/O, 2 KB of SRAM up to 0x8ff */
		if (l == 0 || a + l > 0x900)
			die_usage("--probe %s: %#lx+%lu is outside the data space (0..0x8ff)", spec, a, l);
		p->addr[p->n] = (uint16_t)a;
		p->len[p->n++] = (uint16_t)l;
		total += l;
		s = *end ? end + 1 : end;
	}
	if (!p->n)
		die_usage("--probe %s: name at least one range", spec);
	if (total > 0xFFFF)
		die_usage("--probe %s: more than 65535 bytes", spec);
	p->size = (uint16_t)total;
	n_probes++;
}

static void pin_changed(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	probe_t *p = param;
	unsigned level = !!value;
	if (level == p->level)   /* simavr also notifies writes that leave the pin as it was */
		return;
	p->level = level;
	if (p->moment == AT_EDGE || (p->moment == AT_RISE) == level)
		take(p, g_avr->cycle);
}

static avr_cycle_count_t every_tick(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	probe_t *p = param;
	take(p, when);
	return when + p->every;
}

static void arm_timers(void)
{
	for (unsigned i = 0; i < n_probes; i++)
		if (probes[i].moment == AT_EVERY) {
			avr_cycle_count_t next = (g_avr->cycle / probes[i].every + 1) * probes[i].every;
			avr_cycle_timer_register(g_avr, next - g_avr->cycle, every_tick, &probes[i]);
		}
}

void probes_open(const char *path)
{
	if (!n_probes)
		return;
	if (!path)
		die_usage("--probe needs --probe-out FILE for its records");
	out = fopen(path, "wb");
	if (!out)
		die_usage("cannot write the probe file %s; check the directory exists", path);
	setvbuf(out, NULL, _IOFBF, 1 << 16);
	uint8_t head[8 + 2 * MAX_PROBES];
	memcpy(head, "RIGP", 4);
	head[4] = 1, head[5] = 0;
	head[6] = (uint8_t)n_probes, head[7] = 0;
	for (unsigned i = 0; i < n_probes; i++)
		head[8 + 2 * i] = (uint8_t)probes[i].size, head[9 + 2 * i] = probes[i].size >> 8;
	fwrite(head, 1, 8 + 2 * n_probes, out);
	for (unsigned i = 0; i < n_probes; i++) {
		probe_t *p = &probes[i];
		if (p->moment <= AT_EDGE)
			avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ(p->port),
					p->pin), pin_changed, p);
	}
	for (unsigned i = 0; i < g_watch_n; i++)
		g_watch_last[i] = g_avr->data[g_watch_addr[i]];
	arm_timers();
}

void probes_changed(unsigned i)
{
	g_watch_last[i] = g_avr->data[g_watch_addr[i]];
	take(watch_probe[i], g_avr->cycle);
}

void probes_int(avr_cycle_count_t at)
{
	for (unsigned i = 0; i < n_probes; i++)
		if (probes[i].moment == AT_INT)
			take(&probes[i], at);
}

void probes_avr_reset(void)
{
	arm_timers();   /* avr_reset() deleted them */
}

void probes_close(int clean)
{
	if (!out)
		return;
	if (clean)
		for (unsigned i = 0; i < n_probes; i++)
			if (probes[i].moment == AT_EXIT)
				take(&probes[i], g_avr->cycle);
	fclose(out);
	out = NULL;
}
