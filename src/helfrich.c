/*
 * Helfrich flow with area and volume constraints (tissue scale).
 *
 * Continuous problem (n outward, H = tr B, unit sphere H = -2):
 *   v_n = -Delta_Gamma(kappa H) - kappa H (|B|^2 - H^2/2) - lambda_V + lambda_A H
 *   dX/dt . n = v_n,        H n = Delta_Gamma X,
 * with lambda_A, lambda_V such that the area stays at A_0 and the volume
 * follows its target V*(t).  |B|^2 - H^2/2 = H^2/2 - 2K.
 *
 * Discretisation (Barrett-Garcke-Nurnberg structure, P1, mass lumping;
 * all geometric quantities on Gamma^n, tau the time step):
 *   (v, psi)_h - (grad(kappa H), grad psi) + (kappa c^n H, psi)_h
 *        + lambda_V (1, psi)_h - lambda_A (H^n, psi)_h = 0
 *   ((X - X^n)/tau . omega^n, chi)_h - (v, chi)_h = 0
 *   (H omega^n, Y)_h + (grad X, grad Y) = 0
 * with c^n = (H^n)^2/2 - 2 K^n (explicit), omega^n the BGN vertex normal
 * (geometry.h) and kappa H interpolated nodally.  The second equation is
 * diagonal, v_i = omega_i . (X_i - X_i^n)/tau, so v is eliminated and the
 * unknowns per vertex are (H_i, X_i) — a 4 nv x 4 nv sparse system
 *   [ -S diag(kappa) + M diag(kappa c)   M Omega^T / tau ] [H]   [ M Omega^T X^n / tau - lambda_V M 1 + lambda_A M H^n ]
 *   [  M Omega                           S (x) I_3       ] [X] = [ 0 ]
 * (S cotangent stiffness, M lumped mass, Omega the vertex normals).  Three
 * solves give the solution for lambda = 0 and the responses to lambda_A and
 * lambda_V, so X(lambda) = X_0 + lambda_A X_A + lambda_V X_V.  They are
 * GMRES iterations preconditioned with the factorisation (UMFPACK, symbolic
 * analysis reused) of an earlier step's matrix, renewed by the rule in
 * ms_helfrich_step.
 *
 * The rigidity changes at every step of the coupled model, and it enters
 * only the H columns of the first block row: with K = diag(kappa) and
 * B = -S + M diag(c),
 *     L(kappa) = [ B K   M Omega^T / tau ]
 *                [ M Omega      S (x) I_3 ].
 * A factorisation made with K_0 is used as P = L(kappa_0) K_0^{-1} K, whose
 * first block column is B K, exact, and whose only error is M Omega
 * (K_0^{-1} K - I) in the (X, H) block, relative rigidity changes weighted
 * by the lumped mass instead of by the stiffness.  Applying P^{-1} costs one
 * scaling of the H entries of the solve by kappa_0 / kappa.  In the coupled
 * N = 92 run it cut the GMRES iterations of a step from 10-23 to 10-14.
 *
 * Constraints (MODEL.md s.3, drift-correcting form):
 *   (v, 1)_h = (V*(t^{n+1}) - V^n)/tau,   -(v, H^n)_h = (A_0 - A^n)/tau,
 * a 2x2 linear system for the multipliers.  With exact_constraints the
 * multipliers are then refined by Newton's method on
 *   V(X(lambda)) = V*(t^{n+1}),  A(X(lambda)) = A_0
 * using the exact gradients of the discrete area and volume; this costs
 * O(nv) per iteration (no refactorisation) and makes both constraints hold
 * to round-off at every step.
 *
 * Watchdogs: the input of a step (kappa and the positions X^n) must be
 * finite; the step is computed into scratch arrays and accepted only if the
 * factorisation and the solves succeeded, all values are finite, no
 * triangle flipped (face normal reversed against Gamma^n) or degenerated,
 * and the constraint solve converged.  Otherwise the state stays at X^n
 * (positions, H, v_n, multipliers, t, step, energy; only the solver's
 * factorisation and initial guesses differ) and the error names the step
 * and its time t^{n+1}, and the vertex or triangle where it applies
 * (docs/robustness.md, "Watchdogs").
 */
#include "helfrich.h"

#ifdef _OPENMP
#include <omp.h>
#endif

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "par.h"
#include "status.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp_int(const void *a, const void *b)
{
    int x = *(const int *)a, y = *(const int *)b;
    return (x > y) - (x < y);
}

void ms_helfrich_free(ms_helfrich *s)
{
    if (!s)
        return;
    ms_mesh_free(&s->mesh);
    ms_topo_free(&s->topo);
    ms_geom_free(&s->geom);
    free(s->kappa);
    free(s->lu_kappa);
    free(s->H);
    free(s->vn);
    ms_csr_free(&s->S);
    free(s->S_slots);
    ms_csr_free(&s->L);
    free(s->hh);
    free(s->xx);
    free(s->hx);
    free(s->xh);
    ms_lu_free(&s->lu);
    s->lu_valid = 0;
    ms_gmres_ws_free(&s->gmres);
    ms_gmres_ws_free(&s->gmres_more[0]);
    ms_gmres_ws_free(&s->gmres_more[1]);
    free(s->work);
    memset(s, 0, sizeof *s);
}

/* Pattern of the 4nv system and the slot tables. */
static int build_system(ms_helfrich *s, ms_err *err)
{
    const ms_topo *t = &s->topo;
    const int nv = t->nv, nadj = t->adj_ptr[nv];
    int n = 4 * nv;
    int *ptr = malloc(((size_t)n + 1) * sizeof(int));
    /* row 4i: deg(i) H-columns + 3 X-columns; row 4i+d: 1 + deg(i) */
    size_t nnz = (size_t)nadj * 4 + (size_t)nv * 6;
    int *col = malloc(nnz * sizeof(int));
    if (!ptr || !col) {
        free(ptr);
        free(col);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the surface system");
    }
    ptr[0] = 0;
    for (int i = 0; i < nv; ++i) {
        int deg = t->adj_ptr[i + 1] - t->adj_ptr[i];
        int r = 4 * i, q = ptr[r];
        for (int p = t->adj_ptr[i]; p < t->adj_ptr[i + 1]; ++p)
            col[q++] = 4 * t->adj[p];
        for (int d = 1; d <= 3; ++d)
            col[q++] = 4 * i + d;
        qsort(col + ptr[r], (size_t)(deg + 3), sizeof(int), cmp_int);
        ptr[r + 1] = q;
        for (int d = 1; d <= 3; ++d) {
            int rr = r + d, qq = ptr[rr];
            col[qq++] = 4 * i;
            for (int p = t->adj_ptr[i]; p < t->adj_ptr[i + 1]; ++p)
                col[qq++] = 4 * t->adj[p] + d;
            qsort(col + ptr[rr], (size_t)(deg + 1), sizeof(int), cmp_int);
            ptr[rr + 1] = qq;
        }
    }
    int rc = ms_csr_init(&s->L, n, ptr, col, err);
    free(ptr);
    free(col);
    if (rc < 0)
        return rc;
    s->hh = malloc((size_t)nadj * sizeof(int));
    s->xx = malloc((size_t)nadj * 3 * sizeof(int));
    s->hx = malloc((size_t)nv * 3 * sizeof(int));
    s->xh = malloc((size_t)nv * 3 * sizeof(int));
    if (!s->hh || !s->xx || !s->hx || !s->xh)
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the surface system");
    for (int i = 0; i < nv; ++i) {
        for (int p = t->adj_ptr[i]; p < t->adj_ptr[i + 1]; ++p) {
            int j = t->adj[p];
            s->hh[p] = ms_csr_slot(&s->L, 4 * i, 4 * j);
            for (int d = 0; d < 3; ++d)
                s->xx[3 * p + d] = ms_csr_slot(&s->L, 4 * i + 1 + d, 4 * j + 1 + d);
        }
        for (int d = 0; d < 3; ++d) {
            s->hx[3 * i + d] = ms_csr_slot(&s->L, 4 * i, 4 * i + 1 + d);
            s->xh[3 * i + d] = ms_csr_slot(&s->L, 4 * i + 1 + d, 4 * i);
        }
    }
    return MS_OK;
}

int ms_helfrich_init(ms_helfrich *s, const ms_mesh *m, const ms_helfrich_opts *o, ms_err *err)
{
    memset(s, 0, sizeof *s);
    int rc = ms_mesh_validate(m, err);
    if (rc < 0)
        return rc;
    if ((rc = ms_mesh_copy(&s->mesh, m)) < 0) {
        ms_err_set(err, rc, "out of memory copying the surface mesh");
        goto fail;
    }
    if ((rc = ms_topo_build(&s->topo, &s->mesh, err)) < 0)
        goto fail;
    if ((rc = ms_geom_init(&s->geom, &s->mesh, err)) < 0)
        goto fail;
    const int nv = m->nv;
    s->kappa = malloc((size_t)nv * sizeof(double));
    s->lu_kappa = malloc((size_t)nv * 2 * sizeof(double));
    s->H = malloc((size_t)nv * sizeof(double));
    s->vn = calloc((size_t)nv, sizeof(double));
    s->work = calloc((size_t)nv * 45, sizeof(double)); /* 6 x 4nv + 7 x 3nv */
    if (!s->kappa || !s->lu_kappa || !s->H || !s->vn || !s->work) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for the surface flow");
        goto fail;
    }
    for (int i = 0; i < nv; ++i) {
        s->kappa[i] = 1.0;
        s->H[i] = s->geom.H[i];
    }
    if ((rc = ms_fem_matrix(&s->S, &s->topo, err)) < 0)
        goto fail;
    if (!(s->S_slots = ms_fem_slots(&s->S, &s->mesh, err))) {
        rc = MS_ERR_NOMEM;
        goto fail;
    }
    if ((rc = build_system(s, err)) < 0)
        goto fail;
    if ((rc = ms_gmres_ws_init(&s->gmres, 4 * nv, 30, err)) < 0 ||
        (rc = ms_gmres_ws_init(&s->gmres_more[0], 4 * nv, 30, err)) < 0 ||
        (rc = ms_gmres_ws_init(&s->gmres_more[1], 4 * nv, 30, err)) < 0)
        goto fail;
    s->max_lu_age = 200;
    s->kappa_ratio = s->lu_kappa + nv;
    s->kappa_rescale = 1;
    s->opts = *o;
    if (!(s->opts.area_target > 0))
        s->opts.area_target = s->geom.area;
    if (!(s->opts.volume_start > 0))
        s->opts.volume_start = s->geom.volume;
    if (!(s->opts.volume_end > 0))
        s->opts.volume_end = s->opts.volume_start;
    if (!(s->opts.ramp_time >= 0))
        s->opts.ramp_time = 0;
    s->energy = ms_geom_bending_energy(&s->geom, s->kappa);
    return MS_OK;
fail:
    ms_helfrich_free(s);
    return rc;
}

double ms_helfrich_volume_target(const ms_helfrich *s, double t)
{
    const ms_helfrich_opts *o = &s->opts;
    if (t <= o->ramp_start)
        return o->volume_start;
    if (o->ramp_time <= 0 || t >= o->ramp_start + o->ramp_time)
        return o->volume_end;
    double a = (t - o->ramp_start) / o->ramp_time;
    return (1 - a) * o->volume_start + a * o->volume_end;
}

double ms_helfrich_vmax(const ms_helfrich *s)
{
    double v = 0;
    for (int i = 0; i < s->mesh.nv; ++i)
        if (fabs(s->vn[i]) > v)
            v = fabs(s->vn[i]);
    return v;
}

/* Area, volume and their exact gradients for positions x on m's faces. */
static void area_volume_grad(const ms_mesh *m, const double *x, double *A, double *V,
                             double *gA, double *gV)
{
    memset(gA, 0, 3 * (size_t)m->nv * sizeof(double));
    memset(gV, 0, 3 * (size_t)m->nv * sizeof(double));
    double area = 0, vol = 0;
    for (int t = 0; t < m->nf; ++t) {
        const int *q = m->f + 3 * t;
        const double *p[3] = {x + 3 * q[0], x + 3 * q[1], x + 3 * q[2]};
        double u[3], w[3], n[3];
        for (int d = 0; d < 3; ++d) {
            u[d] = p[1][d] - p[0][d];
            w[d] = p[2][d] - p[0][d];
        }
        n[0] = u[1] * w[2] - u[2] * w[1];
        n[1] = u[2] * w[0] - u[0] * w[2];
        n[2] = u[0] * w[1] - u[1] * w[0];
        double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        area += 0.5 * len;
        vol += (p[0][0] * n[0] + p[0][1] * n[1] + p[0][2] * n[2]) / 6.0;
        double nu[3] = {n[0] / len, n[1] / len, n[2] / len};
        for (int k = 0; k < 3; ++k) {
            const double *a = p[(k + 1) % 3], *b = p[(k + 2) % 3];
            double e[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
            /* d|T|/dx_k = 1/2 nu x (x_{k+2} - x_{k+1}) */
            double *g = gA + 3 * q[k];
            g[0] += 0.5 * (nu[1] * e[2] - nu[2] * e[1]);
            g[1] += 0.5 * (nu[2] * e[0] - nu[0] * e[2]);
            g[2] += 0.5 * (nu[0] * e[1] - nu[1] * e[0]);
            /* dV/dx_k = 1/6 x_{k+1} x x_{k+2} */
            double *h = gV + 3 * q[k];
            h[0] += (a[1] * b[2] - a[2] * b[1]) / 6.0;
            h[1] += (a[2] * b[0] - a[0] * b[2]) / 6.0;
            h[2] += (a[0] * b[1] - a[1] * b[0]) / 6.0;
        }
    }
    *A = area;
    *V = vol;
}

static void combine(double *x, int n3, const double *x0, const double *xa, const double *xv,
                    double la, double lv)
{
    for (int k = 0; k < n3; ++k)
        x[k] = x0[k] + la * xa[k] + lv * xv[k];
}

/* After a failed solve the three solutions kept as the next step's GMRES
 * initial guesses (s->work after the right-hand side) may be garbage (far
 * from any solution, or not finite) and would make every later step fail
 * too: forget them. */
static void forget_guesses(ms_helfrich *s)
{
    memset(s->work + 4 * (size_t)s->mesh.nv, 0, 12 * (size_t)s->mesh.nv * sizeof(double));
}

/* A failure of the linear algebra (e), with the step and time in front. */
static int solver_error(ms_helfrich *s, double dt, int rc, const char *what, const ms_err *e,
                        ms_err *err)
{
    forget_guesses(s);
    return ms_err_set(err, rc, "step %ld (t = %g): surface system, %s: %s", s->step + 1,
                      s->t + dt, what, e->msg);
}

/* the (H, X) system of a step of size dt on the current surface with the
 * current kappa, into s->L */
static void assemble_system(ms_helfrich *s, double dt)
{
    const int nv = s->mesh.nv;
    const ms_topo *tp = &s->topo;
    const ms_geom *g = &s->geom;
    ms_fem_assemble(&s->S, &s->mesh, g, s->S_slots, 1.0, NULL, 0.0);
    ms_csr_zero(&s->L);
    for (int i = 0; i < nv; ++i) {
        double Mi = g->mass[i];
        double c = 0.5 * g->H[i] * g->H[i] - 2.0 * g->K[i];
        for (int p = tp->adj_ptr[i]; p < tp->adj_ptr[i + 1]; ++p) {
            int j = tp->adj[p];
            double Sij = s->S.val[p];
            s->L.val[s->hh[p]] = -Sij * s->kappa[j] + (j == i ? Mi * s->kappa[i] * c : 0.0);
            for (int d = 0; d < 3; ++d)
                s->L.val[s->xx[3 * p + d]] = Sij;
        }
        for (int d = 0; d < 3; ++d) {
            s->L.val[s->hx[3 * i + d]] = Mi * g->omega[3 * i + d] / dt;
            s->L.val[s->xh[3 * i + d]] = Mi * g->omega[3 * i + d];
        }
    }
}

/* the preconditioner P^{-1} = K^{-1} K_0 L(kappa_0)^{-1} (see the top) */
typedef struct rescaled_lu {
    ms_lu *lu;
    const ms_csr *L;
    const double *ratio; /* kappa_0 / kappa per vertex, NULL: none */
    int nv;
} rescaled_lu;

static int rescaled_lu_apply(void *ctx, double *z, const double *v, ms_err *err)
{
    const rescaled_lu *q = ctx;
    MS_TRY(ms_lu_solve(q->lu, q->L, z, v, err));
    if (q->ratio)
        for (int i = 0; i < q->nv; ++i)
            z[4 * i] *= q->ratio[i];
    return MS_OK;
}

/* would a step of size dt factorise afresh? */
static int refactor_due(const ms_helfrich *s, double dt)
{
    return !s->lu_valid || s->lu_dt != dt || s->lu_age >= s->max_lu_age;
}

static int solver_rank(int r, int P);

/* 1 on a rank that solves none of a distributed step's three right-hand
 * sides (from P = 4 on, ranks 0 .. P - 4): it needs no factors, only the
 * bookkeeping that decides when to factorise, which it keeps like the
 * others (the factorisation's cost, known only from its flop counts, comes
 * with the shared solutions, share_solves).  At level 5 the factors are
 * 83 MB per rank (docs/performance.md, session 16). */
static int solves_none(const ms_helfrich *s)
{
    const int P = s->distributed ? ms_par_size() : 1;
    return P > 3 && ms_par_rank() < solver_rank(2, P);
}

/* factorise s->L, assembled for dt, and start the renewal rule's count */
static int factorise(ms_helfrich *s, double dt, ms_err *e)
{
    s->lu_valid = 0;
    if (!solves_none(s)) {
        MS_TRY(ms_lu_factor(&s->lu, &s->L, e));
        s->lu_bytes_max = fmax(s->lu_bytes_max, ms_lu_bytes(&s->lu));
    }
    s->lu_valid = 1;
    memcpy(s->lu_kappa, s->kappa, (size_t)s->mesh.nv * sizeof(double));
    s->lu_dt = dt;
    s->lu_age = 0;
    s->lu_cost = solves_none(s) ? 0 : s->lu.factor_over_solve; /* shared after the solves */
    s->n_factor++;
    return MS_OK;
}

int ms_helfrich_prefactor(ms_helfrich *s, double dt)
{
    if (!(dt > 0) || !isfinite(dt) || !refactor_due(s, dt))
        return 0;
    double t0 = now();
    if (!solves_none(s)) /* the step assembles its own system anyway */
        assemble_system(s, dt);
    ms_err e;
    int rc = factorise(s, dt, &e);
    s->timers.prefactor += now() - t0;
    if (rc < 0) /* nothing kept: the step factorises and reports */
        return 0;
    s->n_prefactor++;
    return 1;
}

/* The rank that solves right-hand side r of a distributed step: counted
 * from the last rank down, so that rank 0, which also writes the outputs
 * and records the last good state after each step, gets the fewest (with
 * P = 2 it solves one of three; from P = 4 on none). */
static int solver_rank(int r, int P)
{
    return P - 1 - r % P;
}

/* where right-hand side r sits in the shared buffer: in its rank's block
 * (at displs[rank]), after that rank's lower right-hand sides */
static size_t share_offset(int r, int P, const int *displs, int per)
{
    size_t at = (size_t)displs[solver_rank(r, P)];
    for (int q = 0; q < r; ++q)
        if (solver_rank(q, P) == solver_rank(r, P))
            at += (size_t)per;
    return at;
}

/* After the three solves of a distributed step (r solved by solver_rank):
 * every rank receives the solutions, iteration counts, statuses and solve
 * counts of the others, and the message of any failed solve, so that all
 * go on exactly as after solving all three themselves. */
static int share_solves(ms_helfrich *s, double *sols[3], int rc3[3], int its3[3],
                        ms_gmres_ws *ws3[3], long solves0, ms_err e3[3], ms_err *err)
{
    const int P = ms_par_size(), me = ms_par_rank(), nv = s->mesh.nv;
    const int per = 4 * nv + 6;
    int *counts = calloc((size_t)P, sizeof(int)), *displs = calloc((size_t)P, sizeof(int));
    double *buf = malloc(3 * (size_t)per * sizeof(double));
    if (!counts || !displs || !buf) {
        free(counts);
        free(displs);
        free(buf);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory sharing the surface solves");
    }
    for (int r = 0; r < 3; ++r) /* ranks below P - 3 solve none and send nothing */
        counts[solver_rank(r, P)] += per;
    for (int q = 1; q < P; ++q)
        displs[q] = displs[q - 1] + counts[q - 1];
    /* rank q's block holds its right-hand sides in ascending order */
    for (int r = 0; r < 3; ++r) {
        double *p = buf + share_offset(r, P, displs, per);
        if (solver_rank(r, P) != me)
            continue;
        memcpy(p, sols[r], 4 * (size_t)nv * sizeof(double));
        p[4 * nv] = rc3[r];
        p[4 * nv + 1] = its3[r];
        p[4 * nv + 2] = (double)(r == 0 ? ws3[0]->n_solves - solves0 : ws3[r]->n_solves);
        /* what only a rank with the factors knows (solves_none): the same
         * on every rank that solves */
        p[4 * nv + 3] = s->lu_cost;
        p[4 * nv + 4] = (double)s->n_prefactor;
        p[4 * nv + 5] = (double)s->n_factor;
    }
    ms_par_allgatherv(buf + displs[me], counts[me], buf, counts, displs);
    for (int r = 0; r < 3; ++r) {
        const double *p = buf + share_offset(r, P, displs, per);
        if (solver_rank(r, P) == me)
            continue;
        memcpy(sols[r], p, 4 * (size_t)nv * sizeof(double));
        rc3[r] = (int)p[4 * nv];
        its3[r] = (int)p[4 * nv + 1];
        if (r == 0)
            ws3[0]->n_solves = solves0 + (long)p[4 * nv + 2];
        else
            ws3[r]->n_solves = (long)p[4 * nv + 2];
        if (r == 0) { /* as the ranks with factors have them */
            s->lu_cost = p[4 * nv + 3];
            s->n_prefactor = (long)p[4 * nv + 4];
            s->n_factor = (long)p[4 * nv + 5];
        }
    }
    free(buf);
    free(counts);
    free(displs);
    for (int r = 0; r < 3; ++r) /* a hard failure: its message, from the rank that met it */
        if (rc3[r] < 0)
            ms_par_bcast(&e3[r], sizeof e3[r], solver_rank(r, P));
    return MS_OK;
}

int ms_helfrich_step(ms_helfrich *s, double dt, ms_err *err)
{
    if (!(dt > 0) || !isfinite(dt))
        return ms_err_set(err, MS_ERR_ARG, "time step %g must be positive", dt);
    const int nv = s->mesh.nv, n3 = 3 * nv;
    /* --- watchdog on the input: a NaN/Inf in kappa or X^n would only show
     * up later as a failed factorisation or a non-finite solve, without
     * saying where it came from */
    for (int i = 0; i < nv; ++i) {
        const double *xi = s->mesh.x + 3 * i;
        if (!isfinite(s->kappa[i]))
            return ms_err_set(err, MS_ERR_NUMERIC,
                              "step %ld (t = %g): kappa = %g at surface vertex %d is not finite "
                              "(input of the surface step)",
                              s->step + 1, s->t + dt, s->kappa[i], i);
        if (!isfinite(xi[0]) || !isfinite(xi[1]) || !isfinite(xi[2]))
            return ms_err_set(err, MS_ERR_NUMERIC,
                              "step %ld (t = %g): surface vertex %d is at (%g, %g, %g), not "
                              "finite (input of the surface step)",
                              s->step + 1, s->t + dt, i, xi[0], xi[1], xi[2]);
    }
    const ms_geom *g = &s->geom;
    double *rhs = s->work, *sol0 = rhs + 4 * nv, *solA = sol0 + 4 * nv, *solV = solA + 4 * nv;
    double *X0 = solV + 4 * nv, *XA = X0 + n3, *XV = XA + n3, *Xn = XV + n3;
    double *gA = Xn + n3, *gV = gA + n3, *rhs_more = gV + n3; /* [2][4 nv] */
    double t0 = now();

    /* --- assemble the (H, X) system on Gamma^n --- */
    assemble_system(s, dt);
    double t1 = now();
    s->timers.assemble += t1 - t0;

    /* --- three right-hand sides, solved by GMRES preconditioned with the
     * factorisation of an earlier step's matrix.  When to refactor is a
     * renewal problem: with F the cost of a factorisation and s_k the
     * solves of step k since it, refactor as soon as the current step's
     * solves exceed the running average (F + sum s_k)/steps.  Costs are
     * counted in solves (F from UMFPACK's flop counts), never in seconds,
     * so runs are reproducible.  Also refactor when dt changed or after
     * max_lu_age steps.  Previous solutions are the initial guesses. */
    double *sols[3] = {sol0, solA, solV};
    int need = refactor_due(s, dt);
    const int P_all = s->distributed ? ms_par_size() : 1;
    if (P_all > 3) {
        /* a rank without factors assumed that a factorisation ahead
         * succeeded (ms_helfrich_prefactor): if it failed on the ranks with
         * factors, all factorise now */
        long nd = need;
        ms_par_allreduce(&nd, 1, MS_PAR_MAX);
        need = (int)nd;
    }
    int rc = MS_OK;
    double step_solves = 0;
    for (int attempt = 0; attempt < 2; ++attempt) {
        ms_err e;
        if (need) {
            double tf = now();
            rc = factorise(s, dt, &e);
            if (P_all > 3) /* the failure of the ranks with factors, on every rank */
                rc = ms_par_agree(rc, &e);
            s->timers.factor += now() - tf;
            if (rc < 0)
                return solver_error(s, dt, rc, "factorisation", &e, err);
        }
        long solves0 = s->gmres.n_solves;
        double ts = now();
        /* The three solves share the factorisation and nothing else (own
         * right-hand side, initial guess, GMRES workspace; ms_lu_solve is
         * reentrant), so they run on up to three threads.  Each is the same
         * computation on any number of threads, and errors are reported in
         * the order of the right-hand sides, so results and messages do not
         * depend on the thread count. */
        int rescale = 0;
        for (int i = 0; i < nv; ++i) {
            double k0 = s->lu_kappa[i], k = s->kappa[i];
            s->kappa_ratio[i] = k0 > 0 && k > 0 ? k0 / k : 1.0;
            rescale |= s->kappa_ratio[i] != 1.0;
        }
        rescaled_lu prec = {&s->lu, &s->L, rescale && s->kappa_rescale ? s->kappa_ratio : NULL,
                            nv};
        const ms_precond M = {rescaled_lu_apply, &prec, NULL};
        double *rhs3[3] = {rhs, rhs_more, rhs_more + 4 * (size_t)nv};
        ms_gmres_ws *ws3[3] = {&s->gmres, &s->gmres_more[0], &s->gmres_more[1]};
        int rc3[3], its3[3];
        ms_err e3[3];
        /* distributed (the coupled model under MPI, every rank stepping the
         * same surface): rank solver_rank(r, P) solves right-hand side r, and
         * the solutions, counts and status are then shared (share_solves) */
        const int P = s->distributed ? ms_par_size() : 1, me = P > 1 ? ms_par_rank() : 0;
        int nthr = 1;
#ifdef _OPENMP
        nthr = omp_get_max_threads() < 3 ? omp_get_max_threads() : 3;
#endif
#pragma omp parallel for schedule(dynamic, 1) num_threads(nthr) if (nv >= 1000)
        for (int r = 0; r < 3; ++r) {
            if (solver_rank(r, P) != me)
                continue;
            double *b = rhs3[r];
            for (int i = 0; i < nv; ++i) {
                const double *om = g->omega + 3 * i, *xi = s->mesh.x + 3 * i;
                b[4 * i] = r == 0   ? g->mass[i] * (om[0] * xi[0] + om[1] * xi[1] + om[2] * xi[2]) / dt
                           : r == 1 ? g->mass[i] * g->H[i]
                                    : -g->mass[i];
                b[4 * i + 1] = b[4 * i + 2] = b[4 * i + 3] = 0;
            }
            /* a non-finite initial guess (e.g. from a damaged checkpoint)
             * could never converge: start that one from zero */
            for (int k = 0; k < 4 * nv; ++k)
                if (!isfinite(sols[r][k])) {
                    memset(sols[r], 0, 4 * (size_t)nv * sizeof(double));
                    break;
                }
            its3[r] = 0;
            rc3[r] = ms_gmres_prec(&s->L, &M, b, sols[r], 1e-10, 60, &its3[r], ws3[r], &e3[r]);
        }
        if (P > 1 && (rc = share_solves(s, sols, rc3, its3, ws3, solves0, e3, err)) < 0)
            return rc;
        s->gmres.n_solves += s->gmres_more[0].n_solves + s->gmres_more[1].n_solves;
        s->gmres_more[0].n_solves = s->gmres_more[1].n_solves = 0; /* counted in s->gmres */
        int worst = 0, failed = 0;
        for (int r = 0; r < 3; ++r) {
            if (rc3[r] < 0)
                return solver_error(s, dt, rc3[r], "GMRES", &e3[r], err);
            if (its3[r] > worst)
                worst = its3[r];
            if (rc3[r] == MS_WARN_NOT_CONVERGED)
                failed = 1;
        }
        s->timers.solve += now() - ts;
        s->gmres_iters = worst;
        step_solves = (double)(s->gmres.n_solves - solves0);
        if (!failed)
            break;
        if (need) {
            forget_guesses(s);
            return ms_err_set(err, MS_ERR_SOLVE,
                              "step %ld (t = %g): the surface system did not converge even "
                              "with a fresh factorisation (GMRES, 60 iterations)",
                              s->step + 1, s->t + dt);
        }
        need = 1;
    }
    s->lu_age++;
    s->lu_cost += step_solves;
    if (s->lu_age >= 2 && step_solves > s->lu_cost / s->lu_age)
        s->lu_age = s->max_lu_age; /* refactor next step */
    double t3 = now();

    for (int i = 0; i < nv; ++i)
        for (int d = 0; d < 3; ++d) {
            X0[3 * i + d] = sol0[4 * i + 1 + d];
            XA[3 * i + d] = solA[4 * i + 1 + d];
            XV[3 * i + d] = solV[4 * i + 1 + d];
        }
    memcpy(Xn, s->mesh.x, (size_t)n3 * sizeof(double));

    /* --- multipliers: linearised drift-correcting constraints --- */
    double Vt = ms_helfrich_volume_target(s, s->t + dt), A0 = s->opts.area_target;
    double a11 = 0, a12 = 0, a21 = 0, a22 = 0, b1 = (Vt - g->volume) / dt,
           b2 = (A0 - g->area) / dt;
    for (int i = 0; i < nv; ++i) {
        const double *om = g->omega + 3 * i;
        double v0 = 0, vA = 0, vV = 0;
        for (int d = 0; d < 3; ++d) {
            v0 += om[d] * (X0[3 * i + d] - Xn[3 * i + d]) / dt;
            vA += om[d] * XA[3 * i + d] / dt;
            vV += om[d] * XV[3 * i + d] / dt;
        }
        double Mi = g->mass[i], Hi = g->H[i];
        b1 -= Mi * v0;
        a11 += Mi * vA;
        a12 += Mi * vV;
        b2 += Mi * Hi * v0;
        a21 -= Mi * Hi * vA;
        a22 -= Mi * Hi * vV;
    }
    double det = a11 * a22 - a12 * a21;
    if (!(fabs(det) > 0) || !isfinite(det))
        return ms_err_set(err, MS_ERR_NUMERIC,
                          "step %ld (t = %g): area and volume constraints are degenerate "
                          "(det %.3g of the multiplier system): an exact sphere cannot "
                          "change its volume at fixed area — start from a perturbed shape; "
                          "else check kappa and the time step",
                          s->step + 1, s->t + dt, det);
    double lA = (b1 * a22 - a12 * b2) / det, lV = (a11 * b2 - a21 * b1) / det;

    /* --- Newton refinement: exact discrete area and volume --- */
    double *Xc = gV + n3; /* candidate positions */
    int it = 0;
    double Ac = 0, Vc = 0;
    combine(Xc, n3, X0, XA, XV, lA, lV);
    if (s->opts.exact_constraints) {
        const double scaleV = fabs(Vt) > 0 ? fabs(Vt) : 1, scaleA = A0;
        for (it = 0; it < 20; ++it) {
            area_volume_grad(&s->mesh, Xc, &Ac, &Vc, gA, gV);
            double r1 = Vc - Vt, r2 = Ac - A0;
            if (fabs(r1) <= 1e-14 * scaleV && fabs(r2) <= 1e-14 * scaleA)
                break;
            double j11 = 0, j12 = 0, j21 = 0, j22 = 0;
            for (int k = 0; k < n3; ++k) {
                j11 += gV[k] * XA[k];
                j12 += gV[k] * XV[k];
                j21 += gA[k] * XA[k];
                j22 += gA[k] * XV[k];
            }
            double dj = j11 * j22 - j12 * j21;
            if (!(fabs(dj) > 0))
                break;
            lA -= (r1 * j22 - j12 * r2) / dj;
            lV -= (j11 * r2 - j21 * r1) / dj;
            combine(Xc, n3, X0, XA, XV, lA, lV);
        }
        area_volume_grad(&s->mesh, Xc, &Ac, &Vc, gA, gV);
        if (!(fabs(Vc - Vt) <= 1e-10 * scaleV && fabs(Ac - A0) <= 1e-10 * scaleA))
            return ms_err_set(err, MS_ERR_NUMERIC,
                              "step %ld (t = %g): area/volume constraint could not be met "
                              "(relative residuals %.3g, %.3g after %d Newton iterations); "
                              "reduce the time step",
                              s->step + 1, s->t + dt, (Ac - A0) / scaleA, (Vc - Vt) / scaleV, it);
    }
    double t4 = now();
    s->timers.constraints += t4 - t3;

    /* --- watchdogs on the candidate --- */
    for (int k = 0; k < n3; ++k)
        if (!isfinite(Xc[k]))
            return ms_err_set(err, MS_ERR_NUMERIC, "step %ld (t = %g): vertex %d became NaN/Inf",
                              s->step + 1, s->t + dt, k / 3);
    for (int t = 0; t < s->mesh.nf; ++t) {
        const int *q = s->mesh.f + 3 * t;
        const double *p0 = Xc + 3 * q[0], *p1 = Xc + 3 * q[1], *p2 = Xc + 3 * q[2];
        double u[3], w[3];
        for (int d = 0; d < 3; ++d) {
            u[d] = p1[d] - p0[d];
            w[d] = p2[d] - p0[d];
        }
        double n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                       u[0] * w[1] - u[1] * w[0]};
        const double *no = g->face_normal + 3 * t;
        double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        if (!(n[0] * no[0] + n[1] * no[1] + n[2] * no[2] > 0) || !(len > 1e-12 * g->face_area[t]))
            return ms_err_set(err, MS_ERR_NUMERIC,
                              "step %ld (t = %g): triangle %d inverted or degenerated "
                              "(vertices %d %d %d); reduce the time step or refine the mesh",
                              s->step + 1, s->t + dt, t, q[0], q[1], q[2]);
    }

    /* --- accept --- */
    for (int i = 0; i < nv; ++i) {
        const double *nu = g->normal + 3 * i;
        double dv = 0;
        for (int d = 0; d < 3; ++d)
            dv += nu[d] * (Xc[3 * i + d] - Xn[3 * i + d]);
        s->vn[i] = dv / dt;
        s->H[i] = sol0[4 * i] + lA * solA[4 * i] + lV * solV[4 * i];
    }
    memcpy(s->mesh.x, Xc, (size_t)n3 * sizeof(double));
    rc = ms_geom_refresh(&s->geom, &s->mesh, err);
    if (rc < 0) {
        memcpy(s->mesh.x, Xn, (size_t)n3 * sizeof(double));
        ms_geom_refresh(&s->geom, &s->mesh, NULL);
        return rc;
    }
    s->timers.geometry += now() - t4;
    s->lambda_A = lA;
    s->lambda_V = lV;
    s->newton_iters = it;
    s->t += dt;
    s->step++;
    s->energy = ms_geom_bending_energy(&s->geom, s->kappa);
    return MS_OK;
}

void ms_helfrich_reset_solver(ms_helfrich *s)
{
    if (s->lu_valid)
        s->lu_age = s->max_lu_age; /* refactor at the next step */
    s->lu_cost = 0;
}
