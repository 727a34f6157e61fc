/* The stimulus stream on stdin (docs/interfaces.md): header, then S/U/F/E records. Records are
 * consumed only when the chip needs its next sample, so the simulated time at which a U or F
 * record takes effect depends on stream order alone, never on how fast the host writes. The
 * chip's world (mpu6050_world_t) is here too: its input and the pacing of its clock. */
#include <errno.h>
#include <poll.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include "harness.h"

#define BUFSZ (256 * 1024)

static uint8_t buf[BUFSZ];
static size_t rd, wr;      /* unparsed bytes are buf[rd..wr) */
static int eof, ended, header_ok;
static uint64_t consumed;  /* stream offset of buf[rd], for error messages */
static uint64_t samples;   /* S records consumed */

int stim_eof(void) { return eof; }
/* Room to read into: free space at the end, or a consumed half at the start to move over. The
 * host is usually ahead, so the buffer is full most of the time: moving the unparsed bytes down
 * for every few consumed would copy the whole buffer at each poll (it was 13 % of the
 * harness's instructions at 1 kHz). */
int stim_wants_input(void) { return !eof && (wr < BUFSZ || rd >= BUFSZ / 2); }
int stim_ended(void) { return ended; }

static void read_stdin(void)
{
	if (rd == wr)
		rd = wr = 0;
	else if (wr == BUFSZ) {
		memmove(buf, buf + rd, wr - rd);
		wr -= rd;
		rd = 0;
	}
	ssize_t n = read(0, buf + wr, BUFSZ - wr);
	if (n > 0)
		wr += n;
	else if (n == 0 || (errno != EAGAIN && errno != EINTR))
		eof = 1;
}

void stim_poll(int timeout_ms)
{
	struct pollfd p[3];
	int n = 0, in = -1, u = -1, b = -1;
	if (stim_wants_input()) {
		in = n;
		p[n++] = (struct pollfd){ 0, POLLIN, 0 };
	}
	if (uart_fd() >= 0) {
		u = n;
		p[n++] = (struct pollfd){ uart_fd(), POLLIN | (uart_want_write() ? POLLOUT : 0), 0 };
	}
	if (boot_fd() >= 0) {
		b = n;
		p[n++] = (struct pollfd){ boot_fd(), POLLIN, 0 };
	}
	if (poll(p, n, timeout_ms) <= 0)
		return;
	if (b >= 0 && p[b].revents)
		boot_service();
	if (in >= 0 && (p[in].revents & (POLLIN | POLLHUP | POLLERR)))
		read_stdin();
	if (u >= 0 && p[u].revents)
		uart_service(p[u].revents & (POLLIN | POLLHUP | POLLERR), p[u].revents & POLLOUT);
}

/* Makes n unparsed bytes available, blocking for the host; exit 3 if the stream ends first. */
static const uint8_t *need(size_t n)
{
	while (wr - rd < n) {
		if (eof) {
			fprintf(stderr, "rig-harness: the stimulus stream on stdin ended without an E record "
					"(after %llu samples, %llu bytes); end it with E\n",
					(unsigned long long)samples, (unsigned long long)(consumed + (wr - rd)));
			harness_exit(EXIT_STREAM);
		}
		if (wr == BUFSZ && rd) {
			memmove(buf, buf + rd, wr - rd);
			wr -= rd;
			rd = 0;
		}
		stim_poll(-1);
		harness_check_signal();
	}
	return buf + rd;
}

static void take(size_t n)
{
	rd += n;
	consumed += n;
}

static void bad_stream(const char *what)
{
	fprintf(stderr, "rig-harness: the stimulus on stdin %s at byte %llu; send a RIGS v1 stream "
			"(docs/interfaces.md)\n", what, (unsigned long long)consumed);
	harness_exit(EXIT_USAGE);
}

static void check_header(void)
{
	const uint8_t *h = need(8);
	if (memcmp(h, "RIGS", 4))
		bad_stream("does not start with the RIGS header");
	if (h[4] != 1 || h[5] != 0 || h[6] != 0 || h[7] != 0)
		bad_stream("has an unsupported version or flags");
	take(8);
	header_ok = 1;
}

int stim_next_sample(mpu6050_input_t *s, uint64_t at)
{
	if (!header_ok)
		check_header();
	while (!ended) {
		uint8_t type = need(1)[0];
		switch (type) {
		case 'S':
			memcpy(s, need(57) + 1, 56); /* 7 little-endian float64 (x86-64 host) */
			take(57);
			samples++;
			return 1;
		case 'U': {
			const uint8_t *p = need(3);
			size_t n = p[1] | (size_t)p[2] << 8;
			p = need(3 + n);
			uart_queue_rx(p + 3, n);
			take(3 + n);
			break;
		}
		case 'F': {
			const uint8_t *p = need(10);
			double v;
			memcpy(&v, p + 2, 8);
			if (!faults_apply(p[1], v, at))
				bad_stream("has an unknown fault id or a value out of its range");
			take(10);
			break;
		}
		case 'E':
			take(1);
			ended = 1;
			break;
		default:
			bad_stream("has an unknown record type");
		}
	}
	return 0;
}

static double wall_now(clockid_t c)
{
	struct timespec ts;
	clock_gettime(c, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* True at most once per wall-clock millisecond: the rate limiter of I/O polling. */
static int wall_tick(void)
{
	static double last;
	double now = wall_now(CLOCK_MONOTONIC_COARSE); /* vDSO: cheap enough for every tick */
	if (now - last < 1e-3)
		return 0;
	last = now;
	return 1;
}

/* --realtime: sleeps, servicing the UART, while simulated time is ahead of wall time. */
static void pace_realtime(void)
{
	static double start = -1;
	if (start < 0)
		start = wall_now(CLOCK_MONOTONIC) - (double)g_avr->cycle / CPU_HZ / g_realtime_rate;
	for (;;) {
		double ahead = start + (double)g_avr->cycle / CPU_HZ / g_realtime_rate -
			       wall_now(CLOCK_MONOTONIC);
		if (ahead <= 0) { /* behind: the host's bytes (and opens) are still read on time */
			if (wall_tick())
				stim_poll(0);
			return;
		}
		uart_service(0, 1);
		stim_poll((int)(ahead * 1000) + 1);
	}
}

int stim_chip_input(void *param, avr_cycle_count_t at, mpu6050_input_t *in)
{
	(void)param;
	if (!stim_next_sample(in, at)) {
		harness_begin_drain(at); /* `E`: the chip has no more input */
		return 0;
	}
	faults_physical(in);
	return 1;
}

void stim_chip_ticked(void *param, avr_cycle_count_t at)
{
	(void)param;
	uart_log_tx(at);
	if (g_realtime)
		pace_realtime();
	else if (wall_tick())
		stim_poll(0);
}
