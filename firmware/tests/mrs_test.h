/* A tiny assertion helper for the C unit tests: CHECK/CHECK_NEAR record a failure (with file, line and
 * values) and let the test go on; RUN counts a test as failed when any of its checks failed; the summary
 * line "N passed, N failed" is what tests/firmware/test_build.py reads. */
#ifndef MRS_TEST_H
#define MRS_TEST_H

#include <math.h>
#include <stdio.h>

static int mrs_test_passed;
static int mrs_test_failed;
static int mrs_test_current_failures;

static void mrs_test_fail(const char *file, int line, const char *what)
{
    printf("  %s:%d: check failed: %s\n", file, line, what);
    mrs_test_current_failures++;
}

#define CHECK(cond)                                   \
    do {                                              \
        if (!(cond)) {                                \
            mrs_test_fail(__FILE__, __LINE__, #cond); \
        }                                             \
    } while (0)

/* Values are compared as doubles (explicit conversion: -Wdouble-promotion stays quiet). */
#define CHECK_NEAR(a, b, tol)                                                                                   \
    do {                                                                                                        \
        const double mrs_a_ = (double)(a);                                                                      \
        const double mrs_b_ = (double)(b);                                                                      \
        if (!(fabs(mrs_a_ - mrs_b_) <= (double)(tol))) {                                                        \
            printf("  %s:%d: %s = %.9g, %s = %.9g, tolerance %g\n", __FILE__, __LINE__, #a, mrs_a_, #b, mrs_b_, \
                   (double)(tol));                                                                              \
            mrs_test_current_failures++;                                                                        \
        }                                                                                                       \
    } while (0)

#define CHECK_EQ_U(a, b)                                                                                      \
    do {                                                                                                      \
        const unsigned long mrs_a_ = (unsigned long)(a);                                                      \
        const unsigned long mrs_b_ = (unsigned long)(b);                                                      \
        if (mrs_a_ != mrs_b_) {                                                                               \
            printf("  %s:%d: %s = 0x%lx, expected %s = 0x%lx\n", __FILE__, __LINE__, #a, mrs_a_, #b, mrs_b_); \
            mrs_test_current_failures++;                                                                      \
        }                                                                                                     \
    } while (0)

#define RUN(test)                             \
    do {                                      \
        mrs_test_current_failures = 0;        \
        test();                               \
        if (mrs_test_current_failures == 0) { \
            mrs_test_passed++;                \
            printf("ok   %s\n", #test);       \
        } else {                              \
            mrs_test_failed++;                \
            printf("FAIL %s\n", #test);       \
        }                                     \
    } while (0)

static int mrs_test_summary(void)
{
    printf("%d passed, %d failed\n", mrs_test_passed, mrs_test_failed);
    return mrs_test_failed == 0 ? 0 : 1;
}

#endif
