/* A real Uno's boot path (docs/interfaces.md, "The Uno's boot path"):
 * - --uno: Optiboot (an Intel HEX, --bootloader) in the boot section, the top 512 B, and the
 *   reset vector there (BOOTRST): the Uno's fuses (low 0xFF, high 0xDE, extended 0xFD).
 *   simavr 1.6 carries out SPM itself (page erase, page buffer fill, page write, RWW enable),
 *   at once; the harness gives an erase and a write their time on silicon (spm_timed).
 * - --flash FILE: the whole 32 KB flash kept in FILE like the EEPROM: loaded at power-on,
 *   saved at exit, so a unit flashed through Optiboot stays flashed across power cycles.
 * - --reset-on-open: the host's open of the port is an external reset, as the Uno's 16U2
 *   pulses RESET through a capacitor when DTR is asserted. A pty carries no DTR (its modem
 *   control ioctls fail), so its opening is watched instead (inotify IN_OPEN on the slave);
 *   on TCP, the connection is the open and the run starts from that reset.
 * - --flash-worn ADDR: the page holding ADDR no longer takes a write, as a worn chip's: each
 *   page write leaves the first bit it should program (clear) erased, so avrdude's verify
 *   finds it. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/inotify.h>
#include <unistd.h>
#include <simavr/avr_flash.h>
#include <simavr/sim_cycle_timers.h>
#include "harness.h"

#define MCUSR_ADDR 0x54
#define EXTRF 0x02

int g_uno;
const char *g_bootloader;
const char *g_flash_path;
int g_blank;
int g_reset_on_open;
long g_flash_worn = -1;
static int watch_fd = -1;

int boot_flash_file_exists(void)
{
	return g_flash_path && access(g_flash_path, F_OK) == 0;
}

void boot_load_flash_file(avr_t *avr)
{
	FILE *f = fopen(g_flash_path, "rb");
	if (!f)
		die_usage("cannot read the flash file %s (%s)", g_flash_path, strerror(errno));
	size_t n = fread(avr->flash, 1, FLASH_BYTES, f);
	fclose(f);
	if (n != FLASH_BYTES)
		die_usage("the flash file %s holds %zu B, not the ATmega328P's %u; delete it to start "
				"from --elf or --blank", g_flash_path, n, FLASH_BYTES);
}

/* Intel HEX into flash: data records (00) within [lo, hi), with extended segment (02) and
 * linear (04) addresses; start addresses (03, 05) ignored. simavr 1.6's reader rejects the 03
 * record that Optiboot's HEX carries. Returns 0 and the address span, or -1 with *why. */
static int load_hex(const char *path, uint8_t *flash, uint32_t lo, uint32_t hi, uint32_t span[2],
		const char **why)
{
	FILE *f = fopen(path, "r");
	if (!f) {
		*why = strerror(errno);
		return -1;
	}
	char line[600];
	uint32_t base = 0;
	span[0] = hi, span[1] = lo;
	int done = 0;
	*why = "no end-of-file record";
	while (!done && fgets(line, sizeof(line), f)) {
		uint8_t rec[256 + 5];
		size_t len = strcspn(line, "\r\n");
		if (!len)
			continue;
		if (line[0] != ':' || len % 2 == 0 || len < 11 || (len - 1) / 2 > sizeof(rec)) {
			*why = "a line that is not an Intel HEX record";
			break;
		}
		uint8_t sum = 0;
		size_t n = (len - 1) / 2, i;
		for (i = 0; i < n; i++) {
			unsigned v;
			if (sscanf(line + 1 + 2 * i, "%2x", &v) != 1)
				break;
			rec[i] = v;
			sum += v;
		}
		if (i < n || rec[0] + 5u != n || sum) {
			*why = "a record with a bad length or checksum";
			break;
		}
		uint32_t addr = base + (rec[1] << 8 | rec[2]);
		switch (rec[3]) {
		case 0x00:
			if (addr < lo || addr + rec[0] > hi) {
				*why = "data outside the boot section";
				fclose(f);
				return -1;
			}
			memcpy(flash + addr, rec + 4, rec[0]);
			if (addr < span[0])
				span[0] = addr;
			if (addr + rec[0] > span[1])
				span[1] = addr + rec[0];
			continue;
		case 0x01: done = 1; continue;
		case 0x02: base = (rec[4] << 8 | rec[5]) << 4; continue;
		case 0x04: base = (uint32_t)(rec[4] << 8 | rec[5]) << 16; continue;
		default: continue;
		}
	}
	fclose(f);
	return done ? 0 : -1;
}

/* A page erase or write keeps SPMEN (Optiboot polls it) and RWWSB set for tWD_FLASH, the
 * datasheet's 4.5 ms at most (avrdude's max_write_delay for the part too); RWWSRE clears RWWSB
 * once it is over. simavr 1.6 does the operation at once and clears SPMEN. */
enum { SPMCSR_ADDR = 0x57, SPMEN = 0x01, PGERS = 0x02, PGWRT = 0x04, RWWSRE = 0x10,
	RWWSB = 0x40, PAGE_BYTES = 128 };
#define SPM_CYCLES (CPU_HZ / 1000 * 45 / 10)
static int (*spm_untimed)(struct avr_io_t *io, uint32_t ctl, void *param);

static avr_cycle_count_t spm_done(avr_t *avr, avr_cycle_count_t when, void *p)
{
	(void)when; (void)p;
	avr->data[SPMCSR_ADDR] &= ~SPMEN;
	return 0;
}

/* --flash-worn: the page write that just went to `page` left its first programmed bit erased */
static void spm_worn(avr_t *avr, uint32_t page)
{
	for (uint32_t a = page; a < page + PAGE_BYTES; a++)
		for (unsigned bit = 0; bit < 8; bit++)
			if (!(avr->flash[a] & 1u << bit)) {
				avr->flash[a] |= 1u << bit;
				event("flash-worn %u %u", a, bit);
				return;
			}
}

static int spm_timed(struct avr_io_t *io, uint32_t ctl, void *param)
{
	avr_t *avr = io->avr;
	uint8_t op = avr->data[SPMCSR_ADDR];
	uint32_t page = (avr->data[R_ZL] | avr->data[R_ZH] << 8) & ~(PAGE_BYTES - 1u);
	int r = spm_untimed(io, ctl, param);
	if (ctl != AVR_IOCTL_FLASH_SPM || !(op & SPMEN))
		return r;
	if ((op & PGWRT) && g_flash_worn >= 0 &&
			page == ((uint32_t)g_flash_worn & ~(PAGE_BYTES - 1u)))
		spm_worn(avr, page);
	if (op & (PGERS | PGWRT)) {
		avr->data[SPMCSR_ADDR] |= SPMEN | RWWSB;
		avr_cycle_timer_register(avr, SPM_CYCLES, spm_done, NULL);
	} else if ((op & RWWSRE) && !avr_cycle_timer_status(avr, spm_done, NULL)) {
		avr->data[SPMCSR_ADDR] &= ~RWWSB;
	}
	return r;
}

void boot_install(avr_t *avr)
{
	uint32_t span[2];
	const char *why;
	if (load_hex(g_bootloader, avr->flash, BOOT_START, FLASH_BYTES, span, &why) < 0)
		die_usage("cannot load the bootloader %s (%s); give Optiboot for the ATmega328P, as "
				"Debian's arduino-core-avr installs it", g_bootloader, why);
	if (span[0] != BOOT_START)
		die_usage("the bootloader %s does not start at the boot section (0x%04x); give Optiboot "
				"for the ATmega328P", g_bootloader, BOOT_START);
	/* BOOTRST programmed: every reset starts in the boot section */
	avr->reset_pc = avr->pc = BOOT_START;
	avr->fuse[0] = 0xFF, avr->fuse[1] = 0xDE, avr->fuse[2] = 0xFD;
	avr->lockbits = 0xCF; /* SPM may not write the boot section (the Uno's 0x0F; 1.6 ignores it) */
	for (avr_io_t *io = avr->io_port; io; io = io->next)
		if (!strcmp(io->kind, "flash") && io->ioctl != spm_timed) {
			spm_untimed = io->ioctl;
			io->ioctl = spm_timed;
		}
	if (!spm_untimed)
		die_usage("this simavr has no self-programming (SPM) for the ATmega328P; --uno needs it");
}

void boot_save_flash(avr_t *avr)
{
	if (!g_flash_path)
		return;
	char tmp[4096];
	snprintf(tmp, sizeof(tmp), "%s.tmp", g_flash_path);
	FILE *f = fopen(tmp, "wb");
	if (!f || fwrite(avr->flash, 1, FLASH_BYTES, f) != FLASH_BYTES || fclose(f) ||
			rename(tmp, g_flash_path))
		fprintf(stderr, "rig-harness: could not save the flash to %s (%s)\n", g_flash_path,
				strerror(errno));
}

/* An erased application area executes (0xFFFF is sbrs r31,7) up into the boot section, and
 * Optiboot, MCUSR now 0, starts it again through an rcall whose return address stays on the
 * stack: 2 B a lap of 16K cycles. On the chip the stack then runs down through RAM into the
 * registers and I/O within a second; simavr 1.6 stops at the first push outside the data space
 * as a crash. Each lap starts with the stack at RAMEND instead: the blank board idles, silent,
 * until a reset brings Optiboot up for a host. */
void boot_entered(avr_t *avr, avr_flashaddr_t from)
{
	if (from == BOOT_START - 2) {
		avr->data[0x5D] = avr->ramend & 0xFF; /* SPL, SPH */
		avr->data[0x5E] = avr->ramend >> 8;
	}
}

void boot_watch_open(const char *pty)
{
	watch_fd = inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
	if (watch_fd < 0 || inotify_add_watch(watch_fd, pty, IN_OPEN) < 0)
		die_usage("cannot watch %s for opens (%s); run without --reset-on-open", pty,
				strerror(errno));
}

int boot_fd(void) { return watch_fd; }

void boot_service(void)
{
	char buf[4096] __attribute__((aligned(__alignof__(struct inotify_event))));
	int opened = 0;
	ssize_t n;
	while ((n = read(watch_fd, buf, sizeof(buf))) > 0)
		for (char *p = buf; p < buf + n; p += sizeof(struct inotify_event) +
				((struct inotify_event *)p)->len)
			opened |= !!(((struct inotify_event *)p)->mask & IN_OPEN);
	if (opened) {
		uart_host_opened(); /* what the board sent to nobody is not in the host's port */
		double lag = stim_realtime_reanchor();
		event("open %llu %.6f", (unsigned long long)g_avr->cycle, lag);
		events_flush();
		harness_press_reset();
	}
}

void boot_client_connected(avr_t *avr)
{
	/* TCP: the board was powered (PORF) and the host's open resets it before the run starts */
	if (g_reset_on_open && watch_fd < 0 && uart_fd() >= 0)
		avr->data[MCUSR_ADDR] |= EXTRF;
}
