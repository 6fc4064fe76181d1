"""Training of the learned planners: seeded, resumable, validated every epoch, best checkpoint kept.

Run folder layout (``TrainConfig.out``)::

    last.pt          full training state (model, optimiser, scheduler, epoch, RNG, best metric)
    best.pt / .json  the self-describing checkpoint (see checkpoint.py) of the best validation epoch
    metrics.jsonl    one JSON line per epoch (losses, validation metrics, wall time)
    train_config.json

Losses (B = batch, N = horizon, gamma = 0.98, W = I, SI units):
  plannetx, plannetx_enc: L^x = mean_B 1/N sum_{k=1}^{N} gamma^k ||x_hat_k - x*_k||^2
  plannetx_lu:            L^u = mean_B 1/N sum_{k=0}^{N-1} gamma^k (u_hat_k - u*_k)^2 (u_hat from the roll-out)
  bc:                     (u_hat_0 - u*_0)^2
"""
from __future__ import annotations

import copy
import dataclasses
import json
import logging
import math
import random
import time
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import torch
import yaml

from ..config import OcpConfig, config_from_mapping
from . import dataset as ds
from .checkpoint import BACKENDS, make_payload, save_checkpoint
from .evaluate import evaluate_model
from .models import BC, PlanNetX, PlanNetXEnc

log = logging.getLogger(__name__)

SAMPLINGS = ("uniform", "loss")
_CLASS = {"plannetx": "PlanNetX", "plannetx_enc": "PlanNetXEnc", "plannetx_lu": "PlanNetX", "bc": "BC"}


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run. Paths are folders made by ``plannetx-ros dataset`` (one split each).

    model: backend name; width/depth: policy MLP; emb/heads/layers: encoder (plannetx_enc);
    lr: Adam learning rate, cosine-annealed to lr * lr_final_factor over ``epochs``;
    batch_size; epochs; seed; max_train/max_val: use at most that many instances (0 = all);
    lookahead: PlanNetX look-ahead stage offsets (empty = the paper's stage-wise input); gamma: loss discount;
    threads: torch threads; time_budget_s: stop after this wall time (0 = none); w_violation: weight of the
    row term of the loss (``RowPenalty``: the learned plan's violations of the safety distance, the speed limit
    and v >= 0 beyond the expert's, with small margins; 0 = the paper's L^x alone; validation and model
    selection use L^x alone); stop_after: stop after this many epochs of the ``epochs``-long schedule (0 = all:
    a DAgger round that hands its model to the next collection);
    init_from: checkpoint whose weights initialise the model (fine-tuning; same class and arguments,
    except ``project``, which changes no weight; a PlanNetX checkpoint may also start a PlanNetXEnc
    of the same width, depth and look-ahead: see ``init_enc_from_policy``, or a wider PlanNetX of the
    same depth and look-ahead, computing the same plan: see ``init_wider_from_policy``);
    project: clamp the learned controls to the OCP's a, j boxes in the roll-out (PlanNetX models;
    see ``models.PlanNetX``);
    ema: decay per optimiser step of an exponential moving average of the weights (0 = off). When on,
    validation, the best checkpoint and the test metrics use the averaged weights (the raw weights'
    validation trajectory MSE is logged beside them as ``val_traj_mse_raw``).
    drop_box_breaking: leave out of the training split the instances whose expert plan breaks a v, a or j
    box by more than ``constraints.HARD_TOL`` (``constraints.box_excess``). Why: from an infeasible start
    (far over a dropping limit, a standstill lead too close) the MPC's exact penalty trades box
    violations (a down to -10 m/s^2) for the other rows; a network whose controls are projected into the
    boxes cannot follow such a plan, so its loss there is irreducible: in the closed-loop aggregated data
    these are ~1 % of the instances and carried ~60 % of the training loss. Validation and test keep them.
    sampling: how an epoch's n training instances are drawn. ``uniform``: a permutation (each once).
    ``loss``: with replacement, instance i with probability p_i = sampling_mix / n + (1 - sampling_mix)
    * l_i / sum(l), l_i its latest per-instance training loss (scored once at the start, then updated
    whenever it is in a batch), and its loss weighted by 1 / (n p_i), so the objective is unchanged
    (importance sampling; the weight is at most 1 / sampling_mix). Why: the test error is dominated
    by a few hard instances (the worst 1 % carry half of the trajectory MSE), which uniform
    batches visit once per epoch.
    """

    model: str = "plannetx"
    train_data: str = "data/expert/train"
    val_data: str = "data/expert/val"
    test_data: str = ""
    out: str = "runs/plannetx"
    width: int = 256
    depth: int = 3
    emb: int = 32
    heads: int = 4
    layers: int = 3
    lookahead: tuple = ()
    lr: float = 1e-3
    lr_final_factor: float = 0.01
    batch_size: int = 128
    epochs: int = 60
    seed: int = 0
    max_train: int = 0
    max_val: int = 0
    gamma: float = 0.98
    threads: int = 1
    time_budget_s: float = 0.0
    stop_after: int = 0
    init_from: str = ""
    project: bool = False
    ema: float = 0.0
    sampling: str = "uniform"
    sampling_mix: float = 0.5
    w_violation: float = 0.0
    drop_box_breaking: bool = False

    def __post_init__(self) -> None:
        if self.model not in BACKENDS:
            raise ValueError(f"TrainConfig.model must be one of {BACKENDS}, got {self.model!r}")
        for name in ("width", "depth", "emb", "heads", "layers", "batch_size", "epochs", "threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"TrainConfig.{name} must be an int >= 1, got {v!r}")
        for name in ("max_train", "max_val", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"TrainConfig.{name} must be an int >= 0, got {v!r}")
        if not (isinstance(self.lr, (int, float)) and 0 < self.lr < 1):
            raise ValueError(f"TrainConfig.lr must be in (0, 1), got {self.lr!r}")
        if not 0 < self.lr_final_factor <= 1:
            raise ValueError(f"TrainConfig.lr_final_factor must be in (0, 1], got {self.lr_final_factor!r}")
        if not 0 < self.gamma <= 1:
            raise ValueError(f"TrainConfig.gamma must be in (0, 1], got {self.gamma!r}")
        if self.emb % self.heads:
            raise ValueError(f"TrainConfig.emb ({self.emb}) must be divisible by TrainConfig.heads ({self.heads})")
        object.__setattr__(self, "lookahead", tuple(int(m) for m in self.lookahead))
        if self.lookahead and self.model == "bc":
            raise ValueError("TrainConfig.lookahead applies to plannetx, plannetx_enc, plannetx_lu, not bc")
        if not isinstance(self.project, bool):
            raise ValueError(f"TrainConfig.project must be true or false, got {self.project!r}")
        if self.project and self.model == "bc":
            raise ValueError("TrainConfig.project applies to plannetx, plannetx_enc, plannetx_lu, not bc")
        if not (isinstance(self.w_violation, (int, float)) and 0.0 <= self.w_violation <= 1e4):
            raise ValueError(f"TrainConfig.w_violation must be in [0, 1e4], got {self.w_violation!r}")
        if self.w_violation and self.model not in ("plannetx", "plannetx_enc"):
            raise ValueError("TrainConfig.w_violation applies to the L^x models (plannetx, plannetx_enc)")
        if isinstance(self.stop_after, bool) or not isinstance(self.stop_after, int) or self.stop_after < 0:
            raise ValueError(f"TrainConfig.stop_after must be an int >= 0 (0 = all epochs), got {self.stop_after!r}")
        if self.time_budget_s < 0:
            raise ValueError(f"TrainConfig.time_budget_s must be >= 0, got {self.time_budget_s}")
        if isinstance(self.ema, bool) or not isinstance(self.ema, (int, float)) or not 0 <= self.ema < 1:
            raise ValueError(f"TrainConfig.ema must be a decay in [0, 1) (0 = off), got {self.ema!r}")
        if not isinstance(self.drop_box_breaking, bool):
            raise ValueError(f"TrainConfig.drop_box_breaking must be true or false, got {self.drop_box_breaking!r}")
        if self.sampling not in SAMPLINGS:
            raise ValueError(f"TrainConfig.sampling must be one of {SAMPLINGS}, got {self.sampling!r}")
        if isinstance(self.sampling_mix, bool) or not isinstance(self.sampling_mix, (int, float)) \
                or not 0 < self.sampling_mix <= 1:
            raise ValueError(
                f"TrainConfig.sampling_mix must be in (0, 1] (the uniform share), got {self.sampling_mix!r}")

    @classmethod
    def from_yaml(cls, path: str | Path, **overrides: Any) -> "TrainConfig":
        """Read a flat YAML mapping (or ``train:`` section); ``overrides`` (not None) win."""
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
        if "train" in data and isinstance(data["train"], dict):
            data = data["train"]
        data.update({k: v for k, v in overrides.items() if v is not None})
        return config_from_mapping(cls, data)


def build_for(tcfg: TrainConfig, cfg: OcpConfig) -> torch.nn.Module:
    """The (untrained) model of a training config."""
    if tcfg.model == "bc":
        return BC(cfg, width=tcfg.width, depth=tcfg.depth)
    if tcfg.model == "plannetx_enc":
        return PlanNetXEnc(cfg, width=tcfg.width, depth=tcfg.depth, emb=tcfg.emb, heads=tcfg.heads,
                           layers=tcfg.layers, lookahead=tcfg.lookahead, project=tcfg.project)
    return PlanNetX(cfg, width=tcfg.width, depth=tcfg.depth, lookahead=tcfg.lookahead, project=tcfg.project)


def _model_args_of(model: torch.nn.Module) -> dict:
    from .models import model_args

    return model_args(model)


@dataclasses.dataclass(frozen=True)
class RowPenalty:
    """The optional row term of the loss (``TrainConfig.w_violation``): ``weight`` times the
    discounted mean over stages of the squared hinge ``relu(e_hat - relu(e_star) + margin)`` of each
    row's signed excess e (``constraints.row_excess_torch``: safety distance [m], speed limit [m/s],
    v >= 0 [m/s]) of the learned plan against the expert's; margins [m, m/s, m/s] per row."""

    cfg: OcpConfig
    weight: float
    margins: tuple = (0.05, 0.02, 0.0)


def _row_term(rows: RowPenalty, Xh: torch.Tensor, X: torch.Tensor, P: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    from ..constraints import row_excess_torch

    mine = row_excess_torch(rows.cfg, Xh, P)
    with torch.no_grad():
        expert = row_excess_torch(rows.cfg, X, P)
    pen = sum(torch.relu(e - torch.relu(x) + m).pow(2) for e, x, m in zip(mine, expert, rows.margins))
    return (pen * w).sum(1) / w.shape[0]


def loss_fn(backend: str, model: torch.nn.Module, x0: torch.Tensor, P: torch.Tensor, X: torch.Tensor,
            U: torch.Tensor, gamma: float, reduce: bool = True, rows: Optional[RowPenalty] = None) -> torch.Tensor:
    """The training loss of ``backend`` on one batch (see module docstring): the batch mean, or
    with ``reduce=False`` the per-instance losses (B,). ``rows``: add the row term (L^x models)."""
    if backend == "bc":
        per = (model(x0, P) - U[:, 0]).pow(2)
    else:
        Xh, Uh = model(x0, P)
        n = U.shape[1]
        if backend == "plannetx_lu":
            w = gamma ** torch.arange(n, dtype=U.dtype)
            per = ((Uh - U).pow(2) * w).sum(1) / n
        else:
            w = gamma ** torch.arange(1, n + 1, dtype=X.dtype)
            per = ((Xh[:, 1:] - X[:, 1:]).pow(2).sum(2) * w).sum(1) / n
            if rows is not None and rows.weight > 0:
                per = per + rows.weight * _row_term(rows, Xh, X, P, w)
    return per.mean() if reduce else per


def _score(tcfg: TrainConfig, model: torch.nn.Module, tensors: tuple[torch.Tensor, ...],
           chunk: int = 8192) -> torch.Tensor:
    """Per-instance training losses (n,) of ``model`` (no autograd), for loss-proportional sampling."""
    x0, P, X, U = tensors
    with torch.no_grad():  # not inference_mode: the scores are updated in place during training
        return torch.cat([loss_fn(tcfg.model, model, x0[i:i + chunk], P[i:i + chunk], X[i:i + chunk],
                                  U[i:i + chunk], tcfg.gamma, reduce=False) for i in range(0, len(x0), chunk)])


def sampling_probs(score: torch.Tensor, mix: float) -> torch.Tensor:
    """p_i = mix / n + (1 - mix) l_i / sum(l) (float64, sums to 1); uniform where all l_i are 0."""
    s = score.double().clamp_min(0.0)
    n = len(s)
    tot = float(s.sum())
    if not math.isfinite(tot) or tot <= 0.0:
        return torch.full((n,), 1.0 / n, dtype=torch.float64)
    return mix / n + (1.0 - mix) * s / tot


def init_enc_from_policy(model: PlanNetXEnc, init: PlanNetX, source: str = "") -> None:
    """Start a PlanNetXEnc from a trained PlanNetX: the policy weights copied, the first layer's
    columns for the latent z set to zero, so the new model computes exactly the PlanNetX plan
    and training only adds what the encoder contributes. The encoder keeps its random init.
    Needs the same width, depth and look-ahead; ValueError otherwise."""
    if (init.width, init.depth, init.lookahead) != (model.width, model.depth, model.lookahead):
        raise ValueError(f"TrainConfig.init_from: {source} is a PlanNetX with width {init.width}, depth "
                         f"{init.depth}, lookahead {list(init.lookahead)}; this PlanNetXEnc needs width "
                         f"{model.width}, depth {model.depth}, lookahead {list(model.lookahead)}")
    src = init.policy.state_dict()
    dst = model.policy.state_dict()
    w = dst["0.weight"].clone()
    n_in = src["0.weight"].shape[1]
    w[:, :n_in] = src["0.weight"]
    w[:, n_in:] = 0.0
    src["0.weight"] = w
    model.policy.load_state_dict(src)
    log.info("PlanNetXEnc initialised from the PlanNetX policy of %s (latent columns zero)", source)


def init_wider_from_policy(model: PlanNetX, init: PlanNetX, source: str = "", noise: float = 1e-3) -> None:
    """Start a PlanNetX from a trained narrower one of the same depth, look-ahead and inputs, computing
    the same plan (function-preserving widening, Net2WiderNet): each new hidden unit copies the
    incoming weights of a randomly chosen old unit of its layer, and the outgoing weights of every
    copied unit are split evenly among its copies. Why: the extra capacity starts from the trained
    solution instead of from scratch. ``noise``: relative std of a perturbation of the copies' incoming
    weights, without which copies of one unit get equal gradients and stay equal. Uses torch's global
    generator (seeded by ``train``). ValueError on another depth, look-ahead or a smaller width."""
    if (init.depth, init.lookahead, type(init)) != (model.depth, model.lookahead, type(model)) \
            or init.width > model.width:
        raise ValueError(f"TrainConfig.init_from: {source} is a {type(init).__name__} with width {init.width}, "
                         f"depth {init.depth}, lookahead {list(init.lookahead)}; this run's "
                         f"{type(model).__name__} has width {model.width}, depth {model.depth}, lookahead "
                         f"{list(model.lookahead)} (only the width may grow)")
    src = [m for m in init.policy if isinstance(m, torch.nn.Linear)]
    dst = [m for m in model.policy if isinstance(m, torch.nn.Linear)]
    w_old, w_new = init.width, model.width
    with torch.no_grad():
        prev_map: Optional[torch.Tensor] = None    # the previous layer's unit -> source unit map
        prev_count: Optional[torch.Tensor] = None  # how many copies each source unit of it has
        for i, (a, b) in enumerate(zip(src, dst)):
            last = i == len(src) - 1
            rows = torch.arange(1) if last else \
                torch.cat([torch.arange(w_old), torch.randint(0, w_old, (w_new - w_old,))])
            weight = a.weight[rows]
            if prev_map is not None and prev_count is not None:
                weight = weight[:, prev_map] / prev_count[prev_map]
            bias = a.bias[rows].clone()
            if not last and w_new > w_old:
                extra = weight[w_old:]
                extra += noise * extra.abs().mean() * torch.randn_like(extra)
            b.weight.copy_(weight)
            b.bias.copy_(bias)
            prev_map = rows
            prev_count = torch.bincount(rows, minlength=w_old).to(weight.dtype)
    log.info("PlanNetX of width %d widened from the width-%d policy of %s", w_new, w_old, source)


def _tensors(data: ds.ExpertData) -> tuple[torch.Tensor, ...]:
    f = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    return f(data.x0), f(data.P), f(data.X), f(data.U)


def train(tcfg: TrainConfig, cfg: Optional[OcpConfig] = None,
          train_data: Optional[ds.ExpertData] = None, val_data: Optional[ds.ExpertData] = None,
          test_data: Optional[ds.ExpertData] = None,
          on_epoch: Optional[Callable[[dict], None]] = None,
          on_batch: Optional[Callable[[int, int, int], None]] = None,
          model: Optional[torch.nn.Module] = None) -> dict[str, Any]:
    """Train (or resume) the run in ``tcfg.out``; returns the final summary (best metrics, paths).

    ``model``: start from this model instead of one built from ``tcfg`` (fine-tuning a model whose
    weights come from elsewhere, e.g. a pruning step's shrunk PlanNetX); its class and arguments must
    be the ones ``tcfg`` describes and ``tcfg.init_from`` must be empty (ValueError otherwise).

    ``on_epoch(record)`` runs after each epoch with its metrics record; ``on_batch(epoch, done, n)``
    after each optimiser step (epoch 1-based, ``done`` of the epoch's ``n`` instances), e.g. for a
    progress bar.

    Data come from the config's folders unless given. The OcpConfig defaults to the training
    data's; data of another OcpConfig than ``cfg`` are refused (ValueError).
    """
    torch.set_num_threads(tcfg.threads)
    out = Path(tcfg.out)
    out.mkdir(parents=True, exist_ok=True)
    if train_data is None:
        train_data = ds.load(tcfg.train_data, cfg, limit=tcfg.max_train or None)
    if val_data is None:
        val_data = ds.load(tcfg.val_data, cfg, limit=tcfg.max_val or None)
    if test_data is None and tcfg.test_data:
        test_data = ds.load(tcfg.test_data, cfg)
    if cfg is None:
        manifest = Path(tcfg.train_data.split(",")[0]) / "manifest.json"
        if manifest.exists():
            with open(manifest, encoding="utf-8") as fh:
                cfg = OcpConfig.from_dict(json.load(fh)["ocp_config"])
        else:
            cfg = OcpConfig()
    for name, d in (("train", train_data), ("val", val_data), ("test", test_data)):
        if d is not None and d.ocp_config_hash != cfg.config_hash():
            raise ValueError(f"{name} data made for OcpConfig hash {d.ocp_config_hash}, not {cfg.config_hash()}")
    if tcfg.drop_box_breaking:
        from ..constraints import HARD_TOL, box_excess

        keep = box_excess(cfg, train_data.X) <= HARD_TOL
        log.info("drop_box_breaking: %d of %d training instances have an expert plan that breaks a box",
                 int((~keep).sum()), len(keep))
        train_data = train_data.select(keep, "box_breaking_expert_plan")
    with open(out / "train_config.json", "w", encoding="utf-8") as fh:
        json.dump(dataclasses.asdict(tcfg), fh, indent=1)

    rows = RowPenalty(cfg, float(tcfg.w_violation)) if tcfg.w_violation else None
    torch.manual_seed(tcfg.seed)
    random.seed(tcfg.seed)
    np.random.seed(tcfg.seed)
    if model is not None:
        args = _model_args_of(model)
        spec = {"width": tcfg.width, "depth": tcfg.depth, "lookahead": list(tcfg.lookahead), "project": tcfg.project}
        want = {"class": _CLASS[tcfg.model], **{k: v for k, v in spec.items() if k in args}}
        have = {"class": type(model).__name__, **{k: args[k] for k in spec if k in args}}
        if tcfg.init_from or have != want:
            raise ValueError(f"train: the given model {have} does not match the training config {want}"
                             + (" (and init_from must be empty)" if tcfg.init_from else ""))
    else:
        model = build_for(tcfg, cfg)
    if tcfg.init_from:
        from .checkpoint import load_checkpoint

        init, init_meta = load_checkpoint(tcfg.init_from, cfg)
        if type(init) is PlanNetX and type(model) is PlanNetXEnc:
            init_enc_from_policy(model, init, tcfg.init_from)
        elif isinstance(init, PlanNetX) and isinstance(model, PlanNetX) and init.width < model.width:
            init_wider_from_policy(model, init, tcfg.init_from)
        else:
            shape_args = lambda a: {k: v for k, v in a.items() if k != "project"}  # noqa: E731
            if type(init) is not type(model) or shape_args(init_meta["model_args"]) != shape_args(
                    {**init_meta["model_args"], **_model_args_of(model)}):
                raise ValueError(f"TrainConfig.init_from: {tcfg.init_from} holds a {init_meta['model_class']} "
                                 f"{init_meta['model_args']}, not this run's {type(model).__name__} "
                                 f"{_model_args_of(model)}")
            model.load_state_dict(init.state_dict())
    opt = torch.optim.Adam(model.parameters(), lr=tcfg.lr)
    # the averaged copy starts at the initial (or init_from) weights
    ema_model = copy.deepcopy(model).requires_grad_(False).eval() if tcfg.ema else None
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=tcfg.epochs, eta_min=tcfg.lr * tcfg.lr_final_factor)
    gen = torch.Generator().manual_seed(tcfg.seed)
    start_epoch, best, best_epoch = 0, math.inf, -1
    score: Optional[torch.Tensor] = None  # per-instance losses (sampling == "loss")
    last = out / "last.pt"
    if last.exists():
        state = torch.load(last, map_location="cpu", weights_only=False)
        # fields added since the run began compare at their default value
        stored = {**dataclasses.asdict(TrainConfig()), **state["train_config"]}
        free = ("time_budget_s", "stop_after")   # where a run stops, not what it computes
        same = {k: v for k, v in stored.items() if k not in free} == \
            {k: v for k, v in dataclasses.asdict(tcfg).items() if k not in free}
        if not same or state["ocp_config_hash"] != cfg.config_hash():
            raise ValueError(f"{out}: existing run has another training config or OcpConfig (only "
                             "time_budget_s and stop_after may change on resume); use a new --out folder for a "
                             "different run")
        model.load_state_dict(state["model"])
        if ema_model is not None:
            ema_model.load_state_dict(state["ema"])
        opt.load_state_dict(state["opt"])
        sched.load_state_dict(state["sched"])
        gen.set_state(state["gen"])
        torch.set_rng_state(state["torch_rng"])
        start_epoch, best, best_epoch = state["epoch"], state["best"], state["best_epoch"]
        score = state.get("score")
        log.info("resuming %s at epoch %d (best val %.4g at epoch %d)", out, start_epoch, best, best_epoch)

    x0, P, X, U = _tensors(train_data)
    vx0, vP, vX, vU = _tensors(val_data)
    identity = {"train": train_data.identity, "val": val_data.identity,
                "test": test_data.identity if test_data is not None else None}
    n = x0.shape[0]
    t_start = time.perf_counter()
    if tcfg.sampling == "loss" and score is None:
        model.eval()
        score = _score(tcfg, model, (x0, P, X, U))
        log.info("scored %d training instances in %.0f s (mean loss %.4g, top 1 %% share %.2f)", n,
                 time.perf_counter() - t_start, float(score.mean()),
                 float(score.topk(max(1, n // 100)).values.sum() / score.sum().clamp_min(1e-30)))
    wall_before = 0.0
    if (out / "metrics.jsonl").exists() and start_epoch > 0:
        lines = [json.loads(line) for line in open(out / "metrics.jsonl", encoding="utf-8") if line.strip()]
        lines = [r for r in lines if r["epoch"] <= start_epoch]
        wall_before = lines[-1]["wall_s"] if lines else 0.0
        with open(out / "metrics.jsonl", "w", encoding="utf-8") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in lines)
    summary: dict[str, Any] = {}
    # a resumed run that already reached stop_after trains nothing more (its test metrics still follow)
    end_epoch = min(tcfg.epochs, tcfg.stop_after) if tcfg.stop_after else tcfg.epochs
    for epoch in range(start_epoch, end_epoch):
        model.train()
        if score is None:
            perm, weight = torch.randperm(n, generator=gen), None
        else:
            probs = sampling_probs(score, tcfg.sampling_mix)
            perm = torch.multinomial(probs, n, replacement=True, generator=gen)
            weight = (1.0 / (n * probs)).float()
        tot, cnt = 0.0, 0
        for i in range(0, n, tcfg.batch_size):
            idx = perm[i:i + tcfg.batch_size]
            if weight is None:
                loss = loss_fn(tcfg.model, model, x0[idx], P[idx], X[idx], U[idx], tcfg.gamma, rows=rows)
            else:
                assert score is not None  # weight is set only together with score (sampling == "loss")
                per = loss_fn(tcfg.model, model, x0[idx], P[idx], X[idx], U[idx], tcfg.gamma, reduce=False, rows=rows)
                score[idx] = per.detach()
                loss = (per * weight[idx]).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if ema_model is not None:
                with torch.no_grad():
                    for pe, pm in zip(ema_model.parameters(), model.parameters()):
                        pe.lerp_(pm, 1.0 - tcfg.ema)
            tot += float(loss.detach()) * len(idx)
            cnt += len(idx)
            if on_batch is not None:
                on_batch(epoch + 1, cnt, n)
        sched.step()
        model.eval()
        evald = model if ema_model is None else ema_model
        with torch.inference_mode():
            val_loss = float(sum(loss_fn(tcfg.model, evald, vx0[i:i + 2048], vP[i:i + 2048], vX[i:i + 2048],
                                         vU[i:i + 2048], tcfg.gamma) * len(vx0[i:i + 2048])
                                 for i in range(0, len(vx0), 2048)) / len(vx0))
        vm = evaluate_model(evald, val_data)
        wall = wall_before + time.perf_counter() - t_start
        rec = {"epoch": epoch + 1, "train_loss": tot / cnt, "val_loss": val_loss, "lr": opt.param_groups[0]["lr"],
               "val_traj_mse": vm["traj_mse"], "val_policy_mse": vm["policy_mse"], "wall_s": wall}
        if ema_model is not None:
            rec["val_traj_mse_raw"] = evaluate_model(model, val_data)["traj_mse"]
        improved = val_loss < best
        if improved:
            best, best_epoch = val_loss, epoch + 1
            payload = make_payload(evald, tcfg.model, cfg, dataset=identity, train_config=dataclasses.asdict(tcfg),
                                   metrics={"val": vm, "val_loss": val_loss, "epoch": epoch + 1,
                                            "train_wall_s": wall, "n_train": n})
            save_checkpoint(out / "best.pt", payload)
        rec["best_epoch"] = best_epoch
        with open(out / "metrics.jsonl", "a", encoding="utf-8") as fh:
            fh.write(json.dumps(rec) + "\n")
        tmp = out / "last.pt.tmp"
        torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
                    "ema": ema_model.state_dict() if ema_model is not None else None, "score": score,
                    "gen": gen.get_state(), "torch_rng": torch.get_rng_state(), "epoch": epoch + 1, "best": best,
                    "best_epoch": best_epoch, "train_config": dataclasses.asdict(tcfg),
                    "ocp_config_hash": cfg.config_hash()}, tmp)
        tmp.replace(last)
        # with an on_epoch callback the caller reports the epoch (a command prints its line once)
        (log.debug if on_epoch is not None else log.info)(
            "epoch %d/%d train %.4g val %.4g traj_mse %.4g policy_mse %.4g%s (%.0f s)", epoch + 1, tcfg.epochs,
            rec["train_loss"], val_loss, vm["traj_mse"], vm["policy_mse"], " *" if improved else "", wall)
        if on_epoch is not None:
            on_epoch(rec)
        if tcfg.time_budget_s and wall >= tcfg.time_budget_s:
            log.info("time budget %.0f s reached after epoch %d", tcfg.time_budget_s, epoch + 1)
            break
        if tcfg.stop_after and epoch + 1 >= tcfg.stop_after:
            log.info("stopping after epoch %d of the %d-epoch schedule (stop_after)", epoch + 1, tcfg.epochs)
            break
    summary.update({"best_val_loss": best, "best_epoch": best_epoch, "out": str(out), "best": str(out / "best.pt")})
    if test_data is not None and (out / "best.pt").exists():
        from .checkpoint import load_checkpoint, read_checkpoint

        bmodel, payload = load_checkpoint(out / "best.pt", cfg)
        tm = evaluate_model(bmodel, test_data)
        payload = read_checkpoint(out / "best.pt")
        payload["metrics"]["test"] = tm
        save_checkpoint(out / "best.pt", payload)
        summary["test"] = tm
    return summary
