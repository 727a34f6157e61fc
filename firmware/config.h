/* The live configuration: the estimation core's ins_config_t plus the platform's own settings.
 * Parameters (param.c) and the EEPROM record (store.c) read and write these. */
#ifndef CONFIG_H
#define CONFIG_H

#include "ins.h"
#include "mpu6050.h"

#include <stddef.h>
#include <stdint.h>

struct config_fw {
	uint32_t baud;       /* BAUD: 1000000 or 115200 */
	uint16_t stuck_n;    /* STUCK_N: data-readies with unchanged data that make stuck data */
	uint8_t dlpf_cfg;    /* DLPF_CFG: MPU6050 CONFIG.DLPF_CFG, 0..6 */
	uint8_t tlm_div;     /* TLM_DIV: one RIG_SAMPLE every tlm_div samples */
	uint8_t cal_mode;    /* CAL_MODE: ins_cal_mode_t used by MAV_CMD_PREFLIGHT_CALIBRATION */
};

/* Rate, ranges and everything the core uses: the core keeps its configuration inside its
 * state, and that copy is the live one (no second copy in 2 KB of SRAM). */
extern ins_t sample_ins;
#define config_ins (sample_ins.cfg)
extern struct config_fw config_fw;

/* The six offset register values in chip order (accel x, y, z, gyro x, y, z): the
 * calibration keeps gyro_offset right after acc_offset (checked in config.c). */
#define CONFIG_OFFS ((int16_t *)((char *)&config_ins.cal + offsetof(ins_cal_result_t, acc_offset)))
#define CONFIG_OFFS_SIZE (MPU6050_N_OFFS * sizeof(int16_t))

void config_default(void);
/* The chip settings that follow from the configuration. */
void config_chip(struct mpu_config *c);
/* CPU cycles per sample at RATE_HZ. */
uint32_t config_period(void);

#endif
