/* MAV_CMD_PREFLIGHT_CALIBRATION: drives the core's calibration (ins_cal) with the samples of
 * the active source and puts its offsets into the chip's registers. */
#ifndef CAL_H
#define CAL_H

#include "ins.h"
#include "mav.h"

#include <stdbool.h>
#include <stdint.h>

/* Start with CAL_MODE; the final COMMAND_ACK goes to sys/comp. False if one is running. */
bool cal_start(uint8_t sys, uint8_t comp);
/* Stop a running calibration and restore the registers it started from. */
void cal_cancel(void);
bool cal_running(void);
/* Sample path: one sample's counts. Only bookkeeping here; bus writes wait for cal_poll(). */
void cal_feed(const ins_raw_t *raw);
/* Main loop, between samples: register writes, RIG_CAL_STATUS, COMMAND_ACK. */
void cal_poll(void);
/* RIG_CAL_SET from the host: apply one sensor's matrix and residual, restart the core, and
 * send the message back as the receipt. */
void cal_on_set(const mavlink_rig_cal_set_t *m);
/* The calibration's memory as a configuration's scratch copy while none runs (2 KB of
 * SRAM); callers never run while calibrating. */
ins_config_t *cal_scratch(void);

#endif
