/* ins_seed.h - the seed pipeline: the thesis's estimation in float, for side-by-side runs.
 * Called by the stage functions of ins.c when cfg.pipeline is INS_PIPELINE_SEED. */
#ifndef INS_SEED_H
#define INS_SEED_H

#include "ins.h"

void ins_seed_init(ins_t *s);
void ins_seed_filter(ins_t *s, const ins_raw_t *raw);
void ins_seed_fuse(ins_t *s, const ins_raw_t *raw);
void ins_seed_integrate(ins_t *s);
void ins_seed_zero(ins_t *s);
void ins_seed_output(ins_t *s, ins_output_t *out);

#endif
