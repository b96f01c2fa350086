/* Test harness implementation (see harness.h). */
#include "harness.h"

#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

static const char *current;
static int current_failed;
static int n_passed, n_failed;

int ms_test_selected(const char *name)
{
    const char *only = getenv("MS_TEST_ONLY");
    return !only || !*only || strstr(name, only) != NULL;
}

void ms_test_begin(const char *name)
{
    current = name;
    current_failed = 0;
    printf("--- %s\n", name);
    fflush(stdout);
}

void ms_test_end(void)
{
    if (current_failed) {
        n_failed++;
        printf("FAIL %s\n", current);
    } else {
        n_passed++;
        printf("ok   %s\n", current);
    }
    fflush(stdout);
}

void ms_test_fail(const char *file, int line, const char *fmt, ...)
{
    va_list ap;
    current_failed = 1;
    printf("  %s:%d: ", file, line);
    va_start(ap, fmt);
    vprintf(fmt, ap);
    va_end(ap);
    printf("\n");
    fflush(stdout);
}

void ms_test_note(const char *fmt, ...)
{
    va_list ap;
    printf("  [%s] ", current ? current : "-");
    va_start(ap, fmt);
    vprintf(fmt, ap);
    va_end(ap);
    printf("\n");
    fflush(stdout);
}

int ms_test_summary(void)
{
    printf("%d passed, %d failed\n", n_passed, n_failed);
    return n_failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
