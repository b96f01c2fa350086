/*
 * Distributed-memory parallelism of runs with cells: the operations the
 * library needs, as hooks.
 *
 * The library itself has no MPI dependency.  A program that runs under MPI
 * (the `morphosurf` program does, app/par_mpi.c, when built with OpenMPI)
 * installs the collective operations with ms_par_set(); without that every
 * call below is the serial identity (one rank).  Design (docs/performance.md,
 * "MPI"): a replicated surface and fine mesh, distributed cells.  Every rank
 * holds the whole surface and the fine mesh and does the surface step (whose
 * three linear solves are shared out over the ranks, helfrich.c) and kappa
 * identically; the ranks of a node share one read-only copy of the fine
 * mesh's structure (ms_par_node_alloc below, finemesh.h).  The cells are
 * split into compact patches, one per rank (recursive coordinate
 * bisection of their centres, balanced by support
 * size, later by measured cost); a rank solves its own cells and holds the
 * fields only of those and of the cells whose supports may meet them (its
 * halo, cells.c "Halo"), on which it does the interaction sums and support
 * updates.  After the solves each owner sends its cells' new phi and mu to
 * the ranks that hold them (two messages per cell and holder, irecv and
 * isend below; else one alltoallv); the centres, directions and
 * neighbour lists are computed by the owners and shared with every rank.
 * A cell moves to a less loaded rank only at a step where its next solve
 * keeps nothing of its owner's (cells.c, migrate, between the steps; and
 * "Work sharing", within a step, where a rank that has solved its cells
 * takes waiting ones of another rank), so a cell's history -- and hence
 * the whole run -- is bitwise the same for any number of ranks and
 * threads.  No output funnels the cells through rank 0: every rank
 * writes its share of the fine vertices and triangles of a frame into the
 * one file (model.c, write_cells_shared; ms_par_file_open below), their
 * fields coming from the owner of each vertex's lowest covering cell
 * (cells.c, ms_cells_phi_top2_range), and the cells of a checkpoint or of
 * last_good.h5 are written by their owners into parts that the file maps
 * (checkpoint.c, write_parts).  The last good state is recorded by each
 * cell's owner; a restart reads on each rank only its cells and their halo.
 */
#ifndef MS_PAR_H
#define MS_PAR_H

#include <stddef.h>

#include "morphosurf.h"

typedef enum { MS_PAR_MIN = 0, MS_PAR_MAX = 1, MS_PAR_SUM = 2 } ms_par_op;

typedef struct ms_par_ops {
    int rank, size;
    /* every rank sends `count` doubles, receives all ranks' in rank order
     * (counts[r] from rank r at displs[r]); called with send = recv +
     * displs[rank], so an implementation may gather in place */
    void (*allgatherv)(const double *send, int count, double *recv, const int *counts,
                       const int *displs, void *ctx);
    /* element-wise reduction of n longs in place, the result on every rank */
    void (*allreduce)(long *v, int n, ms_par_op op, void *ctx);
    /* n bytes from rank root to every rank */
    void (*bcast)(void *buf, size_t n, int root, void *ctx);
    /* personalised exchange: scounts[r] doubles at send + sdispls[r] go to
     * rank r, rcounts[r] doubles from rank r arrive at recv + rdispls[r] */
    void (*alltoallv)(const double *send, const int *scounts, const int *sdispls, double *recv,
                      const int *rcounts, const int *rdispls, void *ctx);
    /* point to point, blocking: n doubles to rank dest, from rank src */
    void (*send)(const double *buf, long n, int dest, void *ctx);
    void (*recv)(double *buf, long n, int src, void *ctx);
    /* the ranks on this rank's node (sharing its memory), numbered from 0
     * in the order of their ranks; node_size 0 or 1 means none to share
     * with.  Collectives over them: n bytes from node rank 0, and an
     * element-wise reduction of n longs in place */
    int node_rank, node_size;
    void (*node_bcast)(void *buf, size_t n, void *ctx);
    void (*node_allreduce)(long *v, int n, ms_par_op op, void *ctx);
    /* one file written by every rank (ms_par_file_open): each rank opens
     * it alone (not collective; NULL and *e an errno value where it fails),
     * writes n bytes at off (0 or an errno value), closes (0 or errno) */
    void *(*file_open)(const char *path, int *e, void *ctx);
    int (*file_write_at)(void *h, long long off, const char *buf, size_t n, void *ctx);
    int (*file_close)(void *h, void *ctx);
    /* messages that do not wait, with a tag (the cells' work sharing
     * within a step, cells.c): isend starts sending n doubles to rank dest
     * (buf stays untouched until the request is done) and returns the
     * request (NULL where it could not start); probe is 1 when a message
     * with the tag is waiting, with its source and its length in doubles,
     * else 0; trecv receives that message; ibarrier starts a barrier and
     * returns its request; done is 1 once a request has completed (and
     * then frees it), else 0.  All optional: without them no work is
     * shared. */
    void *(*isend)(const double *buf, int n, int dest, int tag, void *ctx);
    int (*probe)(int tag, int *src, int *n, void *ctx);
    void (*trecv)(double *buf, int n, int src, int tag, void *ctx);
    void *(*ibarrier)(void *ctx);
    int (*done)(void *req, void *ctx);
    /* optional too: starts receiving the next message of n doubles with
     * the tag from rank src into buf (messages of one sender and tag
     * arrive in the order sent) and returns its request, NULL where it
     * could not start (the cells' exchange, cells.c, then receives the
     * rest with trecv) */
    void *(*irecv)(double *buf, int n, int src, int tag, void *ctx);
    void *ctx;
} ms_par_ops;

/* Install the operations (copied); NULL restores the serial ones. */
void ms_par_set(const ms_par_ops *ops);

int ms_par_rank(void);
int ms_par_size(void);
/* 1 on the rank that writes files (rank 0) */
int ms_par_root(void);

/* send may be anywhere, recv + displs[rank] included */
void ms_par_allgatherv(const double *send, int count, double *recv, const int *counts,
                       const int *displs);
void ms_par_allreduce(long *v, int n, ms_par_op op);
void ms_par_bcast(void *buf, size_t n, int root);
/* each rank's blocks to the ranks that need them (counts may be 0; the
 * serial identity copies block 0) */
void ms_par_alltoallv(const double *send, const int *scounts, const int *sdispls, double *recv,
                      const int *rcounts, const int *rdispls);

/* Point to point (blocking; every send must meet its receive): for
 * messages to rank 0 that should not arrive all at once (checkpoint.c).
 * Never called on one rank. */
void ms_par_send(const double *buf, long n, int dest);
void ms_par_recv(double *buf, long n, int src);

/* Messages that do not wait (the hooks isend ... done above): whether they
 * are installed (ms_par_messages, 0 on one rank), and the calls, which
 * count the bytes sent.  A request (ms_par_req) must be completed with
 * ms_par_done before its send buffer is freed or reused. */
typedef struct ms_par_req ms_par_req;
int ms_par_messages(void);
ms_par_req *ms_par_isend(const double *buf, int n, int dest, int tag);
int ms_par_probe(int tag, int *src, int *n);
void ms_par_trecv(double *buf, int n, int src, int tag);
ms_par_req *ms_par_ibarrier(void);
int ms_par_done(ms_par_req *r);
/* receives that do not wait (the irecv hook): whether installed, and the
 * call (NULL where it could not start) */
int ms_par_irecvs(void);
ms_par_req *ms_par_irecv(double *buf, int n, int src, int tag);

/* The first of rank r's share of n items split evenly over the ranks in
 * rank order (r = size: n); rank r has items ms_par_share(n, r) ..
 * ms_par_share(n, r + 1) - 1. */
static inline long long ms_par_share(long long n, int r)
{
    return n * r / ms_par_size();
}

/* One file written by every rank at once (the frames of a distributed run,
 * model.c), through the installed file operations (MPI-IO, app/par_mpi.c)
 * or POSIX.  ms_par_file_open, collective: rank 0 creates path (or
 * truncates it) with `size` bytes, then every rank opens it; where any rank
 * fails, NULL on every rank, with the errno of the lowest failing rank in
 * *e and that rank in *failed.  ms_par_file_write_at: n bytes at offset off
 * (local; nonzero where it failed, the first error is kept for the close).
 * ms_par_file_close, collective: 0 on every rank, or the errno of the
 * lowest rank whose writes or close failed, that rank in *failed. */
typedef struct ms_par_file ms_par_file;
ms_par_file *ms_par_file_open(const char *path, long long size, int *e, int *failed);
int ms_par_file_write_at(ms_par_file *f, long long off, const char *buf, size_t n);
int ms_par_file_close(ms_par_file *f, int *failed);

/*
 * Memory shared by the ranks of a node, for data that every rank would
 * otherwise hold as identical copies (the fine mesh's structure,
 * finemesh.h, ms_finemesh_build_shared).  ms_par_node_alloc is collective
 * over the node: node rank 0 passes the size (the others' is ignored) and
 * gets `bytes` of zeroed, writable memory; after ms_par_node_publish
 * (collective: node rank 0 has filled it) it is read-only on every rank,
 * the same bytes at possibly different addresses.  The block is a POSIX
 * shared-memory object, reserved in full (posix_fallocate), so a small
 * /dev/shm gives NULL on every rank of the node instead of a crash later;
 * so does a serial run, a node of one rank, or the environment variable
 * MORPHOSURF_NO_NODE_SHARING set on node rank 0.  ms_par_node_free is
 * local (munmap).  ms_par_node_alloc_writable is the same but the block
 * stays writable on every rank of the node (the fine mesh's per-vertex
 * state, which the node's ranks compute in shares: finemesh.h,
 * ms_finemesh_share_state); ms_par_node_allreduce is an allreduce over
 * the node's ranks, and so a barrier of theirs.
 */
int ms_par_node_rank(void);
int ms_par_node_size(void);
void ms_par_node_bcast(void *buf, size_t n);
void ms_par_node_allreduce(long *v, int n, ms_par_op op);
void *ms_par_node_alloc(size_t bytes);
void *ms_par_node_alloc_writable(size_t bytes);
void ms_par_node_publish(void *block, size_t bytes);
void ms_par_node_free(void *block, size_t bytes);

/* Agree on a status: every rank passes its own rc (and err); the result is
 * the first failing rank's rc with its message on every rank, or MS_OK.
 * One reduction, plus a broadcast only when some rank failed. */
int ms_par_agree(int rc, ms_err *err);

/* Bytes sent by this rank through ms_par_allgatherv, ms_par_alltoallv (to
 * the other ranks), ms_par_send, ms_par_isend and ms_par_bcast so far
 * (for the communication volume of docs/performance.md). */
long long ms_par_bytes_sent(void);

#endif
