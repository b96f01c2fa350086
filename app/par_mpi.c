/*
 * MPI for `morphosurf run` (the hooks of src/par.h with OpenMPI): started
 * only when the program was launched by an MPI launcher (mpirun sets
 * OMPI_COMM_WORLD_SIZE, PMI and PMIx launchers PMI_SIZE / PMIX_RANK), so a
 * plain run does not pay for MPI_Init.  Built when CMake finds MPI
 * (MS_HAVE_MPI); otherwise a launch with more than one process is refused.
 */
#include "par_mpi.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>

#include "cli.h"
#include "par.h"

static int launched_size(void)
{
    const char *v = getenv("OMPI_COMM_WORLD_SIZE");
    if (!v)
        v = getenv("PMI_SIZE");
    if (!v)
        v = getenv("PMIX_SIZE");
    return v ? atoi(v) : (getenv("PMIX_RANK") ? 2 : 1);
}

#ifdef MS_HAVE_MPI
#include <mpi.h>

static int started;

static void mpi_allgatherv(const double *send, int count, double *recv, const int *counts,
                           const int *displs, void *ctx)
{
    (void)ctx;
    (void)send;
    (void)count;
    /* every rank's own block is already in place in recv */
    MPI_Allgatherv(MPI_IN_PLACE, 0, MPI_DATATYPE_NULL, recv, counts, displs, MPI_DOUBLE,
                   MPI_COMM_WORLD);
}

static void mpi_allreduce(long *v, int n, ms_par_op op, void *ctx)
{
    (void)ctx;
    MPI_Op o = op == MS_PAR_MIN ? MPI_MIN : op == MS_PAR_MAX ? MPI_MAX : MPI_SUM;
    MPI_Allreduce(MPI_IN_PLACE, v, n, MPI_LONG, o, MPI_COMM_WORLD);
}

static void mpi_bcast(void *buf, size_t n, int root, void *ctx)
{
    (void)ctx;
    MPI_Bcast(buf, (int)n, MPI_BYTE, root, MPI_COMM_WORLD);
}

static void mpi_alltoallv(const double *send, const int *scounts, const int *sdispls,
                          double *recv, const int *rcounts, const int *rdispls, void *ctx)
{
    (void)ctx;
    MPI_Alltoallv(send, scounts, sdispls, MPI_DOUBLE, recv, rcounts, rdispls, MPI_DOUBLE,
                  MPI_COMM_WORLD);
}

/* the ranks of this node (MPI_COMM_TYPE_SHARED), for the memory they share */
static MPI_Comm node_comm = MPI_COMM_NULL;

static void mpi_node_bcast(void *buf, size_t n, void *ctx)
{
    (void)ctx;
    MPI_Bcast(buf, (int)n, MPI_BYTE, 0, node_comm);
}

static void mpi_node_allreduce(long *v, int n, ms_par_op op, void *ctx)
{
    (void)ctx;
    MPI_Op o = op == MS_PAR_MIN ? MPI_MIN : op == MS_PAR_MAX ? MPI_MAX : MPI_SUM;
    MPI_Allreduce(MPI_IN_PLACE, v, n, MPI_LONG, o, node_comm);
}

/* in pieces of at most 2^30 doubles (MPI counts are int) */
enum { P2P_PIECE = 1 << 30 };

static void mpi_send(const double *buf, long n, int dest, void *ctx)
{
    (void)ctx;
    for (long at = 0; at < n; at += P2P_PIECE)
        MPI_Send(buf + at, (int)(n - at < P2P_PIECE ? n - at : P2P_PIECE), MPI_DOUBLE, dest, 7,
                 MPI_COMM_WORLD);
}

static void mpi_recv(double *buf, long n, int src, void *ctx)
{
    (void)ctx;
    for (long at = 0; at < n; at += P2P_PIECE)
        MPI_Recv(buf + at, (int)(n - at < P2P_PIECE ? n - at : P2P_PIECE), MPI_DOUBLE, src, 7,
                 MPI_COMM_WORLD, MPI_STATUS_IGNORE);
}

/* the messages that do not wait (par.h: isend ... done); a request is an
 * MPI_Request on the heap, or `sent` for a message sent by a blocking send
 * because there was no memory for the request (its receiver always takes
 * it, cells.c: only the wait is lost) */
static char sent;

static void *mpi_isend(const double *buf, int n, int dest, int tag, void *ctx)
{
    (void)ctx;
    MPI_Request *r = malloc(sizeof *r);
    if (!r) {
        MPI_Send(buf, n, MPI_DOUBLE, dest, tag, MPI_COMM_WORLD);
        return &sent;
    }
    if (MPI_Isend(buf, n, MPI_DOUBLE, dest, tag, MPI_COMM_WORLD, r) != MPI_SUCCESS) {
        free(r);
        r = NULL;
    }
    return r;
}

static void *mpi_irecv(double *buf, int n, int src, int tag, void *ctx)
{
    (void)ctx;
    MPI_Request *r = malloc(sizeof *r);
    if (r && MPI_Irecv(buf, n, MPI_DOUBLE, src, tag, MPI_COMM_WORLD, r) != MPI_SUCCESS) {
        free(r);
        r = NULL;
    }
    return r;
}

static int mpi_probe(int tag, int *src, int *n, void *ctx)
{
    (void)ctx;
    int flag = 0;
    MPI_Status st;
    MPI_Iprobe(MPI_ANY_SOURCE, tag, MPI_COMM_WORLD, &flag, &st);
    if (!flag)
        return 0;
    *src = st.MPI_SOURCE;
    MPI_Get_count(&st, MPI_DOUBLE, n);
    return 1;
}

static void mpi_trecv(double *buf, int n, int src, int tag, void *ctx)
{
    (void)ctx;
    MPI_Recv(buf, n, MPI_DOUBLE, src, tag, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
}

/* one barrier at a time (the library waits for each before the next), in
 * static storage: a barrier must start even without memory */
static MPI_Request barrier;

static void *mpi_ibarrier(void *ctx)
{
    (void)ctx;
    return MPI_Ibarrier(MPI_COMM_WORLD, &barrier) == MPI_SUCCESS ? &barrier : NULL;
}

static int mpi_done(void *req, void *ctx)
{
    (void)ctx;
    if (req == &sent)
        return 1;
    int flag = 0;
    MPI_Test((MPI_Request *)req, &flag, MPI_STATUS_IGNORE);
    if (flag && req != &barrier)
        free(req);
    return flag;
}

/* an errno value for an MPI-IO error */
static int mpi_file_errno(int rc)
{
    int cls = MPI_ERR_OTHER;
    MPI_Error_class(rc, &cls);
    if (cls == MPI_ERR_NO_SPACE)
        return ENOSPC;
    if (cls == MPI_ERR_QUOTA)
        return EDQUOT;
    if (cls == MPI_ERR_ACCESS)
        return EACCES;
    if (cls == MPI_ERR_NO_SUCH_FILE)
        return ENOENT;
    if (cls == MPI_ERR_READ_ONLY)
        return EROFS;
    return EIO;
}

/* One file written by every rank (par.h, file_open ...) through MPI-IO,
 * which knows the parallel file systems (and locks where NFS needs it).
 * Each rank opens the file alone (MPI_COMM_SELF): a rank that cannot open
 * it reports an error instead of leaving the others in a collective. */
static void *mpi_file_open(const char *path, int *e, void *ctx)
{
    (void)ctx;
    MPI_File *fh = malloc(sizeof *fh);
    int rc = fh ? MPI_File_open(MPI_COMM_SELF, path, MPI_MODE_WRONLY, MPI_INFO_NULL, fh) : -1;
    if (rc != MPI_SUCCESS) {
        *e = fh ? mpi_file_errno(rc) : ENOMEM;
        free(fh);
        return NULL;
    }
    return fh;
}

static int mpi_file_write_at(void *h, long long off, const char *buf, size_t n, void *ctx)
{
    (void)ctx;
    for (size_t at = 0; at < n;) {
        const int piece = (int)(n - at < P2P_PIECE ? n - at : P2P_PIECE);
        MPI_Status st;
        int got = 0;
        const int rc = MPI_File_write_at(*(MPI_File *)h, (MPI_Offset)(off + (long long)at),
                                         buf + at, piece, MPI_BYTE, &st);
        if (rc != MPI_SUCCESS)
            return mpi_file_errno(rc);
        if (MPI_Get_count(&st, MPI_BYTE, &got) != MPI_SUCCESS || got != piece)
            return EIO; /* a short write */
        at += (size_t)piece;
    }
    return 0;
}

static int mpi_file_close(void *h, void *ctx)
{
    (void)ctx;
    const int rc = MPI_File_close((MPI_File *)h);
    free(h);
    return rc != MPI_SUCCESS ? mpi_file_errno(rc) : 0;
}

int app_par_init(int *argc, char ***argv)
{
    if (launched_size() <= 1)
        return 0;
    int provided;
    /* OpenMP threads inside a rank never call MPI */
    if (MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided) != MPI_SUCCESS) {
        cli_error("MPI_Init failed");
        return EXIT_NUMERIC;
    }
    started = 1;
    ms_par_ops o = {0};
    MPI_Comm_rank(MPI_COMM_WORLD, &o.rank);
    MPI_Comm_size(MPI_COMM_WORLD, &o.size);
    o.allgatherv = mpi_allgatherv;
    o.allreduce = mpi_allreduce;
    o.bcast = mpi_bcast;
    o.alltoallv = mpi_alltoallv;
    o.send = mpi_send;
    o.recv = mpi_recv;
    o.file_open = mpi_file_open;
    o.file_write_at = mpi_file_write_at;
    o.file_close = mpi_file_close;
    o.isend = mpi_isend;
    o.probe = mpi_probe;
    o.trecv = mpi_trecv;
    o.ibarrier = mpi_ibarrier;
    o.done = mpi_done;
    o.irecv = mpi_irecv;
    if (MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, o.rank, MPI_INFO_NULL,
                            &node_comm) == MPI_SUCCESS) {
        MPI_Comm_rank(node_comm, &o.node_rank);
        MPI_Comm_size(node_comm, &o.node_size);
        o.node_bcast = mpi_node_bcast;
        o.node_allreduce = mpi_node_allreduce;
    }
    ms_par_set(&o);
    return 0;
}

void app_par_finalize(void)
{
    if (started) {
        ms_par_set(NULL);
        if (node_comm != MPI_COMM_NULL)
            MPI_Comm_free(&node_comm);
        MPI_Finalize();
        started = 0;
    }
}

int app_par_built(void) { return 1; }

int app_par_code(int code)
{
    if (!started)
        return code;
    long c = code;
    /* the most serious exit code of any rank (they agree in practice) */
    MPI_Allreduce(MPI_IN_PLACE, &c, 1, MPI_LONG, MPI_MAX, MPI_COMM_WORLD);
    return (int)c;
}
#else
int app_par_init(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    if (launched_size() > 1) {
        cli_error("started as %d MPI processes, but this morphosurf was built without MPI "
                  "(install libopenmpi-dev and rebuild)",
                  launched_size());
        return EXIT_USAGE;
    }
    return 0;
}

void app_par_finalize(void) {}

int app_par_built(void) { return 0; }

int app_par_code(int code) { return code; }
#endif
