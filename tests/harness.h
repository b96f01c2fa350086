/*
 * A tiny test harness with value-printing asserts (after libuv's ASSERT_EQ).
 *
 * A test file defines functions `static void test_xxx(void)` and a main():
 *     int main(void) { RUN(test_xxx); ...; return ms_test_summary(); }
 * Each failing check prints file:line, the expression and both values, and
 * marks the current test failed; the test goes on so that one run reports
 * every failure.  ms_test_summary() prints "N passed, M failed" and returns
 * the process exit status.
 *
 * Numerical checks print the measured quantity, the reference and the
 * tolerance, so the log is also a record of the accuracy reached.
 */
#ifndef MS_TEST_HARNESS_H
#define MS_TEST_HARNESS_H

#include <math.h>
#include <stdio.h>

int ms_test_selected(const char *name);
void ms_test_begin(const char *name);
void ms_test_end(void);
void ms_test_fail(const char *file, int line, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
int ms_test_summary(void);
/* Print a diagnostic line "  [name] ..." that belongs to the current test. */
void ms_test_note(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

/* Runs one test function; with MS_TEST_ONLY=substring in the environment
 * only the tests whose names contain it. */
#define RUN(fn)                                                               \
    do {                                                                      \
        if (ms_test_selected(#fn)) {                                          \
            ms_test_begin(#fn);                                               \
            fn();                                                             \
            ms_test_end();                                                    \
        }                                                                     \
    } while (0)

#define CHECK(cond)                                                           \
    do {                                                                      \
        if (!(cond))                                                          \
            ms_test_fail(__FILE__, __LINE__, "CHECK(%s)", #cond);             \
    } while (0)

#define CHECK_INT_EQ(a, b)                                                    \
    do {                                                                      \
        long long ms__a = (long long)(a), ms__b = (long long)(b);             \
        if (ms__a != ms__b)                                                   \
            ms_test_fail(__FILE__, __LINE__, "%s == %s: %lld vs %lld", #a,    \
                         #b, ms__a, ms__b);                                   \
    } while (0)

/* |a - b| <= tol, printing both values and the difference. */
#define CHECK_NEAR(a, b, tol)                                                 \
    do {                                                                      \
        double ms__a = (double)(a), ms__b = (double)(b), ms__t = (tol);       \
        if (!(fabs(ms__a - ms__b) <= ms__t))                                  \
            ms_test_fail(__FILE__, __LINE__,                                  \
                         "%s ~ %s: %.12g vs %.12g (diff %.3g > tol %.3g)",   \
                         #a, #b, ms__a, ms__b, fabs(ms__a - ms__b), ms__t);   \
    } while (0)

/* |a - b| <= rtol * |b| */
#define CHECK_REL(a, b, rtol)                                                 \
    do {                                                                      \
        double ms__a = (double)(a), ms__b = (double)(b), ms__t = (rtol);      \
        double ms__r = fabs(ms__a - ms__b) / fabs(ms__b);                     \
        if (!(ms__r <= ms__t))                                                \
            ms_test_fail(__FILE__, __LINE__,                                  \
                         "%s ~ %s: %.12g vs %.12g (rel %.3g > rtol %.3g)",    \
                         #a, #b, ms__a, ms__b, ms__r, ms__t);                 \
    } while (0)

/* a <= b */
#define CHECK_LE(a, b)                                                        \
    do {                                                                      \
        double ms__a = (double)(a), ms__b = (double)(b);                      \
        if (!(ms__a <= ms__b))                                                \
            ms_test_fail(__FILE__, __LINE__, "%s <= %s: %.12g vs %.12g", #a,  \
                         #b, ms__a, ms__b);                                   \
    } while (0)

#endif
