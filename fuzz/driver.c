/*
 * Quick, deterministic fuzz driver: a main() for any harness, for builds
 * without libFuzzer (the gcc build and CI, the fuzz_quick_* tests).
 *
 *   fuzz_driver_NAME [-n ITER] [-s SEED] [-d DICT] [-q] [-o CRASHFILE] PATH...
 *
 * PATH: corpus files or directories (regular files inside, sorted by name;
 * inputs above DRV_MAXLEN bytes are skipped).  The driver
 *  1. replays every corpus input once;
 *  2. runs ITER (default 2000) mutants: each takes a corpus input chosen by
 *     the project generator (ms_rng, seeded with SEED, default 1, stream 0)
 *     and applies 1 to 4 of: flip a bit, set a byte, insert random bytes,
 *     delete a range, duplicate a range, truncate, splice with another
 *     input, insert a dictionary token or an "interesting" number (-1,
 *     2^31, 2^63, 1e308, nan, ...) or separator, or replace a number in the text by one.
 * The sequence depends only on SEED, ITER and the corpus, so a failure
 * reproduces exactly.  A failing input is written to CRASHFILE (default
 * ./fuzz-crash-<pid>) from the signal handler or the sanitizer's death
 * callback, and the iteration is printed; replay it with
 * `fuzz_driver_NAME -n 0 CRASHFILE` or the libFuzzer binary.
 *
 * DICT: a libFuzzer dictionary (lines `name="value"` or `"value"`, with
 * \\, \" and \xHH escapes; '#' comments).  -q sends the harness's own
 * stdout/stderr (the CLI's messages) to /dev/null; the driver's messages
 * and sanitizer reports still go to the original stderr.
 */
#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "fuzz.h"
#include "thomson.h" /* ms_rng */

#define DRV_MAXLEN 65536  /* largest corpus input read, and largest mutant */
#define DRV_MAXTOK 128    /* longest dictionary token */

typedef struct blob {
    unsigned char *p;
    size_t n;
    char *name;
} blob;

typedef struct blobs {
    blob *b;
    size_t n, cap;
} blobs;

/* What the crash handler needs: kept in statics, written before each run. */
static struct {
    const unsigned char *data;
    size_t size;
    long iter; /* -1: corpus replay */
    const char *what;
    char crashfile[512];
    int errfd;
} cur = {NULL, 0, -1, "", "", 2};

static void die(const char *fmt, ...) __attribute__((format(printf, 1, 2), noreturn));
static void die(const char *fmt, ...)
{
    va_list ap;
    fputs("fuzz driver: ", stderr);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(2);
}

static void push(blobs *bs, unsigned char *p, size_t n, const char *name)
{
    if (bs->n == bs->cap) {
        size_t nc = bs->cap ? 2 * bs->cap : 64;
        blob *nb = realloc(bs->b, nc * sizeof *nb);
        if (!nb)
            die("%s", "out of memory");
        bs->b = nb;
        bs->cap = nc;
    }
    size_t L = strlen(name) + 1;
    char *nm = malloc(L);
    if (!nm)
        die("%s", "out of memory");
    memcpy(nm, name, L);
    bs->b[bs->n++] = (blob){p, n, nm};
}

static void free_blobs(blobs *bs)
{
    for (size_t i = 0; i < bs->n; ++i) {
        free(bs->b[i].p);
        free(bs->b[i].name);
    }
    free(bs->b);
    memset(bs, 0, sizeof *bs);
}

/* Read a whole file (at most DRV_MAXLEN bytes); 0 on success. */
static int read_file(const char *path, unsigned char **out, size_t *n)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return -1;
    unsigned char *p = malloc(DRV_MAXLEN + 1);
    if (!p) {
        fclose(fp);
        return -1;
    }
    size_t got = fread(p, 1, DRV_MAXLEN + 1, fp);
    int bad = ferror(fp) || got > DRV_MAXLEN;
    fclose(fp);
    if (bad) {
        free(p);
        return -1;
    }
    *out = p;
    *n = got;
    return 0;
}

static int cmp_str(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

/* Add a file, or every regular file of a directory in name order. */
static void load_path(blobs *bs, const char *path)
{
    struct stat st;
    if (stat(path, &st) != 0)
        die("cannot stat %s", path);
    if (!S_ISDIR(st.st_mode)) {
        unsigned char *p;
        size_t n;
        if (read_file(path, &p, &n) != 0)
            die("cannot read %s (or larger than 64 KiB)", path);
        push(bs, p, n, path);
        return;
    }
    DIR *d = opendir(path);
    if (!d)
        die("cannot open directory %s", path);
    char **names = NULL;
    size_t nn = 0, cap = 0;
    const struct dirent *de;
    while ((de = readdir(d)) != NULL) {
        if (de->d_name[0] == '.')
            continue;
        if (nn == cap) {
            cap = cap ? 2 * cap : 64;
            char **nb = realloc(names, cap * sizeof *nb);
            if (!nb)
                die("%s", "out of memory");
            names = nb;
        }
        size_t L = strlen(path) + strlen(de->d_name) + 2;
        names[nn] = malloc(L);
        if (!names[nn])
            die("%s", "out of memory");
        snprintf(names[nn++], L, "%s/%s", path, de->d_name);
    }
    closedir(d);
    if (nn)
        qsort(names, nn, sizeof *names, cmp_str);
    for (size_t i = 0; i < nn; ++i) {
        unsigned char *p;
        size_t n;
        if (stat(names[i], &st) == 0 && S_ISREG(st.st_mode) &&
            read_file(names[i], &p, &n) == 0)
            push(bs, p, n, names[i]);
        free(names[i]);
    }
    free(names);
}

static int hexval(int c)
{
    if (c >= '0' && c <= '9')
        return c - '0';
    if (c >= 'a' && c <= 'f')
        return c - 'a' + 10;
    if (c >= 'A' && c <= 'F')
        return c - 'A' + 10;
    return -1;
}

/* libFuzzer dictionary: one quoted token per line, optionally name=. */
static void load_dict(blobs *bs, const char *path)
{
    FILE *fp = fopen(path, "r");
    if (!fp)
        die("cannot open dictionary %s", path);
    char line[1024];
    while (fgets(line, sizeof line, fp)) {
        const char *q = strchr(line, '"');
        const char *h = strchr(line, '#');
        if (!q || (h && h < q))
            continue;
        unsigned char tok[DRV_MAXTOK];
        size_t n = 0;
        int ok = 0;
        for (const char *s = q + 1; *s && n < sizeof tok; ++s) {
            if (*s == '"') {
                ok = 1;
                break;
            }
            int c = (unsigned char)*s;
            if (c == '\\' && s[1] == 'x' && hexval(s[2]) >= 0 && hexval(s[3]) >= 0) {
                c = hexval(s[2]) * 16 + hexval(s[3]);
                s += 3;
            } else if (c == '\\' && (s[1] == '\\' || s[1] == '"')) {
                c = (unsigned char)*++s;
            }
            tok[n++] = (unsigned char)c;
        }
        if (!ok || n == 0)
            continue;
        unsigned char *p = malloc(n);
        if (!p)
            die("%s", "out of memory");
        memcpy(p, tok, n);
        push(bs, p, n, "dict");
    }
    fclose(fp);
}

/* ---- crash reporting ------------------------------------------------------ */

static void put(const char *s) { (void)!write(cur.errfd, s, strlen(s)); }

static void put_long(long v) /* v >= 0 */
{
    char b[24];
    int i = (int)sizeof b - 1;
    unsigned long u = (unsigned long)v;
    b[i] = '\0';
    do
        b[--i] = (char)('0' + u % 10);
    while ((u /= 10) != 0 && i > 0);
    put(b + i);
}

/* Async-signal-safe: save the current input and say where it came from. */
static void save_crash(void)
{
    static volatile sig_atomic_t done;
    if (done)
        return;
    done = 1;
    put("fuzz driver: input failed (");
    if (cur.iter < 0) {
        put("corpus file ");
        put(cur.what);
    } else {
        put("mutant ");
        put_long(cur.iter);
        put(" of ");
        put(cur.what);
    }
    put(", ");
    put_long((long)cur.size);
    put(" bytes); saved as ");
    put(cur.crashfile);
    put("\n");
    int fd = open(cur.crashfile, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
        if (cur.data)
            (void)!write(fd, cur.data, cur.size);
        close(fd);
    }
}

static void on_signal(int sig)
{
    save_crash();
    signal(sig, SIG_DFL);
    raise(sig);
}

/* Sanitizer hooks, present only in sanitizer builds. */
void __sanitizer_set_death_callback(void (*cb)(void)) __attribute__((weak));
void __sanitizer_set_report_fd(void *fd) __attribute__((weak));

static void run_one(const unsigned char *p, size_t n, long iter, const char *what)
{
    cur.data = p;
    cur.size = n;
    cur.iter = iter;
    cur.what = what;
    LLVMFuzzerTestOneInput(p, n);
}

/* ---- mutations ------------------------------------------------------------ */

/* Numbers at the edges of the readers' types and limits ... */
static const char *const numbers[] = {
    "0", "-0", "1", "-1", "2", "3", "4", "7", "255", "256", "-128", "65535", "65536",
    "2147483647", "2147483648", "-2147483648", "-2147483649", "4294967295", "4294967296",
    "9223372036854775807", "9223372036854775808", "-9223372036854775809",
    "49999999", "50000000", "50000001", "1e308", "1.8e308", "-1e308", "1e-308", "4e-324",
    "1e-400", "0x1p-1074", "0x1p1024", "nan", "NaN", "-nan", "inf", "-inf", "Infinity",
    "1e", ".", "0.5", "1.0", "01", "0x10", "1,5", "1e-3", "0.3", "0.49", "0.5000001",
};
#define N_NUMBERS (sizeof numbers / sizeof numbers[0])
/* ... and separators of the text formats. */
static const char *const separators[] = {
    "-", "+", "  ", "\t", "\r\n", "\n", "#", ";", " ;", "=", ".", "[", "]",
    "\xEF\xBB\xBF", "\xff", "\\", "\"",
};
#define N_SEPARATORS (sizeof separators / sizeof separators[0])

static size_t rnd(ms_rng *r, size_t n) { return n ? (size_t)(ms_rng_next(r) % n) : 0; }

/* Insert len bytes at pos (room permitting); returns the new size. */
static size_t ins(unsigned char *b, size_t n, size_t pos, const void *src, size_t len)
{
    if (len > DRV_MAXLEN - n)
        len = DRV_MAXLEN - n;
    memmove(b + pos + len, b + pos, n - pos);
    memcpy(b + pos, src, len);
    return n + len;
}

static size_t del(unsigned char *b, size_t n, size_t pos, size_t len)
{
    if (len > n - pos)
        len = n - pos;
    memmove(b + pos, b + pos + len, n - pos - len);
    return n - len;
}

static int is_num_char(unsigned char c)
{
    return (c >= '0' && c <= '9') || c == '.' || c == '-' || c == '+' || c == 'e' || c == 'E';
}

static size_t mutate(ms_rng *r, unsigned char *b, size_t n, const blobs *corpus,
                     const blobs *dict)
{
    size_t pos = rnd(r, n + 1);
    switch (rnd(r, 11)) {
    case 0: /* bit flip */
        if (n)
            b[rnd(r, n)] ^= (unsigned char)(1u << rnd(r, 8));
        return n;
    case 1: /* random byte, biased to structure characters */
        if (n) {
            static const char special[] = " \n\t\r#;=[].-+0123456789eE\"\\";
            b[rnd(r, n)] = rnd(r, 2) ? (unsigned char)special[rnd(r, sizeof special - 1)]
                                     : (unsigned char)ms_rng_next(r);
        }
        return n;
    case 2: { /* insert 1..8 random bytes */
        unsigned char t[8];
        size_t k = 1 + rnd(r, 8);
        for (size_t i = 0; i < k; ++i)
            t[i] = (unsigned char)ms_rng_next(r);
        return ins(b, n, pos, t, k);
    }
    case 3: /* delete a range */
        return pos < n ? del(b, n, pos, 1 + rnd(r, rnd(r, 2) ? 4 : 64)) : n;
    case 4: { /* duplicate a range */
        if (pos >= n)
            return n;
        unsigned char t[256];
        size_t k = 1 + rnd(r, n - pos < sizeof t ? n - pos : sizeof t);
        memcpy(t, b + pos, k);
        return ins(b, n, rnd(r, n + 1), t, k);
    }
    case 5: /* truncate */
        return pos;
    case 6: { /* splice: our prefix, another input's suffix */
        const blob *o = &corpus->b[rnd(r, corpus->n)];
        size_t from = rnd(r, o->n + 1);
        size_t k = o->n - from;
        if (k > DRV_MAXLEN - pos)
            k = DRV_MAXLEN - pos;
        memcpy(b + pos, o->p + from, k);
        return pos + k;
    }
    case 7:
    case 8: { /* dictionary token or interesting number, inserted or overwriting */
        const unsigned char *t;
        size_t k;
        if (dict->n && rnd(r, 2)) {
            const blob *d = &dict->b[rnd(r, dict->n)];
            t = d->p;
            k = d->n;
        } else {
            const char *s = rnd(r, 2) ? numbers[rnd(r, N_NUMBERS)]
                                      : separators[rnd(r, N_SEPARATORS)];
            t = (const unsigned char *)s;
            k = strlen(s);
        }
        if (rnd(r, 2) && pos < n)
            n = del(b, n, pos, k);
        return ins(b, n, pos, t, k);
    }
    default: { /* replace the number at or after pos by an interesting one */
        size_t s = pos;
        while (s < n && !is_num_char(b[s]))
            ++s;
        if (s == n)
            return n;
        size_t e = s;
        while (e < n && is_num_char(b[e]))
            ++e;
        n = del(b, n, s, e - s);
        const char *v = numbers[rnd(r, N_NUMBERS)];
        return ins(b, n, s, v, strlen(v));
    }
    }
}

int main(int argc, char **argv)
{
    long iters = 2000;
    uint64_t seed = 1;
    int quiet = 0;
    blobs corpus = {0}, dict = {0};
    snprintf(cur.crashfile, sizeof cur.crashfile, "fuzz-crash-%ld", (long)getpid());
    int opt;
    while ((opt = getopt(argc, argv, "n:s:d:qo:")) != -1) {
        switch (opt) {
        case 'n': iters = strtol(optarg, NULL, 10); break;
        case 's': seed = strtoull(optarg, NULL, 10); break;
        case 'd': load_dict(&dict, optarg); break;
        case 'q': quiet = 1; break;
        case 'o': snprintf(cur.crashfile, sizeof cur.crashfile, "%s", optarg); break;
        default:
            fprintf(stderr, "usage: %s [-n ITER] [-s SEED] [-d DICT] [-q] [-o CRASHFILE] "
                            "PATH...\n", argv[0]);
            return 2;
        }
    }
    for (int i = optind; i < argc; ++i)
        load_path(&corpus, argv[i]);
    if (corpus.n == 0)
        die("%s", "no corpus inputs given");

    if (quiet) {
        fflush(stdout);
        fflush(stderr);
        cur.errfd = dup(2);
        int devnull = open("/dev/null", O_WRONLY);
        if (cur.errfd < 0 || devnull < 0)
            die("%s", "cannot redirect the output");
        dup2(devnull, 1);
        dup2(devnull, 2);
        close(devnull);
        if (__sanitizer_set_report_fd)
            __sanitizer_set_report_fd((void *)(intptr_t)cur.errfd);
    }
    if (__sanitizer_set_death_callback)
        __sanitizer_set_death_callback(save_crash);
    static const int sigs[] = {SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL};
    for (size_t i = 0; i < sizeof sigs / sizeof sigs[0]; ++i)
        signal(sigs[i], on_signal);

    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (size_t i = 0; i < corpus.n; ++i)
        run_one(corpus.b[i].p, corpus.b[i].n, -1, corpus.b[i].name);

    unsigned char *buf = malloc(DRV_MAXLEN);
    if (!buf)
        die("%s", "out of memory");
    ms_rng r;
    ms_rng_seed(&r, seed, 0);
    for (long it = 0; it < iters; ++it) {
        const blob *base = &corpus.b[rnd(&r, corpus.n)];
        size_t n = base->n;
        memcpy(buf, base->p, n);
        for (size_t k = 1 + rnd(&r, 4); k > 0; --k)
            n = mutate(&r, buf, n, &corpus, &dict);
        run_one(buf, n, it, base->name);
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double sec = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);

    char msg[256];
    snprintf(msg, sizeof msg, "fuzz driver: %zu corpus inputs + %ld mutants (seed %llu), "
             "no failure, %.2f s\n", corpus.n, iters, (unsigned long long)seed, sec);
    put(msg);
    /* a failure after this (LeakSanitizer's check at exit) belongs to no
     * single input: report it without the freed input and name */
    cur.data = NULL;
    cur.size = 0;
    cur.iter = -1;
    cur.what = "(none: leak check at exit; replay the inputs one by one with -n 0)";
    free(buf);
    free_blobs(&corpus);
    free_blobs(&dict);
    return 0;
}
