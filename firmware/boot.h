/* What the firmware knows about this boot: reset cause, boot count, EEPROM record, stack. */
#ifndef BOOT_H
#define BOOT_H

#include <stdint.h>

/* Reset cause from MCUSR (or from r2 where Optiboot passes it), then MCUSR cleared. */
extern uint8_t boot_reset_cause;
extern uint16_t boot_count;
extern uint8_t boot_eeprom_state;
extern uint16_t boot_stack_free;

void boot_send_info(void);
/* AUTOPILOT_VERSION: capabilities and the build hash. */
void boot_send_version(void);
/* Reboot through the watchdog once the TX ring has drained. */
void boot_reboot(void) __attribute__((noreturn));

#endif
