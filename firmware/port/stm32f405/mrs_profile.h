/* The cost of each control step, in SysTick counts of the core clock, kept where a debugger or QEMU's
 * monitor can read it (`mrseat verify pil`): count, min, max, sum and a histogram with one bin per count.
 * Under QEMU with -icount the virtual clock advances a fixed time per instruction, so counts convert to
 * instructions exactly up to one count (hil/mrseat_hil/qemu.py). */
#ifndef MRS_PROFILE_H
#define MRS_PROFILE_H

#include <stdint.h>

#define MRS_PROFILE_BINS 512u

typedef struct {
    uint32_t magic; /* MRS_PROFILE_MAGIC: the host checks it found the right symbol */
    uint32_t steps;
    uint32_t min_counts;
    uint32_t max_counts;
    uint32_t sum_counts_lo; /* 64-bit sum in two words: no 64-bit atomics needed to read it */
    uint32_t sum_counts_hi;
    uint32_t overflow; /* steps longer than the last bin */
    uint16_t bins[MRS_PROFILE_BINS];
} mrs_profile_t;

#define MRS_PROFILE_MAGIC 0x4D525046u /* "MRPF" */

extern volatile mrs_profile_t mrs_step_profile;

void mrs_profile_init(void);
/* before, after: SysTick CVR read around the step (it counts down); reload: RVR + 1. */
void mrs_profile_record(uint32_t before, uint32_t after, uint32_t reload);

#endif
