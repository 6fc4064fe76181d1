"""Iterative l1-structured pruning of a PlanNetX policy with fine-tuning between steps (the paper's
"PlanNetX l1-str"), ending in a physically smaller, dense model.

A step removes, in every linear layer whose input is a hidden layer (all but the first), the input
columns with the smallest l1 norm (``torch.nn.utils.prune.ln_structured(n=1, dim=1)``). A zero
column j of W_{i+1} means hidden unit j of layer i is never read, so the layer pair is then shrunk
exactly: row j of W_i and b_i and column j of W_{i+1} are deleted (the output is unchanged by the
shrink). Every hidden layer keeps the same width (the PlanNetX constructor and the fused C roll-out
of ``learning.fast_model`` take one width), so the result is an ordinary ``PlanNetX`` checkpoint of
a smaller ``width`` that every engine runs. The widths shrink geometrically from the source width
to the largest width whose policy has at most ``1 - target_removed`` of the source's parameters;
after each step the smaller model is fine-tuned on the training loss of ``train.loss_fn``
(the state-trajectory loss L^x) and the best validation epoch of the last step is kept.

Shapes and units as in :mod:`plannetx_ros.core.learning.models`; parameter counts are the policy's
(weights and biases of its linear layers).
"""
from __future__ import annotations

import dataclasses
import datetime
import logging
import math
import time
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import torch
import yaml
from torch import nn
from torch.nn.utils import prune

from ..config import OcpConfig
from . import dataset as ds
from .artefact import file_sha256
from .checkpoint import load_checkpoint, make_payload, save_checkpoint
from .evaluate import evaluate_model
from .models import PlanNetX, PlanNetXEnc
from .train import loss_fn

log = logging.getLogger(__name__)

METHOD = "l1_structured"


@dataclasses.dataclass(frozen=True)
class PruneConfig:
    """One pruning run.

    train_data / val_data: split folders of ``plannetx-ros dataset`` (fine-tuning and model selection);
    target_removed: fraction of the source policy's parameters removed at the end, in (0, 1);
    steps: pruning steps (each followed by ``epochs_per_step`` epochs of fine-tuning; the last step by
    ``final_epochs``); lr: Adam learning rate of each step's fine-tuning, cosine-annealed to
    lr * lr_final_factor within the step; batch_size; max_train / max_val: use at most that many
    instances (0 = all); gamma: loss discount; seed; threads: torch threads; time_budget_s: stop
    fine-tuning a step early when the run has taken this long (0 = no limit; the schedule of widths
    is always completed, so the result always has the target size).
    """

    train_data: str = "data/compress_ft/train"
    val_data: str = "data/compress/val"
    target_removed: float = 0.9
    steps: int = 5
    epochs_per_step: int = 2
    final_epochs: int = 6
    lr: float = 3e-4
    lr_final_factor: float = 0.05
    batch_size: int = 256
    max_train: int = 0
    max_val: int = 0
    gamma: float = 0.98
    seed: int = 0
    threads: int = 1
    time_budget_s: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.target_removed, bool) or not isinstance(self.target_removed, (int, float)) \
                or not 0 < self.target_removed < 1:
            raise ValueError(f"PruneConfig.target_removed must be a fraction in (0, 1), got {self.target_removed!r}")
        for name in ("steps", "batch_size", "threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"PruneConfig.{name} must be an int >= 1, got {v!r}")
        for name in ("epochs_per_step", "final_epochs", "max_train", "max_val", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"PruneConfig.{name} must be an int >= 0, got {v!r}")
        if not (isinstance(self.lr, (int, float)) and 0 < self.lr < 1):
            raise ValueError(f"PruneConfig.lr must be in (0, 1), got {self.lr!r}")
        if not (isinstance(self.lr_final_factor, (int, float)) and 0 < self.lr_final_factor <= 1):
            raise ValueError(f"PruneConfig.lr_final_factor must be in (0, 1], got {self.lr_final_factor!r}")
        if not 0 < self.gamma <= 1:
            raise ValueError(f"PruneConfig.gamma must be in (0, 1], got {self.gamma!r}")
        if not isinstance(self.time_budget_s, (int, float)) or self.time_budget_s < 0:
            raise ValueError(f"PruneConfig.time_budget_s must be >= 0, got {self.time_budget_s!r}")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PruneConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"PruneConfig: unknown field(s) {unknown}; valid fields: {sorted(names)}")
        return cls(**data)

    @classmethod
    def from_yaml(cls, path: str | Path) -> "PruneConfig":
        """A flat YAML mapping, or its ``prune:`` section."""
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
        if isinstance(data.get("prune"), dict):
            data = data["prune"]
        return cls.from_dict(data)


def policy_linears(model: PlanNetX) -> list[nn.Linear]:
    """The policy's linear layers, input to output."""
    return [m for m in model.policy if isinstance(m, nn.Linear)]


def param_count(model: nn.Module) -> int:
    """Number of parameters of the policy (PlanNetX) or of the whole module."""
    mods = policy_linears(model) if isinstance(model, PlanNetX) else [model]
    return int(sum(p.numel() for m in mods for p in m.parameters()))


def policy_params(n_in: int, width: int, depth: int) -> int:
    """Parameters of an ``mlp(n_in, width, depth)`` with one output."""
    return (n_in + 1) * width + (depth - 1) * (width + 1) * width + width + 1


def width_for(n_in: int, depth: int, max_params: int) -> int:
    """The largest uniform width whose policy has at most ``max_params`` parameters (>= 1)."""
    w = 1
    while policy_params(n_in, w + 1, depth) <= max_params:
        w += 1
    return w


def width_schedule(w0: int, w_final: int, steps: int) -> list[int]:
    """Geometric widths from w0 (exclusive) to w_final (inclusive), strictly decreasing where possible."""
    out: list[int] = []
    for i in range(1, steps + 1):
        w = int(round(w0 * (w_final / w0) ** (i / steps)))
        w = max(w_final, min(w, (out[-1] if out else w0) - 1))
        out.append(w)
    out[-1] = w_final
    return out


def prune_to_width(model: PlanNetX, width: int, cfg: OcpConfig) -> PlanNetX:
    """One pruning step of a PlanNetX made for ``cfg``: l1-structured pruning of the hidden-input
    columns to ``width`` per layer, then the physically shrunk copy (a new PlanNetX of that width,
    with the outputs of the masked model)."""
    if type(model) is not PlanNetX:
        raise ValueError(f"l1-structured pruning supports PlanNetX models, got {type(model).__name__}")
    if not 1 <= width <= model.width:
        raise ValueError(f"width must be in [1, {model.width}], got {width}")
    lins = policy_linears(model)
    keep: list[torch.Tensor] = []
    for lin in lins[1:]:
        prune.ln_structured(lin, "weight", amount=lin.in_features - width, n=1, dim=1)
        cols = torch.nonzero(lin.weight_mask.sum(dim=0) > 0).flatten()
        prune.remove(lin, "weight")
        keep.append(cols)
    small = PlanNetX(cfg, width=width, depth=model.depth, lookahead=model.lookahead,
                     project=model.project)
    small.load_state_dict({k: v for k, v in model.state_dict().items() if not k.startswith("policy.")},
                          strict=False)
    new = policy_linears(small)
    with torch.no_grad():
        for i, (src, dst) in enumerate(zip(lins, new)):
            w = src.weight
            if i > 0:
                w = w[:, keep[i - 1]]
            rows = keep[i] if i < len(keep) else slice(None)
            dst.weight.copy_(w[rows])
            dst.bias.copy_(src.bias[rows])
    return small.eval()


def load_source(path: str | Path, cfg: Optional[OcpConfig] = None) -> tuple[PlanNetX, dict[str, Any], OcpConfig]:
    """The float PlanNetX of a checkpoint (refused for another OcpConfig), its payload and its OcpConfig."""
    model, meta = load_checkpoint(path, cfg)
    if type(model) is not PlanNetX or isinstance(model, PlanNetXEnc):
        raise ValueError(f"checkpoint {path} holds a {meta['model_class']}; pruning needs a PlanNetX")
    return model, meta, OcpConfig.from_dict(meta["ocp_config"])


def _fine_tune(model: PlanNetX, pcfg: PruneConfig, epochs: int, tensors, val: ds.ExpertData,
               gen: torch.Generator, deadline: float, step: int, on_epoch: Optional[Callable[[dict], None]]
               ) -> tuple[PlanNetX, list[dict]]:
    """Fine-tune for ``epochs`` (fewer past the deadline); returns the best-validation weights."""
    x0, P, X, U = tensors
    n = x0.shape[0]
    opt = torch.optim.Adam(model.parameters(), lr=pcfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, epochs),
                                                       eta_min=pcfg.lr * pcfg.lr_final_factor)
    best_state = {k: v.clone() for k, v in model.state_dict().items()}
    best = evaluate_model(model.eval(), val)["traj_mse"]
    records = [{"step": step, "epoch": 0, "width": model.width, "val_traj_mse": best}]
    for epoch in range(epochs):
        if time.perf_counter() > deadline:
            log.info("time budget reached: step %d fine-tuning stops after %d epoch(s)", step, epoch)
            break
        model.train()
        perm = torch.randperm(n, generator=gen)
        tot = 0.0
        for i in range(0, n, pcfg.batch_size):
            idx = perm[i:i + pcfg.batch_size]
            loss = loss_fn("plannetx", model, x0[idx], P[idx], X[idx], U[idx], pcfg.gamma)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(idx)
        sched.step()
        vm = evaluate_model(model.eval(), val)
        rec = {"step": step, "epoch": epoch + 1, "width": model.width, "train_loss": tot / n,
               "val_traj_mse": vm["traj_mse"], "val_policy_mse": vm["policy_mse"]}
        records.append(rec)
        log.info("prune step %d width %d epoch %d: train %.4g val traj_mse %.4g policy_mse %.4g", step,
                 model.width, epoch + 1, rec["train_loss"], vm["traj_mse"], vm["policy_mse"])
        if on_epoch is not None:
            on_epoch(rec)
        if vm["traj_mse"] < best:
            best = vm["traj_mse"]
            best_state = {k: v.clone() for k, v in model.state_dict().items()}
    model.load_state_dict(best_state)
    return model.eval(), records


def prune_checkpoint(checkpoint: str | Path, out: str | Path, pcfg: PruneConfig,
                     cfg: Optional[OcpConfig] = None,
                     train_data: Optional[ds.ExpertData] = None, val_data: Optional[ds.ExpertData] = None,
                     on_epoch: Optional[Callable[[dict], None]] = None) -> dict[str, Any]:
    """Prune the PlanNetX of ``checkpoint`` to ``pcfg.target_removed`` and write the result as a
    self-describing checkpoint ``out`` (with a ``compression`` record and a ``.json`` sidecar).

    Returns the summary (widths, parameter counts, validation metrics before and after, wall time).
    Data of another OcpConfig than the checkpoint's are refused (ValueError).
    """
    torch.set_num_threads(pcfg.threads)
    torch.manual_seed(pcfg.seed)
    np.random.seed(pcfg.seed)
    model, meta, ck_cfg = load_source(checkpoint, cfg)
    if train_data is None:
        train_data = ds.load(pcfg.train_data, ck_cfg, limit=pcfg.max_train or None)
    if val_data is None:
        val_data = ds.load(pcfg.val_data, ck_cfg, limit=pcfg.max_val or None)
    for name, d in (("train", train_data), ("val", val_data)):
        if d.ocp_config_hash != ck_cfg.config_hash():
            raise ValueError(f"{name} data made for OcpConfig hash {d.ocp_config_hash}, not the checkpoint's "
                             f"{ck_cfg.config_hash()}")
    t0 = time.perf_counter()
    deadline = t0 + pcfg.time_budget_s if pcfg.time_budget_s else math.inf
    n_in = policy_linears(model)[0].in_features
    # a source that is itself pruned keeps the original's parameter count as the reference, so a
    # second run at the same target only fine-tunes further
    prior = meta.get("compression") or {}
    p0 = int(prior.get("params_source") or param_count(model))
    w_final = width_for(n_in, model.depth, int(math.floor((1 - pcfg.target_removed) * p0)))
    widths = width_schedule(model.width, w_final, pcfg.steps)
    before = evaluate_model(model, val_data)
    f = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)  # noqa: E731
    tensors = (f(train_data.x0), f(train_data.P), f(train_data.X), f(train_data.U))
    gen = torch.Generator().manual_seed(pcfg.seed)
    history: list[dict] = []
    for step, w in enumerate(widths, start=1):
        model = prune_to_width(model, w, ck_cfg)
        epochs = pcfg.final_epochs if step == len(widths) else pcfg.epochs_per_step
        model, recs = _fine_tune(model, pcfg, epochs, tensors, val_data, gen, deadline, step, on_epoch)
        history += recs
    after = evaluate_model(model, val_data)
    wall = time.perf_counter() - t0
    p1 = param_count(model)
    compression = {
        "method": METHOD, "source_checkpoint": str(checkpoint), "source_sha256": file_sha256(checkpoint),
        "source_width": int(prior.get("source_width") or meta["model_args"]["width"]),
        "width": int(model.width), "widths": widths,
        "params_source": p0, "params": p1, "removed_fraction": 1.0 - p1 / p0,
        "source_compression": {k: prior[k] for k in ("source_checkpoint", "source_sha256", "widths", "recipe")
                               if k in prior} or None,
        "recipe": dataclasses.asdict(pcfg), "val_before": before, "val_after": after, "wall_s": wall,
        "history": history, "created": datetime.datetime.now(datetime.timezone.utc).isoformat(),
    }
    payload = make_payload(model, "plannetx", ck_cfg,
                           dataset={"source": meta.get("dataset", {}), "fine_tune": train_data.identity,
                                    "val": val_data.identity},
                           train_config=meta.get("train_config", {}), metrics={"val": after})
    payload["compression"] = compression
    save_checkpoint(out, payload)
    log.info("pruned %s: width %d -> %d, %d -> %d policy parameters (%.1f %% removed), val traj_mse %.4g -> %.4g",
             checkpoint, compression["source_width"], model.width, p0, p1, 100.0 * (1.0 - p1 / p0),
             before["traj_mse"], after["traj_mse"])
    return {"out": str(out), **{k: compression[k] for k in ("widths", "params_source", "params",
                                                             "removed_fraction", "wall_s")},
            "val_before": before, "val_after": after}
