/* Fused PlanNetX roll-out: n steps of h = relu(pre_k + Wx^T f(x_k)); hidden ReLU layers; u = w.h + b;
   x_{k+1} = A x_k + B u. Weights float32, states float64. Built by fast._native() (plannetx_ros.core.native).
   Hidden layers are evaluated column by column (hw holds each W transposed, W^T[j][i] = W[i][j]):
   g += h_j W[:, j] over the nonzero h_j only (ReLU zeros skipped without a branch per column),
   with the outputs in blocks of CH floats kept in vector registers: no horizontal sums and no
   dependency chain through one accumulator (measured: 3.8 us per 256x256 layer vs 10 us for the
   row-by-row dot products, half the inputs zero, this machine); the outputs past the last block of
   CH in blocks of 8 (a scalar tail, with its strided loads and one dependency chain, made a width-74
   roll-out 4x slower than a width-64 one). */
#include <math.h>
#include <string.h>
#define HMAX 1024
#define CH 64
#define STOP_BISECTIONS 40  /* = dynamics.STOP_BISECTIONS (a test compares the renderings) */
typedef float v8 __attribute__((vector_size(32)));                 /* GCC/Clang vector extension */
typedef float v8u __attribute__((vector_size(32), aligned(4), may_alias));  /* unaligned view of floats */
#if defined(__AVX512F__) && defined(__AVX512VL__)
#include <immintrin.h>
#endif
/* Indices of the nonzero entries of h (a ReLU output: exactly +0.f or positive), into nz (room for
   H + 8); 8 at a time by a mask compress where the CPU has AVX-512VL (the scalar loop's compare and
   conditional increment per entry took ~17 % of the roll-out, perf annotate). */
static int nonzeros(int H, const float *h, int *nz) {
    int m = 0, j = 0;
#if defined(__AVX512F__) && defined(__AVX512VL__)
    __m256i idx = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256i eight = _mm256_set1_epi32(8), ones = _mm256_set1_epi32(-1);
    for (; j + 8 <= H; j += 8) {
        const __mmask8 k = _mm256_test_epi32_mask(_mm256_loadu_si256((const __m256i *)(h + j)), ones);
        _mm256_storeu_si256((__m256i *)(nz + m), _mm256_maskz_compress_epi32(k, idx));
        m += __builtin_popcount(k);
        idx = _mm256_add_epi32(idx, eight);
    }
#endif
    for (; j < H; ++j) { nz[m] = j; m += h[j] != 0.f; }
    return m;
}
static void hidden_layer(int H, const float *Wt, const float *b, const float *h, float *g) {
    int nz[HMAX + 8];
    const int m = nonzeros(H, h, nz);
    int i0 = 0;
    for (; i0 + CH <= H; i0 += CH) {
        /* 64 outputs in 8 vector accumulators (registers) over the nonzero inputs */
        v8 a0 = *(const v8u *)(b + i0), a1 = *(const v8u *)(b + i0 + 8), a2 = *(const v8u *)(b + i0 + 16),
           a3 = *(const v8u *)(b + i0 + 24), a4 = *(const v8u *)(b + i0 + 32), a5 = *(const v8u *)(b + i0 + 40),
           a6 = *(const v8u *)(b + i0 + 48), a7 = *(const v8u *)(b + i0 + 56);
        for (int q = 0; q < m; ++q) {
            const int j = nz[q];
            const float hj = h[j];
            const v8 hv = {hj, hj, hj, hj, hj, hj, hj, hj};
            const float *w = Wt + (long)j * H + i0;
            a0 += hv * *(const v8u *)(w);      a1 += hv * *(const v8u *)(w + 8);
            a2 += hv * *(const v8u *)(w + 16); a3 += hv * *(const v8u *)(w + 24);
            a4 += hv * *(const v8u *)(w + 32); a5 += hv * *(const v8u *)(w + 40);
            a6 += hv * *(const v8u *)(w + 48); a7 += hv * *(const v8u *)(w + 56);
        }
        const v8 acc[8] = {a0, a1, a2, a3, a4, a5, a6, a7};
        for (int t = 0; t < 8; ++t)
            for (int e = 0; e < 8; ++e) { float v = acc[t][e]; g[i0 + 8 * t + e] = v > 0.f ? v : 0.f; }
    }
    for (; i0 + 8 <= H; i0 += 8) {  /* the rest of the outputs 8 at a time (one vector accumulator) */
        v8 a0 = *(const v8u *)(b + i0);
        for (int q = 0; q < m; ++q) {
            const float hj = h[nz[q]];
            const v8 hv = {hj, hj, hj, hj, hj, hj, hj, hj};
            a0 += hv * *(const v8u *)(Wt + (long)nz[q] * H + i0);
        }
        for (int e = 0; e < 8; ++e) { float v = a0[e]; g[i0 + e] = v > 0.f ? v : 0.f; }
    }
    for (int i = i0; i < H; ++i) {  /* widths that are not a multiple of 8 (fast.py pads to one) */
        float acc = b[i];
        for (int q = 0; q < m; ++q) acc += h[nz[q]] * Wt[(long)nz[q] * H + i];
        g[i] = acc > 0.f ? acc : 0.f;
    }
}
/* dynamics.cubic_min: min over [0, te] of c0 + c1 t + c2 t^2 + c3 t^3 (ends and stationary points) */
static double cubic_min(double c0, double c1, double c2, double c3, double te) {
    double ts[4] = {te, 0.0, 0.0, 0.0};
    int nt = 1;
    if (c3 != 0.0) {
        const double disc = 4.0 * c2 * c2 - 12.0 * c3 * c1;
        if (disc >= 0.0) {
            const double r = sqrt(disc);
            ts[nt++] = (-2.0 * c2 + r) / (6.0 * c3);
            ts[nt++] = (-2.0 * c2 - r) / (6.0 * c3);
        }
    } else if (c2 != 0.0) {
        ts[nt++] = -c1 / (2.0 * c2);
    }
    double low = c0;
    for (int i = 0; i < nt; ++i) {
        const double t = ts[i] < 0.0 ? 0.0 : (ts[i] > te ? te : ts[i]);
        const double v = c0 + t * (c1 + t * (c2 + t * c3));
        if (v < low) low = v;
    }
    return low;
}
/* dynamics.stop_margin: the lowest speed of the step of snap u from x, then of the best stop (one step
   to the jerk jm, then jm until a = 0) */
static double stop_margin(const double *x, double u, const double *A, const double *B, double td, double jm) {
    double low = cubic_min(x[1], x[2], x[3] / 2.0, u / 6.0, td);
    double x1[4], x2[4];
    for (int r = 0; r < 4; ++r)
        x1[r] = A[4 * r] * x[0] + A[4 * r + 1] * x[1] + A[4 * r + 2] * x[2] + A[4 * r + 3] * x[3] + B[r] * u;
    const double ub = (jm - x1[3]) / td;
    const double l2 = cubic_min(x1[1], x1[2], x1[3] / 2.0, ub / 6.0, td);
    if (l2 < low) low = l2;
    for (int r = 0; r < 4; ++r)
        x2[r] = A[4 * r] * x1[0] + A[4 * r + 1] * x1[1] + A[4 * r + 2] * x1[2] + A[4 * r + 3] * x1[3] + B[r] * ub;
    const double end = x2[2] < 0.0 ? x2[1] - x2[2] * x2[2] / (2.0 * jm) : x2[1];
    return end < low ? end : low;
}
/* dynamics.settle_control: the least u in [lo, hi] with stop_margin >= 0 (bisection) */
static double settle_control(const double *x, const double *A, const double *B, double jm, double lo, double hi) {
    const double td = B[3];  /* B_d's jerk row is t_d */
    if (stop_margin(x, hi, A, B, td, jm) < 0.0) return hi;
    if (stop_margin(x, lo, A, B, td, jm) >= 0.0) return lo;
    for (int i = 0; i < STOP_BISECTIONS; ++i) {
        const double mid = 0.5 * (lo + hi);
        if (stop_margin(x, mid, A, B, td, jm) >= 0.0) hi = mid; else lo = mid;
    }
    return hi;
}
/* The first stage's stop bound for state x (dynamics.first_stage_floor): for callers of a graph that
   takes it as an input (the ONNX roll-out). box = [a_min, j_min, a_max, j_max]. */
double plx_first_floor(const double *x, const double *A, const double *B, const double *box) {
    const double fj = A[12] * x[0] + A[13] * x[1] + A[14] * x[2] + A[15] * x[3];
    return settle_control(x, A, B, box[3], (box[1] - fj) / B[3], (box[3] - fj) / B[3]);
}
void plx_rollout(int n, int H, int nh, const float *pre, const float *wx, const float *hw, const float *hb,
                 const float *wo, double bo, double u_scale, const double *A, const double *B, double sc,
                 double dmin, double dmax, const double *box, double *X, double *U) {
    float h[HMAX], g[HMAX];
    double x[4] = {X[0], X[1], X[2], X[3]};
    for (int k = 0; k < n; ++k) {
        double d = sc - x[0];
        d = d < dmin ? dmin : (d > dmax ? dmax : d);
        const float f[5] = {(float)x[0], (float)x[1], (float)x[2], (float)x[3], (float)d};
        const float *p = pre + (long)k * H;
        for (int i = 0; i < H; ++i) {
            float v = p[i] + f[0] * wx[i] + f[1] * wx[H + i] + f[2] * wx[2 * H + i] + f[3] * wx[3 * H + i]
                      + f[4] * wx[4 * H + i];
            h[i] = v > 0.f ? v : 0.f;
        }
        for (int l = 0; l < nh; ++l) {
            hidden_layer(H, hw + (long)l * H * H, hb + (long)l * H, h, g);
            memcpy(h, g, sizeof(float) * H);
        }
        float acc = 0.f;
        for (int j = 0; j < H; ++j) acc += wo[j] * h[j];
        double u = ((double)acc + bo) * u_scale;
        double y[4];
        for (int r = 0; r < 4; ++r)
            y[r] = A[4 * r] * x[0] + A[4 * r + 1] * x[1] + A[4 * r + 2] * x[2] + A[4 * r + 3] * x[3];
        if (box) {  /* dynamics.project_control: no reversal (the first stage: dynamics.settle_control with
                       j_max = box[3]), then next a, j into [lo, hi] = box[0..1], box[2..3]; j last */
            if (k == 0) {  /* the bisection only where u itself leaves no stop (the bound is monotone) */
                if (stop_margin(x, u, A, B, B[3], box[3]) < 0.0) {
                    const double us = settle_control(x, A, B, box[3], (box[1] - y[3]) / B[3], (box[3] - y[3]) / B[3]);
                    if (u < us) u = us;
                }
            } else if (y[1] >= 0.0 && u < -y[1] / B[1]) {
                u = -y[1] / B[1];
            }
            for (int r = 2; r < 4; ++r) {
                const double low = (box[r - 2] - y[r]) / B[r], high = (box[r] - y[r]) / B[r];
                u = u < low ? low : (u > high ? high : u);
            }
        }
        for (int r = 0; r < 4; ++r) y[r] += B[r] * u;
        memcpy(x, y, sizeof x);
        U[k] = u;
        memcpy(X + 4 * (k + 1), x, sizeof x);
    }
}
/* The whole plan in one call (PlanNetX without encoder): first-layer pre-activations of the
   parameter-only stage inputs [s_lead, v_lead, a_lead, v1, v2, t_k, (s_lead, v_lead) at the
   look-ahead stages look[k * nl + m]] from P (rows of 6 doubles), then the roll-out. pre: n * H floats. */
void plx_plan(int n, int H, int nh, int nl, const double *P, const int *look, const double *t, const float *wp,
              const float *c1, const float *wx, const float *hw, const float *hb, const float *wo, double bo,
              double u_scale, const double *A, const double *B, double sc, double dmin, double dmax,
              const double *box, double *X, double *U, float *pre) {
    float f[6 + 2 * 64];
    const int nf = 6 + 2 * nl;
    for (int k = 0; k < n; ++k) {
        const double *p = P + 6 * k;
        f[0] = (float)p[0]; f[1] = (float)p[1]; f[2] = (float)p[2]; f[3] = (float)p[3]; f[4] = (float)p[4];
        f[5] = (float)t[k];
        for (int m = 0; m < nl; ++m) {
            const double *q = P + 6 * look[k * nl + m];
            f[6 + 2 * m] = (float)q[0];
            f[7 + 2 * m] = (float)q[1];
        }
        float *o = pre + (long)k * H;
        int i0 = 0;
        for (; i0 + CH <= H; i0 += CH) {  /* 64 outputs in registers over all features (as hidden_layer) */
            v8 a[8];
            for (int t = 0; t < 8; ++t) a[t] = *(const v8u *)(c1 + i0 + 8 * t);
            for (int c = 0; c < nf; ++c) {
                const float fc = f[c];
                const v8 fv = {fc, fc, fc, fc, fc, fc, fc, fc};
                const float *w = wp + (long)c * H + i0;
                for (int t = 0; t < 8; ++t) a[t] += fv * *(const v8u *)(w + 8 * t);
            }
            for (int t = 0; t < 8; ++t) *(v8u *)(o + i0 + 8 * t) = a[t];
        }
        for (; i0 + 8 <= H; i0 += 8) {
            v8 a0 = *(const v8u *)(c1 + i0);
            for (int c = 0; c < nf; ++c) {
                const float fc = f[c];
                const v8 fv = {fc, fc, fc, fc, fc, fc, fc, fc};
                a0 += fv * *(const v8u *)(wp + (long)c * H + i0);
            }
            *(v8u *)(o + i0) = a0;
        }
        for (int i = i0; i < H; ++i) {
            float acc = c1[i];
            for (int c = 0; c < nf; ++c) acc += f[c] * wp[(long)c * H + i];
            o[i] = acc;
        }
    }
    plx_rollout(n, H, nh, pre, wx, hw, hb, wo, bo, u_scale, A, B, sc, dmin, dmax, box, X, U);
}
/* plx_plan with everything but the stage count, P and s_change prepared once in a struct: a
   ctypes call converts each argument in Python, and 24 of them were a visible part of the
   policy time (first control only). Field order = fast._PlanCtx. */
typedef struct {
    int H, nh, nl;
    const int *look; const double *t; const float *wp, *c1, *wx, *hw, *hb, *wo;
    double bo, u_scale; const double *A, *B; double dmin, dmax; const double *box;
    double *X, *U; float *pre;
} plx_ctx;
void plx_plan_ctx(const plx_ctx *c, int n, const double *P, double sc) {
    plx_plan(n, c->H, c->nh, c->nl, P, c->look, c->t, c->wp, c->c1, c->wx, c->hw, c->hb, c->wo, c->bo,
             c->u_scale, c->A, c->B, sc, c->dmin, c->dmax, c->box, c->X, c->U, c->pre);
}
/* What the learned planner's status reports about a plan X (n+1 rows of 4), U (n) for parameters P
   (rows of 6), in one pass (the numpy version costs ~0.1 ms per plan here). c = [a_brake, t_brake,
   d_min, v_min, a_min, j_min, v_max, a_max, j_max, has_lead]; out = [finite, max safety-distance
   slack, max box violation, max speed-limit violation] over stages 1..n (the maxima may be < 0). */
void plx_check(int n, const double *X, const double *U, const double *P, const double *c, double *out) {
    int finite = 1;
    double slack = -1e300, box = -1e300, limit = -1e300;
    for (int k = 0; k < n; ++k) finite &= isfinite(U[k]) != 0;
    for (int k = 1; k <= n; ++k) {
        const double s = X[4 * k], v = X[4 * k + 1], a = X[4 * k + 2], j = X[4 * k + 3];
        const double *p = P + 6 * k;
        finite &= isfinite(s) && isfinite(v) && isfinite(a) && isfinite(j);
        if (c[9] != 0.0) {
            double need = (v * v - p[1] * p[1]) / (2.0 * c[0]) + v * c[1];
            need = need > c[2] ? need : c[2];
            const double d = need - (p[0] - s);
            slack = d > slack ? d : slack;
        }
        const double e[6] = {v - c[6], a - c[7], j - c[8], c[3] - v, c[4] - a, c[5] - j};
        for (int i = 0; i < 6; ++i) box = e[i] > box ? e[i] : box;
        const double lim = v - (s < p[5] ? p[3] : p[4]);
        limit = lim > limit ? lim : limit;
    }
    out[0] = finite; out[1] = slack; out[2] = box; out[3] = limit;
}

/* sizeof(plx_ctx) and the offsets of its fields in order into out (at most n): the bindings' check
   (test_native.py against fast._PlanCtx). Returns the count written. */
#include <stddef.h>
int plx_rollout_layout(long *out, int n) {
    const long v[] = {(long)sizeof(plx_ctx), (long)offsetof(plx_ctx, H), (long)offsetof(plx_ctx, nh),
                      (long)offsetof(plx_ctx, nl), (long)offsetof(plx_ctx, look), (long)offsetof(plx_ctx, t),
                      (long)offsetof(plx_ctx, wp), (long)offsetof(plx_ctx, c1), (long)offsetof(plx_ctx, wx),
                      (long)offsetof(plx_ctx, hw), (long)offsetof(plx_ctx, hb), (long)offsetof(plx_ctx, wo),
                      (long)offsetof(plx_ctx, bo), (long)offsetof(plx_ctx, u_scale), (long)offsetof(plx_ctx, A),
                      (long)offsetof(plx_ctx, B), (long)offsetof(plx_ctx, dmin), (long)offsetof(plx_ctx, dmax),
                      (long)offsetof(plx_ctx, box), (long)offsetof(plx_ctx, X), (long)offsetof(plx_ctx, U),
                      (long)offsetof(plx_ctx, pre)};
    int m = (int)(sizeof v / sizeof v[0]);
    if (m > n) m = n;
    for (int i = 0; i < m; ++i) out[i] = v[i];
    return m;
}
