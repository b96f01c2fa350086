/*
 * Hooks for distributed-memory runs (par.h): the serial identities by
 * default, the operations a program installs with ms_par_set() otherwise.
 */
#include "par.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include "status.h"

static ms_par_ops ops = {.rank = 0, .size = 1};
static long long bytes_sent;

void ms_par_set(const ms_par_ops *o)
{
    static const ms_par_ops serial = {.rank = 0, .size = 1};
    ops = o && o->size > 1 ? *o : serial;
}

int ms_par_rank(void) { return ops.rank; }
int ms_par_size(void) { return ops.size; }
int ms_par_root(void) { return ops.rank == 0; }
long long ms_par_bytes_sent(void) { return bytes_sent; }

void ms_par_allgatherv(const double *send, int count, double *recv, const int *counts,
                       const int *displs)
{
    if (ops.size <= 1 || !ops.allgatherv) {
        if (count > 0 && recv + displs[0] != send)
            memmove(recv + displs[0], send, (size_t)count * sizeof(double));
        return;
    }
    bytes_sent += (long long)count * (long long)sizeof(double);
    /* the installed operation gathers in place (app/par_mpi.c): this rank's
     * block first goes where it belongs in recv */
    if (count > 0 && recv + displs[ops.rank] != send)
        memmove(recv + displs[ops.rank], send, (size_t)count * sizeof(double));
    ops.allgatherv(recv + displs[ops.rank], count, recv, counts, displs, ops.ctx);
}

void ms_par_allreduce(long *v, int n, ms_par_op op)
{
    if (ops.size > 1 && ops.allreduce)
        ops.allreduce(v, n, op, ops.ctx);
}

void ms_par_bcast(void *buf, size_t n, int root)
{
    if (ops.size <= 1 || !ops.bcast)
        return;
    if (ops.rank == root)
        bytes_sent += (long long)n;
    ops.bcast(buf, n, root, ops.ctx);
}

void ms_par_alltoallv(const double *send, const int *scounts, const int *sdispls, double *recv,
                      const int *rcounts, const int *rdispls)
{
    if (ops.size <= 1 || !ops.alltoallv) {
        if (scounts[0] > 0 && rcounts[0] > 0)
            memmove(recv + rdispls[0], send + sdispls[0],
                    (size_t)(scounts[0] < rcounts[0] ? scounts[0] : rcounts[0]) * sizeof(double));
        return;
    }
    for (int r = 0; r < ops.size; ++r)
        if (r != ops.rank)
            bytes_sent += (long long)scounts[r] * (long long)sizeof(double);
    ops.alltoallv(send, scounts, sdispls, recv, rcounts, rdispls, ops.ctx);
}

void ms_par_send(const double *buf, long n, int dest)
{
    if (ops.size <= 1 || !ops.send || n <= 0)
        return;
    bytes_sent += (long long)n * (long long)sizeof(double);
    ops.send(buf, n, dest, ops.ctx);
}

void ms_par_recv(double *buf, long n, int src)
{
    if (ops.size > 1 && ops.recv && n > 0)
        ops.recv(buf, n, src, ops.ctx);
}

int ms_par_messages(void)
{
    return ops.size > 1 && ops.isend && ops.probe && ops.trecv && ops.ibarrier && ops.done;
}

ms_par_req *ms_par_isend(const double *buf, int n, int dest, int tag)
{
    if (!ms_par_messages())
        return NULL;
    bytes_sent += (long long)n * (long long)sizeof(double);
    return ops.isend(buf, n, dest, tag, ops.ctx);
}

int ms_par_probe(int tag, int *src, int *n)
{
    return ms_par_messages() ? ops.probe(tag, src, n, ops.ctx) : 0;
}

void ms_par_trecv(double *buf, int n, int src, int tag)
{
    if (ms_par_messages())
        ops.trecv(buf, n, src, tag, ops.ctx);
}

/* tests (test_mpi.sh): MORPHOSURF_TEST_IRECV=k; with k = 0 no receive
 * that does not wait is offered, with k > 0 the k-th of the process and
 * all later ones do not start (-1: no such test) */
static long test_irecv_limit(void)
{
    static long limit = -2;
    if (limit == -2) {
        const char *v = getenv("MORPHOSURF_TEST_IRECV");
        limit = v && *v ? strtol(v, NULL, 10) : -1;
    }
    return limit;
}

int ms_par_irecvs(void)
{
    return ms_par_messages() && ops.irecv && test_irecv_limit() != 0;
}

ms_par_req *ms_par_irecv(double *buf, int n, int src, int tag)
{
    static long started;
    if (!ms_par_irecvs() || (test_irecv_limit() > 0 && ++started >= test_irecv_limit()))
        return NULL;
    return ops.irecv(buf, n, src, tag, ops.ctx);
}

ms_par_req *ms_par_ibarrier(void)
{
    return ms_par_messages() ? ops.ibarrier(ops.ctx) : NULL;
}

int ms_par_done(ms_par_req *r)
{
    return !r || !ms_par_messages() ? 1 : ops.done(r, ops.ctx);
}

int ms_par_agree(int rc, ms_err *err)
{
    if (ops.size <= 1)
        return rc;
    /* the lowest failing rank: rank r failing contributes r, others size */
    long who = rc < 0 ? ops.rank : ops.size;
    ms_par_allreduce(&who, 1, MS_PAR_MIN);
    if (who == ops.size)
        return rc; /* no rank failed */
    struct {
        int code;
        char msg[sizeof err->msg];
    } m;
    memset(&m, 0, sizeof m);
    if (ops.rank == who) {
        m.code = rc;
        if (err)
            memcpy(m.msg, err->msg, sizeof m.msg);
    }
    ms_par_bcast(&m, sizeof m, (int)who);
    if (err) {
        err->code = m.code;
        memcpy(err->msg, m.msg, sizeof m.msg);
    }
    return m.code;
}

/* ---- one file from every rank ------------------------------------------- */

/* the errno of the lowest failing rank on every rank (0: none), that rank
 * in *failed */
static int agree_errno(int e, int *failed)
{
    long who = e ? ops.rank : ops.size;
    ms_par_allreduce(&who, 1, MS_PAR_MIN);
    *failed = who < ops.size ? (int)who : -1;
    if (who == ops.size)
        return 0;
    long v = ops.rank == who ? e : 0;
    ms_par_allreduce(&v, 1, MS_PAR_MAX);
    return (int)v;
}

struct ms_par_file {
    void *h; /* the installed operations' handle, or */
    int fd;  /* POSIX */
    int e;   /* the first error of a write */
};

ms_par_file *ms_par_file_open(const char *path, long long size, int *e, int *failed)
{
    *e = 0;
    if (ops.rank == 0) {
        int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0666);
        if (fd < 0 || ftruncate(fd, (off_t)size) != 0)
            *e = errno ? errno : EIO;
        if (fd >= 0 && close(fd) != 0 && !*e)
            *e = errno ? errno : EIO;
    }
    if ((*e = agree_errno(*e, failed)) != 0)
        return NULL;
    ms_par_file *f = calloc(1, sizeof *f);
    const int hooks = ops.size > 1 && ops.file_open && ops.file_write_at && ops.file_close;
    if (!f)
        *e = ENOMEM;
    else if (hooks && !(f->h = ops.file_open(path, e, ops.ctx)))
        *e = *e ? *e : EIO;
    else if (!hooks && (f->fd = open(path, O_WRONLY)) < 0)
        *e = errno ? errno : EIO;
    if ((*e = agree_errno(*e, failed)) != 0) { /* those that opened it close it */
        if (f && f->h)
            ops.file_close(f->h, ops.ctx);
        else if (f && !hooks && f->fd >= 0)
            close(f->fd);
        free(f);
        return NULL;
    }
    return f;
}

int ms_par_file_write_at(ms_par_file *f, long long off, const char *buf, size_t n)
{
    if (f->e)
        return f->e;
    if (f->h) {
        f->e = ops.file_write_at(f->h, off, buf, n, ops.ctx);
        return f->e;
    }
    for (size_t done = 0; done < n && !f->e;) {
        const ssize_t w = pwrite(f->fd, buf + done, n - done, (off_t)(off + (long long)done));
        if (w > 0)
            done += (size_t)w;
        else if (w == 0 || errno != EINTR)
            f->e = w == 0 || !errno ? EIO : errno;
    }
    return f->e;
}

int ms_par_file_close(ms_par_file *f, int *failed)
{
    int e = f->e, c = f->h ? ops.file_close(f->h, ops.ctx) : close(f->fd) != 0 ? errno : 0;
    free(f);
    return agree_errno(e ? e : c, failed);
}

/* ---- memory shared within a node ---------------------------------------- */

int ms_par_node_rank(void) { return ops.size > 1 && ops.node_size > 1 ? ops.node_rank : 0; }
int ms_par_node_size(void) { return ops.size > 1 && ops.node_size > 1 ? ops.node_size : 1; }

void ms_par_node_bcast(void *buf, size_t n)
{
    if (ms_par_node_size() > 1 && ops.node_bcast)
        ops.node_bcast(buf, n, ops.ctx);
}

void ms_par_node_allreduce(long *v, int n, ms_par_op op)
{
    if (ms_par_node_size() > 1 && ops.node_allreduce)
        ops.node_allreduce(v, n, op, ops.ctx);
}

static void *node_map(size_t bytes, int writable);

void *ms_par_node_alloc(size_t bytes)
{
    return node_map(bytes, 0);
}

void *ms_par_node_alloc_writable(size_t bytes)
{
    return node_map(bytes, 1);
}

static void *node_map(size_t bytes, int writable)
{
    if (ms_par_node_size() <= 1 || !ops.node_bcast || !ops.node_allreduce)
        return NULL;
    const int leader = ops.node_rank == 0;
    /* node rank 0 creates and reserves the object; its name and size go to
     * the others, which map it; it is unlinked once every rank has it (or
     * has failed), so nothing is left behind in /dev/shm */
    static unsigned serial;
    struct {
        long ok;
        unsigned long long bytes;
        char name[64];
    } h;
    memset(&h, 0, sizeof h);
    void *p = NULL;
    if (leader && bytes > 0 && !getenv("MORPHOSURF_NO_NODE_SHARING")) {
        snprintf(h.name, sizeof h.name, "/morphosurf-%ld-%u", (long)getpid(), serial++);
        int fd = shm_open(h.name, O_CREAT | O_EXCL | O_RDWR, 0600);
        if (fd >= 0) {
            if (posix_fallocate(fd, 0, (off_t)bytes) == 0) {
                p = mmap(NULL, bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
                if (p == MAP_FAILED)
                    p = NULL;
            }
            close(fd);
            if (!p)
                shm_unlink(h.name);
        }
        h.ok = p != NULL;
        h.bytes = bytes;
    }
    ops.node_bcast(&h, sizeof h, ops.ctx);
    if (!h.ok)
        return NULL;
    if (!leader) {
        int fd = shm_open(h.name, writable ? O_RDWR : O_RDONLY, 0);
        if (fd >= 0) {
            p = mmap(NULL, (size_t)h.bytes, writable ? PROT_READ | PROT_WRITE : PROT_READ,
                     MAP_SHARED, fd, 0);
            if (p == MAP_FAILED)
                p = NULL;
            close(fd);
        }
    }
    long all = p != NULL;
    ms_par_node_allreduce(&all, 1, MS_PAR_MIN);
    if (leader)
        shm_unlink(h.name);
    if (!all) {
        if (p)
            munmap(p, (size_t)h.bytes);
        return NULL;
    }
    return p;
}

void ms_par_node_publish(void *block, size_t bytes)
{
    if (ms_par_node_size() <= 1)
        return;
    if (ops.node_rank == 0 && block)
        mprotect(block, bytes, PROT_READ); /* from here on no rank writes */
    long done = 1;
    ms_par_node_allreduce(&done, 1, MS_PAR_MIN); /* the others read only after this */
}

void ms_par_node_free(void *block, size_t bytes)
{
    if (block)
        munmap(block, bytes);
}
