#include "mrs_profile.h"

volatile mrs_profile_t mrs_step_profile;

void mrs_profile_init(void)
{
    uint32_t i;
    mrs_step_profile.steps = 0u;
    mrs_step_profile.min_counts = 0xFFFFFFFFu;
    mrs_step_profile.max_counts = 0u;
    mrs_step_profile.sum_counts_lo = 0u;
    mrs_step_profile.sum_counts_hi = 0u;
    mrs_step_profile.overflow = 0u;
    for (i = 0u; i < MRS_PROFILE_BINS; i++) {
        mrs_step_profile.bins[i] = 0u;
    }
    mrs_step_profile.magic = MRS_PROFILE_MAGIC;
}

void mrs_profile_record(uint32_t before, uint32_t after, uint32_t reload)
{
    /* a down-counter: elapsed = before - after, plus one reload if it wrapped (a step is shorter than 1 ms) */
    const uint32_t counts = (after <= before) ? (before - after) : (before + reload - after);
    const uint32_t lo = mrs_step_profile.sum_counts_lo + counts;
    if (lo < counts) {
        mrs_step_profile.sum_counts_hi = mrs_step_profile.sum_counts_hi + 1u;
    }
    mrs_step_profile.sum_counts_lo = lo;
    mrs_step_profile.steps = mrs_step_profile.steps + 1u;
    if (counts < mrs_step_profile.min_counts) {
        mrs_step_profile.min_counts = counts;
    }
    if (counts > mrs_step_profile.max_counts) {
        mrs_step_profile.max_counts = counts;
    }
    if (counts < MRS_PROFILE_BINS) {
        if (mrs_step_profile.bins[counts] < 0xFFFFu) {
            mrs_step_profile.bins[counts] = (uint16_t)(mrs_step_profile.bins[counts] + 1u);
        }
    } else {
        mrs_step_profile.overflow = mrs_step_profile.overflow + 1u;
    }
}
