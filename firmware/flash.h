/* flash.h - FLASH_LEAN, for functions off the sample's path (commands, parameters, storage,
 * the core's set-up, the 1 Hz health message, the link's receiver, the calibration's feed,
 * which runs only while calibrating) whose cycles do not count against the sample's budget:
 * avr-gcc 5.4 builds each of them smaller without global CSE and partial redundancy
 * elimination and with IRA's priority allocator (avr-size: ~330 B of flash on the eight).
 * Not for the sample's path, whose cycles these passes pay for. A function so marked is not
 * inlined into others, nor others into it if their options differ. */
#ifndef FLASH_H
#define FLASH_H

#define FLASH_LEAN \
	__attribute__((optimize("no-gcse", "no-tree-pre", "no-ira-hoist-pressure", \
				"ira-algorithm=priority")))

#endif
