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
after each step the smaller model is fine-tuned by ``train.train`` (the project's one training loop:
the state-trajectory loss L^x, optionally its row term, loss-proportional sampling and a weight
average; each step a resumable run folder under ``work_dir``) and the best validation epoch of each
step is what the next step prunes.

Shapes and units as in :mod:`plannetx_ros.core.learning.models`; parameter counts are the policy's
(weights and biases of its linear layers).
"""
from __future__ import annotations

import contextlib
import dataclasses
import datetime
import hashlib
import logging
import math
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import torch
import yaml
from torch import nn
from torch.nn.utils import prune

from ..config import OcpConfig, config_from_mapping
from . import dataset as ds
from .artefact import file_sha256
from .checkpoint import load_checkpoint, make_payload, save_checkpoint
from .evaluate import evaluate_model
from .models import PlanNetX, PlanNetXEnc
from .train import TrainConfig, train

log = logging.getLogger(__name__)

METHOD = "l1_structured"


@dataclasses.dataclass(frozen=True)
class PruneConfig:
    """One pruning run.

    train_data / val_data: split folders of ``plannetx-ros dataset`` or ``aggregate`` (comma-separated
    lists, as in ``TrainConfig``; fine-tuning and model selection);
    target_removed: fraction of the source policy's parameters removed at the end, in (0, 1);
    steps: pruning steps (each followed by ``epochs_per_step`` epochs of fine-tuning; the last step by
    ``final_epochs``); lr: Adam learning rate of each step's fine-tuning, cosine-annealed to
    lr * lr_final_factor within the step; batch_size; max_train / max_val: use at most that many
    instances (0 = all); gamma: loss discount; seed; threads: torch threads; ema, sampling,
    sampling_mix, w_violation: as in ``TrainConfig`` (weight average, loss-proportional sampling, row
    term of the loss); time_budget_s: stop fine-tuning when the run has taken this long (0 = no
    limit; the schedule of widths is always completed, so the result always has the target size);
    work_dir: folder of the steps' training runs (``step<k>_w<width>/``, resumable: a re-run with the
    same recipe continues where it stopped; "" = a temporary folder, removed at the end).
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
    ema: float = 0.0
    sampling: str = "uniform"
    sampling_mix: float = 0.5
    w_violation: float = 0.0
    work_dir: str = ""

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
        if not isinstance(self.work_dir, str):
            raise ValueError(f"PruneConfig.work_dir must be a folder path (str), got {self.work_dir!r}")
        try:  # the fields shared with the training loop, validated by its config
            self.train_config(width=1, depth=1, lookahead=(), project=False, epochs=1, out=".")
        except ValueError as exc:
            raise ValueError(str(exc).replace("TrainConfig.", "PruneConfig.")) from None

    def train_config(self, *, width: int, depth: int, lookahead: tuple, project: bool, epochs: int,
                     out: str) -> TrainConfig:
        """The ``TrainConfig`` of one step's fine-tuning of a PlanNetX of these arguments."""
        return TrainConfig(model="plannetx", train_data=self.train_data, val_data=self.val_data, out=out,
                           width=width, depth=depth, lookahead=tuple(lookahead), project=project, lr=self.lr,
                           lr_final_factor=self.lr_final_factor, batch_size=self.batch_size, epochs=epochs,
                           seed=self.seed, max_train=self.max_train, max_val=self.max_val, gamma=self.gamma,
                           threads=self.threads, ema=self.ema, sampling=self.sampling,
                           sampling_mix=self.sampling_mix, w_violation=self.w_violation)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PruneConfig":
        return config_from_mapping(cls, data)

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


def _weights_sha256(model: nn.Module) -> str:
    """SHA-256 of a model's state (names, shapes and float32 bytes of every tensor, in order)."""
    h = hashlib.sha256()
    for k, v in model.state_dict().items():
        h.update(f"{k}{tuple(v.shape)}".encode())
        h.update(v.detach().to("cpu", torch.float32).contiguous().numpy().tobytes())
    return h.hexdigest()


def _fine_tune(model: PlanNetX, pcfg: PruneConfig, epochs: int, cfg: OcpConfig, train_data: ds.ExpertData,
               val_data: ds.ExpertData, folder: Path, deadline: float, step: int,
               on_epoch: Optional[Callable[[dict], None]]) -> tuple[PlanNetX, list[dict]]:
    """One step's fine-tuning: ``train.train`` from ``model`` in the run folder ``folder`` (resumed
    if it exists), for ``epochs`` (fewer past the deadline); returns the best-validation model and
    the epoch records (with ``step`` and ``width``)."""
    budget = deadline - time.perf_counter()
    if epochs == 0 or budget <= 0:
        if epochs:
            log.info("time budget reached: step %d (width %d) is not fine-tuned", step, model.width)
        return model, []
    tcfg = dataclasses.replace(
        pcfg.train_config(width=model.width, depth=model.depth, lookahead=model.lookahead,
                          project=model.project, epochs=epochs, out=str(folder)),
        time_budget_s=0.0 if math.isinf(budget) else max(1.0, budget))
    # a run folder belongs to the model it starts from: resuming it from another (a changed source or
    # earlier step) would continue a different fine-tuning
    start = _weights_sha256(model)
    mark = folder / "start_sha256"
    if mark.exists() and mark.read_text(encoding="utf-8").strip() != start:
        raise ValueError(f"{folder} holds the fine-tuning of another starting model (a different source or "
                         "recipe); use a new PruneConfig.work_dir")
    folder.mkdir(parents=True, exist_ok=True)
    mark.write_text(start + "\n", encoding="utf-8")
    records: list[dict] = []

    def record(rec: dict) -> None:
        rec = {"step": step, "width": model.width, **rec}
        records.append(rec)
        log.info("prune step %d width %d epoch %d: train %.4g val traj_mse %.4g policy_mse %.4g", step,
                 model.width, rec["epoch"], rec["train_loss"], rec["val_traj_mse"], rec["val_policy_mse"])
        if on_epoch is not None:
            on_epoch(rec)

    train(tcfg, cfg, train_data=train_data, val_data=val_data, on_epoch=record, model=model)
    best = folder / "best.pt"
    if not best.exists():
        return model, records
    tuned, _ = load_checkpoint(best, cfg)
    assert isinstance(tuned, PlanNetX)
    return tuned.eval(), records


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
    source_sha = file_sha256(checkpoint)  # of the weights read, before hours of fine-tuning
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
    history: list[dict] = []
    with contextlib.ExitStack() as stack:
        work = Path(pcfg.work_dir) if pcfg.work_dir else Path(stack.enter_context(
            tempfile.TemporaryDirectory(prefix="plannetx_prune_")))
        for step, w in enumerate(widths, start=1):
            model = prune_to_width(model, w, ck_cfg)
            epochs = pcfg.final_epochs if step == len(widths) else pcfg.epochs_per_step
            model, recs = _fine_tune(model, pcfg, epochs, ck_cfg, train_data, val_data,
                                     work / f"step{step}_w{w}", deadline, step, on_epoch)
            history += recs
    after = evaluate_model(model, val_data)
    wall = time.perf_counter() - t0
    p1 = param_count(model)
    compression = {
        "method": METHOD, "source_checkpoint": str(checkpoint), "source_sha256": source_sha,
        # the unpruned model everything derives from (a pruned source names its own parent)
        "parent_sha256": prior.get("parent_sha256") or prior.get("source_sha256") or source_sha,
        "source_width": int(prior.get("source_width") or meta["model_args"]["width"]),
        "width": int(model.width), "widths": widths,
        "params_source": p0, "params": p1, "removed_fraction": 1.0 - p1 / p0,
        "source_compression": {k: prior[k] for k in ("source_checkpoint", "source_sha256", "widths", "recipe",
                                                     "source_compression", "val_after")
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


def prune_stages(checkpoint: str | Path, out: str | Path, stages: list[PruneConfig],
                 cfg: Optional[OcpConfig] = None, on_epoch: Optional[Callable[[dict], None]] = None
                 ) -> dict[str, Any]:
    """Run pruning recipes in sequence, each on the previous one's result (e.g. pruning on sampled data,
    then fine-tuning on closed-loop data): one command for the whole derivation. A stage's result
    before the last is kept as ``<its work_dir>/result.pt`` (a temporary folder without one); the
    last is ``out``, whose compression record names every earlier stage (``source_compression``) and
    the unpruned parent (``parent_sha256``). Returns the last stage's summary with ``stages``, the
    summaries of all."""
    if not stages:
        raise ValueError("prune_stages needs at least one PruneConfig")
    summaries: list[dict[str, Any]] = []
    source: str | Path = checkpoint
    with contextlib.ExitStack() as stack:
        for i, pcfg in enumerate(stages, start=1):
            last = i == len(stages)
            if last:
                target: str | Path = out
            else:
                folder = Path(pcfg.work_dir) if pcfg.work_dir else Path(stack.enter_context(
                    tempfile.TemporaryDirectory(prefix="plannetx_prune_stage_")))
                target = folder / "result.pt"
            log.info("pruning stage %d/%d: %s -> %s", i, len(stages), source, target)
            tag = (lambda rec, i=i: on_epoch({"stage": i, **rec})) if on_epoch is not None else None
            summaries.append(prune_checkpoint(source, target, pcfg, cfg, on_epoch=tag))
            source = target
    return {**summaries[-1], "stages": summaries}
