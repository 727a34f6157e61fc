#define _GNU_SOURCE /* accept4 */
/* UART0 bridge: firmware output is buffered and written in chunks; host input (TCP/pty client
 * and stimulus `U` records) is queued and arrives at line rate, as on a wire (see feed_timer).
 * Everything runs on the simulation thread. */
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <pty.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_core.h>
#include <simavr/sim_io.h>
#include "harness.h"

DEFINE_FIFO(uint16_t, uart_fifo); /* accessors for simavr's RX FIFO, declared in avr_uart.h */

#define CHUNK 4096            /* write once this much is pending */
#define BACKPRESSURE (64 << 10) /* block the simulation if a TCP client lags this far */

typedef struct bytebuf_t {
	uint8_t *d;
	size_t off, len, cap; /* valid bytes are d[off..len) */
} bytebuf_t;

static void buf_push(bytebuf_t *b, const uint8_t *p, size_t n)
{
	if (b->off && b->off == b->len)
		b->off = b->len = 0;
	if (b->len + n > b->cap) {
		if (b->off) { /* compact before growing */
			memmove(b->d, b->d + b->off, b->len - b->off);
			b->len -= b->off;
			b->off = 0;
		}
		while (b->len + n > b->cap)
			b->cap = b->cap ? b->cap * 2 : 8192;
		b->d = realloc(b->d, b->cap);
		if (!b->d) {
			fprintf(stderr, "rig-harness: out of memory for UART buffers\n");
			exit(EXIT_CRASH);
		}
	}
	memcpy(b->d + b->len, p, n);
	b->len += n;
}

static size_t buf_size(const bytebuf_t *b) { return b->len - b->off; }

static enum { MODE_TCP, MODE_PTY } mode;
static int listen_fd = -1;
static int client_fd = -1; /* TCP client or pty master; -1: output is discarded */
static int pty_slave = -1; /* held open so the master never sees a hangup */
static bytebuf_t out, rx;
static char pty_name[128];
static avr_uart_t *uart;
static avr_irq_t *rx_irq;

/* In real time a client's bytes reach the board no sooner, in simulated time, than they came
 * after the last thing the host had from it (the board's last write, or the open of the port),
 * in wall time: a harness that runs slow (a loaded host) holds them until then, so the board
 * sees the host's pauses as the host made them (avrdude's syncs 0.25 s apart must not both land
 * in Optiboot's LED flashes, where the USART's three bytes overrun) and a reply's turnaround as
 * it was (not the harness's lag, which would pass Optiboot's 1 s watchdog). Stimulus `U` bytes
 * are due at once: the stream places them. */
static double anchor_wall;          /* wall time of the board's last write or the open */
static avr_cycle_count_t anchor_at; /* its cycle */

static double wall_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void anchor(void)
{
	anchor_wall = wall_s();
	anchor_at = g_avr->cycle;
}

/* The cycle a client byte read now is due at (0: at once, not in real time). */
static avr_cycle_count_t client_due(void)
{
	if (!g_realtime || !anchor_wall)
		return 0;
	return anchor_at + (avr_cycle_count_t)((wall_s() - anchor_wall) * g_realtime_rate * CPU_HZ);
}

static void set_nonblock(int fd) { fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK); }

void uart_open(const char *spec, FILE *announce)
{
	if (!strcmp(spec, "pty")) {
		char *name = pty_name;
		int m, s;
		if (openpty(&m, &s, name, NULL, NULL) < 0)
			die_usage("cannot create a pty (%s); use --uart tcp:127.0.0.1:0", strerror(errno));
		struct termios tio;
		tcgetattr(s, &tio);
		cfmakeraw(&tio);
		tcsetattr(s, TCSANOW, &tio);
		set_nonblock(m);
		mode = MODE_PTY;
		client_fd = m;
		pty_slave = s;
		fprintf(announce, "uart %s\n", name);
		fflush(announce);
		return;
	}
	char host[64];
	unsigned port;
	if (sscanf(spec, "tcp:%63[^:]:%u", host, &port) != 2 || port > 65535)
		die_usage("--uart %s is not tcp:HOST:PORT or pty; use e.g. --uart tcp:127.0.0.1:0", spec);
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_port = htons(port) };
	if (inet_pton(AF_INET, host, &sa.sin_addr) != 1)
		die_usage("--uart host %s is not an IPv4 address; use 127.0.0.1", host);
	listen_fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
	int one = 1;
	setsockopt(listen_fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
	if (bind(listen_fd, (struct sockaddr *)&sa, sizeof(sa)) < 0 || listen(listen_fd, 1) < 0)
		die_usage("cannot listen on %s:%u (%s); use port 0 to pick a free one", host, port,
				strerror(errno));
	socklen_t sl = sizeof(sa);
	getsockname(listen_fd, (struct sockaddr *)&sa, &sl);
	mode = MODE_TCP;
	fprintf(announce, "uart socket://%s:%u\n", host, ntohs(sa.sin_port));
	fflush(announce);
}

void uart_wait_client(void)
{
	if (listen_fd < 0)
		return;
	/* While no client is connected, keep reading stdin: a complete stream that ends (EOF)
	 * before anyone connects runs without a UART client, its output discarded. */
	for (;;) {
		struct pollfd p[2] = { { listen_fd, POLLIN, 0 }, { 0, POLLIN, 0 } };
		int n = poll(p, stim_wants_input() ? 2 : 1, -1);
		harness_check_signal();
		if (n < 0 && errno == EINTR)
			continue;
		if (p[0].revents & POLLIN) {
			client_fd = accept4(listen_fd, NULL, NULL, SOCK_CLOEXEC | SOCK_NONBLOCK);
			if (client_fd >= 0)
				break;
		}
		if (p[1].revents & (POLLIN | POLLHUP | POLLERR)) {
			stim_poll(0);
			if (stim_eof())
				break;
		}
	}
	/* One client per run: stop listening so the port is released at once. */
	close(listen_fd);
	listen_fd = -1;
	if (client_fd >= 0) {
		int one = 1, sndbuf = BACKPRESSURE; /* bounded: a lagging client holds the run soon */
		setsockopt(client_fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
		setsockopt(client_fd, SOL_SOCKET, SO_SNDBUF, &sndbuf, sizeof(sndbuf));
	}
}

static void client_lost(void)
{
	close(client_fd);
	client_fd = -1;
	out.off = out.len = 0;
	if (!stim_ended() && !g_exiting) {
		fprintf(stderr, "rig-harness: the UART client disconnected before the stimulus ended\n");
		harness_exit(EXIT_CLIENT);
	}
}

static void try_write(void)
{
	while (client_fd >= 0 && buf_size(&out)) {
		ssize_t n = mode == MODE_TCP
			? send(client_fd, out.d + out.off, buf_size(&out), MSG_NOSIGNAL)
			: write(client_fd, out.d + out.off, buf_size(&out));
		if (n > 0) {
			out.off += n;
			anchor();
			continue;
		}
		if (n < 0 && (errno == EAGAIN || errno == EINTR))
			break;
		client_lost();
	}
	if (buf_size(&out) < BACKPRESSURE)
		return;
	if (mode == MODE_PTY) { /* nobody is reading the pty: drop, like an unplugged cable */
		out.off = out.len = 0;
		return;
	}
	/* A lagging TCP client: wait for it rather than grow without bound. */
	while (client_fd >= 0 && buf_size(&out) > BACKPRESSURE / 4) {
		struct pollfd p = { client_fd, POLLOUT, 0 };
		poll(&p, 1, -1);
		harness_check_signal();
		ssize_t n = send(client_fd, out.d + out.off, buf_size(&out), MSG_NOSIGNAL);
		if (n > 0)
			out.off += n;
		else if (n < 0 && errno != EAGAIN && errno != EINTR)
			client_lost();
	}
}

static uint64_t tx_total, tx_logged; /* bytes handed to the client, after the link faults */

static void out_push(const uint8_t *p, size_t n)
{
	for (size_t i = 0; i < n; i++) {
		buf_push(&out, p + i, 1);
		if (buf_size(&out) % CHUNK == 0) /* once per chunk, also while the client lags */
			try_write();
	}
	tx_total += n;
}

int g_tx_bytes;

/* --usb-bridge: the Uno's 16U2 (Arduino-usbserial) between UART0 and the host. Its loop sends
 * what its UART gave it up to the host when more than 96 of its 128 bytes wait, or else at its
 * flush timer, Timer0's overflow every 4.096 ms (256 x 256 cycles at 16 MHz), free running;
 * a burst goes up in 64 B bulk packets at once (full-speed USB carries them within the frame,
 * ten times faster than the UART fills them). So a reply may wait up to 4.1 ms and the host
 * gets the board's bytes in bursts, as from a Uno; here in simulated time. */
int g_usb_bridge;
#define USB_FLUSH_CYCLES 65536u
#define USB_NEARLY_FULL 96
static bytebuf_t usb; /* the 16U2's buffer of the board's bytes, not yet sent up */

static void usb_flush(avr_cycle_count_t at)
{
	if (!buf_size(&usb))
		return;
	event("usb %llu %zu", (unsigned long long)at, buf_size(&usb));
	out_push(usb.d + usb.off, buf_size(&usb));
	usb.off = usb.len = 0;
	try_write(); /* the host has them now */
}

static avr_cycle_count_t usb_timer(avr_t *avr, avr_cycle_count_t when, void *p)
{
	(void)avr; (void)p;
	usb_flush(when);
	return when + USB_FLUSH_CYCLES;
}

/* The 16U2 runs on: its timer keeps its phase across the ATmega's resets (which delete the
 * cycle timers). */
static void usb_arm(void)
{
	if (g_usb_bridge)
		avr_cycle_timer_register(g_avr, USB_FLUSH_CYCLES - g_avr->cycle % USB_FLUSH_CYCLES,
				usb_timer, NULL);
}

/* simavr raises OUTPUT at the UDR write and holds UDRE for a byte time after it: the byte's
 * stop bit ends then, which `txb WRITE END` logs with --tx-bytes (the end of each output line or frame) */
static void out_hook(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq; (void)param;
	uint8_t b = value;
	if (client_fd >= 0 && faults_tx(&b)) {
		if (!g_usb_bridge)
			out_push(&b, 1);
		else {
			buf_push(&usb, &b, 1);
			if (buf_size(&usb) > USB_NEARLY_FULL)
				usb_flush(g_avr->cycle);
		}
		if (g_tx_bytes)
			event("txb %llu %llu", (unsigned long long)g_avr->cycle,
					(unsigned long long)(g_avr->cycle + uart->cycles_per_byte));
	}
}

void uart_inject_tx(const uint8_t *p, size_t n)
{
	if (client_fd >= 0)
		out_push(p, n);
}

/* The host can place each frame in simulated time: the byte count at each tick. */
void uart_log_tx(avr_cycle_count_t at)
{
	if (tx_total == tx_logged)
		return;
	tx_logged = tx_total;
	event("tx %llu %llu", (unsigned long long)at, (unsigned long long)tx_total);
}

#define FEED_CYCLES 4000 /* until the firmware has set the baud rate */

/* Client reads queued for the board, each with the cycle its bytes are due at. */
typedef struct rx_mark_t {
	uint64_t end; /* rx bytes ever queued up to the end of this read */
	avr_cycle_count_t due;
} rx_mark_t;
static rx_mark_t *marks;
static size_t marks_head, marks_len, marks_cap;
static uint64_t rx_queued, rx_taken; /* bytes ever queued, ever fed (or dropped) */

static void mark_push(avr_cycle_count_t due)
{
	if (marks_head == marks_len)
		marks_head = marks_len = 0;
	if (marks_len == marks_cap) {
		marks_cap = marks_cap ? marks_cap * 2 : 64;
		marks = realloc(marks, marks_cap * sizeof(*marks));
		if (!marks) {
			fprintf(stderr, "rig-harness: out of memory for UART buffers\n");
			exit(EXIT_CRASH);
		}
	}
	marks[marks_len++] = (rx_mark_t){ rx_queued, due };
}

/* The cycle the next queued byte is due at (0: at once). */
static avr_cycle_count_t rx_due(void)
{
	while (marks_head < marks_len && marks[marks_head].end <= rx_taken)
		marks_head++;
	return marks_head < marks_len ? marks[marks_head].due : 0;
}

static uint64_t rx_overruns; /* bytes the firmware did not read in time: lost as on the chip */
int g_uart_flow;

/* One byte per byte time while bytes are queued. The USART holds three (its two-level receive
 * FIFO and the shift register; simavr counts a byte from its arrival, and shows it in UDR a
 * byte time later): a fourth is lost, as in the data overrun (DOR) of the hardware. A firmware
 * that stops reading loses what comes meanwhile; it is not held for it (with --uart-flow it is,
 * as if the line had flow control: for test programs that read by polling between long
 * computations). Bytes queued while the receiver is off wait for it (a host sends once the
 * board is up). */
static avr_cycle_count_t feed_timer(avr_t *avr, avr_cycle_count_t when, void *p)
{
	(void)p;
	if (!buf_size(&rx))
		return 0;
	avr_cycle_count_t due = rx_due();
	if (due > when)
		return due;
	int room = uart_fifo_get_read_size(&uart->input) < 3;
	if (avr_regbit_get(avr, uart->rxen) && (room || !g_uart_flow)) {
		uint8_t b = rx.d[rx.off++];
		rx_taken++;
		if (room)
			avr_raise_irq(rx_irq, b);
		else
			rx_overruns++;
	}
	return when + (uart->cycles_per_byte ? uart->cycles_per_byte : FEED_CYCLES);
}

uint64_t uart_rx_overruns(void) { return rx_overruns; }

void uart_avr_reset(void)
{
	usb_arm();
	if (buf_size(&rx))
		avr_cycle_timer_register(g_avr, FEED_CYCLES, feed_timer, NULL);
}

static void queue_rx_due(const uint8_t *data, size_t n, avr_cycle_count_t due)
{
	int idle = !buf_size(&rx);
	buf_push(&rx, data, n);
	rx_queued += n;
	if (due)
		mark_push(due);
	if (idle)
		avr_cycle_timer_register(g_avr, 1, feed_timer, NULL);
}

void uart_queue_rx(const uint8_t *data, size_t n) { queue_rx_due(data, n, 0); }

/* UART0 byte time, as the hardware has it: simavr 1.6 computes it only when UBRR is written
 * (missing a later U2X or frame format change) and always counts a parity bit (11 bits for
 * 8N1). The harness recomputes it after any write to UCSR0A/B/C or UBRR0L/H. */
enum { UCSR0A_ADDR = 0xC0, UCSR0B_ADDR, UCSR0C_ADDR, UBRR0L_ADDR = 0xC4, UBRR0H_ADDR };
static const uint8_t timing_regs[] = { UCSR0A_ADDR, UCSR0B_ADDR, UCSR0C_ADDR, UBRR0L_ADDR,
	UBRR0H_ADDR };
static uint8_t store_self[5]; /* no simavr handler on that register: the hook stores values */

static void timing_write(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
	if (store_self[(uintptr_t)param])
		avr_core_watch_write(avr, addr, v);
	uint8_t a = avr->data[UCSR0A_ADDR], b = avr->data[UCSR0B_ADDR], c = avr->data[UCSR0C_ADDR];
	static const uint8_t databits[8] = { 5, 6, 7, 8, 8, 8, 8, 9 };
	unsigned ubrr = (avr->data[UBRR0H_ADDR] & 0x0F) << 8 | avr->data[UBRR0L_ADDR];
	unsigned bits = 1 + databits[((c >> 1) & 3) | (b & 0x04)] /* UCSZ0[2:0] */
		+ ((c & 0x30) != 0) /* UPM0: parity */ + 1 + ((c >> 3) & 1) /* USBS0 */;
	uart->cycles_per_byte = (ubrr + 1) * ((a & 0x02) ? 8 : 16) /* U2X0 */ * bits;
}

void uart_attach(avr_t *avr)
{

	uint32_t flags = 0; /* no stdio echo, no usleep on polled RX */
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	for (avr_io_t *io = avr->io_port; io; io = io->next)
		if (!strcmp(io->kind, "uart") && ((avr_uart_t *)io)->name == '0')
			uart = (avr_uart_t *)io;
	for (uintptr_t i = 0; i < sizeof(timing_regs); i++) {
		store_self[i] = !avr->io[AVR_DATA_TO_IO(timing_regs[i])].w.c;
		avr_register_io_write(avr, timing_regs[i], timing_write, (void *)i);
	}
	usb_arm();
	rx_irq = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
			out_hook, NULL);
}

int uart_fd(void) { return client_fd; }
const char *uart_pty_name(void) { return mode == MODE_PTY ? pty_name : NULL; }

/* The host opened the port, which resets the board: what the board sent to nobody is not in the
 * new session, and what the host sent before (waiting for a receiver that an idle bootloader or
 * a blank board never enabled) went into a USART that the reset cleared. */
void uart_host_opened(void)
{
	out.off = out.len = 0;
	usb.off = usb.len = 0;
	rx_taken += buf_size(&rx);
	rx.off = rx.len = 0;
	anchor();
	if (pty_slave >= 0)
		tcflush(pty_slave, TCIFLUSH);
}
int uart_want_write(void) { return client_fd >= 0 && buf_size(&out) > 0; }

void uart_service(int readable, int writable)
{
	if (readable && client_fd >= 0) {
		uint8_t tmp[4096];
		ssize_t n = read(client_fd, tmp, sizeof(tmp));
		if (n > 0)
			queue_rx_due(tmp, n, client_due());
		else if (mode == MODE_TCP && (n == 0 || (errno != EAGAIN && errno != EINTR)))
			client_lost();
	}
	if (writable || buf_size(&out) >= CHUNK)
		try_write();
}

/* At exit. A TCP client is owed all the output, as while the run held for it: it is waited for
 * however slowly it reads, until it has everything or disconnects. (Giving up after a second
 * without room cut the output of a reader that was only slow: the socket shows room only once
 * a third of its send buffer is free.) Not after a signal, nor for a pty nobody reads: a second
 * without room drops the rest. */
void uart_flush_all(int wait_client)
{
	int timeout_ms = mode == MODE_TCP && wait_client ? -1 : 1000;
	usb_flush(g_avr->cycle); /* within its next 4 ms, the 16U2 would have */
	while (client_fd >= 0 && buf_size(&out)) {
		struct pollfd p = { client_fd, POLLOUT, 0 };
		if (poll(&p, 1, timeout_ms) <= 0) /* no room in time, or a signal: stop */
			break;
		try_write();
	}
}

void uart_close(void)
{
	/* Closing a pty master discards what its reader has not read yet: give it a moment
	 * (first for the kernel to move the last write into the slave's queue). */
	if (pty_slave >= 0)
		usleep(20000);
	for (int i = 0; pty_slave >= 0 && i < 100; i++) {
		int pending = 0;
		if (ioctl(pty_slave, TIOCINQ, &pending) < 0 || !pending)
			break;
		usleep(10000);
	}
	if (client_fd >= 0) {
		if (mode == MODE_TCP)
			shutdown(client_fd, SHUT_WR);
		close(client_fd);
	}
	if (pty_slave >= 0)
		close(pty_slave);
	if (listen_fd >= 0)
		close(listen_fd);
	client_fd = pty_slave = listen_fd = -1;
}
