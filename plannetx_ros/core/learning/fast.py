"""Fast inference of the trained models: fused numpy roll-outs and a C kernel (``rollout.c``), no
autograd and no per-call allocation of modules.

Why: a torch forward pays ~5-10 us of dispatch per op; a 30-step roll-out of a 3-layer MLP is
~300 ops, i.e. milliseconds. Here every parameter-only part of the first layer (lead prediction,
speed limit, time, look-ahead, the encoder's z_k) is computed for all stages in ONE matmul per
plan; a step then costs one (5 x H) product for the state-dependent inputs, the hidden layers and
the exact dynamics x_{k+1} = A_d x_k + B_d u_k (A_d, B_d from ``core.dynamics``, stored as floats).
Optional l1-structured pruning (``keep=``) is :mod:`.prune`.

Shapes: x0 (4,), P (N+1, 6) as in ``dataset.problem_params``; plans are X (N+1, 4), U (N,) float64.
"""
from __future__ import annotations

import importlib.resources
import logging
from typing import Any, Optional

import numpy as np
import torch

from ..dynamics import discrete_matrices, first_stage_floor, project_control, stop_margin
from .models import BC, PlanNetX, PlanNetXEnc
from .normalize import D_CHANGE_MAX, D_CHANGE_MIN
from .prune import linear_layers, prune_hidden

log = logging.getLogger(__name__)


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


_C_LIB: Any = None   # the loaded kernel, False once it failed to build, None before the first try


def kernel_source() -> str:
    """The C source of the roll-out kernel (``rollout.c``, installed as package data)."""
    return importlib.resources.files(__package__).joinpath("rollout.c").read_text(encoding="utf-8")


def _native(source: Optional[str] = None):
    """The compiled roll-out kernel (built at install time, the variant for this CPU: ``core.native``), or
    None without one (no compiler). ``source``: another kernel source to build and load instead (A/B
    benchmarks); it is not kept as the process's kernel."""
    global _C_LIB
    if source is None and _C_LIB is not None:
        return _C_LIB or None
    import ctypes

    from .. import native

    try:
        lib = native.load("plx_rollout") if source is None else native.load_source("plx_rollout", source)
    except native.NativeBuildError as exc:
        log.warning("fused C roll-out unavailable (%s); using the numpy roll-out", exc)
        if source is None:
            _C_LIB = False
        return None
    vp, i, d = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
    lib.plx_rollout.restype = None
    lib.plx_rollout.argtypes = [i, i, i, vp, vp, vp, vp, vp, d, d, vp, vp, d, d, d, vp, vp, vp]
    lib.plx_check.restype = None
    lib.plx_check.argtypes = [i, vp, vp, vp, vp, vp]
    lib.plx_plan.restype = None
    lib.plx_plan.argtypes = [i, i, i, i, vp, vp, vp, vp, vp, vp, vp, vp, vp, d, d, vp, vp, d, d, d, vp, vp, vp, vp]
    lib.plx_first_floor.restype = d
    lib.plx_first_floor.argtypes = [vp, vp, vp, vp]
    lib.plx_plan_ctx.restype = None
    lib.plx_plan_ctx.argtypes = [vp, i, vp, d]
    if source is None:
        _C_LIB = lib
    return lib


class FirstStageFloor:
    """``dynamics.first_stage_floor`` for one OcpConfig's dynamics and boxes, in C where the fused
    roll-out library builds (~1 us), else in numpy: the ``u0_min`` input of the exported roll-out graph."""

    def __init__(self, t_d: float, a_min: float, a_max: float, j_min: float, j_max: float) -> None:
        from ..dynamics import box_limits

        a_d, b_d = discrete_matrices(t_d)
        self.t_d = t_d
        self._lo, self._hi = box_limits(a_min, a_max, j_min, j_max)
        self._a = np.ascontiguousarray(a_d, dtype=np.float64)
        self._b = np.ascontiguousarray(b_d, dtype=np.float64)
        self._box = np.ascontiguousarray(np.concatenate([self._lo, self._hi]), dtype=np.float64)
        self._x = np.empty(4)
        self._lib = _native()

    def __call__(self, x0: np.ndarray) -> float:
        """The bound [m/s^4] for state x0 (4,)."""
        if self._lib is None:
            return first_stage_floor(x0, self.t_d, self._lo, self._hi)
        self._x[:] = x0
        return float(self._lib.plx_first_floor(self._x.ctypes.data, self._a.ctypes.data, self._b.ctypes.data,
                                               self._box.ctypes.data))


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
    (float32 only): run the per-step loop in the compiled C kernel (``rollout.c``), falling back to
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
        layers = linear_layers(model.policy)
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
        self.w_z: Optional[np.ndarray] = w1[:, n_f:].T.astype(dtype) if isinstance(model, PlanNetXEnc) else None
        self.encoder: Any = NumpyEncoder(model) if isinstance(model, PlanNetXEnc) else None
        # raw features: 0 v, 1 a, 2 j, 3 gap, 4 v_lead, 5 a_lead, 6 v1, 7 v2, 8 d_change, 9 t, then look-ahead pairs
        look_gap = [n_f - 2 * n_look + 2 * i for i in range(n_look)]
        look_v = [c + 1 for c in look_gap]
        # state part: [s, v, a, j, d_change]; s enters every gap with -1
        w_s = -(w1f[:, 3] + (w1f[:, look_gap].sum(axis=1) if n_look else 0.0))
        # (5, H)
        self.w_x: np.ndarray = np.stack([w_s, w1f[:, 0], w1f[:, 1], w1f[:, 2], w1f[:, 8]], axis=0).astype(dtype)
        # parameter part per stage: [s_lead, v_lead, a_lead, v1, v2, t, (s_lead_{k+m}, v_lead_{k+m})...]
        cols = [3, 4, 5, 6, 7, 9] + [c for pair in zip(look_gap, look_v) for c in pair]
        self.w_p = w1f[:, cols].T.astype(dtype)  # (F_p, H)
        self.c1 = c1.astype(dtype)
        self.hidden: list[tuple[np.ndarray, np.ndarray]] = [(np.ascontiguousarray(w.astype(dtype)), b.astype(dtype))
                                                          for w, b in hidden]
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
        self._lib: Any = _native() if (native and dtype == np.float32 and self.width <= 1024) else None
        self._one_call = False
        if self._lib is not None:
            import ctypes

            # the kernel runs a width padded to a multiple of 8 with zero units (zero weights in and
            # out: relu(0) = 0 is skipped as an input and adds +0 to the output, so the plan is the
            # same) because its layers work in blocks of 8 outputs (rollout.c: hidden_layer)
            self._c_width = -(-self.width // 8) * 8
            pad = self._c_width - self.width
            padded = lambda a: np.pad(a, [(0, 0)] * (a.ndim - 1) + [(0, pad)])  # noqa: E731
            f32 = lambda a: np.ascontiguousarray(padded(np.asarray(a)), dtype=np.float32)  # noqa: E731
            self._c_wx = f32(self.w_x)
            # transposed (column-major) hidden weights for the kernel's column-by-column layers
            self._c_hw = f32(np.stack([np.pad(w.T, [(0, pad), (0, 0)]) for w, _ in self.hidden])) if self.hidden \
                else np.zeros(1, np.float32)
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
                self._c_pre = np.empty((self.n, self._c_width), dtype=np.float32)
                data = lambda a: a.ctypes.data  # noqa: E731
                self._c_ctx = _PlanCtx(self._c_width, len(self.hidden), len(self.lookahead), data(self._c_look),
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
        pre = np.ascontiguousarray(np.pad(pre, [(0, 0), (0, self._c_width - self.width)]), dtype=np.float32)
        X = np.empty((stages + 1, 4))
        X[0] = x0
        U = np.empty(stages)
        wx, hw, hb, wo = self._c_static
        self._lib.plx_rollout(stages, self._c_width, len(self.hidden), pre.ctypes.data, wx, hw, hb, wo, self.b_out,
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
                if k == 0:
                    if stop_margin(x0, u, self.t_d, float(box[3])) < 0.0:
                        u = max(u, first_stage_floor(x0, self.t_d, box[:2], box[2:]))
                elif v >= 0.0 and u < -v / b1:
                    u = -v / b1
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
            u = project_control(u, x0, self.t_d, self._box[:2], self._box[2:], first=True)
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
        self.layers: list[tuple[np.ndarray, np.ndarray]] = [(np.ascontiguousarray(w.astype(dtype)), b.astype(dtype))
                                                          for w, b in linear_layers(model.net)]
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
        f: np.ndarray = np.concatenate([x[1:4] * self.ego[0] + self.ego[1], lead.ravel(), lim]).astype(self.dtype)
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
