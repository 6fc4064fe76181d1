"""Inference export: the trained torch models as fused numpy roll-outs (no autograd, no per-call
allocation of modules), plus optional l1-structured pruning of hidden units.

Why: a torch forward pays ~5-10 us of dispatch per op; a 30-step roll-out of a 3-layer MLP is
~300 ops, i.e. milliseconds. Here every parameter-only part of the first layer (lead prediction,
speed limit, time, look-ahead, the encoder's z_k) is computed for all stages in ONE matmul per
plan; a step then costs one (5 x H) product for the state-dependent inputs, the hidden layers and
the exact dynamics x_{k+1} = A_d x_k + B_d u_k (A_d, B_d from ``core.dynamics``, stored as floats).

Shapes: x0 (4,), P (N+1, 6) as in ``dataset.problem_params``; plans are X (N+1, 4), U (N,) float64.
"""
from __future__ import annotations

import logging
from typing import Optional

import numpy as np
import torch

from ..dynamics import discrete_matrices, project_control
from .models import BC, PlanNetX, PlanNetXEnc
from .normalize import D_CHANGE_MAX, D_CHANGE_MIN

log = logging.getLogger(__name__)


def _linears(seq: torch.nn.Sequential) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(m.weight.detach().double().numpy().copy(), m.bias.detach().double().numpy().copy())
            for m in seq if isinstance(m, torch.nn.Linear)]


def prune_hidden(layers: list[tuple[np.ndarray, np.ndarray]], keep: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """l1-structured pruning: keep the fraction ``keep`` of each hidden layer's units with the largest
    l1 norm of outgoing weights (removing a unit deletes a row of W_i and a column of W_{i+1})."""
    if not 0 < keep <= 1:
        raise ValueError(f"keep must be in (0, 1], got {keep}")
    out = [(w.copy(), b.copy()) for w, b in layers]
    for i in range(len(out) - 1):
        w_next = out[i + 1][0]
        score = np.abs(w_next).sum(axis=0)
        n_keep = max(1, int(round(keep * score.size)))
        idx = np.sort(np.argsort(-score)[:n_keep])
        out[i] = (out[i][0][idx], out[i][1][idx])
        out[i + 1] = (w_next[:, idx], out[i + 1][1])
    return out


class NumpyEncoder:
    """The PlanNetXEnc Transformer encoder in numpy (post-norm layers, ReLU feed-forward, no dropout),
    about 5x faster than torch for one 30-token sequence. ``encode(x0, P) -> Z (N, emb)``."""

    def __init__(self, model: PlanNetXEnc) -> None:
        g = lambda t: t.detach().double().numpy().copy()  # noqa: E731
        self.n = model.horizon
        self.t = np.arange(self.n) * model.t_d
        self.tok_scale, self.tok_offset = g(model.tok_scale), g(model.tok_offset)
        self.w_emb, self.b_emb, self.pos = g(model.embed.weight).T, g(model.embed.bias), g(model.pos)
        self.heads = model.heads
        self.layers = []
        for lay in model.encoder.layers:
            if lay.norm_first or lay.activation_relu_or_gelu != 1:
                raise ValueError("NumpyEncoder supports post-norm ReLU encoder layers only")
            sa = lay.self_attn
            self.layers.append((g(sa.in_proj_weight).T, g(sa.in_proj_bias), g(sa.out_proj.weight).T,
                                g(sa.out_proj.bias), g(lay.linear1.weight).T, g(lay.linear1.bias),
                                g(lay.linear2.weight).T, g(lay.linear2.bias), g(lay.norm1.weight),
                                g(lay.norm1.bias), lay.norm1.eps, g(lay.norm2.weight), g(lay.norm2.bias),
                                lay.norm2.eps))

    @staticmethod
    def _ln(x: np.ndarray, w: np.ndarray, b: np.ndarray, eps: float) -> np.ndarray:
        mu = x.mean(axis=1, keepdims=True)
        xc = x - mu
        return xc / np.sqrt((xc * xc).mean(axis=1, keepdims=True) + eps) * w + b

    def encode(self, x0: np.ndarray, P: np.ndarray) -> np.ndarray:
        n, s0 = self.n, float(x0[0])
        p = P[:n]
        tok = np.column_stack([p[:, 0] - s0, p[:, 1:5], np.clip(p[:, 5] - s0, D_CHANGE_MIN, D_CHANGE_MAX), self.t])
        x = (tok * self.tok_scale + self.tok_offset) @ self.w_emb + self.b_emb + self.pos
        e = x.shape[1]
        h, dh = self.heads, e // self.heads
        for (w_in, b_in, w_o, b_o, w1, b1, w2, b2, n1w, n1b, n1e, n2w, n2b, n2e) in self.layers:
            qkv = x @ w_in + b_in                                        # (n, 3e)
            q = qkv[:, :e].reshape(n, h, dh).transpose(1, 0, 2)          # (h, n, dh)
            k = qkv[:, e:2 * e].reshape(n, h, dh).transpose(1, 2, 0)     # (h, dh, n)
            v = qkv[:, 2 * e:].reshape(n, h, dh).transpose(1, 0, 2)
            a = (q @ k) * (1.0 / np.sqrt(dh))
            a = np.exp(a - a.max(axis=2, keepdims=True))
            a /= a.sum(axis=2, keepdims=True)
            att = (a @ v).transpose(1, 0, 2).reshape(n, e) @ w_o + b_o
            x = self._ln(x + att, n1w, n1b, n1e)
            ff = np.maximum(x @ w1 + b1, 0.0) @ w2 + b2
            x = self._ln(x + ff, n2w, n2b, n2e)
        return x


_C_SOURCE = r"""
/* Fused PlanNetX roll-out: n steps of h = relu(pre_k + Wx^T f(x_k)); hidden ReLU layers; u = w.h + b;
   x_{k+1} = A x_k + B u. Weights float32, states float64. Built by compress._native().
   Hidden layers are evaluated column by column (hw holds each W transposed, W^T[j][i] = W[i][j]):
   g += h_j W[:, j] over the nonzero h_j only (ReLU zeros skipped without a branch per column),
   with the outputs in blocks of CH floats kept in vector registers: no horizontal sums and no
   dependency chain through one accumulator (measured: 3.8 us per 256x256 layer vs 10 us for the
   row-by-row dot products, half the inputs zero, this machine). */
#include <math.h>
#include <string.h>
#define HMAX 1024
#define CH 64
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
    for (int i = i0; i < H; ++i) {  /* widths that are not a multiple of CH */
        float acc = b[i];
        for (int q = 0; q < m; ++q) acc += h[nz[q]] * Wt[(long)nz[q] * H + i];
        g[i] = acc > 0.f ? acc : 0.f;
    }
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
        if (box)  /* dynamics.project_control: next a, j into [lo, hi] = box[0..1], box[2..3]; j last */
            for (int r = 2; r < 4; ++r) {
                const double low = (box[r - 2] - y[r]) / B[r], high = (box[r] - y[r]) / B[r];
                u = u < low ? low : (u > high ? high : u);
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
   policy time (first control only). Field order = compress._PlanCtx. */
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
"""
# no -ffast-math: it links crtfastmath.o, which sets flush-to-zero for the whole process
_C_FLAGS = ["-O3", "-march=native", "-fno-math-errno", "-ffp-contract=fast", "-fassociative-math", "-fno-signed-zeros",
            "-fno-trapping-math", "-fPIC", "-shared", "-std=c99"]
_C_LIB = None


def _native():
    """The compiled roll-out kernel (built once into the project's cache dir), or None without a compiler."""
    global _C_LIB
    if _C_LIB is not None:
        return _C_LIB or None
    import ctypes
    import hashlib
    import os
    import shutil
    import subprocess
    import tempfile

    from ..planners._native import _cpu_tag, cache_dir

    key = hashlib.sha256((_C_SOURCE + " ".join(_C_FLAGS) + _cpu_tag()).encode()).hexdigest()[:16]
    target = cache_dir() / f"plx_rollout_{key}.so"
    try:
        if not target.exists():
            cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
            if not cc:
                raise OSError("no C compiler")
            target.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=target.parent) as tmpd:
                src = os.path.join(tmpd, "rollout.c")
                with open(src, "w", encoding="utf-8") as fh:
                    fh.write(_C_SOURCE)
                out = os.path.join(tmpd, "rollout.so")
                proc = subprocess.run([cc, *_C_FLAGS, "-o", out, src], capture_output=True, text=True)
                if proc.returncode != 0:
                    raise OSError(proc.stderr[:500])
                os.replace(out, target)
        lib = ctypes.CDLL(str(target))
        vp, i, d = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        lib.plx_rollout.restype = None
        lib.plx_rollout.argtypes = [i, i, i, vp, vp, vp, vp, vp, d, d, vp, vp, d, d, d, vp, vp, vp]
        lib.plx_check.restype = None
        lib.plx_check.argtypes = [i, vp, vp, vp, vp, vp]
        lib.plx_plan.restype = None
        lib.plx_plan.argtypes = [i, i, i, i, vp, vp, vp, vp, vp, vp, vp, vp, vp, d, d, vp, vp, d, d, d, vp, vp, vp, vp]
        lib.plx_plan_ctx.restype = None
        lib.plx_plan_ctx.argtypes = [vp, i, vp, d]
        _C_LIB = lib
    except OSError as exc:
        log.warning("fused C roll-out unavailable (%s); using the numpy roll-out", exc)
        _C_LIB = False
    return _C_LIB or None


def _plan_ctx_type():
    import ctypes

    vp, i, d = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
    names = [("H", i), ("nh", i), ("nl", i), ("look", vp), ("t", vp), ("wp", vp), ("c1", vp), ("wx", vp),
             ("hw", vp), ("hb", vp), ("wo", vp), ("bo", d), ("u_scale", d), ("A", vp), ("B", vp), ("dmin", d),
             ("dmax", d), ("box", vp), ("X", vp), ("U", vp), ("pre", vp)]
    return type("_PlanCtx", (ctypes.Structure,), {"_fields_": names})


_PlanCtx = _plan_ctx_type()  # the C plx_ctx; the arrays it points to are kept alive by the FastPlanNetX


class FastPlanNetX:
    """Fused roll-out of a trained PlanNetX / PlanNetXEnc (the encoder runs once per plan, in numpy).

    ``dtype`` float32 (default: half the memory traffic) or float64 for the numpy path; ``native``
    (float32 only): run the per-step loop in the compiled C kernel (``_C_SOURCE``), falling back to
    numpy when no compiler is available. Results match the torch model to float rounding (tested).
    The native path keeps its output buffers in the object: use one instance per thread (as the
    planner node does: one backend object, plans from one callback group).
    """

    def __init__(self, model: PlanNetX, dtype: type = np.float32, keep: float = 1.0, native: bool = False) -> None:
        if not isinstance(model, PlanNetX):
            raise ValueError(f"FastPlanNetX needs a PlanNetX/PlanNetXEnc, got {type(model).__name__}")
        self.model = model.eval()
        self.n = model.horizon
        self.t_d = model.t_d
        self.dtype = dtype
        layers = _linears(model.policy)
        if keep < 1.0:
            layers = prune_hidden(layers, keep)
        (w1, b1), hidden, (wo, bo) = layers[0], layers[1:-1], layers[-1]
        scale = model.feat_scale.double().numpy()
        offset = model.feat_offset.double().numpy()
        n_look = len(model.lookahead)
        fs = np.concatenate([scale, model.look_scale.double().numpy()])
        fo = np.concatenate([offset, model.look_offset.double().numpy()])
        n_f = fs.size
        w1f = w1[:, :n_f] * fs            # acts on raw features
        c1 = b1 + w1[:, :n_f] @ fo
        self.w_z = w1[:, n_f:].T.astype(dtype) if isinstance(model, PlanNetXEnc) else None
        self.encoder = NumpyEncoder(model) if isinstance(model, PlanNetXEnc) else None
        # raw features: 0 v, 1 a, 2 j, 3 gap, 4 v_lead, 5 a_lead, 6 v1, 7 v2, 8 d_change, 9 t, then look-ahead pairs
        look_gap = [n_f - 2 * n_look + 2 * i for i in range(n_look)]
        look_v = [c + 1 for c in look_gap]
        # state part: [s, v, a, j, d_change]; s enters every gap with -1
        w_s = -(w1f[:, 3] + (w1f[:, look_gap].sum(axis=1) if n_look else 0.0))
        self.w_x = np.stack([w_s, w1f[:, 0], w1f[:, 1], w1f[:, 2], w1f[:, 8]], axis=0).astype(dtype)  # (5, H)
        # parameter part per stage: [s_lead, v_lead, a_lead, v1, v2, t, (s_lead_{k+m}, v_lead_{k+m})...]
        cols = [3, 4, 5, 6, 7, 9] + [c for pair in zip(look_gap, look_v) for c in pair]
        self.w_p = w1f[:, cols].T.astype(dtype)  # (F_p, H)
        self.c1 = c1.astype(dtype)
        self.hidden = [(np.ascontiguousarray(w.astype(dtype)), b.astype(dtype)) for w, b in hidden]
        self.w_out = wo[0].astype(dtype)
        self.b_out = float(bo[0])
        self.u_scale = model.u_scale
        self.lookahead = model.lookahead
        self.t = np.arange(self.n) * self.t_d
        self._look_idx = np.array([[min(k + m, self.n) for m in self.lookahead] for k in range(self.n)],
                                  dtype=np.int64).reshape(self.n, n_look)
        a_d, b_d = discrete_matrices(self.t_d)
        self._a = [[float(a_d[i, j]) for j in range(4)] for i in range(4)]
        self._b = [float(v) for v in b_d]
        # box projection of each control (models.PlanNetX.project): bounds of the next a, j
        self.project = bool(getattr(model, "project", False))
        self._box = np.concatenate(model.box) if self.project else None
        self.width = int(self.c1.size)
        self._lib = _native() if (native and dtype == np.float32 and self.width <= 1024) else None
        self._one_call = False
        if self._lib is not None:
            import ctypes

            f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
            self._c_wx = f32(self.w_x)
            # transposed (column-major) hidden weights for the kernel's column-by-column layers
            self._c_hw = f32(np.stack([w.T for w, _ in self.hidden])) if self.hidden else np.zeros(1, np.float32)
            self._c_hb = f32(np.stack([b for _, b in self.hidden])) if self.hidden else np.zeros(1, np.float32)
            self._c_wo = f32(self.w_out)
            self._c_a = np.ascontiguousarray(a_d, dtype=np.float64)
            self._c_b = np.ascontiguousarray(b_d, dtype=np.float64)
            ptr = lambda a: ctypes.c_void_p(a.ctypes.data)  # noqa: E731
            self._c_static = (ptr(self._c_wx), ptr(self._c_hw), ptr(self._c_hb), ptr(self._c_wo))
            self._c_dyn = (ptr(self._c_a), ptr(self._c_b))
            self._c_box = None if self._box is None else np.ascontiguousarray(self._box, dtype=np.float64)
            # one-call path (no encoder): parameter features, first layer and roll-out in C, with
            # every pointer but P's prepared here (per-call Python work is what the policy time is made of)
            self._one_call = self.encoder is None and len(self.lookahead) <= 64
            if self._one_call:
                self._c_look = np.ascontiguousarray(self._look_idx, dtype=np.int32)
                self._c_t = np.ascontiguousarray(self.t, dtype=np.float64)
                self._c_wp = f32(self.w_p)
                self._c_c1 = f32(self.c1)
                self._c_X = np.empty((self.n + 1, 4))
                self._c_U = np.empty(self.n)
                self._c_pre = np.empty((self.n, self.width), dtype=np.float32)
                data = lambda a: a.ctypes.data  # noqa: E731
                self._c_ctx = _PlanCtx(self.width, len(self.hidden), len(self.lookahead), data(self._c_look),
                                       data(self._c_t), data(self._c_wp), data(self._c_c1), data(self._c_wx),
                                       data(self._c_hw), data(self._c_hb), data(self._c_wo), self.b_out, self.u_scale,
                                       data(self._c_a), data(self._c_b), D_CHANGE_MIN, D_CHANGE_MAX,
                                       None if self._c_box is None else data(self._c_box), data(self._c_X),
                                       data(self._c_U), data(self._c_pre))
                self._c_ctx_ptr = ctypes.addressof(self._c_ctx)
        self.native = self._lib is not None

    def _param_features(self, P: np.ndarray, stages: int) -> np.ndarray:
        n = stages
        look = P[self._look_idx[:n], :2].reshape(n, -1) if self.lookahead else np.empty((n, 0))
        return np.concatenate([P[:n, :5], self.t[:n, None], look], axis=1)

    def _pre(self, x0: np.ndarray, P: np.ndarray, stages: int) -> np.ndarray:
        """First-layer pre-activations of all parameter-only inputs (stages, H)."""
        pre = self._param_features(P, stages).astype(self.dtype) @ self.w_p + self.c1
        if self.w_z is not None:
            z = self.encoder.encode(x0, P)
            pre += z[:stages].astype(self.dtype) @ self.w_z
        return pre

    def _control(self, pre_k: np.ndarray, s: float, v: float, a: float, j: float, sc: float) -> float:
        d = sc - s
        d = D_CHANGE_MIN if d < D_CHANGE_MIN else (D_CHANGE_MAX if d > D_CHANGE_MAX else d)
        h = np.array((s, v, a, j, d), dtype=self.dtype) @ self.w_x
        h += pre_k
        np.maximum(h, 0.0, out=h)
        for w, b in self.hidden:
            h = w @ h
            h += b
            np.maximum(h, 0.0, out=h)
        return (float(self.w_out @ h) + self.b_out) * self.u_scale

    def _call(self, x0: np.ndarray, P: np.ndarray, stages: int) -> None:
        """The one-call C path into the internal buffers _c_X, _c_U (P: (N+1, 6) float64)."""
        P = np.ascontiguousarray(P, dtype=np.float64)
        if P.shape != (self.n + 1, 6):
            raise ValueError(f"P must have shape ({self.n + 1}, 6), got {P.shape}")
        self._c_X[0] = x0
        self._lib.plx_plan_ctx(self._c_ctx_ptr, stages, P.ctypes.data, float(P[0, 5]))

    def _rollout_c(self, pre: np.ndarray, x0: np.ndarray, P: np.ndarray, stages: int) -> tuple[np.ndarray, np.ndarray]:
        """The C roll-out of ``stages`` steps from first-layer pre-activations computed in numpy (encoder models)."""
        pre = np.ascontiguousarray(pre, dtype=np.float32)
        X = np.empty((stages + 1, 4))
        X[0] = x0
        U = np.empty(stages)
        wx, hw, hb, wo = self._c_static
        self._lib.plx_rollout(stages, self.width, len(self.hidden), pre.ctypes.data, wx, hw, hb, wo, self.b_out,
                              self.u_scale, *self._c_dyn, float(P[0, 5]), D_CHANGE_MIN, D_CHANGE_MAX,
                              None if self._c_box is None else self._c_box.ctypes.data, X.ctypes.data, U.ctypes.data)
        return X, U

    def plan(self, x0: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Roll-out: X (N+1, 4), U (N,) float64."""
        if self._lib is not None and self._one_call:
            self._call(x0, P, self.n)
            return self._c_X.copy(), self._c_U.copy()
        pre = self._pre(x0, P, self.n)
        if self._lib is not None:
            return self._rollout_c(pre, x0, P, self.n)
        (a00, a01, a02, a03), (_, a11, a12, a13), (_, _, a22, a23), (_, _, _, a33) = self._a
        b0, b1, b2, b3 = self._b
        s, v, a, j = (float(x) for x in x0)
        sc = float(P[0, 5])
        xs = [(s, v, a, j)]
        us = []
        box = self._box
        for k in range(self.n):
            u = self._control(pre[k], s, v, a, j, sc)
            s, v, a, j = (a00 * s + a01 * v + a02 * a + a03 * j, a11 * v + a12 * a + a13 * j, a22 * a + a23 * j,
                          a33 * j)
            if box is not None:  # dynamics.project_control, with the free response already computed
                for low, high in (((box[0] - a) / b2, (box[2] - a) / b2), ((box[1] - j) / b3, (box[3] - j) / b3)):
                    u = low if u < low else (high if u > high else u)
            s, v, a, j = s + b0 * u, v + b1 * u, a + b2 * u, j + b3 * u
            xs.append((s, v, a, j))
            us.append(u)
        return np.array(xs), np.array(us)

    def first_control(self, x0: np.ndarray, P: np.ndarray) -> float:
        """u_0 only (the policy time of the paper)."""
        if self._lib is not None and self._one_call:
            self._call(x0, P, 1)
            return float(self._c_U[0])
        pre = self._pre(x0, P, 1)
        if self._lib is not None:
            return float(self._rollout_c(pre, x0, P, 1)[1][0])
        u = self._control(pre[0], float(x0[0]), float(x0[1]), float(x0[2]), float(x0[3]), float(P[0, 5]))
        if self._box is not None:
            u = project_control(u, x0, self.t_d, self._box[:2], self._box[2:])
        return u


class FastBC:
    """Numpy BC: ``first_control`` is one MLP evaluation; ``plan`` the receding roll-out of
    :func:`models.bc_rollout` (BC re-applied at every stage of its own roll-out)."""

    def __init__(self, model: BC, dtype: type = np.float32) -> None:
        if not isinstance(model, BC):
            raise ValueError(f"FastBC needs a BC model, got {type(model).__name__}")
        self.model = model.eval()
        self.n = model.horizon
        self.dtype = dtype
        self.layers = [(np.ascontiguousarray(w.astype(dtype)), b.astype(dtype)) for w, b in _linears(model.net)]
        self.u_scale = model.u_scale
        sc, off = model.feat_scale.double().numpy(), model.feat_offset.double().numpy()
        self.ego = (sc[0:3], off[0:3])
        self.lead = (sc[3:6], off[3:6])
        self.lim = (sc[6:9], off[6:9])
        a_d, b_d = discrete_matrices(model.t_d)
        self.a_d, self.b_d = np.array(a_d), np.array(b_d)
        self._base = np.arange(self.n + 1)

    def _u(self, x: np.ndarray, P: np.ndarray) -> float:
        lead = np.column_stack([P[:, 0] - x[0], P[:, 1:3]]) * self.lead[0] + self.lead[1]
        dch = min(max(P[0, 5] - x[0], D_CHANGE_MIN), D_CHANGE_MAX)
        lim = np.array([P[0, 3], P[0, 4], dch]) * self.lim[0] + self.lim[1]
        f = np.concatenate([x[1:4] * self.ego[0] + self.ego[1], lead.ravel(), lim]).astype(self.dtype)
        h = f
        for i, (w, b) in enumerate(self.layers):
            h = w @ h
            h += b
            if i < len(self.layers) - 1:
                np.maximum(h, 0.0, out=h)
        return float(h[0]) * self.u_scale

    def first_control(self, x0: np.ndarray, P: np.ndarray) -> float:
        return self._u(np.asarray(x0, np.float64), P)

    def plan(self, x0: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X = np.empty((self.n + 1, 4))
        U = np.empty(self.n)
        X[0] = x0
        for k in range(self.n):
            U[k] = self._u(X[k], P[np.minimum(self._base + k, self.n)])
            X[k + 1] = self.a_d @ X[k] + self.b_d * U[k]
        return X, U


def fast_model(model: torch.nn.Module, dtype: type = np.float32, keep: float = 1.0, native: bool = False):
    """The fused inference object of a trained model (``native``: C kernel for PlanNetX roll-outs)."""
    if isinstance(model, BC):
        return FastBC(model, dtype)
    return FastPlanNetX(model, dtype, keep, native)
