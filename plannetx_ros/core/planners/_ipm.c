/* Primal-dual interior-point solver for one convex longitudinal OCP (fixed speed-limit pattern).
 *
 * Structure exploited (HPIPM-like): the KKT system of every Newton step is solved by a Riccati
 * recursion over the N stages (cost O(N) with 4x4 blocks); slack variables of the soft
 * constraints are eliminated per stage in closed form. Mehrotra predictor-corrector, one
 * factorisation per iteration. Dynamics are kept exactly satisfied (states are rolled out from
 * the controls), so only inequality residuals are driven to zero.
 *
 * Problem (stages k = 1..N; x = [s, v, a, j], u = snap):
 *   min  sum_{k<N} wa_k a_k^2 + wj_k j_k^2 + wu_k u_k^2 - ws_k s_k + wa_N a_N^2 + wj_N j_N^2 - ws_N s_N
 *        + sum_k wd zeta_k^2 + waN zetaA^2 + rho sum sigma
 *   s.t. x_{k+1} = A x_k + B u_k, x_0 given
 *        sg_m (x_k[comp_m] - b_km) <= sigma_km, sigma_km >= 0      (8 exact-penalty box rows)
 *        (v^2 - vl^2)/(2 ab) + v tb + s - sl <= zeta_k,  dmin + s - sl <= zeta_k,  zeta_k >= 0
 *        |a_N| <= zetaA
 * Rows with |b| >= 1e19 (or no lead) are absent.
 */
#define _POSIX_C_SOURCE 199309L   /* clock_gettime (plx_bnb's time limit) under -std=c99 */
#include <math.h>
#include <stddef.h>
#include <string.h>
#include <time.h>

#include "_ipm.h"
#ifdef PLX_DEBUG
#include <stdio.h>
#endif

#define NR PLX_NR   /* rows per stage (enum plx_row) */
#define NB PLX_NB   /* exact-penalty box rows per stage (enum plx_bound) */
#define NE PLX_NE   /* extra variables per stage: sigma[8], zeta, zetaA (last stage only) */
#define BIG PLX_BIG
#define PLX_LANES 8   /* fixed accumulators of the sum reductions (complementarity) */

static const int COMP[NB] = {1, 1, 2, 2, 3, 3, 0, 0};
static const double SG[NB] = {1, -1, 1, -1, 1, -1, 1, -1};

typedef struct {
    int N;
    const double *A, *B, *x0, *wa, *wj, *wu, *ws;
    double wd, waN, rho, dmin, tb, ab;
    const double *bnd;   /* N*8 */
    int has_lead;
    const double *lead;  /* N*2: sl, vl of stages 1..N */
    unsigned char *act;  /* N*NR active flags */
} prob_t;

/* Flat per-row reductions over all N * NR rows (absent rows: t = 1, lam = 0, c = -1, zero steps).
 * The max / min reductions are compiled with reassociation (exact in any order: they vectorise);
 * the sums run in PLX_LANES fixed accumulators combined in a fixed order, without reassociation,
 * so every build (any ISA, vector width or optimisation level) rounds them alike. They see finite
 * data (the caller stops on a non-finite residual). */
#define PLX_VEC __attribute__((optimize("associative-math", "no-signed-zeros", "no-trapping-math", "finite-math-only")))
static PLX_VEC double max_residual(int n, const double *C, const double *T) {
    double pr = 0.0;
    for (int i = 0; i < n; ++i) {
        double r = fabs(C[i] + T[i]);
        pr = r > pr ? r : pr;
    }
    return pr;
}

/* sum_i (T_i + a DT_i) (L_i + a DL_i) (a = 0: sum T L) in a fixed order */
static double complementarity(int n, const double *T, const double *DT, const double *L, const double *DL, double a) {
    double s[PLX_LANES] = {0.0};
    int i = 0;
    for (; i + PLX_LANES <= n; i += PLX_LANES)
        for (int q = 0; q < PLX_LANES; ++q) s[q] += (T[i + q] + a * DT[i + q]) * (L[i + q] + a * DL[i + q]);
    for (int q = 0; i < n; ++i, ++q) s[q] += (T[i] + a * DT[i]) * (L[i] + a * DL[i]);
    return ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
}

static void residuals(int n, const double *C, const double *T, const double *L, const double *DT, const double *DL,
                      double *prim, double *musum) {
    *prim = max_residual(n, C, T);
    *musum = complementarity(n, T, DT, L, DL, 0.0);
}

static PLX_VEC double ratio_test(int n, const double *T, const double *DT, const double *L, const double *DL, double amax) {
    for (int i = 0; i < n; ++i) {
        double dti = DT[i] < 0 ? DT[i] : -1.0, dli = DL[i] < 0 ? DL[i] : -1.0;
        double rt = DT[i] < 0 ? -T[i] / dti : 1.0;
        double rl = DL[i] < 0 ? -L[i] / dli : 1.0;
        amax = rt < amax ? rt : amax;
        amax = rl < amax ? rl : amax;
    }
    return amax;
}

static double affine_mu(int n, const double *T, const double *DT, const double *L, const double *DL, double a) {
    return complementarity(n, T, DT, L, DL, a);
}

static void rollout(const prob_t *p, const double *U, double *X) {
    const double *A = p->A, *B = p->B;
    memcpy(X, p->x0, 4 * sizeof(double));
    for (int k = 0; k < p->N; ++k) {
        const double *x = X + 4 * k;
        double *y = X + 4 * (k + 1);
        for (int i = 0; i < 4; ++i)
            y[i] = A[4 * i] * x[0] + A[4 * i + 1] * x[1] + A[4 * i + 2] * x[2] + A[4 * i + 3] * x[3] + B[i] * U[k];
    }
}

/* Row values c (<= 0 is feasible) at stage k (1-based) for state x and extras e. */
static void rows(const prob_t *p, int k, const double *x, const double *e, double *c) {
    const double *b = p->bnd + NB * (k - 1);
    const unsigned char *act = p->act + NR * (k - 1);
    for (int m = 0; m < NB; ++m) {
        if (!act[m]) continue;
        c[m] = SG[m] * (x[COMP[m]] - b[m]) - e[m];
        c[NB + m] = -e[m];
    }
    if (act[PLX_ROW_BRAKE]) {
        double sl = p->lead[2 * (k - 1)], vl = p->lead[2 * (k - 1) + 1];
        c[PLX_ROW_BRAKE] = (x[1] * x[1] - vl * vl) / (2.0 * p->ab) + x[1] * p->tb + x[0] - sl - e[PLX_E_ZETA];
        c[PLX_ROW_GAP] = p->dmin + x[0] - sl - e[PLX_E_ZETA];
        c[PLX_ROW_ZETA] = -e[PLX_E_ZETA];
    }
    if (act[PLX_ROW_AN_HI]) {
        c[PLX_ROW_AN_HI] = x[2] - e[PLX_E_ZETA_A];
        c[PLX_ROW_AN_LO] = -x[2] - e[PLX_E_ZETA_A];
    }
}

/* Gradient of row i w.r.t. x (4) and its extra-variable index (or -1) with coefficient -1. */
static int row_grad(const prob_t *p, int i, const double *x, double *g) {
    g[0] = g[1] = g[2] = g[3] = 0.0;
    if (i < NB) { g[COMP[i]] = SG[i]; return i; }
    if (i < 2 * NB) return i - NB;
    if (i == PLX_ROW_BRAKE) { g[0] = 1.0; g[1] = x[1] / p->ab + p->tb; return PLX_E_ZETA; }
    if (i == PLX_ROW_GAP) { g[0] = 1.0; return PLX_E_ZETA; }
    if (i == PLX_ROW_ZETA) return PLX_E_ZETA;
    if (i == PLX_ROW_AN_HI) { g[2] = 1.0; return PLX_E_ZETA_A; }
    g[2] = -1.0; return PLX_E_ZETA_A; /* i == PLX_ROW_AN_LO */
}

static double objective(const prob_t *p, const double *U, const double *X, const double *E) {
    double f = 0.0;
    int N = p->N;
    for (int k = 0; k <= N; ++k) {
        const double *x = X + 4 * k;
        f += p->wa[k] * x[2] * x[2] + p->wj[k] * x[3] * x[3] - p->ws[k] * x[0];
        if (k < N) f += p->wu[k] * U[k] * U[k];
    }
    for (int k = 1; k <= N; ++k) {
        const double *e = E + NE * (k - 1);
        const unsigned char *act = p->act + NR * (k - 1);
        for (int m = 0; m < NB; ++m) if (act[m]) f += p->rho * e[m];
        if (act[PLX_ROW_BRAKE]) f += p->wd * e[PLX_E_ZETA] * e[PLX_E_ZETA];
        if (act[PLX_ROW_AN_HI]) f += p->waN * e[PLX_E_ZETA_A] * e[PLX_E_ZETA_A];
    }
    return f;
}

/* Cost gradient w.r.t. extra variable q at stage k. */
static inline double egrad(const prob_t *p, int q, double ev) {
    if (q < NB) return p->rho;
    if (q == PLX_E_ZETA) return 2.0 * p->wd * ev;
    return 2.0 * p->waN * ev;
}
static inline double ehess(const prob_t *p, int q) {
    if (q < NB) return 0.0;
    if (q == PLX_E_ZETA) return 2.0 * p->wd;
    return 2.0 * p->waN;
}

/* One backward Riccati step for x+ = A x + B u with control weight 2 wu: from the next stage's
 * value Hessian Pn, M = A' Pn B and Gi = 1 / (2 wu + B' Pn B); if Pk is given, also
 * Pk = Q + A' Pn A - M M' Gi (symmetric: the upper triangle, mirrored). Returns 0 when the pivot
 * is not positive and finite. Shared by the IPM's factorisation and the dual bound. */
static inline __attribute__((always_inline)) int riccati_step(const double *A, const double *B, double wu, const double *Pn, const double *Q,
                                                                    double *M, double *Gi, double *Pk) {
    double PB[4], PA[16];
    for (int i = 0; i < 4; ++i) PB[i] = Pn[4 * i] * B[0] + Pn[4 * i + 1] * B[1] + Pn[4 * i + 2] * B[2] + Pn[4 * i + 3] * B[3];
    double G = 2.0 * wu + B[0] * PB[0] + B[1] * PB[1] + B[2] * PB[2] + B[3] * PB[3];
    if (!(G > 0.0) || !isfinite(G)) return 0;
    for (int r = 0; r < 4; ++r) M[r] = A[r] * PB[0] + A[4 + r] * PB[1] + A[8 + r] * PB[2] + A[12 + r] * PB[3];
    const double gi = 1.0 / G;
    *Gi = gi;
    if (!Pk) return 1;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j)
            PA[4 * i + j] = Pn[4 * i] * A[j] + Pn[4 * i + 1] * A[4 + j] + Pn[4 * i + 2] * A[8 + j] + Pn[4 * i + 3] * A[12 + j];
    for (int i = 0; i < 4; ++i)
        for (int j = i; j < 4; ++j)
            Pk[4 * i + j] = Pk[4 * j + i] = Q[4 * i + j] + A[i] * PA[j] + A[4 + i] * PA[4 + j] + A[8 + i] * PA[8 + j] + A[12 + i] * PA[12 + j] - M[i] * M[j] * gi;
    return 1;
}

/* Forward pass of a Riccati solve: u_k = -(g_k + M_k' x_k) Gi_k, x_{k+1} = A x_k + B u_k from x_0
 * (written to X[0..3]; X holds N+1 states, U N controls). */
static inline __attribute__((always_inline)) void riccati_forward(int N, const double *A, const double *B, const double *Mk,
                                                                  const double *gk, const double *Gk, double *X, double *U) {
    for (int k = 0; k < N; ++k) {
        const double *x = X + 4 * k, *M = Mk + 4 * k;
        double u = -(gk[k] + M[0] * x[0] + M[1] * x[1] + M[2] * x[2] + M[3] * x[3]) * Gk[k];
        U[k] = u;
        double *y = X + 4 * (k + 1);
        for (int i = 0; i < 4; ++i)
            y[i] = A[4 * i] * x[0] + A[4 * i + 1] * x[1] + A[4 * i + 2] * x[2] + A[4 * i + 3] * x[3] + B[i] * u;
    }
}

/* Lagrangian dual bound g(lam) = min over (U, sigma, zeta) of the Lagrangian at multipliers lam,
 * a valid lower bound on the optimum for any lam >= 0 (weak duality). The multipliers are made
 * dual feasible first: a box row's lam is clipped to [0, rho] and its sigma >= 0 row takes
 * rho - lam (so sigma drops out); the zeta >= 0 rows get 0 and zeta, zetaA are minimised in
 * closed form; what is left is a convex LQ problem in U, solved by one Riccati recursion.
 * Used to stop a solve early once it is proven to end above the branch-and-bound incumbent.
 * Scratch: (N+1)*16 + N*4 + 2N + (N+1)*4 + N doubles at wk. */
static double dual_bound(const prob_t *p, const double *L, double *wk) {
    const int N = p->N;
    const double *A = p->A, *B = p->B;
    double *Pm = wk, *Mk = Pm + 16 * (N + 1), *Gk = Mk + 4 * N, *gk = Gk + N;
    double *Xd = gk + N, *Ud = Xd + 4 * (N + 1);
    double cst = 0.0;
    /* stage terms: Q_k = diag(0, l16/ab, 2wa, 2wj), linear q_k; built on the fly in the backward pass */
    double pvec[4] = {0, 0, 0, 0};
    for (int k = N; k >= 0; --k) {
        double Q[16] = {0}, q[4] = {0, 0, 0, 0};
        if (k >= 1) {
            const unsigned char *a = p->act + NR * (k - 1);
            const double *l = L + NR * (k - 1);
            const double *b = p->bnd + NB * (k - 1);
            Q[10] = 2.0 * p->wa[k];
            Q[15] = 2.0 * p->wj[k];
            q[0] = -p->ws[k];
            for (int m = 0; m < NB; ++m) if (a[m]) {
                double lm = l[m] < 0.0 ? 0.0 : (l[m] > p->rho ? p->rho : l[m]);
                q[COMP[m]] += SG[m] * lm;
                cst -= SG[m] * lm * b[m];
            }
            if (a[PLX_ROW_BRAKE]) {
                double l16 = l[PLX_ROW_BRAKE] > 0.0 ? l[PLX_ROW_BRAKE] : 0.0, l17 = l[PLX_ROW_GAP] > 0.0 ? l[PLX_ROW_GAP] : 0.0;
                double sl = p->lead[2 * (k - 1)], vl = p->lead[2 * (k - 1) + 1];
                Q[5] += l16 / p->ab;
                q[0] += l16 + l17;
                q[1] += l16 * p->tb;
                cst += -l16 * (vl * vl / (2.0 * p->ab) + sl) + l17 * (p->dmin - sl)
                       - (l16 + l17) * (l16 + l17) / (4.0 * p->wd);
            }
            if (a[PLX_ROW_AN_HI]) {
                double l19 = l[PLX_ROW_AN_HI] > 0.0 ? l[PLX_ROW_AN_HI] : 0.0, l20 = l[PLX_ROW_AN_LO] > 0.0 ? l[PLX_ROW_AN_LO] : 0.0;
                q[2] += l19 - l20;
                cst -= (l19 + l20) * (l19 + l20) / (4.0 * p->waN);
            }
        }
        double *P = Pm + 16 * k;
        if (k == N) { memcpy(P, Q, sizeof Q); memcpy(pvec, q, sizeof q); continue; }
        double *M = Mk + 4 * k;
        if (!riccati_step(A, B, p->wu[k], Pm + 16 * (k + 1), Q, M, &Gk[k], k ? P : NULL)) return -INFINITY;
        double g = B[0] * pvec[0] + B[1] * pvec[1] + B[2] * pvec[2] + B[3] * pvec[3];
        gk[k] = g;
        if (k == 0) break;
        double np[4];
        for (int r = 0; r < 4; ++r)
            np[r] = q[r] + A[r] * pvec[0] + A[4 + r] * pvec[1] + A[8 + r] * pvec[2] + A[12 + r] * pvec[3] - M[r] * g * Gk[k];
        memcpy(pvec, np, sizeof np);
    }
    /* forward: the minimiser, then the Lagrangian evaluated there */
    memcpy(Xd, p->x0, 4 * sizeof(double));
    riccati_forward(N, A, B, Mk, gk, Gk, Xd, Ud);
    double f = cst;
    for (int k = 0; k <= N; ++k) {
        const double *x = Xd + 4 * k;
        f += p->wa[k] * x[2] * x[2] + p->wj[k] * x[3] * x[3] - p->ws[k] * x[0];
        if (k < N) f += p->wu[k] * Ud[k] * Ud[k];
        if (k == 0) continue;
        const unsigned char *a = p->act + NR * (k - 1);
        const double *l = L + NR * (k - 1);
        for (int m = 0; m < NB; ++m) if (a[m]) {
            double lm = l[m] < 0.0 ? 0.0 : (l[m] > p->rho ? p->rho : l[m]);
            f += SG[m] * lm * x[COMP[m]];
        }
        if (a[PLX_ROW_BRAKE]) {
            double l16 = l[PLX_ROW_BRAKE] > 0.0 ? l[PLX_ROW_BRAKE] : 0.0, l17 = l[PLX_ROW_GAP] > 0.0 ? l[PLX_ROW_GAP] : 0.0;
            f += l16 * (x[1] * x[1] / (2.0 * p->ab) + x[1] * p->tb + x[0]) + l17 * x[0];
        }
        if (a[PLX_ROW_AN_HI]) {
            double l19 = l[PLX_ROW_AN_HI] > 0.0 ? l[PLX_ROW_AN_HI] : 0.0, l20 = l[PLX_ROW_AN_LO] > 0.0 ? l[PLX_ROW_AN_LO] : 0.0;
            f += (l19 - l20) * x[2];
        }
    }
    return isfinite(f) ? f : -INFINITY;
}

/* Doubles of plx_solve's workspace that it zeroes first: the row arrays (5 N NR), Riccati and
 * stage blocks, extras (3 N NE), 64 spare, and the dual_bound scratch ((N+1) 20 + 7 N). The
 * initial-control trials use N more after them (plx_work_size). */
static size_t zeroed_work(int N) {
    return (size_t)N * NR * 5 + (size_t)N * (16 + 4 + 4 + 3) + (size_t)(N + 1) * 16 + (size_t)N * NE * 3 + 64
           + (size_t)(N + 1) * 20 + (size_t)N * 7;
}

/*
 * Returns 0 converged, 1 iteration limit, 2 numerical failure, 4 cut off: a dual bound proved the
 * optimum to be above scal[10] (then info[0] is that bound, not an objective).
 * scal = [wd, waN, rho, dmin, tb, ab, tol, mu0, lam_dist0, tau_min, cutoff];
 * info out = [obj, iters, stat, prim, mu, max_zeta, max_sigma, dual bound evaluations].
 * warm: 0 cold, 1 from the iterate U, E, T, L given, 2 from the controls U given (the rest cold).
 */
int plx_solve(int N, const double *A, const double *B, const double *x0,
              const double *wa, const double *wj, const double *wu, const double *ws,
              const double *scal, int max_iter, const double *bnd, int has_lead, const double *lead,
              int warm, double *U, double *E, double *T, double *L, double *X, double *info,
              double *work, unsigned char *actbuf) {
    prob_t p = {N, A, B, x0, wa, wj, wu, ws, scal[0], scal[1], scal[2], scal[3], scal[4], scal[5],
                bnd, has_lead, lead, NULL};
    const double tol = scal[6];
    const double loose = 1e-6;   /* accepted when numerics stall (status 3) */
    int status = 1, it = 0, last_loose = 0;
    const int nrow = N * NR;
    /* caller-owned workspace (plx_work_size doubles, N * NR bytes): no allocation in a solve */
    const size_t nd = zeroed_work(N);
    double *ws_mem = work;
    unsigned char *act = actbuf;
    if (!ws_mem || !act) return 2;
    memset(ws_mem, 0, nd * sizeof(double));
    memset(act, 0, (size_t)nrow);
    p.act = act;
    double *C = ws_mem;            /* row values */
    double *W = C + nrow;          /* lam / t */
    double *NU = W + nrow;         /* rhs multipliers */
    double *DT = NU + nrow;        /* delta t */
    double *DL = DT + nrow;        /* delta lam */
    double *Pm = DL + nrow;        /* (N+1)*16 value Hessians */
    double *Mk = Pm + 16 * (N + 1);/* N*4 */
    double *Gk = Mk + 4 * N;       /* N */
    double *gk = Gk + N;           /* N */
    double *dU = gk + N;           /* N */
    double *Qf = dU + N;           /* N*16 full stage Hessians (stages 1..N) */
    double *dX = Qf + 16 * N;      /* (N+1)*4 ... uses the 4 slots */
    double *dE = dX + 4 * (N + 1); /* N*NE */
    double *He = dE + NE * N;      /* N*NE: eliminated extra Hessians */
    double *ge = He + NE * N;      /* N*NE: eliminated extra gradients */
    double *Dw = ge + NE * N;      /* dual_bound scratch */

    /* active rows */
    int m_act = 0;
    for (int k = 1; k <= N; ++k) {
        unsigned char *a = act + NR * (k - 1);
        const double *b = bnd + NB * (k - 1);
        for (int m = 0; m < NB; ++m) if (fabs(b[m]) < BIG) { a[m] = 1; a[NB + m] = 1; m_act += 2; }
        if (has_lead) { a[PLX_ROW_BRAKE] = a[PLX_ROW_GAP] = a[PLX_ROW_ZETA] = 1; m_act += 3; }
        if (k == N) { a[PLX_ROW_AN_HI] = a[PLX_ROW_AN_LO] = 1; m_act += 2; }
    }

    const int primal_only = warm == 2;   /* controls given, slacks and multipliers cold */
    if (primal_only) warm = 0;
    if (!warm && !primal_only) {
        /* Initial controls: jerk-limited tracking of a constant acceleration target (then a -> 0
         * at standstill). Targets from 0 down to a_min are tried; the first that keeps the
         * safety distance (or the least-violating one) starts the iteration. */
        double h = A[1]; /* A[0][1] = t_d */
        double targets[5] = {0.0, -1.0, -2.5, -4.0, -1e3};
        double best_viol = INFINITY;
        double *Ut = ws_mem + nd;   /* N doubles past the zeroed part */
        for (int ti = 0; ti < 5; ++ti) {
            double x[4]; memcpy(x, x0, sizeof x);
            double viol = 0.0;
            for (int k = 0; k < N; ++k) {
                const double *b = bnd + NB * k;
                double at = targets[ti];
                if (fabs(b[PLX_A_LO]) < BIG && at < b[PLX_A_LO]) at = b[PLX_A_LO];
                double jlo = fabs(b[PLX_J_LO]) < BIG ? b[PLX_J_LO] : -1e3, jhi = fabs(b[PLX_J_HI]) < BIG ? b[PLX_J_HI] : 1e3;
                /* release the brake in time to reach v = 0 with a = 0 */
                if (x[2] < 0 && x[1] <= x[2] * x[2] / (2.0 * jhi) + 1e-9) at = 0.0;
                double jt = (at - x[2]) / (2.0 * h);
                if (jt > jhi) jt = jhi;
                if (jt < jlo) jt = jlo;
                Ut[k] = (jt - x[3]) / h;
                double y[4];
                for (int i = 0; i < 4; ++i)
                    y[i] = A[4 * i] * x[0] + A[4 * i + 1] * x[1] + A[4 * i + 2] * x[2] + A[4 * i + 3] * x[3] + B[i] * Ut[k];
                memcpy(x, y, sizeof x);
                if (has_lead) {
                    double sl = lead[2 * k], vl = lead[2 * k + 1];
                    double c1 = (x[1] * x[1] - vl * vl) / (2.0 * p.ab) + x[1] * p.tb + x[0] - sl;
                    double c2 = p.dmin + x[0] - sl;
                    double cm = c1 > c2 ? c1 : c2;
                    if (cm > viol) viol = cm;
                }
            }
            if (viol < best_viol) { best_viol = viol; memcpy(U, Ut, sizeof(double) * (size_t)N); }
            if (viol <= 0.0) break;
        }
    }
    rollout(&p, U, X);
    /* Starting point. Cold: well-centred slacks (t * lam = mu0 on every row, sigma-rows at their
     * exact-penalty multiplier rho - lam). Warm: the given iterate, pushed off the boundary. */
    double mu0 = scal[7];
    if (!warm) {
        /* A start that violates box rows (e.g. above the speed limit) puts t * lam ~ rho * violation / 2
         * on their sigma rows; centring every other row at mu0 = 1 against that makes the first
         * 10-20 steps tiny (measured: step lengths 1e-8 growing 2x per iteration). Centre the
         * other rows at a matching level instead (10 rho * mean violation per row; the factor
         * measured over 1, 3, 10, 30: overspeed cold IPM iterations p95 143 -> 74). */
        double gs = 0.0;
        for (int k = 1; k <= N; ++k) {
            const double *x = X + 4 * k, *b = bnd + NB * (k - 1);
            const unsigned char *a = act + NR * (k - 1);
            for (int m = 0; m < NB; ++m) if (a[m]) { double g = SG[m] * (x[COMP[m]] - b[m]); if (g > 0) gs += g; }
        }
        double ms = 10.0 * p.rho * gs / (m_act ? m_act : 1);
        if (ms > mu0) mu0 = ms;
    }
    for (int k = 1; k <= N; ++k) {
        double *e = E + NE * (k - 1);
        const double *x = X + 4 * k;
        const unsigned char *a = act + NR * (k - 1);
        const double *b = bnd + NB * (k - 1);
        double *t = T + NR * (k - 1), *l = L + NR * (k - 1), *c = C + NR * (k - 1);
        /* rows without a usable previous multiplier (cold start, or inactive in the warm
         * iterate) get the cold initialisation; the others keep lam and re-derive t */
        unsigned char fresh[NR];
        for (int i = 0; i < NR; ++i) fresh[i] = !warm || !(l[i] > 0.0);
        if (warm) {
            /* a warm row whose bound changed (a relaxed or tightened range of the branch-and-bound)
             * can have t * lam far above the rest; restart such a row (and the rows sharing its
             * slack) cold instead (threshold measured over 10..1e5) */
            const double thr = 1e3;
            rows(&p, k, x, e, c);
            unsigned char bad[NR];
            for (int i = 0; i < NR; ++i) {
                double ti = -c[i] > 1e-6 ? -c[i] : 1e-6;
                double li = i >= NB && i < 2 * NB ? p.rho - l[i - NB] : l[i];
                bad[i] = a[i] && !fresh[i] && ti * li > thr;
            }
            for (int m = 0; m < NB; ++m) if (bad[m] || bad[NB + m]) fresh[m] = fresh[NB + m] = 1;
            if (bad[PLX_ROW_BRAKE] || bad[PLX_ROW_GAP] || bad[PLX_ROW_ZETA]) fresh[PLX_ROW_BRAKE] = fresh[PLX_ROW_GAP] = fresh[PLX_ROW_ZETA] = 1;
            if (bad[PLX_ROW_AN_HI] || bad[PLX_ROW_AN_LO]) fresh[PLX_ROW_AN_HI] = fresh[PLX_ROW_AN_LO] = 1;
        }
        if (!warm) for (int q = 0; q < NE; ++q) e[q] = 0.0;
        for (int m = 0; m < NB; ++m) if (a[m] && (fresh[m] || fresh[NB + m])) {
            double g = SG[m] * (x[COMP[m]] - b[m]);
            e[m] = (g > 0 ? g : 0) + mu0 / p.rho;
            fresh[m] = fresh[NB + m] = 1;
        }
        if (a[PLX_ROW_BRAKE] && (fresh[PLX_ROW_BRAKE] || fresh[PLX_ROW_GAP] || fresh[PLX_ROW_ZETA])) {
            double sl = lead[2 * (k - 1)], vl = lead[2 * (k - 1) + 1];
            double c1 = (x[1] * x[1] - vl * vl) / (2.0 * p.ab) + x[1] * p.tb + x[0] - sl;
            double c2 = p.dmin + x[0] - sl;
            double cm = c1 > c2 ? c1 : c2;
            e[PLX_E_ZETA] = (cm > 0 ? cm : 0) + 1.0;
            fresh[PLX_ROW_BRAKE] = fresh[PLX_ROW_GAP] = fresh[PLX_ROW_ZETA] = 1;
        }
        if (a[PLX_ROW_AN_HI] && (fresh[PLX_ROW_AN_HI] || fresh[PLX_ROW_AN_LO])) { e[PLX_E_ZETA_A] = fabs(x[2]) + 1.0; fresh[PLX_ROW_AN_HI] = fresh[PLX_ROW_AN_LO] = 1; }
        rows(&p, k, x, e, c);
        for (int i = 0; i < NR; ++i) {
            if (!a[i]) { t[i] = 1.0; l[i] = 0.0; continue; }
            if (fresh[i]) {
                t[i] = -c[i] > 1e-8 ? -c[i] : 1e-8;
                l[i] = mu0 / t[i];
                if (i == PLX_ROW_BRAKE || i == PLX_ROW_GAP) { double ld = scal[8] * p.wd * e[PLX_E_ZETA]; if (ld > l[i]) { l[i] = ld; } }
            } else {
                const double muw = 0.3;   /* measured over 1e-5..3: warm IPM iterations mean 15.7 -> 12.9 */
                t[i] = -c[i] > 1e-6 ? -c[i] : 1e-6;
                if (l[i] < 1e-8) l[i] = 1e-8;
                if (t[i] * l[i] < muw) { if (l[i] > t[i]) t[i] = muw / l[i]; else l[i] = muw / t[i]; }
            }
        }
        for (int m = 0; m < NB; ++m) if (a[m]) {
            /* sigma-row multiplier from its stationarity: rho - lam_row */
            /* cold: split rho evenly; warm: keep the row's multiplier (near rho for a row violated
             * at the optimum), leaving t * lam >= 1e-3 on the sigma row (halving it there made a
             * warm start above the speed limit as slow as a cold one) */
            double cap = 0.5 * p.rho;
            if (!fresh[m]) { double c2 = p.rho - 1e-3 / t[NB + m]; if (c2 > cap) cap = c2; }
            if (l[m] > cap) l[m] = cap;
            l[NB + m] = p.rho - l[m];
            if (fresh[m]) t[NB + m] = e[m];
        }
    }
    /* Absent rows carry t = 1, lam = 0, c = -1 and zero steps, so the per-row loops below run
     * over all rows without branches (vectorised) and absent rows contribute nothing. */
    for (int i = 0; i < nrow; ++i) if (!act[i]) { T[i] = 1.0; L[i] = 0.0; C[i] = -1.0; DT[i] = DL[i] = 0.0; }

    double stat = 0, prim = 0, mu = 0;
    /* fraction to the boundary (measured 0.99 / 0.995 / 0.999 / 0.9995: warm IPM iterations mean
     * 12.9 / 12.7 / 11.3 / 11.7 on the default sampler) */
    const double tau_min = scal[9] > 0 ? scal[9] : 0.999;
    const double cutoff = scal[10];
    const double rho_floor = 4.0 * 2.220446049250313e-16 * scal[2];
    double dual_val = 0.0;
    int n_dual = 0;
    for (it = 0; it <= max_iter; ++it) {
        /* residuals */
        prim = 0; mu = 0;
        for (int k = 1; k <= N; ++k) {
            double *c = C + NR * (k - 1);
            rows(&p, k, X + 4 * k, E + NE * (k - 1), c);
        }
        residuals(nrow, C, T, L, DT, DL, &prim, &mu);
        mu = m_act ? mu / m_act : 0.0;
        /* stationarity via adjoint: pi_N = dL/dx_N, pi_k = dL/dx_k + A^T pi_{k+1}, g_u = 2 wu u + B.pi_{k+1} */
        stat = 0;
        {
            double pi[4] = {0, 0, 0, 0};
            for (int k = N; k >= 1; --k) {
                const double *x = X + 4 * k;
                const unsigned char *a = act + NR * (k - 1);
                const double *l = L + NR * (k - 1);
                const double *e = E + NE * (k - 1);
                double gx[4] = {-ws[k], 0.0, 2.0 * wa[k] * x[2], 2.0 * wj[k] * x[3]};
                /* rows by type (no generic row_grad in this hot loop) */
                for (int m = 0; m < NB; ++m) if (a[m]) {
                    gx[COMP[m]] += SG[m] * l[m];
                    /* less the rounding floor of a sum near rho: ulp(1e8) = 1.5e-8 is above the
                     * 1e-8 tolerance, so without this a small problem converged only by luck
                     * (measured: warm solves running 60 extra iterations at mu < 1e-12) */
                    double gs = fabs(p.rho - l[m] - l[NB + m]) - rho_floor;
                    if (gs > stat) stat = gs;
                }
                if (a[PLX_ROW_BRAKE]) {
                    gx[0] += l[PLX_ROW_BRAKE] + l[PLX_ROW_GAP];
                    gx[1] += l[PLX_ROW_BRAKE] * (x[1] / p.ab + p.tb);
                    double gz = 2.0 * p.wd * e[PLX_E_ZETA] - l[PLX_ROW_BRAKE] - l[PLX_ROW_GAP] - l[PLX_ROW_ZETA];
                    if (fabs(gz) > stat) stat = fabs(gz);
                }
                if (a[PLX_ROW_AN_HI]) {
                    gx[2] += l[PLX_ROW_AN_HI] - l[PLX_ROW_AN_LO];
                    double gz = 2.0 * p.waN * e[PLX_E_ZETA_A] - l[PLX_ROW_AN_HI] - l[PLX_ROW_AN_LO];
                    if (fabs(gz) > stat) stat = fabs(gz);
                }
                double npi[4];
                for (int r = 0; r < 4; ++r)
                    npi[r] = gx[r] + A[r] * pi[0] + A[4 + r] * pi[1] + A[8 + r] * pi[2] + A[12 + r] * pi[3];
                /* g_u for stage k-1 uses pi_k */
                double gu = 2.0 * wu[k - 1] * U[k - 1] + B[0] * npi[0] + B[1] * npi[1] + B[2] * npi[2] + B[3] * npi[3];
                if (fabs(gu) > stat) stat = fabs(gu);
                memcpy(pi, npi, sizeof pi);
            }
        }
#ifdef PLX_DEBUG
        fprintf(stderr, "it %3d stat %.3e prim %.3e mu %.3e f %.10e\n", it, stat, prim, mu, objective(&p, U, X, E));
#endif
        /* relative stopping: scale by the largest cost-gradient entry (huge when a crash is
         * unavoidable and the distance slack carries the objective) */
        double fscale = 1.0;
        for (int k = 0; k < N; ++k) { double g = fabs(2.0 * wu[k] * U[k]); if (g > fscale) fscale = g; }
        for (int k = 1; k <= N; ++k) {
            const double *e = E + NE * (k - 1);
            double g1 = 2.0 * p.wd * e[PLX_E_ZETA], g2 = 2.0 * p.waN * e[PLX_E_ZETA_A];
            if (g1 > fscale) fscale = g1;
            if (g2 > fscale) fscale = g2;
            /* multipliers of the constraint rows (not the sigma >= 0 rows, which sit near rho) */
            const double *l = L + NR * (k - 1);
            for (int m = 0; m < NB; ++m) if (l[m] > fscale) fscale = l[m];
            for (int i = PLX_ROW_BRAKE; i < NR; ++i) if (l[i] > fscale) fscale = l[i];
        }
        if (stat <= tol * fscale && prim <= tol && mu <= 0.1 * tol * fscale) { status = 0; break; }
        if (cutoff < INFINITY && it >= 1) {
            /* stop once the optimum is proven to lie above the cutoff; the bound is only evaluated
             * when the primal objective less the complementarity gap already says so */
            double fo = objective(&p, U, X, E);
            if (fo - mu * m_act > cutoff) {
                double g = dual_bound(&p, L, Dw);
                n_dual++;
                if (g > cutoff) { status = 4; dual_val = g; break; }
            }
        }
        if (it == max_iter) { status = last_loose ? 3 : 1; break; }
        if (!isfinite(stat) || !isfinite(prim) || !isfinite(mu)) { status = 2; break; }
        if (stat <= loose * fscale && prim <= loose && mu <= loose * fscale) last_loose = 1; else last_loose = 0;

        /* ---- factorisation: stage Hessians with extras eliminated, Riccati backward ---- */
        for (int k = 1; k <= N; ++k) {
            const double *x = X + 4 * k;
            const unsigned char *a = act + NR * (k - 1);
            const double *t = T + NR * (k - 1), *l = L + NR * (k - 1);
            double *w = W + NR * (k - 1);
            double *Q = Qf + 16 * (k - 1);
            double *h = He + NE * (k - 1);
            for (int i = 0; i < 16; ++i) Q[i] = 0.0;
            Q[10] = 2.0 * wa[k];
            Q[15] = 2.0 * wj[k];
            for (int q = 0; q < NE; ++q) h[q] = ehess(&p, q);
            for (int i = 0; i < NR; ++i) w[i] = l[i] / t[i];   /* 0 for absent rows */
            /* box rows: x-diag contribution after eliminating sigma: w1 w2 / (w1 + w2) */
            for (int m = 0; m < NB; ++m) if (a[m]) {
                h[m] = 1.0 / (w[m] + w[NB + m]);   /* He holds inverses: multiplied, not divided, below */
                int cc = COMP[m];
                Q[5 * cc] += w[m] * w[NB + m] * h[m];
            }
            if (a[PLX_ROW_BRAKE]) {
                double g16[4]; row_grad(&p, PLX_ROW_BRAKE, x, g16);
                /* Hessian of the quadratic row: lam / ab on (v, v) */
                Q[5] += l[PLX_ROW_BRAKE] / p.ab;
                h[PLX_E_ZETA] = 1.0 / (h[PLX_E_ZETA] + w[PLX_ROW_BRAKE] + w[PLX_ROW_GAP] + w[PLX_ROW_ZETA]);
                double cs = w[PLX_ROW_BRAKE] * g16[0] + w[PLX_ROW_GAP], cv = w[PLX_ROW_BRAKE] * g16[1]; /* coupling (times -1) */
                Q[0] += w[PLX_ROW_BRAKE] + w[PLX_ROW_GAP] - cs * cs * h[PLX_E_ZETA];
                Q[1] += w[PLX_ROW_BRAKE] * g16[1] - cs * cv * h[PLX_E_ZETA];
                Q[4] = Q[1];
                Q[5] += w[PLX_ROW_BRAKE] * g16[1] * g16[1] - cv * cv * h[PLX_E_ZETA];
            }
            if (a[PLX_ROW_AN_HI]) {
                h[PLX_E_ZETA_A] = 1.0 / (h[PLX_E_ZETA_A] + w[PLX_ROW_AN_HI] + w[PLX_ROW_AN_LO]);
                double cpl = w[PLX_ROW_AN_LO] - w[PLX_ROW_AN_HI];
                Q[10] += w[PLX_ROW_AN_HI] + w[PLX_ROW_AN_LO] - cpl * cpl * h[PLX_E_ZETA_A];
            }
        }
        int bad = 0;
        {
            /* P_N = Q_N */
            double *P = Pm + 16 * N;
            memcpy(P, Qf + 16 * (N - 1), 16 * sizeof(double));
            /* Gk holds the inverse pivots: the passes multiply */
            for (int k = N - 1; k >= 0; --k)
                if (!riccati_step(A, B, wu[k], Pm + 16 * (k + 1), k ? Qf + 16 * (k - 1) : NULL, Mk + 4 * k, &Gk[k],
                                  k ? Pm + 16 * k : NULL)) { bad = 1; break; }
        }
        if (bad) { status = last_loose ? 3 : 2; break; }

        /* ---- two solves with the same factorisation: predictor (pass 0), corrector (pass 1) ---- */
        double sigma_c = 0.0, alpha = 1.0;
        for (int pass = 0; pass < 2; ++pass) {
            /* rhs multipliers nu_i = lam + w r_p - r_c / t */
            for (int k = 1; k <= N; ++k) {
                const double *t = T + NR * (k - 1), *c = C + NR * (k - 1), *w = W + NR * (k - 1);
                double *nu = NU + NR * (k - 1);
                const double *dta = DT + NR * (k - 1), *dla = DL + NR * (k - 1);
                if (pass == 0) {
                    for (int i = 0; i < NR; ++i) nu[i] = w[i] * (c[i] + t[i]);   /* = lam + w rp - lam */
                } else {
                    const double smu = sigma_c * mu;
                    for (int i = 0; i < NR; ++i)
                        nu[i] = w[i] * (c[i] + t[i]) - (dta[i] * dla[i] - smu) / t[i];
                }
            }
            /* gradient vectors per stage with extras eliminated; backward vector Riccati */
            double pvec[4] = {0, 0, 0, 0};  /* set at k == N before use */
            for (int k = N; k >= 0; --k) {
                double q[4] = {0, 0, 0, 0};
                if (k >= 1) {
                    const double *x = X + 4 * k;
                    const unsigned char *a = act + NR * (k - 1);
                    const double *nu = NU + NR * (k - 1), *w = W + NR * (k - 1);
                    const double *e = E + NE * (k - 1), *h = He + NE * (k - 1);
                    double *g_e = ge + NE * (k - 1);
                    q[0] = -ws[k]; q[2] = 2.0 * wa[k] * x[2]; q[3] = 2.0 * wj[k] * x[3];
                    for (int m = 0; m < NB; ++m) if (a[m]) {
                        double gq = egrad(&p, m, e[m]) - nu[m] - nu[NB + m];
                        g_e[m] = gq;
                        int cc = COMP[m];
                        /* q_x += nu sg e_c; Schur: - cpl g / h with cpl = -w sg e_c */
                        q[cc] += SG[m] * nu[m] + w[m] * SG[m] * gq * h[m];
                    }
                    if (a[PLX_ROW_BRAKE]) {
                        double g16[4]; row_grad(&p, PLX_ROW_BRAKE, x, g16);
                        double gq = egrad(&p, PLX_E_ZETA, e[PLX_E_ZETA]) - nu[PLX_ROW_BRAKE] - nu[PLX_ROW_GAP] - nu[PLX_ROW_ZETA];
                        g_e[PLX_E_ZETA] = gq;
                        q[0] += nu[PLX_ROW_BRAKE] + nu[PLX_ROW_GAP];
                        q[1] += nu[PLX_ROW_BRAKE] * g16[1];
                        double cs = w[PLX_ROW_BRAKE] + w[PLX_ROW_GAP], cv = w[PLX_ROW_BRAKE] * g16[1];
                        q[0] += cs * gq * h[PLX_E_ZETA];
                        q[1] += cv * gq * h[PLX_E_ZETA];
                    }
                    if (a[PLX_ROW_AN_HI]) {
                        double gq = egrad(&p, PLX_E_ZETA_A, e[PLX_E_ZETA_A]) - nu[PLX_ROW_AN_HI] - nu[PLX_ROW_AN_LO];
                        g_e[PLX_E_ZETA_A] = gq;
                        q[2] += nu[PLX_ROW_AN_HI] - nu[PLX_ROW_AN_LO];
                        double cpl = w[PLX_ROW_AN_LO] - w[PLX_ROW_AN_HI];
                        q[2] -= cpl * gq * h[PLX_E_ZETA_A];
                    }
                }
                if (k == N) { memcpy(pvec, q, sizeof q); continue; }
                /* stage k: g_k = r_k + B.p_{k+1}; p_k = q_k + A^T p_{k+1} - M g / G */
                double g = 2.0 * wu[k] * U[k] + B[0] * pvec[0] + B[1] * pvec[1] + B[2] * pvec[2] + B[3] * pvec[3];
                gk[k] = g;
                if (k == 0) break;
                const double *M = Mk + 4 * k;
                double np[4];
                for (int r = 0; r < 4; ++r)
                    np[r] = q[r] + A[r] * pvec[0] + A[4 + r] * pvec[1] + A[8 + r] * pvec[2] + A[12 + r] * pvec[3] - M[r] * g * Gk[k];
                memcpy(pvec, np, sizeof np);
            }
            /* forward pass */
            dX[0] = dX[1] = dX[2] = dX[3] = 0.0;
            riccati_forward(N, A, B, Mk, gk, Gk, dX, dU);
            /* extras and row steps */
            double amax = 1.0;
            for (int k = 1; k <= N; ++k) {
                const double *x = X + 4 * k, *dx = dX + 4 * k;
                const unsigned char *a = act + NR * (k - 1);
                const double *w = W + NR * (k - 1), *h = He + NE * (k - 1), *g_e = ge + NE * (k - 1);
                const double *t = T + NR * (k - 1), *l = L + NR * (k - 1), *c = C + NR * (k - 1);
                double *de = dE + NE * (k - 1), *dt = DT + NR * (k - 1), *dl = DL + NR * (k - 1);
                const double *nu = NU + NR * (k - 1);
                for (int m = 0; m < NB; ++m) if (a[m]) {
                    /* h de = -g - cpl.dx, cpl = -w sg e_c */
                    de[m] = (-g_e[m] + w[m] * SG[m] * dx[COMP[m]]) * h[m];
                }
                if (a[PLX_ROW_BRAKE]) {
                    double g16[4]; row_grad(&p, PLX_ROW_BRAKE, x, g16);
                    double cdx = (w[PLX_ROW_BRAKE] + w[PLX_ROW_GAP]) * dx[0] + w[PLX_ROW_BRAKE] * g16[1] * dx[1];
                    de[PLX_E_ZETA] = (-g_e[PLX_E_ZETA] + cdx) * h[PLX_E_ZETA];
                }
                if (a[PLX_ROW_AN_HI]) de[PLX_E_ZETA_A] = (-g_e[PLX_E_ZETA_A] - (w[PLX_ROW_AN_LO] - w[PLX_ROW_AN_HI]) * dx[2]) * h[PLX_E_ZETA_A];
                /* row steps: dt = -rp - J dz, dl = nu - lam + w J dz (rows by type) */
#define ROW_STEP(i, jdz_expr) do { \
                    double jdz_ = (jdz_expr); \
                    dt[i] = -(c[i] + t[i]) - jdz_; \
                    dl[i] = nu[i] - l[i] + w[i] * jdz_; \
                } while (0)
                for (int m = 0; m < NB; ++m) {
                    if (!a[m]) { dt[m] = dl[m] = dt[NB + m] = dl[NB + m] = 0; continue; }
                    ROW_STEP(m, SG[m] * dx[COMP[m]] - de[m]);
                    ROW_STEP(NB + m, -de[m]);
                }
                if (a[PLX_ROW_BRAKE]) {
                    ROW_STEP(PLX_ROW_BRAKE, dx[0] + (x[1] / p.ab + p.tb) * dx[1] - de[PLX_E_ZETA]);
                    ROW_STEP(PLX_ROW_GAP, dx[0] - de[PLX_E_ZETA]);
                    ROW_STEP(PLX_ROW_ZETA, -de[PLX_E_ZETA]);
                } else { dt[PLX_ROW_BRAKE] = dl[PLX_ROW_BRAKE] = dt[PLX_ROW_GAP] = dl[PLX_ROW_GAP] = dt[PLX_ROW_ZETA] = dl[PLX_ROW_ZETA] = 0; }
                if (a[PLX_ROW_AN_HI]) {
                    ROW_STEP(PLX_ROW_AN_HI, dx[2] - de[PLX_E_ZETA_A]);
                    ROW_STEP(PLX_ROW_AN_LO, -dx[2] - de[PLX_E_ZETA_A]);
                } else { dt[PLX_ROW_AN_HI] = dl[PLX_ROW_AN_HI] = dt[PLX_ROW_AN_LO] = dl[PLX_ROW_AN_LO] = 0; }
#undef ROW_STEP
            }
            /* ratio test over all rows (absent rows have zero steps) */
            amax = ratio_test(nrow, T, DT, L, DL, amax);
            if (pass == 0) {
                /* affine step: centering from the predicted complementarity */
                double mua = 0;
                mua = affine_mu(nrow, T, DT, L, DL, amax);
                mua = m_act ? mua / m_act : 0.0;
                double ratio = mu > 0 ? mua / mu : 0.0;
                sigma_c = ratio * ratio * ratio;
                if (sigma_c > 1.0) sigma_c = 1.0;
                /* keep DT, DL of the affine step for the corrector term */
            } else {
#ifdef PLX_DEBUG
                fprintf(stderr, "      amax %.3e sigma %.3e\n", amax, sigma_c);
#endif
                alpha = amax * tau_min;
                if (alpha > 1.0) alpha = 1.0;
            }
        }
        /* update */
        for (int k = 0; k < N; ++k) U[k] += alpha * dU[k];
        for (int i = 0; i < N * NE; ++i) E[i] += alpha * dE[i];
        for (int i = 0; i < nrow; ++i) { T[i] += alpha * DT[i]; L[i] += alpha * DL[i]; }
        rollout(&p, U, X);
    }

    double max_zeta = 0, max_sigma = 0;
    for (int k = 1; k <= N; ++k) {
        const unsigned char *a = act + NR * (k - 1);
        const double *e = E + NE * (k - 1);
        for (int m = 0; m < NB; ++m) if (a[m] && e[m] > max_sigma) max_sigma = e[m];
        if (a[PLX_ROW_BRAKE] && e[PLX_E_ZETA] > max_zeta) max_zeta = e[PLX_E_ZETA];
    }
    info[0] = status == 4 ? dual_val : objective(&p, U, X, E);
    info[1] = it;
    info[2] = stat;
    info[3] = prim;
    info[4] = mu;
    info[5] = max_zeta;
    info[6] = max_sigma;
    info[7] = n_dual;
    return status;
}

/* Doubles of workspace plx_solve needs for horizon N. */
long plx_work_size(int N) { return (long)zeroed_work(N) + N; }

/* Branch-and-bound helpers (numpy on 30-element arrays cost ~25 us per call; these ~1 us).
 *
 * plx_violation_sums: prefix sums out (3 x (N+1)) of a trajectory's speed/position-row
 * violations per stage k = 1..N if the stage is before the change (v <= vb, and s <= sc for a
 * drop), relaxed (v <= vr) or after it (v <= va, and s >= sc for a rise); kind 1 = drop,
 * 2 = rise. Returns the first stage (1-based) at or beyond the change (N + 1: none), with the
 * position tolerance stol (drop: s > sc + stol; rise: s >= sc - stol). */
int plx_violation_sums(int N, const double *X, double vb, double vr, double va, double sc, int kind,
                       double stol, double *out) {
    double *ob = out, *orl = out + (N + 1), *oa = out + 2 * (N + 1);
    ob[0] = orl[0] = oa[0] = 0.0;
    int cross = N + 1;
    for (int k = 1; k <= N; ++k) {
        double s = X[4 * k], v = X[4 * k + 1];
        double b = v - vb > 0 ? v - vb : 0.0, r = v - vr > 0 ? v - vr : 0.0, a = v - va > 0 ? v - va : 0.0;
        if (kind == 1) {
            if (s - sc > 0) b += s - sc;
            if (cross > N && s > sc + stol) cross = k;
        } else {
            if (sc - s > 0) a += sc - s;
            if (cross > N && s >= sc - stol) cross = k;
        }
        ob[k] = ob[k - 1] + b;
        orl[k] = orl[k - 1] + r;
        oa[k] = oa[k - 1] + a;
    }
    return cross;
}

/* Largest violation over stages 1..N of the hard rows: box lo/hi = [v, a, j] and the true
 * (discontinuous) speed limit: v1 before s_change - stol, v2 beyond s_change + stol, the larger
 * in between (has_change 0: v1 everywhere); the speed limit is capped at box_hi[0]. */
double plx_true_violation(int N, const double *X, const double *box_lo, const double *box_hi,
                          double v1, double v2, double sc, int has_change, double stol) {
    double worst = 0.0;
    double vmid = v1 > v2 ? v1 : v2;
    for (int k = 1; k <= N; ++k) {
        const double *x = X + 4 * k;
        double vhi = v1;
        if (has_change) vhi = x[0] < sc - stol ? v1 : (x[0] > sc + stol ? v2 : vmid);
        if (vhi > box_hi[0]) vhi = box_hi[0];
        double d[6] = {box_lo[0] - x[1], box_lo[1] - x[2], box_lo[2] - x[3], x[1] - vhi, x[2] - box_hi[1], x[3] - box_hi[2]};
        for (int i = 0; i < 6; ++i) if (d[i] > worst) worst = d[i];
    }
    return worst;
}

/* ------------------------------------------------------------------------------------------------
 * One convex solve with its retries, and the branch-and-bound over the crossing stage.
 *
 * Both take the caller's context (plx_ctx in _ipm.h, built once), so a call passes a handful of
 * integers (ctypes converts ~0.3 us per argument).
 */

/* meta of one solve: [status, objective, objective at the configured penalty, penalty used,
 * iterations (all attempts), stationarity, primal residual, max zeta, max sigma, mu, dual-bound
 * evaluations, reserved] */
#define META PLX_META
#define SAFE_STEP_FRACTION 0.99   /* fraction to the boundary of a retry (default 0.999) */

typedef struct {
    int N, max_iter, has_lead;
    const double *A, *B, *x0, *wa, *wj, *wu, *ws, *scal, *lead;
    double *work;
    unsigned char *act;
    double deadline;   /* CLOCK_MONOTONIC seconds after which no retry starts (plx_bnb's time limit); 0: none */
} ocp_t;

static ocp_t ocp_from_ctx(const plx_ctx *ctx, int N, int max_iter, int has_lead) {
    ocp_t o = {N, max_iter, has_lead, ctx->A, ctx->B, ctx->x0, ctx->wa, ctx->wj, ctx->wu,
               ctx->ws, ctx->scal, ctx->lead, ctx->work, ctx->act, 0.0};
    return o;
}

static double monotonic_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int past(double deadline) { return deadline > 0.0 && monotonic_s() > deadline; }

/* Solve with bounds bnd; on an iteration limit or numerical failure retry cold, then cold with
 * the safer fraction to the boundary, then (rare: multipliers near rho exhaust double precision
 * on a start far beyond a bound) with the exact penalty divided by 100 down to 1e4; the caller
 * sees the penalty used in meta[3]. fail_full: fault injection for tests (every attempt at the
 * configured penalty fails). Past o->deadline no retry starts (the failed status stands), so a
 * time-limited search overruns its limit by at most one attempt (max_iter IPM iterations). */
static int convex_solve(const ocp_t *o, const double *bnd, int warm, double cutoff, int fail_full,
                        double *U, double *E, double *T, double *L, double *X, double *meta) {
    double sc[11], info[8] = {0};
    memcpy(sc, o->scal, sizeof sc);
    const double rho_cfg = sc[2];
    double iters = 0.0;
    sc[10] = cutoff;
#define PLX_ATTEMPT(w) (fail_full && sc[2] == rho_cfg ? 2 : \
    plx_solve(o->N, o->A, o->B, o->x0, o->wa, o->wj, o->wu, o->ws, sc, o->max_iter, bnd, o->has_lead, o->lead, \
              (w), U, E, T, L, X, info, o->work, o->act))
    int st = PLX_ATTEMPT(warm);
    iters += info[1];
    sc[10] = INFINITY;   /* a retry may change the penalty (another objective scale) */
#define PLX_RETRY ((st == 1 || st == 2) && !past(o->deadline))
    if (PLX_RETRY && warm) { st = PLX_ATTEMPT(0); iters += info[1]; }
    if (PLX_RETRY) { sc[9] = SAFE_STEP_FRACTION; st = PLX_ATTEMPT(0); iters += info[1]; }
    while (PLX_RETRY && sc[2] > 1e4 * (1 + 1e-9)) {
        sc[2] /= 100.0;
        st = PLX_ATTEMPT(0);
        iters += info[1];
    }
#undef PLX_ATTEMPT
#undef PLX_RETRY
    double obj_full = info[0];
    if (sc[2] < rho_cfg && (st == 0 || st == 3)) {
        double viol = 0.0;
        for (int k = 0; k < o->N; ++k)
            for (int m = 0; m < NB; ++m) if (fabs(bnd[NB * k + m]) < BIG) viol += E[NE * k + m];
        obj_full += (rho_cfg - sc[2]) * viol;
    }
    meta[0] = st; meta[1] = info[0]; meta[2] = obj_full; meta[3] = sc[2]; meta[4] = iters;
    meta[5] = info[2]; meta[6] = info[3]; meta[7] = info[5]; meta[8] = info[6]; meta[9] = info[4];
    meta[10] = info[7]; meta[11] = 0.0;
    return st;
}

/* ConvexOcp.solve: bounds ctx->bnd, iterate in/out ctx->U..ctx->X; meta out (META). */
int plx_convex(const plx_ctx *ctx, int N, int max_iter, int has_lead, int warm, double cutoff, int fail_full,
               double *meta) {
    ocp_t o = ocp_from_ctx(ctx, N, max_iter, has_lead);
    return convex_solve(&o, ctx->bnd, warm, cutoff, fail_full, ctx->U, ctx->E, ctx->T, ctx->L,
                        ctx->X, meta);
}

/* A solution slot of the branch-and-bound: meta | U (N) | E (N NE) | T (N NR) | L (N NR) |
 * X ((N+1) 4) | violation prefix sums (3 (N+1)). */
static size_t slot_len(int N) { return META + (size_t)N * (1 + NE + 2 * NR) + (size_t)(N + 1) * 7; }
static int max_slots(int N) { return 4 * (N + 1) + 8; }   /* >= 2 solves per node of a tree over N+1 leaves */

/* Doubles of the pool plx_bnb needs: the shifted warm start and the slots. */
long plx_pool_size(int N) { return (long)N * (1 + NE + 2 * NR) + (long)max_slots(N) * (long)slot_len(N); }

typedef struct { double lb; int key, lo, hi, parent; double pviol; } bnb_node_t;

typedef struct {
    ocp_t o;
    const double *base, *lim;
    double *bnd, *warm0, *slots;
    size_t sl;
    int n_slots, n_solves, fail_k;
    double iters;
    int guess;   /* warm0 holds a primal guess (controls only): a warm solve starts from them */
    int stop_after;   /* fault injection: the time limit counts as passed after this many solves (0: never) */
} bnb_t;

static double *slot_at(const bnb_t *s, int i) { return s->slots + (size_t)i * s->sl; }
#define SLOT_U(p) ((p) + META)
#define SLOT_X(p, N) ((p) + META + (size_t)(N) * (1 + NE + 2 * NR))
#define SLOT_SUMS(p, N) (SLOT_X(p, N) + 4 * ((N) + 1))

/* Bounds of the relaxation R(lo, hi) (lo == hi: the exact P(K)); lim = [v before, v relaxed,
 * v after (each capped at v_max), s_change, kind 0 none / 1 drop / 2 rise]. Stage k = row k-1:
 * stages < lo before the change (drop: also s <= s_change), stages >= hi after it (rise: also
 * s >= s_change), the rest relaxed. */
static void bnb_bounds(const bnb_t *s, int lo, int hi) {
    const int N = s->o.N, kind = (int)s->lim[4];
    double *b = s->bnd;
    memcpy(b, s->base, sizeof(double) * NB * (size_t)N);
    for (int k = 1; k <= N; ++k) {
        double *r = b + NB * (k - 1);
        if (kind == 0) { r[PLX_V_HI] = s->lim[0]; continue; }
        r[PLX_V_HI] = k < lo ? s->lim[0] : (k < hi ? s->lim[1] : s->lim[2]);
        if (kind == 1 && k < lo) r[PLX_S_HI] = s->lim[3];
        if (kind == 2 && k >= hi) r[PLX_S_LO] = s->lim[3];
    }
}

/* Solve R(lo, hi) into a new slot (warm: from the shifted previous solution); -1: no slot left,
 * -2: the time limit has passed (checked before the solve starts). */
static int bnb_solve(bnb_t *s, int lo, int hi, int warm, const double *primal, double cutoff) {
    if (s->n_slots >= max_slots(s->o.N)) return -1;
    if (past(s->o.deadline) || (s->stop_after > 0 && s->n_solves >= s->stop_after)) return -2;
    const int N = s->o.N;
    int i = s->n_slots++;
    double *p = slot_at(s, i);
    double *U = SLOT_U(p), *E = U + N, *T = E + NE * N, *L = T + NR * N;
    if (warm && s->guess) { memcpy(U, s->warm0, sizeof(double) * (size_t)N); warm = 2; }
    else if (warm) memcpy(U, s->warm0, sizeof(double) * (size_t)N * (1 + NE + 2 * NR));
    else if (primal) { memcpy(U, primal, sizeof(double) * (size_t)N); warm = 2; }
    bnb_bounds(s, lo, hi);
    convex_solve(&s->o, s->bnd, warm, cutoff, lo == hi && lo == s->fail_k, U, E, T, L, SLOT_X(p, N), p);
    s->n_solves++;
    s->iters += p[4];
    return i;
}

static int slot_ok(const double *p) { return p[0] == 0.0 || p[0] == 3.0; }

/* L1 speed/position-row violation of R(lo, hi) from the prefix sums (3 rows of N+1). */
static double range_violation(const double *sums, int N, int lo, int hi) {
    const double *b = sums, *r = sums + (N + 1), *a = sums + 2 * (N + 1);
    return b[lo - 1] + r[hi - 1] - r[lo - 1] + a[N] - a[hi - 1];
}

static double bnb_tol(double rel, double best) { return isfinite(best) ? rel * (fabs(best) > 1.0 ? fabs(best) : 1.0) : 0.0; }

/* Split [lo, hi] into [lo, split] and [split + 1, hi]: 0 at the relaxed crossing k, 1 bisect,
 * 2 hybrid (at k, each side keeping at least a quarter of the range). */
static int bnb_split(int rule, int k, int lo, int hi) {
    if (rule == 0) return k < lo ? lo : (k > hi - 1 ? hi - 1 : k);
    if (rule == 1) return (lo + hi - 1) / 2;
    int q = (hi - lo + 1) / 4;
    if (q < 1) q = 1;
    int a = k > lo + q - 1 ? k : lo + q - 1;
    return a < hi - q ? a : hi - q;
}

/*
 * The global optimum over the crossing stage K = 1..N+1 (MpcPlanner's branch-and-bound, see
 * mpc.py; plan-for-plan the same solves as its Python reference implementation).
 * ctx->lim = [v before, v relaxed, v after, s_change, kind]; ctx->opt = [bnb_rel_tol,
 * branching rule, s tolerance, time limit in s from this call's start (<= 0: none), fault
 * injection for tests: the limit counts as passed after this many solves (0: never)]; ctx->base the box bounds (N x 8) without speed limit rows.
 * warm: 1 = ctx->U..ctx->L (contiguous) hold the previous MPC step's solution, shifted here by
 * one stage; k_prev: its crossing one stage earlier (0: none); 2 = ctx->U holds a primal
 * guess (N controls, e.g. a learned plan's; not shifted): the solves that would start from the
 * shifted solution start from these controls, slacks and multipliers cold; k_prev: the guess's
 * crossing stage. root_cold: solve the root relaxation cold.
 * out = [found, best slot, K (-1: no change), convex solves, IPM iterations, proven (no range
 * solved only at a reduced penalty could be better), objective, parents reused, seeded].
 * Returns 0, -1 if the slot pool ran out (cannot happen with plx_pool_size), or -2 if the time
 * limit passed before the search ended: it is checked before each convex solve (one solve is
 * bounded by its iteration limit and retries), out then holds no plan (out[0] = 0) but the
 * solves and iterations spent.
 */
int plx_bnb(const plx_ctx *ctx, int N, int max_iter, int has_lead, int warm, int k_prev, int root_cold, int fail_k,
            double *out) {
    const double *opt = ctx->opt;
    bnb_t s = {ocp_from_ctx(ctx, N, max_iter, has_lead), ctx->base, ctx->lim, ctx->bnd, ctx->pool,
               (double *)ctx->pool + (size_t)N * (1 + NE + 2 * NR), slot_len(N), 0, 0, fail_k, 0.0,
               warm == 2, (int)opt[4]};
    if (opt[3] > 0.0) s.o.deadline = monotonic_s() + opt[3];
    const double rel = opt[0], stol = opt[2];
    const int rule = (int)opt[1], kind = (int)s.lim[4];
    const double rho = s.o.scal[2];
    const int have_warm = warm != 0;
    if (s.guess) {
        memcpy(s.warm0, ctx->U, sizeof(double) * (size_t)N);
    } else if (have_warm) {
        /* one stage earlier, the last stage repeated */
        const double *pU = ctx->U, *pE = pU + N, *pT = pE + (size_t)NE * N, *pL = pT + (size_t)NR * N;
        const double *src[4] = {pU, pE, pT, pL};
        const int w[4] = {1, NE, NR, NR};
        double *dst = s.warm0;
        for (int q = 0; q < 4; ++q) {
            memcpy(dst, src[q] + w[q], sizeof(double) * (size_t)w[q] * (N - 1));
            memcpy(dst + (size_t)w[q] * (N - 1), src[q] + (size_t)w[q] * (N - 1), sizeof(double) * (size_t)w[q]);
            dst += (size_t)w[q] * N;
        }
    }
    for (int i = 0; i < 9; ++i) out[i] = 0.0;
    int best = -1, k_best = -1, reused = 0, seeded = 0, exact = 1;
    double best_obj = INFINITY;
    int rc = 0;
    if (kind == 0) {
        best = bnb_solve(&s, 1, 1, have_warm, NULL, INFINITY);
        if (best < 0) { rc = best; best = -1; goto done; }
        best_obj = slot_at(&s, best)[1];
    } else {
        const int cap = 2 * (N + 1) + 4;
        bnb_node_t nodes[cap];
        double open_b[cap];
        int nn = 0, nob = 0, counter = 1;
#define BNB_PUSH(lb_, lo_, hi_, par_, pv_) do { \
            if (nn >= cap) return -1; \
            nodes[nn++] = (bnb_node_t){(lb_), counter++, (lo_), (hi_), (par_), (pv_)}; } while (0)
        int rooted = 1;
        if (root_cold && k_prev > 0 && have_warm) {
            /* after a plan that had to violate hard rows the root relaxation is slow and weak:
             * start from the previous crossing, warm, and bound the crossings on either side */
            int rk = bnb_solve(&s, k_prev, k_prev, 1, NULL, INFINITY);
            if (rk < 0) { rc = rk; goto done; }
            const double *mk = slot_at(&s, rk);
            if (slot_ok(mk) && mk[3] >= rho) {
                best = rk; k_best = k_prev; best_obj = mk[1];
                rooted = 0;
                if (k_prev > 1) BNB_PUSH(-INFINITY, 1, k_prev - 1, -1, 0.0);
                if (k_prev < N + 1) BNB_PUSH(-INFINITY, k_prev + 1, N + 1, -1, 0.0);
            }
        }
        if (rooted) nodes[nn++] = (bnb_node_t){-INFINITY, 0, 1, N + 1, -1, 0.0};
        while (nn) {
            int j = 0;   /* best first: the smallest (lower bound, key) */
            for (int i = 1; i < nn; ++i)
                if (nodes[i].lb < nodes[j].lb || (nodes[i].lb == nodes[j].lb && nodes[i].key < nodes[j].key)) j = i;
            bnb_node_t nd = nodes[j];
            nodes[j] = nodes[--nn];
            const int lo = nd.lo, hi = nd.hi;
            double tl = bnb_tol(rel, best_obj);
            if (nd.lb >= best_obj - tl) continue;
            int r;
            if (nd.parent >= 0 && slot_at(&s, nd.parent)[3] >= rho
                && range_violation(SLOT_SUMS(slot_at(&s, nd.parent), N), N, lo, hi) - nd.pviol <= 1e-9) {
                r = nd.parent;   /* the parent's relaxed solution is feasible here: optimal too */
                reused++;
            } else {
                int ws = have_warm && (nd.key == 0 || (k_prev > 0 && lo <= k_prev && k_prev <= hi));
                if (nd.key == 0 && root_cold) ws = 0;
                /* a cold solve starts from the incumbent's controls (measured, IPM iterations per
                 * plan: default cold mean 20.7 -> 18.4, max 443 -> 141; overspeed cold p95 80 -> 69) */
                r = bnb_solve(&s, lo, hi, ws, !ws && best >= 0 ? SLOT_U(slot_at(&s, best)) : NULL, best_obj - tl);
                if (r < 0) { rc = r; goto done; }
                if (slot_at(&s, r)[0] == 4.0) continue;   /* cut off */
            }
            const double *m = slot_at(&s, r);
            const int ok = slot_ok(m);
            if (ok && m[3] < rho) {
                /* reduced penalty: a lower bound at rho; the same plan at rho a candidate for P(K) */
                if (m[1] >= best_obj - tl) continue;
                if (lo == hi) {
                    if (m[2] < best_obj) { best = r; k_best = lo; best_obj = m[2]; }
                    open_b[nob++] = m[1];
                    continue;
                }
                int mid = (lo + hi) / 2;
                double lb = nd.lb > m[1] ? nd.lb : m[1];
                BNB_PUSH(lb, lo, mid, -1, 0.0);
                BNB_PUSH(lb, mid + 1, hi, -1, 0.0);
                continue;
            }
            if (!ok) {
                if (lo == hi) continue;   /* this K could not be solved; others may */
                int mid = (lo + hi) / 2;   /* cannot bound the range: split blindly */
                BNB_PUSH(nd.lb, lo, mid, -1, 0.0);
                BNB_PUSH(nd.lb, mid + 1, hi, -1, 0.0);
                continue;
            }
            if (m[1] >= best_obj - tl) continue;
            if (lo == hi) { best = r; k_best = lo; best_obj = m[1]; continue; }
            double *sums = SLOT_SUMS(slot_at(&s, r), N);
            int k = plx_violation_sums(N, SLOT_X(slot_at(&s, r), N), s.lim[0], s.lim[1], s.lim[2], s.lim[3], kind,
                                       stol, sums);
            k = k < lo ? lo : (k > hi ? hi : k);
            double viol = range_violation(sums, N, lo, hi);
            double extra = range_violation(sums, N, k, k) - viol;
            if (extra <= 1e-9) { best = r; k_best = k; best_obj = m[1]; continue; }   /* relaxation attained */
            if (best < 0) {
                /* seed an incumbent: the previous crossing one stage earlier, warm; else the
                 * relaxed solution's crossing, cold */
                int ks = k, wss = 0;
                if (k_prev > 0) { ks = k_prev < lo ? lo : (k_prev > hi ? hi : k_prev); wss = have_warm; }
                int rk = bnb_solve(&s, ks, ks, wss, NULL, INFINITY);
                if (rk < 0) { rc = rk; goto done; }
                seeded++;
                const double *mk = slot_at(&s, rk);
                if (slot_ok(mk) && mk[3] >= rho && mk[1] < best_obj) { best = rk; k_best = ks; best_obj = mk[1]; }
            }
            if (lo <= k_best && k_best <= hi) {
                /* the incumbent's crossing is solved exactly: split around it */
                if (lo <= k_best - 1) BNB_PUSH(m[1], lo, k_best - 1, r, viol);
                if (k_best + 1 <= hi) BNB_PUSH(m[1], k_best + 1, hi, r, viol);
            } else {
                int split = bnb_split(rule, k, lo, hi);
                BNB_PUSH(m[1], lo, split, r, viol);
                BNB_PUSH(m[1], split + 1, hi, r, viol);
            }
        }
#undef BNB_PUSH
        double tl = bnb_tol(rel, best_obj);
        for (int i = 0; i < nob; ++i) if (open_b[i] < best_obj - tl) exact = 0;
    }
done:
    if (rc != 0) best = -1;   /* a search cut short proves nothing: no plan */
    out[0] = best >= 0;
    out[1] = best;
    out[2] = k_best;
    out[3] = s.n_solves;
    out[4] = s.iters;
    out[5] = exact;
    out[6] = best_obj;
    out[7] = reused;
    out[8] = seeded;
    return rc;
}

int plx_layout(long *out, int n) {
    const long v[] = {
        (long)sizeof(plx_ctx), (long)offsetof(plx_ctx, A), (long)offsetof(plx_ctx, B), (long)offsetof(plx_ctx, x0),
        (long)offsetof(plx_ctx, wa), (long)offsetof(plx_ctx, wj), (long)offsetof(plx_ctx, wu),
        (long)offsetof(plx_ctx, ws), (long)offsetof(plx_ctx, scal), (long)offsetof(plx_ctx, bnd),
        (long)offsetof(plx_ctx, lead), (long)offsetof(plx_ctx, U), (long)offsetof(plx_ctx, E),
        (long)offsetof(plx_ctx, T), (long)offsetof(plx_ctx, L), (long)offsetof(plx_ctx, X),
        (long)offsetof(plx_ctx, work), (long)offsetof(plx_ctx, act), (long)offsetof(plx_ctx, base),
        (long)offsetof(plx_ctx, lim), (long)offsetof(plx_ctx, opt), (long)offsetof(plx_ctx, pool),
        PLX_NB, PLX_NR, PLX_NE, PLX_META, PLX_ROW_SIGMA, PLX_ROW_BRAKE, PLX_ROW_GAP, PLX_ROW_ZETA, PLX_ROW_AN_HI,
        PLX_ROW_AN_LO, PLX_E_ZETA, PLX_E_ZETA_A};
    int m = (int)(sizeof v / sizeof v[0]);
    if (m > n) m = n;
    for (int i = 0; i < m; ++i) out[i] = v[i];
    return m;
}
