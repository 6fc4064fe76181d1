"""The learned planners in PyTorch: BC, PlanNetX (stage-wise policy rolled out through the exact
dynamics) and PlanNetXEnc (the same with a Transformer encoder over the parameter matrix).

Shapes: B = batch, N = horizon. Inputs are x0 (B, 4) [s, v, a, j] and P (B, N+1, 6) (see
``dataset.problem_params``). PlanNetX/PlanNetXEnc return X (B, N+1, 4) and U (B, N); BC returns
u0 (B,). The roll-out uses ``A_d, B_d`` from :func:`plannetx_ros.core.dynamics.discrete_matrices`
(the single definition of the dynamics), stored as buffers in the model's dtype.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from ..config import OcpConfig
from ..dynamics import STOP_BISECTIONS, box_limits, discrete_matrices
from .normalize import D_CHANGE_MAX, D_CHANGE_MIN, N_STAGE, control_scale, stage_normalizer

MODEL_CLASSES = ("PlanNetX", "PlanNetXEnc", "BC")


def mlp(n_in: int, width: int, depth: int, n_out: int = 1) -> nn.Sequential:
    """``depth`` hidden ReLU layers of ``width`` units, then a linear output layer."""
    if depth < 1 or width < 1:
        raise ValueError(f"mlp: width and depth must be >= 1, got width={width}, depth={depth}")
    layers: list[nn.Module] = []
    d = n_in
    for _ in range(depth):
        layers += [nn.Linear(d, width), nn.ReLU()]
        d = width
    layers.append(nn.Linear(d, n_out))
    return nn.Sequential(*layers)


def torch_rollout(x0: torch.Tensor, U: torch.Tensor, a_d: torch.Tensor, b_d: torch.Tensor) -> torch.Tensor:
    """States (B, N+1, 4) from x0 (B, 4) under controls U (B, N): x_{k+1} = A_d x_k + B_d u_k."""
    xs = [x0]
    x = x0
    for k in range(U.shape[1]):
        x = x @ a_d.T + U[:, k:k + 1] * b_d
        xs.append(x)
    return torch.stack(xs, dim=1)


def _cubic_min_torch(c0: torch.Tensor, c1: torch.Tensor, c2: torch.Tensor, c3: torch.Tensor,
                     t_end: float) -> torch.Tensor:
    """Torch rendering of ``dynamics.cubic_min`` (elementwise): the polynomial at the ends and at the
    stationary points (clamped into [0, t_end], so a missing one evaluates an end again)."""
    zero = torch.zeros_like(c0)
    disc = 4.0 * c2 * c2 - 12.0 * c3 * c1
    r = torch.sqrt(torch.clamp(disc, min=0.0))
    cubic = (c3 != 0) & (disc >= 0)
    den = torch.where(cubic, 6.0 * c3, torch.ones_like(c3))
    quad = (c3 == 0) & (c2 != 0)
    ts = [zero, zero + t_end, torch.where(cubic, (-2.0 * c2 + r) / den, zero),
          torch.where(cubic, (-2.0 * c2 - r) / den, zero),
          torch.where(quad, -c1 / torch.where(quad, 2.0 * c2, torch.ones_like(c2)), zero)]
    vals = []
    for t in ts:
        t = torch.clamp(t, 0.0, t_end)
        vals.append(c0 + t * (c1 + t * (c2 + t * c3)))
    return torch.stack(vals, dim=0).amin(dim=0)


def stop_margin_torch(x: torch.Tensor, u: torch.Tensor, a_t: torch.Tensor, b_d: torch.Tensor, t_d: float,
                      j_max: float) -> torch.Tensor:
    """Torch rendering of ``dynamics.stop_margin`` (B,) for states x (B, 4), controls u (B,), a_t = A_d^T."""
    low = _cubic_min_torch(x[:, 1], x[:, 2], x[:, 3] / 2.0, u / 6.0, t_d)
    x1 = x @ a_t + u[:, None] * b_d
    ub = (j_max - x1[:, 3]) / t_d
    low = torch.minimum(low, _cubic_min_torch(x1[:, 1], x1[:, 2], x1[:, 3] / 2.0, ub / 6.0, t_d))
    x2 = x1 @ a_t + ub[:, None] * b_d
    end = torch.where(x2[:, 2] < 0, x2[:, 1] - x2[:, 2] * x2[:, 2] / (2.0 * j_max), x2[:, 1])
    return torch.minimum(low, end)


def settle_control_torch(x: torch.Tensor, a_t: torch.Tensor, b_d: torch.Tensor, t_d: float, j_max: float,
                         u_lo: torch.Tensor, u_hi: torch.Tensor) -> torch.Tensor:
    """Torch rendering of ``dynamics.settle_control`` (B,): the same bisection, elementwise. Used on
    the first stage, whose state is the input x0 (no gradient through the bound)."""
    ok_hi = stop_margin_torch(x, u_hi, a_t, b_d, t_d, j_max) >= 0
    ok_lo = stop_margin_torch(x, u_lo, a_t, b_d, t_d, j_max) >= 0
    lo, hi = u_lo, u_hi
    for _ in range(STOP_BISECTIONS):
        mid = 0.5 * (lo + hi)
        ok = stop_margin_torch(x, mid, a_t, b_d, t_d, j_max) >= 0
        hi = torch.where(ok, mid, hi)
        lo = torch.where(ok, lo, mid)
    return torch.where(~ok_hi, u_hi, torch.where(ok_lo, u_lo, hi))


class _Base(nn.Module):
    """Shared buffers: dynamics, feature normalisation, control scale."""

    def __init__(self, cfg: OcpConfig) -> None:
        super().__init__()
        self.horizon = cfg.horizon
        self.t_d = cfg.t_d
        norm = stage_normalizer(cfg)
        self._dyn: dict[torch.dtype, tuple[torch.Tensor, torch.Tensor]] = {}
        self.register_buffer("feat_scale", torch.tensor(norm.scale, dtype=torch.float32))
        self.register_buffer("feat_offset", torch.tensor(norm.offset, dtype=torch.float32))
        self.u_scale = float(control_scale(cfg))
        self.box = box_limits(cfg.a_min, cfg.a_max, cfg.j_min, cfg.j_max)

    def dyn(self, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        """A_d^T (4, 4) and B_d (4,) of the core dynamics in ``dtype`` (cached; not parameters, so a
        float64 model uses the exact float64 matrices)."""
        if dtype not in self._dyn:
            a_d, b_d = discrete_matrices(self.t_d)
            with torch.inference_mode(False):  # made in inference mode, autograd could not use them later
                self._dyn[dtype] = (torch.tensor(np.array(a_d).T, dtype=dtype),
                                    torch.tensor(np.array(b_d), dtype=dtype))
        return self._dyn[dtype]

    def stage_features(self, x: torch.Tensor, p: torch.Tensor, k: int) -> torch.Tensor:
        """Normalised stage features (B, N_STAGE) of state x (B, 4) and stage parameters p (B, 6)."""
        s = x[:, 0:1]
        t = torch.full_like(s, k * self.t_d)
        dch = torch.clamp(p[:, 5:6] - s, D_CHANGE_MIN, D_CHANGE_MAX)
        f = torch.cat([x[:, 1:4], p[:, 0:1] - s, p[:, 1:5], dch, t], dim=1)
        return f * self.feat_scale + self.feat_offset


class PlanNetX(_Base):
    """pi(x_k, p_k, t_k) -> u_k (an MLP), rolled out from x0 through the exact dynamics.

    ``lookahead`` (default empty = the paper's stage-wise input): stage offsets m > 0 whose lead
    parameters [s_lead_{k+m} - s_k, v_lead_{k+m}] (index clamped to N) are appended to the stage
    features, so the policy can see a cut-in coming. They cost nothing per step at inference:
    they are parameter-only except for the -s_k shift (see ``fast.FastPlanNetX``).
    ``project``: clamp each control so the next state stays in the OCP's a and j boxes
    (:func:`plannetx_ros.core.dynamics.project_control`; the jerk box then always holds, as in the
    MPC, where it is hard). Off in checkpoints from before the option.
    """

    def __init__(self, cfg: OcpConfig, width: int = 256, depth: int = 3,
                 lookahead: tuple[int, ...] | list[int] = (), project: bool = False) -> None:
        super().__init__(cfg)
        self.width, self.depth = width, depth
        self.project = bool(project)
        self.lookahead = tuple(int(m) for m in lookahead)
        if any(m < 1 or m > cfg.horizon for m in self.lookahead):
            raise ValueError(f"lookahead offsets must be in [1, horizon={cfg.horizon}], got {self.lookahead}")
        self.register_buffer("look_scale", self.feat_scale[3:5].repeat(len(self.lookahead)).clone())
        self.register_buffer("look_offset", self.feat_offset[3:5].repeat(len(self.lookahead)).clone())
        self.policy = mlp(self._policy_inputs(), width, depth)

    def _policy_inputs(self) -> int:
        return N_STAGE + 2 * len(self.lookahead)

    def lookahead_features(self, x: torch.Tensor, P: torch.Tensor, k: int) -> torch.Tensor:
        """Normalised look-ahead features (B, 2 * len(lookahead)) at stage k."""
        idx = [min(k + m, self.horizon) for m in self.lookahead]
        q = P[:, idx, 0:2]
        q = torch.stack([q[:, :, 0] - x[:, 0:1], q[:, :, 1]], dim=2).flatten(1)
        return q * self.look_scale + self.look_offset

    def encode(self, x0: torch.Tensor, P: torch.Tensor) -> torch.Tensor | None:
        """Latent z (B, N, n_z) or None (PlanNetX has no encoder)."""
        return None

    def forward(self, x0: torch.Tensor, P: torch.Tensor,
                u0_min: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Roll-out: X (B, N+1, 4), U (B, N). ``u0_min`` (B,) [m/s^4]: the first stage's stop bound
        (``dynamics.settle_control``), when the caller computes it (the exported ONNX graph takes it
        as an input: a bisection, data-dependent, costs milliseconds unrolled in a graph); None: here."""
        z = self.encode(x0, P)
        a_t, b_d = self.dyn(x0.dtype)
        x = x0
        xs, us = [x0], []
        for k in range(self.horizon):
            f = self.stage_features(x, P[:, k], k)
            if self.lookahead:
                f = torch.cat([f, self.lookahead_features(x, P, k)], dim=1)
            if z is not None:
                f = torch.cat([f, z[:, k]], dim=1)
            u = self.policy(f)[:, 0] * self.u_scale
            free = x @ a_t
            if self.project:
                u = self.project_control(u, free, b_d, first=k == 0, x=x, u0_min=u0_min if k == 0 else None)
            x = free + u[:, None] * b_d
            xs.append(x)
            us.append(u)
        return torch.stack(xs, dim=1), torch.stack(us, dim=1)

    def project_control(self, u: torch.Tensor, free: torch.Tensor, b_d: torch.Tensor,
                        first: bool = False, x: torch.Tensor | None = None,
                        u0_min: torch.Tensor | None = None) -> torch.Tensor:
        """Torch rendering of ``dynamics.project_control``: u (B,) given the free response
        free = A_d x (B, 4); no reversal first (at the ``first`` stage, from the state x (B, 4): the
        ego can still stop without reversing; ``u0_min`` (B,): that bound computed by the caller,
        see :meth:`forward`), then the clamps in the order a, j (the last one wins)."""
        lo, hi = self.box
        if first:
            bound = u0_min
            if bound is None:
                if x is None:
                    raise ValueError("project_control: the first stage needs its state x")
                a_t = self.dyn(free.dtype)[0]
                with torch.no_grad():  # a bisection, only where some u leaves no stop (the bound is monotone)
                    if bool((stop_margin_torch(x, u, a_t, b_d, self.t_d, float(hi[1])) < 0).any()):
                        u_lo, u_hi = (float(lo[1]) - free[:, 3]) / b_d[3], (float(hi[1]) - free[:, 3]) / b_d[3]
                        bound = settle_control_torch(x, a_t, b_d, self.t_d, float(hi[1]), u_lo, u_hi)
            if bound is not None:
                u = torch.maximum(u, bound)
        else:
            stop = -free[:, 1] / b_d[1]
            u = torch.where((free[:, 1] >= 0) & (u < stop), stop, u)
        for r in (2, 3):
            u = torch.clamp(u, (lo[r - 2] - free[:, r]) / b_d[r], (hi[r - 2] - free[:, r]) / b_d[r])
        return u


class PlanNetXEnc(PlanNetX):
    """PlanNetX with a Transformer encoder psi(P, T) -> Z (B, N, emb): tokens (p_k, t_k), linear
    embedding, learned positional encoding, ``layers`` self-attention layers with ``heads`` heads."""

    N_TOKEN = 7  # s_lead - s0, v_lead, a_lead, v_max_1, v_max_2, clip(s_change - s0), t

    def __init__(self, cfg: OcpConfig, width: int = 256, depth: int = 3, emb: int = 32, heads: int = 4,
                 layers: int = 3, ff: int = 64, lookahead: tuple[int, ...] | list[int] = (),
                 project: bool = False) -> None:
        self.emb, self.heads, self.layers, self.ff = emb, heads, layers, ff
        super().__init__(cfg, width, depth, lookahead, project)
        self.embed = nn.Linear(self.N_TOKEN, emb)
        self.pos = nn.Parameter(torch.zeros(cfg.horizon, emb))
        nn.init.normal_(self.pos, std=0.02)
        layer = nn.TransformerEncoderLayer(emb, heads, dim_feedforward=ff, dropout=0.0, batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        idx = [3, 4, 5, 6, 7, 8, 9]  # gap, v_lead, a_lead, v_max_1, v_max_2, d_change, t
        self.register_buffer("tok_scale", self.feat_scale[idx].clone())
        self.register_buffer("tok_offset", self.feat_offset[idx].clone())

    def _policy_inputs(self) -> int:
        return N_STAGE + 2 * len(self.lookahead) + self.emb

    def encode(self, x0: torch.Tensor, P: torch.Tensor) -> torch.Tensor:
        n = self.horizon
        s0 = x0[:, None, 0:1]
        p = P[:, :n]
        t = torch.arange(n, dtype=P.dtype, device=P.device)[None, :, None].expand(P.shape[0], n, 1) * self.t_d
        dch = torch.clamp(p[:, :, 5:6] - s0, D_CHANGE_MIN, D_CHANGE_MAX)
        tok = torch.cat([p[:, :, 0:1] - s0, p[:, :, 1:5], dch, t], dim=2) * self.tok_scale + self.tok_offset
        return self.encoder(self.embed(tok) + self.pos)


class BC(_Base):
    """Behavioural cloning: an MLP from (x0, P) to u0 (B,).

    Input: ego [v, a, j]; per stage k = 0..N the lead [s_lead_k - s_0, v_lead_k, a_lead_k]; the
    speed limit [v_max_1, v_max_2, clip(s_change - s_0)], all min-max normalised.
    """

    def __init__(self, cfg: OcpConfig, width: int = 256, depth: int = 3) -> None:
        super().__init__(cfg)
        self.width, self.depth = width, depth
        self.net = mlp(3 + 3 * (cfg.horizon + 1) + 3, width, depth)
        sc, off = self.feat_scale, self.feat_offset
        self.register_buffer("ego_scale", sc[0:3].clone())
        self.register_buffer("ego_offset", off[0:3].clone())
        self.register_buffer("lead_scale", sc[3:6].clone())
        self.register_buffer("lead_offset", off[3:6].clone())
        self.register_buffer("lim_scale", sc[6:9].clone())
        self.register_buffer("lim_offset", off[6:9].clone())

    def features(self, x0: torch.Tensor, P: torch.Tensor) -> torch.Tensor:
        s0 = x0[:, None, 0:1]
        lead = torch.cat([P[:, :, 0:1] - s0, P[:, :, 1:3]], dim=2) * self.lead_scale + self.lead_offset
        lim = torch.cat([P[:, 0, 3:5], torch.clamp(P[:, 0, 5:6] - x0[:, 0:1], D_CHANGE_MIN, D_CHANGE_MAX)], dim=1)
        ego = x0[:, 1:4] * self.ego_scale + self.ego_offset
        return torch.cat([ego, lead.flatten(1), lim * self.lim_scale + self.lim_offset], dim=1)

    def forward(self, x0: torch.Tensor, P: torch.Tensor) -> torch.Tensor:
        """First control u0 (B,) [m/s^4]."""
        return self.net(self.features(x0, P))[:, 0] * self.u_scale


def build_model(cls_name: str, cfg: OcpConfig, args: dict[str, Any]) -> nn.Module:
    """Instantiate a model class by name (as stored in checkpoints)."""
    classes = {"PlanNetX": PlanNetX, "PlanNetXEnc": PlanNetXEnc, "BC": BC}
    if cls_name not in classes:
        raise ValueError(f"model class must be one of {MODEL_CLASSES}, got {cls_name!r}")
    return classes[cls_name](cfg, **args)


def model_args(model: nn.Module) -> dict[str, Any]:
    """Constructor arguments (besides cfg) of a model."""
    if isinstance(model, PlanNetXEnc):
        return {"width": model.width, "depth": model.depth, "emb": model.emb, "heads": model.heads,
                "layers": model.layers, "ff": model.ff, "lookahead": list(model.lookahead),
                "project": model.project}
    if isinstance(model, PlanNetX):
        return {"width": model.width, "depth": model.depth, "lookahead": list(model.lookahead),
                "project": model.project}
    return {"width": model.width, "depth": model.depth}


def bc_rollout(model: BC, x0: torch.Tensor, P: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The BC plan: BC applied in receding fashion along its own roll-out.

    At stage k the BC network sees x_k as its initial state and the remaining parameters
    P[k], ..., P[N] padded with P[N] (as if the MPC were asked again at stage k with an unchanged
    prediction). Returns X (B, N+1, 4), U (B, N). BC's trained quantity is only u_0 = U[:, 0].
    """
    n = model.horizon
    x = x0
    xs, us = [x0], []
    base = torch.arange(n + 1, device=P.device)
    a_t, b_d = model.dyn(x0.dtype)
    for k in range(n):
        idx = torch.clamp(base + k, max=n)
        u = model(x, P[:, idx])
        x = x @ a_t + u[:, None] * b_d
        xs.append(x)
        us.append(u)
    return torch.stack(xs, dim=1), torch.stack(us, dim=1)


def predict(model: nn.Module, x0: torch.Tensor, P: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Full plan X (B, N+1, 4), U (B, N) of any model (BC via :func:`bc_rollout`)."""
    if isinstance(model, BC):
        return bc_rollout(model, x0, P)
    return model(x0, P)
