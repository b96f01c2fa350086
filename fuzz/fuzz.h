/*
 * Shared pieces of the fuzz harnesses (fuzz_*.c) and of the quick driver
 * (driver.c).
 *
 * Every harness defines LLVMFuzzerTestOneInput(), the libFuzzer entry
 * point: it feeds one input to one reader, checks the reader's contract
 * (status code and message on failure, untouched output on failure, an
 * exact round trip on success), and calls fuzz_fail() -- which aborts --
 * when the contract is broken.  Crashes, leaks and undefined behaviour are
 * left to the sanitizers.  The same object files are linked either with
 * libFuzzer (clang, `make fuzz`) or with driver.c (any C compiler, the
 * fuzz_quick_* ctest tests).
 *
 * The readers take a path, so the input is written to a scratch file
 * first: a memfd (reached as /proc/self/fd/N, which fopen() can open as
 * often as the reader wants), or, where memfd or /proc is missing, a file
 * in a private mkdtemp directory under $TMPDIR (default /tmp).  There are
 * FUZZ_NSLOTS scratch files per process, reused for every input (truncated
 * and rewritten), so a run creates no files beyond those.
 */
#ifndef MS_FUZZ_H
#define MS_FUZZ_H

#include <stddef.h>
#include <stdint.h>

#include "morphosurf.h"

/* libFuzzer entry point, defined by each harness.  Returns 0. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Number of scratch files (slot 0 holds the input, the others are free
 * for round trips). */
#define FUZZ_NSLOTS 3

/* Write size bytes into scratch slot (0 <= slot < FUZZ_NSLOTS) and return
 * a path that opens it (owned by this module, valid for the process).
 * Aborts if the scratch file cannot be written: a harness without its
 * input is useless. */
const char *fuzz_scratch(int slot, const void *data, size_t size);

/* Path of a file called name inside the private scratch directory
 * (created on first use), for writers that need a real directory
 * (write name.tmp, then rename).  Up to 4 names; the files are removed at
 * exit. */
const char *fuzz_dir_path(const char *name);

/* Report a broken contract on stderr ("fuzz: <harness>: <message>") and
 * abort(), so that libFuzzer and the driver both record the input. */
void fuzz_fail(const char *fmt, ...) __attribute__((format(printf, 1, 2), noreturn));

/* Check a failed call: status rc < 0, err->code == rc, message non-empty
 * and NUL-terminated inside err->msg.  what names the call. */
void fuzz_check_error(const char *what, int rc, const ms_err *err);

/* Round trip of a mesh that a reader accepted: ms_mesh_validate() (result
 * ignored: readers accept open surfaces), then write as OFF and as PLY,
 * read each back and require bit-identical arrays. */
void fuzz_mesh_roundtrip(const ms_mesh *m);

#endif
