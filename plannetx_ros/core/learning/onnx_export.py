"""ONNX export of a trained PlanNetX (``torch.onnx``), checked with ``onnx.checker``, run with onnxruntime.

Two graphs (``what``):
  rollout  inputs x0 (B, 4) [s, v, a, j] and P (B, N+1, 6) (``dataset.problem_params``); outputs
           X (B, N+1, 4) and U (B, N): the whole N-stage roll-out (policy, look-ahead features,
           optional box projection and the exact dynamics, unrolled), as the torch model computes it.
           With the box projection also u0_min (B,) [m/s^4]: the first control's lower bound that
           keeps the ego able to stop without reversing (``dynamics.first_stage_floor``; -1e9: none).
           It is an input because it is a bisection: unrolled in the graph it cost ~5 ms per plan in
           onnxruntime, in C (``fast.FirstStageFloor``) ~1 us.
  policy   input f (B, F): the normalised stage features of ``normalize.STAGE_FEATURES`` followed by
           the look-ahead pairs (see ``models.PlanNetX``); output y (B, 1), the control u = y * u_scale
           [m/s^4]; for integrators that roll the policy out themselves.

``dtype``: 'float64' (default): the plan equals the torch model in float64 to ~1e-11 (measured:
2.6e-12 m on X over 300 sampled problems) at ~2x the run time of the others; 'mixed': states,
features and dynamics in float64, the policy MLP in float32 (``quantize.CastPolicy``), as the fused
native roll-out computes it; 'float32'. In the float32 policies, the order of the 256-term sums
differs between onnxruntime and torch, and the closed-loop roll-out amplifies that rounding: up to
~5e-4 m on s on some sampled problems (8.6e-6 m over the 1000 first test instances).
The legacy TorchScript exporter is used (``dynamo=False``): it traces the roll-out's
Python loop without the onnxscript dependency. The file's ``metadata_props`` carry the checkpoint's
identity: ``format``, ``what``, ``dtype``, ``backend``, ``model_class``, ``model_args`` (JSON),
``normalizer`` (JSON), ``ocp_config`` (JSON), ``ocp_config_hash``, ``u_scale``, ``features`` (JSON),
``horizon``, ``source_sha256``; :func:`read_metadata` returns them decoded and
:func:`check_onnx_config` refuses another OcpConfig.
"""
from __future__ import annotations

import json
import logging
import warnings
from pathlib import Path
from typing import Any, Optional

import torch
from torch import nn

from ..config import OcpConfig
from .artefact import check_ocp_config, file_sha256
from .checkpoint import load_checkpoint
from .models import PlanNetX
from .normalize import STAGE_FEATURES
from .quantize import CastPolicy

log = logging.getLogger(__name__)

FORMAT = "plannetx_ros.onnx/1"
WHATS = ("rollout", "policy")
DTYPES = ("float64", "mixed", "float32")
OPSET = 17
_JSON_KEYS = ("model_args", "normalizer", "ocp_config", "features")


class _Rollout(nn.Module):
    """(x0, P[, u0_min]) -> (X, U) of a PlanNetX (the exported roll-out graph)."""

    def __init__(self, model: PlanNetX) -> None:
        super().__init__()
        self.model = model

    def forward(self, x0: torch.Tensor, P: torch.Tensor,
                u0_min: Optional[torch.Tensor] = None) -> tuple[torch.Tensor, torch.Tensor]:
        return self.model(x0, P, u0_min)


def policy_features(model: PlanNetX) -> list[str]:
    """Names of the policy's inputs, in order."""
    look = [f"{name}_{m}" for m in model.lookahead for name in ("gap", "v_lead")]
    z = [f"z_{i}" for i in range(getattr(model, "emb", 0))] if hasattr(model, "embed") else []
    return list(STAGE_FEATURES) + look + z


def reference_model(model: PlanNetX, dtype: str) -> PlanNetX:
    """The torch model in the precision of an export ``dtype`` (the reference its graph matches);
    modifies and returns ``model``."""
    if dtype not in DTYPES:
        raise ValueError(f"dtype must be one of {DTYPES}, got {dtype!r}")
    if dtype == "float32":
        return model.float().eval()
    model = model.double()
    if dtype == "mixed":
        model.policy = CastPolicy(model.policy, torch.float32)
    return model.eval()


def export_onnx(checkpoint: str | Path, out: str | Path, what: str = "rollout", dtype: str = "float64",
                cfg: Optional[OcpConfig] = None) -> dict[str, Any]:
    """Export the PlanNetX of ``checkpoint`` to ``out``; returns the metadata written.

    Refuses a checkpoint of another OcpConfig than ``cfg`` (when given), a BC checkpoint (no
    roll-out policy), an unknown ``what`` or ``dtype``; the written graph passes ``onnx.checker``.
    """
    import onnx

    if what not in WHATS:
        raise ValueError(f"what must be one of {WHATS}, got {what!r}")
    if dtype not in DTYPES:
        raise ValueError(f"dtype must be one of {DTYPES}, got {dtype!r}")
    model, meta = load_checkpoint(checkpoint, cfg)
    if not isinstance(model, PlanNetX):
        raise ValueError(f"checkpoint {checkpoint} holds a {meta['model_class']}; ONNX export needs a "
                         "PlanNetX or PlanNetXEnc")
    model = reference_model(model, dtype)
    tdt = torch.float32 if dtype == "float32" else torch.float64
    n = model.horizon
    if what == "rollout":
        module: nn.Module = _Rollout(model)
        args: tuple = (torch.zeros(1, 4, dtype=tdt), torch.zeros(1, n + 1, 6, dtype=tdt))
        names_in, names_out = ["x0", "P"], ["X", "U"]
        axes = {"x0": {0: "batch"}, "P": {0: "batch"}, "X": {0: "batch"}, "U": {0: "batch"}}
        if model.project:  # the first stage's stop bound, computed by the caller (see the module docstring)
            args += (torch.zeros(1, dtype=tdt),)
            names_in.append("u0_min")
            axes["u0_min"] = {0: "batch"}
    else:
        module = model.policy.net if isinstance(model.policy, CastPolicy) else model.policy
        tdt = torch.float32 if dtype == "mixed" else tdt
        args = (torch.zeros(1, module[0].in_features, dtype=tdt),)
        names_in, names_out = ["f"], ["y"]
        axes = {"f": {0: "batch"}, "y": {0: "batch"}}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # tracer notes on the constant dynamics matrices; exporter deprecation
        torch.onnx.export(module, args, str(tmp), input_names=names_in, output_names=names_out,
                          dynamic_axes=axes, opset_version=OPSET, dynamo=False, do_constant_folding=True)
    proto = onnx.load(str(tmp))
    props = {
        "format": FORMAT, "what": what, "dtype": dtype, "backend": meta["backend"],
        "model_class": meta["model_class"], "model_args": meta["model_args"], "normalizer": meta["normalizer"],
        "ocp_config": meta["ocp_config"], "ocp_config_hash": meta["ocp_config_hash"],
        "u_scale": repr(float(model.u_scale)), "features": policy_features(model), "horizon": str(n),
        "source_sha256": file_sha256(checkpoint),
    }
    del proto.metadata_props[:]
    for k, v in props.items():
        entry = proto.metadata_props.add()
        entry.key = k
        entry.value = json.dumps(v) if k in _JSON_KEYS else str(v)
    proto.producer_name = "plannetx_ros"
    proto.doc_string = (f"PlanNetX {what} ({dtype}) exported from {Path(checkpoint).name}; "
                        "inputs/outputs and metadata: plannetx_ros/core/learning/onnx_export.py")
    onnx.checker.check_model(proto, full_check=True)
    onnx.save(proto, str(tmp))
    tmp.replace(out)
    log.info("exported %s %s (%s) to %s", checkpoint, what, dtype, out)
    return props


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata_props of an exported file, JSON fields decoded; ValueError if it is not ours."""
    import onnx

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"ONNX file {path} does not exist")
    try:
        proto = onnx.load(str(path), load_external_data=False)
    except Exception as exc:  # not a protobuf, truncated, ...
        raise ValueError(f"{path} is not a readable ONNX file: {exc}") from None
    props = {p.key: p.value for p in proto.metadata_props}
    if props.get("format") != FORMAT:
        raise ValueError(f"{path} is not a {FORMAT} file (no plannetx_ros metadata)")
    for k in _JSON_KEYS:
        props[k] = json.loads(props[k])
    props["u_scale"] = float(props["u_scale"])
    props["horizon"] = int(props["horizon"])
    return props


def check_onnx_config(path: str | Path, cfg: Optional[OcpConfig]) -> dict[str, Any]:
    """The decoded metadata of ``path``; ValueError if it was made for another OcpConfig than ``cfg``."""
    meta = read_metadata(path)
    check_ocp_config(meta, cfg, path)
    return meta


def ort_session(path: str | Path, threads: int = 1):
    """An onnxruntime CPU session for ``path`` with ``threads`` intra-op threads (1 for planning:
    one small plan per call gains nothing from more)."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def compare_with_torch(checkpoint: str | Path, path: str | Path, n: int = 64, seed: int = 0) -> dict[str, float]:
    """Largest absolute differences between the ONNX file (onnxruntime) and the checkpoint's torch
    model in the export's precision (:func:`reference_model`) on ``n`` random inputs: for the
    roll-out, x0 and P from ``core.sampling`` (the training distribution; keys ``X``, ``U``); for
    the policy, features uniform in [-1, 1] (key ``y``)."""
    import numpy as np

    meta = read_metadata(path)
    model, _ = load_checkpoint(checkpoint, OcpConfig.from_dict(meta["ocp_config"]))
    model = reference_model(model, meta["dtype"])
    sess = ort_session(path)
    rng = np.random.default_rng(seed)
    np_dt = np.float32 if meta["dtype"] == "float32" else np.float64
    if meta["what"] == "policy":
        net = model.policy.net if isinstance(model.policy, CastPolicy) else model.policy
        f = rng.uniform(-1, 1, (n, net[0].in_features)).astype(np.float32 if meta["dtype"] == "mixed" else np_dt)
        with torch.no_grad():
            y = net(torch.as_tensor(f)).numpy()
        return {"y": float(np.abs(sess.run(None, {"f": f})[0] - y).max())}
    x0, P = sample_inputs(OcpConfig.from_dict(meta["ocp_config"]), n, rng)
    x0, P = x0.astype(np_dt), P.astype(np_dt)
    X, U = sess.run(None, rollout_feed(sess, OcpConfig.from_dict(meta["ocp_config"]), x0, P))
    with torch.no_grad():
        Xt, Ut = model(torch.as_tensor(x0), torch.as_tensor(P))
    return {"X": float(np.abs(X - Xt.numpy()).max()), "U": float(np.abs(U - Ut.numpy()).max())}


def rollout_feed(sess: Any, cfg: OcpConfig, x0: Any, P: Any, floor: Any = None) -> dict[str, Any]:
    """The inputs of a roll-out graph's session for x0 (B, 4) and P (B, N+1, 6): with u0_min (the
    first stage's stop bound, ``floor``: a ``fast.FirstStageFloor`` for cfg, made if not given)
    where the graph takes it."""
    import numpy as np

    feed = {"x0": x0, "P": P}
    if "u0_min" in {i.name for i in sess.get_inputs()}:
        if floor is None:
            from .fast import FirstStageFloor

            floor = FirstStageFloor(cfg.t_d, cfg.a_min, cfg.a_max, cfg.j_min, cfg.j_max)
        feed["u0_min"] = np.array([floor(x) for x in np.asarray(x0, dtype=np.float64)], dtype=np.asarray(x0).dtype)
    return feed


def sample_inputs(cfg: OcpConfig, n: int, rng) -> tuple[Any, Any]:
    """x0 (n, 4) and P (n, N+1, 6) of ``n`` random planning problems of the training distribution."""
    import numpy as np

    from ..sampling import sample_problem
    from .dataset import problem_params

    probs = [sample_problem(rng, cfg)[0] for _ in range(n)]
    return (np.stack([np.asarray(p.x0, dtype=np.float64) for p in probs]),
            np.stack([problem_params(p, cfg) for p in probs]))
