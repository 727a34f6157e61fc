/* rig-harness: runs an ATmega328P ELF at 16 MHz on simavr 1.6 with an emulated MPU6050 on its
 * TWI bus, UART0 bridged to TCP or a pty, in lockstep with a stimulus stream on stdin.
 * The command line, stream and events format are specified in docs/interfaces.md; where that
 * leaves a choice, the harness does this:
 * - U and F records take effect at the start of the next S record after them (sample k starts
 *   at cycle k*16000), so their timing depends on stream order only.
 * - After E the chip gets no more input: no new samples, no INT, during the drain.
 * - `int` events carry the chip's sample instant (exact multiples of its clock); `pin`, `reset`
 *   and `crash` the CPU cycle. `fault CYCLE ID VALUE` (numeric id). `reset 0 power-on` first.
 * - No TCP client yet and stdin reaches EOF: the (complete) stream runs without a client.
 * - SIGUSR1 is the reset button (external reset); SIGINT/SIGTERM end the run (EEPROM saved,
 *   exit 128+signal). Deterministic resets are fault records (faults.c).
 * - `tx CYCLE BYTES`: UART bytes handed to the client by that chip tick (after link faults),
 *   logged when it changed, so the host can place each frame in simulated time.
 * Corrections to simavr 1.6, so firmware sees the datasheet's ATmega328P: TWINT cleared by
 * writing 1, SLA+W status codes and the bus time TWBR sets, 9 SCL periods per byte (twi_fix.c);
 * the UART byte time follows U2X whenever it is set and counts 10 bits for 8N1 (uart.c). */
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <simavr/avr_eeprom.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_twi.h>
#include <simavr/sim_cycle_timers.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_core.h>
#include <simavr/sim_interrupts.h>
#include <simavr/sim_io.h>
#include "harness.h"

#define MCUSR_ADDR 0x54
#define EEPROM_SIZE 1024

avr_t *g_avr;
int g_exiting;
static const char *eeprom_path;
static unsigned drain_ms = 20;
/* --profile: cycles spent at each flash word (word address), written at exit for bench/profile.py */
#define PROFILE_WORDS 16384
static const char *profile_path;
static uint64_t *profile_cycles;
static avr_cycle_count_t profile_from;   /* --profile-from: count from this cycle on */
static avr_cycle_count_t profile_until = ~0ull;   /* --profile-until: and before this one */
int g_realtime;
double g_realtime_rate = 1.0; /* --clock-ppm: simulated seconds per wall second */
static volatile sig_atomic_t signalled, reset_button;
volatile sig_atomic_t g_attention;
static avr_cycle_count_t finished; /* cycle at which the drain ended */
static avr_cycle_count_t drain_end;

void die_usage(const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	fputs("rig-harness: ", stderr);
	vfprintf(stderr, fmt, ap);
	fputs("\n", stderr);
	va_end(ap);
	exit(EXIT_USAGE);
}

static void usage_error(const char *what)
{
	die_usage("%s; usage: rig-harness --elf FILE [--uart tcp:127.0.0.1:PORT | --uart pty] "
			"[--eeprom FILE] [--events FILE] [--mpu-addr 0x68|0x69] [--who-am-i 0x68] "
			"[--accel-factory X,Y,Z] [--realtime] [--clock-ppm PPM] [--drain-ms N] "
			"[--uart-flow] [--tx-bytes] [--probe MOMENT@ADDR+LEN,... --probe-out FILE] "
			"[--uno [--bootloader HEX]] [--flash FILE] [--blank] [--reset-on-open]", what);
}

/* --- EEPROM file -------------------------------------------------------------------------- */

static void eeprom_load(void)
{
	uint8_t ee[EEPROM_SIZE];
	FILE *f = fopen(eeprom_path, "rb");
	if (!f)
		return; /* first power-up: erased (or the ELF's .eeprom section) */
	size_t n = fread(ee, 1, sizeof(ee), f);
	fclose(f);
	avr_eeprom_desc_t d = { .ee = ee, .offset = 0, .size = n };
	avr_ioctl(g_avr, AVR_IOCTL_EEPROM_SET, &d); /* 1.6 returns -1 even on success */
}

static void eeprom_save(void)
{
	if (!eeprom_path)
		return;
	avr_eeprom_desc_t d = { .offset = 0, .size = EEPROM_SIZE };
	avr_ioctl(g_avr, AVR_IOCTL_EEPROM_GET, &d);
	if (!d.ee)
		return;
	char tmp[4096];
	snprintf(tmp, sizeof(tmp), "%s.tmp", eeprom_path);
	FILE *f = fopen(tmp, "wb");
	if (!f || fwrite(d.ee, 1, EEPROM_SIZE, f) != EEPROM_SIZE || fclose(f) || rename(tmp, eeprom_path))
		fprintf(stderr, "rig-harness: could not save the EEPROM to %s (%s)\n", eeprom_path,
				strerror(errno));
}

static void profile_save(void)
{
	if (!profile_cycles)
		return;
	FILE *f = fopen(profile_path, "w");
	if (!f) {
		fprintf(stderr, "rig-harness: could not write the profile %s (%s)\n", profile_path,
				strerror(errno));
		return;
	}
	for (unsigned w = 0; w < PROFILE_WORDS; w++)
		if (profile_cycles[w])
			fprintf(f, "%04x %llu\n", w * 2, (unsigned long long)profile_cycles[w]);
	fclose(f);
}

/* --- ending the run ---------------------------------------------------------------------- */

void harness_exit(int status)
{
	if (g_exiting)
		exit(status);
	g_exiting = 1;
	uart_flush_all(status < 128); /* a signal stops the run now, not when the client has read */
	uart_close();
	eeprom_save();
	boot_save_flash(g_avr);
	profile_save();
	probes_close(status == EXIT_OK);
	event("rxlost %llu", (unsigned long long)uart_rx_overruns());
	event("exit %llu %d", (unsigned long long)(finished ? finished : g_avr->cycle), status);
	events_close();
	exit(status);
}

static avr_cycle_count_t drain_done(avr_t *avr, avr_cycle_count_t when, void *p)
{
	(void)avr; (void)when; (void)p;
	finished = when;
	g_attention = 1;
	return 0;
}

void harness_begin_drain(avr_cycle_count_t at)
{
	drain_end = at + (avr_cycle_count_t)drain_ms * (CPU_HZ / 1000);
	avr_cycle_timer_register(g_avr, drain_end - g_avr->cycle, drain_done, NULL);
}

static void on_signal(int sig) { signalled = sig; g_attention = 1; }
static void on_reset_button(int sig) { (void)sig; reset_button = 1; g_attention = 1; }
void harness_press_reset(void) { reset_button = 1; g_attention = 1; }

void harness_check_signal(void)
{
	if (signalled)
		harness_exit(128 + signalled);
}

/* --- hooks into simavr ---------------------------------------------------------------------- */

uint64_t g_sleep_cycles; /* cycles the AVR slept so far: its CPU duty, measured from outside */

/* simavr jumps howlong + 1 cycles over a sleep */
static void noop_sleep(avr_t *avr, avr_cycle_count_t howlong) { (void)avr; g_sleep_cycles += howlong + 1; }

static avr_cycle_count_t reset_cycle;
static mpu6050_t mpu;

/* The chip's INT for its sample at `at`: the chip's clock, not instruction granular; and the
 * AVR's sleep so far (duty). */
static void mpu_int_asserted(void *param, avr_cycle_count_t at)
{
	(void)param;
	event("int %llu %llu", (unsigned long long)at, (unsigned long long)g_sleep_cycles);
	probes_int(at);
}

/* Every sample the chip latched and every register write the firmware made: the host reads
 * any firmware's output latency, configuration and offsets from these (rig.analysis.chip). */
static void mpu_sampled(void *param, avr_cycle_count_t at)
{
	(void)param;
	event("sample %llu", (unsigned long long)at);
}

static void mpu_register_written(void *param, avr_cycle_count_t at, uint8_t reg, uint8_t value)
{
	(void)param;
	event("reg %llu %u %u", (unsigned long long)at, reg, value);
}

/* Logs the cause one cycle after the reset: the watchdog sets WDRF in its own reset hook,
 * which simavr may call after ours. */
static avr_cycle_count_t log_reset(avr_t *avr, avr_cycle_count_t when, void *p)
{
	(void)when; (void)p;
	uint8_t mcusr = avr->data[MCUSR_ADDR];
	event("reset %llu %s", (unsigned long long)reset_cycle,
			mcusr & 0x08 ? "watchdog" : mcusr & 0x04 ? "brown-out" : "external");
	return 0;
}

/* avr_reset() deletes every cycle timer: this IO module's reset re-arms ours. */
static void on_reset(avr_io_t *io)
{
	(void)io;
	reset_cycle = g_avr->cycle;
	avr_cycle_timer_register(g_avr, 1, log_reset, NULL);
	mpu6050_avr_reset(&mpu);
	uart_avr_reset();
	probes_avr_reset();
	if (drain_end)
		avr_cycle_timer_register(g_avr, drain_end > g_avr->cycle ? drain_end - g_avr->cycle : 1,
				drain_done, NULL);
}

static avr_io_t reset_io = { .kind = "rig-reset", .reset = on_reset };

/* One step of the AVR: what simavr 1.6's avr_run() does for a core without gdb
 * (avr_callback_run_raw: an instruction, the cycle timers, a sleep to the next timer, the
 * interrupts), except that the cycle timers are processed only when the first one is due or
 * the AVR sleeps (it needs the time to the next). The library processes them after every
 * instruction, and that call and avr_run's indirect one were ~20 % of the harness's time at
 * 1 kHz. The timers are a list sorted by due cycle, so its head tells. A library hook that
 * replaced avr->run (the watchdog's reset) takes the step itself. A run's events, probes and
 * UART bytes are the same byte for byte as through avr_run(). */
static inline __attribute__((always_inline)) int step(avr_t *avr)
{
	if (avr->run != avr_callback_run_raw)
		return avr_run(avr);   /* the library's own step: the watchdog resets from there */
	avr_flashaddr_t new_pc = avr->pc;
	if (avr->state == cpu_Running)
		new_pc = avr_run_one(avr);
	avr_cycle_count_t sleep = 0;
	avr_cycle_timer_slot_p first = avr->cycle_timers.timer;
	if (avr->state == cpu_Sleeping || (first && first->when <= avr->cycle))
		sleep = avr_cycle_timer_process(avr);
	avr->pc = new_pc;
	if (avr->state == cpu_Sleeping) {
		if (!avr->sreg[S_I]) {
			avr->state = cpu_Done;   /* sleeping with interrupts off: halted */
			return avr->state;
		}
		avr->sleep(avr, sleep);
		avr->cycle += 1 + sleep;
	}
	if ((avr->state == cpu_Running || avr->state == cpu_Sleeping) && avr->interrupt_state)
		avr_service_interrupts(avr);
	return avr->state;
}

static void pin_hook(avr_irq_t *irq, uint32_t value, void *p)
{
	(void)irq; (void)p;
	static unsigned level; /* simavr also notifies writes that leave the pin unchanged */
	if (!!value == level)
		return;
	level = !!value;
	event("pin %llu %u", (unsigned long long)g_avr->cycle, level);
}

static void quiet_logger(avr_t *avr, const int level, const char *fmt, va_list ap)
{
	(void)avr;
	if (level <= LOG_WARNING)
		vfprintf(stderr, fmt, ap);
}

static void check_elf(const char *path)
{
	unsigned char h[20];
	int fd = open(path, O_RDONLY);
	if (fd < 0)
		die_usage("cannot open the firmware %s (%s); build it or pass the right --elf", path,
				strerror(errno));
	ssize_t n = read(fd, h, sizeof(h));
	close(fd);
	if (n < 20 || memcmp(h, "\177ELF", 4))
		die_usage("%s is not an ELF file; pass the firmware's .elf (not .hex)", path);
	if ((h[18] | h[19] << 8) != 83 /* EM_AVR */)
		die_usage("%s is an ELF for another machine, not AVR; build it with avr-gcc "
				"-mmcu=atmega328p", path);
}

int main(int argc, char **argv)
{
	/* stdout carries exactly one line (`uart ...`); anything simavr prints goes to stderr. */
	int out = dup(1);
	dup2(2, 1);
	FILE *announce = fdopen(out, "w");

	const char *elf = NULL, *uart_spec = "tcp:127.0.0.1:0", *events_path = NULL;
	const char *probe_path = NULL;
	mpu6050_config_t cfg = { .addr = MPU6050_I2C_ADDRESS, .who_am_i = MPU6050_WHO_AM_I_VALUE,
		.accel_factory = { -2408, 1046, 1241 } };
	static const struct option opts[] = {
		{ "elf", required_argument, 0, 'e' }, { "uart", required_argument, 0, 'u' },
		{ "eeprom", required_argument, 0, 'p' }, { "events", required_argument, 0, 'v' },
		{ "mpu-addr", required_argument, 0, 'a' }, { "who-am-i", required_argument, 0, 'w' },
		{ "accel-factory", required_argument, 0, 'f' }, { "realtime", no_argument, 0, 'r' },
		{ "drain-ms", required_argument, 0, 'd' }, { "profile", required_argument, 0, 'P' },
		{ "profile-from", required_argument, 0, 'F' },
		{ "profile-until", required_argument, 0, 'U' },
		{ "uart-flow", no_argument, 0, 'l' }, { "clock-ppm", required_argument, 0, 'c' },
		{ "probe", required_argument, 0, 'b' }, { "probe-out", required_argument, 0, 'o' },
		{ "uno", no_argument, 0, 'N' }, { "bootloader", required_argument, 0, 'L' },
		{ "flash", required_argument, 0, 'x' }, { "blank", no_argument, 0, 'B' },
		{ "reset-on-open", no_argument, 0, 'R' }, { "tx-bytes", no_argument, 0, 'T' },
		{ 0, 0, 0, 0 } };
	opterr = 0;
	int c;
	char *end;
	while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
		switch (c) {
		case 'e': elf = optarg; break;
		case 'u': uart_spec = optarg; break;
		case 'p': eeprom_path = optarg; break;
		case 'v': events_path = optarg; break;
		case 'r': g_realtime = 1; break;
		case 'l': g_uart_flow = 1; break;
		case 'T': g_tx_bytes = 1; break;
		case 'b': probes_add(optarg); break;
		case 'o': probe_path = optarg; break;
		case 'N': g_uno = 1; break;
		case 'L': g_bootloader = optarg; break;
		case 'x': g_flash_path = optarg; break;
		case 'B': g_blank = 1; break;
		case 'R': g_reset_on_open = 1; break;
		case 'c': {
			/* the chip's sample clock, fast by ppm: its samples pace the AVR's milliseconds
			 * (lockstep), so in real time the simulated clock runs that much faster */
			double ppm = strtod(optarg, &end);
			if (*end || !(ppm > -50000 && ppm < 50000))
				usage_error("--clock-ppm must be a number within +-50000");
			g_realtime_rate = 1.0 + ppm * 1e-6;
			break;
		}
		case 'F':
			profile_from = strtoull(optarg, &end, 10);
			if (*end)
				usage_error("--profile-from must be a cycle number");
			break;
		case 'U':
			profile_until = strtoull(optarg, &end, 10);
			if (*end)
				usage_error("--profile-until must be a cycle number");
			break;
		case 'P':
			profile_path = optarg;
			profile_cycles = calloc(PROFILE_WORDS, sizeof *profile_cycles);
			break;
		case 'a': {
			long a = strtol(optarg, &end, 0);
			if (*end || (a != MPU6050_I2C_ADDRESS && a != MPU6050_I2C_ADDRESS_AD0))
				usage_error("--mpu-addr must be 0x68 or 0x69");
			cfg.addr = a;
			break;
		}
		case 'w': {
			long w = strtol(optarg, &end, 0);
			if (*end || w < 0 || w > 255)
				usage_error("--who-am-i must be a byte, e.g. 0x68");
			cfg.who_am_i = w;
			break;
		}
		case 'f': {
			int x, y, z;
			char extra;
			if (sscanf(optarg, "%d,%d,%d%c", &x, &y, &z, &extra) != 3 || x < -32768 ||
					x > 32767 || y < -32768 || y > 32767 || z < -32768 || z > 32767)
				usage_error("--accel-factory must be three int16 register values X,Y,Z");
			cfg.accel_factory[0] = x, cfg.accel_factory[1] = y, cfg.accel_factory[2] = z;
			break;
		}
		case 'd': {
			long d = strtol(optarg, &end, 10);
			if (*end || d < 0 || d > 600000)
				usage_error("--drain-ms must be a number of milliseconds");
			drain_ms = d;
			break;
		}
		default: {
			char what[256];
			snprintf(what, sizeof(what), "unknown or incomplete option %s", argv[optind - 1]);
			usage_error(what);
		}
		}
	}
	if (optind < argc)
		usage_error("unexpected argument (options start with --)");
	/* the application: the ELF, none (--blank), or what the --flash file holds */
	if (elf && g_blank)
		usage_error("--elf and --blank exclude each other");
	if ((g_blank || g_bootloader || g_flash_path) && !g_uno)
		usage_error("--blank, --bootloader and --flash need --uno");
	if (!elf && !g_blank && !boot_flash_file_exists())
		usage_error("--elf FILE is required (or --uno with --blank or an existing --flash FILE)");
	if (g_uno && !g_bootloader)
		usage_error("--uno needs --bootloader HEX (Optiboot)");
	if (elf)
		check_elf(elf);

	avr_global_logger_set(quiet_logger);
	elf_firmware_t fw;
	memset(&fw, 0, sizeof(fw));
	if (elf && (elf_read_firmware(elf, &fw) != 0 || !fw.flash))
		die_usage("%s has no loadable AVR program; build it with avr-gcc -mmcu=atmega328p", elf);
	if (elf && g_uno && fw.flashsize > BOOT_START)
		die_usage("%s takes %u B of flash, past the %u B below Optiboot", elf, fw.flashsize,
				BOOT_START);
	strcpy(fw.mmcu, "atmega328p"); /* 1.6 clears the struct: the harness names the part */
	fw.frequency = CPU_HZ;
	g_avr = avr_make_mcu_by_name("atmega328p");
	avr_init(g_avr);
	if (elf) /* burned over an erased chip */
		avr_load_firmware(g_avr, &fw);
	else if (!g_blank)
		boot_load_flash_file(g_avr);
	if (g_uno)
		boot_install(g_avr);
	g_avr->frequency = CPU_HZ;
	g_avr->gdb_port = 0; /* a crash ends the run instead of waiting for a debugger */
	g_avr->sleep = noop_sleep; /* jump over sleep at once; --realtime paces per sample instead */
	g_avr->log = LOG_WARNING;
	if (eeprom_path)
		eeprom_load();

	avr_register_io(g_avr, &reset_io);
	twi_fix_attach(g_avr);
	avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 0), pin_hook, NULL);
	/* the Uno's wiring: the chip on TWI 0 (A4/A5), its INT on PD2 (INT0) */
	mpu6050_init(g_avr, &mpu, &cfg, &(mpu6050_world_t){ .input = stim_chip_input,
			.ticked = stim_chip_ticked, .int_asserted = mpu_int_asserted,
			.sampled = mpu_sampled, .register_written = mpu_register_written });
	mpu6050_attach(g_avr, &mpu, AVR_IOCTL_TWI_GETIRQ(0),
			avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 2));
	faults_attach(&mpu);
	uart_attach(g_avr);
	if (events_path)
		events_open(events_path);
	probes_open(probe_path);

	struct sigaction sa = { .sa_handler = on_signal };
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	struct sigaction sb = { .sa_handler = on_reset_button, .sa_flags = SA_RESTART };
	sigaction(SIGUSR1, &sb, NULL); /* the reset button: an external reset */
	signal(SIGPIPE, SIG_IGN);

	uart_open(uart_spec, announce);
	if (g_reset_on_open && uart_pty_name())
		boot_watch_open(uart_pty_name());
	uart_wait_client();
	boot_client_connected(g_avr);
	event("reset 0 power-on");
	mpu6050_start(&mpu);

	avr_t *avr = g_avr;
	for (;;) {
		int state;
		if (!profile_cycles && !g_uno) {
			/* the common run: nothing to do per instruction but the step and the watches */
			do {
				state = step(avr);
				probes_watch(avr);
			} while (state < cpu_Done && !g_attention);
		} else {
			/* a profile counts the cycles of each instruction (and of the interrupt entry it
			 * may be followed by) at its address; sleeps are counted at the sleep */
			avr_flashaddr_t pc = avr->pc;
			avr_cycle_count_t c0 = avr->cycle;
			state = step(avr);   /* one instruction (or a sleep up to the next timer) */
			probes_watch(avr);
			if (avr->pc == BOOT_START && g_uno)
				boot_entered(avr, pc);
			if (profile_cycles && pc / 2 < PROFILE_WORDS && c0 >= profile_from &&
					c0 < profile_until)
				profile_cycles[pc / 2] += avr->cycle - c0;
		}
		if (state == cpu_Crashed || state == cpu_Done) {
			fprintf(stderr, "rig-harness: the firmware %s at PC 0x%04x (cycle %llu)\n",
					state == cpu_Crashed ? "crashed" : "halted (sleep with interrupts off)",
					avr->pc, (unsigned long long)avr->cycle);
			event("crash %llu 0x%04x", (unsigned long long)avr->cycle, avr->pc);
			harness_exit(EXIT_CRASH);
		}
		if (!g_attention)
			continue;
		g_attention = 0;
		if (finished)
			harness_exit(EXIT_OK);
		harness_check_signal();
		faults_poll();
		if (reset_button) { /* here, between instructions: never inside a cycle timer */
			reset_button = 0;
			uint8_t flags = avr->data[MCUSR_ADDR]; /* kept until software clears them */
			avr_reset(avr);
			avr->data[MCUSR_ADDR] |= flags | 0x02; /* EXTRF */
		}
	}
}
