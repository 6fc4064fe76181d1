/* The interface of the interior-point solver and branch-and-bound (_ipm.c): layout constants, the
 * solver context and the exported functions. The Python bindings (_native.py) mirror this file
 * once; test_native.py checks them against plx_layout(). */
#ifndef PLX_IPM_H
#define PLX_IPM_H

#define PLX_BIG 1e19   /* a bound of at least this magnitude marks its row absent */

/* The 8 bound columns of a stage (bnd[k][col]); |value| >= PLX_BIG: the row is absent. */
enum plx_bound {
    PLX_V_HI, PLX_V_LO, PLX_A_HI, PLX_A_LO, PLX_J_HI, PLX_J_LO, PLX_S_HI, PLX_S_LO,
    PLX_NB   /* = 8: bound columns, exact-penalty box rows per stage */
};

/* The rows of a stage (c <= 0 feasible): box row m = PLX_V_HI..PLX_S_LO, its slack row sigma_m >= 0
 * at PLX_ROW_SIGMA + m, the safety distance (braking distance, minimum gap, zeta >= 0) and the
 * terminal acceleration |a_N| <= zetaA (last stage only). */
enum plx_row {
    PLX_ROW_SIGMA = PLX_NB,
    PLX_ROW_BRAKE = 2 * PLX_NB,   /* (v^2 - vl^2) / (2 ab) + v tb + s - sl <= zeta */
    PLX_ROW_GAP,                  /* dmin + s - sl <= zeta */
    PLX_ROW_ZETA,                 /* -zeta <= 0 */
    PLX_ROW_AN_HI,                /* a_N <= zetaA */
    PLX_ROW_AN_LO,                /* -a_N <= zetaA */
    PLX_NR                        /* = 21 rows per stage */
};

/* The extra variables of a stage: sigma_m (m < PLX_NB), zeta, zetaA. */
enum plx_extra { PLX_E_ZETA = PLX_NB, PLX_E_ZETA_A, PLX_NE /* = 10 */ };

/* Doubles of one solve's meta record (see convex_solve). */
enum { PLX_META = 12 };

/* Everything a solve reads and writes, built once per ConvexOcp (the arrays are the caller's).
 * Shapes with N the horizon: A 4x4 and B 4 (row-major dynamics), x0 4, wa/wj/ws N+1, wu N;
 * scal 11 = [wd, waN, rho, dmin, tb, ab, tol, mu0, lam_dist0, tau_min, cutoff]; bnd N x PLX_NB;
 * lead N x 2 (s, v of stages 1..N); the iterate U (N) | E (N PLX_NE) | T | L (N PLX_NR each),
 * contiguous; X (N+1) x 4; work plx_work_size(N) doubles; act N PLX_NR bytes; base N x PLX_NB (box
 * bounds without speed-limit rows); lim 5 and opt 5 (see plx_bnb); pool plx_pool_size(N) doubles. */
typedef struct plx_ctx {
    const double *A, *B, *x0, *wa, *wj, *wu, *ws, *scal;
    double *bnd;
    const double *lead;
    double *U, *E, *T, *L, *X, *work;
    unsigned char *act;
    const double *base, *lim, *opt;
    double *pool;
} plx_ctx;

long plx_work_size(int N);
long plx_pool_size(int N);
int plx_convex(const plx_ctx *ctx, int N, int max_iter, int has_lead, int warm, double cutoff, int fail_full,
               double *meta);
int plx_bnb(const plx_ctx *ctx, int N, int max_iter, int has_lead, int warm, int k_prev, int root_cold, int fail_k,
            double *out);
int plx_violation_sums(int N, const double *X, double vb, double vr, double va, double sc, int kind,
                       double stol, double *out);
double plx_true_violation(int N, const double *X, const double *box_lo, const double *box_hi,
                          double v1, double v2, double sc, int has_change, double stol);
/* The layout above for the bindings' check: out[0] = sizeof(plx_ctx), out[1..21] the offsets of its
 * fields in order, out[22..] = PLX_NB, PLX_NR, PLX_NE, PLX_META, PLX_ROW_SIGMA, PLX_ROW_BRAKE,
 * PLX_ROW_GAP, PLX_ROW_ZETA, PLX_ROW_AN_HI, PLX_ROW_AN_LO, PLX_E_ZETA, PLX_E_ZETA_A. Returns the
 * count written (at most n). */
int plx_layout(long *out, int n);

#endif
