/* COMMAND_LONG: calibration, storage, reboot and the rig's own commands. */
#ifndef CMD_H
#define CMD_H

#include "mav.h"

void cmd_on_long(const mavlink_command_long_t *m, uint8_t sys, uint8_t comp);
/* Finish commands that run in the background (EEPROM writes). */
void cmd_poll(void);

#endif
