#include "config.h"

#include "uart.h"

struct config_fw config_fw;

_Static_assert(offsetof(ins_cal_result_t, gyro_offset) ==
	       offsetof(ins_cal_result_t, acc_offset) + 3 * sizeof(int16_t), "CONFIG_OFFS");
_Static_assert(offsetof(ins_cal_status_t, gyro_offset) ==
	       offsetof(ins_cal_status_t, acc_offset) + 3 * sizeof(int16_t), "cal_poll");

void config_default(void)
{
	ins_config_default(&config_ins);
	config_fw.baud = UART_BAUD_DEFAULT;
	/* 4 ms at 1 kHz: at rest, a noisy chip at the default DLPF_CFG repeats all its counts for
	 * at most 2 samples in a row (docs/faults.md) */
	config_fw.stuck_n = 4;
	config_fw.dlpf_cfg = 3;   /* 44 Hz: the thesis's setting */
	config_fw.tlm_div = 1;
	config_fw.cal_mode = INS_CAL_MODE_DEFAULT;
}

__attribute__((noinline))
uint32_t config_period(void)
{
	return F_CPU / config_ins.rate_hz;
}

static uint8_t config_log2(uint16_t v)
{
	uint8_t n = 0;
	while (v >>= 1)
		n++;
	return n;
}

void config_chip(struct mpu_config *c)
{
	c->rate_hz = config_ins.rate_hz;
	c->dlpf_cfg = config_fw.dlpf_cfg;
	c->afs_sel = (uint8_t)(config_log2(config_ins.acc_fs_g) - 1);        /* 2 g -> 0 */
	c->fs_sel = (uint8_t)(config_log2(config_ins.gyro_fs_dps / 125) - 1); /* 250 -> 0 */
}
