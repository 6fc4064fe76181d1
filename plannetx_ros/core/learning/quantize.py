"""Reduced-precision PlanNetX policies: INT8 static quantization and FP16, with torch's own tooling.

INT8 (``mode="int8"``): eager-mode post-training static quantization (``torch.ao.quantization``):
the policy MLP gets a ``QuantStub``/``DeQuantStub`` pair, each Linear+ReLU pair is fused, observers
(per-channel symmetric int8 weights, histogram or min-max activation ranges) are calibrated by
rolling the model out on a data split (so they see the activations of the roll-out's own states),
and the policy is converted to quantized kernels. ``float_layers`` keeps the first and/or last
linear layer in float (the stubs move inward): the first layer sees the raw normalised features
(large dynamic range over gaps and speeds), the last one the control, whose rounding is multiplied
by the control scale and integrated 30 times. ``qat_epochs`` > 0 adds quantization-aware
fine-tuning (fake-quantized weights and activations trained on the L^x loss) before conversion.
The roll-out (features, dynamics) stays float32.

FP16 (``mode="fp16"``): the policy's weights and activations in float16 (the stage features are
cast to half on entry, the control back to float32 on exit).

Artefacts (``torch.save`` of a plain dict, loadable with ``weights_only=True``): the checkpoint's
metadata (``model_class``, ``model_args``, ``normalizer``, ``ocp_config``, ``ocp_config_hash``, ...)
with ``format = FORMAT``, a ``compression`` record (mode, recipe, source hash, metrics) and the
model's ``state_dict`` (int8 packed weights with their scales, or float16 policy weights).
:func:`load_compressed` rebuilds the module and refuses another OcpConfig.
"""
from __future__ import annotations

import contextlib
import dataclasses
import datetime
import json
import logging
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch
import yaml
from torch import nn

from ..config import OcpConfig, config_from_mapping
from . import dataset as ds
from .artefact import check_ocp_config, file_sha256
from .checkpoint import load_checkpoint, read_checkpoint
from .evaluate import evaluate_model
from .models import PlanNetX, PlanNetXEnc, build_model
from .structured_prune import param_count

log = logging.getLogger(__name__)

FORMAT = "plannetx_ros.compressed/1"
MODES = ("int8", "fp16")
FLOAT_LAYERS = ("first", "last")
OBSERVERS = ("histogram", "minmax")
ENGINES = ("x86", "fbgemm", "qnnpack", "onednn")


@dataclasses.dataclass(frozen=True)
class QuantizeConfig:
    """One quantization job.

    mode: 'int8' or 'fp16'; calib_data: split folder for the int8 observers (the validation set);
    calib_samples: instances rolled out for calibration (0 = all); eval_data: split for the
    before/after metrics stored in the artefact ('' = none); float_layers: which of the policy's
    first/last linear layers stay float (int8); per_channel: per-output-channel weight scales
    (else per tensor); observer: 'histogram' (minimises the activation quantization error) or
    'minmax'; engine: torch.backends.quantized.engine the kernels are built for; reduce_range:
    7-bit activations (needed for exact results on x86 CPUs without VNNI); qat_epochs: epochs of
    quantization-aware fine-tuning on ``qat_train_data`` (0 = pure post-training quantization;
    ``train.train``'s loop on the grid calibrated on ``calib_data``, held fixed, validated on it);
    qat_lr, batch_size, gamma: its Adam rate (constant), batch and loss discount; qat_max_train: use
    at most that many training instances (0 = all); w_violation: the row term of the loss
    (``TrainConfig.w_violation``); seed; threads.
    """

    mode: str = "int8"
    calib_data: str = "data/compress/val"
    calib_samples: int = 2000
    eval_data: str = ""
    float_layers: tuple = ("first", "last")
    per_channel: bool = True
    observer: str = "histogram"
    engine: str = "x86"
    reduce_range: bool = True
    qat_epochs: int = 0
    qat_train_data: str = "data/compress_ft/train"
    qat_lr: float = 5e-5
    qat_max_train: int = 0
    w_violation: float = 0.0
    batch_size: int = 256
    gamma: float = 0.98
    seed: int = 0
    threads: int = 1

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"QuantizeConfig.mode must be one of {MODES}, got {self.mode!r}")
        layers = self.float_layers
        if isinstance(layers, str):
            layers = (layers,)
        if not isinstance(layers, (list, tuple)) or any(v not in FLOAT_LAYERS for v in layers):
            raise ValueError(f"QuantizeConfig.float_layers must be a list of {FLOAT_LAYERS}, got {self.float_layers!r}")
        object.__setattr__(self, "float_layers", tuple(v for v in FLOAT_LAYERS if v in layers))
        for name in ("per_channel", "reduce_range"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"QuantizeConfig.{name} must be true or false, got {getattr(self, name)!r}")
        if self.observer not in OBSERVERS:
            raise ValueError(f"QuantizeConfig.observer must be one of {OBSERVERS}, got {self.observer!r}")
        if self.engine not in ENGINES:
            raise ValueError(f"QuantizeConfig.engine must be one of {ENGINES}, got {self.engine!r}")
        for name in ("calib_samples", "qat_epochs", "qat_max_train", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"QuantizeConfig.{name} must be an int >= 0, got {v!r}")
        for name in ("batch_size", "threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"QuantizeConfig.{name} must be an int >= 1, got {v!r}")
        if not (isinstance(self.qat_lr, (int, float)) and 0 < self.qat_lr < 1):
            raise ValueError(f"QuantizeConfig.qat_lr must be in (0, 1), got {self.qat_lr!r}")
        if not 0 < self.gamma <= 1:
            raise ValueError(f"QuantizeConfig.gamma must be in (0, 1], got {self.gamma!r}")
        if not (isinstance(self.w_violation, (int, float)) and not isinstance(self.w_violation, bool)
                and 0.0 <= self.w_violation <= 1e4):
            raise ValueError(f"QuantizeConfig.w_violation must be in [0, 1e4], got {self.w_violation!r}")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "QuantizeConfig":
        return config_from_mapping(cls, data)

    @classmethod
    def from_yaml(cls, path: str | Path) -> "QuantizeConfig":
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
        if isinstance(data.get("quantize"), dict):
            data = {"mode": data.get("method", "int8"), **data["quantize"]}
        return cls.from_dict(data)


class CastPolicy(nn.Module):
    """A policy MLP evaluated in ``dtype`` (float16 for FP16; float32 inside a float64 roll-out):
    its input is cast to ``dtype`` on entry and its output back to the input's dtype."""

    def __init__(self, net: nn.Sequential, dtype: torch.dtype) -> None:
        super().__init__()
        self.net = net.to(dtype)
        self.dtype = dtype

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return self.net(f.to(self.dtype)).to(f.dtype)


def _int8_layout(policy: nn.Sequential, float_layers: tuple) -> tuple[nn.Sequential, list[list[str]]]:
    """The policy with quant/dequant stubs inserted around its quantized span, and the Linear+ReLU
    pairs (module names) to fuse inside that span."""
    from torch.ao.quantization import DeQuantStub, QuantStub

    mods = list(policy)
    lin = [i for i, m in enumerate(mods) if isinstance(m, nn.Linear)]
    start = lin[1] if "first" in float_layers else 0        # first quantized module
    end = lin[-1] if "last" in float_layers else len(mods)   # first float module after the span
    if start >= end:
        raise ValueError("QuantizeConfig.float_layers leaves no layer to quantize (a one-layer policy)")
    seq = mods[:start] + [QuantStub()] + mods[start:end] + [DeQuantStub()] + mods[end:]
    net = nn.Sequential(*seq)
    fuse = [[str(i), str(i + 1)] for i, m in enumerate(seq[:-1])
            if isinstance(m, nn.Linear) and isinstance(seq[i + 1], nn.ReLU) and start < i + 1 <= end + 1]
    return net, fuse


def _qconfig(qcfg: QuantizeConfig, qat: bool = False):
    from torch.ao import quantization as q

    if qat:
        return q.get_default_qat_qconfig(qcfg.engine)
    act_cls = q.HistogramObserver if qcfg.observer == "histogram" else q.MinMaxObserver
    act = act_cls.with_args(dtype=torch.quint8, reduce_range=qcfg.reduce_range)
    if qcfg.per_channel:
        weight = q.PerChannelMinMaxObserver.with_args(dtype=torch.qint8, qscheme=torch.per_channel_symmetric)
    else:
        weight = q.MinMaxObserver.with_args(dtype=torch.qint8, qscheme=torch.per_tensor_symmetric)
    return q.QConfig(activation=act, weight=weight)


def _set_qconfig(net: nn.Sequential, qconfig) -> None:
    """qconfig on the modules between the stubs (inclusive), None elsewhere."""
    from torch.ao.quantization import DeQuantStub, QuantStub

    net.qconfig = None
    inside = False
    for m in net:
        if isinstance(m, QuantStub):
            inside = True
        m.qconfig = qconfig if inside else None
        if isinstance(m, DeQuantStub):
            inside = False


@contextlib.contextmanager
def quantized_engine(name: str):
    """Run with ``torch.backends.quantized.engine = name`` (restored afterwards)."""
    old = torch.backends.quantized.engine
    torch.backends.quantized.engine = name
    try:
        yield
    finally:
        torch.backends.quantized.engine = old


def int8_policy(policy: nn.Sequential, qcfg: QuantizeConfig, calibrate, qat: bool = False) -> nn.Module:
    """The quantized policy: stubs and fusion (see :func:`_int8_layout`), observers run by
    ``calibrate(prepared_policy)`` (with ``qat``: the callable fine-tunes it), then ``convert``."""
    from torch.ao import quantization as q

    net, fuse = _int8_layout(policy, qcfg.float_layers)
    with quantized_engine(qcfg.engine), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch.ao.quantization's deprecation notes and observer defaults
        if qat:
            net.train()
            net = q.fuse_modules_qat(net, fuse) if fuse else net
            _set_qconfig(net, _qconfig(qcfg, qat=True))
            net = q.prepare_qat(net)
        else:
            net.eval()
            net = q.fuse_modules(net, fuse) if fuse else net
            _set_qconfig(net, _qconfig(qcfg))
            net = q.prepare(net)
        if calibrate is not None:
            calibrate(net)
        net.eval()
        return q.convert(net)


def _int8_shell(model: PlanNetX, qcfg: QuantizeConfig) -> PlanNetX:
    """``model`` with an uncalibrated int8 policy of the recipe's layout (for loading a state dict)."""
    model.policy = int8_policy(model.policy, qcfg, None)  # PTQ and QAT convert to the same modules
    return model.eval()


def _rollout_all(model: nn.Module, data: ds.ExpertData, batch: int = 1024) -> None:
    with torch.no_grad():
        for i in range(0, len(data), batch):
            model(torch.as_tensor(data.x0[i:i + batch], dtype=torch.float32),
                  torch.as_tensor(data.P[i:i + batch], dtype=torch.float32))


def quantize_model(model: PlanNetX, qcfg: QuantizeConfig, calib: Optional[ds.ExpertData] = None,
                   train_data: Optional[ds.ExpertData] = None, cfg: Optional[OcpConfig] = None) -> PlanNetX:
    """The model with its policy in int8 (calibrated on ``calib``; QAT on ``train_data`` when
    ``qcfg.qat_epochs``) or fp16. Modifies and returns ``model``."""
    if not isinstance(model, PlanNetX) or isinstance(model, PlanNetXEnc):
        raise ValueError(f"quantization supports PlanNetX models, got {type(model).__name__}")
    if qcfg.mode == "fp16":
        model.policy = CastPolicy(model.policy, torch.float16)
        return model.eval()
    if calib is None:
        raise ValueError("int8 quantization needs calibration data")
    policy = model.policy

    def calibrate(net: nn.Module) -> None:
        model.policy = net
        if qcfg.qat_epochs:
            # the quantization grid first, from the calibration data in one batch (the QAT observers'
            # moving averages of per-batch extremes clip the rare large activations a 30-step roll-out
            # integrates: measured, test trajectory MSE 0.073 against 0.033 for post-training
            # calibration), then frozen: the fine-tuning adapts the weights to it
            from torch.ao import quantization as q

            _rollout_all(model, calib, batch=len(calib))
            model.policy.apply(q.disable_observer)
            _qat(model, qcfg, train_data, calib, cfg)
            model.eval()
        _rollout_all(model, calib)

    quantized = int8_policy(policy, qcfg, calibrate, qat=qcfg.qat_epochs > 0)
    model.policy = quantized
    return model.eval()


def _qat(model: PlanNetX, qcfg: QuantizeConfig, train_data: Optional[ds.ExpertData], val: ds.ExpertData,
         cfg: Optional[OcpConfig]) -> None:
    """Quantization-aware fine-tuning of the fake-quantized model with ``train.train`` (the project's
    one training loop; observers that are still on freeze for the last epoch); the best validation
    epoch's weights and quantization parameters are loaded back into ``model``."""
    from torch.ao import quantization as q

    from .train import TrainConfig, train

    if train_data is None:
        raise ValueError("QuantizeConfig.qat_epochs > 0 needs qat_train_data")
    if qcfg.qat_max_train:
        train_data = train_data.subset(min(len(train_data), qcfg.qat_max_train))
    tcfg = TrainConfig(model="plannetx", train_data=qcfg.qat_train_data, val_data=qcfg.calib_data,
                       width=model.width, depth=model.depth, lookahead=model.lookahead, project=model.project,
                       lr=qcfg.qat_lr, lr_final_factor=1.0, batch_size=qcfg.batch_size, epochs=qcfg.qat_epochs,
                       seed=qcfg.seed, gamma=qcfg.gamma, threads=qcfg.threads, w_violation=qcfg.w_violation)

    def on_epoch(rec: dict) -> None:
        log.info("QAT epoch %d/%d: val traj_mse %.4g", rec["epoch"], qcfg.qat_epochs, rec["val_traj_mse"])
        if rec["epoch"] == qcfg.qat_epochs - 1:
            model.policy.apply(q.disable_observer)

    with tempfile.TemporaryDirectory(prefix="plannetx_qat_") as tmp:
        train(dataclasses.replace(tcfg, out=tmp), cfg, train_data=train_data, val_data=val, on_epoch=on_epoch,
              model=model)
        best = read_checkpoint(Path(tmp) / "best.pt")["state_dict"]
    model.load_state_dict(best)


def quantize_checkpoint(checkpoint: str | Path, out: str | Path, qcfg: QuantizeConfig,
                        cfg: Optional[OcpConfig] = None) -> dict[str, Any]:
    """Quantize the PlanNetX of ``checkpoint`` and write the artefact ``out`` (+ ``.json`` sidecar)."""
    torch.set_num_threads(qcfg.threads)
    torch.manual_seed(qcfg.seed)
    t0 = time.perf_counter()
    model, meta = load_checkpoint(checkpoint, cfg)
    if type(model) is not PlanNetX:
        raise ValueError(f"checkpoint {checkpoint} holds a {meta['model_class']}; quantization needs a PlanNetX")
    ck_cfg = OcpConfig.from_dict(meta["ocp_config"])
    calib = train = evald = None
    if qcfg.mode == "int8":
        calib = ds.load(qcfg.calib_data, ck_cfg, limit=qcfg.calib_samples or None)
        if qcfg.qat_epochs:
            train = ds.load(qcfg.qat_train_data, ck_cfg)
    if qcfg.eval_data:
        evald = ds.load(qcfg.eval_data, ck_cfg)
    params = param_count(model)
    before = evaluate_model(model, evald) if evald is not None else None
    model = quantize_model(model, qcfg, calib, train, ck_cfg)
    with quantized_engine(qcfg.engine):
        after = _evaluate(model, evald) if evald is not None else None
    compression = {
        "mode": qcfg.mode, "source_checkpoint": str(checkpoint), "source_sha256": file_sha256(checkpoint),
        "params": params, "recipe": dataclasses.asdict(qcfg),
        "calibration": calib.identity if calib is not None else None,
        "eval": evald.identity if evald is not None else None, "eval_before": before, "eval_after": after,
        "wall_s": time.perf_counter() - t0, "created": datetime.datetime.now(datetime.timezone.utc).isoformat(),
    }
    payload = {**{k: v for k, v in meta.items() if k not in ("state_dict", "format")}, "format": FORMAT,
               "compression": compression, "state_dict": model.state_dict()}
    save_compressed(out, payload)
    log.info("%s %s -> %s (eval traj_mse %s -> %s)", qcfg.mode, checkpoint, out,
             None if before is None else f"{before['traj_mse']:.4g}",
             None if after is None else f"{after['traj_mse']:.4g}")
    return {"out": str(out), "mode": qcfg.mode, "eval_before": before, "eval_after": after,
            "wall_s": compression["wall_s"]}


def _evaluate(model: nn.Module, data: ds.ExpertData) -> dict[str, Any]:
    # evaluate_model reads the parameter dtype, which a quantized policy no longer has: roll out in float32
    from .evaluate import evaluate_arrays

    xs, us = [], []
    with torch.inference_mode():
        for i in range(0, len(data), 2048):
            Xh, Uh = model(torch.as_tensor(data.x0[i:i + 2048], dtype=torch.float32),
                           torch.as_tensor(data.P[i:i + 2048], dtype=torch.float32))
            xs.append(Xh.double().numpy())
            us.append(Uh.double().numpy())
    return evaluate_arrays(np.concatenate(xs), np.concatenate(us), data.X, data.U)


def save_compressed(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write an artefact atomically, with ``<path>.json`` holding everything but the weights."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    with open(path.with_suffix(".json"), "w", encoding="utf-8") as fh:
        json.dump({k: v for k, v in payload.items() if k != "state_dict"}, fh, indent=1, default=str)
    return path


def load_compressed(path: str | Path, cfg: Optional[OcpConfig] = None) -> tuple[PlanNetX, dict[str, Any]]:
    """Rebuild an int8 / fp16 artefact (eval mode) and return (model, payload); another OcpConfig
    than ``cfg`` is refused with a ``ValueError``."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"compressed model {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt or foreign file
        raise ValueError(f"compressed model {path} is unreadable: {exc}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{path} is not a {FORMAT} file")
    ck_cfg = check_ocp_config(payload, cfg, path)
    comp = payload["compression"]
    qcfg = QuantizeConfig.from_dict(comp["recipe"])
    model = build_model(payload["model_class"], ck_cfg, payload["model_args"])
    if qcfg.mode == "fp16":
        model.policy = CastPolicy(model.policy, torch.float16)
    else:
        _int8_shell(model, qcfg)
    model.load_state_dict(payload["state_dict"])
    return model.eval(), payload


def file_size(path: str | Path) -> int:
    """Bytes of a file."""
    return Path(path).stat().st_size


def quantized_param_bytes(model: nn.Module) -> int:
    """Bytes of the model's weights as stored (int8 packed weights count one byte per entry)."""
    total = 0
    for t in model.state_dict().values():
        if isinstance(t, torch.Tensor):
            total += t.numel() * t.element_size()
        elif isinstance(t, tuple):  # packed params of a quantized Linear: (weight, bias)
            total += sum(x.numel() * x.element_size() for x in t if isinstance(x, torch.Tensor))
    return total
