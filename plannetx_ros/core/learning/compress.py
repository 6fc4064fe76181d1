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

from ..dynamics import discrete_matrices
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


class FastPlanNetX:
    """Numpy roll-out of a trained PlanNetX / PlanNetXEnc (the encoder runs once per plan in torch).

    ``dtype`` float32 (default: half the memory traffic) or float64. The result matches the torch
    model to float rounding (a test checks it).
    """

    def __init__(self, model: PlanNetX, dtype: type = np.float32, keep: float = 1.0) -> None:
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
        self.width = int(self.c1.size)

    def _param_features(self, P: np.ndarray, stages: int) -> np.ndarray:
        n = stages
        look = P[self._look_idx[:n], :2].reshape(n, -1) if self.lookahead else np.empty((n, 0))
        return np.concatenate([P[:n, :5], self.t[:n, None], look], axis=1)

    def _pre(self, x0: np.ndarray, P: np.ndarray, stages: int) -> np.ndarray:
        """First-layer pre-activations of all parameter-only inputs (stages, H)."""
        pre = self._param_features(P, stages).astype(self.dtype) @ self.w_p + self.c1
        if self.w_z is not None:
            with torch.inference_mode():
                z = self.model.encode(torch.as_tensor(x0[None], dtype=torch.float32),
                                      torch.as_tensor(P[None], dtype=torch.float32))[0].numpy()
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

    def plan(self, x0: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Roll-out: X (N+1, 4), U (N,) float64."""
        pre = self._pre(x0, P, self.n)
        (a00, a01, a02, a03), (_, a11, a12, a13), (_, _, a22, a23), (_, _, _, a33) = self._a
        b0, b1, b2, b3 = self._b
        s, v, a, j = (float(x) for x in x0)
        sc = float(P[0, 5])
        xs = [(s, v, a, j)]
        us = []
        for k in range(self.n):
            u = self._control(pre[k], s, v, a, j, sc)
            s, v, a, j = (a00 * s + a01 * v + a02 * a + a03 * j + b0 * u, a11 * v + a12 * a + a13 * j + b1 * u,
                          a22 * a + a23 * j + b2 * u, a33 * j + b3 * u)
            xs.append((s, v, a, j))
            us.append(u)
        return np.array(xs), np.array(us)

    def first_control(self, x0: np.ndarray, P: np.ndarray) -> float:
        """u_0 only (the policy time of the paper)."""
        pre = self._pre(x0, P, 1)
        return self._control(pre[0], float(x0[0]), float(x0[1]), float(x0[2]), float(x0[3]), float(P[0, 5]))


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


def fast_model(model: torch.nn.Module, dtype: type = np.float32, keep: float = 1.0):
    """The numpy inference object of a trained model."""
    if isinstance(model, BC):
        return FastBC(model, dtype)
    return FastPlanNetX(model, dtype, keep)
