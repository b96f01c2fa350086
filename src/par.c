/*
 * Hooks for distributed-memory runs (par.h): the serial identities by
 * default, the operations a program installs with ms_par_set() otherwise.
 */
#include "par.h"

#include <string.h>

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
