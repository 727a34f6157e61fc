/* ins_seed.h - the seed pipeline: the thesis's estimation in float, for side-by-side runs.
 * Called by the stage functions of ins.c when cfg.pipeline is INS_PIPELINE_SEED.
 * Building with INS_NO_SEED leaves it out (~4 KB of flash on the AVR, where it cannot run at
 * 1 kHz anyway: ~41,000 cycles per sample); ins_init() then runs the default pipeline, and
 * the host build of the core (same C) serves the side-by-side comparison. */
#ifndef INS_SEED_H
#define INS_SEED_H

#include "ins.h"

#ifdef INS_NO_SEED
#define INS_SEED_BUILT 0
#else
#define INS_SEED_BUILT 1
#endif

void ins_seed_init(ins_t *s);
void ins_seed_filter(ins_t *s, const ins_raw_t *raw);
void ins_seed_fuse(ins_t *s, const ins_raw_t *raw);
void ins_seed_integrate(ins_t *s);
void ins_seed_zero(ins_t *s);
void ins_seed_output(ins_t *s, ins_output_t *out);

#endif
